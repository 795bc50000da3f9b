"""Typed perception failures: each names what was wrong and where (file, key, tag, object, image).

Every error derives from `PerceptionError` (a `ValueError`), so callers that only want "perception
failed" catch one type, while tests and the real-robot loop can tell the cases apart.
"""

from __future__ import annotations

from collections.abc import Mapping


class PerceptionError(ValueError):
    """Base class of all perception errors."""


class ConfigError(PerceptionError):
    """A perception config file is invalid; the message names the file and the offending key."""

    def __init__(self, file: str, key: str, problem: str) -> None:
        self.file = file
        self.key = key
        self.problem = problem
        super().__init__(f"{file}: {key}: {problem}")


class CameraModelError(PerceptionError):
    """A camera model was built from inconsistent parts (bad K, distortion or extrinsic)."""


class ImageError(PerceptionError):
    """An image cannot be used (wrong size for the camera model, wrong dtype or channels)."""


class ImageSizeError(ImageError):
    """An image does not match the size of the camera model it is interpreted with."""


class CalibrationError(PerceptionError):
    """A calibration could not be computed or its residual is above the accepted limit."""


class MissingObjectError(PerceptionError):
    """Objects the caller needs were not estimated; `reasons` maps each name to why."""

    def __init__(self, reasons: Mapping[str, str]) -> None:
        self.reasons = dict(reasons)
        lines = "; ".join(f"{name}: {why}" for name, why in sorted(self.reasons.items()))
        super().__init__(f"missing {len(self.reasons)} object(s): {lines}")


class SourceError(PerceptionError):
    """A camera source could not deliver a frame (empty folder, unreadable file, device error)."""


class MissingDependencyError(PerceptionError, ImportError):
    """An optional dependency (e.g. `pyrealsense2`) is not installed."""
