"""Extrinsic calibration from rendered tags at known poses; hand-eye on synthetic motions."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from league_ms.perception import (
    CalibrationError,
    HandEyeMethod,
    TagMount,
    calibrate_extrinsic_from_images,
    hand_eye_cross_check,
    hand_eye_eye_in_hand,
    hand_eye_eye_to_hand,
)
from league_ms.perception.geometry import (
    invert,
    make_transform,
    pose_distance,
    rot_x,
    rot_z,
)
from tests.perception.scenes import BOARD, CALIB_TAG, CAM, T_WORLD_BASE

POS_TOL, ROT_TOL = 0.005, 1.0


@pytest.fixture
def uncalibrated(scene):
    """The rendered camera's intrinsics with an unknown (identity) extrinsic."""
    return scene.camera_model(CAM, T_WORLD_BASE).with_extrinsic(np.eye(4))


def true_T_base_cam(scene) -> np.ndarray:
    return scene.camera_model(CAM, T_WORLD_BASE).T_base_cam


def test_extrinsic_from_a_tag_board(scene, uncalibrated):
    T_world_board = make_transform(rot_z(0.4), [0.02, -0.01, 0.0005])
    scene.set_pose("board", T_world_board)
    known = BOARD.placed(invert(T_WORLD_BASE) @ T_world_board)
    cal = calibrate_extrinsic_from_images([scene.render(CAM)], uncalibrated, known)
    dt, dr = pose_distance(cal.T_base_cam, true_T_base_cam(scene))
    assert dt < POS_TOL and dr < ROT_TOL, (dt, dr)
    assert set(cal.per_tag_rms_px) == {t.tag_id for t in BOARD.tags}
    assert cal.n_points == 4 * len(BOARD.tags) and cal.unseen_tags == ()
    assert 0 < cal.rms_px < 0.5 and cal.max_px >= cal.rms_px
    p, q = cal.as_config_pose()["p"], cal.as_config_pose()["q"]
    assert len(p) == 3 and len(q) == 4
    placed = cal.apply(uncalibrated)
    np.testing.assert_allclose(placed.T_base_cam, cal.T_base_cam)


def test_extrinsic_from_one_tag_at_a_known_table_pose(scene, uncalibrated):
    T_world_tag = make_transform(rot_z(-0.7), [0.0, 0.02, 0.0005])
    scene.set_pose("calib_tag", T_world_tag)
    known = [TagMount(CALIB_TAG.tag_id, CALIB_TAG.size, invert(T_WORLD_BASE) @ T_world_tag)]
    images = [scene.render(CAM)]
    cal = calibrate_extrinsic_from_images(images * 2, uncalibrated, known)
    dt, dr = pose_distance(cal.T_base_cam, true_T_base_cam(scene))
    assert dt < POS_TOL and dr < ROT_TOL, (dt, dr)
    assert cal.n_frames == 2 and cal.rms_px < 0.5


def test_inconsistent_known_poses_and_unseen_tags_fail_loudly(scene, uncalibrated):
    T_world_board = make_transform(rot_z(0.4), [0.02, -0.01, 0.0005])
    scene.set_pose("board", T_world_board)
    image = scene.render(CAM)
    known = list(BOARD.placed(invert(T_WORLD_BASE) @ T_world_board))
    moved = known[4]
    known[4] = TagMount(
        moved.tag_id, moved.size, moved.T_obj_tag @ make_transform(np.eye(3), [0.02, 0, 0])
    )
    with pytest.raises(CalibrationError, match=rf"RMS .* worst tags .*\({moved.tag_id},"):
        calibrate_extrinsic_from_images([image], uncalibrated, known)
    scene.hide("board")
    with pytest.raises(CalibrationError, match="none of the known tags"):
        calibrate_extrinsic_from_images([scene.render(CAM)], uncalibrated, known)


def random_rotation(rng, max_deg: float) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return cv2.Rodrigues(axis * np.radians(rng.uniform(0, max_deg)))[0]


def robot_poses(rng, n: int) -> list[np.ndarray]:
    return [
        make_transform(
            random_rotation(rng, 35) @ rot_x(np.pi),
            [rng.uniform(0.3, 0.6), rng.uniform(-0.2, 0.2), rng.uniform(0.2, 0.5)],
        )
        for _ in range(n)
    ]


@pytest.mark.parametrize("method", list(HandEyeMethod))
def test_eye_to_hand_recovers_the_camera(method):
    rng = np.random.default_rng(0)
    T_base_cam = make_transform(rot_z(2.5) @ rot_x(-2.2), [1.0, 0.1, 0.6])
    T_gripper_tag = make_transform(random_rotation(rng, 30), [0.0, 0.02, 0.05])
    G = robot_poses(rng, 15)
    noise = [make_transform(random_rotation(rng, 0.15), rng.normal(0, 0.0005, 3)) for _ in G]
    C = [invert(T_base_cam) @ g @ T_gripper_tag @ e for g, e in zip(G, noise, strict=True)]
    result = hand_eye_eye_to_hand(G, C, method)
    dt, dr = pose_distance(result.X, T_base_cam)
    assert dt < 0.003 and dr < 0.3, (dt, dr)
    assert pose_distance(result.T_fixed, T_gripper_tag)[0] < 0.003
    assert 0 < result.translation_residual < 0.005 and result.n_samples == 15


def test_eye_in_hand_is_exact_without_noise_and_methods_agree():
    rng = np.random.default_rng(1)
    T_gripper_cam = make_transform(random_rotation(rng, 20), [0.05, 0.0, 0.04])
    T_base_target = make_transform(random_rotation(rng, 10), [0.5, 0.0, 0.0])
    G = robot_poses(rng, 8)
    C = [invert(T_gripper_cam) @ invert(g) @ T_base_target for g in G]
    check = hand_eye_cross_check(G, C, eye_in_hand=True)
    for r in (check.park, check.quaternion):
        dt, dr = pose_distance(r.X, T_gripper_cam)
        assert dt < 1e-9 and dr < 1e-5
        assert pose_distance(r.T_fixed, T_base_target)[0] < 1e-9
    assert check.translation_disagreement < 1e-9
    assert hand_eye_eye_in_hand(G, C).method is HandEyeMethod.PARK


def test_degenerate_hand_eye_samples_are_refused():
    G = [make_transform(rot_z(a), [0.4, 0.0, 0.3]) for a in (0.0, 0.3, 0.6, 0.9)]
    C = [make_transform(rot_z(-a), [0.0, 0.0, 1.0]) for a in (0.0, 0.3, 0.6, 0.9)]
    with pytest.raises(CalibrationError, match="fewer than two distinct axes"):
        hand_eye_eye_to_hand(G, C)
    with pytest.raises(CalibrationError, match="3 robot poses but 2"):
        hand_eye_eye_to_hand(G[:3], C[:2])
    with pytest.raises(CalibrationError, match="at least 3"):
        hand_eye_eye_to_hand(G[:2], C[:2])
