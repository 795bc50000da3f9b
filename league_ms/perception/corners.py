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


def refine_tag_corners(
    gray: NDArray[np.uint8],
    corners: F64,
    min_contrast: float = 25.0,
    step_px: float = 0.1,
) -> EdgeRefinement:
    """Refine a tag's 4 corners (cyclic order, OpenCV pixel convention) on a grayscale image."""
    c = np.asarray(corners, dtype=np.float64)
    # work on a float crop around the tag (converting the whole frame costs ~1 ms per tag)
    pad = float(np.linalg.norm(c - np.roll(c, 1, axis=0), axis=1).max()) / BLACK_CELLS + 3.0
    x0, y0 = (np.floor(c.min(0) - pad).astype(int)).clip(0)
    x1, y1 = np.ceil(c.max(0) + pad).astype(int) + 1
    g = gray[y0:y1, x0:x1].astype(np.float32)
    origin = np.array([x0, y0], dtype=np.float64)
    centre = c.mean(0)
    lines, widths, cells, contrasts, residuals = [], [], [], [], []
    valid = True
    for i in range(4):
        a, b = c[i], c[(i + 1) % 4]
        length = float(np.linalg.norm(b - a))
        d = (b - a) / length
        n = np.array([-d[1], d[0]])
        if np.dot(n, (a + b) / 2 - centre) < 0:
            n = -n  # outward: from the black border towards the white ring
        # cell size across this edge: the quad's extent along the normal (perspective can make
        # it much smaller than the edge's own length), measured to the opposite edge's midpoint
        opposite = (c[(i + 2) % 4] + c[(i + 3) % 4]) / 2
        cell = float(abs(np.dot(opposite - a, n))) / BLACK_CELLS
        offs = np.arange(-0.5 * cell, 0.5 * cell + 1e-9, step_px)
        m = max(8, int(length / 1.5))
        ts = np.linspace(1.2 / BLACK_CELLS, 1.0 - 1.2 / BLACK_CELLS, m)
        base = a[None, :] + ts[:, None] * (b - a)[None, :]
        pts = base[:, None, :] + offs[None, :, None] * n[None, None, :]
        prof = cv2.remap(
            g,
            (pts[..., 0] - origin[0]).astype(np.float32),
            (pts[..., 1] - origin[1]).astype(np.float32),
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        ).astype(np.float64)
        inner, outer = prof[:, 0], prof[:, -1]
        contrast = outer - inner
        # first offset where each profile reaches half-way (vectorised over the profiles)
        level = inner + 0.5 * contrast
        above = prof >= level[:, None]
        first = np.argmax(above, axis=1)
        ok = (contrast >= min_contrast) & above.any(axis=1) & (first > 0)
        rows = np.nonzero(ok)[0]
        k = first[rows]
        y0, y1 = prof[rows, k - 1], prof[rows, k]
        half = offs[k - 1] + (level[rows] - y0) / (y1 - y0) * step_px
        found = base[rows] + half[:, None] * n[None, :]
        # a step of contrast C blurred by a box of k px rises with slope C / k at most
        slope = np.maximum(np.diff(prof[rows], axis=1).max(axis=1) / step_px, 1e-6)
        w = contrast[rows] / slope
        if len(found) < max(4, m // 2):
            valid = False
            lines.append((a, d))
            widths.append(np.inf)
            contrasts.append(float(np.median(contrast)))
            residuals.append(np.inf)
            cells.append(cell)
            continue
        P = np.asarray(found)
        mean = P.mean(0)
        _, _, Vt = np.linalg.svd(P - mean)
        direction = Vt[0]
        r = (P - mean) @ Vt[1]
        keep = np.abs(r) <= max(3.0 * np.median(np.abs(r)) * 1.4826, 0.05)
        if keep.sum() >= 4 and not keep.all():
            mean = P[keep].mean(0)
            _, _, Vt = np.linalg.svd(P[keep] - mean)
            direction = Vt[0]
            r = (P[keep] - mean) @ Vt[1]
        lines.append((mean, direction))
        widths.append(float(np.median(w)))
        contrasts.append(float(np.median(contrast)))
        residuals.append(float(np.sqrt(np.mean(r**2))))
        cells.append(cell)
    out = np.empty((4, 2))
    for i in range(4):
        (p0, d0), (p1, d1) = lines[i - 1], lines[i]  # corner i joins edge i-1 and edge i
        A = np.column_stack([d0, -d1])
        if abs(np.linalg.det(A)) < 1e-9:
            out[i] = c[i]
            valid = False
            continue
        s = np.linalg.solve(A, p1 - p0)
        out[i] = p0 + s[0] * d0
    return EdgeRefinement(
        out,
        np.asarray(widths),
        np.asarray(cells),
        np.asarray(contrasts),
        np.asarray(residuals),
        valid,
    )
