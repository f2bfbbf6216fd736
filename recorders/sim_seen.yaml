# The default offline data (ARE-Net, G-Net and MTC-Net train from it; paper Section III-D):
# heuristic grasps of the seen objects that explore around the heuristic's choice, so a learner
# sees which pixels and rotations fail (a share at a random pixel of the object with a random
# rotation, a share at a random rotation, extra pixel jitter), thrown toward random
# compartments. 160 bin sessions of 8 objects, about 3,000 attempts, recorded as local/sim_seen
# into outputs/datasets/local/sim_seen with 2 workers (RecordConfig's defaults,
# cgtl_lr/recorders/config.py, with what is set here).
dataset:
  num_episodes: 160
policy:
  explore_random: 0.25
  explore_rotation: 0.3
  explore_jitter_px: 3.0
workers: 2
