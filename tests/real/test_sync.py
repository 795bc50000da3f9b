"""Rendered StackThreeAtTarget and StowObject scenes (tags on the objects, the configured
camera of configs/real/<task>.yaml) -> detect -> sync into a second env: objects within 5 mm and
2 degrees, and the parsed symbolic state equals the source env's. Plus the sync's own refusals.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
import torch

from league_ms.perception import parse_perception_config
from league_ms.perception.config import ConfigError, load_perception_config
from league_ms.perception.geometry import pose_distance, pq_from_pose
from league_ms.real.bindings import BindingKind, resolve_bindings
from league_ms.real.errors import BindingError, MissingTaskObjectError, SyncResidualError
from league_ms.real.sync import SyncConfig, matrix_of, sync
from tests.real.conftest import CONFIGS, POS_TOL, ROT_TOL

H = 0.02  # cube half size


def _assert_synced(world, report) -> None:
    """Synced poses (after settling) within tolerance of the source env's, atoms equal."""
    for name, r in report.objects.items():
        dt, dr = pose_distance(r.settled, world.true_world_pose(name))
        assert dt < POS_TOL and (r.position_only or dr < ROT_TOL), (
            f"{name}: synced {1000 * dt:.2f} mm / {dr:.2f} deg from the source env"
        )
    assert report.atoms == world.real.env.symbolic_state(0)
    assert report.exceeded == ()


def _place_cubes(world, poses: dict[str, tuple[float, float, float]]) -> None:
    """Put cubes at (x, y, z) world positions (yaw kept), then settle."""

    def edit(state):
        for name, p in poses.items():
            state["actors"][name][0, :3] = torch.tensor(p)
            state["actors"][name][0, 7:] = 0.0

    world.write_state(edit)


@pytest.mark.parametrize("scene", ["table", "blocking", "stack", "tower"])
def test_stack_three_scene_syncs(stack_world, scene):
    w = stack_world
    env = w.real.env
    env.reset(seed=3 if scene != "blocking" else 4, options={"blocking": scene == "blocking"})
    w.hold(2)
    t = env.target_pos[0].tolist()
    if scene == "stack":
        _place_cubes(w, {"cube1": (t[0], t[1], H + 1e-3), "cube2": (t[0], t[1], 3 * H + 2e-3)})
    elif scene == "tower":
        _place_cubes(
            w,
            {
                "cube1": (t[0], t[1], H + 1e-3),
                "cube2": (t[0], t[1], 3 * H + 2e-3),
                "cube3": (t[0], t[1], 5 * H + 3e-3),
            },
        )
    estimate = w.perceiver.perceive_source(w.source)
    assert not estimate.missing, {k: m.message for k, m in estimate.missing.items()}
    w.assert_estimate_accurate(estimate)
    report = sync(w.plan, estimate, w.bindings, w.real.state())
    _assert_synced(w, report)
    atoms = {str(a) for a in report.atoms}
    expected = {
        "table": {"On(cube1, table)", "On(cube2, table)", "On(cube3, table)", "Clear(target)"},
        "blocking": {"HandEmpty()"},
        "stack": {"On(cube1, target)", "On(cube2, cube1)", "Clear(cube2)"},
        "tower": {"On(cube1, target)", "On(cube2, cube1)", "On(cube3, cube2)"},
    }[scene]
    assert expected <= atoms
    if scene == "blocking":  # a cube starts on the target
        assert "Clear(target)" not in atoms
        assert any(a.startswith("On(") and a.endswith(", target)") for a in atoms)
    assert bool(w.plan.goal_holds()[0]) == (scene == "tower")
    # the robot's joints were synced too
    np.testing.assert_allclose(
        w.plan.agent.robot.get_qpos()[0, :7].numpy(), w.real.state().q, atol=0.01
    )


@pytest.mark.parametrize("scene", ["closed", "open_with_item"])
def test_stow_object_scene_syncs(stow_world, scene):
    w = stow_world
    env = w.real.env
    env.reset(seed=5)
    w.hold(2)
    if scene == "open_with_item":
        w.write_state(lambda s: s["articulations"]["cabinet1"][0].__setitem__(13, 0.13))
        tray = env.step_state().extra["tray"][0, 1].numpy()  # base frame
        T_wb = w.real.env.agent.robot.pose.raw_pose[0, :3].numpy()
        p = tray + T_wb  # the Panda base is not rotated

        def edit(state):
            state["actors"]["item0"][0, :3] = torch.tensor([p[0], p[1], p[2] + 0.016])
            state["actors"]["item0"][0, 3:7] = state["articulations"]["cabinet1"][0, 3:7]

        w.write_state(edit)
    estimate = w.perceiver.perceive_source(w.source)
    assert not estimate.missing, {k: m.message for k, m in estimate.missing.items()}
    w.assert_estimate_accurate(estimate)
    for name in ("cabinet0", "cabinet1"):
        true_q = float(env.scene.articulations[name].get_qpos()[0, 0])
        assert abs(estimate.drawers[f"{name}_drawer"].q - true_q) < POS_TOL
    report = sync(w.plan, estimate, w.bindings, w.real.state())
    _assert_synced(w, report)
    for d in report.drawers.values():
        assert abs(d.settled - d.estimate) < 1e-3
    atoms = {str(a) for a in report.atoms}
    if scene == "closed":
        assert {"AllClosed()", "Closed(cabinet0)", "Closed(cabinet1)"} <= atoms
    else:
        assert {"Open(cabinet1)", "InCabinet(item0, cabinet1)", "Closed(cabinet0)"} <= atoms


def _slide_drawer(env, cabinet: str, q: float, carry: str) -> None:
    """Move `cabinet`'s drawer to extension q, carrying the actor `carry` along with it."""
    art = env.scene.articulations[cabinet]
    link = art.get_active_joints()[0].child_link
    before = matrix_of(link.pose.raw_pose[0])
    obj = matrix_of(env.scene.actors[carry].pose.raw_pose[0])
    state = copy.deepcopy(env.get_state_dict())
    state["articulations"][cabinet][0, 13] = q
    env.set_state_dict(state)
    T = matrix_of(link.pose.raw_pose[0]) @ np.linalg.inv(before) @ obj
    state = copy.deepcopy(env.get_state_dict())
    state["actors"][carry][0, :7] = torch.tensor(np.r_[pq_from_pose(T)[0], pq_from_pose(T)[1]])
    state["actors"][carry][0, 7:] = 0.0
    env.set_state_dict(state)


def test_item_in_a_closed_drawer_keeps_its_simulated_pose(stow_world):
    """Stowed and closed, item0 cannot be seen: the sync keeps it where the simulator put it,
    inside the drawer, but only if the simulator has it there; otherwise it refuses."""
    w = stow_world
    env = w.real.env
    env.reset(seed=5)
    w.hold(2)
    w.write_state(lambda s: s["articulations"]["cabinet1"][0].__setitem__(13, 0.13))
    base_p = env.agent.robot.pose.raw_pose[0, :3].numpy()  # the Panda base is not rotated
    tray = env.step_state().extra["tray"][0, 1].numpy() + base_p

    def put(state):
        state["actors"]["item0"][0, :3] = torch.tensor([tray[0], tray[1], tray[2] + 0.016])
        state["actors"]["item0"][0, 3:7] = state["articulations"]["cabinet1"][0, 3:7]

    w.write_state(put)
    sync(w.plan, w.perceiver.perceive_source(w.source), w.bindings, w.real.state())
    _slide_drawer(env, "cabinet1", 0.0, "item0")  # the real drawer closes with item0 in it
    w.hold(4)
    assert {"Closed(cabinet1)", "InCabinet(item0, cabinet1)"} <= {
        str(a) for a in env.symbolic_state(0)
    }
    estimate = w.perceiver.perceive_source(w.source)
    assert set(estimate.missing) == {"item0"}
    # the simulator still has item0 in the OPEN drawer (outside the carcass): no guessing
    with pytest.raises(MissingTaskObjectError, match="item0"):
        sync(w.plan, estimate, w.bindings, w.real.state())
    _slide_drawer(w.plan, "cabinet1", 0.0, "item0")  # as the simulated Push would have
    report = sync(w.plan, estimate, w.bindings, w.real.state())
    assert report.hidden == {"item0": "cabinet1_drawer"} and "item0" not in report.objects
    assert report.atoms == env.symbolic_state(0)
    dt, _ = pose_distance(
        matrix_of(w.plan.scene.actors["item0"].pose.raw_pose[0]), w.true_world_pose("item0")
    )
    assert dt < POS_TOL
    strict = SyncConfig(keep_enclosed=False)
    with pytest.raises(MissingTaskObjectError, match="item0"):
        sync(w.plan, estimate, w.bindings, w.real.state(), strict)


# ---------------------------------------------------------------------------- refusals
def test_bindings_by_name_and_unknown_object(stack_world):
    w = stack_world
    kinds = {b.name: b.kind for b in w.bindings.objects}
    assert kinds == {
        "cube1": BindingKind.ACTOR,
        "cube2": BindingKind.ACTOR,
        "cube3": BindingKind.ACTOR,
        "target": BindingKind.TASK_POSITION,
    }
    import yaml

    data = yaml.safe_load((CONFIGS / "stack_three_at_target.yaml").read_text())
    data["objects"]["cube9"] = data["objects"].pop("cube3")
    cfg = parse_perception_config(data, "typo.yaml")
    with pytest.raises(BindingError, match=r"typo.yaml .*object 'cube9' matches no actor"):
        resolve_bindings(w.real.env, cfg)


def test_task_objects_must_be_configured(stack_world, tmp_path):
    import yaml

    data = yaml.safe_load((CONFIGS / "stack_three_at_target.yaml").read_text())
    del data["objects"]["cube3"]
    path = tmp_path / "no_cube3.yaml"
    path.write_text(yaml.safe_dump(data))
    from league_ms.real.bindings import required_objects

    assert required_objects(stack_world.real.env) == ["cube1", "cube2", "cube3", "target"]
    with pytest.raises(ConfigError, match=r"missing object\(s\) \['cube3'\]"):
        load_perception_config(path, required_objects(stack_world.real.env))


def test_missing_object_refuses_and_leaves_the_sim_alone(stack_world):
    w = stack_world
    w.real.env.reset(seed=3)
    estimate = w.perceiver.perceive_source(w.source)
    objects = {k: v for k, v in estimate.objects.items() if k != "cube2"}
    from league_ms.perception.objects import Miss, ObservationStatus

    missing = {"cube2": Miss("cube2", ObservationStatus.NOT_SEEN, "tag 5 not detected")}
    partial = dataclasses.replace(estimate, objects=objects, missing=missing)
    before = w.plan.get_state_dict()["actors"]["cube1"].clone()
    with pytest.raises(MissingTaskObjectError, match="cube2: tag 5 not detected") as e:
        sync(w.plan, partial, w.bindings, w.real.state())
    assert set(e.value.reasons) == {"cube2"}
    torch.testing.assert_close(w.plan.get_state_dict()["actors"]["cube1"], before)


def test_floating_estimate_is_refused_by_its_residual(stack_world):
    w = stack_world
    w.real.env.reset(seed=3)
    estimate = w.perceiver.perceive_source(w.source)
    T = estimate.objects["cube1"].T_base_obj.copy()
    T[2, 3] += 0.05  # 5 cm above the table: it falls while settling
    objects = dict(estimate.objects)
    objects["cube1"] = dataclasses.replace(objects["cube1"], T_base_obj=T)
    floating = dataclasses.replace(estimate, objects=objects)
    with pytest.raises(SyncResidualError, match=r"cube1 moved [45]\d\.\d mm") as e:
        sync(w.plan, floating, w.bindings, w.real.state())
    assert e.value.report.objects["cube1"].translation > 0.04
    report = sync(w.plan, floating, w.bindings, w.real.state(), SyncConfig(strict=False))
    assert len(report.exceeded) == 1 and "cube1" in report.exceeded[0]
    z = float(matrix_of(w.plan.scene.actors["cube1"].pose.raw_pose[0])[2, 3])
    assert z == pytest.approx(H, abs=0.003)  # it fell onto the table
