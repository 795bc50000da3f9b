"""Rendered SAPIEN scenes -> detect -> object poses and drawer joints, and robustness.

Tolerances from the issue: objects within 5 mm and 2 degrees. One 640x480 camera ~0.5 m from
5 cm cubes with 4 cm tags; the robot base is deliberately not the world frame.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from league_ms.perception import (
    ImageSizeError,
    MissingObjectError,
    ObservationStatus,
    Perceiver,
)
from league_ms.perception.geometry import (
    invert,
    make_transform,
    pose_distance,
    rot_z,
    transform_points,
)
from league_ms.perception.tags import tag_corners
from tests.perception.scenes import (
    CABINET_HALF,
    CAM,
    CUBES,
    T_WORLD_BASE,
    T_WORLD_CAM,
    cube_pose,
    perception_config,
    place_cabinet,
)

POS_TOL, ROT_TOL = 0.005, 2.0
SPOTS = [(-0.08, -0.06), (0.0, 0.07), (0.07, -0.04)]


def base(T_world: np.ndarray) -> np.ndarray:
    return invert(T_WORLD_BASE) @ T_world


def place_cubes(scene, rng) -> dict[str, np.ndarray]:
    """Three cubes at jittered spots with random yaw; returns their true base-frame poses."""
    truth = {}
    for name, (x, y) in zip(CUBES, SPOTS, strict=True):
        T = cube_pose(
            x + rng.uniform(-0.015, 0.015),
            y + rng.uniform(-0.015, 0.015),
            rng.uniform(-np.pi, np.pi),
        )
        scene.set_pose(name, T)
        truth[name] = base(T)
    return truth


def assert_within(T_est: np.ndarray, T_true: np.ndarray, what: str) -> None:
    dt, dr = pose_distance(T_est, T_true)
    assert dt < POS_TOL and dr < ROT_TOL, f"{what}: {1000 * dt:.2f} mm, {dr:.2f} deg"


@pytest.fixture(scope="module")
def perceiver(tag_scene) -> Perceiver:
    return Perceiver(perception_config(tag_scene, window=2, min_observations=2))


def test_rendered_corners_match_projection_in_opencv_convention(scene, perceiver):
    """SAPIEN's K (+0.5 pixel centres) -> CameraModel (OpenCV) is converted exactly."""
    T = cube_pose(0.0, 0.0, 0.3)
    scene.set_pose("cube_a", T)
    dets = perceiver.detect(scene.render(CAM))
    top = CUBES["cube_a"][0]
    corners = perceiver.config.camera.project_base(
        transform_points(base(T) @ top.T_obj_tag, tag_corners(top.size))
    )
    err = dets.by_id[top.tag_id].corners - corners
    assert np.abs(err).max() < 0.3 and np.abs(err.mean(0)).max() < 0.1, err


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cube_poses_within_tolerance(scene, perceiver, seed):
    truth = place_cubes(scene, np.random.default_rng(seed))
    est = perceiver.perceive([scene.render(CAM)] * 2)
    est.require(list(CUBES))
    for name, T in truth.items():
        assert_within(est.pose(name), T, name)
        assert est.objects[name].n_observations == 2
    assert est.unknown_tag_ids == frozenset()


def test_stacked_cubes(scene, perceiver):
    """StackThree's goal state: three cubes on top of each other."""
    truth = {}
    for level, name in enumerate(CUBES):
        T = cube_pose(0.01, 0.0, 0.4 * level - 0.3, level)
        scene.set_pose(name, T)
        truth[name] = base(T)
    frame = perceiver.observe(scene.render(CAM))
    for name, T in truth.items():
        assert name in frame.objects, frame.missing.get(name)
        assert_within(frame.objects[name].T_base_obj, T, name)


@pytest.mark.parametrize(("yaw", "q"), [(-0.3, 0.0), (-0.5, 0.08), (-0.1, 0.15)])
def test_drawer_joint_from_front_tag(scene, perceiver, yaw, q):
    T_cab = make_transform(rot_z(yaw), [-0.05, 0.05, CABINET_HALF[2]])
    place_cabinet(scene, T_cab, q)
    frame = perceiver.observe(scene.render(CAM))
    assert_within(frame.objects["cabinet"].T_base_obj, base(T_cab), "cabinet")
    assert "drawer" in frame.drawers, frame.missing.get("drawer")
    assert abs(frame.drawers["drawer"].q - q) < 0.003


def occlude(scene, target_world: np.ndarray, fraction: float = 0.35) -> None:
    """Put the occluder plate on the camera ray to `target_world`, facing the camera."""
    eye = T_WORLD_CAM[:3, 3]
    p = eye + fraction * (target_world - eye)
    scene.set_pose("occluder", make_transform(T_WORLD_CAM[:3, :3], p))


def test_occluded_object_is_reported_missing(scene, perceiver):
    truth = place_cubes(scene, np.random.default_rng(0))
    occlude(scene, scene.pose("cube_a")[:3, 3])
    frame = perceiver.observe(scene.render(CAM))
    assert "cube_a" not in frame.objects
    miss = frame.missing["cube_a"]
    assert miss.status is ObservationStatus.NOT_SEEN
    assert all(f"tag {m.tag_id}" in miss.message for m in CUBES["cube_a"])
    for name in ("cube_b", "cube_c"):  # the others are unaffected
        assert_within(frame.objects[name].T_base_obj, truth[name], name)
    est = perceiver.perceive([scene.render(CAM)] * 2)
    with pytest.raises(MissingObjectError, match="cube_a") as err:
        est.require(list(CUBES))
    assert set(err.value.reasons) == {"cube_a"}


def test_partially_occluded_cube_is_right_or_missing(scene, perceiver):
    truth = place_cubes(scene, np.random.default_rng(4))
    for fraction in (0.7, 0.8, 0.9):  # plate closer to the cube covers less of it
        occlude(scene, scene.pose("cube_b")[:3, 3] + [0.0, 0.0, 0.025], fraction)
        frame = perceiver.observe(scene.render(CAM))
        if "cube_b" in frame.objects:
            assert_within(frame.objects["cube_b"].T_base_obj, truth["cube_b"], "cube_b")
        else:
            assert frame.missing["cube_b"].message


@pytest.mark.parametrize("length", [3, 9, 21])
def test_motion_blur_is_within_tolerance_or_reported(scene, perceiver, length):
    truth = place_cubes(scene, np.random.default_rng(1))
    sharp = scene.render(CAM)
    kernels = {
        "horizontal": np.ones((1, length)) / length,
        "vertical": np.ones((length, 1)) / length,
        "diagonal": np.eye(length) / length,
    }
    seen = 0
    for direction, kernel in kernels.items():
        frame = perceiver.observe(cv2.filter2D(sharp, -1, kernel))
        for name, T in truth.items():
            if name in frame.objects:
                assert_within(frame.objects[name].T_base_obj, T, f"{name} {direction}")
                seen += 1
            else:
                assert frame.missing[name].message
    if length >= 21:
        assert seen == 0  # far beyond a tag cell: nothing is trusted


def test_blurred_corners_are_less_certain(scene, perceiver):
    """5 px of motion blur on 5 px cells: what is still estimated is accurate, with a larger
    reported uncertainty than the sharp frame's (blurred corners count as noisier)."""
    truth = place_cubes(scene, np.random.default_rng(1))
    sharp_image = scene.render(CAM)
    sharp = perceiver.observe(sharp_image)
    blurred = perceiver.observe(cv2.blur(sharp_image, (5, 1)))
    assert set(sharp.objects) == set(CUBES)
    assert blurred.objects, {n: m.message for n, m in blurred.missing.items()}
    for name, obs in blurred.objects.items():
        assert_within(obs.T_base_obj, truth[name], name)
        assert obs.support == "table"
        assert obs.rotation_std_deg > sharp.objects[name].rotation_std_deg
    sharp_blur = [d.blur_px for d in sharp.detections.detections]
    blur = [d.blur_px for d in blurred.detections.detections]
    assert np.median(blur) > np.median(sharp_blur) + 1.5, (sharp_blur, blur)


def test_unconfigured_tag_is_ignored_and_reported(scene, perceiver):
    truth = place_cubes(scene, np.random.default_rng(2))
    scene.set_pose("unknown_tag", make_transform(rot_z(0.5), [0.09, 0.05, 0.0005]))
    images = [scene.render(CAM)] * 2
    frame = perceiver.observe(images[0])
    assert frame.unknown_tag_ids == frozenset({99})
    assert 99 not in frame.detections.by_id
    est = perceiver.perceive(images)
    assert est.unknown_tag_ids == frozenset({99})
    for name, T in truth.items():
        assert_within(est.pose(name), T, name)


def test_image_of_the_wrong_size_is_refused(perceiver):
    for shape in [(720, 1280, 3), (640, 480, 3), (480, 640, 5)]:
        with pytest.raises(ImageSizeError, match="camera 'cam'"):
            perceiver.observe(np.zeros(shape, np.uint8))


def test_perceive_from_a_callable_source(scene, perceiver):
    from league_ms.perception import CallableSource

    truth = place_cubes(scene, np.random.default_rng(5))
    source = CallableSource(lambda: scene.render(CAM), "sapien")
    est = perceiver.perceive_source(source)
    assert est.n_frames == perceiver.config.filter.window
    for name, T in truth.items():
        assert_within(est.pose(name), T, name)
