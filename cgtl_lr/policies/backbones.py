"""Image encoders: torchvision ResNet trunks to a 7 x 7 feature map for 224 x 224 inputs.

Weights never download: a backbone starts from random initialisation unless the user gives a
local weights file (a torchvision ImageNet state dict, e.g. resnet18-f37072fd.pth).
"""

from __future__ import annotations

import logging
from pathlib import Path

import torch
from torch import nn

from cgtl_lr.utils.frozen import FrozenGraph

logger = logging.getLogger(__name__)

CHANNELS = {"resnet18": 512, "resnet34": 512, "resnet50": 2048, "resnet101": 2048}
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def resnet_trunk(name: str, weights_path: str | None = None) -> tuple[nn.Module, int]:
    """conv1 ... layer4 of a torchvision ResNet (stride 32), and its output channel count."""
    import torchvision

    if name not in CHANNELS:
        raise ValueError(f"backbone: expected one of {sorted(CHANNELS)}, got {name!r}")
    model = getattr(torchvision.models, name)(weights=None)
    if weights_path:
        path = Path(weights_path).expanduser()
        if not path.is_file():
            raise FileNotFoundError(f"pretrained_backbone_weights: no file at {path}")
        state = torch.load(path, map_location="cpu", weights_only=True)
        missing, unexpected = model.load_state_dict(state, strict=False)
        unexpected = [k for k in unexpected if not k.startswith("fc.")]
        if unexpected or [k for k in missing if not k.startswith("fc.")]:
            raise ValueError(f"pretrained_backbone_weights: {path} is not a {name} state dict "
                             f"(unexpected {unexpected[:3]}, missing {missing[:3]})")
        logger.info("%s backbone initialised from %s", name, path)
    else:
        logger.info("%s backbone starts from random initialisation (no local weights file given;"
                    " nothing is downloaded)", name)
    trunk = nn.Sequential(model.conv1, model.bn1, model.relu, model.maxpool,
                          model.layer1, model.layer2, model.layer3, model.layer4)
    return trunk, CHANNELS[name]


class HeightmapEncoder(nn.Module):
    """Colour and depth heightmaps to 7 x 7 features: one ResNet trunk each, concatenated.

    Depth (metres above the bin floor) enters as three identical channels scaled to the same
    range as ImageNet-normalised colour, so either trunk can start from ImageNet weights.
    """

    def __init__(self, backbone: str = "resnet18", weights_path: str | None = None,
                 depth_scale: float = 0.1, resolution: int = 224):
        super().__init__()
        self.color, channels = resnet_trunk(backbone, weights_path)
        self.depth, _ = resnet_trunk(backbone, weights_path)
        self.out_channels = 2 * channels
        self.depth_scale = depth_scale
        self.resolution = resolution
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, color: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        """color (B, 3, H, W) in [0, 1]; depth (B, 1, H, W) in metres -> (B, C, H/32, W/32).
        The trunks compute in the format their weights are held in (a frozen encoder may hold
        bfloat16: utils/precision.py); the features come back in the input's. At inference (eval
        mode, no gradient) through a frozen graph of `features` (utils/frozen.py)."""
        if self.training or torch.is_grad_enabled() or torch.jit.is_tracing():
            return self.features(color, depth)
        if self.__dict__.get("_graph") is None:
            self.__dict__["_graph"] = FrozenGraph(self, self.features)
        return self.__dict__["_graph"](color, depth)

    def features(self, color: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        """The eager computation of `forward`."""
        dtype, held = color.dtype, self.color[0].weight.dtype
        color = (color - self.mean) / self.std
        depth = depth / self.depth_scale - 0.5
        if color.shape[-1] != self.resolution:  # a CPU preset may run the trunks smaller
            size = (self.resolution, self.resolution)
            color = torch.nn.functional.interpolate(color, size=size, mode="bilinear", align_corners=False)
            depth = torch.nn.functional.interpolate(depth, size=size, mode="bilinear", align_corners=False)
        depth = depth.expand(-1, 3, -1, -1)  # (resized once, not three times)
        return torch.cat([self.color(color.to(held)), self.depth(depth.to(held))], dim=1).to(dtype)


def upsampling_decoder(in_channels: int, out_channels: int, widths=(256, 128, 64, 32, 16)) -> nn.Sequential:
    """7 x 7 -> 224 x 224 in five stride-2 transposed convolutions, then a 1 x 1 head."""
    layers: list[nn.Module] = []
    channels = in_channels
    for width in widths:
        layers += [nn.ConvTranspose2d(channels, width, kernel_size=4, stride=2, padding=1),
                   nn.ReLU(inplace=True)]
        channels = width
    layers.append(nn.Conv2d(channels, out_channels, kernel_size=1))
    return nn.Sequential(*layers)


class RGBDEncoder(nn.Module):
    """One ResNet trunk over a 4-channel RGB-D heightmap (G-Net's shared image encoder).

    conv1 gets a fourth input channel for depth; with ImageNet weights the depth filters start
    as the mean of the colour filters. Heightmaps are resized to `resolution` first (224 is the
    paper's; 112 quarters the cost for CPU presets, the feature map is then 4 x 4).
    """

    def __init__(self, backbone: str = "resnet18", weights_path: str | None = None,
                 depth_scale: float = 0.1, resolution: int = 224):
        super().__init__()
        trunk, channels = resnet_trunk(backbone, weights_path)
        old = trunk[0]
        conv = nn.Conv2d(4, old.out_channels, kernel_size=old.kernel_size, stride=old.stride,
                         padding=old.padding, bias=False)
        with torch.no_grad():
            conv.weight[:, :3] = old.weight
            conv.weight[:, 3:] = old.weight.mean(dim=1, keepdim=True)
        trunk[0] = conv
        self.trunk = trunk
        self.out_channels = channels
        self.depth_scale = depth_scale
        self.resolution = resolution
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, color: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        x = torch.cat([(color - self.mean) / self.std, depth / self.depth_scale - 0.5], dim=1)
        if x.shape[-1] != self.resolution:
            x = torch.nn.functional.interpolate(x, size=(self.resolution, self.resolution),
                                                mode="bilinear", align_corners=False)
        return self.trunk(x)
