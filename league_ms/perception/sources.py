"""Camera sources: a folder of images, any callable (e.g. a simulator camera), a RealSense.

All deliver `Frame`s holding an RGB uint8 HxWx3 image, so the `Perceiver` cannot tell a replayed
recording from a live camera. `pyrealsense2` is optional (the `real` extra); without it,
`RealSenseSource` raises `MissingDependencyError` saying how to install it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from league_ms.perception.camera import CameraModel
from league_ms.perception.errors import MissingDependencyError, SourceError
from league_ms.perception.geometry import invert

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
"""File endings `ImageFolderSource` reads."""


@dataclass(frozen=True, eq=False)
class Frame:
    """One RGB image and where it came from."""

    image: NDArray[np.uint8]
    """HxWx3 RGB, uint8."""
    index: int
    """Frame counter of the source, from 0."""
    timestamp: float
    """Seconds (monotonic clock of this process, or the device clock)."""
    origin: str
    """File path or device description, for reports."""


@runtime_checkable
class FrameSource(Protocol):
    """Anything that yields RGB frames."""

    def read(self) -> Frame: ...

    def close(self) -> None: ...


def _as_rgb_u8(image: Any, where: str) -> NDArray[np.uint8]:
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise SourceError(f"{where}: expected a uint8 image, got dtype {img.dtype}")
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise SourceError(f"{where}: expected an HxW, HxWx3 or HxWx4 image, got shape {img.shape}")
    return np.ascontiguousarray(img[..., :3])


class ImageFolderSource:
    """Replays the images of a folder in file-name order (a recording, or a dry run)."""

    def __init__(self, folder: str | Path, loop: bool = False) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise SourceError(f"image folder {self.folder} does not exist")
        self.files: tuple[Path, ...] = tuple(
            sorted(p for p in self.folder.iterdir() if p.suffix.lower() in IMAGE_EXTENSIONS)
        )
        if not self.files:
            raise SourceError(
                f"image folder {self.folder} has no images ({', '.join(IMAGE_EXTENSIONS)})"
            )
        self.loop = loop
        self._next = 0

    def __len__(self) -> int:
        return len(self.files)

    def read(self) -> Frame:
        if self._next >= len(self.files):
            if not self.loop:
                raise SourceError(f"image folder {self.folder}: all {len(self.files)} images read")
            self._next = 0
        index = self._next
        path = self.files[index % len(self.files)]
        self._next += 1
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise SourceError(f"cannot read image {path}")
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        return Frame(rgb, index, time.monotonic(), str(path))

    def __iter__(self) -> Iterator[Frame]:
        while self._next < len(self.files):
            yield self.read()

    def close(self) -> None:
        pass


def write_image(path: str | Path, rgb: NDArray[np.uint8]) -> None:
    """Write an RGB image (e.g. to record frames an `ImageFolderSource` replays later)."""
    if not cv2.imwrite(str(path), cv2.cvtColor(_as_rgb_u8(rgb, str(path)), cv2.COLOR_RGB2BGR)):
        raise SourceError(f"cannot write image {path}")


class CallableSource:
    """Frames from a function returning an RGB image: a simulator camera, a test renderer."""

    def __init__(self, grab: Callable[[], ArrayLike], name: str = "callable") -> None:
        self.grab = grab
        self.name = name
        self._count = 0

    def read(self) -> Frame:
        img = _as_rgb_u8(self.grab(), f"source {self.name!r}")
        self._count += 1
        return Frame(img, self._count - 1, time.monotonic(), self.name)

    def close(self) -> None:
        pass


class ManiSkillCameraSource:
    """A ManiSkill sensor camera of one sub-environment, as a frame source and a camera model."""

    def __init__(self, env: Any, camera: str, env_index: int = 0) -> None:
        self.env = env
        self.scene = env.unwrapped.scene
        if camera not in self.scene.sensors:
            raise SourceError(
                f"ManiSkill env has no sensor camera {camera!r}; sensors: "
                f"{sorted(self.scene.sensors)}"
            )
        self.sensor = self.scene.sensors[camera]
        self.camera = camera
        self.env_index = env_index
        self._count = 0

    def read(self) -> Frame:
        self.scene.update_render(update_sensors=True, update_human_render_cameras=False)
        self.sensor.capture()
        obs = self.sensor.get_obs(rgb=True, depth=False, position=False, segmentation=False)
        rgb = obs["rgb"][self.env_index]
        img = rgb.cpu().numpy() if hasattr(rgb, "cpu") else np.asarray(rgb)
        self._count += 1
        return Frame(
            _as_rgb_u8(img, f"sensor {self.camera!r}"),
            self._count - 1,
            time.monotonic(),
            f"maniskill:{self.camera}[{self.env_index}]",
        )

    def camera_model(self, T_world_base: ArrayLike | None = None) -> CameraModel:
        """Exact model of the sensor (SAPIEN's +0.5 pixel convention converted to OpenCV's)."""
        cam = self.sensor.camera
        K = np.asarray(cam.get_intrinsic_matrix()[self.env_index].cpu(), dtype=np.float64).copy()
        K[0, 2] -= 0.5
        K[1, 2] -= 0.5
        ext = np.asarray(cam.get_extrinsic_matrix()[self.env_index].cpu(), dtype=np.float64)
        T_cam_world = np.vstack([ext[:3, :4], [0.0, 0.0, 0.0, 1.0]])
        T_wb = np.eye(4) if T_world_base is None else np.asarray(T_world_base, dtype=np.float64)
        cfg = self.sensor.config
        return CameraModel(
            int(cfg.width),
            int(cfg.height),
            K,
            np.zeros(0),
            invert(T_wb) @ invert(T_cam_world),
            self.camera,
        )

    def close(self) -> None:
        pass


def _import_realsense():
    try:
        import pyrealsense2 as rs
    except ImportError as e:
        raise MissingDependencyError(
            "RealSenseSource needs pyrealsense2, which is not installed; install the real-robot "
            "extra: pip install -e '.[real]' (or pip install pyrealsense2)"
        ) from e
    return rs


class RealSenseSource:
    """Colour frames from an Intel RealSense camera through pyrealsense2 (optional dependency)."""

    def __init__(
        self,
        width: int = 1280,
        height: int = 720,
        fps: int = 30,
        serial: str | None = None,
        warmup_frames: int = 15,
        timeout_ms: int = 2000,
    ) -> None:
        rs = _import_realsense()
        self._rs = rs
        self.width, self.height, self.timeout_ms = width, height, timeout_ms
        self.pipeline = rs.pipeline()
        config = rs.config()
        if serial is not None:
            config.enable_device(serial)
        config.enable_stream(rs.stream.color, width, height, rs.format.rgb8, fps)
        try:
            self.profile = self.pipeline.start(config)
        except RuntimeError as e:
            raise SourceError(
                f"RealSense {serial or '(any)'} did not start {width}x{height}@{fps}: {e}"
            ) from e
        self._count = 0
        for _ in range(warmup_frames):  # auto-exposure settles over the first frames
            self.pipeline.wait_for_frames(self.timeout_ms)

    def read(self) -> Frame:
        try:
            frames = self.pipeline.wait_for_frames(self.timeout_ms)
        except RuntimeError as e:
            raise SourceError(f"RealSense: no frame within {self.timeout_ms} ms: {e}") from None
        color = frames.get_color_frame()
        if not color:
            raise SourceError("RealSense: frame set without a colour frame")
        img = np.asanyarray(color.get_data()).copy()
        self._count += 1
        return Frame(img, self._count - 1, color.get_timestamp() / 1000.0, "realsense")

    def camera_model(self, T_base_cam: ArrayLike | None = None) -> CameraModel:
        """Factory intrinsics of the colour stream (Brown-Conrady == OpenCV's k1 k2 p1 p2 k3)."""
        rs = self._rs
        intr = self.profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
        K = np.array([[intr.fx, 0.0, intr.ppx], [0.0, intr.fy, intr.ppy], [0.0, 0.0, 1.0]])
        dist: Sequence[float] = list(intr.coeffs)[:5]
        plain = (rs.distortion.brown_conrady, rs.distortion.none)
        if any(abs(c) > 0 for c in dist) and intr.model not in plain:
            raise SourceError(
                f"RealSense colour stream uses distortion model {intr.model} with coefficients "
                f"{dist}; only Brown-Conrady maps onto OpenCV's model. Calibrate the intrinsics "
                "with OpenCV and put them in the config instead."
            )
        T = np.eye(4) if T_base_cam is None else np.asarray(T_base_cam, dtype=np.float64)
        return CameraModel(intr.width, intr.height, K, np.asarray(dist), T, "realsense")

    def close(self) -> None:
        self.pipeline.stop()
