"""`league-ms bench perception`: AprilTag perception on a hard rendered bench, or by distance.

`--suite bench` (the default) renders the situations a real table gives
(`league_ms.bench.perception_scenes`): 4 cm cubes wearing the tags of a real config
(configs/real/stack_three_at_target.yaml: a 3 cm top tag, 2.4 cm side tags), alone, in two-cube
stacks whose upper cube overhangs and turns, and in stacks partly hidden by a floating plate (an
arm link passing); random table position (+-0.1 m), yaw, cube colour and lighting (ambient, one
directional light casting shadows); seen by wide cameras (1280x720 at fovy 58, 1920x1080 at fovy
69) from 25 and 60 degrees of elevation at 0.55 and 0.85 m. Each rendered frame is then degraded
by every condition (sensor noise, motion blur in a random direction) and run through
`Perceiver.observe` with the config's detector, fusion and support settings (its camera replaced
by the rendered one). Rendered frames are cached under `--cache`; re-running with other
perception settings reuses them.

Per condition it reports: the found rate over *eligible* object-frames (some tag of the object
is fully visible - ray-cast against every box of the scene - inside the image and its shortest
projected edge is >= `eligible_px`), pose error percentiles of every accepted per-frame estimate
(single-tag ones included), estimates beyond the 5 mm / 2 deg bound, wrong poses (beyond the
temporal filter's outlier gates, 1 cm / 5 deg, or an estimate of a cube that is not in the
scene) and the time of `observe` per frame (wall and process CPU time, one detector thread,
OpenCV limited to one thread; CPU time median and p90 per camera); then which of issue 20's
targets a condition misses.

`--suite distance` (`league_ms.bench.perception_distance`) is the older, easier benchmark: one
5 cm cube with 4 cm tags at 45 degrees elevation, pose error and time by distance and quad
decimation.
"""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray
from rich.progress import Progress

from league_ms.bench.perception_distance import distance_suite
from league_ms.bench.perception_scenes import (
    BOUND_DEG,
    BOUND_MM,
    WRONG_DEG,
    WRONG_MM,
    View,
    boxes,
    camera_K,
    conditions,
    degrade,
    render_bench,
    tag_views,
)
from league_ms.bench.tables import markdown_table, report_table
from league_ms.perception.camera import CameraModel
from league_ms.perception.config import load_perception_config
from league_ms.perception.geometry import pose_distance
from league_ms.perception.objects import ObjectSpec
from league_ms.perception.pipeline import Perceiver


@dataclass
class BenchPerceptionConfig:
    """AprilTag perception on rendered frames: found rate, pose error, wrong poses, time."""

    suite: Literal["bench", "distance"] = "bench"
    """bench: the hard bench (real tag sizes, stacks, occlusion, blur, noise, lighting);
    distance: one cube with 4 cm tags, error and time by distance and decimation"""
    config: str = "configs/real/stack_three_at_target.yaml"
    """bench: perception YAML whose detector, fusion, filter and support settings are measured
    and whose `objects` give the cubes' tags (its camera is replaced by the bench cameras)"""
    cubes: tuple[str, str] = ("cube1", "cube2")
    """bench: objects of `config` used as the lower and the upper cube"""
    cameras: tuple[tuple[int, int, float], ...] = ((1280, 720, 58.0), (1920, 1080, 69.0))
    """bench: (width, height, fovy deg) of each camera"""
    elevations_deg: tuple[float, ...] = (25.0, 60.0)
    """bench: camera elevation above the table plane"""
    view_distances: tuple[float, ...] = (0.55, 0.85)
    """bench: camera distance from the workspace centre, metres"""
    kinds: tuple[str, ...] = ("single", "stack", "occluded")
    """bench: scene kinds (single cube; two-cube stack with overhang; stack behind a plate)"""
    scenes: int = 10
    """scenes per view (bench: per camera x elevation x distance x kind; distance: per
    distance)"""
    noise_sigma: float = 3.0
    """bench: grey levels of sensor noise added to the blurred conditions"""
    eligible_px: float = 16.0
    """bench: an object counts as findable when a fully visible tag spans this many pixels
    (shortest projected edge of its black square)"""
    cache: str = "build/bench_perception"
    """bench: folder of the rendered-frame cache (git-ignored)"""
    records: str | None = None
    """bench: if set, write one JSON line per object-frame-condition here"""
    max_frames: int | None = None
    """bench: evaluate only the first N cached frames (quick checks)"""
    distances: tuple[float, ...] = (0.4, 0.7, 1.0)
    """distance: camera-to-cube distances, metres"""
    resolutions: tuple[tuple[int, int], ...] = ((640, 480), (1280, 720))
    """distance: (width, height) of the cameras; all share `fovy_deg`"""
    fovy_deg: float = 45.0
    """distance: vertical field of view of every camera"""
    decimations: tuple[float, ...] = (1.0, 2.0)
    """distance: libapriltag quad_decimate values measured"""
    refine_corners: bool = True
    """distance: use the blur-robust corner refinement (league_ms.perception.corners)"""
    tag_size: float = 0.04
    """distance: black-square edge of the tags, metres"""
    resting: bool = True
    """distance: the cube rests on the table (fit over x, y, yaw like the real configs' cubes);
    off: free 6-DoF estimates, which the pose-uncertainty gate refuses when far"""
    repeats: int = 3
    """distance: timed `observe` calls per frame (the table reports the median)"""
    supersample: int = 2
    """render oversampling (anti-aliasing)"""
    seed: int = 0
    """seeds scenes, views, lighting and degradations"""
    out: str | None = None
    """if set, also write the tables as markdown to this path"""


def evaluate_frame(
    perceiver: Perceiver,
    image: NDArray[np.uint8],
    scene: dict,
    specs: Sequence[ObjectSpec],
    eligible_px: float,
) -> tuple[list[dict], float, float]:
    """Observe one degraded frame; one record per cube of the config, and (wall, cpu) ms."""
    t0, c0 = time.perf_counter(), time.process_time()
    frame = perceiver.observe(image)
    wall, cpu = 1000 * (time.perf_counter() - t0), 1000 * (time.process_time() - c0)
    view = View(**scene["view"])
    T_cam = np.asarray(scene["camera"])
    scene_boxes = boxes(scene)
    K = camera_K(view)
    records = []
    for role, spec in zip(("lower", "upper"), specs, strict=True):
        rec: dict = {"object": spec.name, "present": role in scene["objects"]}
        rec["role"] = {
            ("single", "lower"): "single",
            ("stack", "lower"): "stack lower",
            ("stack", "upper"): "stack upper",
            ("occluded", "lower"): "occluded lower",
            ("occluded", "upper"): "occluded upper",
        }.get((scene["kind"], role), "absent")
        obs = frame.objects.get(spec.name)
        rec["found"] = obs is not None
        miss = frame.missing.get(spec.name)
        if miss is not None:
            rec["miss"], rec["why"] = miss.status.name, miss.message
            rec["rejected"] = sorted(
                {r.reason.name for r in frame.detections.rejected if r.tag_id in spec.tag_ids}
            )
        if rec["present"]:
            T_true = np.asarray(scene["objects"][role])
            views = tag_views(T_cam, K, (view.width, view.height), T_true, spec, scene_boxes)
            usable = [v.side_px for v in views if v.visible]
            rec["best_side_px"] = max(usable, default=0.0)
            rec["eligible"] = rec["best_side_px"] >= eligible_px
        else:
            rec["best_side_px"], rec["eligible"] = 0.0, False
        if obs is not None:
            rec["tags"] = list(obs.tag_ids)
            rec["tag_features"] = _features(frame.detections.detections, obs.tag_ids)
            if rec["present"]:
                dt, dr = pose_distance(obs.T_base_obj, T_true)
                rec["pos_mm"], rec["rot_deg"] = 1000 * dt, dr
            else:
                rec["pos_mm"], rec["rot_deg"] = float("inf"), float("inf")
            for key in ("support", "position_std", "rotation_std_deg"):
                value = getattr(obs, key, None)
                if value is not None:
                    rec[key] = value if not hasattr(value, "value") else value.value
        records.append(rec)
    return records, wall, cpu


def _features(detections, tag_ids: Sequence[int]) -> list[dict]:
    """What the gates saw of each tag an estimate used."""
    return [
        {
            "id": d.tag_id,
            "side_px": round(d.side_px, 2),
            "blur_cells": round(d.blur_cells, 3),
            "blur_px": round(d.blur_px, 3),
            "contrast_ratio": round(d.contrast_ratio, 3),
            "margin": round(d.decision_margin, 1),
            "hamming": d.hamming,
            "ambiguity": round(min(d.ambiguity_ratio, 1e6), 2),
        }
        for d in detections
        if d.tag_id in tag_ids
    ]


def _percentile(values: Sequence[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if len(values) else None


def summarise(records: Sequence[dict], key: str | None = None) -> list[dict]:
    """Table rows (one per value of `key`, or one overall) from evaluation records."""
    groups: dict[object, list[dict]] = {}
    for r in records:
        groups.setdefault(r[key] if key else "all", []).append(r)
    rows = []
    for name, rs in groups.items():
        objs = [r for r in rs if "object" in r]
        present = [r for r in objs if r["present"]]
        eligible = [r for r in present if r["eligible"]]
        found_el = sum(r["found"] for r in eligible)
        accepted = [r for r in objs if r["found"]]
        pos = [r["pos_mm"] for r in accepted if r["present"]]
        rot = [r["rot_deg"] for r in accepted if r["present"]]
        single = [r for r in accepted if len(r["tags"]) == 1 and r["present"]]
        over = sum(
            r["pos_mm"] > BOUND_MM or r["rot_deg"] > BOUND_DEG for r in accepted if r["present"]
        )
        wrong = sum(r["pos_mm"] > WRONG_MM or r["rot_deg"] > WRONG_DEG for r in accepted)
        frames = [r for r in rs if "ms" in r]
        ms = {
            cam: [r["ms"] for r in frames if r["camera"] == cam]
            for cam in sorted({r["camera"] for r in frames})
        }
        cpu = {
            cam: [r["cpu_ms"] for r in frames if r["camera"] == cam]
            for cam in sorted({r["camera"] for r in frames})
        }
        row = {
            "group": str(name),
            "frames": len(frames),
            "eligible": len(eligible),
            "found_eligible": f"{found_el}/{len(eligible)}",
            "found_pct": 100.0 * found_el / len(eligible) if eligible else None,
            "found_present": f"{sum(r['found'] for r in present)}/{len(present)}",
            "single_tag": len(single),
            "pos_p50": _percentile(pos, 50),
            "pos_p95": _percentile(pos, 95),
            "pos_max": max(pos, default=None),
            "rot_p50": _percentile(rot, 50),
            "rot_p95": _percentile(rot, 95),
            "rot_max": max(rot, default=None),
            "single_pos_max": max((r["pos_mm"] for r in single), default=None),
            "single_rot_max": max((r["rot_deg"] for r in single), default=None),
            "over_bound": over,
            "wrong": wrong,
        }
        for cam in ("1280x720", "1920x1080"):
            row[f"ms_{cam}"] = statistics.median(ms[cam]) if ms.get(cam) else None
            row[f"cpu_{cam}"] = statistics.median(cpu[cam]) if cpu.get(cam) else None
            row[f"cpu_p90_{cam}"] = _percentile(cpu.get(cam, []), 90)
        rows.append(row)
    return rows


CONDITION_COLUMNS = {
    "group": "condition",
    "frames": "frames",
    "found_eligible": "found / eligible",
    "found_pct": "found %",
    "found_present": "found / present",
    "single_tag": "1-tag poses",
    "pos_p50": "pos mm p50",
    "pos_p95": "p95",
    "pos_max": "max",
    "rot_p50": "rot deg p50",
    "rot_p95": "p95",
    "rot_max": "max",
    "single_pos_max": "1-tag mm max",
    "single_rot_max": "1-tag deg max",
    "over_bound": "> 5 mm/2 deg",
    "wrong": "wrong",
    "ms_1280x720": "ms 720p",
    "cpu_1280x720": "cpu ms 720p",
    "cpu_p90_1280x720": "p90",
    "ms_1920x1080": "ms 1080p",
    "cpu_1920x1080": "cpu ms 1080p",
    "cpu_p90_1920x1080": "p90",
}
GROUP_COLUMNS = {
    "group": "group",
    "found_eligible": "found / eligible",
    "found_pct": "found %",
    "found_present": "found / present",
    "single_tag": "1-tag poses",
    "pos_p95": "pos mm p95",
    "pos_max": "pos mm max",
    "rot_max": "rot deg max",
    "over_bound": "> 5 mm/2 deg",
    "wrong": "wrong",
}


def _evaluate(cfg: BenchPerceptionConfig) -> tuple[list[dict], int]:
    """Every (frame, condition) of the bench through `Perceiver.observe`: the records and the
    number of scenes."""
    base = load_perception_config(cfg.config)
    specs = [base.object(n) for n in cfg.cubes]
    base = replace(base, objects=tuple(specs), drawers=())
    cv2.setNumThreads(1)  # one core: OpenCV's own worker threads would hide the cost
    conds = conditions(cfg.noise_sigma)
    records: list[dict] = []
    with Progress(transient=True) as progress:
        folder, scenes = render_bench(cfg, specs, progress)
        if cfg.max_frames is not None:
            scenes = scenes[: cfg.max_frames]
        task = progress.add_task("observe", total=len(scenes))
        for index, scene in enumerate(scenes):
            view = View(**scene["view"])
            camera = CameraModel(
                view.width, view.height, camera_K(view), np.zeros(0), np.asarray(scene["camera"])
            )
            perceiver = Perceiver(replace(base, camera=camera))
            clean = cv2.cvtColor(cv2.imread(str(folder / scene["image"])), cv2.COLOR_BGR2RGB)
            perceiver.observe(clean)  # untimed: a fresh detector's first call allocates
            for k, cond in enumerate(conds):
                rng = np.random.default_rng([cfg.seed, index, k])
                image = degrade(clean, cond, rng)
                recs, wall, cpu = evaluate_frame(perceiver, image, scene, specs, cfg.eligible_px)
                common = {
                    "frame": index,
                    "condition": cond.name,
                    "kind": scene["kind"],
                    "camera": view.camera,
                    "view": view.label,
                }
                records.append(common | {"ms": wall, "cpu_ms": cpu})
                records += [common | r for r in recs]
            progress.advance(task)
    return records, len(scenes)


TARGET_FOUND_PCT, TARGET_CPU_MS = 90.0, 15.0
"""Issue 20's targets: found in >= 90 % of eligible object-frames, <= 15 ms CPU per 1280x720
frame (with every accepted estimate within BOUND_MM / BOUND_DEG and no wrong pose)."""


def target_notes(rows: Sequence[dict]) -> list[str]:
    """One line per condition that misses a target, naming the numbers (empty: all met)."""
    notes = []
    for r in rows:
        misses = []
        if r["found_pct"] is not None and r["found_pct"] < TARGET_FOUND_PCT:
            misses.append(f"found {r['found_pct']:.1f} % < {TARGET_FOUND_PCT:g} %")
        if r["over_bound"]:
            misses.append(
                f"{r['over_bound']} estimate(s) beyond {BOUND_MM:g} mm / {BOUND_DEG:g} deg"
            )
        if r["wrong"]:
            misses.append(f"{r['wrong']} wrong pose(s)")
        cpu = r.get("cpu_1280x720")
        if cpu is not None and cpu > TARGET_CPU_MS:
            misses.append(f"{cpu:.1f} ms CPU per 1280x720 frame > {TARGET_CPU_MS:g}")
        if misses:
            notes.append(f"{r['group']}: " + "; ".join(misses))
    return notes


def _bench_suite(cfg: BenchPerceptionConfig) -> dict[str, list[dict]]:
    if cfg.scenes < 1:
        raise ValueError(f"bench perception: scenes must be >= 1, got {cfg.scenes}")
    records, n_scenes = _evaluate(cfg)
    if cfg.records is not None:
        path = Path(cfg.records)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("".join(json.dumps(r) + "\n" for r in records))
    by_cond = summarise(records, "condition")
    for r in records:
        if "role" in r:
            r["condition_role"] = f"{r['condition']}: {r['role']}"
            r["condition_view"] = f"{r['condition']}: {r['view']}"
    by_role = summarise(
        [r for r in records if r.get("role", "absent") != "absent"], "condition_role"
    )
    by_view = summarise([r for r in records if "role" in r], "condition_view")
    absent = summarise([r for r in records if r.get("role") == "absent"], "condition")
    ghosts = sum(row["wrong"] for row in absent)
    title = (
        f"bench perception: {n_scenes} rendered scenes x {len(by_cond)} conditions "
        f"({cfg.config}, seed {cfg.seed}); eligible: a fully visible tag >= {cfg.eligible_px:g} "
        f"px; wrong: > {WRONG_MM:g} mm / {WRONG_DEG:g} deg; {ghosts} pose(s) of absent cubes"
    )
    notes = target_notes(by_cond)
    verdict = "targets: " + ("all met" if not notes else "missed - " + " | ".join(notes))
    report_table(by_cond, CONDITION_COLUMNS, title, left=("group",), min_width=200)
    print(verdict)
    report_table(by_role, GROUP_COLUMNS, "by condition and cube role", ("group",), 160)
    report_table(by_view, GROUP_COLUMNS, "by condition and view", ("group",), 160)
    if cfg.out is not None:
        out = Path(cfg.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(
            f"{title}\n\n"
            + markdown_table(by_cond, CONDITION_COLUMNS)
            + f"\n{verdict}\n\n"
            + markdown_table(by_role, GROUP_COLUMNS)
            + "\n"
            + markdown_table(by_view, GROUP_COLUMNS)
        )
    return {"conditions": by_cond, "roles": by_role, "views": by_view, "notes": notes}


def main(cfg: BenchPerceptionConfig) -> dict[str, list[dict]]:
    """Run the chosen suite; print its tables, optionally write them as markdown."""
    if cfg.suite == "distance":
        return distance_suite(cfg)
    return _bench_suite(cfg)


if __name__ == "__main__":
    import tyro

    main(tyro.cli(BenchPerceptionConfig))
