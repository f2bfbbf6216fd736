# ARE-Net / offline training data (paper Section III-D): heuristic grasps of the seen objects,
# thrown with the ideal projectile toward random compartments. 40 bin sessions of 8 objects,
# recorded as local/sim_seen into outputs/datasets/local/sim_seen (RecordConfig's defaults,
# cgtl_lr/recorders/config.py, with what is set here).
dataset:
  num_episodes: 40
workers: 2
