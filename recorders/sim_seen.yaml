# ARE-Net / offline training data (paper Section III-D): heuristic grasps of the seen objects,
# thrown with the ideal projectile toward random compartments. 40 bin sessions of 8 objects.
dataset:
  repo_id: local/sim_seen
  root: outputs/datasets/local/sim_seen
  num_episodes: 40
episode:
  max_attempts: 30
scene:
  objects: seen
  num_objects: 8
policy:
  type: heuristic
seed: 0
workers: 2
