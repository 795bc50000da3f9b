"""CameraModel validation, projection and undistortion."""

from __future__ import annotations

import numpy as np
import pytest

from league_ms.perception import CameraModel, CameraModelError, ImageSizeError
from league_ms.perception.geometry import look_at, make_transform

K = np.array([[500.0, 0.0, 320.0], [0.0, 505.0, 240.0], [0.0, 0.0, 1.0]])
DIST = np.array([-0.3, 0.1, 0.001, -0.002, 0.02])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"K": np.eye(4)}, "3x3"),
        ({"K": np.diag([-1.0, 1.0, 1.0])}, "focal"),
        ({"K": np.array([[500, 0, 320], [1, 500, 240], [0, 0, 1.0]])}, r"\[0, 0, 1\]"),
        ({"K": np.array([[500, 0, 900], [0, 500, 240], [0, 0, 1.0]])}, "principal point"),
        ({"dist": np.zeros(3)}, "3 distortion"),
        ({"dist": np.array([np.nan, 0, 0, 0])}, "non-finite"),
        ({"T_base_cam": np.eye(3)}, "4x4"),
        ({"T_base_cam": np.diag([1.0, 1.0, -1.0, 1.0])}, "determinant"),
        ({"T_base_cam": np.diag([1.2, 1.0, 1.0, 1.0])}, "orthonormal"),
        ({"width": 0}, "not positive"),
        ({"width": 640.5}, "integers"),
    ],
)
def test_invalid_models_are_refused(kwargs, match):
    args = {"width": 640, "height": 480, "K": K, "dist": DIST, "T_base_cam": np.eye(4)}
    args |= kwargs
    with pytest.raises(CameraModelError, match=match):
        CameraModel(**args)


def test_arrays_are_read_only_copies():
    k = K.copy()
    cam = CameraModel(640, 480, k, DIST)
    k[0, 0] = 1.0
    assert cam.K[0, 0] == 500.0
    with pytest.raises(ValueError):
        cam.K[0, 0] = 2.0


def test_undistort_points_inverts_projection():
    cam = CameraModel(640, 480, K, DIST)
    rng = np.random.default_rng(0)
    P = rng.uniform([-0.3, -0.2, 0.5], [0.3, 0.2, 1.0], (100, 3))
    distorted = cam.project_camera(P)
    ideal = cam.project_camera(P, distort=False)
    assert np.abs(distorted - ideal).max() > 5.0  # the lens matters at the edges
    np.testing.assert_allclose(cam.undistort_points(distorted), ideal, atol=1e-6)


def test_project_base_uses_the_extrinsic():
    T = look_at([1.0, 0.0, 0.5], [0.0, 0.0, 0.0])
    cam = CameraModel.from_fov(640, 480, 60.0, T)
    centre = cam.project_base([[0.0, 0.0, 0.0]])[0]
    np.testing.assert_allclose(centre, [319.5, 239.5], atol=1e-9)  # looked-at point -> centre
    above = cam.project_base([[0.0, 0.0, 0.1]])[0]
    assert above[1] < centre[1]  # higher in the world = up in the image
    np.testing.assert_allclose(cam.T_cam_base @ cam.T_base_cam, np.eye(4), atol=1e-12)
    moved = cam.with_extrinsic(make_transform(np.eye(3), [0, 0, 0]))
    assert moved.K is cam.K or np.array_equal(moved.K, cam.K)


def test_check_image_sizes():
    cam = CameraModel(640, 480, K)
    cam.check_image(np.zeros((480, 640, 3), np.uint8))
    cam.check_image(np.zeros((480, 640), np.uint8))
    with pytest.raises(ImageSizeError, match="1280x720"):
        cam.check_image(np.zeros((720, 1280, 3), np.uint8))
    with pytest.raises(ImageSizeError, match="channels"):
        cam.check_image(np.zeros((480, 640, 2), np.uint8))
    with pytest.raises(ImageSizeError, match="HxW"):
        cam.check_image([1, 2, 3])


def test_undistort_image_is_identity_without_distortion():
    img = np.random.default_rng(1).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    assert CameraModel(640, 480, K).undistort_image(img) is img
    out = CameraModel(640, 480, K, DIST).undistort_image(img)
    assert out.shape == img.shape and not np.array_equal(out, img)
