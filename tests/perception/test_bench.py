"""`league-ms bench perception`: the ground truth it judges by (visibility ray casts, tag sizes in
the image), its degradations, its summary arithmetic, and one tiny rendered run end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest

from league_ms.bench.perception import BenchPerceptionConfig, main, summarise
from league_ms.bench.perception_scenes import (
    CUBE_HALF,
    Box,
    View,
    camera_K,
    conditions,
    degrade,
    motion_kernel,
    ray_hits,
    sample_scene,
    tag_views,
)
from league_ms.perception.config import load_perception_config
from league_ms.perception.geometry import look_at, make_transform, rot_z


def test_ray_casts_find_what_is_in_the_way():
    box = Box(make_transform(rot_z(0.4), [0.5, 0.0, 0.0]), np.array([0.05, 0.05, 0.05]))
    points = np.array([[1.0, 0.0, 0.0], [1.0, 0.3, 0.0], [0.3, 0.0, 0.0], [0.5, 0.0, 0.0]])
    hit = ray_hits(np.zeros(3), points, [box])
    # behind the box, beside it, short of it, and a point inside it (counts as hidden)
    assert hit.tolist() == [True, False, False, True]
    # an axis-parallel ray outside the slab of a zero direction component never hits
    flat = Box(np.eye(4), np.array([0.1, 0.1, 0.1]))
    assert not ray_hits(np.array([0.0, 0.5, -1.0]), np.array([[0.0, 0.5, 1.0]]), [flat]).any()


def test_motion_blur_and_noise_conditions():
    k = motion_kernel(5, 0.3)
    assert k.sum() == pytest.approx(1.0) and k.shape[0] >= 7
    conds = conditions(3.0)
    assert [c.blur_px for c in conds] == [0, 0, 0, 3, 5]
    image = np.zeros((40, 40, 3), np.uint8)
    image[:, 20:] = 200
    rng = np.random.default_rng(0)
    blurred = degrade(image, conds[-1], rng)
    row = blurred[20, :, 0].astype(float)
    assert 0 < row[19] < 200 and 0 < row[20] < 200  # the step is spread over pixels
    assert degrade(image, conds[0], rng) is image


def test_tag_views_size_facing_and_occlusion():
    spec = load_perception_config("configs/real/stack_three_at_target.yaml").object("cube1")
    view = View(1280, 720, 58.0, 60.0, 0.55)
    K = camera_K(view)
    T_obj = make_transform(rot_z(0.2), [0.0, 0.0, CUBE_HALF])
    T_cam = look_at([0.3, 0.0, 0.5], [0.0, 0.0, 0.02])
    cube = Box(T_obj, np.full(3, CUBE_HALF))
    views = {v.tag_id: v for v in tag_views(T_cam, K, (1280, 720), T_obj, spec, [cube])}
    assert views[0].visible and views[0].side_px > 25  # the 3 cm top tag, seen from above
    assert not views[3].visible and views[3].side_px == 0.0  # the -x face looks away
    plate = Box(make_transform(np.eye(3), [0.15, 0.0, 0.26]), np.array([0.05, 0.05, 0.004]))
    hidden = {v.tag_id: v for v in tag_views(T_cam, K, (1280, 720), T_obj, spec, [cube, plate])}
    assert not hidden[0].visible and hidden[0].side_px == views[0].side_px


def test_sampled_stacks_overhang_within_bounds():
    rng = np.random.default_rng(3)
    view = View(1280, 720, 58.0, 25.0, 0.85)
    for _ in range(20):
        s = sample_scene(rng, view, "occluded")
        low, up = (np.asarray(s["objects"][k]) for k in ("lower", "upper"))
        assert up[2, 3] == pytest.approx(3 * CUBE_HALF) and low[2, 3] == pytest.approx(CUBE_HALF)
        assert np.linalg.norm(up[:2, 3] - low[:2, 3]) <= 0.012 + 1e-12
        assert "plate" in s and len(s["colours"]) == 2
    with pytest.raises(ValueError, match="kind"):
        sample_scene(rng, view, "tower")


def _rec(found: bool, eligible: bool = True, pos: float = 0.5, rot: float = 0.2, **kw) -> dict:
    base = {
        "condition": "clean",
        "object": "cube1",
        "present": True,
        "eligible": eligible,
        "found": found,
        "tags": [1],
        "pos_mm": pos,
        "rot_deg": rot,
    }
    return base | kw


def test_summary_counts_found_bound_and_wrong():
    records = [
        {"condition": "clean", "camera": "1280x720", "ms": 12.0, "cpu_ms": 10.0},
        _rec(True),
        _rec(False),
        _rec(True, eligible=False, pos=6.0),  # over the bound, not wrong
        _rec(True, pos=20.0, rot=1.0, tags=[1, 2]),  # wrong
        _rec(True, present=False, pos=float("inf"), rot=float("inf")),  # a ghost: wrong
    ]
    (row,) = summarise(records, "condition")
    assert row["found_eligible"] == "2/3" and row["found_pct"] == pytest.approx(200 / 3)
    assert row["over_bound"] == 2 and row["wrong"] == 2
    assert row["single_tag"] == 2 and row["pos_max"] == 20.0
    assert row["ms_1280x720"] == 12.0 and row["cpu_1280x720"] == 10.0


def test_summary_reports_the_cpu_p90_per_camera():
    frames = [
        {"condition": "blur", "camera": "1280x720", "ms": 1.0, "cpu_ms": float(ms)}
        for ms in range(1, 11)
    ]
    (row,) = summarise([*frames, _rec(True, condition="blur")], "condition")
    assert row["cpu_1280x720"] == 5.5 and row["cpu_p90_1280x720"] == pytest.approx(9.1)
    assert row["cpu_p90_1920x1080"] is None


def test_a_tiny_rendered_bench_end_to_end(tmp_path):
    cfg = BenchPerceptionConfig(
        cameras=((640, 360, 58.0),),
        elevations_deg=(45.0,),
        view_distances=(0.35,),
        kinds=("single",),
        scenes=1,
        cache=str(tmp_path / "cache"),
        records=str(tmp_path / "records.jsonl"),
        out=str(tmp_path / "bench.md"),
    )
    tables = main(cfg)
    rows = {r["group"]: r for r in tables["conditions"]}
    assert list(rows) == [c.name for c in conditions(cfg.noise_sigma)]
    assert rows["clean"]["found_eligible"] == "1/1" and rows["clean"]["wrong"] == 0
    assert rows["clean"]["pos_max"] < 5.0 and rows["clean"]["rot_max"] < 2.0
    lines = [json.loads(x) for x in (tmp_path / "records.jsonl").read_text().splitlines()]
    cube = next(r for r in lines if r.get("role") == "single" and r["condition"] == "clean")
    assert cube["support"] == "table" and cube["eligible"]
    assert "| condition |" in (tmp_path / "bench.md").read_text()
    # a second run finds every frame in the cache
    assert main(cfg)["conditions"][0]["found_eligible"] == "1/1"
