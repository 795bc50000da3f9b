"""Object fusion and drawer joints from exact synthetic detections (no images)."""

from __future__ import annotations

import numpy as np
import pytest

from league_ms.perception import (
    CameraModel,
    DrawerSpec,
    FrameDetections,
    FusionConfig,
    ObjectSpec,
    ObservationStatus,
    TagDetection,
    TagMount,
    estimate_frame,
)
from league_ms.perception.detector import solve_tag_pose
from league_ms.perception.geometry import (
    invert,
    look_at,
    make_transform,
    pose_distance,
    rot_x,
    rot_z,
    transform_points,
)
from league_ms.perception.tags import tag_corners

H = 0.025
TOP = TagMount(0, 0.04, make_transform(np.eye(3), [0, 0, H]))
SIDE_X = TagMount(1, 0.04, make_transform(rot_z(np.pi / 2) @ rot_x(np.pi / 2), [H, 0, 0]))
SIDE_Y = TagMount(2, 0.04, make_transform(rot_x(np.pi / 2), [0, -H, 0]))
CUBE = ObjectSpec("cube", (TOP, SIDE_X, SIDE_Y))
FREE = FusionConfig(max_position_std=1.0, max_rotation_std_deg=180.0, max_resting_yaw_std_deg=180.0)
"""Uncertainty gates off: these tests are about fusion (test_support covers the gates)."""


@pytest.fixture(scope="module")
def camera() -> CameraModel:
    return CameraModel.from_fov(640, 480, 45.0, look_at([0.35, -0.3, 0.4], [0, 0, 0]))


def detection(camera: CameraModel, tag: TagMount, T_base_obj: np.ndarray) -> TagDetection:
    """A detection with exact corners of `tag` on an object at `T_base_obj`."""
    T_cam_tag = camera.T_cam_base @ T_base_obj @ tag.T_obj_tag
    corners = camera.project_camera(transform_points(T_cam_tag, tag_corners(tag.size)))
    sols = solve_tag_pose(corners, tag.size, camera.K)
    return TagDetection(
        tag.tag_id,
        tag.size,
        corners,
        sols[0][0],
        sols[1][0] if len(sols) > 1 else None,
        sols[0][1],
        sols[1][1] / max(sols[0][1], 1e-9) if len(sols) > 1 else float("inf"),
        100.0,
        0,
        30.0,
    )


def frame(camera: CameraModel, dets: list[TagDetection]) -> FrameDetections:
    return FrameDetections(tuple(dets), (), (camera.width, camera.height), camera)


def test_multi_tag_fusion_recovers_the_pose(camera):
    T = make_transform(rot_z(0.7), [0.02, -0.03, H])
    dets = [detection(camera, t, T) for t in CUBE.tags]
    est = estimate_frame(frame(camera, dets), [CUBE])
    obs = est.objects["cube"]
    assert obs.tag_ids == (0, 1, 2) and obs.dropped_tags == ()
    dt, dr = pose_distance(obs.T_base_obj, T)
    assert dt < 1e-6 and dr < 1e-4
    p, q = obs.pq()
    np.testing.assert_allclose(p, T[:3, 3], atol=1e-6)
    assert q.shape == (4,)


def test_candidates_are_chosen_by_joint_reprojection_not_detector_order(camera):
    T = make_transform(rot_z(-0.4), [0.0, 0.0, H])
    dets = [detection(camera, t, T) for t in (TOP, SIDE_X)]
    top = dets[0]
    assert top.T_cam_tag_alt is not None
    assert pose_distance(top.T_cam_tag_alt, top.T_cam_tag)[1] > 5.0  # a real mirror pose
    # hand the fusion the mirrored IPPE solution as the "best" one
    swapped = TagDetection(
        top.tag_id, top.size, top.corners, top.T_cam_tag_alt, top.T_cam_tag, 0.01, 1.0, 100.0, 0, 30
    )
    for dets_in in ([swapped], [swapped, dets[1]]):
        fused = estimate_frame(frame(camera, dets_in), [CUBE], config=FREE).objects["cube"]
        dt, dr = pose_distance(fused.T_base_obj, T)
        assert dt < 1e-6 and dr < 1e-4


def test_inconsistent_tags_are_dropped_or_make_the_object_inconsistent(camera):
    T = make_transform(rot_z(0.2), [0.0, 0.05, H])
    bumped = T @ make_transform(np.eye(3), [0.03, 0.0, 0.0])  # one tag's corners 3 cm off
    good = [detection(camera, t, T) for t in (TOP, SIDE_X)]
    bad = detection(camera, SIDE_Y, bumped)
    three = estimate_frame(frame(camera, [*good, bad]), [CUBE]).objects["cube"]
    assert three.dropped_tags == (2,) and three.tag_ids == (0, 1)
    assert pose_distance(three.T_base_obj, T)[0] < 1e-6
    two = estimate_frame(frame(camera, [good[0], bad]), [CUBE])
    assert "cube" not in two.objects
    miss = two.missing["cube"]
    assert miss.status is ObservationStatus.INCONSISTENT and "disagree" in miss.message


def test_unseen_object_is_missing_with_its_tags_named(camera):
    other = ObjectSpec("other", (TagMount(7, 0.04, np.eye(4)), TagMount(8, 0.04, np.eye(4))))
    T = make_transform(np.eye(3), [0, 0, H])
    est = estimate_frame(frame(camera, [detection(camera, TOP, T)]), [CUBE, other], config=FREE)
    assert set(est.objects) == {"cube"}
    assert est.missing["other"].status is ObservationStatus.NOT_SEEN
    assert "tag 7 not detected" in est.missing["other"].message
    assert "tag 8" in est.missing["other"].message


def drawer_setup(camera, q: float, T_base_cab: np.ndarray):
    front0 = TagMount(5, 0.04, make_transform(rot_z(np.pi / 2) @ rot_x(np.pi / 2), [0.1, 0, 0.05]))
    cab = ObjectSpec("cabinet", (TagMount(4, 0.05, make_transform(np.eye(3), [0, 0, 0.1])),))
    spec = DrawerSpec("drawer", front0, [1.0, 0.0, 0.0], (0.0, 0.2), parent="cabinet")
    T_tag = make_transform(np.eye(3), [q, 0, 0]) @ front0.T_obj_tag
    tag_now = TagMount(5, 0.04, T_tag)
    dets = [detection(camera, cab.tags[0], T_base_cab), detection(camera, tag_now, T_base_cab)]
    return cab, spec, dets


@pytest.mark.parametrize("q", [0.0, 0.05, 0.17])
def test_drawer_joint_along_its_axis(camera, q):
    T_cab = make_transform(rot_z(-0.5), [-0.1, 0.05, 0.0])
    cab, spec, dets = drawer_setup(camera, q, T_cab)
    est = estimate_frame(frame(camera, dets), [cab], [spec], FREE)
    d = est.drawers["drawer"]
    assert abs(d.q - q) < 1e-6 and d.off_axis < 1e-6 and d.rotation_deg < 1e-3


def test_drawer_failures_are_reported(camera):
    T_cab = make_transform(rot_z(-0.5), [-0.1, 0.05, 0.0])
    cab, spec, dets = drawer_setup(camera, 0.35, T_cab)  # beyond the 0.2 m limit
    est = estimate_frame(frame(camera, dets), [cab], [spec], FREE)
    assert est.missing["drawer"].status is ObservationStatus.OUT_OF_RANGE
    est = estimate_frame(frame(camera, dets[1:]), [cab], [spec], FREE)  # cabinet tag unseen
    assert est.missing["drawer"].status is ObservationStatus.PARENT_MISSING
    assert "cabinet" in est.missing["drawer"].message
    # the front tag moved sideways: not a drawer motion
    shifted = TagMount(5, 0.04, make_transform(np.eye(3), [0.05, 0.04, 0]) @ spec.tag.T_obj_tag)
    dets2 = [dets[0], detection(camera, shifted, T_cab)]
    est = estimate_frame(frame(camera, dets2), [cab], [spec], FREE)
    assert est.missing["drawer"].status is ObservationStatus.OFF_AXIS
    assert "off the axis" in est.missing["drawer"].message


def test_spec_validation():
    with pytest.raises(ValueError, match="tag36h11"):
        TagMount(600, 0.04, np.eye(4))
    with pytest.raises(ValueError, match="size"):
        TagMount(1, 0.0, np.eye(4))
    with pytest.raises(ValueError, match="orthonormal"):
        TagMount(1, 0.04, np.diag([2.0, 1, 1, 1]))
    with pytest.raises(ValueError, match="twice"):
        ObjectSpec("x", (TOP, TOP))
    with pytest.raises(ValueError, match="no tags"):
        ObjectSpec("x", ())
    with pytest.raises(ValueError, match="limits"):
        DrawerSpec("d", TOP, [1, 0, 0], (0.2, 0.0))
    with pytest.raises(ValueError, match="axis"):
        DrawerSpec("d", TOP, [0, 0, 0], (0.0, 0.2))
    assert np.allclose(DrawerSpec("d", TOP, [2, 0, 0], (0.0, 0.2)).axis, [1, 0, 0])
    assert invert(TOP.T_obj_tag)[2, 3] == -H
