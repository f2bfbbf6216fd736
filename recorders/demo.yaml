# The main job's embedded default (`make run`): a small simulated dataset, recorded end to end
# with the paper's heuristic grasping and ideal-projectile throws.
dataset:
  repo_id: local/sim_demo
  root: outputs/datasets/local/sim_demo
  num_episodes: 2
episode:
  max_attempts: 8
scene:
  objects: seen
  num_objects: 6
policy:
  type: heuristic
seed: 0
