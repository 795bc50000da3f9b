"""Synthetic tag images without SAPIEN: exact homography warps of the tag bitmaps.

A tag at pose T_cam_tag is warped with H = K [r1 r2 t] at `supersample`x resolution and area
averaged down, so edges are anti-aliased like a camera's; everything is in OpenCV's pixel
convention (pixel centres at integers).
"""

from __future__ import annotations

import cv2
import numpy as np

from league_ms.perception import CameraModel
from league_ms.perception.geometry import invert, transform_points
from league_ms.perception.tags import BLACK_CELLS, TAG36H11_CELLS, TagSource, tag_bitmap

CELL_PX = 16


def warp_tags(
    camera: CameraModel,
    tags: list[tuple[int, float, np.ndarray]],
    source: TagSource = TagSource.OFFICIAL,
    background: int = 140,
    supersample: int = 4,
) -> np.ndarray:
    """RGB image of `camera` showing tags (id, size, T_cam_tag) on a flat grey background."""
    s = supersample
    big = np.full((camera.height * s, camera.width * s), background, dtype=np.uint8)
    A = np.array([[s, 0, 0.5 * s - 0.5], [0, s, 0.5 * s - 0.5], [0, 0, 1.0]])
    for tag_id, size, T in tags:
        bmp = tag_bitmap(tag_id, source, CELL_PX)
        L = size * TAG36H11_CELLS / BLACK_CELLS
        n = TAG36H11_CELLS * CELL_PX
        B = np.array(
            [[L / n, 0.0, 0.5 * L / n - L / 2], [0.0, -L / n, L / 2 - 0.5 * L / n], [0, 0, 1.0]]
        )
        P = camera.K @ np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]])
        H = A @ P @ B
        mask = cv2.warpPerspective(
            np.full_like(bmp, 255), H, big.shape[::-1], flags=cv2.INTER_LINEAR
        )
        warped = cv2.warpPerspective(bmp, H, big.shape[::-1], flags=cv2.INTER_LINEAR)
        alpha = mask.astype(np.float32) / 255.0
        big = (alpha * warped + (1 - alpha) * big).astype(np.uint8)
    small = cv2.resize(big, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
    return np.repeat(small[..., None], 3, axis=2)


def distort_image(camera: CameraModel, ideal: np.ndarray) -> np.ndarray:
    """What a lens with `camera.dist` records when an ideal pinhole camera sees `ideal`."""
    h, w = ideal.shape[:2]
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    und = camera.undistort_points(np.stack([xs.ravel(), ys.ravel()], 1))
    mx = und[:, 0].reshape(h, w).astype(np.float32)
    my = und[:, 1].reshape(h, w).astype(np.float32)
    return cv2.remap(ideal, mx, my, cv2.INTER_LINEAR, borderValue=(140, 140, 140))


def corners_px(camera: CameraModel, T_cam_tag: np.ndarray, size: float) -> np.ndarray:
    """Exact (distorted) pixel corners of a tag, `tag_corners` order."""
    from league_ms.perception.tags import tag_corners

    return camera.project_camera(transform_points(T_cam_tag, tag_corners(size)))


__all__ = ["corners_px", "distort_image", "invert", "warp_tags"]
