"""Camera-to-base extrinsic calibration: from tags at known poses, and hand-eye (AX = XB).

1. `calibrate_extrinsic`: tags whose poses in the base frame are known (a printed board placed
   at a measured spot, or one tag at a known table pose) are seen by the fixed camera; one PnP
   over all their corners in all frames (started from every single-tag IPPE solution, refined
   with Levenberg-Marquardt) gives T_base_cam, and the corner reprojection error is reported per
   tag and overall.
2. Hand-eye, for a camera that cannot see tags at known poses: the robot moves a tag (eye-to-hand)
   or the camera (eye-in-hand) through several poses. OpenCV 5.0's Python wheel no longer exposes
   `cv2.calibrateHandEye`, so both solvers are here: Park & Martin's axis alignment (the method
   the notes found reliable for a fixed camera; OpenCV's default TSAI fails there) and the linear
   quaternion solve; `hand_eye_cross_check` runs both and reports how far they disagree.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import combinations

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from league_ms.perception.camera import CameraModel
from league_ms.perception.detector import DetectorConfig, FrameDetections, TagDetector
from league_ms.perception.errors import CalibrationError
from league_ms.perception.geometry import (
    F64,
    average_poses,
    invert,
    make_transform,
    matrix_to_quat,
    pose_distance,
    pq_from_pose,
    quat_to_matrix,
    rvec_tvec_from_transform,
    transform_from_rvec_tvec,
)
from league_ms.perception.objects import TagMount


# ---------------------------------------------------------------------------- tag boards
@dataclass(frozen=True, eq=False)
class TagBoard:
    """Tags printed on one flat sheet; `T_obj_tag` of each mount is its pose on the board."""

    tags: tuple[TagMount, ...]

    @classmethod
    def grid(
        cls, rows: int, cols: int, tag_size: float, spacing: float, first_id: int = 0
    ) -> TagBoard:
        """rows x cols tags, centre-to-centre `spacing` apart, ids row-major from `first_id`.

        Board frame: origin at the grid centre, x along a row, y towards the first row, z out of
        the printed face (the same convention as a single tag).
        """
        if spacing < tag_size * 10 / 8:
            raise ValueError(f"TagBoard.grid: spacing {spacing} overlaps tags of size {tag_size}")
        tags = []
        for r in range(rows):
            for c in range(cols):
                x = (c - (cols - 1) / 2) * spacing
                y = ((rows - 1) / 2 - r) * spacing
                tags.append(
                    TagMount(
                        first_id + r * cols + c, tag_size, make_transform(np.eye(3), [x, y, 0.0])
                    )
                )
        return cls(tuple(tags))

    def placed(self, T_base_board: ArrayLike) -> tuple[TagMount, ...]:
        """The board's tags with their poses in the base frame (for `calibrate_extrinsic`)."""
        T = np.asarray(T_base_board, dtype=np.float64)
        return tuple(TagMount(t.tag_id, t.size, T @ t.T_obj_tag) for t in self.tags)


# ---------------------------------------------------------------------------- extrinsic from tags
@dataclass(frozen=True, eq=False)
class ExtrinsicCalibration:
    """A camera pose recovered from tags at known base-frame poses."""

    T_base_cam: F64
    rms_px: float
    """RMS corner reprojection error over all frames, pixels."""
    max_px: float
    """Worst corner reprojection error, pixels."""
    per_tag_rms_px: Mapping[int, float]
    n_points: int
    n_frames: int
    unseen_tags: tuple[int, ...]
    """Known tags never detected in any frame."""

    def apply(self, camera: CameraModel) -> CameraModel:
        """`camera` with this extrinsic."""
        return camera.with_extrinsic(self.T_base_cam)

    def as_config_pose(self) -> dict[str, list[float]]:
        """`{p: [...], q: [w, x, y, z]}` to paste into a config's `camera.T_base_cam`."""
        p, q = pq_from_pose(self.T_base_cam)
        return {"p": [round(float(v), 6) for v in p], "q": [round(float(v), 6) for v in q]}


def _project_err(obj: F64, img: F64, T_cam_base: F64, K: F64) -> F64:
    rvec, tvec = rvec_tvec_from_transform(T_cam_base)
    proj, _ = cv2.projectPoints(obj, rvec, tvec, K, None)
    return np.linalg.norm(proj.reshape(-1, 2) - img, axis=1)


def calibrate_extrinsic(
    frames: Sequence[FrameDetections],
    known_tags: Sequence[TagMount],
    max_rms_px: float = 1.0,
) -> ExtrinsicCalibration:
    """T_base_cam of a fixed camera from detections of tags whose base-frame poses are known.

    `known_tags[i].T_obj_tag` is the tag's pose in the robot base frame (see `TagBoard.placed`).
    Raises `CalibrationError` if no known tag is seen or the RMS error exceeds `max_rms_px`.
    """
    if not frames:
        raise CalibrationError("calibrate_extrinsic: no frames given")
    known = {t.tag_id: t for t in known_tags}
    K = frames[0].camera.K
    obj, img, ids, candidates = [], [], [], []
    for fd in frames:
        for d in fd.detections:
            if d.tag_id not in known:
                continue
            mount = known[d.tag_id]
            if abs(mount.size - d.size) > 1e-9:
                raise CalibrationError(
                    f"tag {d.tag_id}: detected with size {d.size} but the known pose says "
                    f"{mount.size}"
                )
            obj.append(mount.corners_in_body())
            img.append(d.corners)
            ids += [d.tag_id] * 4
            T_tag_base = invert(mount.T_obj_tag)
            candidates += [T @ T_tag_base for T in (d.T_cam_tag, d.T_cam_tag_alt) if T is not None]
    if not obj:
        rejected = sorted({(r.tag_id, r.reason.name) for fd in frames for r in fd.rejected})
        raise CalibrationError(
            f"none of the known tags {sorted(known)} was accepted in {len(frames)} frame(s); "
            f"rejected detections: {rejected or 'none'}"
        )
    P, p, id_arr = np.concatenate(obj), np.concatenate(img), np.array(ids)
    errs = [float(np.sqrt(np.mean(_project_err(P, p, T, K) ** 2))) for T in candidates]
    rvec, tvec = rvec_tvec_from_transform(candidates[int(np.argmin(errs))])
    rvec, tvec = cv2.solvePnPRefineLM(P, p, K, None, rvec, tvec)
    T_cam_base = transform_from_rvec_tvec(rvec, tvec)
    e = _project_err(P, p, T_cam_base, K)
    per_tag = {int(t): float(np.sqrt(np.mean(e[id_arr == t] ** 2))) for t in np.unique(id_arr)}
    result = ExtrinsicCalibration(
        invert(T_cam_base),
        float(np.sqrt(np.mean(e**2))),
        float(e.max()),
        per_tag,
        len(P),
        len(frames),
        tuple(sorted(set(known) - set(per_tag))),
    )
    if result.rms_px > max_rms_px:
        worst = sorted(per_tag.items(), key=lambda kv: -kv[1])[:3]
        raise CalibrationError(
            f"extrinsic reprojection RMS {result.rms_px:.2f} px > {max_rms_px} px; worst tags "
            f"(id, px): {[(i, round(v, 2)) for i, v in worst]}; check the known tag poses and sizes"
        )
    return result


def calibrate_extrinsic_from_images(
    images: Sequence[NDArray],
    camera: CameraModel,
    known_tags: Sequence[TagMount],
    detector: DetectorConfig | None = None,
    max_rms_px: float = 1.0,
) -> ExtrinsicCalibration:
    """Detect the known tags in `images` of `camera` (intrinsics) and `calibrate_extrinsic`."""
    det = TagDetector(camera, {t.tag_id: t.size for t in known_tags}, detector)
    return calibrate_extrinsic([det.detect(im) for im in images], known_tags, max_rms_px)


# ---------------------------------------------------------------------------- hand-eye
class HandEyeMethod(enum.Enum):
    """Rotation solver for AX = XB (the translation is linear least squares for both)."""

    PARK = "park"
    """Park & Martin 1994: align the rotation axes (log maps) by orthogonal Procrustes."""
    QUATERNION = "quaternion"
    """Linear solve of q_A * q_X = q_X * q_B (as in Horaud & Dornaika / Chou & Kamel)."""


@dataclass(frozen=True, eq=False)
class HandEyeResult:
    """Solution of a hand-eye calibration and how consistently it explains the samples."""

    X: F64
    """Eye-to-hand: T_base_cam. Eye-in-hand: T_gripper_cam."""
    T_fixed: F64
    """The other constant: eye-to-hand T_gripper_target, eye-in-hand T_base_target."""
    method: HandEyeMethod
    translation_residual: float
    """RMS distance of the per-sample `T_fixed` from their mean, metres."""
    rotation_residual_deg: float
    """RMS rotation of the per-sample `T_fixed` from their mean, degrees."""
    n_samples: int


def _log_rotation(R: F64) -> F64:
    rvec, _ = cv2.Rodrigues(R)
    return rvec.reshape(3)


def _quat_left(q: F64) -> F64:
    w, x, y, z = q
    return np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])


def _quat_right(q: F64) -> F64:
    w, x, y, z = q
    return np.array([[w, -x, -y, -z], [x, w, z, -y], [y, -z, w, x], [z, y, -x, w]])


def solve_ax_xb(As: Sequence[F64], Bs: Sequence[F64], method: HandEyeMethod) -> F64:
    """X with A_i X = X B_i for relative motions A_i, B_i (at least two non-parallel axes)."""
    if len(As) < 2:
        raise CalibrationError(f"hand-eye needs at least 2 relative motions, got {len(As)}")
    alphas = np.stack([_log_rotation(A[:3, :3]) for A in As])
    betas = np.stack([_log_rotation(B[:3, :3]) for B in Bs])
    s = np.linalg.svd(alphas, compute_uv=False)
    if s[1] < 1e-3 * max(s[0], 1e-12) or s[0] < np.radians(1.0):
        raise CalibrationError(
            "hand-eye is degenerate: the robot motions rotate about fewer than two distinct axes "
            f"(singular values of the rotation axes {np.round(s, 4).tolist()}); add poses that "
            "rotate the wrist about different axes"
        )
    if method is HandEyeMethod.PARK:
        H = alphas.T @ betas  # sum alpha_i beta_i^T; alpha_i = R_X beta_i
        U, _, Vt = np.linalg.svd(H)
        R = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    else:
        rows = []
        for A, B in zip(As, Bs, strict=True):
            qa, qb = matrix_to_quat(A[:3, :3]), matrix_to_quat(B[:3, :3])  # both w >= 0
            rows.append(_quat_left(qa) - _quat_right(qb))
        _, _, Vt = np.linalg.svd(np.concatenate(rows))
        R = quat_to_matrix(Vt[-1])
    M = np.concatenate([A[:3, :3] - np.eye(3) for A in As])
    rhs = np.concatenate([R @ B[:3, 3] - A[:3, 3] for A, B in zip(As, Bs, strict=True)])
    t, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    return make_transform(R, t)


def _check_samples(T_base_gripper: Sequence[ArrayLike], T_cam_target: Sequence[ArrayLike]):
    G = [np.asarray(T, dtype=np.float64) for T in T_base_gripper]
    C = [np.asarray(T, dtype=np.float64) for T in T_cam_target]
    if len(G) != len(C):
        raise CalibrationError(f"hand-eye: {len(G)} robot poses but {len(C)} target poses")
    if len(G) < 3:
        raise CalibrationError(f"hand-eye needs at least 3 samples, got {len(G)}")
    return G, C


def _residual(fixed: list[F64]) -> tuple[F64, float, float]:
    mean = average_poses(fixed)
    d = np.array([pose_distance(F, mean) for F in fixed])
    return mean, float(np.sqrt(np.mean(d[:, 0] ** 2))), float(np.sqrt(np.mean(d[:, 1] ** 2)))


def hand_eye_eye_to_hand(
    T_base_gripper: Sequence[ArrayLike],
    T_cam_target: Sequence[ArrayLike],
    method: HandEyeMethod = HandEyeMethod.PARK,
) -> HandEyeResult:
    """Fixed camera, target (tag/board) on the gripper: returns X = T_base_cam.

    Samples: the gripper pose from forward kinematics and the target pose the camera measured.
    """
    G, C = _check_samples(T_base_gripper, T_cam_target)
    pairs = list(combinations(range(len(G)), 2))
    As = [G[j] @ invert(G[i]) for i, j in pairs]
    Bs = [C[j] @ invert(C[i]) for i, j in pairs]
    X = solve_ax_xb(As, Bs, method)
    fixed, rt, rr = _residual([invert(G[i]) @ X @ C[i] for i in range(len(G))])
    return HandEyeResult(X, fixed, method, rt, rr, len(G))


def hand_eye_eye_in_hand(
    T_base_gripper: Sequence[ArrayLike],
    T_cam_target: Sequence[ArrayLike],
    method: HandEyeMethod = HandEyeMethod.PARK,
) -> HandEyeResult:
    """Camera on the gripper, target fixed in the scene: returns X = T_gripper_cam."""
    G, C = _check_samples(T_base_gripper, T_cam_target)
    pairs = list(combinations(range(len(G)), 2))
    As = [invert(G[j]) @ G[i] for i, j in pairs]
    Bs = [C[j] @ invert(C[i]) for i, j in pairs]
    X = solve_ax_xb(As, Bs, method)
    fixed, rt, rr = _residual([G[i] @ X @ C[i] for i in range(len(G))])
    return HandEyeResult(X, fixed, method, rt, rr, len(G))


@dataclass(frozen=True, eq=False)
class HandEyeCrossCheck:
    """Both solvers on the same samples and their disagreement (a cheap sanity check)."""

    park: HandEyeResult
    quaternion: HandEyeResult
    translation_disagreement: float
    rotation_disagreement_deg: float


def hand_eye_cross_check(
    T_base_gripper: Sequence[ArrayLike], T_cam_target: Sequence[ArrayLike], eye_in_hand: bool
) -> HandEyeCrossCheck:
    """Run PARK and QUATERNION; large disagreement means poor or degenerate samples."""
    solve = hand_eye_eye_in_hand if eye_in_hand else hand_eye_eye_to_hand
    a = solve(T_base_gripper, T_cam_target, HandEyeMethod.PARK)
    b = solve(T_base_gripper, T_cam_target, HandEyeMethod.QUATERNION)
    dt, dr = pose_distance(a.X, b.X)
    return HandEyeCrossCheck(a, b, dt, dr)
