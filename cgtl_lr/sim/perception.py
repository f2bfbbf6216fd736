"""What a real cell computes from its sensors, kept apart from the simulator's ground truth.

Everything here takes only camera images and wrench readings, so the same functions run on a
real robot's recordings: the grasped object's mask from two heightmaps, the mass from the
wrist sensor (paper Eq. 7), and the landing point from two images of the box (the paper's
image-difference detector), deprojected to the robot frame with the box camera's depth.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import cv2
import numpy as np

from cgtl_lr.physics import GRAVITY


def mass_from_wrench(tare: np.ndarray, loaded: np.ndarray, g: float = GRAVITY) -> float:
    """m = (Fz - Fz0) / g, paper Eq. 7, with the tool pointing down (sensor z = gravity)."""
    return float((loaded[2] - tare[2]) / g)


def payload_offset(tare: np.ndarray, loaded: np.ndarray, sensor_rotation: np.ndarray,
                   min_force: float = 0.02) -> np.ndarray:
    """Horizontal offset [m] (2,) of a held payload's centre of mass from the wrist sensor's
    axis, world frame, from the static load with the tool pointing down: the weight F along
    the sensor's z and the torque tau = r x F give r_x = -tau_y / F_z, r_y = tau_x / F_z in
    the sensor frame (`sensor_rotation`, 3 x 3, turns it into the world's). NaN below
    `min_force` newtons (nothing held, or too light to tell)."""
    load = np.asarray(loaded, float) - np.asarray(tare, float)
    if load[2] < min_force:
        return np.full(2, np.nan)
    r = np.array([-load[4] / load[2], load[3] / load[2], 0.0])
    return (np.asarray(sensor_rotation, float) @ r)[:2]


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
                   camera: PinholeCamera, threshold: int = 30, min_area: int = 15,
                   near: np.ndarray | None = None, near_radius: float = 0.08,
                   before_distance: np.ndarray | None = None, min_closer: float = 0.004) -> LandingDetection:
    """The landing pixel from the image difference of the box camera before and after a throw.

    The changed region that is the newly landed object gives the landing pixel (its centroid),
    deprojected with the median depth of the region's pixels (the object's top surface), which
    gives the landing position in the robot frame. Which region that is: without `near`, the
    largest (the paper's detector); with `near`, where the burst last saw the thrown object
    (`follow_to_rest`; world [m]), the region at that point or nearest it within `near_radius`
    metres, and none when none is (0.08, `follow_to_rest`'s reach between two looks: where it
    lost an object that slid on, the object rested 6-7 cm from its last sighting, and 0.05
    missed it; README, "Two detector fixes"). Whatever the landing knocked or a ball that
    crept changes the image too, and is often larger than the object that landed. With `before_distance`
    (the depth image before the throw) a region also changes where the surface came
    `min_closer` metres nearer the camera: a dark object on the dark floor changes its colour
    too little to be seen otherwise.
    """
    diff = cv2.absdiff(np.asarray(before), np.asarray(after)).max(axis=2)
    changed = diff > threshold
    if before_distance is not None:
        changed |= (np.asarray(before_distance) - np.asarray(after_distance)) > min_closer
    changed = changed.astype(np.uint8)
    changed = cv2.morphologyEx(changed, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    # An object close to the floor's colour changes only along its outline: close the gaps
    # and fill the outline so the centroid is the object's, not its rim's.
    changed = cv2.morphologyEx(changed, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    contours, _ = cv2.findContours(changed, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    nan2, nan3 = np.full(2, np.nan), np.full(3, np.nan)
    if near is not None:
        contours = _regions_near(contours, camera, np.asarray(near, float), near_radius, min_area)
    if not contours:
        return LandingDetection(False, nan2, nan3, 0, diff)
    chosen = contours[0] if near is not None else max(contours, key=cv2.contourArea)
    region = np.zeros_like(changed)
    cv2.drawContours(region, [chosen], -1, 1, thickness=cv2.FILLED)
    area = int(region.sum())
    if area < min_area:
        return LandingDetection(False, nan2, nan3, area, diff)
    vs, us = np.nonzero(region)
    u, v = float(us.mean()), float(vs.mean())
    distance = float(np.median(np.asarray(after_distance)[region.astype(bool)]))
    return LandingDetection(True, np.array([u, v]), camera.deproject(u, v, distance), area, diff)


def _regions_near(contours, camera: PinholeCamera, point: np.ndarray, radius: float, min_area: int) -> list:
    """The contours of at least `min_area` pixels within `radius` metres of world `point` in the
    image (at the point's distance), nearest first (inside = distance 0)."""
    if not np.all(np.isfinite(point)):
        return []
    u, v = camera.project(point)
    px_per_m = camera.focal / max(float(camera.position[2] - point[2]), 1e-3)
    scored = []
    for c in contours:
        if cv2.contourArea(c) < min_area:
            continue
        inside = cv2.pointPolygonTest(c, (float(u), float(v)), True)  # > 0 inside
        gap = max(0.0, -inside) / px_per_m
        if gap <= radius:
            scored.append((gap, -cv2.contourArea(c), c))
    return [c for *_, c in sorted(scored, key=lambda t: t[:2])]


@dataclass
class BurstTrack:
    """Where a burst of box-camera frames last saw the thrown object after its touch-down."""

    point: np.ndarray  # (3,) its last sighting [m]
    frame: int  # the burst frame of that sighting
    settled: bool  # it had stopped moving by then (else it was lost, or the burst ended)
    frames: int  # frames looked at


def follow_to_rest(frame: Callable[[int], np.ndarray], count: int, before_distance: np.ndarray,
                   camera: PinholeCamera, start_frame: int, start: np.ndarray, *, every: int = 15,
                   radius: float = 0.08, still: float = 0.004, still_checks: int = 2,
                   patience: int = 2, area_ratio: float = 2.5) -> BurstTrack:
    """Follow the thrown object from its touch-down (frame `start_frame`, at `start`) through
    the rest of the burst: every `every` frames, the sighting (`sight_objects`) nearest the
    last one within `radius` metres whose size is within `area_ratio` times the last one's
    (an object it passes, or knocks, is another size). It stops once the sighting moved less
    than `still` metres `still_checks` times in a row (at rest), or after `patience` frames in
    a row without a sighting (out of view, or hidden), at the last sighting."""
    before_distance = np.minimum(before_distance, frame(0))
    point, last, area = np.asarray(start, float).copy(), start_frame, 0
    moved_little = unseen = looked = 0
    i = start_frame + every
    while i < count:
        found = sight_objects(before_distance, frame(i), camera)
        looked += 1
        near = [f for f in found if np.linalg.norm(f.point[:2] - point[:2]) < radius
                and (area == 0 or 1 / area_ratio <= f.area / area <= area_ratio)]
        if near:
            seen = min(near, key=lambda f: np.linalg.norm(f.point[:2] - point[:2]))
            moved_little = moved_little + 1 if np.linalg.norm(seen.point[:2] - point[:2]) < still else 0
            point, last, area, unseen = seen.point.copy(), i, seen.area, 0
            if moved_little >= still_checks:
                return BurstTrack(point, last, True, looked)
        else:
            unseen += 1
            if unseen >= patience:
                break
        i += every
    return BurstTrack(point, last, False, looked)


# ----------------------------------------------------------------------------- touch-down
@dataclass
class TouchdownDetection:
    """Where the thrown object first arrived at the box, from a burst of box-camera frames."""

    detected: bool
    position: np.ndarray  # (3,) its centre at the touch-down [m], NaN when not detected
    time: float  # s after the burst's first frame, NaN when not detected
    frames: int  # burst frames the detector looked at
    lowered: float = 0.0  # m the last free sighting was lowered to the object's centre


# A sighting's height jitters with the face a tumbling object shows the camera; across the
# image it does not. Departures from the free flight weigh height this much.
Z_WEIGHT = np.array([1.0, 1.0, 0.5])


@dataclass
class BurstSighting:
    point: np.ndarray  # (3,) the object's middle height: the centroid ray at the mid-range distance
    support: np.ndarray  # (3,) the background under it (the frame before the throw)
    top: float  # height of its highest visible point [m]
    area: int = 0  # its pixels


def sight_objects(before_distance: np.ndarray, distance: np.ndarray, camera: PinholeCamera,
                  min_closer: float = 0.004, min_area: int = 6) -> list[BurstSighting]:
    """What moved in one depth frame: each region nearer the camera than in the frame before
    the throw, largest first. Regions touching the image border are left out (partly out of
    view, their centroid would be biased). A region's point is its centroid ray at the middle
    of its 5th-95th percentile distances, which stays near the centre of an object that
    tumbles (the median distance follows whichever face is up)."""
    before, distance = np.asarray(before_distance), np.asarray(distance)
    closer = ((before - distance) > min_closer).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(closer, connectivity=8)
    rows, cols = closer.shape
    found = []
    for label in np.argsort(-stats[1:, cv2.CC_STAT_AREA]) + 1:
        x, y, w, h, area = stats[label]
        if area < min_area:
            break
        if x == 0 or y == 0 or x + w >= cols or y + h >= rows:
            continue
        vs, us = np.nonzero(labels == label)
        u, v = float(us.mean()), float(vs.mean())
        near, far = np.percentile(distance[vs, us], [5, 95])
        point = camera.deproject(u, v, 0.5 * (near + far))
        support = camera.deproject(u, v, float(np.median(before[vs, us])))
        top = float(camera.deproject(u, v, near)[2])
        found.append(BurstSighting(point, support, top, int(area)))
    return found


def _fit_free_flight(times: np.ndarray, points: np.ndarray):
    """Per-axis quadratic in time through the sightings (constant acceleration over the
    short window; with two sightings, gravity alone): a function of time."""
    t0 = times[-1]
    tt = times - t0
    if len(times) >= 3:
        coeffs = [np.polyfit(tt, points[:, i], 2) for i in range(3)]
        return lambda t: np.array([np.polyval(c, t - t0) for c in coeffs])
    g = np.array([0.0, 0.0, -GRAVITY])
    tau = tt[0]  # < 0: the earlier sighting
    v = (points[0] - points[-1] - 0.5 * g * tau ** 2) / tau
    return lambda t: points[-1] + v * (t - t0) + 0.5 * g * (t - t0) ** 2


def detect_touchdown(frame: Callable[[int], np.ndarray], count: int, dt: float,
                     before_distance: np.ndarray, camera: PinholeCamera, *, search_every: int = 10,
                     coarse_every: int = 10, tolerance: float = 0.008, window: int = 4,
                     first_frame: int = 0, in_flight: float = 0.03, track_radius: float = 0.05,
                     min_step: float = 0.01, max_speed: float = 8.0,
                     resting: list[BurstSighting] | None = None) -> TouchdownDetection:
    """The touch-down from a burst of `count` box-camera depth frames `dt` seconds apart.

    `frame(i)` returns frame i's distances. While the object flies freely its sightings follow
    a smooth curve; the touch-down is the first frame where the sighting leaves the curve the
    previous ones trace by more than `tolerance` metres (or is gone). Frames are looked at
    every `search_every` from `first_frame` until something flies in view (at least
    `in_flight` above the background, and at least `min_step` metres from every sighting of
    the frame looked at before: an object at rest that stands that high, or one creeping in
    the box, is not the thrown one), every `coarse_every` while it flies, then the interval
    of the first departure is bisected to one frame. A flight is two sightings: the second is
    the flying region nearest the first within `max_speed` [m/s] of it; a first sighting that
    nothing follows (something that tipped or crept into view once) is dropped and the search
    goes on. Once followed, the object is the region
    nearest the curve's prediction (within `track_radius`). The touch-down position is where
    the curve through the last free sightings stood at the last free frame, lowered to the
    object's centre with the height the object shows lying on something: in `resting` (its
    sightings at rest, e.g. `sight_objects` of the still images after the throw) or else in
    the burst's last frame.
    """
    looked = [1]
    nan3 = np.full(3, np.nan)
    if count < 2:
        return TouchdownDetection(False, nan3, float("nan"), 0)
    # Whatever else moves in the box (an earlier throw's object still creeping) is in the
    # burst's first frame too: the thrown object is what is nearer than both.
    before_distance = np.minimum(before_distance, frame(0))

    earlier = [sight_objects(before_distance, frame(min(max(0, first_frame - search_every), count - 1)), camera)]
    looked[0] += 1

    def follow(i: int, free: list) -> BurstSighting | None:
        looked[0] += 1
        found = sight_objects(before_distance, frame(i), camera)
        if len(free) < 2:  # nothing to predict from yet: what flies high above the background
            flying = [f for f in found if f.point[2] - f.support[2] > in_flight
                      and all(np.linalg.norm(f.point - e.point) >= min_step for e in earlier[0])]
            earlier[0], candidates[0] = found, flying
            if free:  # the second sighting: within a throw's reach of the first, the nearest
                j, first = free[-1]
                near = sorted((np.linalg.norm(f.point - first.point), k) for k, f in enumerate(flying))
                flying = [flying[k] for d, k in near if d <= max_speed * (i - j) * dt]
            return flying[0] if flying else None
        if not found:
            return None
        predicted = _prediction(free[-window:], i, dt)
        nearest = min(found, key=lambda f: np.linalg.norm(f.point - predicted))
        return nearest if np.linalg.norm(nearest.point - predicted) < track_radius else None

    free: list[tuple[int, BurstSighting]] = []
    candidates: list[list[BurstSighting]] = [[]]  # the last frame's flying regions, searching
    i, departed = first_frame, None
    while i < count:
        s = follow(i, free)
        if s is None:
            if len(free) >= 2:  # gone after flying in view: it hit something (or left the view)
                departed = i
                break
            if free and candidates[0]:  # one sighting that nothing followed: start again here
                free = [(i, candidates[0][0])]
                i += coarse_every
                continue
            free = []
            i += search_every
            continue
        if len(free) >= 2 and _departs(free[-window:], i, s, dt, tolerance):
            # A tumbling object's sighting jitters: it has left the curve only if it is still
            # off it half a step later.
            j = min(i + max(1, coarse_every // 2), count - 1)
            again = follow(j, free) if j > i else None
            if j == i or again is None or _departs(free[-window:], j, again, dt, tolerance):
                departed = i
                break
        free.append((i, s))
        i += coarse_every
    if departed is None or len(free) < 2:
        return TouchdownDetection(False, nan3, float("nan"), looked[0])
    fit_on = free[-window:]
    last = free[-1]
    lo, hi = last[0], departed
    while hi - lo > 1:
        mid = (lo + hi) // 2
        s = follow(mid, fit_on)
        if s is None or _departs(fit_on, mid, s, dt, tolerance):
            hi = mid
        else:
            lo, last = mid, (mid, s)
            free.append(last)
    # The curve through the free sightings of the last `window` coarse steps, where it stood at
    # the last free frame: a tumbling object's silhouette centre wanders about its centre.
    recent = sorted((f for f in free if f[0] >= lo - window * coarse_every), key=lambda f: f[0])
    centre = _prediction(recent, lo, dt) if len(recent) >= 3 else last[1].point.copy()
    if resting is None:
        ends = sight_objects(before_distance, frame(count - 1), camera)
        looked[0] += 1
    else:
        ends = resting
    lowered = 0.0
    if ends:  # the object as it lies: its point's height above the middle of its thickness
        end = min(ends, key=lambda f: np.linalg.norm(f.point[:2] - centre[:2]))
        middle = 0.5 * (end.top + end.support[2])
        lowered = float(np.clip(end.point[2] - middle, 0.0, 0.05))
        centre[2] -= lowered
    return TouchdownDetection(True, centre, last[0] * dt, looked[0], lowered)


def _prediction(free: list, i: int, dt: float) -> np.ndarray:
    times = np.array([j * dt for j, _ in free])
    points = np.array([f.point for _, f in free])
    return _fit_free_flight(times, points)(i * dt)


def _departs(free: list, i: int, s: BurstSighting, dt: float, tolerance: float) -> bool:
    """Sighting `s` of frame i is off the curve through `free`: farther from it than
    `tolerance`, or than three times the curve's own scatter about those sightings."""
    times = np.array([j * dt for j, _ in free])
    points = np.array([f.point for _, f in free])
    fit = _fit_free_flight(times, points)
    scatter = np.sqrt(np.mean([np.sum((Z_WEIGHT * (fit(t) - p)) ** 2) for t, p in zip(times, points)]))
    return bool(np.linalg.norm(Z_WEIGHT * (s.point - fit(i * dt))) > max(tolerance, 3.0 * scatter))
