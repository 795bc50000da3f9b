"""Temporal filtering: outlier frames rejected, poses averaged, missing objects reported."""

from __future__ import annotations

import numpy as np
import pytest

from league_ms.perception import (
    CameraModel,
    DrawerObservation,
    FilterConfig,
    FrameDetections,
    FrameEstimate,
    Miss,
    MissingObjectError,
    ObjectObservation,
    ObservationStatus,
    TemporalFilter,
    robust_average,
)
from league_ms.perception.geometry import make_transform, pose_distance, rot_z

CAMERA = CameraModel.from_fov(64, 48, 45.0)
EMPTY = FrameDetections((), (), (64, 48), CAMERA)


def frame(objects: dict[str, np.ndarray], drawers=None, missing=None) -> FrameEstimate:
    obs = {n: ObjectObservation(n, T, (1,), 0.1) for n, T in objects.items()}
    drw = {n: DrawerObservation(n, q, 9, 0.0, 0.0) for n, q in (drawers or {}).items()}
    return FrameEstimate(obs, drw, missing or {}, EMPTY)


def noisy(T: np.ndarray, rng, t_sigma=0.001, r_sigma_deg=0.3) -> np.ndarray:
    R = rot_z(np.radians(rng.normal(0, r_sigma_deg)))
    return make_transform(R @ T[:3, :3], T[:3, 3] + rng.normal(0, t_sigma, 3))


def test_outlier_frame_is_rejected_and_poses_are_averaged():
    rng = np.random.default_rng(0)
    truth = make_transform(rot_z(0.4), [0.3, -0.1, 0.02])
    samples = [noisy(truth, rng) for _ in range(6)]
    outlier = make_transform(rot_z(0.4 + np.radians(40)), [0.36, -0.1, 0.02])  # a flip / bump
    filt = TemporalFilter(["cube"], config=FilterConfig(window=7, min_observations=4))
    for T in [*samples[:3], outlier, *samples[3:]]:
        filt.update(frame({"cube": T}))
    est = filt.estimate().objects["cube"]
    assert est.n_observations == 6 and est.n_outliers == 1 and est.n_frames == 7
    median_t = np.median([T[:3, 3] for T in samples], axis=0)
    np.testing.assert_allclose(est.T_base_obj[:3, 3], median_t, atol=1e-12)
    single_err = np.mean([pose_distance(T, truth)[0] for T in samples])
    assert pose_distance(est.T_base_obj, truth)[0] < single_err  # averaging helps
    assert est.translation_spread < 0.005 and est.rotation_spread_deg < 2.0


def test_one_bad_frame_inside_the_gates_cannot_move_the_estimate():
    """Four good frames and one 8 mm / 4 deg off (inside the 1 cm / 5 deg gates): a mean would
    move 1.6 mm / 0.8 deg towards it; the median stays within the good frames' spread."""
    rng = np.random.default_rng(2)
    truth = make_transform(rot_z(-0.7), [0.25, 0.05, 0.02])
    good = [noisy(truth, rng, t_sigma=0.0003, r_sigma_deg=0.1) for _ in range(4)]
    bad = make_transform(rot_z(-0.7 + np.radians(4.0)), truth[:3, 3] + [0.008, 0.0, 0.0])
    filt = TemporalFilter(["cube"], config=FilterConfig(window=5, min_observations=3))
    for T in [good[0], good[1], bad, good[2], good[3]]:
        filt.update(frame({"cube": T}))
    est = filt.estimate().objects["cube"]
    assert est.n_outliers == 0  # it is not rejected ...
    mean = np.mean([T[:3, 3] for T in [*good, bad]], axis=0)
    assert np.linalg.norm(mean - truth[:3, 3]) > 0.0015
    dt, dr = pose_distance(est.T_base_obj, truth)
    assert dt < 0.0006 and dr < 0.3  # ... and yet it does not pull the estimate


def test_estimate_reports_support_and_uncertainty():
    T = make_transform(np.eye(3), [0.1, 0.0, 0.02])
    filt = TemporalFilter(["cube"], config=FilterConfig(window=3, min_observations=2))
    for std, support in [(0.0004, "table"), (0.0006, "table"), (0.002, None)]:
        obs = ObjectObservation("cube", T, (1,), 0.1, (), support, std, 0.2)
        filt.update(FrameEstimate({"cube": obs}, {}, {}, EMPTY))
    est = filt.estimate().objects["cube"]
    assert est.support == "table" and est.position_std == pytest.approx(0.0006)
    assert est.rotation_std_deg == pytest.approx(0.2)


def test_window_keeps_only_recent_frames():
    a = make_transform(np.eye(3), [0.0, 0.0, 0.0])
    b = make_transform(np.eye(3), [0.2, 0.0, 0.0])  # the object was moved
    filt = TemporalFilter(["cube"], config=FilterConfig(window=3, min_observations=2))
    for T in [a, a, a, b, b, b]:
        filt.update(frame({"cube": T}))
    est = filt.estimate()
    np.testing.assert_allclose(est.pose("cube"), b)


def test_missing_and_too_few_observations_are_reported():
    T = make_transform(np.eye(3), [0.1, 0.0, 0.0])
    cfg = FilterConfig(window=4, min_observations=3)
    filt = TemporalFilter(["cube", "box"], ["drawer"], cfg)
    occluded = Miss("box", ObservationStatus.NOT_SEEN, "object 'box': tag 5 not detected")
    for i in range(4):
        filt.update(frame({"cube": T} if i < 2 else {}, {"drawer": 0.05}, {"box": occluded}))
    est = filt.estimate()
    assert set(est.objects) == set() and est.drawers["drawer"].q == pytest.approx(0.05)
    assert est.missing["cube"].status is ObservationStatus.TOO_FEW_OBSERVATIONS
    assert "2 consistent observation(s) in 4 frame(s)" in est.missing["cube"].message
    assert est.missing["box"].status is ObservationStatus.NOT_SEEN
    assert "tag 5 not detected" in est.missing["box"].message
    with pytest.raises(MissingObjectError) as err:
        est.require(["cube", "box", "drawer", "ghost"])
    assert set(err.value.reasons) == {"cube", "box", "ghost"}
    assert "not in the perception config" in err.value.reasons["ghost"]
    assert est.joint("drawer") == pytest.approx(0.05)
    with pytest.raises(MissingObjectError, match="box"):
        est.pose("box")


def test_drawer_outlier_rejected():
    filt = TemporalFilter([], ["drawer"], FilterConfig(window=5, min_observations=3))
    for q in [0.100, 0.101, 0.160, 0.099, 0.100]:
        filt.update(frame({}, {"drawer": q}))
    d = filt.estimate().drawers["drawer"]
    assert d.n_outliers == 1 and d.q == pytest.approx(0.1, abs=1e-3)


def test_robust_average_tolerates_a_minority_of_outliers():
    rng = np.random.default_rng(3)
    truth = make_transform(rot_z(-1.0), [0.0, 0.2, 0.1])
    poses = [noisy(truth, rng) for _ in range(5)]
    poses += [make_transform(rot_z(2.0), [0.5, 0.5, 0.5]), make_transform(np.eye(3), [-1, 0, 0])]
    rp = robust_average(poses, FilterConfig(window=7))
    assert sorted(rp.outliers) == [5, 6]
    assert pose_distance(rp.T, truth)[0] < 0.002


def test_filter_config_validation():
    with pytest.raises(ValueError, match="min_observations"):
        FilterConfig(window=3, min_observations=4)
    with pytest.raises(ValueError, match="max_translation"):
        FilterConfig(max_translation=0.0)
