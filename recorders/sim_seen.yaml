# ARE-Net / offline training data (paper Section III-D): heuristic grasps of the seen objects
# thrown toward random compartments, 40 bin sessions of 8 objects, recorded as local/sim_seen
# into outputs/datasets/local/sim_seen (RecordConfig's defaults, cgtl_lr/recorders/config.py,
# with what is set here). The throws explore: the ideal projectile's speed plus a uniform
# compensation in +-0.5 m/s, the range MTC-Net's bins span, so every throw is a label.
dataset:
  num_episodes: 40
policy:
  speed_noise: 0.5
workers: 2
