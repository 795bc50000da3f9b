"""Pinhole camera model: intrinsics K, lens distortion, image size and camera-to-base extrinsic.

Conventions (fixed here, relied on by the detector and the calibration):
- K follows OpenCV: pixel centres at integer coordinates. AprilTag reports corners with pixel
  centres at +0.5 and SAPIEN's `get_intrinsic_matrix()` has cx = W/2 (also +0.5); the detector and
  `league_ms.perception.render` convert both into this convention, so K here is what
  `cv2.calibrateCamera` or a RealSense factory calibration gives.
- Distortion coefficients are OpenCV's (k1, k2, p1, p2[, k3[, k4, k5, k6[, s1..s4[, tx, ty]]]]).
- The camera frame is OpenCV's optical frame (x right, y down, z forward); `T_base_cam` is its
  pose in the robot base frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from league_ms.perception.errors import CameraModelError, ImageSizeError
from league_ms.perception.geometry import F64, invert, transform_problem

DISTORTION_LENGTHS = (0, 4, 5, 8, 12, 14)
"""Numbers of distortion coefficients OpenCV accepts."""


def _frozen(a: ArrayLike, shape: tuple[int, ...] | None = None) -> F64:
    arr = np.array(a, dtype=np.float64)
    if shape is not None:
        arr = arr.reshape(shape)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class CameraModel:
    """A calibrated camera. Validates itself; arrays are read-only copies."""

    width: int
    """Image width in pixels."""
    height: int
    """Image height in pixels."""
    K: F64
    """3x3 intrinsic matrix, OpenCV pixel convention (pixel centres at integers)."""
    dist: F64 = field(default_factory=lambda: np.zeros(0))
    """OpenCV distortion coefficients (0, 4, 5, 8, 12 or 14 of them)."""
    T_base_cam: F64 = field(default_factory=lambda: np.eye(4))
    """Pose of the optical camera frame in the robot base frame (4x4)."""
    name: str = "camera"
    """Label used in messages."""

    def __post_init__(self) -> None:
        w, h = self.width, self.height
        if not (isinstance(w, (int, np.integer)) and isinstance(h, (int, np.integer))):
            raise CameraModelError(
                f"camera {self.name!r}: image size must be integers, got {w}x{h}"
            )
        if w <= 0 or h <= 0:
            raise CameraModelError(f"camera {self.name!r}: image size {w}x{h} is not positive")
        K = np.asarray(self.K, dtype=np.float64)
        if K.shape != (3, 3):
            raise CameraModelError(f"camera {self.name!r}: K must be 3x3, got shape {K.shape}")
        if not np.all(np.isfinite(K)):
            raise CameraModelError(f"camera {self.name!r}: K has non-finite entries")
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise CameraModelError(
                f"camera {self.name!r}: focal lengths fx={K[0, 0]}, fy={K[1, 1]} must be positive"
            )
        if np.abs(K[1, 0]) + np.abs(K[2, :2]).sum() > 0 or K[2, 2] != 1.0:
            raise CameraModelError(
                f"camera {self.name!r}: K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]], got "
                f"{K.tolist()}"
            )
        if not (0 <= K[0, 2] <= w and 0 <= K[1, 2] <= h):
            raise CameraModelError(
                f"camera {self.name!r}: principal point ({K[0, 2]}, {K[1, 2]}) lies outside the "
                f"{w}x{h} image"
            )
        dist = np.asarray(self.dist, dtype=np.float64).reshape(-1)
        if dist.size not in DISTORTION_LENGTHS:
            raise CameraModelError(
                f"camera {self.name!r}: {dist.size} distortion coefficients; OpenCV takes one of "
                f"{DISTORTION_LENGTHS}"
            )
        if not np.all(np.isfinite(dist)):
            raise CameraModelError(f"camera {self.name!r}: distortion has non-finite entries")
        problem = transform_problem(self.T_base_cam)
        if problem is not None:
            raise CameraModelError(f"camera {self.name!r}: T_base_cam: {problem}")
        object.__setattr__(self, "width", int(w))
        object.__setattr__(self, "height", int(h))
        object.__setattr__(self, "K", _frozen(K))
        object.__setattr__(self, "dist", _frozen(dist))
        object.__setattr__(self, "T_base_cam", _frozen(self.T_base_cam))

    @classmethod
    def from_fov(
        cls,
        width: int,
        height: int,
        fovy_deg: float,
        T_base_cam: ArrayLike | None = None,
        name: str = "camera",
    ) -> CameraModel:
        """An ideal (no distortion, square pixels, centred) camera with a vertical field of view."""
        f = (height / 2.0) / np.tan(np.radians(fovy_deg) / 2.0)
        K = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])
        T = np.eye(4) if T_base_cam is None else T_base_cam
        return cls(width, height, K, np.zeros(0), np.asarray(T, dtype=np.float64), name)

    @property
    def has_distortion(self) -> bool:
        return bool(self.dist.size and np.any(self.dist != 0))

    @property
    def T_cam_base(self) -> F64:
        return invert(self.T_base_cam)

    def with_extrinsic(self, T_base_cam: ArrayLike) -> CameraModel:
        """The same intrinsics placed at another pose (e.g. after calibration)."""
        return replace(self, T_base_cam=np.asarray(T_base_cam, dtype=np.float64))

    def check_image(self, image: NDArray) -> None:
        """Raise `ImageSizeError` unless `image` is HxW or HxWxC with this camera's size."""
        shape = getattr(image, "shape", None)
        if shape is None or len(shape) not in (2, 3):
            raise ImageSizeError(
                f"camera {self.name!r}: expected an HxW or HxWxC image array, got {type(image)} "
                f"with shape {shape}"
            )
        if len(shape) == 3 and shape[2] not in (1, 3, 4):
            raise ImageSizeError(
                f"camera {self.name!r}: image has {shape[2]} channels; expected 1, 3 or 4"
            )
        if (shape[1], shape[0]) != (self.width, self.height):
            raise ImageSizeError(
                f"camera {self.name!r}: image is {shape[1]}x{shape[0]} but the camera model is "
                f"{self.width}x{self.height} (wrong camera, resolution or a transposed array?)"
            )

    def undistort_points(self, pixels: ArrayLike) -> F64:
        """Undistorted pixel coordinates (same K, zero distortion) of (N, 2) distorted pixels."""
        px = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
        if not self.has_distortion:
            return px.reshape(-1, 2).copy()
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
        out = cv2.undistortPoints(px, self.K, self.dist, R=None, P=self.K, criteria=criteria)
        return out.reshape(-1, 2).astype(np.float64)

    def project_camera(self, points_cam: ArrayLike, distort: bool = True) -> F64:
        """Pixels of (N, 3) points given in the camera frame (with lens distortion by default)."""
        P = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
        dist = self.dist if distort else np.zeros(0)
        px, _ = cv2.projectPoints(P, np.zeros(3), np.zeros(3), self.K, dist)
        return px.reshape(-1, 2)

    def project_base(self, points_base: ArrayLike, distort: bool = True) -> F64:
        """Pixels of (N, 3) points given in the robot base frame."""
        P = np.asarray(points_base, dtype=np.float64).reshape(-1, 3)
        T = self.T_cam_base
        return self.project_camera(P @ T[:3, :3].T + T[:3, 3], distort)

    def undistort_image(self, image: NDArray) -> NDArray:
        """The image as an ideal pinhole camera with the same K would have seen it."""
        self.check_image(image)
        if not self.has_distortion:
            return image
        return cv2.undistort(image, self.K, self.dist, None, self.K)
