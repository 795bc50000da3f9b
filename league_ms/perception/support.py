"""Physical priors: an object resting on the table or on another object has 3 DoF (x, y, yaw).

A small tag alone fixes its pose poorly along the viewing ray and in tilt: on the hard bench a
16-28 px side tag at 0.55-0.85 m put single-tag poses 5-36 mm off, and its two IPPE solutions
(a mirrored tilt) often explain the corners almost equally well. A cube standing on the table,
or on the cube below it, is not free in those directions: its bottom face lies on the support
plane and its z axis is vertical. So a resting object's pose is re-fit to the same tag corners
over (x, y, yaw) only, with z = support height - bottom and no tilt; the support is chosen from
the estimate itself (the table, or the top of an estimated object whose footprint holds this
object's centre, within `max_height_gap`) and the fit must explain every used tag's corners
within `max_residual_px`, otherwise the prior does not hold (a held cube, a tipped one) and the
object keeps its 6-DoF estimate and the gates that come with it.

The fit is a 3-parameter least-squares problem (scipy's MINPACK Levenberg-Marquardt with an
analytic Jacobian); OpenCV's PnP solvers have no way to hold some degrees of freedom fixed.
Uncertainties come from the same Jacobians: (J^T W J)^-1 with W the inverse corner noise of
each tag (larger for blurred tags), inflated when the fit's residuals exceed that noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares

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


def _project(P_cam: F64, K: F64) -> F64:
    return P_cam[:, :2] / P_cam[:, 2:3] * K[[0, 1], [0, 1]] + K[:2, 2]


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
    fx, fy = K[0, 0], K[1, 1]

    def cam_points(p: F64) -> F64:
        c, s = np.cos(p[2]), np.sin(p[2])
        base = np.column_stack([c * bx - s * by + p[0], s * bx + c * by + p[1], bz + z])
        return base @ R_cb.T + t_cb

    def residual(p: F64) -> F64:
        P = cam_points(p)
        return (_project(P, K).reshape(-1) - target) * w

    def jacobian(p: F64) -> F64:
        c, s = np.cos(p[2]), np.sin(p[2])
        P = cam_points(p)
        X, Y, Z = P.T
        # d(base point)/d(x, y, yaw), then through the camera rotation and the pinhole
        d_base = np.zeros((len(P), 3, 3))
        d_base[:, 0, 0] = 1.0
        d_base[:, 1, 1] = 1.0
        d_base[:, 0, 2] = -s * bx - c * by
        d_base[:, 1, 2] = c * bx - s * by
        d_cam = np.einsum("ij,njk->nik", R_cb, d_base)
        J = np.empty((len(P), 2, 3))
        J[:, 0] = fx * (d_cam[:, 0] / Z[:, None] - (X / Z**2)[:, None] * d_cam[:, 2])
        J[:, 1] = fy * (d_cam[:, 1] / Z[:, None] - (Y / Z**2)[:, None] * d_cam[:, 2])
        return J.reshape(-1, 3) * w[:, None]

    p0 = np.asarray(init, dtype=np.float64)
    if np.any(cam_points(p0)[:, 2] <= 0):
        return None
    sol = least_squares(residual, p0, jac=jacobian, method="lm", x_scale=[0.01, 0.01, 0.1])
    if not sol.success or np.any(cam_points(sol.x)[:, 2] <= 0):
        return None
    # residuals beyond the assumed noise inflate the covariance (never shrink it)
    scale = max(1.0, float(np.sum(sol.fun**2)) / max(sol.fun.size - 3, 1))
    try:
        cov = scale * np.linalg.inv(sol.jac.T @ sol.jac)
    except np.linalg.LinAlgError:
        return None
    r = (sol.fun / w).reshape(-1, 2)
    x, y, yaw = sol.x
    T = make_transform(rot_z(yaw), [x, y, z])
    return RestingFit(
        T,
        np.linalg.norm(r, axis=1),
        float(np.sqrt(cov[0, 0] + cov[1, 1])),
        float(np.degrees(np.sqrt(cov[2, 2]))),
    )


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
