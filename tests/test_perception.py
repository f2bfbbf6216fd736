"""The box camera's landing detector on hand-made images: which changed region is the landing."""

from __future__ import annotations

import numpy as np
import pytest

from cgtl_lr.sim.config import ThrowConfig
from cgtl_lr.sim.perception import (PinholeCamera, TouchdownDetection, detect_landing, detect_touchdown,
                                    follow_to_rest)
from cgtl_lr.sim.throw import landing_search

CAMERA = PinholeCamera(position=np.array([0.0, 0.7, 0.8]), fovy_deg=30.0, width=224, height=224)
FLOOR = 1.1  # distance from the camera to the box floor [m]


def _square(image, u, v, half, value):
    image[v - half:v + half, u - half:u + half] = value


def _scene(landed_at, knocked_at):
    """Before and after images of the box: a small object landed at pixel `landed_at`, a large
    one beside it moved (it shows as a change twice its size)."""
    before = np.full((224, 224, 3), 60, np.uint8)
    _square(before, *knocked_at, 14, 230)
    after = np.full((224, 224, 3), 60, np.uint8)
    _square(after, knocked_at[0] + 12, knocked_at[1], 14, 230)
    _square(after, *landed_at, 5, 200)
    distance = np.full((224, 224), FLOOR, np.float32)
    return before, after, distance


def _world(u, v):
    return CAMERA.deproject(u, v, FLOOR)


def test_the_landing_is_the_region_where_the_object_was_last_seen_not_the_largest():
    before, after, distance = _scene(landed_at=(60, 150), knocked_at=(150, 80))
    largest = detect_landing(before, after, distance, CAMERA)  # the paper's detector
    assert largest.detected and largest.pixel[0] > 130  # the knocked object
    followed = detect_landing(before, after, distance, CAMERA, near=_world(62, 148))
    assert followed.detected
    assert np.allclose(followed.pixel, [59.5, 149.5], atol=1.0)
    assert np.allclose(followed.position[:2], _world(59.5, 149.5)[:2], atol=1e-3)
    # last seen 6 cm short of where it came to rest (it slid on after the last look): found
    slid = detect_landing(before, after, distance, CAMERA, near=_world(60, 177))
    assert slid.detected and np.allclose(slid.pixel, [59.5, 149.5], atol=1.0)
    assert not detect_landing(before, after, distance, CAMERA, near=_world(60, 177), near_radius=0.05).detected
    # last seen out of every region's reach (it left the box): no landing, not the knocked one
    gone = detect_landing(before, after, distance, CAMERA, near=_world(5, 5))
    assert not gone.detected



def test_a_throw_whose_touch_down_was_not_seen_gets_no_landing_or_with_the_fallback_the_largest_region():
    before, after, distance = _scene(landed_at=(60, 150), knocked_at=(150, 80))
    unseen = TouchdownDetection(False, np.full(3, np.nan), float("nan"), 12)
    seen = TouchdownDetection(True, _world(60, 150), 0.2, 12)

    def follow():
        return _world(62, 148)

    assert np.allclose(landing_search(ThrowConfig(), seen, follow), _world(62, 148))  # followed
    assert landing_search(ThrowConfig(landing_follow=False), seen, follow) is None  # the paper's
    strict = landing_search(ThrowConfig(), unseen, follow)  # the default: no landing
    assert not detect_landing(before, after, distance, CAMERA, near=strict, before_distance=distance).detected
    fallback = landing_search(ThrowConfig(landing_fallback=True), unseen, follow)
    assert fallback is None  # the largest changed region
    largest = detect_landing(before, after, distance, CAMERA, near=fallback, before_distance=distance)
    assert largest.detected and largest.pixel[0] > 130
    # a dark object on the dark floor: only the depth changed, and the fallback still finds it
    dark_after = before.copy()
    closer = distance.copy()
    _square(closer, 60, 150, 6, FLOOR - 0.02)
    dark = detect_landing(before, dark_after, closer, CAMERA, near=fallback, before_distance=distance)
    assert dark.detected and np.allclose(dark.pixel, [59.5, 149.5], atol=1.0)

class _Burst:
    """Depth frames of an object that slides from one pixel to another and stops, beside a
    resting object that never moves."""

    def __init__(self, path):
        self.path = path  # frame index -> (u, v) of the moving object, None: out of view

    def __call__(self, i):
        frame = np.full((224, 224), FLOOR, np.float32)
        _square(frame, 180, 180, 6, FLOOR - 0.03)  # an earlier throw's object
        where = self.path(i)
        if where is not None:
            _square(frame, int(where[0]), int(where[1]), 4, FLOOR - 0.02)
        return frame


def test_the_burst_follows_the_object_to_where_it_rests():
    def sliding(i):  # from (60, 100) at frame 0 to (100, 100) at frame 80, then still
        return (60 + 40 * min(i, 80) / 80, 100)

    before = np.full((224, 224), FLOOR, np.float32)
    track = follow_to_rest(_Burst(sliding), 300, before, CAMERA, 0, _world(60, 100))
    assert track.settled
    assert np.linalg.norm(track.point[:2] - _world(100, 100)[:2]) < 0.005
    assert track.frames < 20  # it stops looking once the object is still


def test_an_object_that_leaves_the_view_is_followed_to_its_last_sighting():
    def leaving(i):  # slides toward the left edge and out of view at frame 60
        return (60 - i, 100) if i < 60 else None

    before = np.full((224, 224), FLOOR, np.float32)
    track = follow_to_rest(_Burst(leaving), 300, before, CAMERA, 0, _world(60, 100))
    assert not track.settled
    u, _ = CAMERA.project(track.point)
    assert u < 20  # near the edge it left by, not at the resting object


def _throw_burst(landing_xy, land_frame: int, dt: float = 0.002, standing_from: int = 5):
    """Depth frames of a ball (2 cm radius) falling onto the box floor at `landing_xy` at frame
    `land_frame` while moving 1 m/s in +y, beside an object 5 cm tall that came into view at
    frame `standing_from` (it tipped over from out of view) and then stands still: high above
    the floor, larger than the ball, but not flying."""
    floor_z = CAMERA.position[2] - FLOOR
    radius, g = 0.02, 9.81

    def frame(i):
        image = np.full((224, 224), FLOOR, np.float32)
        if i >= standing_from:
            _square(image, 70, 60, 8, FLOOR - 0.05)
        left = max(land_frame - i, 0) * dt  # time to the touch-down
        centre = np.array([landing_xy[0], landing_xy[1] - 1.0 * left, floor_z + radius + 0.5 * g * left ** 2])
        u, v = CAMERA.project(centre)
        if 4 <= u < 220 and 4 <= v < 220:
            _square(image, int(round(u)), int(round(v)), 4, CAMERA.position[2] - centre[2] - radius)
        return image

    return frame


@pytest.mark.parametrize("standing_from", [40, 60])  # before and after the ball flies in
def test_something_that_comes_into_view_once_while_the_burst_is_searched_is_not_the_flight(standing_from):
    """A region that appears high above the floor and then stays put (it tipped over from out of
    view) is a first sighting nothing follows: it is dropped and the ball is the flight. The
    detector used to stop at it (no touch-down) or join it to the ball (a touch-down 0.2 s early,
    0.2 m off)."""
    landing = (0.05, 0.72)
    frame = _throw_burst(landing, land_frame=160, standing_from=standing_from)
    before = np.full((224, 224), FLOOR, np.float32)
    touchdown = detect_touchdown(frame, 300, 0.002, before, CAMERA, first_frame=30)
    assert touchdown.detected
    assert np.linalg.norm(touchdown.position[:2] - np.asarray(landing)) < 0.015
    assert abs(touchdown.time - 160 * 0.002) < 0.01


def test_the_touchdown_is_the_object_that_flies_not_one_standing_still():
    landing = (0.05, 0.72)
    frame = _throw_burst(landing, land_frame=120)
    before = np.full((224, 224), FLOOR, np.float32)
    touchdown = detect_touchdown(frame, 300, 0.002, before, CAMERA, first_frame=30)
    assert touchdown.detected
    assert np.linalg.norm(touchdown.position[:2] - np.asarray(landing)) < 0.015
    assert abs(touchdown.time - 120 * 0.002) < 0.01
    # Taken for the thrown object, the standing one (nearer the camera than the floor by more
    # than in_flight, and larger) would never leave its own "curve": no touch-down at all.
    assert not detect_touchdown(frame, 300, 0.002, before, CAMERA, first_frame=30, min_step=0.0).detected
    # a search that would start after the burst's last frame finds nothing, and does not fail
    def burst(i):  # as the box camera's burst: frames 0 .. 299 only
        if not 0 <= i < 300:
            raise IndexError(i)
        return frame(i)

    assert not detect_touchdown(burst, 300, 0.002, before, CAMERA, first_frame=400).detected
