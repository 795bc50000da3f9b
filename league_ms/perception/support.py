"""Physical priors: an object resting on the table or on another object has 3 DoF (x, y, yaw).

A small tag alone fixes its pose poorly along the viewing ray and in tilt: on the hard bench a
16-28 px side tag at 0.55-0.85 m put single-tag poses 5-36 mm off, and its two IPPE solutions
(a mirrored tilt) often explain the corners almost equally well. A cube standing on the table,
or on the cube below it, is not free in those directions: its bottom face lies on the support
plane and its z axis is vertical. So a resting object's pose is re-fit to the same tag corners
over (x, y, yaw) only, with z = support height - bottom and no tilt; the support is chosen from
the estimate itself (the table, the top of an estimated object whose footprint holds this
object's centre, a seen drawer's tray floor, or the top of an object hidden under it; within
`max_height_gap`: `league_ms.perception.resting`) and the fit must explain every used tag's
corners within `max_residual_px`, otherwise the prior does not hold (a held cube, a tipped one)
and the object keeps its 6-DoF estimate and the gates that come with it.

The fit is a 3-parameter least-squares problem (a small Levenberg-Marquardt with an analytic
Jacobian); OpenCV's PnP solvers have no way to hold some degrees of freedom fixed.
Uncertainties come from the same Jacobians: (J^T W J)^-1 with W the inverse corner noise of
each tag (larger for blurred tags), inflated when the fit's residuals exceed that noise.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from league_ms.perception.geometry import F64, make_transform, rot_z


@dataclass(frozen=True)
class RestingSpec:
    """How an object stands on a support (object frame, upright): its bottom, top and footprint."""

    bottom: float
    """z of the face it stands on (e.g. -0.02 for a 4 cm cube with its frame at the centre)."""
    top: float
    """z of its top face: what stands on this object has its bottom there."""
    half_xy: tuple[float, float]
    """Half extents of the top face along the object's x and y (what it can carry)."""

    def __post_init__(self) -> None:
        if not self.top >= self.bottom:
            raise ValueError(f"resting: top {self.top} must not be below bottom {self.bottom}")
        hx, hy = (float(v) for v in self.half_xy)
        if not (hx >= 0 and hy >= 0):
            raise ValueError(f"resting: half_xy must be >= 0, got {self.half_xy}")
        object.__setattr__(self, "half_xy", (hx, hy))


@dataclass(frozen=True)
class DrawerFloor:
    """The floor of a drawer's tray: a surface objects rest on, sliding with the joint."""

    height: float
    """z of the floor's top in the drawer's parent frame."""
    centre_xy: tuple[float, float]
    """Centre of the floor in the parent frame at joint position 0."""
    half_xy: tuple[float, float]
    """Half extents of the floor along the parent's x and y."""

    def __post_init__(self) -> None:
        cx, cy = (float(v) for v in self.centre_xy)
        hx, hy = (float(v) for v in self.half_xy)
        if not (hx > 0 and hy > 0):
            raise ValueError(f"drawer floor: half_xy must be positive, got {self.half_xy}")
        object.__setattr__(self, "centre_xy", (cx, cy))
        object.__setattr__(self, "half_xy", (hx, hy))


@dataclass(frozen=True)
class SupportConfig:
    """When and how resting objects are constrained to their support."""

    enabled: bool = True
    """Apply the prior to objects that have a `resting` spec (objects without one never are)."""
    table_z: float = 0.0
    """Height of the table top in the robot base frame, metres."""
    max_height_gap: float = 0.012
    """Largest distance between an estimate's bottom and a support surface for the object to be
    taken as resting on it. Single-tag depth errors (up to ~10 mm along the ray at 0.85 m) must
    fit in; one cube height (40 mm) must not."""
    height_gap_sigmas: float = 3.0
    """... and at most this many standard deviations of the estimate's height: three tags that
    put a cube 4 mm above the table (just grasped) are sure it is not resting there, one tag
    5 mm off is not."""
    min_height_gap: float = 0.002
    """The gap allowed however certain the estimate (table flatness, extrinsic calibration)."""
    max_tilt_deg: float = 25.0
    """Largest tilt of the 6-DoF estimate (its z axis from vertical) for the prior to be tried:
    a small single tag's tilt is poorly determined, a tipped or held object is not resting."""
    footprint_margin: float = 0.005
    """Slack of the 'centre over the support's top face' test, metres."""
    max_residual_px: float = 1.0
    """Largest RMS corner residual (pixels) of any used tag under the constrained fit; beyond
    it the corners say the object is not resting as assumed."""
    hidden_supports: bool = True
    """Also try the top of a configured resting object that the frame does not resolve as the
    support (standing on the table or on a resolved surface under the object): the lower cube
    of a stack is often hidden by the upper one's overhang, or seen only through tags too small
    to pass the gates, and without it the upper cube would be left to a 6-DoF estimate from
    small tags. Only the height is assumed (one object's thickness), never the hidden object's
    pose."""

    def __post_init__(self) -> None:
        for name in (
            "max_height_gap",
            "height_gap_sigmas",
            "min_height_gap",
            "max_tilt_deg",
            "max_residual_px",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(
                    f"SupportConfig.{name} must be positive, got {getattr(self, name)}"
                )
        if self.footprint_margin < 0:
            raise ValueError(
                f"SupportConfig.footprint_margin must be >= 0, got {self.footprint_margin}"
            )


TABLE = "table"
"""Name of the table as a support."""


def yaw_of(R: F64) -> float:
    """Heading of a (near-)upright rotation: the angle of its x axis in the base xy plane."""
    return float(np.arctan2(R[1, 0], R[0, 0]))


def tilt_deg(R: F64) -> float:
    """Angle between a rotation's z axis and the base z axis, degrees."""
    return float(np.degrees(np.arccos(np.clip(R[2, 2], -1.0, 1.0))))


@dataclass(frozen=True, eq=False)
class RestingFit:
    """A pose constrained to a support: T_base_obj with the given z and no tilt."""

    T_base_obj: F64
    residual_px: F64
    """(N,) reprojection distance of every corner under the fit."""
    position_std: float
    """Standard deviation of the (x, y) position, metres (sqrt of the covariance trace)."""
    yaw_std_deg: float


def _weights(sigma_px: F64 | float, n: int) -> F64:
    """(2n,) inverse noise of every corner coordinate."""
    return np.repeat(1.0 / np.broadcast_to(np.asarray(sigma_px, dtype=np.float64), n), 2)


def levenberg_marquardt(
    evaluate: Callable[[F64], tuple[F64, F64] | None],
    p0: F64,
    step_tol: F64,
    max_iter: int = 100,
) -> tuple[F64, F64, F64] | None:
    """Minimise |r(p)|^2 over a few parameters (Levenberg-Marquardt with Marquardt's diagonal
    scaling); `evaluate(p)` returns (r, dr/dp), or None where r is undefined (behind the camera).

    Returns (p, r, dr/dp) at the minimum, or None without convergence in `max_iter` steps. A
    3-parameter fit of 4-12 corners converges in 3-6 steps; scipy's MINPACK wrapper spent more
    on call overhead than on the fit.
    """
    p = np.array(p0, dtype=np.float64)
    ev = evaluate(p)
    if ev is None:
        return None
    r, J = ev
    cost, lam = float(r @ r), 1e-3
    for _ in range(max_iter):
        A, g = J.T @ J, J.T @ r
        try:
            dp = -np.linalg.solve(A + lam * np.diag(np.maximum(A.diagonal(), 1e-12)), g)
        except np.linalg.LinAlgError:
            return None
        small = bool(np.all(np.abs(dp) <= step_tol))
        trial = evaluate(p + dp)
        cost_new = float("inf") if trial is None else float(trial[0] @ trial[0])
        if trial is not None and cost_new < cost:
            converged = small or cost - cost_new <= 1e-12 * cost
            p, (r, J), cost, lam = p + dp, trial, cost_new, max(lam / 10.0, 1e-12)
            if converged:
                return p, r, J
        elif small or lam > 1e12:
            return p, r, J  # no smaller cost within reach: at the minimum
        else:
            lam *= 10.0
    return None


def fit_resting(
    body_points: F64,
    image_points: F64,
    K: F64,
    T_cam_base: F64,
    z: float,
    init: tuple[float, float, float],
    sigma_px: F64 | float,
) -> RestingFit | None:
    """Weighted least-squares (x, y, yaw) of an upright object at height `z` to undistorted
    corners.

    `body_points` (N, 3) are tag corners in the object frame, `image_points` (N, 2) their pixels
    and `sigma_px` their noise (scalar or (N,)). None if the fit does not converge in front of
    the camera.
    """
    w = _weights(sigma_px, len(body_points))
    R_cb, t_cb = T_cam_base[:3, :3], T_cam_base[:3, 3]
    bx, by, bz = body_points.T
    target = image_points.reshape(-1)
    f = K[[0, 1], [0, 1]]
    # camera-frame points: u R0 + v R1 + C, with (u, v) the base-frame x, y of each point
    R0, R1 = R_cb[:, 0], R_cb[:, 1]
    C = np.outer(bz + z, R_cb[:, 2]) + t_cb

    def evaluate(p: F64) -> tuple[F64, F64] | None:
        c, s = np.cos(p[2]), np.sin(p[2])
        u, v = c * bx - s * by + p[0], s * bx + c * by + p[1]
        P = np.outer(u, R0) + np.outer(v, R1) + C
        Z = P[:, 2:3]
        if np.any(Z <= 0):
            return None
        xy = P[:, :2] / Z
        r = ((xy * f + K[:2, 2]).reshape(-1) - target) * w
        # d(camera point)/d(x, y, yaw): R0, R1 and (v0 - v) R0 + (u - u0) R1, then the pinhole
        dyaw = np.outer(p[1] - v, R0) + np.outer(u - p[0], R1)
        J = np.empty((len(P), 2, 3))
        for k, dP in enumerate((R0[None, :], R1[None, :], dyaw)):
            J[:, :, k] = (dP[:, :2] - xy * dP[:, 2:3]) / Z * f
        return r, J.reshape(-1, 3) * w[:, None]

    sol = levenberg_marquardt(evaluate, np.asarray(init, dtype=np.float64), STEP_TOL)
    if sol is None:
        return None
    p, fun, jac = sol
    # residuals beyond the assumed noise inflate the covariance (never shrink it)
    scale = max(1.0, float(np.sum(fun**2)) / max(fun.size - 3, 1))
    try:
        cov = scale * np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        return None
    r = (fun / w).reshape(-1, 2)
    x, y, yaw = p
    T = make_transform(rot_z(yaw), [x, y, z])
    return RestingFit(
        T,
        np.linalg.norm(r, axis=1),
        float(np.sqrt(cov[0, 0] + cov[1, 1])),
        float(np.degrees(np.sqrt(cov[2, 2]))),
    )


STEP_TOL = np.array([1e-9, 1e-9, 1e-8])
"""Convergence of the resting fit: steps below this in x, y (m) and yaw (rad)."""


def pose_covariance(
    body_points: F64, image_points: F64, T_cam_obj: F64, K: F64, sigma_px: F64 | float
) -> F64 | None:
    """6x6 covariance (rotation, then position of the object origin; camera frame) of a 6-DoF
    PnP pose from OpenCV's projection Jacobian: (J^T W J)^-1 with W = diag(1 / sigma^2),
    inflated when the residuals exceed the assumed noise; None when J is rank deficient.

    The points are turned into the camera's orientation first, so the rotation is linearised at
    rvec = 0, where a change of rvec is the rotation angle itself.
    """
    R, t = T_cam_obj[:3, :3], T_cam_obj[:3, 3]
    rotated = body_points @ R.T
    proj, jac = cv2.projectPoints(rotated, np.zeros(3), t.reshape(3, 1), K, None)
    w = _weights(sigma_px, len(body_points))
    r = (proj.reshape(-1) - image_points.reshape(-1)) * w
    scale = max(1.0, float(np.sum(r**2)) / max(r.size - 6, 1))
    J = jac[:, :6] * w[:, None]  # columns: rvec (3), tvec (3), then intrinsics
    try:
        return scale * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return None


def pose_uncertainty(
    body_points: F64, image_points: F64, T_cam_obj: F64, K: F64, sigma_px: F64 | float
) -> tuple[float, float]:
    """(position std m, rotation std deg) of a 6-DoF PnP pose: sqrt of the trace of each 3x3
    block of `pose_covariance` (inf when it does not exist)."""
    cov = pose_covariance(body_points, image_points, T_cam_obj, K, sigma_px)
    if cov is None:
        return float("inf"), float("inf")
    rot = float(np.degrees(np.sqrt(max(np.trace(cov[:3, :3]), 0.0))))
    return float(np.sqrt(max(np.trace(cov[3:, 3:]), 0.0))), rot


def height_std(cov: F64 | None, R_base_cam: F64) -> float:
    """Standard deviation of the object origin's height in the base frame (inf without cov)."""
    if cov is None:
        return float("inf")
    up = R_base_cam[2]  # base z written in the camera frame
    return float(np.sqrt(max(up @ cov[3:, 3:] @ up, 0.0)))


__all__ = [
    "TABLE",
    "DrawerFloor",
    "RestingFit",
    "RestingSpec",
    "SupportConfig",
    "fit_resting",
    "height_std",
    "pose_covariance",
    "pose_uncertainty",
    "tilt_deg",
    "yaw_of",
]
