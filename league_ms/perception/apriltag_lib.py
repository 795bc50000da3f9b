"""libapriltag through pupil-apriltags, with a safe teardown and the quad threshold it hides.

`AprilTagLibrary` wraps one `pupil_apriltags.Detector` (`TagDetector` in
`league_ms.perception.detector` does the gating and the poses).
"""

from __future__ import annotations

import ctypes
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from league_ms.perception.errors import MissingDependencyError

if TYPE_CHECKING:
    from league_ms.perception.detector import DetectorConfig


class _QuadThreshParams(ctypes.Structure):
    """libapriltag's `struct apriltag_quad_thresh_params` (apriltag.h, 3.x)."""

    _fields_ = [
        ("min_cluster_pixels", ctypes.c_int),
        ("max_nmaxima", ctypes.c_int),
        ("critical_rad", ctypes.c_float),
        ("cos_critical_rad", ctypes.c_float),
        ("max_line_fit_mse", ctypes.c_float),
        ("min_white_black_diff", ctypes.c_int),
        ("deglitch", ctypes.c_int),
    ]


class _DetectorStruct(ctypes.Structure):
    """The head of libapriltag's `struct apriltag_detector`, up to its quad threshold params
    (pupil-apriltags maps only the fields before `qtp`)."""

    _fields_ = [
        ("nthreads", ctypes.c_int),
        ("quad_decimate", ctypes.c_float),
        ("quad_sigma", ctypes.c_float),
        ("refine_edges", ctypes.c_int),
        ("decode_sharpening", ctypes.c_double),
        ("debug", ctypes.c_int),
        ("qtp", _QuadThreshParams),
    ]


class AprilTagLibrary:
    """A pupil-apriltags detector that is torn down in a safe order, with libapriltag's
    `min_white_black_diff` set.

    pupil-apriltags 1.0.4's `Detector.__del__` frees the tag family before the detector, whose
    destroy then reads the freed family (use-after-free; observed as sporadic "Fatal Python
    error: Aborted" when detectors are garbage collected). Clearing the detector's families
    first, while they are alive, makes the later destroy a no-op on them.

    pupil-apriltags does not expose libapriltag's quad threshold parameters; the one that
    matters is written into the C struct directly, after checking that the struct holds
    libapriltag's documented defaults where it is expected to (a different library layout
    raises instead of writing to the wrong field).
    """

    def __init__(self, config: DetectorConfig) -> None:
        import pupil_apriltags

        self.detector = pupil_apriltags.Detector(
            families=config.family,
            nthreads=config.threads,
            quad_decimate=config.quad_decimate,
            quad_sigma=config.quad_sigma,
            refine_edges=int(config.refine_edges),
            decode_sharpening=config.decode_sharpening,
        )
        ptr = ctypes.cast(self.detector.tag_detector_ptr, ctypes.POINTER(_DetectorStruct))
        qtp = ptr.contents.qtp
        if (qtp.max_nmaxima, qtp.min_white_black_diff, qtp.max_line_fit_mse) != (10, 5, 10.0):
            raise MissingDependencyError(
                "pupil-apriltags: the libapriltag detector struct does not hold the documented "
                f"quad threshold defaults (max_nmaxima {qtp.max_nmaxima}, min_white_black_diff "
                f"{qtp.min_white_black_diff}, max_line_fit_mse {qtp.max_line_fit_mse}); this "
                "library version is not supported"
            )
        self._qtp = qtp
        self.set_min_white_black_diff(config.min_white_black_diff)

    def set_min_white_black_diff(self, value: int) -> None:
        self._qtp.min_white_black_diff = int(min(max(value, 0), 255))

    def detect(self, gray: NDArray[np.uint8]) -> list:
        return self.detector.detect(gray)

    def __del__(self) -> None:
        det = getattr(self, "detector", None)
        if det is not None and det.tag_detector_ptr is not None:
            det.libc.apriltag_detector_clear_families.restype = None
            det.libc.apriltag_detector_clear_families(det.tag_detector_ptr)
