# Held-out objects (paper Table II): the unseen set, same cell and policy, recorded into
# outputs/datasets/local/sim_unseen; the rest is RecordConfig's defaults.
dataset:
  repo_id: local/sim_unseen
scene:
  objects: unseen
seed: 1
workers: 2
