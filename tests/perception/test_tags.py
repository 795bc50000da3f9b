"""Tag bitmaps: official orientation verified by libapriltag; the OpenCV variant is rotated."""

from __future__ import annotations

import numpy as np
import pytest

from league_ms.perception.geometry import rot_z
from league_ms.perception.tags import (
    TAG36H11_NUM_IDS,
    TagSource,
    official_tag_bitmap,
    opencv_tag_bitmap,
    printed_from_official,
    tag_bitmap,
    tag_corners,
    verify_tag_bitmap,
)


@pytest.mark.parametrize("tag_id", [0, 1, 7, 42, 99, 255, 300, 586])
def test_official_bitmaps_decode_in_official_orientation(tag_id):
    verify_tag_bitmap(tag_id)


def test_bitmap_layout():
    img = official_tag_bitmap(0, cell_px=1)
    assert img.shape == (10, 10) and img.dtype == np.uint8
    ring = np.concatenate([img[0], img[-1], img[:, 0], img[:, -1]])
    border = np.concatenate([img[1, 1:-1], img[-2, 1:-1], img[1:-1, 1], img[1:-1, -2]])
    assert (ring == 255).all() and (border == 0).all()
    big = official_tag_bitmap(0, cell_px=5)
    np.testing.assert_array_equal(big[::5, ::5], img)


def test_opencv_bitmap_is_official_rotated_180():
    for tag_id in (3, 100, 586):
        np.testing.assert_array_equal(
            np.rot90(opencv_tag_bitmap(tag_id, 2), 2), official_tag_bitmap(tag_id, 2)
        )
        assert not np.array_equal(opencv_tag_bitmap(tag_id), official_tag_bitmap(tag_id))
    np.testing.assert_array_equal(tag_bitmap(5, TagSource.OPENCV), opencv_tag_bitmap(5))
    np.testing.assert_allclose(printed_from_official(TagSource.OPENCV)[:3, :3], rot_z(np.pi))
    np.testing.assert_allclose(printed_from_official(TagSource.OFFICIAL), np.eye(4))


def test_rotated_bitmap_fails_verification(monkeypatch):
    import league_ms.perception.tags as tags

    monkeypatch.setattr(tags, "official_tag_bitmap", tags.opencv_tag_bitmap)
    with pytest.raises(tags.TagBitmapError, match="not in the official orientation"):
        tags.verify_tag_bitmap(12)


def test_ids_out_of_family_are_refused():
    with pytest.raises(ValueError, match=r"0\.\.586"):
        official_tag_bitmap(TAG36H11_NUM_IDS)
    with pytest.raises(ValueError, match="tag36h11"):
        opencv_tag_bitmap(-1)


def test_tag_corners_order_for_ippe_square():
    c = tag_corners(0.04)
    # top-left, top-right, bottom-right, bottom-left with y up: clockwise seen from +z
    np.testing.assert_allclose(
        c[:, :2], [[-0.02, 0.02], [0.02, 0.02], [0.02, -0.02], [-0.02, -0.02]]
    )
    assert (c[:, 2] == 0).all()
