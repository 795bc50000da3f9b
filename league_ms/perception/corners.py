"""Sub-pixel tag corners from the black-border edges, and a blur measure that can reject a tag.

libapriltag's own edge refinement puts each edge at the gradient centroid along its normal. When
the image is blurred by more than a fraction of a tag cell (motion blur, defocus), the white ring
(one cell wide) and the surface behind it leak into that centroid and every edge moves by a
fraction of a pixel; on a 30 px tag that is several millimetres of depth, with a perfectly good
decision margin (measured on rendered scenes: 3 px of motion blur moved single-tag poses by up
to 10 mm; with this refinement by up to 6 mm, and the blur gate rejects those tags). Here each
edge is instead placed where the intensity crosses halfway between the black border and the
white ring, both sampled half a cell from the edge: for any symmetric blur narrower than a cell
that crossing stays on the true edge. The steepness of the same profiles (contrast / steepest
slope = blur length) measures the blur, so a tag blurred beyond what this model covers is
rejected rather than trusted.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from league_ms.perception.geometry import F64
from league_ms.perception.tags import BLACK_CELLS


@dataclass(frozen=True, eq=False)
class EdgeRefinement:
    """Refined corners of one tag and the evidence behind them."""

    corners: F64
    """(4, 2) refined corners, same order and pixel convention as the input."""
    edge_width_px: F64
    """(4,) median blur of each edge: contrast / steepest slope, i.e. the length of the box blur
    that would produce the profile, pixels (about 1.5 on sharp renders)."""
    cell_px: F64
    """(4,) tag cell size across each edge (along its normal), pixels."""
    contrast: F64
    """(4,) median white-ring minus black-border intensity of each edge, grey levels."""
    line_residual_px: F64
    """(4,) RMS distance of each edge's crossing points from its fitted line."""
    valid: bool
    """False when too few profiles of some edge were usable (occluded or low contrast)."""

    @property
    def blur_cells(self) -> float:
        """Worst edge width in units of the tag cell (the refinement model needs well under 1)."""
        return float(np.max(self.edge_width_px / self.cell_px))

    def excess_blur_px(self, sharp_px: float) -> F64:
        """(4,) blur of each edge beyond what an in-focus edge shows (`sharp_px`: pixel footprint
        and lens), combined like independent widths: sqrt(max(w^2 - sharp^2, 0))."""
        return np.sqrt(np.maximum(self.edge_width_px**2 - sharp_px**2, 0.0))

    @property
    def contrast_ratio(self) -> float:
        """Weakest edge's contrast over the strongest's: well under 1 when something darker than
        the white ring covers part of it, a shadow edge crosses it, or blur along one direction
        spreads one pair of edges over more than a cell."""
        return float(self.contrast.min() / max(self.contrast.max(), 1e-9))


def refine_tag_corners(
    gray: NDArray[np.uint8],
    corners: F64,
    min_contrast: float = 25.0,
    step_px: float = 0.1,
) -> EdgeRefinement:
    """Refine a tag's 4 corners (cyclic order, OpenCV pixel convention) on a grayscale image.

    All four edges are sampled and solved at once (one `cv2.remap`, batched line fits): a
    per-edge Python loop is too slow for a frame of 6-10 small tags.
    """
    c = np.asarray(corners, dtype=np.float64)
    # work on a float crop around the tag (converting the whole frame per tag is slow)
    a, b = c, c[[1, 2, 3, 0]]  # edge i runs from corner i to corner i + 1
    length = np.sqrt(np.sum((b - a) ** 2, axis=1))
    d = (b - a) / length[:, None]
    pad = float(length.max()) / BLACK_CELLS + 3.0
    x0, y0 = (np.floor(c.min(0) - pad).astype(int)).clip(0)
    x1, y1 = np.ceil(c.max(0) + pad).astype(int) + 1
    g = gray[y0:y1, x0:x1].astype(np.float32)
    origin = np.array([x0, y0], dtype=np.float64)
    n = np.column_stack([-d[:, 1], d[:, 0]])
    outward = np.sum(n * ((a + b) / 2 - c.mean(0)), axis=1) >= 0
    n[~outward] *= -1.0  # outward: from the black border towards the white ring
    # cell size across each edge: the quad's extent along the normal (perspective can make it
    # much smaller than the edge's own length), measured to the opposite edge's midpoint
    opposite = (c[[2, 3, 0, 1]] + c[[3, 0, 1, 2]]) / 2
    cell = np.abs(np.sum((opposite - a) * n, axis=1)) / BLACK_CELLS
    # the same number of samples on every edge: offsets over +-half a cell in steps of about
    # `step_px` (exactly step_px on the edge with the widest cell)
    n_off = int(np.ceil(cell.max() / step_px)) + 1
    offs = np.linspace(-0.5, 0.5, n_off)[None, :] * cell[:, None]  # (4, S)
    step = cell / (n_off - 1)
    m = max(8, int(length.max() / 1.5))
    ts = np.linspace(1.2 / BLACK_CELLS, 1.0 - 1.2 / BLACK_CELLS, m)
    base = a[:, None, :] + ts[None, :, None] * (b - a)[:, None, :]  # (4, M, 2)
    pts = base[:, :, None, :] + offs[:, None, :, None] * n[:, None, None, :]  # (4, M, S, 2)
    prof = cv2.remap(
        g,
        (pts[..., 0] - origin[0]).reshape(4 * m, n_off).astype(np.float32),
        (pts[..., 1] - origin[1]).reshape(4 * m, n_off).astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    ).astype(np.float64)
    prof = prof.reshape(4, m, n_off)
    inner, outer = prof[..., 0], prof[..., -1]
    contrast = outer - inner
    # first offset where each profile reaches half-way
    level = inner + 0.5 * contrast
    above = prof >= level[..., None]
    first = np.argmax(above, axis=2)
    ok = (contrast >= min_contrast) & above.any(axis=2) & (first > 0)
    k = np.maximum(first, 1)
    e, p = np.indices(k.shape)
    lo, hi = prof[e, p, k - 1], prof[e, p, k]
    off_lo = offs[e, k - 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        half = off_lo + (level - lo) / (hi - lo) * step[:, None]
    ok &= np.isfinite(half)
    found = base + np.where(ok, half, 0.0)[..., None] * n[:, None, :]  # (4, M, 2)
    # a step of contrast C blurred by a box of k px rises with slope C / k at most
    slope = np.maximum(np.diff(prof, axis=2).max(axis=2) / step[:, None], 1e-6)
    w = np.where(ok, contrast / slope, np.nan)
    count = ok.sum(axis=1)
    valid_edge = count >= max(4, m // 2)
    mean, direction, resid, used = _robust_lines(found, ok)
    residuals = np.sqrt(np.sum(np.where(used, resid**2, 0.0), axis=1) / np.maximum(used.sum(1), 1))
    widths = _masked_median(w, ok)
    contrasts = np.median(contrast, axis=1)
    valid = bool(valid_edge.all())
    # an edge without enough profiles keeps libapriltag's line
    mean = np.where(valid_edge[:, None], mean, a)
    direction = np.where(valid_edge[:, None], direction, d)
    widths = np.where(valid_edge, widths, np.inf)
    residuals = np.where(valid_edge, residuals, np.inf)
    out, parallel = _intersect_edges(mean, direction, c)
    valid = valid and not bool(parallel.any())
    return EdgeRefinement(out, widths, cell, contrasts, residuals, valid)


def _robust_lines(found: F64, ok: NDArray[np.bool_]) -> tuple[F64, F64, F64, NDArray[np.bool_]]:
    """Line fits: the principal direction of each edge's crossings, once more without outliers
    (beyond 3 MADs); (mean, direction, residuals, the crossings used)."""
    mean, direction, resid = _fit_lines(found, ok)
    mad = _masked_median(np.abs(resid), ok)
    keep = ok & (np.abs(resid) <= np.maximum(3.0 * mad * 1.4826, 0.05)[:, None])
    refit = (keep.sum(axis=1) >= 4) & (keep.sum(axis=1) < ok.sum(axis=1))
    if not refit.any():
        return mean, direction, resid, ok
    mean2, direction2, resid2 = _fit_lines(found, keep)
    mean = np.where(refit[:, None], mean2, mean)
    direction = np.where(refit[:, None], direction2, direction)
    resid = np.where(refit[:, None], resid2, resid)
    return mean, direction, resid, np.where(refit[:, None], keep, ok)


def _intersect_edges(mean: F64, direction: F64, fallback: F64) -> tuple[F64, NDArray[np.bool_]]:
    """Corner i joins edge i-1 and edge i: p0 + s d0 = p1 + u d1 (Cramer's rule, all four);
    a corner of two parallel edges keeps `fallback`'s. (corners, parallel)."""
    prev = [3, 0, 1, 2]
    p0, d0, p1, d1 = mean[prev], direction[prev], mean, direction
    det = d0[:, 1] * d1[:, 0] - d0[:, 0] * d1[:, 1]
    rhs = p1 - p0
    parallel = np.abs(det) < 1e-9
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (rhs[:, 1] * d1[:, 0] - rhs[:, 0] * d1[:, 1]) / det
    return np.where(parallel[:, None], fallback, p0 + s[:, None] * d0), parallel


def _masked_median(values: F64, mask: NDArray[np.bool_]) -> F64:
    """Median of each row over its masked entries (nan for an empty row); np.nanmedian goes
    through masked arrays and costs ~10x more on these small rows."""
    v = np.sort(np.where(mask, values, np.inf), axis=1)
    cnt = mask.sum(axis=1)
    rows = np.arange(len(v))
    lo = v[rows, np.maximum(cnt - 1, 0) // 2]
    hi = v[rows, np.minimum(cnt // 2, v.shape[1] - 1)]
    return np.where(cnt > 0, 0.5 * (lo + hi), np.nan)


def _fit_lines(points: F64, mask: NDArray[np.bool_]) -> tuple[F64, F64, F64]:
    """Per row of (E, M, 2) points: masked mean, unit direction and signed residuals (E, M)."""
    wgt = mask.astype(np.float64)
    cnt = np.maximum(wgt.sum(axis=1), 1.0)
    mean = np.einsum("em,emk->ek", wgt, points) / cnt[:, None]
    q = (points - mean[:, None, :]) * wgt[..., None]
    cov = np.einsum("emi,emj->eij", q, q)
    _, vecs = np.linalg.eigh(cov)
    direction, normal = vecs[:, :, 1], vecs[:, :, 0]
    resid = np.einsum("emk,ek->em", points - mean[:, None, :], normal)
    return mean, direction, resid
