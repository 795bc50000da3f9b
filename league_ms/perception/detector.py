"""AprilTag detection (pupil-apriltags) and per-tag pose (IPPE_SQUARE PnP on undistorted corners).

Each detection passes gates before it is trusted: id in the configured tag set, no bit errors,
decision margin, apparent size, PnP reprojection error and (optionally) the IPPE ambiguity
ratio. Everything that fails a gate is returned as a `RejectedTag` with the reason, so callers
can report "tag 7 seen but ignored (not in the config)" instead of silently dropping it.
"""

from __future__ import annotations

import enum
from collections import Counter
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property

import cv2
import numpy as np
from numpy.typing import NDArray

from league_ms.perception.apriltag_lib import AprilTagLibrary
from league_ms.perception.camera import CameraModel
from league_ms.perception.corners import refine_tag_corners
from league_ms.perception.deblur import (
    MotionBlur,
    WienerRegion,
    contrast_peaks,
    estimate_motion_blur,
    gradient_isotropy,
    wiener_deconvolve,
)
from league_ms.perception.errors import ImageError
from league_ms.perception.geometry import F64, rotation_angle_deg, transform_from_rvec_tvec
from league_ms.perception.tags import (
    APRILTAG_TO_TLTRBRBL,
    FAMILY,
    TagSource,
    tag_corners,
)


@dataclass(frozen=True)
class DetectorConfig:
    """AprilTag detector and per-tag gating settings."""

    family: str = FAMILY
    """Tag family; only tag36h11 is supported."""
    tag_source: TagSource = TagSource.OFFICIAL
    """Which generator the printed tags came from (OpenCV's images are rotated by 180 degrees)."""
    quad_decimate: float = 2.0
    """libapriltag quad decimation: 2 is ~3x faster than 1 at equal accuracy, but finds fewer
    small (far) tags."""
    quad_sigma: float = 0.0
    """Gaussian blur (pixels) before quad detection; helps noisy images."""
    refine_edges: bool = True
    """Snap quad edges to strong gradients (needed for sub-pixel corners after decimation)."""
    decode_sharpening: float = 1.0
    """Sharpening of the bit samples libapriltag decodes (its default is 0.25). On the hard
    bench 1.0 decoded 4-8 % more of the 16-30 px tags under 5 px of motion blur, the same
    tags of sharp frames, and was no slower; it also scales the decision margins (~4.5x)."""
    min_white_black_diff: int = 25
    """libapriltag skips image tiles whose max - min grey level is below this when it
    segments quads (its default is 5). Sensor noise of 3 grey levels passes 5 everywhere and
    made quad search 10-20x slower (165 ms instead of 7.5 ms at 1280x720); at 25 it is back to
    clean-image speed with the same tags found on the bench (a tag edge with less contrast
    than this is refused by `min_edge_contrast` anyway)."""
    noise_white_black_factor: float = 6.0
    """Per frame, `min_white_black_diff` is raised to this many times the image noise
    (`estimate_noise`): libapriltag compares max and min over 12x12 pixels, whose range is
    ~5.3 sigma for pure noise, so noisier sensors (sigma 9: 180 ms a 1280x720 frame at 25)
    keep clean-image speed. 0 keeps the fixed threshold."""
    threads: int = 1
    """Detector threads (the target machine has 2 shared cores)."""
    max_hamming: int = 2
    """Reject detections with more corrected bit errors than this (0: exact codes only). Small
    and blurred tags decode with 1-2 errors; tag36h11 codes are 11 bits apart and only the
    configured ids count, so a wrong id needs 9+ flipped bits (on the hard bench, 2 instead of
    0 found 4-8 % more objects, all within the bound)."""
    min_decision_margin: float = 80.0
    """Reject weak decodes (libapriltag's decision margin, on the `decode_sharpening` samples:
    blurred, glared or tiny tags score low). 80 at sharpening 1.0 is 20 at 0.25; every tag an
    accepted estimate used on the hard bench scored >= 94."""
    min_side_px: float = 6.0
    """Reject tags whose shortest edge is shorter than this in the image. A foreshortened top
    tag (9-10 px across, 20+ px along) still fixes the yaw a side tag alone cannot; the pose
    uncertainty, not this, decides whether small tags are enough."""
    max_reprojection_error_px: float = 1.0
    """Reject a tag whose best PnP pose reprojects its corners worse than this (RMS, pixels)."""
    min_ambiguity_ratio: float = 3.0
    """A tag is `ambiguous` when err(2nd IPPE solution) / err(best) is below this while the two
    poses differ by more than `ambiguity_rotation_deg` (a pose flip is likely). It is still
    used with other tags of its object or under a support prior; an object seen through one
    ambiguous tag alone is refused (`ObservationStatus.AMBIGUOUS`). 0: never ambiguous."""
    ambiguity_rotation_deg: float = 5.0
    """Two IPPE poses closer than this in rotation are not an ambiguity that matters (a
    fronto-parallel tag has a near-1 ratio but both poses agree)."""
    corner_offset_px: float = -0.5
    """Added to libapriltag's corners to reach OpenCV's pixel convention (AprilTag puts pixel
    centres at +0.5)."""
    refine_corners: bool = True
    """Re-place each edge at the half-way crossing between black border and white ring
    (`league_ms.perception.corners`): unbiased under blur narrower than a cell."""
    max_blur_cells: float = 0.9
    """Reject a tag whose worst edge is blurred beyond a sharp edge (`sharp_edge_px`) over more
    than this many tag cells (excess box-blur length / cell size across the edge): scale-aware,
    since a sharp edge's own width is a large part of a small tag's cell and none of a large
    one's. Beyond ~1 the refinement's model breaks; the width is measured within half a cell
    of the edge, so it cannot read much more than that (5 px of motion blur measured up to
    0.85 on the hard bench, with every pose inside the bound: blurred corners are instead
    made less certain, `FusionConfig.blur_sigma_per_px`). Needs `refine_corners`."""
    sharp_edge_px: float = 1.3
    """Width (px) an in-focus edge shows: pixel footprint, anti-aliasing, lens. The median over
    sharp tags on the hard bench's renders; measure `TagDetection.edge_width_px` on sharp
    frames of your camera."""
    min_edge_contrast: float = 25.0
    """Grey levels between white ring and black border below which an edge profile is unusable."""
    min_contrast_ratio: float = 0.3
    """Reject a tag whose weakest edge has less than this fraction of its strongest edge's
    contrast (part of the white ring covered or shadowed, or one pair of edges blurred beyond a
    cell); 0 disables. Before the support prior and the uncertainty gates, 0.5 was needed (two
    poses 1.2-3 deg off came from tags at 0.32 and 0.47); with them, 0.3 lost no accuracy on
    the hard bench and found 14 more blurred object-frames of 239."""

    deblur: bool = False
    """When an expected object is not found in a motion-blurred frame, measure the blur on the
    decoded tags (`league_ms.perception.deblur`), undo it by Wiener deconvolution around the
    tags seen and detect there again (`TagDetector.detect_deblurred`; `Perceiver.observe` calls
    it). Small tags blurred over 2+ cells rarely decode, a larger tag of the same frame does."""
    deblur_min_px: float = 2.0
    """Deconvolve only when the measured motion stroke is at least this long (px): sharp frames
    measure <= 1.5-2 on the bench, and shorter blur costs few decodes."""
    deblur_max_px: float = 9.0
    """Longest motion stroke searched (px); longer blur is measured as this and not undone."""
    deblur_nsr: float = 0.01
    """Wiener noise-to-signal power ratio: larger smooths the deconvolved image more."""
    deblur_ref_min_side_px: float = 20.0
    """Tags used to measure the blur: accepted tags at least this large (shortest edge, px);
    smaller ones give a noisy direction."""
    deblur_roi_sides: float = 3.0
    """Region deconvolved around each decoded tag, in its sizes either side: reaches the other
    faces of its cube and the cube stacked on or under it (a 4 cm cube is 1.7 side tags)."""
    deblur_min_edge_blur_px: float = 1.0
    """Fit the stroke only when some reference tag's edges are blurred at least this much
    beyond a sharp edge (`TagDetection.blur_px`, measured anyway by the corner refinement):
    a stroke of L px blurs one pair of a square's edges by >= 0.7 L, so frames below this
    would measure < `deblur_min_px` and the fit (~1-2 ms) is skipped. On the hard bench's
    1280x720 frames with a missing object, 3/4 of the sharp ones (clean, noise) stay below 1.0
    and every frame the retry gained an object measured >= 1.36. 0 fits on every frame."""
    deblur_small_max_px: float = 0.0
    """When no reference tag has enough pixels for the stroke search up to `deblur_max_px`
    (its footprint must fit inside tag and ring: 16-17 px tags with an 11x11 one), search
    strokes up to this long instead (a smaller footprint); 0: no second search."""
    deblur_blind: bool = False
    """When no accepted tag can measure the blur (`deblur_ref_min_side_px`), look for tags
    blindly (`TagDetector._detect_blind`): deconvolve the `deblur_blind_regions` regions of
    highest local contrast under stroke hypotheses (`deblur_blind_min_px`..`deblur_blind_max_px`
    x every `deblur_blind_angle_step_deg`), detect under the `deblur_blind_tries` whose result
    has the most isotropic gradients, measure the stroke on the tags decoded there, in the
    original pixels, and retry as `deblur` does with the measured stroke. Only the measured
    stroke's pass gives poses. On the hard bench: 5 px blur 83.7 -> 92.9 % found."""
    deblur_blind_regions: int = 1
    """How many high-contrast regions the blind search deconvolves."""
    deblur_blind_region_frac: float = 0.125
    """Edge of each blind-search region, as a fraction of the image width (160 px at 1280)."""
    deblur_blind_rank_frac: float = 0.075
    """Edge of the middle of each region whose deconvolutions rank the hypotheses, as a
    fraction of the image width (96 px at 1280: the tag at the contrast peak and its ring)."""
    deblur_blind_min_px: float = 4.0
    """Shortest stroke hypothesis of the blind search, px."""
    deblur_blind_max_px: float = 5.5
    """Longest stroke hypothesis of the blind search, px."""
    deblur_blind_length_step_px: float = 1.5
    """Step between the blind search's stroke lengths, px."""
    deblur_blind_angle_step_deg: float = 30.0
    """Step between the blind search's stroke directions (decoding tolerates ~15 deg; the
    measured stroke, not the hypothesis, undoes the blur for the poses)."""
    deblur_blind_tries: int = 2
    """Hypotheses of the blind search detected in, per region: those whose deconvolution has the
    most isotropic gradients (`gradient_isotropy`; the right stroke gives back the tag's sharp
    edges in both directions, a wrong one leaves or adds a smear)."""
    deblur_blind_max_isotropy: float = 0.65
    """Skip the blind search when the strongest region's gradients are this isotropic or more
    (`gradient_isotropy`: sharp frames read ~0.84, 5 px of motion blur ~0.44)."""

    def __post_init__(self) -> None:
        if self.family != FAMILY:
            raise ValueError(
                f"DetectorConfig.family: only {FAMILY!r} is supported, got {self.family!r}"
            )
        if not isinstance(self.tag_source, TagSource):
            object.__setattr__(self, "tag_source", TagSource(self.tag_source))
        if self.quad_decimate < 1.0:
            raise ValueError(f"DetectorConfig.quad_decimate must be >= 1, got {self.quad_decimate}")
        if self.threads < 1:
            raise ValueError(f"DetectorConfig.threads must be >= 1, got {self.threads}")
        if self.noise_white_black_factor < 0:
            raise ValueError(
                "DetectorConfig.noise_white_black_factor must be >= 0, got "
                f"{self.noise_white_black_factor}"
            )
        if not 0 <= self.min_white_black_diff <= 255:
            raise ValueError(
                "DetectorConfig.min_white_black_diff must be in [0, 255], got "
                f"{self.min_white_black_diff}"
            )
        if self.max_hamming < 0:
            raise ValueError(f"DetectorConfig.max_hamming must be >= 0, got {self.max_hamming}")
        if self.sharp_edge_px < 0:
            raise ValueError(f"DetectorConfig.sharp_edge_px must be >= 0, got {self.sharp_edge_px}")
        if self.max_blur_cells <= 0:
            raise ValueError(
                f"DetectorConfig.max_blur_cells must be positive, got {self.max_blur_cells}"
            )
        if self.max_reprojection_error_px <= 0:
            raise ValueError(
                "DetectorConfig.max_reprojection_error_px must be positive, got "
                f"{self.max_reprojection_error_px}"
            )
        if self.deblur_min_edge_blur_px < 0:
            raise ValueError(
                "DetectorConfig.deblur_min_edge_blur_px must be >= 0, got "
                f"{self.deblur_min_edge_blur_px}"
            )
        for name in ("deblur_nsr", "deblur_roi_sides", "deblur_ref_min_side_px"):
            if not getattr(self, name) > 0:
                raise ValueError(
                    f"DetectorConfig.{name} must be positive, got {getattr(self, name)}"
                )
        if not 1.0 < self.deblur_min_px <= self.deblur_max_px <= 20.0:
            raise ValueError(
                "DetectorConfig: need 1 < deblur_min_px <= deblur_max_px <= 20, got "
                f"{self.deblur_min_px} and {self.deblur_max_px}"
            )
        if self.deblur_blind_tries < 1:
            raise ValueError(
                f"DetectorConfig.deblur_blind_tries must be >= 1, got {self.deblur_blind_tries}"
            )
        if self.deblur_blind_regions < 1:
            raise ValueError(
                f"DetectorConfig.deblur_blind_regions must be >= 1, got {self.deblur_blind_regions}"
            )
        for name in (
            "deblur_blind_region_frac",
            "deblur_blind_rank_frac",
            "deblur_blind_length_step_px",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(
                    f"DetectorConfig.{name} must be positive, got {getattr(self, name)}"
                )
        if not 0 < self.deblur_blind_angle_step_deg <= 90:
            raise ValueError(
                "DetectorConfig.deblur_blind_angle_step_deg must be in (0, 90], got "
                f"{self.deblur_blind_angle_step_deg}"
            )
        if not 1.0 < self.deblur_blind_min_px <= self.deblur_blind_max_px <= self.deblur_max_px:
            raise ValueError(
                "DetectorConfig: need 1 < deblur_blind_min_px <= deblur_blind_max_px <= "
                f"deblur_max_px, got {self.deblur_blind_min_px}, {self.deblur_blind_max_px} and "
                f"{self.deblur_max_px}"
            )
        if self.deblur_small_max_px != 0 and self.deblur_small_max_px <= 1.0:
            raise ValueError(
                "DetectorConfig.deblur_small_max_px must be 0 or > 1, got "
                f"{self.deblur_small_max_px}"
            )
        if self.deblur_blind and not self.deblur:
            raise ValueError("DetectorConfig.deblur_blind needs deblur")
        if self.deblur and not self.refine_corners:
            raise ValueError("DetectorConfig.deblur needs refine_corners (its blur gates)")


class RejectReason(enum.Enum):
    """Why a detected tag was not used."""

    UNKNOWN_ID = "tag id is not in the configuration"
    HAMMING = "decoded with bit errors"
    DECISION_MARGIN = "decision margin too low (blur, glare or a tiny tag)"
    TOO_SMALL = "tag too small in the image"
    REPROJECTION = "PnP reprojection error too high"
    DUPLICATE = "tag id detected more than once in one frame"
    BEHIND_CAMERA = "no PnP solution in front of the camera"
    BLURRED = "edges blurred over too large a part of a tag cell (motion blur, defocus)"
    EDGES_UNUSABLE = "an edge has too few usable profiles (occluded or low contrast)"
    EDGES_INCONSISTENT = "its edges differ in contrast (partly covered or shadowed)"


@dataclass(frozen=True, eq=False)
class TagDetection:
    """One accepted tag: its corners and its pose in the camera frame."""

    tag_id: int
    size: float
    """Edge of the black square, metres."""
    corners: F64
    """(4, 2) undistorted corners, OpenCV pixel convention, in `tag_corners` order (TL, TR, BR,
    BL of the printed tag)."""
    T_cam_tag: F64
    """Pose of the printed tag frame in the camera optical frame (best IPPE solution)."""
    T_cam_tag_alt: F64 | None
    """The other IPPE solution (a mirrored tilt), kept so multi-tag fusion can resolve flips."""
    reprojection_error_px: float
    """RMS corner reprojection error of `T_cam_tag`."""
    ambiguity_ratio: float
    """err(alternative) / err(best); large means unambiguous (inf without an alternative)."""
    decision_margin: float
    hamming: int
    side_px: float
    """Shortest edge of the tag in the image, pixels."""
    blur_cells: float = 0.0
    """Worst edge blur beyond a sharp edge, in tag cells (0 when corner refinement is off)."""
    blur_px: float = 0.0
    """Worst edge blur beyond a sharp edge, pixels (0 when corner refinement is off)."""
    contrast_ratio: float = 1.0
    """Weakest edge contrast / strongest (1 when corner refinement is off)."""
    ambiguous: bool = False
    """Its two IPPE poses explain the corners almost equally well (`min_ambiguity_ratio`): alone
    it cannot tell a tilt from its mirror image."""
    image_corners: F64 | None = None
    """(4, 2) refined corners in the (distorted) image, `tag_corners` order."""
    deblurred: bool = False
    """Detected in a deconvolved region (`TagDetector.detect_deblurred`)."""


@dataclass(frozen=True, eq=False)
class RejectedTag:
    """A detected tag that failed a gate, with the reason and a message giving the numbers."""

    tag_id: int
    reason: RejectReason
    message: str


@dataclass(frozen=True, eq=False)
class FrameDetections:
    """All detections of one image: accepted tags and rejected ones."""

    detections: tuple[TagDetection, ...]
    rejected: tuple[RejectedTag, ...]
    image_size: tuple[int, int]
    """(width, height) of the image."""
    camera: CameraModel = field(repr=False)
    noise_sigma: float = 0.0
    """Estimated sensor noise of the image, grey levels (0 when not estimated)."""
    gray: NDArray[np.uint8] | None = field(default=None, repr=False)
    """The grey image detected (kept for `TagDetector.detect_deblurred`)."""
    decoded: tuple[F64, ...] = field(default=(), repr=False)
    """(4, 2) image corners of every decoded quad, accepted or not (where to look again)."""
    motion_blur: MotionBlur | None = None
    """The blur measured and undone by `TagDetector.detect_deblurred` (None: not attempted)."""

    @cached_property
    def by_id(self) -> dict[int, TagDetection]:
        return {d.tag_id: d for d in self.detections}

    @property
    def unknown_ids(self) -> frozenset[int]:
        """Ids seen in the image that no configured object or board uses (ignored)."""
        return frozenset(r.tag_id for r in self.rejected if r.reason is RejectReason.UNKNOWN_ID)

    def rejected_ids(self, reason: RejectReason | None = None) -> frozenset[int]:
        return frozenset(r.tag_id for r in self.rejected if reason is None or r.reason is reason)


def to_gray_u8(image: NDArray, where: str = "image") -> NDArray[np.uint8]:
    """Grayscale uint8 view of an RGB(A)/gray image; floats must be in [0, 1]."""
    img = np.asarray(image)
    if img.dtype == np.uint8:
        pass
    elif np.issubdtype(img.dtype, np.floating):
        if img.size and (np.nanmin(img) < 0.0 or np.nanmax(img) > 1.0 + 1e-6):
            raise ImageError(f"{where}: float images must lie in [0, 1], got dtype {img.dtype}")
        img = (np.clip(img, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    else:
        raise ImageError(f"{where}: expected a uint8 or float image, got dtype {img.dtype}")
    if img.ndim == 3:
        if img.shape[2] == 1:
            img = img[..., 0]
        elif img.shape[2] == 3:
            img = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
        elif img.shape[2] == 4:
            img = cv2.cvtColor(img, cv2.COLOR_RGBA2GRAY)
    return np.ascontiguousarray(img)


def estimate_noise(gray: NDArray[np.uint8], row_step: int = 8) -> float:
    """Sensor noise sigma (grey levels) of an image from every `row_step`-th row: the median
    absolute difference of horizontal neighbours / (0.6745 sqrt 2). Edges are few enough in a
    table scene that the median is the noise's; a histogram keeps it ~0.3 ms at 1280x720."""
    rows = gray[::row_step]
    d = np.abs(rows[:, 1:].astype(np.int16) - rows[:, :-1]).ravel()
    if d.size == 0:
        return 0.0
    cum = np.cumsum(np.bincount(d, minlength=256))
    median = float(np.searchsorted(cum, d.size / 2.0))
    return median / (0.6745 * np.sqrt(2.0))


def solve_tag_pose(corners: F64, size: float, K: F64) -> list[tuple[F64, float]]:
    """IPPE_SQUARE solutions (T_cam_tag, RMS reprojection px) in front of the camera, best first.

    `corners` are undistorted pixels in `tag_corners` order; the distortion is already removed,
    so PnP runs with zero distortion.
    """
    obj = tag_corners(size)
    n, rvecs, tvecs, errs = cv2.solvePnPGeneric(
        obj, corners.reshape(4, 1, 2), K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE
    )
    sols = []
    for i in range(n):
        T = transform_from_rvec_tvec(rvecs[i], tvecs[i])
        if T[2, 3] > 0:
            sols.append((T, float(np.asarray(errs).reshape(-1)[i])))
    sols.sort(key=lambda s: s[1])
    return sols


class TagDetector:
    """Detects configured tags in images of one camera and estimates each tag's pose."""

    def __init__(
        self,
        camera: CameraModel,
        tag_sizes: Mapping[int, float],
        config: DetectorConfig | None = None,
    ) -> None:
        self.camera = camera
        self.config = config or DetectorConfig()
        bad = {i: s for i, s in tag_sizes.items() if not s > 0}
        if bad:
            raise ValueError(f"TagDetector: tag sizes must be positive, got {bad}")
        self.tag_sizes = dict(tag_sizes)
        c = self.config
        self._detector = AprilTagLibrary(self.config)
        # printed-tag corner i sits at official corner _roll[i] (Rz(180) swaps TL<->BR, TR<->BL)
        self._roll = np.array([2, 3, 0, 1] if c.tag_source is TagSource.OPENCV else [0, 1, 2, 3])

    def detect(self, image: NDArray) -> FrameDetections:
        """Detect, gate and pose every tag in `image` (HxW gray or HxWx3 RGB, uint8)."""
        self.camera.check_image(image)
        gray = to_gray_u8(image, f"camera {self.camera.name!r} image")
        c = self.config
        noise = estimate_noise(gray) if c.noise_white_black_factor > 0 else 0.0
        self._detector.set_min_white_black_diff(
            max(c.min_white_black_diff, round(c.noise_white_black_factor * noise))
        )
        raw = self._detector.detect(gray)
        counts = Counter(int(r.tag_id) for r in raw)
        accepted: list[TagDetection] = []
        rejected: list[RejectedTag] = []
        for r in raw:
            tid = int(r.tag_id)
            outcome = self._process(r, tid, counts[tid], gray)
            (accepted if isinstance(outcome, TagDetection) else rejected).append(outcome)
        return FrameDetections(
            tuple(sorted(accepted, key=lambda d: d.tag_id)),
            tuple(rejected),
            (self.camera.width, self.camera.height),
            self.camera,
            noise,
            gray,
            tuple(np.asarray(r.corners, dtype=np.float64) for r in raw),
        )

    def detect_deblurred(
        self, first: FrameDetections, tag_ids: Collection[int] | None = None
    ) -> FrameDetections | None:
        """A second pass over `first`'s image with its motion blur undone around the decoded
        tags; None when `deblur` is off, no tag can measure the blur (with `deblur_blind`: nor
        the blind search, `_detect_blind`, finds one), the reference tags' edges look sharp
        (`deblur_min_edge_blur_px`) or the blur is below `deblur_min_px`. Tags of
        `tag_ids` (default: all; `Perceiver.observe` passes those of the missing objects)
        accepted in the deconvolved regions replace their first-pass detections; the others
        are kept as the first pass saw them, without the corner refinement and pose again."""
        c = self.config
        gray = first.gray
        if not c.deblur or gray is None:
            return None
        refs = [
            d
            for d in first.detections
            if d.image_corners is not None and d.side_px >= c.deblur_ref_min_side_px
        ]
        if not refs:
            return self._detect_blind(first, tag_ids) if c.deblur_blind else None
        if max(d.blur_px for d in refs) < c.deblur_min_edge_blur_px:
            return None
        blur = self._measure_blur(gray, [(d.tag_id, d.image_corners) for d in refs])
        if blur is None or blur.length_px < c.deblur_min_px:
            return None
        return self._retry(first, blur, first.decoded, tag_ids)

    def _measure_blur(
        self, gray: NDArray[np.uint8], refs: list[tuple[int, F64]]
    ) -> MotionBlur | None:
        """The stroke fitted on `refs` ((id, corners)); strokes up to `deblur_small_max_px`
        when no tag has the pixels for the full search."""
        c = self.config
        blur = estimate_motion_blur(gray, refs, c.tag_source, c.deblur_max_px)
        if blur is None and c.deblur_small_max_px > 0:
            blur = estimate_motion_blur(gray, refs, c.tag_source, c.deblur_small_max_px)
        return blur

    def _detect_blind(
        self, first: FrameDetections, tag_ids: Collection[int] | None
    ) -> FrameDetections | None:
        """`deblur_blind`: no accepted tag measures the blur. In the regions of highest local
        contrast (one after the other until a tag decodes), rank stroke hypotheses by the
        gradient isotropy of the deconvolved region's middle and detect under the best
        `deblur_blind_tries` (decode gates only); measure the stroke on the decoded tags of at
        least `deblur_ref_min_side_px` in the original pixels and retry with it (`_retry`)
        around them and in the searched regions. None when the strongest region looks sharp
        (`deblur_blind_max_isotropy`), nothing decodes or the measured stroke is short."""
        c = self.config
        gray = first.gray
        assert gray is not None
        h, w = gray.shape
        half = 0.5 * c.deblur_blind_region_frac * w
        rois = [
            (
                int(max(x - half, 0)),
                int(max(y - half, 0)),
                int(min(x + half, w)),
                int(min(y + half, h)),
            )
            for x, y in contrast_peaks(gray, c.deblur_blind_regions, 2.0 * half)
        ]
        if not rois:
            return None
        x0, y0, x1, y1 = rois[0]
        if gradient_isotropy(gray[y0:y1, x0:x1]) > c.deblur_blind_max_isotropy:
            return None
        radius = int(np.ceil(c.deblur_max_px / 2.0)) + 1
        step = c.deblur_blind_length_step_px
        lengths = np.arange(c.deblur_blind_min_px, c.deblur_blind_max_px + 1e-6, step)
        angles = np.arange(0.0, 180.0 - 1e-9, c.deblur_blind_angle_step_deg)
        refs: dict[int, F64] = {}
        for x0, y0, x1, y1 in rois:
            # the right stroke gives back the sharp tag's edges in both directions: rank the
            # hypotheses by the gradient isotropy of the deconvolved middle of the region (the
            # contrast peak: the tag), detect in the whole region under the best few
            cx, cy, r = (x0 + x1) // 2, (y0 + y1) // 2, int(0.5 * c.deblur_blind_rank_frac * w)
            middle = WienerRegion(gray[max(cy - r, 0) : cy + r, max(cx - r, 0) : cx + r], radius)
            hyps = [(float(L), float(a)) for L in lengths for a in angles]
            scores = [gradient_isotropy(middle.deconvolve(L, a, c.deblur_nsr)) for L, a in hyps]
            region = WienerRegion(gray[y0:y1, x0:x1], radius)
            for i in np.argsort(scores)[::-1][: c.deblur_blind_tries]:
                roi = region.deconvolve(*hyps[int(i)], c.deblur_nsr)
                if self._decode_refs(roi, (x0, y0), gray, refs):
                    break
            if refs:
                break
        if not refs:
            return None
        blur = self._measure_blur(gray, list(refs.items()))
        if blur is None or blur.length_px < c.deblur_min_px:
            return None
        quads = tuple(refs.values())
        regions = _regions(quads, c.deblur_roi_sides, gray.shape)
        for b in rois:
            cx, cy = (b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0
            if not any(r[0] <= cx <= r[2] and r[1] <= cy <= r[3] for r in regions):
                regions.append(b)
        return self._retry(first, blur, quads, tag_ids, regions)

    def _decode_refs(
        self,
        roi: NDArray[np.uint8],
        origin: tuple[int, int],
        gray: NDArray[np.uint8],
        refs: dict[int, F64],
    ) -> bool:
        """Detect in a deconvolved `roi` (top-left `origin` in `gray`); adds to `refs` the
        corners of every configured tag that passes the decode gates and spans at least
        `deblur_ref_min_side_px` (refined on the deconvolved pixels where the edges allow);
        whether any configured tag decoded."""
        c = self.config
        noise = estimate_noise(roi, 2) if c.noise_white_black_factor > 0 else 0.0
        self._detector.set_min_white_black_diff(
            max(c.min_white_black_diff, round(c.noise_white_black_factor * noise))
        )
        raw = self._detector.detect(roi)
        counts = Counter(int(r.tag_id) for r in raw)
        x0, y0 = origin
        sharp: NDArray[np.uint8] | None = None
        decoded = False
        for r in raw:
            tid = int(r.tag_id)
            if self._decode_gates(r, tid, counts[tid]) is not None:
                continue
            decoded = True
            r.corners = np.asarray(r.corners, dtype=np.float64) + np.array([x0, y0])
            if sharp is None:
                sharp = gray.copy()
                sharp[y0 : y0 + roi.shape[0], x0 : x0 + roi.shape[1]] = roi
            outcome = self._process(r, tid, counts[tid], sharp)
            if isinstance(outcome, TagDetection) and outcome.image_corners is not None:
                corners = outcome.image_corners
            else:
                official = r.corners[list(APRILTAG_TO_TLTRBRBL)]
                corners = official[self._roll] + c.corner_offset_px
            side = float(np.linalg.norm(corners - np.roll(corners, 1, axis=0), axis=1).min())
            if side >= c.deblur_ref_min_side_px and tid not in refs:
                refs[tid] = corners
        return decoded

    def _retry(
        self,
        first: FrameDetections,
        blur: MotionBlur,
        quads: tuple[F64, ...],
        tag_ids: Collection[int] | None,
        regions: list[tuple[int, int, int, int]] | None = None,
    ) -> FrameDetections:
        """`first` with `blur` undone in the regions around `quads` (raw libapriltag corners or
        tag corners) and the tags of `tag_ids` accepted there in place of their first-pass
        detections."""
        c = self.config
        gray = first.gray
        assert gray is not None
        wanted = None if tag_ids is None else frozenset(tag_ids)
        radius = int(np.ceil(c.deblur_max_px / 2.0)) + 1
        kernel = blur.kernel(radius)
        sharp = gray.copy()
        found: dict[int, TagDetection] = {}
        if regions is None:
            regions = _regions(quads, c.deblur_roi_sides, gray.shape)
        for x0, y0, x1, y1 in regions:
            roi = wiener_deconvolve(gray[y0:y1, x0:x1], kernel, c.deblur_nsr)
            sharp[y0:y1, x0:x1] = roi
            # deconvolution amplifies the sensor noise: keep libapriltag's quad search as fast
            # as on the blurred frame (`noise_white_black_factor`)
            noise = estimate_noise(roi, 2) if c.noise_white_black_factor > 0 else 0.0
            self._detector.set_min_white_black_diff(
                max(c.min_white_black_diff, round(c.noise_white_black_factor * noise))
            )
            raw = self._detector.detect(roi)
            counts = Counter(int(r.tag_id) for r in raw)
            for r in raw:
                tid = int(r.tag_id)
                if wanted is not None and tid not in wanted:
                    continue
                r.corners = np.asarray(r.corners, dtype=np.float64) + np.array([x0, y0])
                outcome = self._process(r, tid, counts[tid], sharp)
                if isinstance(outcome, TagDetection):
                    found[tid] = replace(outcome, deblurred=True)
        if not found:
            return replace(first, motion_blur=blur)
        accepted = {d.tag_id: d for d in first.detections} | found
        rejected = tuple(r for r in first.rejected if r.tag_id not in accepted)
        return replace(
            first,
            detections=tuple(accepted[t] for t in sorted(accepted)),
            rejected=rejected,
            motion_blur=blur,
        )

    def _process(
        self, r, tid: int, count: int, gray: NDArray[np.uint8]
    ) -> TagDetection | RejectedTag:
        c = self.config
        rejected = self._decode_gates(r, tid, count)
        if rejected is not None:
            return rejected
        official = np.asarray(r.corners, dtype=np.float64)[list(APRILTAG_TO_TLTRBRBL)]
        raw_corners = official[self._roll] + c.corner_offset_px
        side = float(np.linalg.norm(raw_corners - np.roll(raw_corners, 1, axis=0), axis=1).min())
        if side < c.min_side_px:
            return RejectedTag(
                tid, RejectReason.TOO_SMALL, f"tag {tid}: {side:.1f} px edge < {c.min_side_px}"
            )
        blur, blur_px, ratio_c = 0.0, 0.0, 1.0
        if c.refine_corners:
            refined = self._refine(gray, raw_corners, tid)
            if isinstance(refined, RejectedTag):
                return refined
            raw_corners, blur, blur_px, ratio_c = refined
        corners = self.camera.undistort_points(raw_corners)
        size = self.tag_sizes[tid]
        sols = solve_tag_pose(corners, size, self.camera.K)
        if not sols:
            return RejectedTag(tid, RejectReason.BEHIND_CAMERA, f"tag {tid}: no pose with z > 0")
        (T_best, err), alt = sols[0], (sols[1] if len(sols) > 1 else None)
        ratio = float("inf") if alt is None else alt[1] / max(err, 1e-9)
        if err > c.max_reprojection_error_px:
            return RejectedTag(
                tid,
                RejectReason.REPROJECTION,
                f"tag {tid}: reprojection {err:.2f} px > {c.max_reprojection_error_px}",
            )
        # an ambiguous tag is kept: with other tags of its object, or with the support its object
        # rests on, the right one of its two poses is decided later (objects.estimate_frame)
        ambiguous = (
            alt is not None
            and ratio < c.min_ambiguity_ratio
            and rotation_angle_deg(T_best[:3, :3], alt[0][:3, :3]) > c.ambiguity_rotation_deg
        )
        # solvePnP already ran in the printed frame (corners were re-ordered by _roll)
        return TagDetection(
            tag_id=tid,
            size=size,
            corners=corners,
            T_cam_tag=T_best,
            T_cam_tag_alt=None if alt is None else alt[0],
            reprojection_error_px=err,
            ambiguity_ratio=ratio,
            decision_margin=float(r.decision_margin),
            hamming=int(r.hamming),
            side_px=side,
            blur_cells=blur,
            blur_px=blur_px,
            contrast_ratio=ratio_c,
            ambiguous=bool(ambiguous),
            image_corners=raw_corners,
        )

    def _decode_gates(self, r, tid: int, count: int) -> RejectedTag | None:
        """The gates on what libapriltag decoded: id, uniqueness, bit errors, margin."""
        c = self.config
        if tid not in self.tag_sizes:
            return RejectedTag(
                tid, RejectReason.UNKNOWN_ID, f"tag {tid} is not configured; ignored"
            )
        if count > 1:
            return RejectedTag(
                tid, RejectReason.DUPLICATE, f"tag {tid} appears {count} times in one image"
            )
        if r.hamming > c.max_hamming:
            return RejectedTag(
                tid, RejectReason.HAMMING, f"tag {tid}: {r.hamming} bit errors > {c.max_hamming}"
            )
        if r.decision_margin < c.min_decision_margin:
            return RejectedTag(
                tid,
                RejectReason.DECISION_MARGIN,
                f"tag {tid}: decision margin {r.decision_margin:.1f} < {c.min_decision_margin}",
            )
        return None

    def _refine(
        self, gray: NDArray[np.uint8], raw_corners: F64, tid: int
    ) -> tuple[F64, float, float, float] | RejectedTag:
        """Refined corners, blur (cells, px) and edge contrast ratio, or why the edges fail."""
        c = self.config
        ref = refine_tag_corners(gray, raw_corners, c.min_edge_contrast)
        if not ref.valid:
            return RejectedTag(
                tid,
                RejectReason.EDGES_UNUSABLE,
                f"tag {tid}: edge profiles unusable (contrast {np.round(ref.contrast)})",
            )
        excess = ref.excess_blur_px(c.sharp_edge_px)
        blur, blur_px = float(np.max(excess / ref.cell_px)), float(excess.max())
        if blur > c.max_blur_cells:
            return RejectedTag(
                tid,
                RejectReason.BLURRED,
                f"tag {tid}: edges blurred {blur_px:.1f} px beyond sharp, {blur:.2f} of a "
                f"{float(ref.cell_px.min()):.1f} px cell > {c.max_blur_cells}",
            )
        if ref.contrast_ratio < c.min_contrast_ratio:
            return RejectedTag(
                tid,
                RejectReason.EDGES_INCONSISTENT,
                f"tag {tid}: edge contrasts {np.round(ref.contrast).tolist()} differ (weakest "
                f"/ strongest {ref.contrast_ratio:.2f} < {c.min_contrast_ratio})",
            )
        return ref.corners, blur, blur_px, ref.contrast_ratio


def _regions(
    quads: tuple[F64, ...], sides: float, shape: tuple[int, ...]
) -> list[tuple[int, int, int, int]]:
    """(x0, y0, x1, y1) image regions `sides` tag sizes around each quad, overlapping ones
    merged (one deconvolution and one detection per region)."""
    h, w = shape[:2]
    boxes = []
    for q in quads:
        lo, hi = q.min(0), q.max(0)
        m = sides * float(np.max(hi - lo))
        boxes.append([max(lo[0] - m, 0), max(lo[1] - m, 0), min(hi[0] + m, w), min(hi[1] + m, h)])
    merged = True
    while merged and len(boxes) > 1:
        merged = False
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                a, b = boxes[i], boxes[j]
                if a[0] <= b[2] and b[0] <= a[2] and a[1] <= b[3] and b[1] <= a[3]:
                    boxes[i] = [min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])]
                    del boxes[j]
                    merged = True
                    break
            if merged:
                break
    return [(int(b[0]), int(b[1]), int(np.ceil(b[2])), int(np.ceil(b[3]))) for b in boxes]
