"""The networks of the CGTL policies (paper Figs. 3-4), besides the CPU G-Net (grasp_fcn.py).

G-Net, the paper's encoder-decoder (`backbone: resnet18 | resnet34 | resnet50`):
    RGB-D --shared image encoder--> G_u (7 x 7)     p = (p_x, p_y) --FC 49--> G_p (7 x 7)
    [G_u, G_p] --fusion convs--> --2 (upsample, conv) [+ depth shortcut] + upsample--> Q_g: 18 rotations x 224 x 224
    g = argmax over rotation and pixel (one forward pass; no rotated copies of the input)

MTC-Net (throw agent), a Q-network over discrete compensation velocities:
    Q_g --grasp-affordance encoder (2 convs)--> G_g;  G_u, G_p (G-Net's, frozen) or its own;
    ARE-Net's image features k_u;  [k_u, G_u, G_p, G_g] --fusion--> l
    [l, p_x, p_y, m tiled] --fusion--> --decoder--> Q_t: K compensations x 224 x 224
    v_c = the best compensation at the grasp pixel;  ||v|| = v_r + v_c  (Eq. 9)
    (ours) shortcuts to Q_t: an MLP of log m, and one of log m and log k/m (LTR's k of the
    grasped object), each adding one value per compensation
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from cgtl_lr.policies.backbones import RGBDEncoder
from cgtl_lr.policies.cgtl import configuration_cgtl as C
from cgtl_lr.policies.cgtl.grasp_fcn import OrientedGraspFCN, RotatedGraspNet


MASS_SCALE = 0.05  # kg: a typical object's mass (the seen set's 11-250 g), MTC-Net's unit of m
DRAG_SCALE = 1.0  # 1/s: a typical k / m (the seen set's 0.1-5), the drag shortcut's unit


def cell_grid(x: Tensor, grid: int, origin: Tensor | None = None, width: int | None = None) -> Tensor:
    """x (B, C, n, n) spread over a `grid`-cell grid as adaptive average pooling spreads it
    (for grid a multiple of n, each cell the one input cell it lies in), or only the windows
    `width` cells wide at `origin` (B, 2) = (column, row) of that grid (`MTCNet.crop`: a window
    may reach past the grid): the same values without the whole grid (on a CPU, bfloat16
    adaptive pooling of ARE-Net's 1,024 channels took 36 ms a throw batch)."""
    side = x.shape[-1]
    if grid % side or x.shape[-2] != side:
        full = F.adaptive_avg_pool2d(x, (grid, grid))
        return full if origin is None else MTCNet.crop(full, origin, width)
    index = torch.arange(grid, device=x.device) // (grid // side)
    if origin is None:
        return x[:, :, index][:, :, :, index]
    return MTCNet.crop(x, origin, width, cells=index)


class PositionEncoder(nn.Module):
    """p = (p_x, p_y) -> one fully connected layer to h*w values -> a 1 x h x w map G_p."""

    def __init__(self, h: int, w: int):
        super().__init__()
        self.h, self.w = h, w
        self.fc = nn.Linear(2, h * w)

    def forward(self, target_xy: Tensor) -> Tensor:
        return torch.relu(self.fc(target_xy)).view(-1, 1, self.h, self.w)


class AffordanceDecoder(nn.Module):
    """Features -> a per-pixel, per-channel map of `size` x `size` (the Q_g / Q_t decoder).

    Two x2 upsamplings, each followed by a 3 x 3 convolution (paper: G-Net's decoder up-scales
    twice with learned layers, then interpolates to the input size). Bilinear upsampling and a
    convolution rather than stride-2 transposed convolutions: with those, every feature cell
    stamped the same learned kernel onto Q_g, and after a short training Q_g was that lattice,
    the same in every scene.

    `depth_shortcut` (G-Net, `decoder_depth_shortcut`): the depth heightmap, max-pooled to the
    decoder's 4x grid, joins the decoder there, followed by two 5 x 5 convolutions (they see
    +-4 cells, about the open fingers' +-4.7 cm). A randomly initialised stride-32 encoder
    learns where objects are only slowly; this gives the grasp Q local geometry (is there an
    object here, is there room for the fingers at this angle) from the first updates. The
    paper's decoder sees G_u and G_p only; see policies/README.md.

    The 1 x 1 output convolution runs before the final bilinear upsample: both are linear per
    pixel and per channel, so the order changes nothing but the cost."""

    def __init__(self, in_channels: int, out_channels: int, size: int, depth_shortcut: bool = False,
                 depth_scale: float = 0.1):
        super().__init__()
        self.up = nn.Sequential(
            nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False),
            nn.Conv2d(in_channels, 64, kernel_size=3, padding=1), nn.ReLU(inplace=True),
            nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False),
            nn.Conv2d(64, 32, kernel_size=3, padding=1), nn.ReLU(inplace=True))
        self.depth_shortcut = depth_shortcut
        self.depth_scale = depth_scale
        if depth_shortcut:
            self.local = nn.Sequential(
                nn.Conv2d(32 + 1, 32, kernel_size=5, padding=2), nn.ReLU(inplace=True),
                nn.Conv2d(32, 32, kernel_size=5, padding=2), nn.ReLU(inplace=True))
        self.head = nn.Conv2d(32, out_channels, kernel_size=1)
        self.size = size

    def forward(self, features: Tensor, depth: Tensor | None = None, at: Tensor | None = None,
                origin: Tensor | None = None, grid: int | None = None) -> Tensor:
        """(B, C, size, size) maps; or, given pixels `at` (B, 2) = (u, v) of those maps, the
        (B, C) values there, bilinearly read off the pre-upsampling grid exactly as the final
        upsample would have computed them (a training step needs Q at one pixel, and the
        full-size maps were most of its cost).

        `features` may be a window of the feature grid: its top-left cell `origin` (B, 2) =
        (column, row) in a grid `grid` cells wide. The values at `at` are then the whole
        grid's wherever the window holds the pixel's receptive field (`MTCNet.read_windows`)."""
        x = self.up(features)
        if self.depth_shortcut:
            if depth is None:
                raise ValueError("depth: this decoder has a depth shortcut and needs the heightmap")
            d = F.adaptive_max_pool2d(depth / self.depth_scale, x.shape[-2:])
            x = self.local(torch.cat([x, d.to(x.dtype)], dim=1))
        out = self.head(x).float()
        if at is None:
            return F.interpolate(out, size=(self.size, self.size), mode="bilinear", align_corners=False)
        # upsample's source of output pixel u is (u + 1/2) in/out - 1/2, clamped to the grid:
        # grid_sample's normalised (2u + 1)/out - 1 with border padding reads the same point
        point = at.to(out.dtype)
        if origin is not None:  # the window's own coordinates of the pixel's source point
            scale = out.shape[-1] / features.shape[-1] * grid / self.size  # output cells a map pixel
            point = (point + 0.5) * scale - 0.5 - origin.to(out.dtype) * (out.shape[-1] / features.shape[-1])
            normalised = (2 * point + 1) / torch.tensor([out.shape[-1], out.shape[-2]], dtype=out.dtype,
                                                        device=out.device) - 1
        else:
            normalised = (2 * point + 1) / self.size - 1
        return F.grid_sample(out, normalised.view(-1, 1, 1, 2), mode="bilinear", padding_mode="border",
                             align_corners=False)[:, :, 0, 0]


class GNet(nn.Module):
    def __init__(self, cfg: C.CGTLConfig):
        super().__init__()
        self.image_encoder = RGBDEncoder(cfg.backbone, cfg.pretrained_backbone_weights,
                                         resolution=cfg.encoder_resolution)
        side = -(-cfg.encoder_resolution // 32)  # the trunk's stride-32 feature map
        self.position_encoder = PositionEncoder(side, side)
        c = cfg.fusion_channels
        self.fusion = nn.Sequential(
            nn.Conv2d(self.image_encoder.out_channels + 1, 2 * c, kernel_size=1), nn.ReLU(inplace=True),
            nn.Conv2d(2 * c, c, kernel_size=3, padding=1), nn.ReLU(inplace=True))
        self.decoder = AffordanceDecoder(c, cfg.rotations, cfg.image_size,
                                         depth_shortcut=cfg.decoder_depth_shortcut)

    def encode(self, color: Tensor, depth: Tensor, target_xy: Tensor) -> tuple[Tensor, Tensor]:
        """The shared features G_u and G_p (MTC-Net reuses them)."""
        return self.image_encoder(color, depth), self.position_encoder(target_xy)

    def forward(self, color: Tensor, depth: Tensor, target_xy: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        g_u, g_p = self.encode(color, depth, target_xy)
        q_g = self.decoder(self.fusion(torch.cat([g_u, g_p], dim=1)), depth)
        return q_g, g_u, g_p


class MTCNet(nn.Module):
    """Q_t over K compensations per pixel, from G-Net's features (or its own encoders: CGTL-I),
    Q_g, ARE-Net's features, the target and the mass (see the module docstring).

    `grasp_channels`, `grasp_has_position`: what G-Net's `forward` gives as G_u and G_p (the
    paper's G-Net: 512 channels and a position map; the CPU G-Net: its bottleneck features,
    the target already inside them, no G_p)."""

    def __init__(self, cfg: C.CGTLConfig, are_channels: int, grasp_channels: int, grasp_has_position: bool):
        super().__init__()
        self.cfg = cfg
        if not cfg.shared_encoders:  # CGTL-I: its own image and position encoders
            if cfg.backbone == "fcn":
                self.image_encoder = OrientedGraspFCN(1, cfg.grasp_width)
                self.position_encoder = None
                image_channels, has_position = self.image_encoder.feature_channels, False
            else:
                side = -(-cfg.encoder_resolution // 32)
                self.image_encoder = RGBDEncoder(cfg.backbone, cfg.pretrained_backbone_weights,
                                                 resolution=cfg.encoder_resolution)
                self.position_encoder = PositionEncoder(side, side)
                image_channels, has_position = self.image_encoder.out_channels, True
        else:
            image_channels, has_position = grasp_channels, grasp_has_position
        channels = image_channels + (1 if has_position else 0)  # G_u and G_p
        if cfg.mtc_uses_grasp_affordance:
            # Grasp-affordance encoder: two strided convolutions and a ReLU, Q_g -> G_g.
            self.affordance_encoder = nn.Sequential(
                nn.Conv2d(cfg.rotations, 32, kernel_size=8, stride=8), nn.ReLU(inplace=True),
                nn.Conv2d(32, 64, kernel_size=3, padding=1), nn.ReLU(inplace=True))
            channels += 64
        if cfg.mtc_uses_are_features:
            channels += are_channels
        c = cfg.fusion_channels
        self.fusion = nn.Sequential(
            nn.Conv2d(channels, 2 * c, kernel_size=1), nn.ReLU(inplace=True),
            nn.Conv2d(2 * c, c, kernel_size=3, padding=1), nn.ReLU(inplace=True))
        tiled = 2 + (1 if cfg.mtc_uses_mass else 0)  # p_x, p_y and (maybe) m, tiled
        self.fusion2 = nn.Sequential(
            nn.Conv2d(c + tiled, c, kernel_size=3, padding=1), nn.ReLU(inplace=True),
            nn.Conv2d(c, c, kernel_size=3, padding=1), nn.ReLU(inplace=True))
        self.decoder = AffordanceDecoder(c, cfg.compensation_bins, cfg.image_size)
        # the mass shortcut (`mtc_mass_shortcut`): log m -> one value per compensation, added to
        # every pixel's Q_t; its last layer starts at zero, so a new head changes nothing
        self.mass_head = None
        if cfg.mtc_uses_mass and cfg.mtc_mass_shortcut:
            self.mass_head = self.shortcut(1, cfg.compensation_bins)
        # the drag shortcut (`mtc_drag_shortcut`): log m and log k/m of the grasped object (LTR's
        # k, which tells objects of one mass apart) -> one value per compensation; zero at the
        # start too, so a checkpoint saved without it acts as before
        self.drag_head = self.shortcut(2, cfg.compensation_bins) if cfg.uses_drag_shortcut() else None

    @staticmethod
    def shortcut(inputs: int, outputs: int) -> nn.Sequential:
        head = nn.Sequential(nn.Linear(inputs, 64), nn.ReLU(inplace=True), nn.Linear(64, 64),
                             nn.ReLU(inplace=True), nn.Linear(64, outputs))
        nn.init.zeros_(head[-1].weight)
        nn.init.zeros_(head[-1].bias)
        return head

    def own_features(self, color: Tensor, depth: Tensor, target_xy: Tensor) -> tuple[Tensor, Tensor | None]:
        if self.position_encoder is None:
            # The CPU encoder sees depth (scaled as G-Net's) at G-Net's resolution, and the
            # target: G-Net's unrotated view, so its features lie on G-Net's grid (and a throw
            # update reads windows of it: at 224 px its 4x larger grid needed whole maps, 4.4 s
            # an update of 8 throws against 0.3 s)
            r = self.cfg.grasp_resolution
            x = depth if depth.shape[-1] == r else F.interpolate(depth, size=(r, r), mode="bilinear",
                                                                 align_corners=False)
            return self.image_encoder(x / 0.05, target_xy)[1], None
        return self.image_encoder(color, depth), self.position_encoder(target_xy)

    # The reach of one Q_t pixel, in cells of the fusion grid: the decoder reads +-2 cells of
    # its input, and one more against its window's edge (where its upsampling clamps); the
    # affordance encoder's 3 x 3 and the fusion's three 3 x 3 convolutions one more each.
    # Measured on random weights: tests/test_cgtl.py::test_mtc_net_read_at_pixels_gives_its_full_map_there.
    DECODER_REACH = 3
    FUSION_REACH = DECODER_REACH + 4

    @staticmethod
    def read_windows(at: Tensor, grid: int, size: int, reach: int) -> Tensor | None:
        """Top-left cells (B, 2) = (column, row) of the (2 reach + 1)-cell windows of a `grid`
        wide feature grid around map pixels `at` (B, 2) of a `size` wide map, kept inside the
        grid (at its edge the window's edge is the grid's: the same clamped upsampling); None
        when the window would be the whole grid."""
        width = 2 * reach + 1
        if width >= grid:
            return None
        centre = torch.round((at.float() + 0.5) * (grid / size) - 0.5).long()
        return (centre - reach).clamp(0, grid - width)

    def fusion_windows(self, at: Tensor, grid: int) -> Tensor | None:
        """Top-left cells (B, 2) of the windows the fusion layers read for Q_t at pixels `at`:
        the decoder's window (`read_windows`, inside the grid) and `FUSION_REACH - DECODER_REACH`
        cells around it, which may lie past the grid's edge (`forward` masks them: the zero
        padding of the whole grid's convolutions). None where Q_t needs the whole grid."""
        inner = self.read_windows(at, grid, self.cfg.image_size, self.DECODER_REACH)
        return None if inner is None else inner - (self.FUSION_REACH - self.DECODER_REACH)

    @staticmethod
    def crop(x: Tensor, origin: Tensor, width: int, scale: int = 1, cells: Tensor | None = None) -> Tensor:
        """Windows (B, C, width*scale, width*scale) of x at `origin` (B, 2) cells of `scale`
        pixels; past x's edge they repeat its edge (values a caller masks). `cells` (n,): the
        rows (and columns) of x each of n grid cells reads (`cell_grid`; default the cell itself)."""
        n = x.shape[-1] // scale if cells is None else len(cells)
        steps = torch.arange(width * scale, device=x.device)
        out = []
        for i, (c, r) in enumerate(origin.tolist()):
            rows = (r * scale + steps).clamp(0, n * scale - 1)
            cols = (c * scale + steps).clamp(0, n * scale - 1)
            if cells is not None:
                rows, cols = cells[rows], cells[cols]
            if 0 <= r and r + width <= n and 0 <= c and c + width <= n and cells is None:  # (a plain slice)
                out.append(x[i, :, r * scale:(r + width) * scale, c * scale:(c + width) * scale])
            else:
                out.append(x[i][:, rows][:, :, cols])
        return torch.stack(out)

    @staticmethod
    def inside(origin: Tensor, width: int, grid: int, dtype) -> Tensor:
        """(B, 1, width, width): 1 at the window cells that lie inside the grid, 0 past its edge."""
        steps = torch.arange(width, device=origin.device)
        rows = ((origin[:, 1:2] + steps) >= 0) & ((origin[:, 1:2] + steps) < grid)  # (B, width)
        cols = ((origin[:, 0:1] + steps) >= 0) & ((origin[:, 0:1] + steps) < grid)
        return (rows[:, :, None] & cols[:, None, :]).to(dtype)[:, None]

    def grasp_windows(self, g_u: Tensor, g_p: Tensor | None, q_g: Tensor | None, at: Tensor,
                      window: Tensor | None = None) -> dict | None:
        """G-Net's outputs (whole maps) cut to the windows that Q_t at pixels `at` (B, 2) reads,
        what `forward(windows=...)` takes in their place: a frozen G-Net's, computed once a
        throw rather than once a sample. None where Q_t there needs the whole maps. Given the
        `window` (`fusion_windows`), q_g may be its windows already (`RotatedGraspNet.window_maps`)."""
        grid = g_u.shape[-1]
        width = 2 * self.FUSION_REACH + 1
        q_g_cut = window is not None and q_g is not None and q_g.shape[-1] == 8 * width
        if g_u.shape[-2] != grid or (self.cfg.mtc_uses_grasp_affordance and not q_g_cut
                                     and q_g.shape[-1] != 8 * grid):
            return None
        if window is None:
            window = self.fusion_windows(at, grid)
        if window is None:
            return None
        out = {"window": window, "grid": torch.full((len(at),), grid, dtype=torch.long)}
        if self.cfg.shared_encoders:  # CGTL-I computes its own features in every pass
            out["g_u"] = self.crop(g_u, window, width)
            if g_p is not None:
                out["g_p"] = self.crop(g_p, window, width)
        if self.cfg.mtc_uses_grasp_affordance:
            out["q_g"] = q_g if q_g_cut else self.crop(q_g, window, width, 8)
        return out

    def forward(self, *, color: Tensor, depth: Tensor, target_xy: Tensor, mass: Tensor,
                g_u: Tensor | None, g_p: Tensor | None, q_g: Tensor | None,
                k_u: Tensor | None, at: Tensor | None = None, object_k: Tensor | None = None,
                windows: dict | None = None) -> Tensor:
        """Q_t maps (B, K, H, W), or (B, K) at grasp pixels `at` (B, 2) = (u, v): then computed
        on a window of the fusion grid around each pixel (the same values, a fraction of the
        cost: a decision reads one pixel, a training step one a throw). `object_k`: LTR's k of
        the grasped object [N s/m], (B,), or (B, H, W) per pixel for whole maps (the drag
        shortcut needs it). `windows`: G-Net's outputs already cut to the windows at `at`
        (`grasp_windows`; then g_u, g_p and q_g are not read)."""
        if windows is not None:
            window, grid = windows["window"], int(windows["grid"][0])
            g_u, g_p, q_g = windows.get("g_u"), windows.get("g_p"), windows.get("q_g")
        if not self.cfg.shared_encoders:
            g_u, g_p = self.own_features(color, depth, target_xy)
        if windows is None:
            grid, window = g_u.shape[-1], None
            if at is not None and g_u.shape[-2] == grid and (
                    not self.cfg.mtc_uses_grasp_affordance or q_g.shape[-1] == 8 * grid):
                window = self.fusion_windows(at, grid)
        parts = [g_u] if g_p is None else [g_u, g_p]
        if window is not None:
            q_t = self.window_values(parts, q_g, k_u, target_xy, mass, at, window, grid,
                                     cut=windows is None or not self.cfg.shared_encoders, cut_q_g=windows is None)
        else:
            if self.cfg.mtc_uses_grasp_affordance:  # (8 x 8 cells of Q_g a fusion cell)
                parts.append(F.adaptive_avg_pool2d(self.affordance_encoder(q_g), (grid, grid)))
            l_feat = self.fusion[3](self.fusion[2](self.fusion[1](self.first_fusion(parts, k_u, grid))))
            fused = self.fusion2(torch.cat([l_feat, self.tiles(target_xy, mass, l_feat)], dim=1))
            q_t = self.decoder(fused, at=at)
        if self.mass_head is not None:
            log_mass = torch.log(mass.reshape(-1, 1).float().clamp(min=1e-3) / MASS_SCALE)
            bias = self.mass_head(log_mass).float()
            q_t = q_t + (bias if at is not None else bias[:, :, None, None])
        if self.drag_head is not None:
            q_t = q_t + self.drag_bias(mass, object_k, at is None)
        return q_t

    def first_fusion(self, parts: list[Tensor], k_u: Tensor | None, grid: int, origin: Tensor | None = None,
                     width: int | None = None) -> Tensor:
        """The fusion's 1 x 1 convolution of [parts..., ARE-Net's k_u spread over the grid's cells]
        (or its windows at `origin`), as a sum of one convolution a part: no concatenated copy,
        and no input gradient for the frozen parts. k_u (1,024 channels) is convolved on its own
        4 x 4 grid and then spread (a 1 x 1 convolution commutes with `cell_grid`): the same
        values at a sixtieth of the cost (an update of 8 throws spent 18 ms in this layer)."""
        conv = self.fusion[0]
        out, start = None, 0
        for x in parts:
            part = F.conv2d(x, conv.weight[:, start:start + x.shape[1]])
            out = part if out is None else out + part
            start += x.shape[1]
        if self.cfg.mtc_uses_are_features:
            k = cell_grid(F.conv2d(k_u.to(out.dtype), conv.weight[:, start:], conv.bias), grid, origin, width)
            return out + k
        return out + conv.bias.to(out.dtype).view(1, -1, 1, 1)

    def tiles(self, target_xy: Tensor, mass: Tensor, like: Tensor) -> Tensor:
        """p_x, p_y and (maybe) m tiled over `like`'s cells, in its dtype."""
        tiles = [target_xy[:, :1], target_xy[:, 1:2]]
        if self.cfg.mtc_uses_mass:
            tiles.append(mass.reshape(-1, 1) / (2 * MASS_SCALE))
        b, _, h, w = like.shape
        return torch.cat(tiles, dim=1).view(b, -1, 1, 1).expand(-1, -1, h, w).to(like.dtype)

    def window_values(self, parts: list[Tensor], q_g: Tensor | None, k_u: Tensor | None, target_xy: Tensor,
                      mass: Tensor, at: Tensor, window: Tensor, grid: int, cut: bool, cut_q_g: bool) -> Tensor:
        """Q_t (B, K) at pixels `at`, from windows (`fusion_windows`) of the feature grid.

        Each 3 x 3 convolution runs without padding, so each layer's window is one cell narrower
        a side than its input's (15 cells, then 13, 11, 9 and the decoder's 7): every cell it
        computes is one the pixel's Q_t reads (the padded convolutions of the window computed
        15 x 15 cells a layer, half of them for nothing). Cells past the grid's edge are set to
        zero after each layer, as the whole grid's zero padding has them: the same values."""
        width = 2 * self.FUSION_REACH + 1
        if cut:
            parts = [self.crop(x, window, width) for x in parts]
        inside = self.inside(window, width, grid, torch.float32)

        def valid(conv: nn.Conv2d, x: Tensor) -> Tensor:  # the convolution on the cells its window holds
            return F.conv2d(x, conv.weight, conv.bias, conv.stride, 0, conv.dilation)

        def narrower(x: Tensor, k: int = 1) -> Tensor:
            return x[..., k:x.shape[-2] - k, k:x.shape[-1] - k]

        def masked(x: Tensor, mask: Tensor) -> Tensor:
            return x * mask.to(x.dtype)

        origin = window
        if self.cfg.mtc_uses_grasp_affordance:  # (8 x 8 cells of Q_g a fusion cell)
            if cut_q_g:
                q_g = self.crop(q_g, window, width, 8)
            first, second = self.affordance_encoder[0], self.affordance_encoder[2]
            g_g = F.relu(valid(second, masked(F.relu(first(q_g)), inside)))
            parts = [narrower(x) for x in parts] + [g_g]
            inside, origin, width = narrower(inside), origin + 1, width - 2
        x = masked(F.relu(self.first_fusion(parts, k_u, grid, origin, width)), inside)  # (1 x 1)
        inside = narrower(inside)
        x = masked(F.relu(valid(self.fusion[2], x)), inside)
        x = torch.cat([x, masked(self.tiles(target_xy, mass, x), inside)], dim=1)
        inside = narrower(inside)
        x = masked(F.relu(valid(self.fusion2[0], x)), inside)
        x = F.relu(valid(self.fusion2[2], x))  # (the decoder's window: inside the grid)
        x = narrower(x, (x.shape[-1] - (2 * self.DECODER_REACH + 1)) // 2)
        inner = self.read_windows(at, grid, self.cfg.image_size, self.DECODER_REACH)
        return self.decoder(x, at=at, origin=inner, grid=grid)

    def drag_bias(self, mass: Tensor, object_k: Tensor | None, maps: bool) -> Tensor:
        """The drag shortcut's values (B, K), or (B, K, H, W) for per-pixel `object_k`."""
        if object_k is None:
            raise ValueError("object_k: this MTC-Net has a drag shortcut and needs LTR's k of the grasped object")
        m = mass.reshape(-1).float().clamp(min=1e-3)
        known = torch.isfinite(object_k.float())  # (a throw recorded without LTR's k: no shortcut)
        k = torch.where(known, object_k.float(), torch.ones_like(object_k, dtype=torch.float32)).clamp(min=1e-5)
        shape = (-1,) + (1,) * (k.dim() - 1)
        x = torch.stack([torch.log(m / MASS_SCALE).view(shape).expand_as(k),
                         torch.log(k / m.view(shape) / DRAG_SCALE)], dim=-1)
        bias = self.drag_head(x).float() * known[..., None]  # (B, [H, W,] K)
        if k.dim() == 1:
            return bias if not maps else bias[:, :, None, None]
        return bias.permute(0, 3, 1, 2)


def make_grasp_net(cfg: C.CGTLConfig) -> nn.Module:
    """G-Net of `cfg.backbone`: the CPU network on rotated heightmaps (fcn), or the paper's."""
    if cfg.backbone == "fcn":
        return RotatedGraspNet(cfg.rotations, resolution=cfg.grasp_resolution, width=cfg.grasp_width,
                               use_color=cfg.grasp_use_color, q_max=cfg.grasp_q_max(),
                               wall_height=cfg.bin_wall_height)
    return GNet(cfg)
