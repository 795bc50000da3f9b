"""Motion blur measured on decoded tags, and Wiener deconvolution (perception.deblur)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from league_ms.perception.deblur import estimate_motion_blur, stroke_kernel, wiener_deconvolve
from league_ms.perception.detector import DetectorConfig
from league_ms.perception.tags import TagSource, official_tag_bitmap

CELL = 4
PAD = 40


def _scene() -> tuple[np.ndarray, np.ndarray]:
    """A sharp official tag 3 (4 px cells) on a grey canvas and its black-square corners."""
    tag = official_tag_bitmap(3, CELL)
    img = cv2.copyMakeBorder(tag, PAD, PAD, PAD, PAD, cv2.BORDER_CONSTANT, value=128)
    lo, hi = PAD + CELL - 0.5, PAD + 9 * CELL - 0.5
    corners = np.array([[lo, lo], [hi, lo], [hi, hi], [lo, hi]])
    return img, corners


def _blur(img: np.ndarray, length: float, angle_deg: float, seed: int = 0) -> np.ndarray:
    k = stroke_kernel(length, np.radians(angle_deg), 6)
    out = cv2.filter2D(img.astype(np.float32), -1, k, borderType=cv2.BORDER_REPLICATE)
    out += np.random.default_rng(seed).normal(0.0, 3.0, out.shape)
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def test_stroke_kernel_is_normalised_centred_and_as_long_as_asked() -> None:
    k = stroke_kernel(5.0, np.radians(30.0), 4)
    ys, xs = np.mgrid[:9, :9]
    assert k.sum() == pytest.approx(1.0)
    assert (k * xs).sum() == pytest.approx(4.0, abs=1e-3)
    assert (k * ys).sum() == pytest.approx(4.0, abs=1e-3)
    # a box of length L has variance L^2 / 12 along its direction
    d = np.array([np.cos(np.radians(30.0)), np.sin(np.radians(30.0))])
    along = (xs - 4) * d[0] + (ys - 4) * d[1]
    assert np.sqrt(12 * (k * along**2).sum()) == pytest.approx(5.0, abs=0.3)


@pytest.mark.parametrize(("length", "angle"), [(5.0, 30.0), (3.0, 120.0), (6.0, 75.0)])
def test_estimate_motion_blur_recovers_the_stroke(length: float, angle: float) -> None:
    img, corners = _scene()
    blur = estimate_motion_blur(_blur(img, length, angle), [(3, corners)], TagSource.OFFICIAL, 9)
    assert blur is not None and blur.tags == 1
    assert blur.length_px == pytest.approx(length, abs=0.5)
    err = abs((np.degrees(blur.angle_rad) - angle + 90.0) % 180.0 - 90.0)
    assert err <= 4.0


def test_sharp_tag_measures_no_motion() -> None:
    img, corners = _scene()
    blur = estimate_motion_blur(_blur(img, 0.0, 0.0), [(3, corners)], TagSource.OFFICIAL, 9)
    assert blur is not None and blur.length_px < 2.0


def test_tag_outside_the_frame_gives_no_measure() -> None:
    img, corners = _scene()
    assert estimate_motion_blur(img, [(3, corners - PAD)], TagSource.OFFICIAL, 9) is None


def test_wiener_deconvolution_brings_back_the_sharp_image() -> None:
    img, _ = _scene()
    blurred = _blur(img, 5.0, 30.0)
    sharp = wiener_deconvolve(blurred, stroke_kernel(5.0, np.radians(30.0), 6), 0.01)
    inner = (slice(PAD, -PAD), slice(PAD, -PAD))

    def err(a):
        return np.sqrt(np.mean((a[inner].astype(float) - img[inner]) ** 2))

    assert sharp.shape == img.shape and sharp.dtype == np.uint8
    assert err(sharp) < 0.6 * err(blurred)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"deblur_min_px": 6.0, "deblur_max_px": 5.0},
        {"deblur_min_px": 1.0},
        {"deblur_nsr": 0.0},
        {"deblur_roi_sides": -1.0},
        {"deblur_min_edge_blur_px": -0.5},
        {"deblur": True, "refine_corners": False},
    ],
)
def test_deblur_settings_are_validated(kwargs: dict) -> None:
    with pytest.raises(ValueError, match="deblur"):
        DetectorConfig(**kwargs)


def test_kernel_grid_holds_the_stroke_kernels_of_the_search() -> None:
    from league_ms.perception.deblur import _bank, _kernel_grid, _support

    grid = _kernel_grid(5, 28)
    for q, a in [(4, 0), (9, 38), (20, 90), (28, 178)]:
        np.testing.assert_allclose(
            grid[q, a // 2], stroke_kernel(q / 4, np.radians(a), 5).ravel(), atol=1e-6
        )
    # the fit uses only the footprint some kernel weights; no kernel loses weight to it
    cols = _support(5, 28)
    assert len(cols) < 11 * 11
    np.testing.assert_allclose(grid[1:, :, cols].sum(-1), 1.0, atol=1e-6)
    bank = _bank([(20, -10), (20, 170)], 5, 28)
    np.testing.assert_array_equal(bank[0], bank[1])  # angles wrap at 180


def test_wiener_deconvolution_is_the_textbook_filter() -> None:
    """The packed real spectra give I conj(K) / (|K|^2 + nsr), as complex numpy FFTs do."""
    rng = np.random.default_rng(1)
    gray = cv2.GaussianBlur(rng.integers(0, 256, (57, 83)).astype(np.uint8), (5, 5), 1.5)
    k = stroke_kernel(4.5, np.radians(70.0), 4)
    pad = k.shape[0]
    img = cv2.copyMakeBorder(gray, pad, pad, pad, pad, cv2.BORDER_REFLECT)
    H, W = cv2.getOptimalDFTSize(img.shape[0]), cv2.getOptimalDFTSize(img.shape[1])
    img = cv2.copyMakeBorder(img, 0, H - img.shape[0], 0, W - img.shape[1], cv2.BORDER_REFLECT)
    kp = np.zeros((H, W))
    kp[: k.shape[0], : k.shape[1]] = k
    K = np.fft.fft2(np.roll(kp, (-(k.shape[0] // 2), -(k.shape[1] // 2)), (0, 1)))
    ref = np.fft.ifft2(np.fft.fft2(img) * np.conj(K) / (np.abs(K) ** 2 + 0.01)).real
    ref = np.clip(ref[pad : pad + 57, pad : pad + 83] + 0.5, 0, 255).astype(np.uint8)
    out = wiener_deconvolve(gray, k, 0.01)
    assert np.abs(out.astype(int) - ref).max() <= 1


def _two_tags(blur_px: float):
    from league_ms.perception import CameraModel
    from league_ms.perception.geometry import make_transform, rot_x, rot_z
    from tests.perception.synth import warp_tags

    camera = CameraModel.from_fov(640, 480, 50.0)
    T1 = make_transform(rot_x(np.pi + 0.2) @ rot_z(0.3), [-0.03, 0.0, 0.5])
    T2 = make_transform(rot_x(np.pi + 0.2) @ rot_z(-0.4), [0.035, 0.01, 0.5])
    img = warp_tags(camera, [(1, 0.03, T1), (2, 0.03, T2)])
    gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if img.ndim == 3 else img
    if blur_px:
        k = stroke_kernel(blur_px, np.radians(30.0), 4)
        gray = cv2.filter2D(gray.astype(np.float32), -1, k, borderType=cv2.BORDER_REPLICATE)
    noisy = gray + np.random.default_rng(0).normal(0.0, 2.0, gray.shape)
    return camera, np.clip(noisy + 0.5, 0, 255).astype(np.uint8)


def _detector(camera, **kwargs):
    from league_ms.perception import TagDetector

    cfg = DetectorConfig(deblur=True, deblur_max_px=7.0, deblur_ref_min_side_px=16.0, **kwargs)
    return TagDetector(camera, {1: 0.03, 2: 0.03}, cfg)


def test_retry_refines_again_only_the_tags_asked_for() -> None:
    camera, image = _two_tags(5.0)
    det = _detector(camera)
    first = det.detect(image)
    assert [d.tag_id for d in first.detections] == [1, 2]
    assert min(d.blur_px for d in first.detections) > 2.0
    again = det.detect_deblurred(first, {2})
    assert again is not None and again.motion_blur is not None
    assert again.motion_blur.length_px == pytest.approx(5.0, abs=0.5)
    one, two = again.detections
    assert one is first.by_id[1] and not one.deblurred  # kept as the first pass saw it
    assert two.deblurred and two.blur_px < first.by_id[2].blur_px - 1.0
    everything = det.detect_deblurred(first)
    assert everything is not None and all(d.deblurred for d in everything.detections)


def test_sharp_frames_skip_the_stroke_fit(monkeypatch) -> None:
    import league_ms.perception.detector as detector_module

    calls = []
    fit = detector_module.estimate_motion_blur

    def counted(*args, **kwargs):
        calls.append(1)
        return fit(*args, **kwargs)

    monkeypatch.setattr(detector_module, "estimate_motion_blur", counted)
    camera, image = _two_tags(0.0)
    det = _detector(camera)
    first = det.detect(image)
    assert max(d.blur_px for d in first.detections) < 1.0
    assert det.detect_deblurred(first) is None and calls == []
    # with the pre-check off the fit runs, and measures no motion worth undoing either
    det = _detector(camera, deblur_min_edge_blur_px=0.0)
    assert det.detect_deblurred(det.detect(image)) is None and calls == [1]


def test_wiener_region_deconvolves_as_wiener_deconvolve_does() -> None:
    from league_ms.perception.deblur import WienerRegion

    rng = np.random.default_rng(2)
    gray = cv2.GaussianBlur(rng.integers(0, 256, (61, 90)).astype(np.uint8), (5, 5), 1.5)
    region = WienerRegion(gray, 5)
    for length, angle in [(4.0, 30.0), (5.5, 150.0), (4.0, 30.0)]:
        out = region.deconvolve(length, angle, 0.01)
        ref = wiener_deconvolve(gray, stroke_kernel(length, np.radians(angle), 5), 0.01)
        np.testing.assert_array_equal(out, ref)


def test_gradient_isotropy_falls_with_motion_blur_and_picks_the_right_stroke() -> None:
    from league_ms.perception.deblur import WienerRegion, gradient_isotropy

    img, _ = _scene()
    crop = (slice(PAD - 8, -PAD + 8), slice(PAD - 8, -PAD + 8))
    sharp = gradient_isotropy(_blur(img, 0.0, 0.0)[crop])
    blurred = _blur(img, 5.0, 30.0)
    assert gradient_isotropy(blurred[crop]) < sharp - 0.2
    # deconvolving with the true stroke gives back the most isotropic edges of every hypothesis
    # (its mirror image about the axes, 150 deg, smears them again)
    region = WienerRegion(blurred, 5)
    scores = {
        a: gradient_isotropy(region.deconvolve(5.0, a, 0.01)[crop]) for a in range(0, 180, 30)
    }
    assert max(scores, key=scores.get) == 30
    assert scores[30] > scores[150] + 0.1


def test_contrast_peaks_find_the_tag_first() -> None:
    from league_ms.perception.deblur import contrast_peaks

    tag = official_tag_bitmap(3, 3)
    canvas = np.full((240, 320), 128, np.uint8)
    canvas[150:180, 40:70] = tag
    canvas[20:60, 200:280] = 170  # a weaker edge elsewhere
    peaks = contrast_peaks(canvas, 2, 60.0)
    assert len(peaks) == 2
    (x, y), (x2, y2) = peaks
    assert 30 <= x <= 80 and 140 <= y <= 190
    assert np.hypot(x2 - x, y2 - y) >= 60.0
    assert contrast_peaks(np.full((64, 64), 90, np.uint8), 2, 16.0) == []


def _small_tag(blur_px: float, angle_deg: float, distance: float):
    """One 3 cm tag 16-19 px across (640x480, 50 deg), blurred by a straight stroke."""
    from league_ms.perception import CameraModel
    from league_ms.perception.geometry import make_transform, rot_x, rot_z
    from tests.perception.synth import warp_tags

    camera = CameraModel.from_fov(640, 480, 50.0)
    T = make_transform(rot_x(np.pi + 0.25) @ rot_z(0.3), [0.01, 0.0, distance])
    gray = cv2.cvtColor(warp_tags(camera, [(1, 0.03, T)]), cv2.COLOR_RGB2GRAY)
    if blur_px:
        k = stroke_kernel(blur_px, np.radians(angle_deg), 4)
        gray = cv2.filter2D(gray.astype(np.float32), -1, k, borderType=cv2.BORDER_REPLICATE)
    noisy = gray + np.random.default_rng(0).normal(0.0, 2.0, gray.shape)
    return camera, T, np.clip(noisy + 0.5, 0, 255).astype(np.uint8)


def _blind_detector(camera, **kwargs):
    from league_ms.perception import TagDetector

    settings = dict(deblur=True, deblur_max_px=7.0, deblur_ref_min_side_px=16.0, quad_decimate=1.0)
    cfg = DetectorConfig(**(settings | dict(deblur_small_max_px=6.0) | kwargs))
    return TagDetector(camera, {1: 0.03}, cfg)


@pytest.mark.parametrize(("angle", "distance"), [(100.0, 0.8), (150.0, 0.9)])
def test_blind_retry_finds_a_tag_nothing_decoded(angle: float, distance: float) -> None:
    camera, T, image = _small_tag(5.0, angle, distance)
    first = _blind_detector(camera).detect(image)
    assert first.detections == () and first.decoded == ()
    assert _blind_detector(camera).detect_deblurred(first) is None  # nothing to measure on
    again = _blind_detector(camera, deblur_blind=True).detect_deblurred(first)
    assert again is not None and again.motion_blur is not None
    # the pose comes from the stroke measured on the decoded tag, not from the hypothesis
    assert again.motion_blur.length_px == pytest.approx(5.0, abs=0.5)
    err = abs((np.degrees(again.motion_blur.angle_rad) - angle + 90.0) % 180.0 - 90.0)
    assert err <= 4.0
    (tag,) = again.detections
    assert tag.tag_id == 1 and tag.deblurred and tag.side_px >= 16.0
    assert np.linalg.norm(tag.T_cam_tag[:3, 3] - T[:3, 3]) < 0.005


def test_blind_retry_leaves_sharp_frames_alone(monkeypatch) -> None:
    import league_ms.perception.detector as detector_module

    built = []
    region = detector_module.WienerRegion

    def counted(*args, **kwargs):
        built.append(1)
        return region(*args, **kwargs)

    monkeypatch.setattr(detector_module, "WienerRegion", counted)
    # a sharp 12 px tag decodes but is too small to measure a stroke on: the blind search
    # would run, and the gradients' isotropy says there is no motion blur to look through
    camera, _, image = _small_tag(0.0, 0.0, 1.25)
    det = _blind_detector(camera, deblur_blind=True)
    first = det.detect(image)
    assert [d.tag_id for d in first.detections] == [1] and first.detections[0].side_px < 16.0
    assert det.detect_deblurred(first) is None and built == []
    # the same frame blurred passes the check (and is searched)
    _, _, blurred = _small_tag(5.0, 100.0, 0.8)
    det.detect_deblurred(det.detect(blurred))
    assert built


def test_small_tags_measure_the_stroke_with_a_smaller_footprint() -> None:
    camera, _, image = _small_tag(5.0, 30.0, 0.9)
    det = _blind_detector(camera, deblur_min_edge_blur_px=0.0)
    first = det.detect(image)
    (tag,) = first.detections
    assert 16.0 <= tag.side_px < 17.0
    again = det.detect_deblurred(first)
    assert again is not None and again.motion_blur is not None
    assert again.motion_blur.length_px == pytest.approx(5.0, abs=0.5)
    # without the second search the 11x11 footprint does not fit inside the tag and its ring
    no_fallback = _blind_detector(camera, deblur_min_edge_blur_px=0.0, deblur_small_max_px=0.0)
    assert no_fallback.detect_deblurred(first) is None


@pytest.mark.parametrize(
    "kwargs",
    [
        {"deblur_blind": True, "deblur": False},
        {"deblur_blind_regions": 0},
        {"deblur_blind_tries": 0},
        {"deblur_blind_region_frac": 0.0},
        {"deblur_blind_min_px": 6.0, "deblur_blind_max_px": 5.0},
        {"deblur_blind_max_px": 12.0},
        {"deblur_blind_angle_step_deg": 0.0},
        {"deblur_small_max_px": 0.5},
    ],
)
def test_blind_deblur_settings_are_validated(kwargs: dict) -> None:
    with pytest.raises(ValueError, match="deblur"):
        DetectorConfig(**kwargs)
