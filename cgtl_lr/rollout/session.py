"""One bin session: attempts from a freshly dropped bin until it is empty, the session's
attempt budget is spent, the grasps keep failing, the physics diverges, or the caller stops it.

Recording (one session = one dataset episode), online training (learn after each attempt) and
evaluation (rounds of a fixed number of attempts, refilling the bin) all run sessions here.
"""

from __future__ import annotations

from typing import Callable

from cgtl_lr.rollout.attempt import Attempt, run_attempt, session_object_ids


def run_session(env, policy, seed: int, *, max_attempts: int | None = None, capture: bool = False,
                on_attempt: Callable[[Attempt], bool | None] | None = None,
                max_failures_in_a_row: int = 0) -> list[Attempt]:
    """Reset `env` with `seed` and run `policy` until the session ends.

    `max_attempts` (default: the env's) also ends a session of a policy that keeps asking for
    impossible grasps, which the env does not count. `capture` also renders what a dataset
    frame holds beyond the measurements: the object segmentation before each grasp (truth) and
    the box camera's still view for attempts without a throw.
    `max_failures_in_a_row` (0: no limit) ends it after that many failed grasps in a row: an
    object flat against a bin wall or in a corner can be out of every grasp's reach, and the
    rest of the session would measure that bin state, not the policy (VPG restarts a scene that
    stopped changing the same way).
    `on_attempt(attempt)` runs after each attempt; returning True ends the session there.
    The last attempt of the returned list has `done` set.
    """
    base = env.unwrapped
    limit = max_attempts if max_attempts is not None else base.max_attempts
    observation, _ = env.reset(seed=seed)
    sim = base.sim
    object_ids = session_object_ids(sim)
    box_view = sim.renderer.landing_view(sim.data, with_depth=False) if capture else None
    attempts: list[Attempt] = []
    failed_in_a_row = 0
    while True:
        segmentation = sim.observe(with_segmentation=True).segmentation.copy() if capture else None
        attempt, observation, _, _ = run_attempt(env, policy, observation, object_ids=object_ids,
                                                 segmentation=segmentation)
        if capture:
            if attempt.landing_after is None:  # nothing thrown: the box looks as it did
                attempt.landing_before = attempt.landing_after = box_view
            box_view = attempt.landing_after
        failed_in_a_row = 0 if attempt.grasp_success or not attempt.valid else failed_in_a_row + 1
        if len(attempts) + 1 >= limit or 0 < max_failures_in_a_row <= failed_in_a_row:
            attempt.done = True
        attempts.append(attempt)
        stop = bool(on_attempt(attempt)) if on_attempt is not None else False
        if attempt.done or stop:
            attempt.done = True
            return attempts
