"""Object poses and drawer joint positions from tag detections of one frame.

Chain: T_base_obj = T_base_cam @ T_cam_tag @ inv(T_obj_tag). An object may carry several tags
(different faces): their corners are solved jointly (one PnP over all of them, started from every
single-tag IPPE solution), which removes the single-tag pose-flip ambiguity; a tag that disagrees
with the others is dropped and named, and two tags that disagree make the object INCONSISTENT
rather than a guess. A drawer's joint position is the displacement of the tag on its front
along a known axis, measured in its parent's frame (a tagged cabinet, or the robot base).

Objects with a `resting` spec are then constrained to their support (`league_ms.perception.
support`): the table or the object below, bottom-up, so a single small tag gives an accurate
(x, y, yaw). Every estimate carries its uncertainty (from the PnP Jacobian) and is refused when
that is beyond `FusionConfig.max_position_std` / `max_rotation_std_deg`, or when it rests on one
tag whose two IPPE poses are ambiguous and no support resolves them.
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
from league_ms.perception.support import (
    TABLE,
    DrawerFloor,
    RestingSpec,
    SupportConfig,
    fit_resting,
    height_std,
    pose_covariance,
    pose_uncertainty,
    tilt_deg,
    yaw_of,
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
    predicted 4.5-11 mm. A cube held in the gripper is seen by one 40-50 px tag at ~2.6 mm."""
    max_rotation_std_deg: float = 1.0
    """Refuse an estimate whose rotation standard deviation is larger (degrees). The binding
    case is the yaw of one near-frontal side tag on its support (predicted 0.6-1.7 deg at
    16-20 px): on the hard bench errors stayed within 1.2 deg at <= 1.0, and reached 3.2 deg
    at 1.5."""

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
    """What the estimate was constrained to rest on ("table" or an object), None for 6 DoF."""
    position_std: float = float("nan")
    """Standard deviation of the position, metres (nan: unknown)."""
    rotation_std_deg: float = float("nan")
    """Standard deviation of the rotation, degrees (nan: unknown)."""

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


@dataclass(frozen=True, eq=False)
class Fused:
    """An object's joint 6-DoF pose in the camera frame from its consistent tags."""

    T_cam_obj: F64
    rms_px: float
    """RMS reprojection of the used corners."""
    used: tuple[TagDetection, ...]
    dropped: tuple[int, ...]
    """Tags that disagreed with the others and were left out."""
    alternatives: tuple[F64, ...] = ()
    """Other poses the corners allow (one tag: its other IPPE solution)."""


def fuse_object(
    spec: ObjectSpec, dets: Sequence[TagDetection], K: F64, config: FusionConfig
) -> Fused | None:
    """Joint camera-frame pose of an object from its detected tags.

    None if the tags disagree and no majority is left to decide (two tags that disagree, say).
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
        best = int(np.argmin(errs))
        T_best = candidates[best]
        if len(used) > 1 and config.refine:
            rvec, tvec = rvec_tvec_from_transform(T_best)
            rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, None, rvec, tvec)
            T_best = transform_from_rvec_tvec(rvec, tvec)
        per_point = _reprojection(obj, img, T_best, K)
        per_tag = [_rms(per_point[4 * i : 4 * i + 4]) for i in range(len(used))]
        worst = int(np.argmax(per_tag))
        if per_tag[worst] <= config.max_tag_residual_px:
            alts = tuple(T for i, T in enumerate(candidates) if i != best) if len(used) == 1 else ()
            return Fused(T_best, _rms(per_point), tuple(used), tuple(dropped), alts)
        if len(used) <= 2:
            return None
        dropped.append(used.pop(worst).tag_id)
    return None


@dataclass(frozen=True, eq=False)
class _Rested:
    """A support-constrained candidate of one object."""

    T_base_obj: F64
    used: tuple[TagDetection, ...]
    support: str
    rms_px: float
    position_std: float
    yaw_std_deg: float
    gap: float
    """Distance of the start's bottom from the support surface, metres."""


def _points(
    spec: ObjectSpec, used: Sequence[TagDetection], config: FusionConfig
) -> tuple[F64, F64, F64]:
    """Body corners, their pixels and each corner's noise (px) of the used tags."""
    mounts = {m.tag_id: m for m in spec.tags}
    obj = np.concatenate([mounts[d.tag_id].corners_in_body() for d in used])
    sigma = [np.hypot(config.corner_sigma_px, config.blur_sigma_per_px * d.blur_px) for d in used]
    return obj, np.concatenate([d.corners for d in used]), np.repeat(sigma, 4)


@dataclass(frozen=True, eq=False)
class _Surface:
    """A horizontal support surface: its frame (origin at its centre, on top) and extent."""

    name: str
    T_base: F64
    half_xy: tuple[float, float]


def _object_surface(name: str, r: _Rested, rest: RestingSpec) -> _Surface:
    T = r.T_base_obj.copy()
    T[2, 3] += rest.top
    return _Surface(name, T, rest.half_xy)


def _drawer_surfaces(
    drawers: Sequence[DrawerSpec],
    by_id: Mapping[int, TagDetection],
    resolved: Mapping[str, _Rested],
    T_base_cam: F64,
) -> list[_Surface]:
    """Tray floors of the drawers whose parent is resolved (or the base) and whose tag is seen."""
    out = []
    for d in drawers:
        det = by_id.get(d.tag.tag_id)
        if d.floor is None or det is None:
            continue
        if d.parent is None:
            T_parent = np.eye(4)
        elif d.parent in resolved:
            T_parent = resolved[d.parent].T_base_obj
        else:
            continue
        joint = estimate_drawer(d, det, T_base_cam, T_parent)
        if isinstance(joint, Miss):
            continue
        local = np.array([*d.floor.centre_xy, d.floor.height]) + joint.q * d.axis
        T = T_parent.copy()
        T[:3, 3] = T_parent[:3, :3] @ local + T_parent[:3, 3]
        out.append(_Surface(d.name, T, d.floor.half_xy))
    return out


def _supports(xy: F64, surfaces: Sequence[_Surface], cfg: SupportConfig) -> list[tuple[str, float]]:
    """(name, height) of the surfaces that could carry an object centred at `xy`: those whose
    footprint holds it, or the table where none does (the table under a cube, a carcass or a
    tray is covered by it)."""
    out = []
    m = cfg.footprint_margin
    for s in surfaces:
        local = s.T_base[:2, :2].T @ (xy - s.T_base[:2, 3])
        hx, hy = s.half_xy
        if abs(local[0]) <= hx + m and abs(local[1]) <= hy + m:
            out.append((s.name, float(s.T_base[2, 3])))
    return out or [(TABLE, cfg.table_z)]


def _rest(
    spec: ObjectSpec,
    hypotheses: Sequence[tuple[tuple[TagDetection, ...], Sequence[F64]]],
    surfaces: Sequence[_Surface],
    T_base_cam: F64,
    K: F64,
    fusion: FusionConfig,
    cfg: SupportConfig,
) -> list[_Rested]:
    """Every constrained fit of `spec` that explains its tags' corners, best first.

    Each hypothesis is a set of tags and the camera-frame poses to start from (the fused pose,
    its IPPE alternative); a start must be upright within `max_tilt_deg` and its bottom within
    `max_height_gap` of a surface under its centre.
    """
    rest = spec.resting
    assert rest is not None
    T_cam_base = invert(T_base_cam)
    fits: list[_Rested] = []
    for used, starts in hypotheses:
        obj, img, sigma = _points(spec, used, fusion)
        for T_cam_obj in starts:
            T = T_base_cam @ T_cam_obj
            if tilt_deg(T[:3, :3]) > cfg.max_tilt_deg:
                continue
            bottom = T[2, 3] + rest.bottom
            sz = height_std(pose_covariance(obj, img, T_cam_obj, K, sigma), T_base_cam[:3, :3])
            allowed = min(cfg.max_height_gap, max(cfg.min_height_gap, cfg.height_gap_sigmas * sz))
            for name, height in _supports(T[:2, 3], surfaces, cfg):
                if abs(bottom - height) > allowed:
                    continue
                fit = fit_resting(
                    obj,
                    img,
                    K,
                    T_cam_base,
                    height - rest.bottom,
                    (T[0, 3], T[1, 3], yaw_of(T[:3, :3])),
                    sigma,
                )
                if fit is None:
                    continue
                per_tag = np.sqrt(np.mean(fit.residual_px.reshape(-1, 4) ** 2, axis=1))
                if per_tag.max() > cfg.max_residual_px:
                    continue
                fits.append(
                    _Rested(
                        fit.T_base_obj,
                        tuple(used),
                        name,
                        _rms(fit.residual_px),
                        fit.position_std,
                        fit.yaw_std_deg,
                        abs(bottom - height),
                    )
                )
    # more tags first, then the surface nearest the 6-DoF estimate (one small tag's corners fit
    # on a tray floor 14 mm up about as well as on the table), then the best fit
    fits.sort(key=lambda f: (-len(f.used), round(f.gap, 3), f.rms_px))
    return fits


def _distinct(fits: Sequence[_Rested], pos: float = 0.005, rot_deg: float = 3.0) -> list[_Rested]:
    """One fit per distinct pose (several starts usually converge to the same one)."""
    out: list[_Rested] = []
    for f in fits:
        if all(
            np.linalg.norm(f.T_base_obj[:3, 3] - g.T_base_obj[:3, 3]) > pos
            or rotation_angle_deg(f.T_base_obj[:3, :3], g.T_base_obj[:3, :3]) > rot_deg
            for g in out
        ):
            out.append(f)
    return out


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


def _uncertain(name: str, pos: float, rot: float, config: FusionConfig) -> Miss | None:
    if pos <= config.max_position_std and rot <= config.max_rotation_std_deg:
        return None
    return Miss(
        name,
        ObservationStatus.UNCERTAIN,
        f"object {name!r}: pose uncertainty {1000 * pos:.1f} mm / {rot:.2f} deg exceeds "
        f"{1000 * config.max_position_std:.1f} mm / {config.max_rotation_std_deg} deg",
    )


def estimate_frame(
    detections: FrameDetections,
    objects: Sequence[ObjectSpec],
    drawers: Sequence[DrawerSpec] = (),
    config: FusionConfig | None = None,
    support: SupportConfig | None = None,
) -> FrameEstimate:
    """Estimate every configured object and drawer from one frame's detections."""
    config = config or FusionConfig()
    support = support or SupportConfig()
    camera = detections.camera
    K, T_base_cam = camera.K, camera.T_base_cam
    by_id = detections.by_id
    specs = {o.name: o for o in objects}
    obs: dict[str, ObjectObservation] = {}
    missing: dict[str, Miss] = {}
    fused: dict[str, Fused] = {}
    disagree: dict[str, list[TagDetection]] = {}
    for spec in objects:
        seen = [by_id[t] for t in spec.tag_ids if t in by_id]
        if not seen:
            missing[spec.name] = Miss(
                spec.name,
                ObservationStatus.NOT_SEEN,
                f"object {spec.name!r}: {_not_seen_message(spec.tag_ids, detections)}",
            )
            continue
        f = fuse_object(spec, seen, K, config)
        if f is None:
            disagree[spec.name] = seen
        else:
            fused[spec.name] = f

    # support prior, bottom-up so that what carries an object is resolved before it
    def start_height(name: str) -> float:
        f = fused.get(name)
        T = f.T_cam_obj if f is not None else disagree[name][0].T_cam_tag
        return float((T_base_cam @ T)[2, 3])

    resolved: dict[str, _Rested] = {}
    resting = [n for n in (*fused, *disagree) if support.enabled and specs[n].resting is not None]
    for name in sorted(resting, key=start_height):
        spec = specs[name]
        surfaces = [
            _object_surface(n, r, specs[n].resting) for n, r in resolved.items()
        ] + _drawer_surfaces(drawers, by_id, resolved, T_base_cam)
        if name in fused:
            f = fused[name]
            fits = _rest(
                spec,
                [(f.used, [f.T_cam_obj, *f.alternatives])],
                surfaces,
                T_base_cam,
                K,
                config,
                support,
            )
            # tags that agree in 6 DoF but not on the support: the object is not resting (held
            # a centimetre up, tipped); dropping tags until one fits would pull it down
            if fits:
                resolved[name] = fits[0]
            continue
        # tags that disagree in 6 DoF: the support decides if exactly one of them rests on it
        mounts = {m.tag_id: m for m in spec.tags}
        hyps = []
        for d in disagree[name]:
            T_tag_obj = invert(mounts[d.tag_id].T_obj_tag)
            starts = [T @ T_tag_obj for T in (d.T_cam_tag, d.T_cam_tag_alt) if T is not None]
            hyps.append(((d,), starts))
        fits = _distinct(_rest(spec, hyps, surfaces, T_base_cam, K, config, support))
        if len(fits) == 1:
            resolved[name] = fits[0]

    for spec in objects:
        name = spec.name
        if name in resolved:
            r = resolved[name]
            seen_ids = fused[name].used if name in fused else disagree[name]
            used = tuple(d.tag_id for d in r.used)
            dropped = tuple(
                sorted(
                    {d.tag_id for d in seen_ids if d.tag_id not in used}
                    | set(fused[name].dropped if name in fused else ())
                )
            )
            miss = _uncertain(name, r.position_std, r.yaw_std_deg, config)
            if miss is not None:
                missing[name] = miss
                continue
            obs[name] = ObjectObservation(
                name,
                r.T_base_obj,
                used,
                r.rms_px,
                dropped,
                r.support,
                r.position_std,
                r.yaw_std_deg,
            )
        elif name in disagree:
            missing[name] = Miss(
                name,
                ObservationStatus.INCONSISTENT,
                f"object {name!r}: tags {[d.tag_id for d in disagree[name]]} give poses that "
                f"disagree by more than {config.max_tag_residual_px} px reprojection",
            )
        elif name in fused:
            f = fused[name]
            if len(f.used) == 1 and f.used[0].ambiguous:
                d = f.used[0]
                missing[name] = Miss(
                    name,
                    ObservationStatus.AMBIGUOUS,
                    f"object {name!r}: only tag {d.tag_id} is seen and its two poses explain it "
                    f"almost equally well (ambiguity ratio {d.ambiguity_ratio:.2f}); nothing it "
                    "rests on decides",
                )
                continue
            obj, img, sigma = _points(spec, f.used, config)
            pos, rot = pose_uncertainty(obj, img, f.T_cam_obj, K, sigma)
            miss = _uncertain(name, pos, rot, config)
            if miss is not None:
                missing[name] = miss
                continue
            obs[name] = ObjectObservation(
                name,
                T_base_cam @ f.T_cam_obj,
                tuple(d.tag_id for d in f.used),
                f.rms_px,
                f.dropped,
                None,
                pos,
                rot,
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
    "Fused",
    "FusionConfig",
    "Miss",
    "ObjectObservation",
    "ObjectSpec",
    "ObservationStatus",
    "RejectReason",
    "RestingSpec",
    "SupportConfig",
    "TagMount",
    "estimate_drawer",
    "estimate_frame",
    "fuse_object",
]
