"""An annotated image per loop step: what perception saw and what it concluded.

Accepted tags are outlined with their id, every estimated object gets its frame axes (x red,
y green, z blue) and name, and a text panel lists the rejected tags and missing objects with
perception's reasons, then the step's status. Drawn on the undistorted image, where the
detector's corners and the projections with zero distortion live.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from league_ms.perception.filtering import SceneEstimate
from league_ms.perception.geometry import transform_points
from league_ms.perception.sources import write_image

AXIS_LENGTH = 0.03
"""Length (m) of the drawn object axes."""


def _text(img: NDArray, lines: Sequence[tuple[str, tuple[int, int, int]]]) -> None:
    scale = max(0.4, img.shape[0] / 1400)
    step = int(24 * scale / 0.5)
    h = step * len(lines) + 8
    overlay = img.copy()
    cv2.rectangle(overlay, (0, 0), (img.shape[1], h), (0, 0, 0), -1)
    cv2.addWeighted(overlay, 0.55, img, 0.45, 0, dst=img)
    for k, (line, color) in enumerate(lines):
        cv2.putText(
            img,
            line[:160],
            (6, step * (k + 1)),
            cv2.FONT_HERSHEY_SIMPLEX,
            scale,
            color,
            1,
            cv2.LINE_AA,
        )


def annotate(
    image: NDArray[np.uint8], estimate: SceneEstimate, status: Sequence[str] = ()
) -> NDArray[np.uint8]:
    """RGB copy of `image` with the estimate drawn on it (see the module docstring)."""
    if not estimate.frames:
        raise ValueError("annotate: the estimate holds no frames (perceive at least one image)")
    frame = estimate.frames[-1]
    camera = frame.detections.camera
    img = np.ascontiguousarray(camera.undistort_image(image).copy())
    thick = max(1, img.shape[0] // 360)
    for det in frame.detections.detections:
        pts = np.round(det.corners).astype(np.int32)
        cv2.polylines(img, [pts], True, (0, 255, 0), thick, cv2.LINE_AA)
        cv2.putText(
            img,
            str(det.tag_id),
            tuple(pts[0]),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4,
            (0, 255, 0),
            1,
            cv2.LINE_AA,
        )
    for name, obj in estimate.objects.items():
        axes = np.array([[0, 0, 0], [AXIS_LENGTH, 0, 0], [0, AXIS_LENGTH, 0], [0, 0, AXIS_LENGTH]])
        px = camera.project_base(transform_points(obj.T_base_obj, axes), distort=False)
        o = tuple(np.round(px[0]).astype(int))
        for k, color in ((1, (255, 0, 0)), (2, (0, 255, 0)), (3, (0, 0, 255))):
            cv2.line(img, o, tuple(np.round(px[k]).astype(int)), color, thick + 1, cv2.LINE_AA)
        cv2.putText(
            img,
            name,
            (o[0] + 6, o[1] - 6),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            (255, 255, 0),
            1,
            cv2.LINE_AA,
        )
    lines: list[tuple[str, tuple[int, int, int]]] = [(s, (255, 255, 255)) for s in status]
    lines += [(f"missing {m.message}", (255, 80, 80)) for m in estimate.missing.values()]
    rejected = {(r.tag_id, r.reason.name) for f in estimate.frames for r in f.detections.rejected}
    if rejected:
        lines.append(
            (
                "rejected tags: "
                + ", ".join(f"{i} ({why.lower()})" for i, why in sorted(rejected)),
                (255, 200, 0),
            )
        )
    if lines:
        _text(img, lines)
    return img


def write_annotated(
    path: str | Path, image: NDArray[np.uint8], estimate: SceneEstimate, status: Sequence[str] = ()
) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_image(path, annotate(image, estimate, status))
    return path
