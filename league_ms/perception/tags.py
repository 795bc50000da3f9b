"""AprilTag tag36h11 images in the official orientation, and the tag frame used everywhere.

OpenCV's `DICT_APRILTAG_36h11` holds the same 587 codes as the official AprilTag images, but each
image rotated by 180 degrees (checked below against the detector). We generate with OpenCV and
rotate back, so the bitmaps equal the official `apriltag-imgs` tag36h11 PNGs; `verify_tag_bitmap`
checks that with the AprilTag detector itself (decoded id + the documented corner order).

Tag frame (one definition for the detector, the configs and the renderer): origin at the centre
of the black square, x to the right and y up on the upright printed image, z out of the printed
face towards the viewer. The tag size is the edge of the black square (apriltag_ros convention);
the official image adds a one-cell white ring, so the printed square is `size * 10 / 8`.
"""

from __future__ import annotations

import enum

import cv2
import numpy as np
from numpy.typing import NDArray

from league_ms.perception.geometry import F64, make_transform, rot_z

TAG36H11_NUM_IDS = 587
"""Number of codes in the tag36h11 family (ids 0..586)."""

TAG36H11_CELLS = 10
"""Cells per side of an official tag36h11 image: 6 data + 2 black border + 2 white ring."""

BLACK_CELLS = 8
"""Cells per side of the black square (what the tag `size` measures)."""

FAMILY = "tag36h11"
"""The only family this project uses; configs name it explicitly."""


class TagSource(enum.Enum):
    """Which generator the printed tags came from; decides the tag frame's in-plane rotation."""

    OFFICIAL = "official"
    """Official AprilTag images (apriltag-imgs, or `official_tag_bitmap`)."""
    OPENCV = "opencv"
    """`cv2.aruco.generateImageMarker(DICT_APRILTAG_36h11, ...)`: official image rotated 180 deg."""


def printed_from_official(source: TagSource) -> F64:
    """T_official_printed: printed tag frame in the frame AprilTag decodes (Rz(180) for OpenCV)."""
    return make_transform(rot_z(np.pi) if source is TagSource.OPENCV else np.eye(3), np.zeros(3))


def _check_id(tag_id: int) -> None:
    if not 0 <= int(tag_id) < TAG36H11_NUM_IDS:
        raise ValueError(f"tag id {tag_id} is not in {FAMILY} (0..{TAG36H11_NUM_IDS - 1})")


def opencv_tag_bitmap(tag_id: int, cell_px: int = 1) -> NDArray[np.uint8]:
    """The 10x10-cell image OpenCV generates (black square + white ring), `cell_px` px a cell."""
    _check_id(tag_id)
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    inner = cv2.aruco.generateImageMarker(
        dictionary, int(tag_id), BLACK_CELLS * cell_px, borderBits=1
    )
    return cv2.copyMakeBorder(
        inner, cell_px, cell_px, cell_px, cell_px, cv2.BORDER_CONSTANT, value=255
    )


def official_tag_bitmap(tag_id: int, cell_px: int = 1) -> NDArray[np.uint8]:
    """The official tag36h11 image (uint8, 0 black / 255 white, 10x10 cells incl. white ring)."""
    return np.ascontiguousarray(np.rot90(opencv_tag_bitmap(tag_id, cell_px), 2))


def tag_bitmap(tag_id: int, source: TagSource, cell_px: int = 1) -> NDArray[np.uint8]:
    """The image a printer would get for `source`; both share the tag frame of `TagSource`."""
    if source is TagSource.OPENCV:
        return opencv_tag_bitmap(tag_id, cell_px)
    return official_tag_bitmap(tag_id, cell_px)


def tag_corners(size: float) -> F64:
    """Corners of the black square in the tag frame, in `SOLVEPNP_IPPE_SQUARE` order.

    Order: top-left, top-right, bottom-right, bottom-left of the upright printed tag (x right,
    y up, z = 0), as OpenCV's IPPE_SQUARE requires.
    """
    h = size / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


APRILTAG_TO_TLTRBRBL = (3, 2, 1, 0)
"""AprilTag reports corners bottom-left, bottom-right, top-right, top-left (of the official
upright tag, image y down); this index permutation gives the `tag_corners` order."""


class TagBitmapError(AssertionError):
    """A generated bitmap did not decode as the expected id or orientation."""


def verify_tag_bitmap(tag_id: int, cell_px: int = 12) -> None:
    """Detect the official bitmap with libapriltag and check its id and corner order.

    The detector knows the official code words and reports corners in a fixed order relative
    to the decoded orientation, so an image rotated by 90/180/270 degrees fails here.
    """
    from league_ms.perception.apriltag_lib import AprilTagLibrary
    from league_ms.perception.detector import DetectorConfig

    img = official_tag_bitmap(tag_id, cell_px)
    pad = 3 * cell_px
    img = cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
    dets = AprilTagLibrary(DetectorConfig(quad_decimate=1.0)).detect(img)
    if len(dets) != 1 or dets[0].tag_id != tag_id or dets[0].hamming != 0:
        found = [(d.tag_id, d.hamming) for d in dets]
        raise TagBitmapError(
            f"tag {tag_id}: expected one exact detection, got (id, hamming) {found}"
        )
    lo, hi = pad + cell_px, pad + (TAG36H11_CELLS - 1) * cell_px  # black-square edges, pixel units
    # bottom-left, bottom-right, top-right, top-left in image coordinates (y down)
    expected = np.array([[lo, hi], [hi, hi], [hi, lo], [lo, lo]], dtype=np.float64)
    err = np.abs(np.asarray(dets[0].corners) - expected).max()
    if err > 1.0:
        raise TagBitmapError(
            f"tag {tag_id}: corners {np.round(dets[0].corners, 1).tolist()} are not in the "
            f"official orientation (expected {expected.tolist()}, max deviation {err:.1f} px)"
        )
