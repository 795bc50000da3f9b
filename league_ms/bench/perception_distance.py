"""`league-ms bench perception --suite distance`: the older, easier benchmark.

One 5 cm cube with 4 cm tags on three faces at 45 degrees elevation, rendered by SAPIEN: pose
error and `observe` time by camera distance, resolution and libapriltag quad decimation. The
cube rests on the table (`--resting`, as the real configs' cubes do); `--no-resting` measures
free 6-DoF estimates, which the pose-uncertainty gate refuses when the tags are small.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from rich.progress import Progress

from league_ms.bench.tables import markdown_table, report_table
from league_ms.perception.config import PerceptionConfig
from league_ms.perception.detector import DetectorConfig
from league_ms.perception.filtering import FilterConfig
from league_ms.perception.geometry import look_at, make_transform, pose_distance, rot_x, rot_z
from league_ms.perception.objects import ObjectSpec, TagMount
from league_ms.perception.pipeline import Perceiver
from league_ms.perception.render import TagScene
from league_ms.perception.support import RestingSpec

if TYPE_CHECKING:
    from league_ms.bench.perception import BenchPerceptionConfig

DISTANCE_CUBE_HALF = 0.025


def _cube(tag_size: float, resting: bool) -> ObjectSpec:
    h = DISTANCE_CUBE_HALF + 2e-4
    c = DISTANCE_CUBE_HALF
    return ObjectSpec(
        "cube",
        (
            TagMount(0, tag_size, make_transform(np.eye(3), [0, 0, h])),
            TagMount(1, tag_size, make_transform(rot_z(np.pi / 2) @ rot_x(np.pi / 2), [h, 0, 0])),
            TagMount(2, tag_size, make_transform(rot_x(np.pi / 2), [0, -h, 0])),
        ),
        RestingSpec(-c, c, (c, c)) if resting else None,
    )


def _stats(values: list[float]) -> tuple[float | None, float | None, float | None]:
    if not values:
        return None, None, None
    a = np.asarray(values)
    return float(np.median(a)), float(np.percentile(a, 90)), float(a.max())


TIMING_COLUMNS = {
    "resolution": "resolution",
    "decimate": "decimate",
    "frames": "frames",
    "ms_median": "ms median",
    "ms_p90": "ms p90",
}
ERROR_COLUMNS = {
    "resolution": "resolution",
    "decimate": "decimate",
    "distance": "distance m",
    "found": "cube found",
    "tags_per_frame": "tags/frame",
    "pos_med": "pos mm med",
    "pos_p90": "pos mm p90",
    "pos_max": "pos mm max",
    "rot_med": "rot deg med",
    "rot_p90": "rot deg p90",
    "rot_max": "rot deg max",
    "tag_pos_med": "1-tag mm med",
    "tag_pos_max": "1-tag mm max",
}


Key = tuple[str, float]
"""(camera name, quad decimation)."""


def _setup(cfg: BenchPerceptionConfig) -> tuple[TagScene, ObjectSpec, dict[Key, Perceiver]]:
    spec = _cube(cfg.tag_size, cfg.resting)
    scene = TagScene()
    scene.add_box("cube", [DISTANCE_CUBE_HALF] * 3, (0.8, 0.3, 0.2), spec.tags)
    perceivers: dict[Key, Perceiver] = {}
    for w, h in cfg.resolutions:
        name = f"{w}x{h}"
        scene.add_camera(name, w, h, cfg.fovy_deg, supersample=cfg.supersample)
        for dec in cfg.decimations:
            pc = PerceptionConfig(
                camera=scene.camera_model(name),
                objects=(spec,),
                detector=DetectorConfig(quad_decimate=dec, refine_corners=cfg.refine_corners),
                filter=FilterConfig(window=1, min_observations=1),
            )
            perceivers[(name, dec)] = Perceiver(pc)
    return scene, spec, perceivers


def _sample(rng: np.random.Generator, dist: float) -> tuple[np.ndarray, np.ndarray]:
    """A cube pose near the origin and a camera pose `dist` from it, 45 deg up."""
    yaw = rng.uniform(-np.pi, np.pi)
    T_obj = make_transform(
        rot_z(yaw), [rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), DISTANCE_CUBE_HALF]
    )
    az = rng.uniform(-np.pi, np.pi)
    target = T_obj[:3, 3]
    c = np.cos(np.pi / 4)
    eye = target + dist * np.array([np.cos(az) * c, np.sin(az) * c, np.sin(np.pi / 4)])
    return T_obj, look_at(eye, target)


def _observe(p: Perceiver, image, repeats: int, times: list[float], T_obj, spec, e: dict) -> None:
    """Time `repeats` observe calls of one image; add its errors to `e`."""
    for _ in range(repeats):
        t0 = time.perf_counter()
        frame = p.observe(image)
        times.append(time.perf_counter() - t0)
    e["tags"] += len(frame.detections.detections)
    if "cube" in frame.objects:
        dt, dr = pose_distance(frame.objects["cube"].T_base_obj, T_obj)
        e["pos"].append(1000 * dt)
        e["rot"].append(dr)
        e["found"] += 1
    top = frame.detections.by_id.get(0)
    if top is not None:
        T_tag = p.config.camera.T_base_cam @ top.T_cam_tag
        e["tag"].append(1000 * pose_distance(T_tag, T_obj @ spec.tags[0].T_obj_tag)[0])


def _rows(cfg: BenchPerceptionConfig, times: dict, errs: dict) -> tuple[list[dict], list[dict]]:
    timing_rows = []
    for (name, dec), ts in times.items():
        ms = [1000 * t for t in ts]
        timing_rows.append(
            {
                "resolution": name,
                "decimate": dec,
                "frames": len(ms) // cfg.repeats,
                "ms_median": statistics.median(ms),
                "ms_p90": float(np.percentile(ms, 90)),
            }
        )
    error_rows = []
    for (name, dec, dist), e in errs.items():
        pm, p90, pmax = _stats(e["pos"])
        rm, r90, rmax = _stats(e["rot"])
        tm, _, tmax = _stats(e["tag"])
        error_rows.append(
            {
                "resolution": name,
                "decimate": dec,
                "distance": dist,
                "found": f"{e['found']}/{cfg.scenes}",
                "tags_per_frame": e["tags"] / cfg.scenes,
                "pos_med": pm,
                "pos_p90": p90,
                "pos_max": pmax,
                "rot_med": rm,
                "rot_p90": r90,
                "rot_max": rmax,
                "tag_pos_med": tm,
                "tag_pos_max": tmax,
            }
        )
    return timing_rows, error_rows


def distance_suite(cfg: BenchPerceptionConfig) -> dict[str, list[dict]]:
    """Error and time by distance, resolution and decimation; prints (and writes) the tables."""
    if cfg.scenes < 1 or cfg.repeats < 1:
        raise ValueError(f"scenes and repeats must be >= 1, got {cfg.scenes}, {cfg.repeats}")
    rng = np.random.default_rng(cfg.seed)
    scene, spec, perceivers = _setup(cfg)
    names = list(dict.fromkeys(name for name, _ in perceivers))
    times: dict[Key, list[float]] = {k: [] for k in perceivers}
    errs: dict[tuple[str, float, float], dict] = {}
    with Progress(transient=True) as progress:
        bar = progress.add_task("bench perception", total=len(cfg.distances) * cfg.scenes)
        for dist in cfg.distances:
            for _ in range(cfg.scenes):
                T_obj, T_cam = _sample(rng, dist)
                scene.set_pose("cube", T_obj)
                for name in names:
                    scene.set_camera_pose(name, T_cam)
                    image = scene.render(name)
                    for dec in cfg.decimations:
                        p = perceivers[(name, dec)]
                        p = Perceiver(replace(p.config, camera=scene.camera_model(name)))
                        e = errs.setdefault(
                            (name, dec, dist),
                            {"pos": [], "rot": [], "tag": [], "found": 0, "tags": 0},
                        )
                        _observe(p, image, cfg.repeats, times[(name, dec)], T_obj, spec, e)
                progress.advance(bar)
    timing_rows, error_rows = _rows(cfg, times, errs)
    report_table(
        timing_rows,
        TIMING_COLUMNS,
        f"bench perception: observe() time per frame (detect + refine + PnP + fusion), "
        f"{cfg.repeats} calls per frame",
        left=("resolution",),
    )
    report_table(
        error_rows,
        ERROR_COLUMNS,
        f"bench perception: cube pose error, {cfg.scenes} scenes per distance, "
        f"{cfg.tag_size * 100:g} cm tags, fovy {cfg.fovy_deg:g} deg (seed {cfg.seed})",
        left=("resolution",),
        min_width=150,
    )
    if cfg.out is not None:
        out = Path(cfg.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(
            markdown_table(timing_rows, TIMING_COLUMNS)
            + "\n"
            + markdown_table(error_rows, ERROR_COLUMNS)
        )
    return {"timing": timing_rows, "errors": error_rows}
