"""Object poses and drawer joint positions from tag detections of one frame.

Chain: T_base_obj = T_base_cam @ T_cam_tag @ inv(T_obj_tag). An object may carry several tags
(different faces): their corners are solved jointly (one PnP over all of them, started from every
single-tag IPPE solution), which removes the single-tag pose-flip ambiguity; a tag that disagrees
with the others is dropped and named, and two tags that disagree make the object INCONSISTENT
rather than a guess. A drawer's joint position is the displacement of the tag on its front
along a known axis, measured in its parent's frame (a tagged cabinet, or the robot base).
"""

from __future__ import annotations

import enum
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike

from league_ms.perception.detector import FrameDetections, RejectReason, TagDetection
from league_ms.perception.geometry import (
    F64,
    invert,
    pq_from_pose,
    rotation_angle_deg,
    rvec_tvec_from_transform,
    transform_from_rvec_tvec,
    transform_points,
    transform_problem,
)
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

    def __post_init__(self) -> None:
        if not self.max_tag_residual_px > 0:
            raise ValueError(
                f"FusionConfig.max_tag_residual_px must be positive, got {self.max_tag_residual_px}"
            )


class ObservationStatus(enum.Enum):
    """Outcome of estimating one object or drawer."""

    OK = "ok"
    NOT_SEEN = "none of its tags was detected and accepted"
    INCONSISTENT = "its tags disagree about its pose"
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


def _reprojection(obj: F64, img: F64, T_cam_obj: F64, K: F64) -> F64:
    """Per-point reprojection distances (pixels) of body points under a camera-frame pose."""
    rvec, tvec = rvec_tvec_from_transform(T_cam_obj)
    proj, _ = cv2.projectPoints(obj, rvec, tvec, K, None)
    return np.linalg.norm(proj.reshape(-1, 2) - img, axis=1)


def _rms(d: F64) -> float:
    return float(np.sqrt(np.mean(d**2)))


def _not_seen_message(tag_ids: Sequence[int], detections: FrameDetections) -> str:
    reasons = {r.tag_id: r.message for r in detections.rejected if r.tag_id in tag_ids}
    parts = [reasons.get(t, f"tag {t} not detected") for t in tag_ids]
    return "; ".join(parts)


def fuse_object(
    spec: ObjectSpec, dets: Sequence[TagDetection], K: F64, config: FusionConfig
) -> tuple[F64, float, tuple[int, ...], tuple[int, ...]] | None:
    """Joint camera-frame pose of an object from its detected tags.

    Returns (T_cam_obj, rms px, used tag ids, dropped tag ids), or None if the tags disagree and
    no majority is left to decide (two tags that disagree, say).
    """
    mounts = {m.tag_id: m for m in spec.tags}
    used = list(dets)
    dropped: list[int] = []
    while used:
        obj = np.concatenate([mounts[d.tag_id].corners_in_body() for d in used])
        img = np.concatenate([d.corners for d in used])
        candidates = []
        for d in used:
            T_tag_obj = invert(mounts[d.tag_id].T_obj_tag)
            for T in (d.T_cam_tag, d.T_cam_tag_alt):
                if T is not None:
                    candidates.append(T @ T_tag_obj)
        errs = [_rms(_reprojection(obj, img, T, K)) for T in candidates]
        T_best = candidates[int(np.argmin(errs))]
        if len(used) > 1 and config.refine:
            rvec, tvec = rvec_tvec_from_transform(T_best)
            rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, None, rvec, tvec)
            T_best = transform_from_rvec_tvec(rvec, tvec)
        per_point = _reprojection(obj, img, T_best, K)
        per_tag = [_rms(per_point[4 * i : 4 * i + 4]) for i in range(len(used))]
        worst = int(np.argmax(per_tag))
        if per_tag[worst] <= config.max_tag_residual_px:
            return T_best, _rms(per_point), tuple(d.tag_id for d in used), tuple(dropped)
        if len(used) <= 2:
            return None
        dropped.append(used.pop(worst).tag_id)
    return None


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


def estimate_frame(
    detections: FrameDetections,
    objects: Sequence[ObjectSpec],
    drawers: Sequence[DrawerSpec] = (),
    config: FusionConfig | None = None,
) -> FrameEstimate:
    """Estimate every configured object and drawer from one frame's detections."""
    config = config or FusionConfig()
    camera = detections.camera
    by_id = detections.by_id
    obs: dict[str, ObjectObservation] = {}
    missing: dict[str, Miss] = {}
    for spec in objects:
        seen = [by_id[t] for t in spec.tag_ids if t in by_id]
        if not seen:
            missing[spec.name] = Miss(
                spec.name,
                ObservationStatus.NOT_SEEN,
                f"object {spec.name!r}: {_not_seen_message(spec.tag_ids, detections)}",
            )
            continue
        fused = fuse_object(spec, seen, camera.K, config)
        if fused is None:
            missing[spec.name] = Miss(
                spec.name,
                ObservationStatus.INCONSISTENT,
                f"object {spec.name!r}: tags {[d.tag_id for d in seen]} give poses that disagree "
                f"by more than {config.max_tag_residual_px} px reprojection",
            )
            continue
        T_cam_obj, err, used, dropped = fused
        obs[spec.name] = ObjectObservation(
            spec.name, camera.T_base_cam @ T_cam_obj, used, err, dropped
        )
    drawer_obs: dict[str, DrawerObservation] = {}
    for dspec in drawers:
        det = by_id.get(dspec.tag.tag_id)
        if det is None:
            missing[dspec.name] = Miss(
                dspec.name,
                ObservationStatus.NOT_SEEN,
                f"drawer {dspec.name!r}: {_not_seen_message([dspec.tag.tag_id], detections)}",
            )
            continue
        if dspec.parent is None:
            T_base_parent = np.eye(4)
        elif dspec.parent in obs:
            T_base_parent = obs[dspec.parent].T_base_obj
        else:
            missing[dspec.name] = Miss(
                dspec.name,
                ObservationStatus.PARENT_MISSING,
                f"drawer {dspec.name!r}: parent object {dspec.parent!r} is missing",
            )
            continue
        result = estimate_drawer(dspec, det, camera.T_base_cam, T_base_parent)
        if isinstance(result, Miss):
            missing[dspec.name] = result
        else:
            drawer_obs[dspec.name] = result
    return FrameEstimate(obs, drawer_obs, missing, detections)


__all__ = [
    "DrawerObservation",
    "DrawerSpec",
    "FrameEstimate",
    "FusionConfig",
    "Miss",
    "ObjectObservation",
    "ObjectSpec",
    "ObservationStatus",
    "RejectReason",
    "TagMount",
    "estimate_drawer",
    "estimate_frame",
    "fuse_object",
]
