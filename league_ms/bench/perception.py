"""`league-ms bench perception`: AprilTag detection + pose time per frame, pose error by distance.

Scenes are rendered with SAPIEN (CPU lavapipe here): one 5 cm cube carrying 4 cm tags on its top,
+x and -y faces, at a random table position and yaw, seen from a random azimuth at 45 degrees
elevation and a given distance, by 640x480 and 1280x720 cameras with the same field of view.
For each frame, `Perceiver.observe` (detect -> corner refinement -> IPPE PnP -> multi-tag
fusion) is timed, and the fused cube pose and the top tag's single-tag pose are compared with the
simulator's ground truth. Rendering is not timed.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from league_ms.perception.config import PerceptionConfig
from league_ms.perception.detector import DetectorConfig
from league_ms.perception.filtering import FilterConfig
from league_ms.perception.geometry import look_at, make_transform, pose_distance, rot_x, rot_z
from league_ms.perception.objects import ObjectSpec, TagMount
from league_ms.perception.pipeline import Perceiver
from league_ms.perception.render import TagScene


@dataclass
class BenchPerceptionConfig:
    """Time AprilTag perception on rendered frames and measure pose error vs distance."""

    distances: tuple[float, ...] = (0.4, 0.7, 1.0)
    """camera-to-cube distances, metres"""
    scenes: int = 8
    """rendered scenes per distance"""
    resolutions: tuple[tuple[int, int], ...] = ((640, 480), (1280, 720))
    """(width, height) of the cameras; all share `fovy_deg`"""
    fovy_deg: float = 45.0
    """vertical field of view of every camera"""
    decimations: tuple[float, ...] = (1.0, 2.0)
    """libapriltag quad_decimate values measured"""
    refine_corners: bool = True
    """use the blur-robust corner refinement (league_ms.perception.corners)"""
    tag_size: float = 0.04
    """black-square edge of the tags, metres"""
    repeats: int = 3
    """timed `observe` calls per frame (the table reports the median over all calls)"""
    supersample: int = 2
    """render oversampling (anti-aliasing)"""
    seed: int = 0
    """seeds cube poses and camera azimuths"""
    out: str | None = None
    """if set, also write both tables as markdown to this path"""


CUBE_HALF = 0.025


def _cube(tag_size: float) -> ObjectSpec:
    h = CUBE_HALF + 2e-4
    return ObjectSpec(
        "cube",
        (
            TagMount(0, tag_size, make_transform(np.eye(3), [0, 0, h])),
            TagMount(1, tag_size, make_transform(rot_z(np.pi / 2) @ rot_x(np.pi / 2), [h, 0, 0])),
            TagMount(2, tag_size, make_transform(rot_x(np.pi / 2), [0, -h, 0])),
        ),
    )


def _stats(values: list[float]) -> tuple[float | None, float | None, float | None]:
    if not values:
        return None, None, None
    a = np.asarray(values)
    return float(np.median(a)), float(np.percentile(a, 90)), float(a.max())


def _fmt(x: object, digits: int = 2) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{digits}f}"
    return str(x)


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


def _markdown(rows: list[dict], columns: dict[str, str]) -> str:
    lines = ["| " + " | ".join(columns.values()) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_fmt(r[c]) for c in columns) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def _table(title: str, rows: list[dict], columns: dict[str, str]) -> Table:
    table = Table(title=title)
    for key in columns:
        table.add_column(columns[key], justify="left" if key == "resolution" else "right")
    for r in rows:
        table.add_row(*(_fmt(r[c]) for c in columns))
    return table


def main(cfg: BenchPerceptionConfig) -> dict[str, list[dict]]:
    """Run the benchmark; print the timing and error tables, optionally write markdown."""
    if cfg.scenes < 1 or cfg.repeats < 1:
        raise ValueError(f"scenes and repeats must be >= 1, got {cfg.scenes}, {cfg.repeats}")
    rng = np.random.default_rng(cfg.seed)
    spec = _cube(cfg.tag_size)
    scene = TagScene()
    scene.add_box("cube", [CUBE_HALF] * 3, (0.8, 0.3, 0.2), spec.tags)
    names = []
    for w, h in cfg.resolutions:
        names.append(f"{w}x{h}")
        scene.add_camera(names[-1], w, h, cfg.fovy_deg, supersample=cfg.supersample)
    perceivers: dict[tuple[str, float], Perceiver] = {}
    for name in names:
        for dec in cfg.decimations:
            pc = PerceptionConfig(
                camera=scene.camera_model(name),
                objects=(spec,),
                detector=DetectorConfig(quad_decimate=dec, refine_corners=cfg.refine_corners),
                filter=FilterConfig(window=1, min_observations=1),
            )
            perceivers[(name, dec)] = Perceiver(pc)

    times: dict[tuple[str, float], list[float]] = {k: [] for k in perceivers}
    errs: dict[tuple[str, float, float], dict[str, list]] = {}
    with Progress(transient=True) as progress:
        bar = progress.add_task("bench perception", total=len(cfg.distances) * cfg.scenes)
        for dist in cfg.distances:
            for _ in range(cfg.scenes):
                yaw = rng.uniform(-np.pi, np.pi)
                T_obj = make_transform(
                    rot_z(yaw), [rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), CUBE_HALF]
                )
                scene.set_pose("cube", T_obj)
                az = rng.uniform(-np.pi, np.pi)
                target = T_obj[:3, 3]
                eye = target + dist * np.array(
                    [
                        np.cos(az) * np.cos(np.pi / 4),
                        np.sin(az) * np.cos(np.pi / 4),
                        np.sin(np.pi / 4),
                    ]
                )
                for name in names:
                    scene.set_camera_pose(name, look_at(eye, target))
                    image = scene.render(name)
                    for dec in cfg.decimations:
                        p = perceivers[(name, dec)]
                        p = Perceiver(replace(p.config, camera=scene.camera_model(name)))
                        for _ in range(cfg.repeats):
                            t0 = time.perf_counter()
                            frame = p.observe(image)
                            times[(name, dec)].append(time.perf_counter() - t0)
                        e = errs.setdefault(
                            (name, dec, dist),
                            {"pos": [], "rot": [], "tag": [], "found": 0, "tags": 0},
                        )
                        e["tags"] += len(frame.detections.detections)
                        if "cube" in frame.objects:
                            dt, dr = pose_distance(frame.objects["cube"].T_base_obj, T_obj)
                            e["pos"].append(1000 * dt)
                            e["rot"].append(dr)
                            e["found"] += 1
                        top = frame.detections.by_id.get(0)
                        if top is not None:
                            T_tag = p.config.camera.T_base_cam @ top.T_cam_tag
                            e["tag"].append(
                                1000 * pose_distance(T_tag, T_obj @ spec.tags[0].T_obj_tag)[0]
                            )
                progress.advance(bar)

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
    console = Console()
    console.width = max(console.width, 150)
    console.print(
        _table(
            f"bench perception: observe() time per frame (detect + refine + PnP + fusion), "
            f"{cfg.repeats} calls per frame",
            timing_rows,
            TIMING_COLUMNS,
        )
    )
    console.print(
        _table(
            f"bench perception: cube pose error, {cfg.scenes} scenes per distance, "
            f"{cfg.tag_size * 100:g} cm tags, fovy {cfg.fovy_deg:g} deg (seed {cfg.seed})",
            error_rows,
            ERROR_COLUMNS,
        )
    )
    if cfg.out is not None:
        out = Path(cfg.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(
            _markdown(timing_rows, TIMING_COLUMNS) + "\n" + _markdown(error_rows, ERROR_COLUMNS)
        )
    return {"timing": timing_rows, "errors": error_rows}


if __name__ == "__main__":
    import tyro

    main(tyro.cli(BenchPerceptionConfig))
