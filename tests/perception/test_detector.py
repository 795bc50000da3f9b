"""Detector on synthetic warps: pose accuracy, tag-source rotation, gates, image checks."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from league_ms.perception import (
    CameraModel,
    DetectorConfig,
    ImageError,
    ImageSizeError,
    RejectReason,
    TagDetector,
    TagSource,
)
from league_ms.perception.geometry import (
    make_transform,
    pose_distance,
    rot_x,
    rot_y,
    rot_z,
)
from tests.perception.synth import corners_px, distort_image, warp_tags

SIZE = 0.05


@pytest.fixture(scope="module")
def camera() -> CameraModel:
    return CameraModel.from_fov(640, 480, 50.0)


def tag_pose(x: float, y: float, z: float, roll: float, pitch: float, yaw: float) -> np.ndarray:
    return make_transform(rot_x(np.pi + roll) @ rot_y(pitch) @ rot_z(yaw), [x, y, z])


POSES = [
    tag_pose(0.0, 0.0, 0.45, 0.0, 0.0, 0.3),
    tag_pose(0.08, -0.05, 0.6, 0.4, -0.2, 1.2),
    tag_pose(-0.1, 0.06, 0.5, -0.5, 0.3, -2.0),
    tag_pose(0.02, 0.1, 0.8, 0.2, 0.5, 2.9),
]


@pytest.mark.parametrize("pose_index", range(len(POSES)))
def test_pose_of_synthetic_tag_is_accurate(camera, pose_index):
    T = POSES[pose_index]
    image = warp_tags(camera, [(7, SIZE, T)])
    result = TagDetector(camera, {7: SIZE}).detect(image)
    assert [d.tag_id for d in result.detections] == [7]
    d = result.detections[0]
    dt, dr = pose_distance(d.T_cam_tag, T)
    assert dt < 0.002 and dr < 1.0, (dt, dr)
    # corners come back in tag_corners order and in OpenCV's pixel convention
    np.testing.assert_allclose(d.corners, corners_px(camera, T, SIZE), atol=0.25)
    assert d.reprojection_error_px < 0.3
    assert d.blur_cells < 0.3 and d.contrast_ratio > 0.9


def test_blur_gate_is_scale_aware(camera):
    """A sharp 16 px tag's edges are 2 px cells wide in total, which a gate on width / cell read
    as blur; the gate judges only the blur beyond a sharp edge, so the same threshold keeps the
    sharp small tag and refuses a 42 px tag smeared by 9 px."""
    from league_ms.perception.apriltag_lib import AprilTagLibrary
    from league_ms.perception.corners import refine_tag_corners
    from league_ms.perception.detector import APRILTAG_TO_TLTRBRBL, to_gray_u8

    cfg = DetectorConfig(quad_decimate=1.0, max_blur_cells=0.8, min_contrast_ratio=0.0)
    T_far = make_transform(rot_x(np.pi + 0.2) @ rot_z(0.3), [0.02, 0.01, 1.6])
    small = warp_tags(camera, [(7, SIZE, T_far)])
    d = TagDetector(camera, {7: SIZE}, cfg).detect(small).by_id[7]
    assert d.side_px < 17 and d.blur_cells < 0.1 and d.blur_px < 0.5
    raw = AprilTagLibrary(cfg).detect(to_gray_u8(small))[0]
    corners = np.asarray(raw.corners, float)[list(APRILTAG_TO_TLTRBRBL)] - 0.5
    assert refine_tag_corners(to_gray_u8(small), corners).blur_cells > 0.5  # width / cell
    blurred = cv2.blur(small, (3, 1))
    assert TagDetector(camera, {7: SIZE}, cfg).detect(blurred).by_id[7].blur_px > 0.8
    T_near = make_transform(rot_x(np.pi + 0.2) @ rot_z(0.3), [0.02, 0.01, 0.6])
    smeared = cv2.blur(warp_tags(camera, [(7, SIZE, T_near)]), (9, 1))
    result = TagDetector(camera, {7: SIZE}, cfg).detect(smeared)
    assert result.detections == ()
    (rej,) = result.rejected
    assert rej.reason is RejectReason.BLURRED
    assert "beyond sharp" in rej.message and "cell > 0.8" in rej.message


def test_partly_covered_tag_is_refused_by_its_edge_contrast(camera):
    T = make_transform(rot_x(np.pi + 0.1) @ rot_z(0.2), [0.0, 0.0, 0.5])
    image = warp_tags(camera, [(7, SIZE, T)])
    c = corners_px(camera, T, SIZE)
    # a grey bar (an arm link) over the white ring along one edge, black border left visible
    a, b = c[1], c[2]
    n = (a + b) / 2 - c.mean(0)
    n /= np.linalg.norm(n)
    quad = np.array([a + 2 * n, b + 2 * n, b + 9 * n, a + 9 * n]).round().astype(np.int32)
    covered = image.copy()
    cv2.fillConvexPoly(covered, quad, (50, 50, 50))
    result = TagDetector(camera, {7: SIZE}).detect(covered)
    assert [r.reason for r in result.rejected] == [RejectReason.EDGES_INCONSISTENT]
    assert "weakest / strongest" in result.rejected[0].message
    assert [d.tag_id for d in TagDetector(camera, {7: SIZE}).detect(image).detections] == [7]


def test_opencv_printed_tags_are_rotated_180_degrees(camera):
    T = POSES[1]
    image = warp_tags(camera, [(3, SIZE, T)], source=TagSource.OPENCV)
    as_opencv = TagDetector(camera, {3: SIZE}, DetectorConfig(tag_source=TagSource.OPENCV))
    as_official = TagDetector(camera, {3: SIZE}, DetectorConfig(tag_source=TagSource.OFFICIAL))
    d_cv = as_opencv.detect(image).by_id[3]
    d_off = as_official.detect(image).by_id[3]
    dt, dr = pose_distance(d_cv.T_cam_tag, T)
    assert dt < 0.002 and dr < 1.0
    # declaring the wrong source gives the same position but a frame turned by 180 deg about z
    flipped = d_off.T_cam_tag @ make_transform(rot_z(np.pi), np.zeros(3))
    dt, dr = pose_distance(flipped, d_cv.T_cam_tag)
    assert dt < 1e-6 and dr < 0.1


def test_unknown_and_duplicate_ids_are_rejected_with_reasons(camera):
    T1 = make_transform(rot_x(np.pi), [-0.08, 0.0, 0.5])
    T2 = make_transform(rot_x(np.pi), [0.08, 0.0, 0.5])
    T3 = make_transform(rot_x(np.pi), [0.0, 0.09, 0.5])
    image = warp_tags(camera, [(1, SIZE, T1), (1, SIZE, T2), (42, SIZE, T3)])
    result = TagDetector(camera, {1: SIZE, 2: SIZE}).detect(image)
    assert result.detections == ()
    reasons = sorted((r.tag_id, r.reason) for r in result.rejected)
    assert reasons == [
        (1, RejectReason.DUPLICATE),
        (1, RejectReason.DUPLICATE),
        (42, RejectReason.UNKNOWN_ID),
    ]
    assert result.unknown_ids == frozenset({42})
    assert "42" in next(r.message for r in result.rejected if r.tag_id == 42)


def test_lens_distortion_is_removed_before_pnp():
    K = np.array([[520.0, 0.0, 319.5], [0.0, 520.0, 239.5], [0.0, 0.0, 1.0]])
    lens = CameraModel(640, 480, K, np.array([-0.28, 0.09, 0.0005, -0.0008, -0.01]))
    pinhole = CameraModel(640, 480, K)
    T = make_transform(rot_x(np.pi + 0.3) @ rot_z(0.5), [0.14, 0.09, 0.5])  # near a corner
    image = distort_image(lens, warp_tags(pinhole, [(5, SIZE, T)]))
    with_model = TagDetector(lens, {5: SIZE}).detect(image).by_id[5]
    dt, dr = pose_distance(with_model.T_cam_tag, T)
    assert dt < 0.003 and dr < 1.0, (dt, dr)
    # without the distortion model the same corners give a pose centimetres off (21 mm here)
    ignoring = TagDetector(pinhole, {5: SIZE}).detect(image).by_id[5]
    assert pose_distance(ignoring.T_cam_tag, T)[0] > 0.01


def test_image_checks(camera):
    det = TagDetector(camera, {0: SIZE})
    with pytest.raises(ImageSizeError, match=r"1280x720 .* 640x480"):
        det.detect(np.zeros((720, 1280, 3), np.uint8))
    with pytest.raises(ImageSizeError, match="transposed"):
        det.detect(np.zeros((640, 480), np.uint8))
    with pytest.raises(ImageError, match="dtype int32"):
        det.detect(np.zeros((480, 640), np.int32))
    with pytest.raises(ImageError, match=r"\[0, 1\]"):
        det.detect(np.full((480, 640), 3.0))
    T = POSES[0]
    rgb = warp_tags(camera, [(0, SIZE, T)])
    rgba = np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)])
    for image in (rgb, rgb[..., 0], rgba, rgb.astype(np.float32) / 255.0):
        assert [d.tag_id for d in det.detect(image).detections] == [0]


def test_noise_is_estimated_and_reported(camera):
    from league_ms.perception.detector import estimate_noise

    rng = np.random.default_rng(0)
    flat = np.full((480, 640), 120.0)
    for sigma in (2.0, 4.0, 9.0):
        noisy = np.clip(flat + rng.normal(0.0, sigma, flat.shape) + 0.5, 0, 255).astype(np.uint8)
        assert estimate_noise(noisy) == pytest.approx(sigma, rel=0.15)
    image = warp_tags(camera, [(0, SIZE, POSES[0])])
    noisy = np.clip(image + rng.normal(0.0, 4.0, image.shape), 0, 255).astype(np.uint8)
    result = TagDetector(camera, {0: SIZE}).detect(noisy)
    assert [d.tag_id for d in result.detections] == [0]
    assert result.noise_sigma == pytest.approx(4.0 * 0.668, rel=0.2)  # RGB -> grey averages


def test_detector_config_validation():
    with pytest.raises(ValueError, match="tag36h11"):
        DetectorConfig(family="tag25h9")
    with pytest.raises(ValueError, match="quad_decimate"):
        DetectorConfig(quad_decimate=0.5)
    with pytest.raises(ValueError, match="min_white_black_diff"):
        DetectorConfig(min_white_black_diff=-1)
    with pytest.raises(ValueError, match="sharp_edge_px"):
        DetectorConfig(sharp_edge_px=-1.0)
    assert DetectorConfig(tag_source="opencv").tag_source is TagSource.OPENCV
