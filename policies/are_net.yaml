# ARE-Net alone (paper Fig. 1, II-C, III-D), trained on heuristic grasp-throw recordings:
#   cgtl-train --config policies/are_net.yaml [--dataset.repo_id=local/sim_seen] [--steps=300]
# Every setting is a default of AreNetConfig (policy.*, cgtl_lr/policies/are_net/configuration_are_net.py)
# and AreNetTrainConfig (dataset.*, steps, batch_size, ..., cgtl_lr/learning/are_net.py); this
# file sets only what differs from them. The run is written to outputs/train/are_net.
policy:
  type: are_net
