"""Typed perception config, loaded from `configs/real/<task>.yaml` and validated strictly.

Unknown keys, missing keys, a tag id outside tag36h11, a tag id used twice, a matrix of the wrong
shape, a rotation that is not one, a drawer whose parent object does not exist, or an object the
task needs but the file lacks: each raises `ConfigError` naming the file and the key path
(e.g. `objects.cube_a.tags[1].T_obj_tag`). See `configs/real/example_stack_three.yaml` for the
documented layout.

Poses are written either as a 4x4 matrix (nested lists) or as a mapping with `p: [x, y, z]` and
at most one of `q: [w, x, y, z]` (unit quaternion, SAPIEN order) or `rpy_deg: [roll, pitch, yaw]`
(R = Rz(yaw) Ry(pitch) Rx(roll)); `p` alone means no rotation.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from league_ms.perception.camera import CameraModel
from league_ms.perception.detector import DetectorConfig
from league_ms.perception.errors import CameraModelError, ConfigError
from league_ms.perception.filtering import FilterConfig
from league_ms.perception.geometry import (
    F64,
    make_transform,
    quat_to_matrix,
    rot_x,
    rot_y,
    rot_z,
    transform_problem,
)
from league_ms.perception.objects import DrawerSpec, FusionConfig, ObjectSpec, TagMount
from league_ms.perception.support import DrawerFloor, RestingSpec, SupportConfig
from league_ms.perception.tags import TAG36H11_NUM_IDS

CONFIG_DIR = Path("configs") / "real"
"""Where task configs live, relative to the repository root."""


@dataclass(frozen=True, eq=False)
class PerceptionConfig:
    """Everything perception needs for one task setup: camera, detector, objects and filters."""

    camera: CameraModel
    """Intrinsics, distortion, image size and camera-to-base extrinsic."""
    objects: tuple[ObjectSpec, ...]
    """Rigid task objects and their tags."""
    drawers: tuple[DrawerSpec, ...] = ()
    """Prismatic drawers with a tag on the front."""
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    """AprilTag detector and per-tag gates."""
    fusion: FusionConfig = field(default_factory=FusionConfig)
    """Multi-tag fusion in one frame."""
    filter: FilterConfig = field(default_factory=FilterConfig)
    """Temporal filtering over frames."""
    support: SupportConfig = field(default_factory=SupportConfig)
    """The resting prior (table height, gates) for objects with a `resting` spec."""
    task: str | None = None
    """Task name the file is written for (informational)."""
    source: str = "<memory>"
    """File the config was loaded from (for messages)."""

    def __post_init__(self) -> None:
        seen: dict[int, str] = {}
        for key, tag_id in self._tag_keys():
            if tag_id in seen:
                raise ConfigError(
                    self.source, key, f"tag id {tag_id} is also used by {seen[tag_id]}"
                )
            seen[tag_id] = key
        names = [o.name for o in self.objects] + [d.name for d in self.drawers]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ConfigError(self.source, "objects/drawers", f"names used twice: {dup}")
        objs = {o.name for o in self.objects}
        for d in self.drawers:
            if d.parent is not None and d.parent not in objs:
                raise ConfigError(
                    self.source,
                    f"drawers.{d.name}.parent",
                    f"unknown object {d.parent!r}; objects are {sorted(objs)}",
                )

    def _tag_keys(self) -> list[tuple[str, int]]:
        keys = [
            (f"objects.{o.name}.tags[{i}].id", t.tag_id)
            for o in self.objects
            for i, t in enumerate(o.tags)
        ]
        return keys + [(f"drawers.{d.name}.tag.id", d.tag.tag_id) for d in self.drawers]

    @property
    def tag_sizes(self) -> dict[int, float]:
        """Size of every configured tag, by id (what the detector accepts)."""
        sizes = {t.tag_id: t.size for o in self.objects for t in o.tags}
        return sizes | {d.tag.tag_id: d.tag.size for d in self.drawers}

    @property
    def object_names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.objects)

    @property
    def drawer_names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.drawers)

    def object(self, name: str) -> ObjectSpec:
        for o in self.objects:
            if o.name == name:
                return o
        raise KeyError(f"{self.source}: no object {name!r}; objects are {list(self.object_names)}")


# ---------------------------------------------------------------------------- parsing helpers
class _Reader:
    """Typed access to a YAML tree that raises `ConfigError(file, key path, problem)`."""

    def __init__(self, file: str) -> None:
        self.file = file

    def fail(self, key: str, problem: str) -> ConfigError:
        return ConfigError(self.file, key, problem)

    def mapping(self, value: Any, key: str, required: Collection[str], optional: Collection[str]):
        if not isinstance(value, Mapping):
            raise self.fail(key, f"expected a mapping, got {type(value).__name__}")
        unknown = sorted(set(value) - set(required) - set(optional))
        if unknown:
            allowed = sorted(set(required) | set(optional))
            raise self.fail(
                f"{key}.{unknown[0]}" if key else unknown[0],
                f"unknown key; allowed keys are {allowed}",
            )
        absent = sorted(set(required) - set(value))
        if absent:
            raise self.fail(f"{key}.{absent[0]}" if key else absent[0], "required key is missing")
        return value

    def number(self, value: Any, key: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"expected a number, got {value!r}")
        if not np.isfinite(value):
            raise self.fail(key, f"expected a finite number, got {value!r}")
        return float(value)

    def integer(self, value: Any, key: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"expected an integer, got {value!r}")
        return int(value)

    def array(self, value: Any, key: str, shapes: Collection[tuple[int, ...]]) -> F64:
        try:
            arr = np.array(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise self.fail(key, f"expected a numeric array, got {value!r}") from None
        if arr.dtype == object or not np.all(np.isfinite(arr)):
            raise self.fail(key, "expected a finite numeric array")
        for shape in shapes:
            if arr.shape == shape or (len(shape) == 2 and arr.shape == (shape[0] * shape[1],)):
                return arr.reshape(shape)
        raise self.fail(key, f"expected shape {' or '.join(map(str, shapes))}, got {arr.shape}")

    def tag_id(self, value: Any, key: str) -> int:
        tid = self.integer(value, key)
        if not 0 <= tid < TAG36H11_NUM_IDS:
            raise self.fail(
                key, f"unknown tag id {tid}: tag36h11 has ids 0..{TAG36H11_NUM_IDS - 1}"
            )
        return tid

    def pose(self, value: Any, key: str) -> F64:
        if isinstance(value, Mapping):
            self.mapping(value, key, ["p"], ["q", "rpy_deg"])
            if "q" in value and "rpy_deg" in value:
                raise self.fail(key, "give either q or rpy_deg, not both")
            p = self.array(value["p"], f"{key}.p", [(3,)])
            if "q" in value:
                q = self.array(value["q"], f"{key}.q", [(4,)])
                if abs(np.linalg.norm(q) - 1.0) > 1e-3:
                    raise self.fail(
                        f"{key}.q", f"quaternion [w, x, y, z] norm {np.linalg.norm(q):.4f} is not 1"
                    )
                R = quat_to_matrix(q)
            elif "rpy_deg" in value:
                r, pi, y = np.radians(self.array(value["rpy_deg"], f"{key}.rpy_deg", [(3,)]))
                R = rot_z(y) @ rot_y(pi) @ rot_x(r)
            else:
                R = np.eye(3)
            return make_transform(R, p)
        T = self.array(value, key, [(4, 4)])
        problem = transform_problem(T)
        if problem is not None:
            raise self.fail(key, problem)
        return T

    def dataclass(self, cls: type, value: Any, key: str):
        """A config dataclass whose fields all have defaults; values typed by the defaults."""
        if value is None:
            return cls()
        fields = {f.name: f for f in dataclasses.fields(cls)}
        self.mapping(value, key, [], fields)
        kwargs: dict[str, Any] = {}
        defaults = cls()
        for name, raw in value.items():
            default = getattr(defaults, name)
            k = f"{key}.{name}"
            if isinstance(default, bool):
                if not isinstance(raw, bool):
                    raise self.fail(k, f"expected true/false, got {raw!r}")
                kwargs[name] = raw
            elif isinstance(default, enum.Enum):
                try:
                    kwargs[name] = type(default)(raw)
                except ValueError:
                    allowed = [m.value for m in type(default)]
                    raise self.fail(k, f"expected one of {allowed}, got {raw!r}") from None
            elif isinstance(default, int):
                kwargs[name] = self.integer(raw, k)
            elif isinstance(default, float):
                kwargs[name] = self.number(raw, k)
            elif isinstance(default, str):
                if not isinstance(raw, str):
                    raise self.fail(k, f"expected a string, got {raw!r}")
                kwargs[name] = raw
            else:  # pragma: no cover - guards future field types
                raise self.fail(k, f"field type {type(default).__name__} is not loadable")
        try:
            return cls(**kwargs)
        except ValueError as e:
            raise self.fail(key, str(e)) from None


def _camera(r: _Reader, value: Any) -> CameraModel:
    r.mapping(value, "camera", ["width", "height", "K", "T_base_cam"], ["distortion", "name"])
    K = r.array(value["K"], "camera.K", [(3, 3)])
    dist = np.zeros(0)
    if value.get("distortion") is not None:
        dist = r.array(value["distortion"], "camera.distortion", [(n,) for n in (4, 5, 8, 12, 14)])
    T = r.pose(value["T_base_cam"], "camera.T_base_cam")
    name = value.get("name", "camera")
    try:
        return CameraModel(
            r.integer(value["width"], "camera.width"),
            r.integer(value["height"], "camera.height"),
            K,
            dist,
            T,
            str(name),
        )
    except CameraModelError as e:
        raise r.fail("camera", str(e)) from None


def _mount(r: _Reader, value: Any, key: str, pose_key: str) -> TagMount:
    r.mapping(value, key, ["id", "size", pose_key], [])
    tid = r.tag_id(value["id"], f"{key}.id")
    size = r.number(value["size"], f"{key}.size")
    if size <= 0:
        raise r.fail(f"{key}.size", f"tag size must be positive, got {size}")
    return TagMount(tid, size, r.pose(value[pose_key], f"{key}.{pose_key}"))


def _resting(r: _Reader, value: Any, key: str) -> RestingSpec:
    r.mapping(value, key, ["bottom", "top", "half_xy"], [])
    half = r.array(value["half_xy"], f"{key}.half_xy", [(2,)])
    try:
        return RestingSpec(
            r.number(value["bottom"], f"{key}.bottom"),
            r.number(value["top"], f"{key}.top"),
            (float(half[0]), float(half[1])),
        )
    except ValueError as e:
        raise r.fail(key, str(e)) from None


def _floor(r: _Reader, value: Any, key: str) -> DrawerFloor:
    r.mapping(value, key, ["height", "centre_xy", "half_xy"], [])
    centre = r.array(value["centre_xy"], f"{key}.centre_xy", [(2,)])
    half = r.array(value["half_xy"], f"{key}.half_xy", [(2,)])
    try:
        return DrawerFloor(
            r.number(value["height"], f"{key}.height"),
            (float(centre[0]), float(centre[1])),
            (float(half[0]), float(half[1])),
        )
    except ValueError as e:
        raise r.fail(key, str(e)) from None


def _objects(r: _Reader, value: Any) -> tuple[ObjectSpec, ...]:
    if not isinstance(value, Mapping) or not value:
        raise r.fail("objects", "expected a non-empty mapping of object name -> {tags: [...]}")
    specs = []
    for name, body in value.items():
        key = f"objects.{name}"
        r.mapping(body, key, ["tags"], ["resting"])
        tags = body["tags"]
        if not isinstance(tags, list) or not tags:
            raise r.fail(f"{key}.tags", "expected a non-empty list of tags")
        mounts = tuple(_mount(r, t, f"{key}.tags[{i}]", "T_obj_tag") for i, t in enumerate(tags))
        resting = _resting(r, body["resting"], f"{key}.resting") if "resting" in body else None
        try:
            specs.append(ObjectSpec(str(name), mounts, resting))
        except ValueError as e:
            raise r.fail(f"{key}.tags", str(e)) from None
    return tuple(specs)


def _drawers(r: _Reader, value: Any) -> tuple[DrawerSpec, ...]:
    if value is None:
        return ()
    if not isinstance(value, Mapping):
        raise r.fail("drawers", "expected a mapping of drawer name -> {tag, axis, limits, ...}")
    specs = []
    for name, body in value.items():
        key = f"drawers.{name}"
        r.mapping(
            body,
            key,
            ["tag", "axis", "limits"],
            ["parent", "max_off_axis", "max_rotation_deg", "floor"],
        )
        tag = _mount(r, body["tag"], f"{key}.tag", "T_parent_tag")
        axis = r.array(body["axis"], f"{key}.axis", [(3,)])
        if np.linalg.norm(axis) < 1e-9:
            raise r.fail(f"{key}.axis", "axis must be a non-zero vector")
        limits = r.array(body["limits"], f"{key}.limits", [(2,)])
        if not limits[0] < limits[1]:
            raise r.fail(f"{key}.limits", f"need lower < upper, got {limits.tolist()}")
        parent = body.get("parent")
        if parent is not None and not isinstance(parent, str):
            raise r.fail(f"{key}.parent", f"expected an object name or null, got {parent!r}")
        extra: dict[str, Any] = {
            k: r.number(body[k], f"{key}.{k}")
            for k in ("max_off_axis", "max_rotation_deg")
            if k in body
        }
        if "floor" in body:
            extra["floor"] = _floor(r, body["floor"], f"{key}.floor")
        try:
            specs.append(
                DrawerSpec(
                    str(name), tag, axis, (float(limits[0]), float(limits[1])), parent, **extra
                )
            )
        except ValueError as e:
            raise r.fail(key, str(e)) from None
    return tuple(specs)


def parse_perception_config(
    data: Any, source: str = "<memory>", required_objects: Collection[str] = ()
) -> PerceptionConfig:
    """A `PerceptionConfig` from an already-parsed YAML tree (see `load_perception_config`)."""
    r = _Reader(source)
    r.mapping(
        data,
        "",
        ["camera", "objects"],
        ["task", "detector", "drawers", "fusion", "filter", "support"],
    )
    task = data.get("task")
    if task is not None and not isinstance(task, str):
        raise r.fail("task", f"expected a string, got {task!r}")
    cfg = PerceptionConfig(
        camera=_camera(r, data["camera"]),
        objects=_objects(r, data["objects"]),
        drawers=_drawers(r, data.get("drawers")),
        detector=r.dataclass(DetectorConfig, data.get("detector"), "detector"),
        fusion=r.dataclass(FusionConfig, data.get("fusion"), "fusion"),
        filter=r.dataclass(FilterConfig, data.get("filter"), "filter"),
        support=r.dataclass(SupportConfig, data.get("support"), "support"),
        task=task,
        source=source,
    )
    known = set(cfg.object_names) | set(cfg.drawer_names)
    absent = [n for n in required_objects if n not in known]
    if absent:
        raise r.fail(
            "objects",
            f"missing object(s) {absent} required by the task; configured: {sorted(known)}",
        )
    return cfg


def load_perception_config(
    path: str | Path, required_objects: Collection[str] = ()
) -> PerceptionConfig:
    """Load and validate a perception YAML file; `required_objects` must all be configured."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError(str(path), "<file>", f"cannot read: {e.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "<yaml>"
        raise ConfigError(str(path), where, f"invalid YAML: {getattr(e, 'problem', e)}") from None
    return parse_perception_config(data, str(path), required_objects)


def task_config_path(task: str, root: str | Path = ".") -> Path:
    """`<root>/configs/real/<task>.yaml`, raising `ConfigError` if it does not exist."""
    path = Path(root) / CONFIG_DIR / f"{task}.yaml"
    if not path.is_file():
        raise ConfigError(str(path), "<file>", f"no perception config for task {task!r}")
    return path
