"""What a real cell computes from its sensors, kept apart from the simulator's ground truth.

Everything here takes only camera images and wrench readings, so the same functions run on a
real robot's recordings: the grasped object's mask from two heightmaps, the mass from the
wrist sensor (paper Eq. 7), and the landing point from two images of the box (the paper's
image-difference detector), deprojected to the robot frame with the box camera's depth.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cgtl_lr.physics import GRAVITY


def mass_from_wrench(tare: np.ndarray, loaded: np.ndarray, g: float = GRAVITY) -> float:
    """m = (Fz - Fz0) / g, paper Eq. 7, with the tool pointing down (sensor z = gravity)."""
    return float((loaded[2] - tare[2]) / g)


def grasp_mask(height_before: np.ndarray, height_after: np.ndarray, grasp_pixel,
               threshold: float = 0.002, min_area: int = 12, max_distance: float = 20.0) -> np.ndarray:
    """The grasped object's pixels: where the heightmap dropped by more than `threshold`
    metres after the grasp, in the connected region at (or nearest) the grasp pixel.

    Other regions that changed (a neighbour nudged by a finger, a ball still rolling) are
    not the grasped object, whatever their size. Returns a (H, W) uint8 mask of 0/1, all 0
    when no region lies within `max_distance` pixels of the grasp.
    """
    drop = (np.asarray(height_before) - np.asarray(height_after)) > threshold
    drop = cv2.morphologyEx(drop.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(drop, connectivity=8)
    empty = np.zeros_like(drop)
    if count <= 1:
        return empty
    u, v = int(grasp_pixel[0]), int(grasp_pixel[1])
    ys, xs = np.nonzero(labels)
    distance = np.hypot(xs - u, ys - v)
    nearest = int(np.argmin(distance))
    if distance[nearest] > max_distance:
        return empty
    label = labels[ys[nearest], xs[nearest]]
    if stats[label, cv2.CC_STAT_AREA] < min_area:
        return empty
    return (labels == label).astype(np.uint8)


@dataclass
class PinholeCamera:
    """A camera looking straight down (-z), image x to world +x, image up to world +y."""

    position: np.ndarray  # (3,) world position of the optical centre
    fovy_deg: float
    width: int
    height: int

    @property
    def focal(self) -> float:
        return (self.height / 2) / np.tan(np.deg2rad(self.fovy_deg) / 2)

    def deproject(self, u: float, v: float, distance: float) -> np.ndarray:
        """World point at pixel (u, v) (column, row) and distance along the optical axis."""
        x = (u + 0.5 - self.width / 2) / self.focal * distance
        y = -(v + 0.5 - self.height / 2) / self.focal * distance
        return np.asarray(self.position, float) + np.array([x, y, -distance])

    def project(self, point) -> np.ndarray:
        rel = np.asarray(point, float) - np.asarray(self.position, float)
        distance = -rel[2]
        u = rel[0] / distance * self.focal + self.width / 2 - 0.5
        v = -rel[1] / distance * self.focal + self.height / 2 - 0.5
        return np.array([u, v])


@dataclass
class LandingDetection:
    detected: bool
    pixel: np.ndarray  # (2,) (u, v) centroid of the change, NaN when not detected
    position: np.ndarray  # (3,) world point, NaN when not detected
    area: int  # changed pixels in the chosen region
    difference: np.ndarray  # (H, W) uint8 absolute difference image (max over channels)


def detect_landing(before: np.ndarray, after: np.ndarray, after_distance: np.ndarray,
                   camera: PinholeCamera, threshold: int = 30, min_area: int = 15) -> LandingDetection:
    """The landing pixel from the image difference of the box camera before and after a throw.

    The largest connected changed region is the newly landed object; its centroid is the
    landing pixel, deprojected with the median depth of the region's pixels (the object's top
    surface), which gives the landing position in the robot frame.
    """
    diff = cv2.absdiff(np.asarray(before), np.asarray(after)).max(axis=2)
    changed = (diff > threshold).astype(np.uint8)
    changed = cv2.morphologyEx(changed, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    # An object close to the floor's colour changes only along its outline: close the gaps
    # and fill the outline so the centroid is the object's, not its rim's.
    changed = cv2.morphologyEx(changed, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    contours, _ = cv2.findContours(changed, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    nan2, nan3 = np.full(2, np.nan), np.full(3, np.nan)
    if not contours:
        return LandingDetection(False, nan2, nan3, 0, diff)
    largest = max(contours, key=cv2.contourArea)
    region = np.zeros_like(changed)
    cv2.drawContours(region, [largest], -1, 1, thickness=cv2.FILLED)
    area = int(region.sum())
    if area < min_area:
        return LandingDetection(False, nan2, nan3, area, diff)
    vs, us = np.nonzero(region)
    u, v = float(us.mean()), float(vs.mean())
    distance = float(np.median(np.asarray(after_distance)[region.astype(bool)]))
    return LandingDetection(True, np.array([u, v]), camera.deproject(u, v, distance), area, diff)
