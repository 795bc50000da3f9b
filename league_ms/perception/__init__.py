"""AprilTag perception for the real-robot loop (paper Sec. IV-E).

images -> `TagDetector` (pupil-apriltags + solvePnP IPPE_SQUARE) -> `estimate_frame` (object poses
through per-object tag offsets, multi-tag fusion, drawer joints) -> `TemporalFilter` (outlier
rejection, averaging, per-object missing report) -> `SceneEstimate`. `Perceiver` runs the chain
from a `PerceptionConfig` loaded from `configs/real/<task>.yaml`. `calibration` recovers the
camera extrinsic; `render` produces SAPIEN images of tagged boxes for tests and benchmarks.
"""

from league_ms.perception.calibration import (
    ExtrinsicCalibration,
    HandEyeMethod,
    HandEyeResult,
    TagBoard,
    calibrate_extrinsic,
    calibrate_extrinsic_from_images,
    hand_eye_cross_check,
    hand_eye_eye_in_hand,
    hand_eye_eye_to_hand,
)
from league_ms.perception.camera import CameraModel
from league_ms.perception.config import (
    PerceptionConfig,
    load_perception_config,
    parse_perception_config,
    task_config_path,
)
from league_ms.perception.detector import (
    DetectorConfig,
    FrameDetections,
    RejectedTag,
    RejectReason,
    TagDetection,
    TagDetector,
)
from league_ms.perception.errors import (
    CalibrationError,
    CameraModelError,
    ConfigError,
    ImageError,
    ImageSizeError,
    MissingDependencyError,
    MissingObjectError,
    PerceptionError,
    SourceError,
)
from league_ms.perception.filtering import (
    DrawerEstimate,
    FilterConfig,
    ObjectEstimate,
    SceneEstimate,
    TemporalFilter,
    robust_average,
)
from league_ms.perception.objects import (
    DrawerObservation,
    DrawerSpec,
    FrameEstimate,
    FusionConfig,
    Miss,
    ObjectObservation,
    ObjectSpec,
    ObservationStatus,
    TagMount,
    estimate_frame,
)
from league_ms.perception.pipeline import Perceiver
from league_ms.perception.sources import (
    CallableSource,
    Frame,
    FrameSource,
    ImageFolderSource,
    ManiSkillCameraSource,
    RealSenseSource,
)
from league_ms.perception.support import RestingSpec, SupportConfig
from league_ms.perception.tags import TagSource, official_tag_bitmap, opencv_tag_bitmap

__all__ = [
    "CalibrationError",
    "CallableSource",
    "CameraModel",
    "CameraModelError",
    "ConfigError",
    "DetectorConfig",
    "DrawerEstimate",
    "DrawerObservation",
    "DrawerSpec",
    "ExtrinsicCalibration",
    "FilterConfig",
    "Frame",
    "FrameDetections",
    "FrameEstimate",
    "FrameSource",
    "FusionConfig",
    "HandEyeMethod",
    "HandEyeResult",
    "ImageError",
    "ImageFolderSource",
    "ImageSizeError",
    "ManiSkillCameraSource",
    "Miss",
    "MissingDependencyError",
    "MissingObjectError",
    "ObjectEstimate",
    "ObjectObservation",
    "ObjectSpec",
    "ObservationStatus",
    "Perceiver",
    "PerceptionConfig",
    "PerceptionError",
    "RealSenseSource",
    "RejectReason",
    "RejectedTag",
    "RestingSpec",
    "SceneEstimate",
    "SourceError",
    "SupportConfig",
    "TagBoard",
    "TagDetection",
    "TagDetector",
    "TagMount",
    "TagSource",
    "TemporalFilter",
    "calibrate_extrinsic",
    "calibrate_extrinsic_from_images",
    "estimate_frame",
    "hand_eye_cross_check",
    "hand_eye_eye_in_hand",
    "hand_eye_eye_to_hand",
    "load_perception_config",
    "official_tag_bitmap",
    "opencv_tag_bitmap",
    "parse_perception_config",
    "robust_average",
    "task_config_path",
]
