"""The hard perception bench's scenes: sampling, rendering (cached), degradations, ground truth.

4 cm cubes wearing the tags of a real config, alone, in two-cube stacks whose upper cube
overhangs and turns, and in stacks partly hidden by a floating plate (an arm link passing);
random table position (+-0.1 m), yaw, cube colour and lighting (ambient, one directional light
casting shadows), seen from random azimuths at the configured elevations and distances. Each
rendered frame is degraded by every `Condition` (sensor noise, motion blur in a random
direction). `tag_views` says, from the ground truth and ray casts against every box of the
scene, how each tag appears (its shortest projected edge, fully visible or not).

Rendering runs on the CPU (lavapipe, seconds per frame), so rendered frames are cached as PNG
with a manifest under `cache` (keyed by everything that decides the images).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from itertools import product
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import NDArray
from rich.progress import Progress

from league_ms.perception.detector import DetectorConfig
from league_ms.perception.geometry import F64, look_at, make_transform, rot_z, transform_points
from league_ms.perception.objects import ObjectSpec
from league_ms.perception.render import TagScene
from league_ms.perception.tags import BLACK_CELLS, TAG36H11_CELLS, tag_corners

if TYPE_CHECKING:
    from league_ms.bench.perception import BenchPerceptionConfig

BENCH_VERSION = 1
"""Bumped whenever scene sampling or rendering changes (part of the cache key)."""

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


def views(cfg: BenchPerceptionConfig) -> list[View]:
    return [
        View(w, h, fovy, elev, dist)
        for (w, h, fovy), elev, dist in product(cfg.cameras, cfg.elevations_deg, cfg.view_distances)
    ]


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


def boxes(scene: dict) -> list[Box]:
    boxes = [Box(np.asarray(T), np.full(3, CUBE_HALF)) for T in scene["objects"].values()]
    if "plate" in scene:
        boxes.append(Box(np.asarray(scene["plate"]), np.asarray(PLATE_HALF)))
    return boxes


def cache_key(cfg: BenchPerceptionConfig, specs: Sequence[ObjectSpec]) -> str:
    tags = [(m.tag_id, m.size, np.round(m.T_obj_tag, 6).tolist()) for s in specs for m in s.tags]
    blob = json.dumps(
        {
            "version": BENCH_VERSION,
            "views": [asdict(v) for v in views(cfg)],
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
    folder = Path(cfg.cache) / cache_key(cfg, specs)
    manifest = folder / "manifest.json"
    if manifest.is_file():
        scenes = json.loads(manifest.read_text())
        if all((folder / s["image"]).is_file() for s in scenes):
            return folder, scenes
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(cfg.seed)
    plan = [(v, k) for v in views(cfg) for k in cfg.kinds for _ in range(cfg.scenes)]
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


def camera_K(view: View) -> F64:
    f = (view.height / 2.0) / np.tan(np.radians(view.fovy_deg) / 2.0)
    return np.array([[f, 0.0, (view.width - 1) / 2], [0.0, f, (view.height - 1) / 2], [0, 0, 1.0]])
