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
        {"deblur": True, "refine_corners": False},
    ],
)
def test_deblur_settings_are_validated(kwargs: dict) -> None:
    with pytest.raises(ValueError, match="deblur"):
        DetectorConfig(**kwargs)
