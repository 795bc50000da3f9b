"""Perception config: the example loads; every bad file names the file and the key."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from league_ms.perception import (
    ConfigError,
    TagSource,
    load_perception_config,
    parse_perception_config,
    task_config_path,
)
from league_ms.perception.geometry import rotation_angle_deg

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "configs" / "real" / "example_stack_three.yaml"

DRAWERS = {
    "drawer": {
        "parent": "cube_red",
        "tag": {"id": 20, "size": 0.04, "T_parent_tag": {"p": [0.1, 0.0, 0.0]}},
        "axis": [1.0, 0.0, 0.0],
        "limits": [0.0, 0.2],
    }
}


@pytest.fixture(scope="module")
def example() -> dict:
    return yaml.safe_load(EXAMPLE.read_text())


def test_example_config_loads(example):
    cfg = load_perception_config(EXAMPLE, required_objects=["cube_red", "cube_green", "target"])
    assert cfg.task == "StackThreeAtTarget" and cfg.source == str(EXAMPLE)
    assert cfg.object_names == ("cube_red", "cube_green", "cube_blue", "target")
    assert cfg.tag_sizes[10] == 0.05 and len(cfg.tag_sizes) == 7
    assert (cfg.camera.width, cfg.camera.height) == (1280, 720)
    assert cfg.detector.tag_source is TagSource.OFFICIAL and cfg.filter.window == 5
    # the camera looks at the table: its optical axis points down and back towards the base
    z = cfg.camera.T_base_cam[:3, 2]
    assert z[2] < -0.5 and z[0] < 0
    side = cfg.object("cube_red").tags[1].T_obj_tag
    np.testing.assert_allclose(side[:3, 2], [1, 0, 0], atol=1e-9)  # +x face tag faces +x
    rest = cfg.object("cube_red").resting
    assert (rest.bottom, rest.top, rest.half_xy) == (-0.02, 0.02, (0.02, 0.02))
    assert cfg.support.enabled and cfg.support.table_z == 0.0
    assert cfg.fusion.max_rotation_std_deg == 1.0 and cfg.detector.min_contrast_ratio == 0.3
    assert cfg.fusion.max_resting_yaw_std_deg == 1.2 and cfg.support.hidden_supports
    assert task_config_path("example_stack_three", ROOT) == EXAMPLE


def test_drawers_and_alternative_pose_forms(example):
    data = copy.deepcopy(example)
    data["drawers"] = DRAWERS
    R = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    data["objects"]["target"]["tags"][0]["T_obj_tag"] = [
        [*R[0], 0.0],
        [*R[1], 0.0],
        [*R[2], 0.001],
        [0, 0, 0, 1],
    ]
    data["objects"]["cube_blue"]["tags"][0]["T_obj_tag"] = {"p": [0, 0, 0.02], "q": [0, 0, 0, 1]}
    data["camera"]["K"] = [910.0, 0.0, 639.5, 0.0, 910.0, 359.5, 0.0, 0.0, 1.0]
    cfg = parse_perception_config(data, "mem.yaml")
    assert cfg.drawers[0].parent == "cube_red" and cfg.drawer_names == ("drawer",)
    np.testing.assert_allclose(cfg.object("target").tags[0].T_obj_tag[:3, :3], R)
    blue = cfg.object("cube_blue").tags[0].T_obj_tag
    assert rotation_angle_deg(blue[:3, :3], np.eye(3)) == pytest.approx(180.0)
    assert cfg.camera.K[0, 2] == 639.5


def _set(data: dict, path: list, value) -> None:
    for key in path[:-1]:
        data = data[key]
    data[path[-1]] = value


BAD = [
    # (path to edit, new value, expected key in the message, expected problem text)
    (["camera", "focal"], 1.0, "camera.focal", "unknown key"),
    (["detector", "quad_decimation"], 2.0, "detector.quad_decimation", "unknown key"),
    (
        ["objects", "cube_red", "tags", 0, "id"],
        600,
        "objects.cube_red.tags[0].id",
        "unknown tag id",
    ),
    (["objects", "cube_red", "tags", 1, "id"], 2, "objects.cube_", "tag id 2 is also used by"),
    (["camera", "K"], [[1.0, 0.0], [0.0, 1.0]], "camera.K", "shape"),
    (
        ["objects", "target", "tags", 0, "T_obj_tag"],
        [[1, 0, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
        "objects.target.tags[0].T_obj_tag",
        "orthonormal",
    ),
    (["objects", "target", "tags", 0, "T_obj_tag"], np.eye(3).tolist(), "T_obj_tag", "shape"),
    (
        ["camera", "T_base_cam"],
        {"p": [0, 0, 1], "q": [1, 0.5, 0, 0]},
        "camera.T_base_cam.q",
        "norm",
    ),
    (["camera", "T_base_cam", "q"], [1.0, 0.0, 0.0, 0.0], "camera.T_base_cam", "not both"),
    (["camera", "width"], 1280.5, "camera.width", "integer"),
    (["camera", "K"], [[910, 0, 5000], [0, 910, 359.5], [0, 0, 1]], "camera", "principal"),
    (["detector", "tag_source"], "printed", "detector.tag_source", "official"),
    (["detector", "refine_edges"], "yes", "detector.refine_edges", "true/false"),
    (["filter", "min_observations"], 9, "filter", "min_observations"),
    (
        ["objects", "cube_red", "tags", 0, "size"],
        -0.03,
        "objects.cube_red.tags[0].size",
        "positive",
    ),
    (["objects", "cube_red", "tags"], [], "objects.cube_red.tags", "non-empty"),
    (["drawers"], {"d": {**DRAWERS["drawer"], "parent": "ghost"}}, "drawers.d.parent", "ghost"),
    (["drawers"], {"d": {**DRAWERS["drawer"], "limits": [1, 0]}}, "drawers.d.limits", "lower"),
    (
        ["objects", "cube_red", "resting"],
        {"bottom": 0.02, "top": -0.02, "half_xy": [0.02, 0.02]},
        "objects.cube_red.resting",
        "must not be below bottom",
    ),
    (
        ["objects", "cube_red", "resting"],
        {"bottom": -0.02, "top": 0.02},
        "objects.cube_red.resting.half_xy",
        "required key is missing",
    ),
    (
        ["objects", "cube_red", "resting", "half_xy"],
        [0.02],
        "objects.cube_red.resting.half_xy",
        "shape",
    ),
    (["support", "table_height"], 0.0, "support.table_height", "unknown key"),
    (["support", "max_height_gap"], -0.01, "support", "max_height_gap must be positive"),
    (["support", "enabled"], "yes", "support.enabled", "true/false"),
    (["fusion", "max_rotation_std_deg"], 0, "fusion", "max_rotation_std_deg must be positive"),
    (["detector", "min_white_black_diff"], 300, "detector", "min_white_black_diff"),
]


@pytest.mark.parametrize(("path", "value", "key", "problem"), BAD)
def test_bad_configs_name_file_and_key(example, tmp_path, path, value, key, problem):
    data = copy.deepcopy(example)
    _set(data, path, value)
    file = tmp_path / "bad.yaml"
    file.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        load_perception_config(file)
    assert err.value.file == str(file)
    assert key in err.value.key, err.value
    assert problem in str(err.value)
    assert str(file) in str(err.value)


def test_missing_required_object_and_missing_keys(example, tmp_path):
    file = tmp_path / "task.yaml"
    file.write_text(EXAMPLE.read_text())
    with pytest.raises(ConfigError, match=r"missing object\(s\) \['bowl'\]") as err:
        load_perception_config(file, required_objects=["cube_red", "bowl"])
    assert err.value.key == "objects"
    data = copy.deepcopy(example)
    del data["camera"]["K"]
    with pytest.raises(ConfigError, match=r"camera\.K: required key is missing"):
        parse_perception_config(data, "x.yaml")


def test_unreadable_or_invalid_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_perception_config(tmp_path / "nope.yaml")
    bad = tmp_path / "broken.yaml"
    bad.write_text("camera: [1, 2\nobjects: {}\n")
    with pytest.raises(ConfigError, match="invalid YAML") as err:
        load_perception_config(bad)
    assert "line" in err.value.key
    with pytest.raises(ConfigError, match="no perception config for task 'Nope'"):
        task_config_path("Nope", tmp_path)
