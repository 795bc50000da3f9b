"""Motion blur of a frame measured on its decoded tags, and Wiener deconvolution of image regions.

Camera motion blurs a whole frame with one kernel: a short straight stroke. Small tags blurred
over 2+ of their cells do not decode, but a larger tag of the same frame usually does, and its
appearance is then known exactly: the printed bitmap, warped by the homography of its corners.
`estimate_motion_blur` fits the stroke (length, direction) that turns that sharp rendering into
the observed pixels (per tag a free grey-level gain and offset; several tags add their costs), by
a coarse-to-fine search over a bank of stroke kernels whose costs all come from one normal-
equation matrix per tag. `wiener_deconvolve` then undoes the stroke in a region of the frame,
where the detector looks again.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

from league_ms.perception.geometry import F64
from league_ms.perception.tags import BLACK_CELLS, TAG36H11_CELLS, TagSource, tag_bitmap

_BITMAP_CELL_PX = 8
"""Pixels per cell of the bitmap the sharp reference is warped from."""


def stroke_kernel(length: float, angle_rad: float, radius: int) -> NDArray[np.float32]:
    """(2r+1, 2r+1) normalised kernel of a straight motion of `length` px at `angle_rad`,
    centred (its centroid is the middle pixel), anti-aliased by bilinear splatting."""
    n = 2 * radius + 1
    k = np.zeros((n, n), np.float32)
    m = max(int(np.ceil(length * 8)), 1)
    t = ((np.arange(m) + 0.5) / m - 0.5) * length
    x, y = radius + t * np.cos(angle_rad), radius + t * np.sin(angle_rad)
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0).astype(np.float32), (y - y0).astype(np.float32)
    for dx, dy, w in (
        (0, 0, (1 - fx) * (1 - fy)),
        (1, 0, fx * (1 - fy)),
        (0, 1, (1 - fx) * fy),
        (1, 1, fx * fy),
    ):
        np.add.at(k, (np.clip(y0 + dy, 0, n - 1), np.clip(x0 + dx, 0, n - 1)), w)
    return k / k.sum()


@lru_cache(maxsize=64)
def _bitmap(tag_id: int, source: TagSource) -> NDArray[np.float32]:
    return tag_bitmap(tag_id, source, _BITMAP_CELL_PX).astype(np.float32) / 255.0


@dataclass(frozen=True)
class MotionBlur:
    """A frame's motion blur: a straight stroke of `length_px` at `angle_rad` (image x to y)."""

    length_px: float
    angle_rad: float
    rms: float
    """RMS residual of the fit, grey levels."""
    tags: int
    """How many tags the fit used."""

    def kernel(self, radius: int) -> NDArray[np.float32]:
        return stroke_kernel(self.length_px, self.angle_rad, radius)


class _TagSystem:
    """Normal equations of one tag: pixels of its rendered sharp appearance around each pixel
    (im2col over the kernel support `cols`) against the observed grey levels."""

    def __init__(
        self,
        gray: NDArray[np.uint8],
        corners: F64,
        tag_id: int,
        source: TagSource,
        r: int,
        cols: NDArray[np.intp],
        max_pixels: int,
    ):
        self.ok = False
        cp = _BITMAP_CELL_PX
        lo, hi = cp - 0.5, (BLACK_CELLS + 1) * cp - 0.5
        src = np.array([[lo, lo], [hi, lo], [hi, hi], [lo, hi]], np.float32)
        H = cv2.getPerspectiveTransform(src, np.asarray(corners, np.float32))
        e = TAG36H11_CELLS * cp - 0.5
        outer = np.array([[[-0.5, -0.5], [e, -0.5], [e, e], [-0.5, e]]], np.float32)
        ring = cv2.perspectiveTransform(outer, H)[0]
        x0, y0 = np.floor(ring.min(0)).astype(int) - r - 1
        x1, y1 = np.ceil(ring.max(0)).astype(int) + r + 2
        h, w = gray.shape
        if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
            return
        T = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]]) @ H
        ref = cv2.warpPerspective(
            _bitmap(tag_id, source), T, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR, borderValue=-1
        )
        # only pixels whose whole (square) kernel footprint lies on the tag and its white ring:
        # what lies beyond the ring (the object's face) is unknown; and at least as many as the
        # square has (fewer, on 16-17 px tags, fitted the direction 10 deg off)
        n = 2 * r + 1
        valid = cv2.erode((ref >= 0).astype(np.uint8), np.ones((n, n), np.uint8)) > 0
        ys, xs = np.nonzero(valid)
        if len(ys) < n * n:
            return
        if len(ys) > max_pixels:
            # an even subset: a large tag has far more pixels than 10^2 unknowns need, and the
            # products below cost pixels x unknowns^2
            keep = np.linspace(0, len(ys) - 1, max_pixels).astype(np.intp)
            ys, xs = ys[keep], xs[keep]
        ref = np.where(ref < 0, 0.5, ref).astype(np.float32)
        dy, dx = np.divmod(cols, n)
        A = ref[ys[:, None] - (dy - r)[None, :], xs[:, None] - (dx - r)[None, :]]
        A = A.astype(np.float64)
        b = gray[y0:y1, x0:x1][ys, xs].astype(np.float64)
        # OpenCV's products, not numpy's: they keep to cv2.setNumThreads (OpenBLAS spins up its
        # own threads, which cost 5-10x the CPU time on a shared core)
        self.G = cv2.gemm(A, A, 1.0, None, 0.0, flags=cv2.GEMM_1_T)
        self.a1 = A.sum(0)
        self.ab = cv2.gemm(A, b[:, None], 1.0, None, 0.0, flags=cv2.GEMM_1_T).ravel()
        self.n, self.b1, self.bb = float(len(b)), float(b.sum()), float(b @ b)
        self.ok = True

    def costs(self, bank: NDArray) -> NDArray:
        """(M,) residual sum of squares of each kernel (rows of `bank`, flattened), with the best
        grey-level gain and offset for each."""
        uu = np.einsum("mi,mi->m", cv2.gemm(bank, self.G, 1.0, None, 0.0), bank)
        u1 = cv2.gemm(bank, self.a1[:, None], 1.0, None, 0.0).ravel()
        ub = cv2.gemm(bank, self.ab[:, None], 1.0, None, 0.0).ravel()
        det = uu * self.n - u1 * u1
        det = np.where(np.abs(det) < 1e-12, 1e-12, det)
        s = (ub * self.n - u1 * self.b1) / det
        c = (uu * self.b1 - u1 * ub) / det
        return np.maximum(self.bb - s * ub - c * self.b1, 0.0)


_ANGLE_STEP_DEG = 2
"""Angular step of the kernel grid (the coarse search's 10 deg and the fine 2 deg lie on it)."""


@lru_cache(maxsize=8)
def _kernel_grid(radius: int, lmax_q: int) -> NDArray[np.float64]:
    """(lmax_q + 1, 180 / 2, (2r+1)^2) flattened `stroke_kernel`s of every length 0..`lmax_q`
    quarter pixels (row 0 unused) and every even angle in degrees, built at once (bilinear
    splats summed by one `np.bincount` per length) instead of one kernel at a time in the
    search: ~1 ms per (radius, lmax) for the process, not ~0.5 ms per new kernel."""
    n = 2 * radius + 1
    angles = np.radians(np.arange(0, 180, _ANGLE_STEP_DEG))
    grid = np.zeros((lmax_q + 1, len(angles), n * n))
    rows = np.arange(len(angles))[:, None] * (n * n)
    for q in range(1, lmax_q + 1):
        length = q / 4.0
        m = max(int(np.ceil(length * 8)), 1)
        t = ((np.arange(m) + 0.5) / m - 0.5) * length
        x = radius + t[None, :] * np.cos(angles)[:, None]
        y = radius + t[None, :] * np.sin(angles)[:, None]
        x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
        fx, fy = x - x0, y - y0
        acc = np.zeros(len(angles) * n * n)
        for dx, dy, w in (
            (0, 0, (1 - fx) * (1 - fy)),
            (1, 0, fx * (1 - fy)),
            (0, 1, (1 - fx) * fy),
            (1, 1, fx * fy),
        ):
            idx = rows + np.clip(y0 + dy, 0, n - 1) * n + np.clip(x0 + dx, 0, n - 1)
            acc += np.bincount(idx.ravel(), w.ravel(), minlength=acc.size)
        k = acc.reshape(len(angles), n * n)
        grid[q] = k / k.sum(1, keepdims=True)
    grid.flags.writeable = False
    return grid


@lru_cache(maxsize=8)
def _support(radius: int, lmax_q: int) -> NDArray[np.intp]:
    """Flat footprint indices some kernel of the grid weights: a disc, ~2/3 of the square (the
    normal equations cost the square of their number)."""
    out = np.flatnonzero((_kernel_grid(radius, lmax_q)[1:] > 0).any(axis=(0, 1)))
    out.flags.writeable = False
    return out


def _bank(params: Sequence[tuple[int, int]], radius: int, lmax_q: int) -> NDArray[np.float64]:
    """Rows of `_kernel_grid` for (length in quarter px, whole even degrees) pairs, on the
    columns of `_support`."""
    grid = _kernel_grid(radius, lmax_q)
    q = np.array([p[0] for p in params])
    a = np.array([p[1] % 180 for p in params]) // _ANGLE_STEP_DEG
    return np.ascontiguousarray(grid[q, a][:, _support(radius, lmax_q)])


def _coarse(lmax_q: int) -> list[tuple[int, int]]:
    """The coarse search grid: no motion, then whole pixels x 10 degrees."""
    return [(4, 0)] + [(L, a) for L in range(8, lmax_q + 1, 4) for a in range(0, 180, 10)]


@lru_cache(maxsize=8)
def _coarse_bank(radius: int, lmax_q: int) -> NDArray[np.float64]:
    out = _bank(_coarse(lmax_q), radius, lmax_q)
    out.flags.writeable = False
    return out


def estimate_motion_blur(
    gray: NDArray[np.uint8],
    tags: Sequence[tuple[int, F64]],
    source: TagSource,
    max_length_px: float,
    max_pixels: int = 600,
) -> MotionBlur | None:
    """The straight motion stroke that best turns the sharp appearance of `tags` ((id, (4, 2)
    image corners in `tag_corners` order)) into `gray`; None when no tag is fully inside the
    frame with enough pixels. Lengths 1..`max_length_px` (1 = no motion); each tag's fit uses
    at most `max_pixels` of its pixels (an even subset)."""
    r = int(np.ceil(max_length_px / 2.0)) + 1
    lmax = int(np.floor(max_length_px * 4))
    cols = _support(r, lmax)
    systems = [_TagSystem(gray, c, tid, source, r, cols, max_pixels) for tid, c in tags]
    systems = [s for s in systems if s.ok]
    if not systems:
        return None
    # coarse: whole pixels, 10 degrees; fine: quarter pixels, 2 degrees around the best
    coarse = _coarse(lmax)
    bank = _coarse_bank(r, lmax)
    cost = sum(s.costs(bank) for s in systems)
    L0, a0 = coarse[int(np.argmin(cost))]
    fine = [
        (L, a)
        for L in range(max(L0 - 3, 2), min(L0 + 3, lmax) + 1)
        for a in (range(a0 - 8, a0 + 9, 2) if L0 > 4 else (0,))
    ]
    fcost = sum(s.costs(_bank(fine, r, lmax)) for s in systems)
    i = int(np.argmin(fcost))
    n = sum(s.n for s in systems)
    L, a = fine[i]
    rms = float(np.sqrt(fcost[i] / n))
    return MotionBlur(L / 4.0, float(np.radians(a % 180)), rms, len(systems))


@lru_cache(maxsize=64)
def _real_slots(height: int, width: int) -> NDArray[np.float32]:
    """(H, W) 1 where OpenCV's packed (CCS) spectrum of an H x W real image holds a real part,
    0 where it holds an imaginary part: the CCS spectrum of a unit impulse (all ones)."""
    impulse = np.zeros((height, width), np.float32)
    impulse[0, 0] = 1.0
    out = cv2.dft(impulse)
    out.flags.writeable = False
    return out


def wiener_deconvolve(
    gray: NDArray[np.uint8], kernel: NDArray[np.float32], nsr: float
) -> NDArray[np.uint8]:
    """`gray` with `kernel` undone by a Wiener filter (noise-to-signal power ratio `nsr`); the
    region is mirrored at its border first so the FFT's wrap-around does not ring into it.

    The spectra stay in OpenCV's packed real format (CCS; half the work of complex ones):
    I conj(K) / (|K|^2 + nsr) is two `cv2.mulSpectrums` with conj(K), and with the real-valued
    spectrum 1 / (|K|^2 + nsr), whose imaginary slots `_real_slots` zeroes."""
    h, w = gray.shape
    pad = kernel.shape[0]
    img = cv2.copyMakeBorder(gray, pad, pad, pad, pad, cv2.BORDER_REFLECT)
    H, W = cv2.getOptimalDFTSize(img.shape[0]), cv2.getOptimalDFTSize(img.shape[1])
    img = cv2.copyMakeBorder(img, 0, H - img.shape[0], 0, W - img.shape[1], cv2.BORDER_REFLECT)
    n = kernel.shape[0]
    kp = np.zeros((H, W), np.float32)
    kp[:n, :n] = kernel
    kp = np.roll(kp, (-(n // 2), -(n // 2)), (0, 1))
    K = cv2.dft(kp)
    image = cv2.dft(img.astype(np.float32))
    inv = _real_slots(H, W) / (cv2.mulSpectrums(K, K, 0, conjB=True) + nsr)
    spectrum = cv2.mulSpectrums(cv2.mulSpectrums(image, K, 0, conjB=True), inv, 0)
    out = cv2.idft(spectrum, flags=cv2.DFT_SCALE | cv2.DFT_REAL_OUTPUT)
    return np.clip(out[pad : pad + h, pad : pad + w] + 0.5, 0, 255).astype(np.uint8)


def contrast_peaks(
    gray: NDArray[np.uint8], count: int, separation_px: float, scale: int = 4, window: int = 5
) -> list[tuple[float, float]]:
    """Centres (x, y, full-resolution pixels) of the `count` places of highest local contrast
    (max - min grey level over `window` x `scale` pixels, on an image shrunk `scale` times),
    at least `separation_px` apart; strongest first. A printed tag's black square inside its
    white ring is the darkest-next-to-brightest pattern of most scenes, and stays so under
    motion blur that keeps it from decoding."""
    h, w = gray.shape
    small = cv2.resize(gray, (w // scale, h // scale), interpolation=cv2.INTER_AREA)
    k = np.ones((window, window), np.uint8)
    c = cv2.dilate(small, k).astype(np.float32) - cv2.erode(small, k).astype(np.float32)
    r = int(np.ceil(separation_px / scale))
    out: list[tuple[float, float]] = []
    for _ in range(count):
        i = int(np.argmax(c))
        y, x = divmod(i, c.shape[1])
        if c[y, x] <= 0:
            break
        out.append((x * scale + scale / 2.0, y * scale + scale / 2.0))
        c[max(y - r, 0) : y + r + 1, max(x - r, 0) : x + r + 1] = 0.0
    return out


def gradient_isotropy(gray: NDArray[np.uint8]) -> float:
    """Smaller / larger eigenvalue of the region's gradient structure tensor, in [0, 1]: near 1
    where edges of every direction are equally sharp, small where one direction's gradients
    were smeared away, as motion blur does (on the hard bench's brightest tag regions: median
    0.84 sharp, 0.44 with 5 px of motion blur)."""
    img = gray.astype(np.float32)
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1)
    xx, yy, xy = float(np.sum(gx * gx)), float(np.sum(gy * gy)), float(np.sum(gx * gy))
    half_trace = 0.5 * (xx + yy)
    disc = float(np.sqrt(max(half_trace * half_trace - (xx * yy - xy * xy), 0.0)))
    return (half_trace - disc) / max(half_trace + disc, 1e-9)


@lru_cache(maxsize=256)
def _stroke_spectrum(
    height: int, width: int, length_q: int, angle_deg: int, radius: int, nsr: float
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """CCS spectrum K of `stroke_kernel(length_q / 4, angle_deg)` on an H x W grid (centred at
    the origin) and the real spectrum 1 / (|K|^2 + nsr) of the Wiener filter."""
    kernel = stroke_kernel(length_q / 4.0, float(np.radians(angle_deg)), radius)
    n = kernel.shape[0]
    kp = np.zeros((height, width), np.float32)
    kp[:n, :n] = kernel
    kp = np.roll(kp, (-(n // 2), -(n // 2)), (0, 1))
    K = cv2.dft(kp)
    inv = _real_slots(height, width) / (cv2.mulSpectrums(K, K, 0, conjB=True) + nsr)
    K.flags.writeable = False
    inv.flags.writeable = False
    return K, inv


class WienerRegion:
    """One image region deconvolved under several stroke hypotheses: the region's spectrum is
    computed once, each stroke's filter is cached by (grid, stroke), so a hypothesis costs one
    inverse DFT. Same output as `wiener_deconvolve` with `stroke_kernel(length, angle,
    radius)`."""

    def __init__(self, gray: NDArray[np.uint8], radius: int) -> None:
        self.h, self.w = gray.shape
        self.pad = 2 * radius + 1
        self.radius = radius
        img = cv2.copyMakeBorder(gray, *(4 * [self.pad]), cv2.BORDER_REFLECT)
        H, W = cv2.getOptimalDFTSize(img.shape[0]), cv2.getOptimalDFTSize(img.shape[1])
        img = cv2.copyMakeBorder(img, 0, H - img.shape[0], 0, W - img.shape[1], cv2.BORDER_REFLECT)
        self.shape = (H, W)
        self.spectrum = cv2.dft(img.astype(np.float32))

    def deconvolve(self, length_px: float, angle_deg: float, nsr: float) -> NDArray[np.uint8]:
        K, inv = _stroke_spectrum(
            *self.shape, round(length_px * 4), round(angle_deg) % 180, self.radius, nsr
        )
        spectrum = cv2.mulSpectrums(cv2.mulSpectrums(self.spectrum, K, 0, conjB=True), inv, 0)
        out = cv2.idft(spectrum, flags=cv2.DFT_SCALE | cv2.DFT_REAL_OUTPUT)
        p = self.pad
        return np.clip(out[p : p + self.h, p : p + self.w] + 0.5, 0, 255).astype(np.uint8)
