# The main job's embedded default (`make run`): a small simulated dataset, recorded end to end
# with the paper's heuristic grasping and ideal-projectile throws (into outputs/datasets/local/sim_demo).
# Only what differs from RecordConfig's defaults (cgtl_lr/recorders/config.py) is set here.
dataset:
  repo_id: local/sim_demo
  num_episodes: 2
episode:
  max_attempts: 8
scene:
  num_objects: 6
