# Held-out objects (paper Table II): the unseen set, same cell and policy.
dataset:
  repo_id: local/sim_unseen
  root: outputs/datasets/local/sim_unseen
  num_episodes: 10
episode:
  max_attempts: 30
scene:
  objects: unseen
  num_objects: 8
policy:
  type: heuristic
seed: 1
workers: 2
