"""Object poses and drawer joint positions from tag detections of one frame.

Chain: T_base_obj = T_base_cam @ T_cam_tag @ inv(T_obj_tag). An object may carry several tags
(different faces): their corners are solved jointly (one PnP over all of them, started from every
single-tag IPPE solution), which removes the single-tag pose-flip ambiguity; a tag that disagrees
with the others is dropped and named, and two tags that disagree make the object INCONSISTENT
rather than a guess. A drawer's joint position is the displacement of the tag on its front
along a known axis, measured in its parent's frame (a tagged cabinet, or the robot base).

Objects with a `resting` spec are then constrained to their support (`league_ms.perception.
resting`): the table, the object below, a drawer's tray floor, or an object hidden under them,
bottom-up, so a single small tag gives an accurate (x, y, yaw). Every estimate carries its
uncertainty (from the PnP Jacobian) and is refused when that is beyond the `FusionConfig` gates
(`max_position_std` / `max_rotation_std_deg`; for resting estimates `max_resting_yaw_std_deg`),
or when it rests on one tag whose two IPPE poses are ambiguous and no support resolves them.

The specs and observation types live in `league_ms.perception.specs` and are re-exported here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from league_ms.perception.detector import FrameDetections, RejectReason, TagDetection
from league_ms.perception.geometry import (
    F64,
    invert,
    rvec_tvec_from_transform,
    transform_from_rvec_tvec,
)
from league_ms.perception.resting import Evidence, Rested, corner_points, resolve_resting
from league_ms.perception.specs import (
    DrawerObservation,
    DrawerSpec,
    FrameEstimate,
    FusionConfig,
    Miss,
    ObjectObservation,
    ObjectSpec,
    ObservationStatus,
    TagMount,
    estimate_drawer,
)
from league_ms.perception.support import RestingSpec, SupportConfig, pose_uncertainty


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


def _uncertain(
    name: str, pos: float, rot: float, max_rot: float, config: FusionConfig
) -> Miss | None:
    if pos <= config.max_position_std and rot <= max_rot:
        return None
    return Miss(
        name,
        ObservationStatus.UNCERTAIN,
        f"object {name!r}: pose uncertainty {1000 * pos:.1f} mm / {rot:.2f} deg exceeds "
        f"{1000 * config.max_position_std:.1f} mm / {max_rot} deg",
    )


def _resting_observation(
    name: str, r: Rested, seen: Sequence[TagDetection], dropped: Sequence[int], config: FusionConfig
) -> ObjectObservation | Miss:
    used = tuple(d.tag_id for d in r.used)
    dropped = tuple(sorted({d.tag_id for d in seen if d.tag_id not in used} | set(dropped)))
    miss = _uncertain(name, r.position_std, r.yaw_std_deg, config.max_resting_yaw_std_deg, config)
    if miss is not None:
        return miss
    return ObjectObservation(
        name, r.T_base_obj, used, r.rms_px, dropped, r.support, r.position_std, r.yaw_std_deg
    )


def _free_observation(
    spec: ObjectSpec, f: Fused, T_base_cam: F64, K: F64, config: FusionConfig
) -> ObjectObservation | Miss:
    name = spec.name
    if len(f.used) == 1 and f.used[0].ambiguous:
        d = f.used[0]
        return Miss(
            name,
            ObservationStatus.AMBIGUOUS,
            f"object {name!r}: only tag {d.tag_id} is seen and its two poses explain it almost "
            f"equally well (ambiguity ratio {d.ambiguity_ratio:.2f}); nothing it rests on decides",
        )
    obj, img, sigma = corner_points(spec, f.used, config)
    pos, rot = pose_uncertainty(obj, img, f.T_cam_obj, K, sigma)
    miss = _uncertain(name, pos, rot, config.max_rotation_std_deg, config)
    if miss is not None:
        return miss
    used = tuple(d.tag_id for d in f.used)
    return ObjectObservation(
        name, T_base_cam @ f.T_cam_obj, used, f.rms_px, f.dropped, None, pos, rot
    )


def _evidence(spec: ObjectSpec, fused: Fused | None, seen: Sequence[TagDetection]) -> Evidence:
    """The 6-DoF hypotheses the resting fit starts from: the fused pose and its alternatives,
    or, for tags that disagree, each tag alone with both of its IPPE poses."""
    if fused is not None:
        return Evidence(spec, ((fused.used, (fused.T_cam_obj, *fused.alternatives)),), True)
    mounts = {m.tag_id: m for m in spec.tags}
    hyps = []
    for d in seen:
        T_tag_obj = invert(mounts[d.tag_id].T_obj_tag)
        starts = tuple(T @ T_tag_obj for T in (d.T_cam_tag, d.T_cam_tag_alt) if T is not None)
        hyps.append(((d,), starts))
    return Evidence(spec, tuple(hyps), False)


def _drawer_observations(
    drawers: Sequence[DrawerSpec],
    detections: FrameDetections,
    objects: dict[str, ObjectObservation],
    missing: dict[str, Miss],
) -> dict[str, DrawerObservation]:
    by_id, T_base_cam = detections.by_id, detections.camera.T_base_cam
    out: dict[str, DrawerObservation] = {}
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
        elif dspec.parent in objects:
            T_base_parent = objects[dspec.parent].T_base_obj
        else:
            missing[dspec.name] = Miss(
                dspec.name,
                ObservationStatus.PARENT_MISSING,
                f"drawer {dspec.name!r}: parent object {dspec.parent!r} is missing",
            )
            continue
        result = estimate_drawer(dspec, det, T_base_cam, T_base_parent)
        if isinstance(result, Miss):
            missing[dspec.name] = result
        else:
            out[dspec.name] = result
    return out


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
    K, T_base_cam = detections.camera.K, detections.camera.T_base_cam
    by_id = detections.by_id
    obs: dict[str, ObjectObservation] = {}
    missing: dict[str, Miss] = {}
    seen: dict[str, list[TagDetection]] = {}
    fused: dict[str, Fused | None] = {}
    for spec in objects:
        seen[spec.name] = [by_id[t] for t in spec.tag_ids if t in by_id]
        if not seen[spec.name]:
            missing[spec.name] = Miss(
                spec.name,
                ObservationStatus.NOT_SEEN,
                f"object {spec.name!r}: {_not_seen_message(spec.tag_ids, detections)}",
            )
            continue
        fused[spec.name] = fuse_object(spec, seen[spec.name], K, config)
    evidence = {
        s.name: _evidence(s, fused[s.name], seen[s.name])
        for s in objects
        if s.name in fused and s.resting is not None
    }
    resolved = resolve_resting(objects, evidence, drawers, by_id, T_base_cam, K, config, support)
    for spec in objects:
        name, f = spec.name, fused.get(spec.name)
        if name in resolved:
            dropped = f.dropped if f is not None else ()
            result = _resting_observation(name, resolved[name], seen[name], dropped, config)
        elif name in fused and f is None:
            result = Miss(
                name,
                ObservationStatus.INCONSISTENT,
                f"object {name!r}: tags {[d.tag_id for d in seen[name]]} give poses that "
                f"disagree by more than {config.max_tag_residual_px} px reprojection",
            )
        elif f is not None:
            result = _free_observation(spec, f, T_base_cam, K, config)
        else:
            continue
        if isinstance(result, Miss):
            missing[name] = result
        else:
            obs[name] = result
    drawer_obs = _drawer_observations(drawers, detections, obs, missing)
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
