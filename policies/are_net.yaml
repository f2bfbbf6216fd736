# ARE-Net (paper Fig. 1, II-C, III-D): trained on heuristic grasp-throw recordings.
#   cgtl-train --config policies/are_net.yaml --dataset.repo_id=local/sim_seen
policy:
  type: are_net
  backbone: resnet18               # the paper's resnet50 runs too (GPU advised)
  pretrained_backbone_weights: null  # a local torchvision ImageNet state dict, if you have one
  fusion_channels: 256
  k_max: 0.25
  smooth_l1_delta: 0.01
  optimizer_lr: 0.001
  lr_decay: 0.999
  grad_clip_norm: 1.0
  device: cpu
dataset:
  repo_id: local/sim_seen
output_dir: outputs/train/are_net
steps: 1500
batch_size: 16
test_fraction: 0.1
seed: 0
