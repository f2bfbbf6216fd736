# Offline data at the paper's budget (III-D: ARE-Net trained on 1,000 samples): 220 bin sessions
# of the seen objects give about 1,000 throws with a finite k-bar label (the 40-session
# sim_seen.yaml gives 189). Used by `cgtl-bench-paper --preset=full`. Recorded into
# outputs/datasets/local/sim_seen_full; the rest is RecordConfig's defaults.
dataset:
  repo_id: local/sim_seen_full
  num_episodes: 220
workers: 2
