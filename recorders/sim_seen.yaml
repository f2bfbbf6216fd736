# The default offline data (ARE-Net, G-Net and MTC-Net train from it; paper Section III-D):
# heuristic grasps of the seen objects thrown toward random compartments, 160 bin sessions of
# 8 objects (about 3,000 attempts), recorded as local/sim_seen into
# outputs/datasets/local/sim_seen with 2 workers (RecordConfig's defaults,
# cgtl_lr/recorders/config.py, with what is set here). Both halves explore, so every attempt
# is a label:
# - grasps: a share at a random pixel of the object with a random rotation, a share at a
#   random rotation, extra pixel jitter, so a learner sees which pixels and rotations fail;
# - throws: the ideal projectile's speed plus a uniform compensation in +-0.5 m/s, the range
#   MTC-Net's bins span.
dataset:
  num_episodes: 160
policy:
  explore_random: 0.25
  explore_rotation: 0.3
  explore_jitter_px: 3.0
  speed_noise: 0.5
workers: 2
