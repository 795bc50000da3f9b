"""The resting prior: single small tags give accurate (x, y, yaw) on the table or on a cube, flips
and disagreeing tags are resolved by the support, and objects that do not rest stay 6-DoF and
are refused when one ambiguous or uncertain tag is all there is (synthetic corners, no images)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from league_ms.perception import (
    CameraModel,
    FrameDetections,
    FusionConfig,
    ObjectSpec,
    ObservationStatus,
    RestingSpec,
    SupportConfig,
    TagDetection,
    TagMount,
    estimate_frame,
    load_perception_config,
)
from league_ms.perception.detector import solve_tag_pose
from league_ms.perception.geometry import (
    look_at,
    make_transform,
    pose_distance,
    rot_x,
    rot_z,
    transform_points,
)
from league_ms.perception.support import TABLE, fit_resting, pose_uncertainty, tilt_deg
from league_ms.perception.tags import tag_corners

H = 0.02  # the real configs' 4 cm cubes: a 3 cm top tag, 2.4 cm side tags 4 mm below centre
CUBE_REST = RestingSpec(-H, H, (H, H))


def cube(name: str, first_id: int, resting: RestingSpec | None = CUBE_REST) -> ObjectSpec:
    h = H + 2e-4
    side = [make_transform(rot_z(a) @ rot_x(np.pi / 2), [0, 0, 0]) for a in (0.0, np.pi / 2)]
    side[0][:3, 3] = [0, -h, -0.004]
    side[1][:3, 3] = [h, 0, -0.004]
    return ObjectSpec(
        name,
        (
            TagMount(first_id, 0.030, make_transform(np.eye(3), [0, 0, h])),
            TagMount(first_id + 1, 0.024, side[0]),
            TagMount(first_id + 2, 0.024, side[1]),
        ),
        resting,
    )


LOWER, UPPER = cube("lower", 0), cube("upper", 5)


@pytest.fixture(scope="module")
def camera() -> CameraModel:
    """The hard bench's wide 1280x720 camera, 0.55 m from the workspace, 25 deg up."""
    el = np.radians(25.0)
    eye = [0.55 * np.cos(el) * np.cos(0.4), 0.55 * np.cos(el) * np.sin(0.4), 0.55 * np.sin(el)]
    return CameraModel.from_fov(1280, 720, 58.0, look_at(eye, [0.0, 0.0, 0.03]))


def detection(
    camera: CameraModel, tag: TagMount, T_base_obj: np.ndarray, noise_px: float = 0.0, seed=0
) -> TagDetection:
    """A detection of `tag` with corners `noise_px` (Gaussian, per coordinate) off the truth."""
    T_cam_tag = camera.T_cam_base @ T_base_obj @ tag.T_obj_tag
    corners = camera.project_camera(transform_points(T_cam_tag, tag_corners(tag.size)))
    corners = corners + np.random.default_rng(seed).normal(0.0, noise_px, corners.shape)
    sols = solve_tag_pose(corners, tag.size, camera.K)
    ratio = sols[1][1] / max(sols[0][1], 1e-9) if len(sols) > 1 else float("inf")
    side = float(np.linalg.norm(corners - np.roll(corners, 1, axis=0), axis=1).min())
    return TagDetection(
        tag.tag_id,
        tag.size,
        corners,
        sols[0][0],
        sols[1][0] if len(sols) > 1 else None,
        sols[0][1],
        ratio,
        80.0,
        0,
        side,
        ambiguous=ratio < 3.0,
    )


def frame(camera: CameraModel, dets) -> FrameDetections:
    return FrameDetections(tuple(dets), (), (camera.width, camera.height), camera)


def err(T_est, T_true) -> tuple[float, float]:
    dt, dr = pose_distance(T_est, T_true)
    return 1000 * dt, dr


def test_one_small_side_tag_on_the_table_gives_an_accurate_pose(camera):
    T = make_transform(rot_z(0.9), [0.03, -0.05, H])
    worst6, worst3 = 0.0, 0.0
    for seed in range(8):
        d = detection(camera, LOWER.tags[1], T, noise_px=0.15, seed=seed)
        assert 14 < d.side_px < 22  # a 2.4 cm tag at 0.85 m, turned away from the camera
        free = estimate_frame(
            frame(camera, [replace(d, ambiguous=False)]), [cube("lower", 0, None)], config=LOOSE
        )
        rest = estimate_frame(frame(camera, [d]), [LOWER]).objects["lower"]
        assert rest.support == "table" and rest.tag_ids == (1,)
        assert rest.T_base_obj[2, 3] == pytest.approx(H)
        assert tilt_deg(rest.T_base_obj[:3, :3]) < 1e-9
        worst3 = max(worst3, *err(rest.T_base_obj, T))
        worst6 = max(worst6, err(free.objects["lower"].T_base_obj, T)[0])
        assert rest.position_std < 0.001 and rest.rotation_std_deg < 0.6
    assert worst3 < 1.5  # mm and deg: the support fixes depth and tilt
    assert worst6 > 3.0  # the same corners in 6 DoF: millimetres off along the ray


LOOSE = FusionConfig(
    max_position_std=1.0, max_rotation_std_deg=180.0, max_resting_yaw_std_deg=180.0
)
"""No uncertainty gate (to show what a free single-tag estimate does)."""


def test_a_cube_on_a_cube_rests_on_its_top_with_overhang(camera):
    T_low = make_transform(rot_z(0.2), [-0.02, 0.04, H])
    T_up = make_transform(rot_z(-0.5), [-0.02 + 0.009, 0.04 - 0.006, 3 * H])  # 11 mm overhang
    dets = [detection(camera, LOWER.tags[0], T_low), detection(camera, LOWER.tags[2], T_low)]
    dets.append(detection(camera, UPPER.tags[2], T_up, noise_px=0.15, seed=3))
    est = estimate_frame(frame(camera, dets), [UPPER, LOWER])  # order must not matter
    assert est.objects["lower"].support == "table"
    up = est.objects["upper"]
    assert up.support == "lower" and up.tag_ids == (7,)
    assert up.T_base_obj[2, 3] == pytest.approx(3 * H)
    dt, dr = err(up.T_base_obj, T_up)
    assert dt < 1.5 and dr < 1.0
    # without the lower cube in view the upper cube may rest on it unseen: the top of a hidden
    # cube standing on the table (its height, not its pose, is all that is assumed)
    alone = frame(camera, [dets[2]])
    hidden = estimate_frame(alone, [UPPER, LOWER]).objects["upper"]
    assert hidden.support == "lower (hidden) on table"
    assert hidden.T_base_obj[2, 3] == pytest.approx(3 * H)
    dt, dr = err(hidden.T_base_obj, T_up)
    assert dt < 1.5 and dr < 1.0
    # without hidden supports nothing carries the upper cube at its height: 6 DoF
    off = SupportConfig(hidden_supports=False)
    free = frame(camera, [replace(dets[2], ambiguous=False)])
    free = estimate_frame(free, [UPPER, LOWER], config=LOOSE, support=off)
    assert free.objects["upper"].support is None
    # a lower cube seen elsewhere on the table is not hidden under it either
    T_away = make_transform(rot_z(0.2), [0.1, -0.08, H])
    away = [replace(dets[2], ambiguous=False), detection(camera, LOWER.tags[0], T_away)]
    est = estimate_frame(frame(camera, away), [UPPER, LOWER], config=LOOSE)
    assert est.objects["lower"].support == "table" and est.objects["upper"].support is None


def test_a_flipped_single_tag_is_resolved_by_the_support(camera):
    T = make_transform(rot_z(-2.0), [0.06, 0.02, H])
    d = detection(camera, LOWER.tags[0], T)  # the top tag, seen 25 deg from grazing
    assert d.T_cam_tag_alt is not None
    assert pose_distance(d.T_cam_tag_alt, d.T_cam_tag)[1] > 5.0
    flipped = replace(d, T_cam_tag=d.T_cam_tag_alt, T_cam_tag_alt=d.T_cam_tag, ambiguous=True)
    est = estimate_frame(frame(camera, [flipped]), [LOWER])
    dt, dr = err(est.objects["lower"].T_base_obj, T)
    assert dt < 0.5 and dr < 0.5
    # the same ambiguous tag on an object that is not known to rest is refused, with the reason
    free = estimate_frame(frame(camera, [flipped]), [cube("lower", 0, None)])
    assert free.missing["lower"].status is ObservationStatus.AMBIGUOUS
    assert "tag 0" in free.missing["lower"].message


def test_a_held_cube_is_not_pulled_onto_the_table(camera):
    T = make_transform(rot_z(0.3) @ rot_x(0.05), [0.0, 0.0, H + 0.05])  # lifted 5 cm, tilted
    dets = [detection(camera, t, T) for t in LOWER.tags[:2]]
    est = estimate_frame(frame(camera, dets), [LOWER])
    obs = est.objects["lower"]
    assert obs.support is None
    assert err(obs.T_base_obj, T)[0] < 0.1
    # a cube 3 mm above the table is within the gap but its two tags are not explained by a
    # level pose on the table: the residual check keeps it 6-DoF
    T_tilt = make_transform(rot_x(np.radians(8.0)), [0.0, 0.0, H + 0.003])
    dets = [detection(camera, t, T_tilt) for t in LOWER.tags]
    assert estimate_frame(frame(camera, dets), [LOWER]).objects["lower"].support is None
    # just picked: level, 4 mm and 1 cm up, three tags that agree. Their corners fit a cube on
    # the table within a pixel, and one tag alone would fit it exactly (its xy shifts to make up
    # the height), but three tags put its height within a millimetre: not resting
    for lift in (0.004, 0.01):
        T_up = make_transform(rot_z(-0.6), [0.01, 0.0, H + lift])
        dets = [detection(camera, t, T_up, noise_px=0.1) for t in LOWER.tags]
        obs = estimate_frame(frame(camera, dets), [LOWER]).objects["lower"]
        assert obs.support is None and obs.tag_ids == (0, 1, 2)
        assert abs(obs.T_base_obj[2, 3] - (H + lift)) < 0.001


def test_two_disagreeing_tags_are_decided_by_the_support(camera):
    T = make_transform(rot_z(1.1), [0.02, 0.02, H])
    good = detection(camera, LOWER.tags[0], T)
    # the side tag came loose: 2 cm off and turned 20 deg about its edge, not a level cube's
    loose = T @ make_transform(rot_x(np.radians(20.0)), [0.0, 0.02, 0.0])
    bumped = detection(camera, LOWER.tags[2], loose)
    est = estimate_frame(frame(camera, [good, bumped]), [LOWER])
    obs = est.objects["lower"]
    assert obs.tag_ids == (0,) and obs.dropped_tags == (2,) and obs.support == "table"
    assert err(obs.T_base_obj, T)[0] < 0.5
    free = estimate_frame(frame(camera, [good, bumped]), [cube("lower", 0, None)])
    assert free.missing["lower"].status is ObservationStatus.INCONSISTENT


def test_an_uncertain_free_single_tag_is_refused(camera):
    T = make_transform(rot_z(0.9), [0.03, -0.05, H])
    d = detection(camera, LOWER.tags[1], T, noise_px=0.15)
    # this side tag alone predicts ~2.7 mm: a 2 mm gate refuses it, the resting fit accepts it
    tight = FusionConfig(max_position_std=0.002)
    est = estimate_frame(frame(camera, [d]), [cube("lower", 0, None)], config=tight)
    miss = est.missing["lower"]
    assert miss.status is ObservationStatus.UNCERTAIN and "pose uncertainty" in miss.message
    assert estimate_frame(frame(camera, [d]), [LOWER], config=tight).objects["lower"].support
    # the support prior off: the same as an object without a resting spec
    off = SupportConfig(enabled=False)
    est = estimate_frame(frame(camera, [d]), [LOWER], config=tight, support=off)
    assert est.missing["lower"].status in (ObservationStatus.UNCERTAIN, ObservationStatus.AMBIGUOUS)


def test_predicted_uncertainty_matches_the_scatter(camera):
    """sigma^2 (J^T J)^-1 of the 3-DoF fit and of 6-DoF PnP against 200 noisy corner sets."""
    T = make_transform(rot_z(0.4), [0.0, 0.03, H])
    tag = LOWER.tags[0]
    body = tag.corners_in_body()
    T_cam = camera.T_cam_base @ T
    exact = camera.project_camera(transform_points(T_cam, body))
    rng = np.random.default_rng(1)
    fits = []
    for _ in range(200):
        img = exact + rng.normal(0.0, 0.2, exact.shape)
        fit = fit_resting(body, img, camera.K, camera.T_cam_base, H, (0.0, 0.03, 0.4), 0.2)
        fits.append(fit)
    xy = np.array([f.T_base_obj[:2, 3] for f in fits])
    scatter = float(np.sqrt(np.sum(np.var(xy, axis=0))))
    predicted = float(np.median([f.position_std for f in fits]))
    assert 0.7 < scatter / predicted < 1.4
    pos, rot = pose_uncertainty(body, exact, T_cam, camera.K, 0.2)
    assert pos > 5 * predicted  # one tag in 6 DoF is far less certain than on its support
    assert np.isfinite(rot) and rot > 0


def test_support_and_resting_validation():
    with pytest.raises(ValueError, match="top"):
        RestingSpec(0.02, -0.02, (0.02, 0.02))
    with pytest.raises(ValueError, match="half_xy"):
        RestingSpec(-0.02, 0.02, (-0.01, 0.02))
    with pytest.raises(ValueError, match="max_height_gap"):
        SupportConfig(max_height_gap=0.0)
    with pytest.raises(ValueError, match="max_position_std"):
        FusionConfig(max_position_std=0.0)


def test_an_item_rests_on_an_open_drawers_tray_floor(camera):
    """StowObject's shipped config: a block on the tray floor of an open drawer (14 mm above
    the carcass bottom) rests there, not on the table, when the drawer's tag is seen."""
    cfg = load_perception_config("configs/real/stow_object.yaml")
    cabinet, item = cfg.object("cabinet0"), cfg.object("item1")
    drawer = next(d for d in cfg.drawers if d.name == "cabinet0_drawer")
    assert drawer.floor is not None and drawer.floor.height == pytest.approx(0.014)
    q = 0.1
    T_cab = make_transform(rot_z(np.pi + 0.1), [-0.02, 0.0, 0.0])  # drawer opens towards +x
    floor = np.array([*drawer.floor.centre_xy, drawer.floor.height]) + q * drawer.axis
    T_item = T_cab @ make_transform(rot_z(0.3), floor + np.array([0.0, 0.01, 0.015]))
    T_tag = T_cab @ make_transform(np.eye(3), q * drawer.axis) @ drawer.tag.T_obj_tag
    drawer_tag = TagMount(drawer.tag.tag_id, drawer.tag.size, T_tag)
    dets = [detection(camera, t, T_cab) for t in cabinet.tags]
    dets.append(detection(camera, drawer_tag, np.eye(4)))
    dets.append(detection(camera, item.tags[0], T_item, noise_px=0.15, seed=2))
    est = estimate_frame(frame(camera, dets), cfg.objects, cfg.drawers)
    assert est.drawers["cabinet0_drawer"].q == pytest.approx(q, abs=0.002)
    obs = est.objects["item1"]
    assert obs.support == "cabinet0_drawer" and obs.tag_ids == (40,)
    assert obs.T_base_obj[2, 3] == pytest.approx(T_item[2, 3], abs=1e-4)
    dt, dr = err(obs.T_base_obj, T_item)
    assert dt < 1.5 and dr < 1.0
    # the drawer's tag hidden: no floor is known, and the item is not pulled onto the table
    # 14 mm below it
    est = estimate_frame(frame(camera, dets[:2] + dets[3:]), cfg.objects, cfg.drawers)
    assert est.missing["cabinet0_drawer"].status is ObservationStatus.NOT_SEEN
    assert "item1" not in est.objects or est.objects["item1"].support != TABLE
