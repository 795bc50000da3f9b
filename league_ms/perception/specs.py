"""What perception is told about the scene and what one frame says about it.

Specs: `TagMount` (a tag fixed to a body), `ObjectSpec` (a rigid object, its tags, and how it
rests), `DrawerSpec` (a prismatic drawer with a tag on its front and optionally a tray floor);
`FusionConfig` (how tags combine and when an estimate is too uncertain to report). Observations
of one frame: `ObjectObservation`, `DrawerObservation`, `Miss` (why something has no estimate,
`ObservationStatus`) and `FrameEstimate` (all of them). `estimate_drawer` turns a drawer's front
tag into its joint position. The fusion itself is `league_ms.perception.objects`.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from league_ms.perception.detector import FrameDetections, TagDetection
from league_ms.perception.geometry import (
    F64,
    invert,
    pq_from_pose,
    rotation_angle_deg,
    transform_points,
    transform_problem,
)
from league_ms.perception.support import DrawerFloor, RestingSpec
from league_ms.perception.tags import TAG36H11_NUM_IDS, tag_corners


def _ro(a: ArrayLike) -> F64:
    arr = np.array(a, dtype=np.float64)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class TagMount:
    """A tag fixed to a body: its id, size and pose in the body's frame."""

    tag_id: int
    size: float
    """Edge of the black square, metres."""
    T_obj_tag: F64
    """Pose of the printed tag frame (see `league_ms.perception.tags`) in the body frame."""

    def __post_init__(self) -> None:
        if not 0 <= int(self.tag_id) < TAG36H11_NUM_IDS:
            raise ValueError(
                f"tag id {self.tag_id} is not a tag36h11 id (0..{TAG36H11_NUM_IDS - 1})"
            )
        if not self.size > 0:
            raise ValueError(f"tag {self.tag_id}: size must be positive, got {self.size}")
        problem = transform_problem(self.T_obj_tag)
        if problem is not None:
            raise ValueError(f"tag {self.tag_id}: T_obj_tag: {problem}")
        object.__setattr__(self, "tag_id", int(self.tag_id))
        object.__setattr__(self, "T_obj_tag", _ro(self.T_obj_tag))

    def corners_in_body(self) -> F64:
        """(4, 3) black-square corners in the body frame, `tag_corners` order."""
        return transform_points(self.T_obj_tag, tag_corners(self.size))


@dataclass(frozen=True, eq=False)
class ObjectSpec:
    """A rigid task object and the tags on it."""

    name: str
    tags: tuple[TagMount, ...]
    resting: RestingSpec | None = None
    """How it stands on the table or another object (enables the support prior); None for an
    object that is not always upright on a support."""

    def __post_init__(self) -> None:
        if not self.tags:
            raise ValueError(f"object {self.name!r} has no tags")
        ids = [t.tag_id for t in self.tags]
        if len(set(ids)) != len(ids):
            raise ValueError(f"object {self.name!r} lists a tag id twice: {ids}")
        object.__setattr__(self, "tags", tuple(self.tags))

    @property
    def tag_ids(self) -> tuple[int, ...]:
        return tuple(t.tag_id for t in self.tags)


@dataclass(frozen=True, eq=False)
class DrawerSpec:
    """A prismatic drawer whose front carries one tag."""

    name: str
    tag: TagMount
    """The tag and its pose in the parent frame when the joint is at 0."""
    axis: F64
    """Unit direction (parent frame) in which the joint position grows (opening)."""
    limits: tuple[float, float]
    """Joint range [lower, upper], metres."""
    parent: str | None = None
    """Object whose frame `tag` and `axis` are given in; None for the robot base frame."""
    max_off_axis: float = 0.01
    """Largest accepted tag displacement perpendicular to the axis (and beyond the limits), m."""
    max_rotation_deg: float = 5.0
    """Largest accepted tag rotation away from its mounted orientation (a drawer slides)."""
    floor: DrawerFloor | None = None
    """Its tray floor, a support for objects stowed in the drawer (None: not a support)."""

    def __post_init__(self) -> None:
        axis = np.asarray(self.axis, dtype=np.float64).reshape(-1)
        if axis.shape != (3,) or not np.linalg.norm(axis) > 1e-9:
            raise ValueError(f"drawer {self.name!r}: axis must be a non-zero 3-vector, got {axis}")
        lo, hi = self.limits
        if not lo < hi:
            raise ValueError(f"drawer {self.name!r}: limits {self.limits} need lower < upper")
        object.__setattr__(self, "axis", _ro(axis / np.linalg.norm(axis)))
        object.__setattr__(self, "limits", (float(lo), float(hi)))


@dataclass(frozen=True)
class FusionConfig:
    """How tag poses combine into object and drawer estimates in one frame."""

    max_tag_residual_px: float = 2.0
    """A tag whose corners reproject worse than this (RMS px) under the fused object pose is
    inconsistent with the object's other tags (mis-mounted, moved, or a wrong pose)."""
    refine: bool = True
    """Refine the joint multi-tag pose with Levenberg-Marquardt (solvePnPRefineLM)."""
    corner_sigma_px: float = 0.15
    """Corner noise of a sharp tag assumed for the pose uncertainty (the fit's own residual when
    that is larger)."""
    blur_sigma_per_px: float = 0.1
    """Corner noise added per pixel of edge blur beyond sharp (`TagDetection.blur_px`),
    combined in quadrature: blurred corners are less certain."""
    max_position_std: float = 0.003
    """Refuse an estimate whose position standard deviation is larger (metres). It binds on
    free (6-DoF) estimates: on the hard bench those at <= 3 mm were within 3.1 mm of the truth
    (<= 1.5 mm: within 0.7 mm), and every wrong one (flipped single tags, 17-24 mm off)
    predicted 4.5-11 mm (at 4 mm, one 27 mm off got through). A cube held in the gripper is
    seen by one 40-50 px tag at ~2.6 mm."""
    max_rotation_std_deg: float = 1.0
    """Refuse a free (6-DoF) estimate whose rotation standard deviation (sqrt of the trace of
    its 3x3 rotation covariance) is larger, degrees."""
    max_resting_yaw_std_deg: float = 1.2
    """Refuse an estimate on a support whose yaw standard deviation is larger, degrees. The
    binding case is one near-frontal side tag (predicted 0.6-2 deg at 16-20 px). Tuned on the
    hard bench (seed 0): the largest gate with every accepted estimate inside 5 mm / 2 deg (the
    first one beyond, 3.0 deg off, predicted 1.23); on 96 held-out scenes (seed 1) the worst
    accepted yaw at 1.2 was 1.9 deg. Its yaw errors are biased, not only noisy: a sharp 22 px
    tag predicted 0.85 and was 1.85 deg off in every condition of its scene."""

    def __post_init__(self) -> None:
        if self.blur_sigma_per_px < 0:
            raise ValueError(
                f"FusionConfig.blur_sigma_per_px must be >= 0, got {self.blur_sigma_per_px}"
            )
        for name in (
            "max_tag_residual_px",
            "corner_sigma_px",
            "max_position_std",
            "max_rotation_std_deg",
            "max_resting_yaw_std_deg",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(f"FusionConfig.{name} must be positive, got {getattr(self, name)}")


class ObservationStatus(enum.Enum):
    """Outcome of estimating one object or drawer."""

    OK = "ok"
    NOT_SEEN = "none of its tags was detected and accepted"
    INCONSISTENT = "its tags disagree about its pose"
    AMBIGUOUS = "its one tag has two poses that explain it almost equally well"
    UNCERTAIN = "its pose is too uncertain (small or foreshortened tags)"
    PARENT_MISSING = "the object its tag is measured against is missing"
    OFF_AXIS = "its tag moved off the drawer axis or rotated"
    OUT_OF_RANGE = "its joint position is outside the joint limits"
    TOO_FEW_OBSERVATIONS = "too few consistent observations over the frames"


@dataclass(frozen=True, eq=False)
class ObjectObservation:
    """One frame's estimate of an object."""

    name: str
    T_base_obj: F64
    tag_ids: tuple[int, ...]
    """Tags the estimate uses."""
    reprojection_error_px: float
    """RMS reprojection of the used tags' corners under the estimate."""
    dropped_tags: tuple[int, ...] = ()
    """Tags that were detected but disagreed with the others."""
    support: str | None = None
    """What the estimate was constrained to rest on, None for 6 DoF: "table", an object, a
    drawer (its tray floor), or "<a>|<b> (hidden) on <surface>" for one of objects a, b not seen
    in this frame standing on a surface."""
    position_std: float = float("nan")
    """Standard deviation of the position, metres (nan: unknown); on a support, of (x, y)."""
    rotation_std_deg: float = float("nan")
    """Standard deviation of the rotation, degrees (nan: unknown); on a support, of the yaw."""

    def pq(self) -> tuple[F64, F64]:
        """(position, [w, x, y, z] quaternion), ready for `sapien.Pose` / ManiSkill `Pose`."""
        return pq_from_pose(self.T_base_obj)


@dataclass(frozen=True, eq=False)
class DrawerObservation:
    """One frame's estimate of a drawer joint."""

    name: str
    q: float
    """Joint position, metres, clipped to the limits."""
    tag_id: int
    off_axis: float
    """Distance of the tag from its axis line, metres."""
    rotation_deg: float
    """Tag rotation relative to its mounted orientation."""


@dataclass(frozen=True)
class Miss:
    """Why an object or drawer has no estimate (in one frame, or over a filter window)."""

    name: str
    status: ObservationStatus
    message: str


@dataclass(frozen=True, eq=False)
class FrameEstimate:
    """Objects and drawers estimated from one image, and those that could not be."""

    objects: Mapping[str, ObjectObservation]
    drawers: Mapping[str, DrawerObservation]
    missing: Mapping[str, Miss]
    detections: FrameDetections = field(repr=False)

    @property
    def unknown_tag_ids(self) -> frozenset[int]:
        return self.detections.unknown_ids


def estimate_drawer(
    spec: DrawerSpec, det: TagDetection, T_base_cam: F64, T_base_parent: F64
) -> DrawerObservation | Miss:
    """Joint position of a drawer from its front tag (tries both IPPE solutions for rotation)."""
    T_parent_cam = invert(T_base_parent) @ T_base_cam
    mount = spec.tag.T_obj_tag
    best: tuple[float, float, float] | None = None
    for T_cam_tag in (det.T_cam_tag, det.T_cam_tag_alt):
        if T_cam_tag is None:
            continue
        T = T_parent_cam @ T_cam_tag
        d = T[:3, 3] - mount[:3, 3]
        q = float(d @ spec.axis)
        off = float(np.linalg.norm(d - q * spec.axis))
        rot = rotation_angle_deg(T[:3, :3], mount[:3, :3])
        if best is None or rot < best[2]:
            best = (q, off, rot)
    assert best is not None
    q, off, rot = best
    if off > spec.max_off_axis or rot > spec.max_rotation_deg:
        return Miss(
            spec.name,
            ObservationStatus.OFF_AXIS,
            f"drawer {spec.name!r}: tag {det.tag_id} is {1000 * off:.1f} mm off the axis "
            f"(max {1000 * spec.max_off_axis:.1f}) and rotated {rot:.1f} deg "
            f"(max {spec.max_rotation_deg})",
        )
    lo, hi = spec.limits
    if not lo - spec.max_off_axis <= q <= hi + spec.max_off_axis:
        return Miss(
            spec.name,
            ObservationStatus.OUT_OF_RANGE,
            f"drawer {spec.name!r}: joint position {q:.4f} m is outside the limits [{lo}, {hi}]",
        )
    return DrawerObservation(spec.name, float(np.clip(q, lo, hi)), det.tag_id, off, rot)
