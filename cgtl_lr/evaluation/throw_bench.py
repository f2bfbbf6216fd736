"""The throw alone, measured: every grasp's throw replayed from the same pre-throw state with
each throw reference, and a speed sweep that finds the speeds that hit at all.

`run_throw_bench` makes `grasps` heuristic grasps (fixed seeds: bin session s is seeded s, the
grasp policy too), picks a target compartment for each (seeded), takes a snapshot of the cell
holding the object, and throws once per reference, restoring the snapshot before each:

- `ideal`: the drag-free speed (PE-AD at k = 0);
- `true_k`: PE-AD with the object's own calibrated k (simulator-only; the upper reference);
- `ltr`: PE-AD with ARE-Net's k at the grasped object (a trained ARE-Net);
- `ltr_mtc`: a trained CGTL policy's throw, LTR plus MTC-Net's compensation (greedy);
- `mtc_<name>`: each rival CGTL policy's throw the same way (`rivals`), each paired with
  `ltr_mtc` from the same state (`rivals` in the summary: grasps that only one of the two hits);
- `oracle`: a sweep of `sweep` speeds over 0.6-1.9x the drag-free speed; a hit if any hits;
- with `aim_beyond` > 0, `true_k_beyond` and `ltr_beyond`: the same two references aimed that far
  past the compartment's centre along the throw (CGTLConfig.aim_beyond), each paired with its
  centre-aimed throw from the same state (`paired`: grasps that only one of the two hits).

A hit is the object resting in the target compartment (the simulator's resting place). With
`box_offset` the box stands that far from its place (the splits' new position is (0, 0.1)). Each
throw also measures the touch-down detector: its distance from the centre of mass at the true
first contact, and k-bar from it against k-bar from that true point (same PE-AD label).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cgtl_lr.physics import held_release, release_speed
from cgtl_lr.policies.scripted import HeuristicPolicy
from cgtl_lr.rollout.hindsight import throw_labels
from cgtl_lr.sim.calibration import calibrated_k
from cgtl_lr.sim.config import SceneConfig
from cgtl_lr.sim.simulator import GraspThrowSimulator

REFERENCES = ("ideal", "true_k", "ltr", "ltr_mtc")
SWEEP = (0.6, 1.9)  # x the drag-free speed


@dataclass
class ThrowBenchConfig:
    grasps: int = 90
    objects: str = "seen"
    sweep: int = 27  # speeds of the oracle sweep (0.05x apart over 0.6-1.9x)
    seed: int = 0
    max_attempts_per_session: int = 12
    # every reference from where the held object's centre leaves (cgtl_lr/physics/lever.py);
    # False: from the tool point, as the paper's
    lever: bool = True
    aim_beyond: float = 0.0  # m past the compartment's centre: also throw true_k and ltr aimed there
    elevation_deg: float | None = None  # the throw's release elevation (ThrowConfig's when None)
    box_offset: tuple[float, float] = (0.0, 0.0)  # m, the box moved from its place (SceneConfig.box_offset)


@dataclass
class GraspRecord:
    object_name: str
    mass: float
    target_compartment: int
    ideal_speed: float
    speeds: dict = field(default_factory=dict)  # reference -> commanded speed
    hits: dict = field(default_factory=dict)  # reference -> hit
    sweep_speeds: list = field(default_factory=list)
    sweep_hits: list = field(default_factory=list)
    throw_values: list = field(default_factory=list)  # MTC-Net's Q_t (K,) at the grasp, ltr_mtc only
    touchdown_errors: list = field(default_factory=list)  # m, per throw with a box first contact
    label_k_errors: list = field(default_factory=list)  # N s/m, same throws


def _box_first_contact(sim: GraspThrowSimulator, throw) -> bool:
    """The object's first contact after the release was with the box (not the bench, the bin)."""
    com = np.asarray(throw.truth.get("com_at_first_contact", np.full(3, np.nan)), float)
    box = sim.config.box
    return bool(np.all(np.isfinite(com)) and com[2] < box.floor_z + box.wall_height + 0.05)


def _measure_touchdown(sim, throw, mass: float, angle: float, record: GraspRecord) -> None:
    if not (throw.touchdown.detected and _box_first_contact(sim, throw)):
        return
    true = np.asarray(throw.truth["com_at_first_contact"], float)
    points = np.stack([throw.touchdown.position, true])
    labels = throw_labels(np.full(2, throw.executed_speed), np.stack([throw.release_position] * 2),
                          np.full(2, angle), np.full(2, mass), points, np.stack([throw.target] * 2))
    record.touchdown_errors.append(float(np.linalg.norm(points[0] - points[1])))
    k = labels.k_bar
    record.label_k_errors.append(float(abs(k[0] - k[1])) if np.all(np.isfinite(k)) else math.inf)


def run_throw_bench(cfg: ThrowBenchConfig, ltr=None, cgtl=None, progress=None, rivals: dict | None = None) -> dict:
    """Replay every grasp's throw with each reference (`ltr`: a LearnedThrowReference, `cgtl`:
    a CGTL-family policy with MTC-Net, `rivals`: {name: another such policy}; a reference
    without its model is skipped)."""
    rivals = rivals or {}
    scene = SceneConfig(objects=cfg.objects, box_offset=tuple(cfg.box_offset))
    if cfg.elevation_deg is not None:
        scene.throw.elevation_deg = cfg.elevation_deg
    sim = GraspThrowSimulator(scene)
    rng = np.random.default_rng([cfg.seed, 7])
    records: list[GraspRecord] = []
    session = 0
    while len(records) < cfg.grasps:
        sim.reset(seed=cfg.seed + session)
        policy = HeuristicPolicy(seed=cfg.seed + session)
        session += 1
        for _ in range(cfg.max_attempts_per_session):
            if len(records) >= cfg.grasps or sim.bin_empty:
                break
            before = sim.observe()
            choice = policy.choose_grasp(before.height)
            grasp = sim.grasp(choice.pixel, choice.rotation)
            if not grasp.success:
                continue
            records.append(_throw_every_way(sim, cfg, rng, before, choice, grasp, ltr, cgtl, rivals))
            if progress:
                progress(len(records), records[-1])
    return summarize(records, cfg, ltr is not None, cgtl is not None, list(rivals))


def _throw_every_way(sim, cfg, rng, before, choice, grasp, ltr, cgtl, rivals) -> GraspRecord:
    compartment = int(rng.integers(sim.cell.box.num_compartments))
    target = sim.compartment_target(compartment)
    geo = sim.throw_geometry(target)
    tool_angle = geo["elevation"]
    if cfg.lever:
        geo = dict(geo, **sim.release_lever(target, grasp.held_offset))

    def flight(beyond: float) -> tuple:
        """(distance, height, elevation, speed factor) of the held object's flight, aimed `beyond` past the centre."""
        d, h, a = geo["distance"] + beyond, geo["height"], tool_angle
        return held_release(d, h, a, geo["lever_offset"], geo["lever_velocity"]) if cfg.lever else (d, h, a, 1.0)

    d, h, a, f = flight(0.0)
    mass = float(grasp.mass)
    held = grasp.truth.get("held_object", -1)
    k_true = calibrated_k(sim.cell.objects[held], sim.config)
    ideal = float(release_speed(d, h, 1.0, 0.0, a)) / f
    speeds = {"ideal": ideal, "true_k": float(release_speed(d, h, max(mass, 1e-3), k_true, a)) / f}
    observation = {"color": before.color, "depth": before.height[..., None].astype(np.float32),
                   "target": target.astype(np.float32), "mass": np.array([mass], np.float32),
                   "grasp_mask": grasp.object_mask}
    if ltr is not None:
        speeds["ltr"] = float(ltr.reference(observation, mass, choice.pixel, {"distance": d, "height": h, "elevation": a},
                                            mask=grasp.object_mask).speed) / f
    if cfg.aim_beyond:
        db, hb, ab, fb = flight(cfg.aim_beyond)
        speeds["true_k_beyond"] = float(release_speed(db, hb, max(mass, 1e-3), k_true, ab)) / fb
        if ltr is not None:
            speeds["ltr_beyond"] = float(ltr.reference(observation, mass, choice.pixel,
                                                       {"distance": db, "height": hb, "elevation": ab},
                                                       mask=grasp.object_mask).speed) / fb
    if cgtl is not None:
        cgtl.reset(cfg.seed)
        speeds["ltr_mtc"] = float(cgtl.choose_throw(observation, choice, geo).speed)
    for name, rival in rivals.items():
        rival.reset(cfg.seed)
        speeds[f"mtc_{name}"] = float(rival.choose_throw(observation, choice, geo).speed)
    record = GraspRecord(grasp.truth.get("object_name", ""), mass, compartment, ideal)
    if cgtl is not None:
        record.throw_values = [float(q) for q in cgtl.throw_values(observation, choice)]
    snapshot = sim.snapshot()

    def throw(speed: float) -> bool:
        sim.restore(snapshot)
        if not math.isfinite(speed):
            return False
        result = sim.throw(target, speed, compartment)
        _measure_touchdown(sim, result, mass, tool_angle, record)
        return int(result.truth.get("rest_compartment", -1)) == compartment

    for name, speed in speeds.items():
        record.speeds[name] = speed
        record.hits[name] = throw(speed)
    record.sweep_speeds = [float(ideal * f) for f in np.linspace(*SWEEP, cfg.sweep)]
    record.sweep_hits = [throw(v) for v in record.sweep_speeds]
    sim.restore(snapshot)
    return record


def hit_window(record: GraspRecord) -> tuple[float, float] | None:
    """The widest run of consecutive hitting sweep speeds (lo, hi) [m/s], None if none hits."""
    best, start = None, None
    speeds, hits = record.sweep_speeds, record.sweep_hits + [False]
    for i, hit in enumerate(hits):
        if hit and start is None:
            start = i
        if not hit and start is not None:
            if best is None or i - 1 - start > best[1] - best[0]:
                best = (start, i - 1)
            start = None
    return None if best is None else (speeds[best[0]], speeds[best[1]])


def summarize(records: list[GraspRecord], cfg: ThrowBenchConfig, has_ltr: bool, has_cgtl: bool,
              rivals: list[str] = ()) -> dict:
    def tsr(name: str):
        rows = [r.hits[name] for r in records if name in r.hits]
        return float(np.mean(rows)) if rows else None

    errors = [e for r in records for e in r.touchdown_errors]
    k_errors = [e for r in records for e in r.label_k_errors]
    windows = [hit_window(r) for r in records]
    widths = [hi - lo for w in windows if w for lo, hi in [w]]
    out = {
        "grasps": len(records), "objects": cfg.objects, "seed": cfg.seed,
        "ideal_tsr": tsr("ideal"), "true_k_tsr": tsr("true_k"),
        "ltr_tsr": tsr("ltr") if has_ltr else None, "ltr_mtc_tsr": tsr("ltr_mtc") if has_cgtl else None,
        "oracle_tsr": float(np.mean([any(r.sweep_hits) for r in records])) if records else None,
        "aim_beyond": cfg.aim_beyond,
        **({f"{n}_beyond_tsr": tsr(f"{n}_beyond") for n in ("true_k", "ltr")} if cfg.aim_beyond else {}),
        "paired": {n: {"only_beyond": sum(r.hits[f"{n}_beyond"] and not r.hits[n] for r in records),
                       "only_centre": sum(r.hits[n] and not r.hits[f"{n}_beyond"] for r in records)}
                   for n in ("true_k", "ltr") if cfg.aim_beyond and any(f"{n}_beyond" in r.hits for r in records)},
        "rivals": {n: {"tsr": tsr(f"mtc_{n}"),
                       "only_this": sum(r.hits[f"mtc_{n}"] and not r.hits.get("ltr_mtc", False) for r in records),
                       "only_ltr_mtc": sum(r.hits.get("ltr_mtc", False) and not r.hits[f"mtc_{n}"] for r in records)}
                   for n in rivals},
        "box_offset": list(cfg.box_offset),
        "touchdown_error_median_m": float(np.median(errors)) if errors else None,
        "touchdown_throws": len(errors),
        "label_k_error_p80": float(np.percentile(k_errors, 80)) if k_errors else None,
        "label_k_within_0_01": float(np.mean(np.asarray(k_errors) < 0.01)) if k_errors else None,
        "hit_window_median_m_s": float(np.median(widths)) if widths else None,
        "per_grasp": [{"object": r.object_name, "mass": r.mass, "target": r.target_compartment,
                       "ideal_speed": r.ideal_speed, "speeds": r.speeds, "hits": r.hits,
                       "window": hit_window(r), "sweep_speeds": r.sweep_speeds,
                       "sweep_hits": r.sweep_hits, "throw_values": r.throw_values} for r in records],
    }
    per_object: dict = {}
    for r in records:
        row = per_object.setdefault(r.object_name, {"grasps": 0, **{n: 0 for n in (*REFERENCES, "oracle")}})
        row["grasps"] += 1
        for name, hit in r.hits.items():
            row[name] = row.get(name, 0) + int(hit)
        row["oracle"] += int(any(r.sweep_hits))
    out["per_object"] = per_object
    return out
