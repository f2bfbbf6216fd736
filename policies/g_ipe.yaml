# G-IPE (Table I): G-Net and the ideal projectile (no drag), no compensation.
#   cgtl-train --config policies/g_ipe.yaml [--policy.are_net_path=outputs/train/are_net/checkpoints/last]
# Every switch that makes this method what it is lives in its policy type (g_ipe); the
# settings below are the same for every method, so the methods compare like for like.
policy:
  type: g_ipe
  backbone: resnet18                 # the paper's resnet50 runs too (GPU advised)
  pretrained_backbone_weights: null  # a local torchvision ImageNet state dict, if you have one
  encoder_resolution: 224            # 224: G_u is the paper's 7 x 7 map
  rotations: 18
  compensation_bins: 13              # v_c in [-0.3, +0.3] m/s, 0.05 m/s apart
  compensation_range: 0.3
  grasp_reward: 1.0                  # r_0 of Eq. 14
  throw_weight: 1.0                  # weight of r_t inside r_g
  distance_scale: 0.05               # r_t = exp(-d / 0.05 m), d the landing distance of Eq. 15
  are_net_path: null                 # an ARE-Net checkpoint; trained first (are_net below) when null
  optimizer_lr: 0.001                # Adam (paper III-D)
  lr_decay: 0.9995                   # per update
  grad_clip_norm: 1.0
  device: cpu                        # cuda on a GPU machine
dataset:                             # the offline data: any dataset `cgtl-dataset validate` accepts
  repo_id: local/sim_seen
output_dir: outputs/train/g_ipe
algorithm:
  gamma_grasp: 0.5                   # the paper's 1.0 bootstraps a whole bin session; see policies/README.md
  gamma_throw: 0.0                   # one decision per throw
  loss: huber                        # or mse (Eq. 13)
  cql_alpha: 0.5                     # conservative term on unexecuted actions (0: plain Double DQN); policies/README.md
  target_update_period: 50
  batch_size: 8
  epsilon_start: 0.3
  epsilon_end: 0.05
  epsilon_decay_attempts: 200
offline_steps: 300
online:
  attempts: 200                      # in the simulator, recorded to <output_dir>/online_dataset
  updates_per_attempt: 1
  online_ratio: 0.5                  # share of each batch from the online attempts
  max_attempts_per_session: 15
  scene:
    objects: seen
    num_objects: 6
are_net:                             # used only when policy.are_net_path is null
  steps: 300
  batch_size: 16
checkpoint_every: 100
seed: 0
