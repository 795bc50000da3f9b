"""`league-ms bench perception`: AprilTag perception on a hard rendered bench, or by distance.

`--suite bench` (the default) renders the situations a real table gives: 4 cm cubes wearing the
tags of a real config (configs/real/stack_three_at_target.yaml: a 3 cm top tag, 2.4 cm side
tags), alone, in two-cube stacks whose upper cube overhangs and turns, and in stacks partly
hidden by a floating plate (an arm link passing); random table position (+-0.1 m), yaw, cube
colour and lighting (ambient, one directional light casting shadows); seen by wide cameras
(1280x720 at fovy 58, 1920x1080 at fovy 69) from 25 and 60 degrees of elevation at 0.55 and
0.85 m. Each rendered frame is then degraded by every condition (sensor noise, motion blur in a
random direction) and run through `Perceiver.observe` with the config's detector, fusion and
support settings (its camera replaced by the rendered one).

Rendering runs on the CPU (lavapipe, seconds per frame), so rendered frames are cached as PNG
with a manifest under `--cache` (keyed by everything that decides the images); re-running with
other perception settings reuses them.

Per condition it reports: the found rate over *eligible* object-frames (some tag of the object
is fully visible - ray-cast against every box of the scene - inside the image and its shortest
projected edge is >= `eligible_px`), pose error percentiles of every accepted per-frame estimate
(single-tag ones included), estimates beyond the 5 mm / 2 deg bound, wrong poses (beyond the
temporal filter's outlier gates, 1 cm / 5 deg, or an estimate of a cube that is not in the
scene) and the time of `observe` per frame (wall and process CPU time, one detector thread,
OpenCV limited to one thread).

`--suite distance` is the older, easier benchmark: one 5 cm cube with 4 cm tags at 45 degrees
elevation, pose error and time by distance and quad decimation.
"""

from __future__ import annotations

import hashlib
import json
import statistics
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from itertools import product
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray
from rich.progress import Progress

from league_ms.bench.tables import markdown_table, report_table
from league_ms.perception.camera import CameraModel
from league_ms.perception.config import PerceptionConfig, load_perception_config
from league_ms.perception.detector import DetectorConfig
from league_ms.perception.filtering import FilterConfig
from league_ms.perception.geometry import (
    F64,
    look_at,
    make_transform,
    pose_distance,
    rot_x,
    rot_z,
    transform_points,
)
from league_ms.perception.objects import ObjectSpec, TagMount
from league_ms.perception.pipeline import Perceiver
from league_ms.perception.render import TagScene
from league_ms.perception.tags import BLACK_CELLS, TAG36H11_CELLS, tag_corners

BENCH_VERSION = 1
"""Bumped whenever scene sampling or rendering changes (part of the cache key)."""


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
    repeats: int = 3
    """distance: timed `observe` calls per frame (the table reports the median)"""
    supersample: int = 2
    """render oversampling (anti-aliasing)"""
    seed: int = 0
    """seeds scenes, views, lighting and degradations"""
    out: str | None = None
    """if set, also write the tables as markdown to this path"""


# ------------------------------------------------------------------------------ the hard bench
CUBE_HALF = 0.02
"""Half edge of the configs' cubes (4 cm)."""
WORKSPACE_CENTRE = np.array([0.0, 0.0, 0.03])
"""Where every bench camera looks (the table top is z = 0 of the world = base frame)."""
POSITION_RANGE = 0.1
"""Cube centres are drawn over +-this (m) around the workspace centre."""
MAX_OVERHANG = 0.012
"""Largest horizontal offset of an upper cube from the one below it (m)."""
PLATE_HALF = (0.03, 0.03, 0.004)
"""The occluder: a 6 x 6 cm plate, 8 mm thick."""
BOUND_MM, BOUND_DEG = 5.0, 2.0
"""The accuracy target of every accepted estimate."""
WRONG_MM, WRONG_DEG = 10.0, 5.0
"""A wrong pose: beyond the temporal filter's default outlier gates (1 cm, 5 deg)."""

CUBE_COLOURS = (
    (0.8, 0.25, 0.2),
    (0.2, 0.35, 0.85),
    (0.9, 0.75, 0.15),
    (0.25, 0.65, 0.3),
    (0.85, 0.85, 0.8),
    (0.15, 0.15, 0.15),
)
"""Includes a white and a black cube: the white ring and the black border must not need the
cube's colour to stand out."""


@dataclass(frozen=True)
class Condition:
    """An image degradation applied to a rendered frame."""

    name: str
    blur_px: int = 0
    """Length of a linear motion blur in a random direction (0: none)."""
    noise_sigma: float = 0.0
    """Gaussian sensor noise, grey levels (after the blur)."""


def conditions(noise_sigma: float) -> tuple[Condition, ...]:
    return (
        Condition("clean"),
        Condition(f"noise {noise_sigma:g}", 0, noise_sigma),
        Condition(f"noise {3 * noise_sigma:g}", 0, 3 * noise_sigma),
        Condition("blur 3 px", 3, noise_sigma),
        Condition("blur 5 px", 5, noise_sigma),
    )


def motion_kernel(length: int, angle_rad: float) -> NDArray[np.float32]:
    """Normalised kernel of a straight motion of `length` px at `angle_rad` (anti-aliased)."""
    n = length + 2 + (length % 2 == 0)
    k = np.zeros((n, n), np.float32)
    c = n // 2
    k[c, c - length // 2 : c - length // 2 + length] = 1.0
    M = cv2.getRotationMatrix2D((float(c), float(c)), float(np.degrees(angle_rad)), 1.0)
    k = cv2.warpAffine(k, M, (n, n), flags=cv2.INTER_LINEAR)
    return k / k.sum()


def degrade(image: NDArray[np.uint8], cond: Condition, rng: np.random.Generator) -> NDArray:
    """`image` through the condition's motion blur (random direction) and sensor noise."""
    out = image
    if cond.blur_px > 1:
        out = cv2.filter2D(out, -1, motion_kernel(cond.blur_px, rng.uniform(0.0, np.pi)))
    if cond.noise_sigma > 0:
        noisy = out.astype(np.float32) + rng.normal(0.0, cond.noise_sigma, out.shape)
        out = np.clip(noisy + 0.5, 0, 255).astype(np.uint8)
    return out


@dataclass(frozen=True, eq=False)
class Box:
    """An oriented box of the scene (for the visibility ray casts)."""

    T_world: F64
    half: F64


def ray_hits(origin: F64, points: F64, boxes: Sequence[Box]) -> NDArray[np.bool_]:
    """(N,) whether the segment from `origin` to each point passes through any box (slab test)."""
    hit = np.zeros(len(points), bool)
    for box in boxes:
        R, t = box.T_world[:3, :3], box.T_world[:3, 3]
        o = R.T @ (origin - t)
        d = (points - origin) @ R  # segment directions in the box frame, length = segment
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-box.half - o) / d
            t2 = (box.half - o) / d
        lo = np.where(np.isnan(t1), -np.inf, np.minimum(t1, t2))
        hi = np.where(np.isnan(t2), np.inf, np.maximum(t1, t2))
        # a zero direction component: inside that slab for every t, or never
        flat = d == 0
        inside = np.abs(o) <= box.half
        lo = np.where(flat, np.where(inside, -np.inf, np.inf), lo)
        hi = np.where(flat, np.where(inside, np.inf, -np.inf), hi)
        t_near, t_far = lo.max(1), hi.min(1)
        hit |= (t_near <= t_far) & (t_far > 0.0) & (t_near < 1.0 - 1e-9)
    return hit


@dataclass(frozen=True)
class TagView:
    """How a tag appears in a rendered frame (from the ground truth)."""

    tag_id: int
    side_px: float
    """Shortest projected edge of the black square (0 when it faces away)."""
    visible: bool
    """Facing the camera, inside the image and no sample of tag + white ring hidden."""


def tag_views(
    camera_T_world: F64,
    K: F64,
    size: tuple[int, int],
    T_world_obj: F64,
    spec: ObjectSpec,
    boxes: Sequence[Box],
    margin_px: float = 2.0,
) -> list[TagView]:
    """Ground-truth appearance of every tag of an object seen by a camera at `camera_T_world`."""
    eye = camera_T_world[:3, 3]
    T_cam_world = np.linalg.inv(camera_T_world)
    w, h = size
    out = []
    g = np.linspace(-1.0, 1.0, 7)
    grid = np.array([[x, y, 0.0] for x in g for y in g])
    for m in spec.tags:
        T = T_world_obj @ m.T_obj_tag
        corners = transform_points(T, tag_corners(m.size))
        cam = transform_points(T_cam_world, corners)
        facing = float(np.dot(T[:3, 2], eye - T[:3, 3])) > 0 and bool(np.all(cam[:, 2] > 0))
        if not facing:
            out.append(TagView(m.tag_id, 0.0, False))
            continue
        px = cam[:, :2] / cam[:, 2:] * [K[0, 0], K[1, 1]] + K[:2, 2]
        side = float(np.linalg.norm(px - np.roll(px, 1, axis=0), axis=1).min())
        inside = bool(
            np.all(px >= -0.5 + margin_px) and np.all(px <= np.array([w, h]) - 0.5 - margin_px)
        )
        ring = m.size * TAG36H11_CELLS / BLACK_CELLS / 2.0
        samples = transform_points(T, grid * [ring, ring, 0.0] + [0.0, 0.0, 1e-4])
        hidden = bool(ray_hits(eye, samples, boxes).any())
        out.append(TagView(m.tag_id, side, inside and not hidden))
    return out


@dataclass(frozen=True)
class View:
    width: int
    height: int
    fovy_deg: float
    elevation_deg: float
    distance: float

    @property
    def camera(self) -> str:
        return f"{self.width}x{self.height}"

    @property
    def label(self) -> str:
        return f"{self.camera}/{self.fovy_deg:g}, {self.elevation_deg:g} deg, {self.distance} m"


def _views(cfg: BenchPerceptionConfig) -> list[View]:
    return [
        View(w, h, fovy, elev, dist)
        for (w, h, fovy), elev, dist in product(cfg.cameras, cfg.elevations_deg, cfg.view_distances)
    ]


def _cube_spec(config: PerceptionConfig, name: str) -> ObjectSpec:
    return config.object(name)


def sample_scene(rng: np.random.Generator, view: View, kind: str) -> dict:
    """Poses (world = base frame, table top z = 0), lighting and colours of one bench scene."""
    if kind not in ("single", "stack", "occluded"):
        raise ValueError(f"bench perception: unknown scene kind {kind!r}")
    xy = rng.uniform(-POSITION_RANGE, POSITION_RANGE, 2)
    lower = make_transform(rot_z(rng.uniform(-np.pi, np.pi)), [*xy, CUBE_HALF])
    scene: dict = {"kind": kind, "view": asdict(view), "objects": {"lower": lower.tolist()}}
    if kind in ("stack", "occluded"):
        r, a = MAX_OVERHANG * np.sqrt(rng.uniform()), rng.uniform(-np.pi, np.pi)
        p = [xy[0] + r * np.cos(a), xy[1] + r * np.sin(a), 3 * CUBE_HALF]
        scene["objects"]["upper"] = make_transform(rot_z(rng.uniform(-np.pi, np.pi)), p).tolist()
    az = rng.uniform(-np.pi, np.pi)
    el = np.radians(view.elevation_deg)
    eye = WORKSPACE_CENTRE + view.distance * np.array(
        [np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), np.sin(el)]
    )
    T_cam = look_at(eye, WORKSPACE_CENTRE)
    scene["camera"] = T_cam.tolist()
    if kind == "occluded":
        # a plate part-way between the stack and the camera, shifted sideways in the image so
        # that it covers anything from nothing to all of the stack
        centre = lower[:3, 3] + [0.0, 0.0, CUBE_HALF]
        p = centre + rng.uniform(0.25, 0.6) * (eye - centre)
        p += T_cam[:3, 0] * rng.uniform(-0.06, 0.06) + T_cam[:3, 1] * rng.uniform(-0.03, 0.03)
        scene["plate"] = make_transform(T_cam[:3, :3], p).tolist()
    light_az, light_el = rng.uniform(-np.pi, np.pi), rng.uniform(np.radians(25), np.radians(85))
    scene["light"] = {
        "ambient": float(rng.uniform(0.25, 0.65)),
        "direction": [
            -np.cos(light_az) * np.cos(light_el),
            -np.sin(light_az) * np.cos(light_el),
            -np.sin(light_el),
        ],
        "intensity": float(rng.uniform(0.25, 0.9)),
    }
    colours = rng.choice(len(CUBE_COLOURS), 2, replace=False)
    scene["colours"] = [int(c) for c in colours]
    return scene


def _boxes(scene: dict) -> list[Box]:
    boxes = [Box(np.asarray(T), np.full(3, CUBE_HALF)) for T in scene["objects"].values()]
    if "plate" in scene:
        boxes.append(Box(np.asarray(scene["plate"]), np.asarray(PLATE_HALF)))
    return boxes


def _cache_key(cfg: BenchPerceptionConfig, specs: Sequence[ObjectSpec]) -> str:
    tags = [(m.tag_id, m.size, np.round(m.T_obj_tag, 6).tolist()) for s in specs for m in s.tags]
    blob = json.dumps(
        {
            "version": BENCH_VERSION,
            "views": [asdict(v) for v in _views(cfg)],
            "kinds": list(cfg.kinds),
            "scenes": cfg.scenes,
            "seed": cfg.seed,
            "supersample": cfg.supersample,
            "tags": tags,
        },
        sort_keys=True,
    )
    return hashlib.sha1(blob.encode()).hexdigest()[:12]


def render_bench(
    cfg: BenchPerceptionConfig, specs: Sequence[ObjectSpec], progress: Progress | None = None
) -> tuple[Path, list[dict]]:
    """Render (or find cached) every bench scene; returns the cache folder and the manifest."""
    folder = Path(cfg.cache) / _cache_key(cfg, specs)
    manifest = folder / "manifest.json"
    if manifest.is_file():
        scenes = json.loads(manifest.read_text())
        if all((folder / s["image"]).is_file() for s in scenes):
            return folder, scenes
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(cfg.seed)
    plan = [(v, k) for v in _views(cfg) for k in cfg.kinds for _ in range(cfg.scenes)]
    scenes = [sample_scene(rng, v, k) | {"image": f"{i:04d}.png"} for i, (v, k) in enumerate(plan)]
    ts = TagScene(tag_source=DetectorConfig().tag_source)
    ts.add_box("plate", PLATE_HALF, (0.35, 0.35, 0.38))
    for w, h, fovy in cfg.cameras:
        ts.add_camera(f"{w}x{h}", w, h, fovy, supersample=cfg.supersample)
    # colours are materials; one body per (role, colour) would cost start-up time, so the bench
    # re-tints by swapping which pre-built cube carries which role
    tinted: dict[tuple[str, int], str] = {}
    for name, spec in zip(("lower", "upper"), specs, strict=True):
        for c in range(len(CUBE_COLOURS)):
            body = f"{name}#{c}"
            ts.add_box(body, [CUBE_HALF] * 3, CUBE_COLOURS[c], spec.tags)
            tinted[(name, c)] = body
    task = None if progress is None else progress.add_task("render bench", total=len(scenes))
    for scene in scenes:
        path = folder / scene["image"]
        if path.is_file():
            if progress is not None:
                progress.advance(task)
            continue
        for body in tinted.values():
            ts.hide(body)
        for role, colour in zip(("lower", "upper"), scene["colours"], strict=True):
            if role in scene["objects"]:
                ts.set_pose(tinted[(role, colour)], np.asarray(scene["objects"][role]))
        if "plate" in scene:
            ts.set_pose("plate", np.asarray(scene["plate"]))
        else:
            ts.hide("plate")
        light = scene["light"]
        ts.set_lighting(light["ambient"], light["direction"], light["intensity"], shadow=True)
        view = View(**scene["view"])
        ts.set_camera_pose(view.camera, np.asarray(scene["camera"]))
        image = ts.render(view.camera)
        cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
        if progress is not None:
            progress.advance(task)
    manifest.write_text(json.dumps(scenes))
    return folder, scenes


def _camera_K(view: View) -> F64:
    f = (view.height / 2.0) / np.tan(np.radians(view.fovy_deg) / 2.0)
    return np.array([[f, 0.0, (view.width - 1) / 2], [0.0, f, (view.height - 1) / 2], [0, 0, 1.0]])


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
    boxes = _boxes(scene)
    K = _camera_K(view)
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
            rec["miss"] = miss.status.name
            rec["rejected"] = sorted(
                {r.reason.name for r in frame.detections.rejected if r.tag_id in spec.tag_ids}
            )
        if rec["present"]:
            T_true = np.asarray(scene["objects"][role])
            views = tag_views(T_cam, K, (view.width, view.height), T_true, spec, boxes)
            usable = [v.side_px for v in views if v.visible]
            rec["best_side_px"] = max(usable, default=0.0)
            rec["eligible"] = rec["best_side_px"] >= eligible_px
        else:
            rec["best_side_px"], rec["eligible"] = 0.0, False
        if obs is not None:
            rec["tags"] = list(obs.tag_ids)
            rec["tag_features"] = [
                {
                    "id": d.tag_id,
                    "side_px": round(d.side_px, 2),
                    "blur_cells": round(d.blur_cells, 3),
                    "blur_px": round(getattr(d, "blur_px", 0.0), 3),
                    "contrast_ratio": round(getattr(d, "contrast_ratio", 1.0), 3),
                    "margin": round(d.decision_margin, 1),
                    "hamming": d.hamming,
                    "ambiguity": round(min(d.ambiguity_ratio, 1e6), 2),
                }
                for d in frame.detections.detections
                if d.tag_id in obs.tag_ids
            ]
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
            "pos_p90": _percentile(pos, 90),
            "pos_max": max(pos, default=None),
            "rot_p50": _percentile(rot, 50),
            "rot_p90": _percentile(rot, 90),
            "rot_max": max(rot, default=None),
            "single_pos_max": max((r["pos_mm"] for r in single), default=None),
            "single_rot_max": max((r["rot_deg"] for r in single), default=None),
            "over_bound": over,
            "wrong": wrong,
        }
        for cam in ("1280x720", "1920x1080"):
            row[f"ms_{cam}"] = statistics.median(ms[cam]) if ms.get(cam) else None
            row[f"cpu_{cam}"] = statistics.median(cpu[cam]) if cpu.get(cam) else None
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
    "pos_p90": "p90",
    "pos_max": "max",
    "rot_p50": "rot deg p50",
    "rot_p90": "p90",
    "rot_max": "max",
    "single_pos_max": "1-tag mm max",
    "single_rot_max": "1-tag deg max",
    "over_bound": "> 5 mm/2 deg",
    "wrong": "wrong",
    "ms_1280x720": "ms 720p",
    "cpu_1280x720": "cpu ms 720p",
    "ms_1920x1080": "ms 1080p",
    "cpu_1920x1080": "cpu ms 1080p",
}
GROUP_COLUMNS = {
    "group": "group",
    "found_eligible": "found / eligible",
    "found_pct": "found %",
    "found_present": "found / present",
    "single_tag": "1-tag poses",
    "pos_p90": "pos mm p90",
    "pos_max": "pos mm max",
    "rot_max": "rot deg max",
    "over_bound": "> 5 mm/2 deg",
    "wrong": "wrong",
}


def _bench_suite(cfg: BenchPerceptionConfig) -> dict[str, list[dict]]:
    if cfg.scenes < 1:
        raise ValueError(f"bench perception: scenes must be >= 1, got {cfg.scenes}")
    base = load_perception_config(cfg.config)
    specs = [_cube_spec(base, n) for n in cfg.cubes]
    base = replace(base, objects=tuple(specs), drawers=())
    cv2.setNumThreads(1)  # one core: OpenCV's own worker threads would hide the cost
    conds = conditions(cfg.noise_sigma)
    with Progress(transient=True) as progress:
        folder, scenes = render_bench(cfg, specs, progress)
        if cfg.max_frames is not None:
            scenes = scenes[: cfg.max_frames]
        task = progress.add_task("observe", total=len(scenes))
        records: list[dict] = []
        for index, scene in enumerate(scenes):
            view = View(**scene["view"])
            camera = CameraModel(
                view.width, view.height, _camera_K(view), np.zeros(0), np.asarray(scene["camera"])
            )
            perceiver = Perceiver(replace(base, camera=camera))
            clean = cv2.cvtColor(cv2.imread(str(folder / scene["image"])), cv2.COLOR_BGR2RGB)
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
    n_scenes = len(scenes)
    title = (
        f"bench perception: {n_scenes} rendered scenes x {len(conds)} conditions "
        f"({cfg.config}, seed {cfg.seed}); eligible: a fully visible tag >= {cfg.eligible_px:g} "
        f"px; wrong: > {WRONG_MM:g} mm / {WRONG_DEG:g} deg; {ghosts} pose(s) of absent cubes"
    )
    report_table(by_cond, CONDITION_COLUMNS, title, left=("group",), min_width=200)
    report_table(by_role, GROUP_COLUMNS, "by condition and cube role", ("group",), 160)
    report_table(by_view, GROUP_COLUMNS, "by condition and view", ("group",), 160)
    if cfg.out is not None:
        out = Path(cfg.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(
            f"{title}\n\n"
            + markdown_table(by_cond, CONDITION_COLUMNS)
            + "\n"
            + markdown_table(by_role, GROUP_COLUMNS)
            + "\n"
            + markdown_table(by_view, GROUP_COLUMNS)
        )
    return {"conditions": by_cond, "roles": by_role, "views": by_view}


# ------------------------------------------------------------------------------ by distance
DISTANCE_CUBE_HALF = 0.025


def _cube(tag_size: float) -> ObjectSpec:
    h = DISTANCE_CUBE_HALF + 2e-4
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


def _distance_suite(cfg: BenchPerceptionConfig) -> dict[str, list[dict]]:
    if cfg.scenes < 1 or cfg.repeats < 1:
        raise ValueError(f"scenes and repeats must be >= 1, got {cfg.scenes}, {cfg.repeats}")
    rng = np.random.default_rng(cfg.seed)
    spec = _cube(cfg.tag_size)
    scene = TagScene()
    scene.add_box("cube", [DISTANCE_CUBE_HALF] * 3, (0.8, 0.3, 0.2), spec.tags)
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
                    rot_z(yaw),
                    [rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), DISTANCE_CUBE_HALF],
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


def main(cfg: BenchPerceptionConfig) -> dict[str, list[dict]]:
    """Run the chosen suite; print its tables, optionally write them as markdown."""
    if cfg.suite == "distance":
        return _distance_suite(cfg)
    return _bench_suite(cfg)


if __name__ == "__main__":
    import tyro

    main(tyro.cli(BenchPerceptionConfig))
