# The CGTL family, one file for the ten methods of the paper's Tables I-IV:
#   cgtl-train --config policies/cgtl.yaml [--policy.type=<method>]
#              [--policy.are_net_path=outputs/train/are_net/checkpoints/last]
# <method>: cgtl (the default below, paper Fig. 2), cgtl_i, cgtl_minus, g_ltr, g_ipe, rpgt,
# cgtl_1, cgtl_2, cgtl_3, cgtl_4 (policies/README.md has what each one switches). The switches
# that make a method what it is live in its policy type
# (cgtl_lr/policies/cgtl/configuration_cgtl.py); every other setting is a default of the
# config dataclasses, the same for every method, so the methods compare like for like:
#   policy.*     CGTLConfig       (cgtl_lr/policies/cgtl/configuration_cgtl.py)
#   policy.reward.*  RewardConfig (cgtl_lr/datasets/rewards.py), as the recorder writes next.reward
#   algorithm.*  DoubleDQNConfig  (cgtl_lr/learning/double_dqn.py)
#   dataset.*, offline_steps, online.*, are_net.*, seed ...  CGTLTrainConfig
#                (cgtl_lr/learning/cgtl_training.py)
# This file sets only what differs from them; any field can be overridden here or on the
# command line (--offline_steps=100, --online.attempts=50, --algorithm.cql_alpha=0,
# --policy.reward.distance_scale=0.1, --policy.device=cuda). The run is written to
# outputs/train/<policy.type> unless --output_dir says otherwise.
policy:
  type: cgtl
