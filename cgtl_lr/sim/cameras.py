"""Offscreen cameras of the cell: the bin's RGB-D heightmap camera, the box camera, a side view.

One GL context and one MuJoCo render context per cell model. Colour and depth come from the
same pass; depth is linearised for the camera's own projection (orthographic depth is linear
in the depth buffer, perspective is not), so heightmaps are metric heights above the bin floor.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from cgtl_lr.sim import gl
from cgtl_lr.sim.cell import ENVIRONMENT_GROUP, OBJECT_GROUP, Cell


# Render passes that change only colours (a depth-only frame skips them).
SHADING_FLAGS = (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                 mujoco.mjtRndFlag.mjRND_SKYBOX)


@dataclass
class Heightmap:
    color: np.ndarray  # (H, W, 3) uint8
    height: np.ndarray  # (H, W) float32, metres above the bin floor
    segmentation: np.ndarray | None = None  # (H, W) int16: object index, -1 for none


class HeightmapGeometry:
    """Pixel <-> bin-frame mapping of the top-down orthographic heightmap.

    Column u grows with world x, row v grows with -y (row 0 is the far, +y edge), like an image
    viewed from above with x to the right. Pixel centres are at (u + 0.5, v + 0.5).
    """

    def __init__(self, center: np.ndarray, inner_size: float, size: int):
        self.center = np.asarray(center, dtype=float)
        self.inner_size = inner_size
        self.size = size
        self.resolution = inner_size / size  # metres per pixel

    def pixel_to_world(self, u, v) -> np.ndarray:
        u, v = np.asarray(u, dtype=float), np.asarray(v, dtype=float)
        half = self.inner_size / 2
        x = self.center[0] - half + (u + 0.5) * self.resolution
        y = self.center[1] + half - (v + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def world_to_pixel(self, xy) -> np.ndarray:
        xy = np.asarray(xy, dtype=float)
        half = self.inner_size / 2
        u = (xy[..., 0] - self.center[0] + half) / self.resolution - 0.5
        v = (self.center[1] + half - xy[..., 1]) / self.resolution - 0.5
        return np.stack([u, v], axis=-1)


class CellRenderer:
    def __init__(self, cell: Cell, max_width: int = 640, max_height: int = 480):
        self.cell = cell
        self.model = cell.model
        self.width = max(max_width, cell.config.camera.heightmap_size, cell.config.camera.landing_size)
        self.height = max(max_height, cell.config.camera.heightmap_size, cell.config.camera.landing_size)
        self.model.vis.global_.offwidth = self.width
        self.model.vis.global_.offheight = self.height
        self._gl = gl.shared_context()
        self._context = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._scene = mujoco.MjvScene(self.model, maxgeom=2000)
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._option = mujoco.MjvOption()
        self._perturb = mujoco.MjvPerturb()
        extent = self.model.stat.extent
        self._near = self.model.vis.map.znear * extent
        self._far = self.model.vis.map.zfar * extent
        cfg = cell.config
        self.heightmap_geometry = HeightmapGeometry(cell.bin_center, cfg.bin.inner_size,
                                                    cfg.camera.heightmap_size)
        # Geom id -> object index, for segmentation renders.
        self._geom_to_object = np.full(self.model.ngeom, -1, dtype=np.int16)
        for i, (start, end) in enumerate(cell.object_geom_ranges):
            self._geom_to_object[start:end] = i

    def close(self) -> None:
        """Free this model's GL objects (the shared context stays for the next renderer)."""
        if self._context is not None:
            self._gl.make_current()
            self._context.free()
            self._context = None

    def __del__(self):
        try:
            self.close()
        except Exception:  # interpreter shutdown: the GL library may already be gone
            pass

    def _render(self, data, camera_id: int, width: int, height: int, *, scene_only: bool,
                depth: bool = False, segmentation: bool = False, color: bool = True):
        self._gl.make_current()
        self._camera.fixedcamid = camera_id
        groups = np.zeros(mujoco.mjNGROUP, dtype=np.uint8)
        if scene_only:  # as if the arm had moved out of the camera's view
            groups[[OBJECT_GROUP, ENVIRONMENT_GROUP]] = 1
        else:
            groups[:4] = 1
        self._option.geomgroup[:] = groups
        self._option.sitegroup[:] = 0
        mujoco.mjv_updateScene(self.model, data, self._option, self._perturb, self._camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = segmentation
        self._scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = segmentation
        for flag in SHADING_FLAGS:  # distances alone need no shading passes
            self._scene.flags[flag] = color
        rect = mujoco.MjrRect(0, 0, width, height)
        mujoco.mjr_render(rect, self._scene, self._context)
        rgb = np.empty((height, width, 3), dtype=np.uint8) if color or segmentation else None
        z = np.empty((height, width), dtype=np.float32) if depth else None
        mujoco.mjr_readPixels(rgb, z, rect, self._context)
        rgb = np.flipud(rgb) if rgb is not None else None
        if segmentation:
            ids = rgb[..., 0].astype(np.int32) + rgb[..., 1].astype(np.int32) * 256 \
                + rgb[..., 2].astype(np.int32) * 65536 - 1
            geom_ids = np.full(self._scene.ngeom + 1, -1, dtype=np.int32)
            for k in range(self._scene.ngeom):
                g = self._scene.geoms[k]
                if g.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                    geom_ids[k] = g.objid
            seg = geom_ids[np.clip(ids, -1, self._scene.ngeom - 1)]
            seg[ids < 0] = -1
            out = np.where(seg >= 0, self._geom_to_object[np.maximum(seg, 0)], -1)
            return out.astype(np.int16)
        if depth:
            z = np.flipud(z).astype(np.float64)
            if self.model.cam_projection[camera_id] == mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC:
                dist = self._near + z * (self._far - self._near)
            else:
                dist = self._near * self._far / (self._far - z * (self._far - self._near))
            return rgb, dist
        return rgb

    # The cell's cameras -------------------------------------------------------------------
    def heightmap(self, data, rng: np.random.Generator | None = None,
                  with_segmentation: bool = False) -> Heightmap:
        cfg = self.cell.config.camera
        size = cfg.heightmap_size
        rgb, dist = self._render(data, self.cell.heightmap_camera, size, size, scene_only=True,
                                 depth=True)
        height = cfg.heightmap_camera_height - dist
        if cfg.depth_noise_std > 0 and rng is not None:
            height = height + rng.normal(0.0, cfg.depth_noise_std, height.shape)
        height = np.clip(height, 0.0, None).astype(np.float32)
        seg = self.heightmap_segmentation(data) if with_segmentation else None
        return Heightmap(rgb, height, seg)

    def heightmap_segmentation(self, data) -> np.ndarray:
        """Object index per heightmap pixel (-1 where no object is seen): simulator truth."""
        size = self.cell.config.camera.heightmap_size
        return self._render(data, self.cell.heightmap_camera, size, size, scene_only=True,
                            segmentation=True)

    def landing_view(self, data, with_depth: bool = True):
        """Box camera: colour image and, with `with_depth`, per-pixel distance along the
        optical axis [m] (the pair (rgb, distance)); colour alone otherwise."""
        size = self.cell.config.camera.landing_size
        return self._render(data, self.cell.landing_camera, size, size, scene_only=True,
                            depth=with_depth)

    def landing_distance(self, data, size: int | None = None) -> np.ndarray:
        """Box camera distances alone (no colour read back), `size` pixels a side (default:
        the camera's): one frame of a burst."""
        size = size or self.cell.config.camera.landing_size
        return self._render(data, self.cell.landing_camera, size, size, scene_only=True,
                            depth=True, color=False)[1]

    def side_view(self, data, width: int = 640, height: int = 480) -> np.ndarray:
        return self._render(data, self.cell.side_camera, width, height, scene_only=False)
