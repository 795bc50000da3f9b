"""The real loop end to end: `league-ms real` dry runs (the simulator as the real robot, and
recorded images), and every refusal path ending the loop without sending a trajectory."""

from __future__ import annotations

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest
import torch

from league_ms.envs.base import REST_QPOS
from league_ms.league.execution import ExecutionConfig
from league_ms.league.skills import scripted_skills
from league_ms.perception import ImageSizeError
from league_ms.perception.sources import CallableSource, write_image
from league_ms.real.cli import RealConfig, real_main
from league_ms.real.dry_run import RecordingRobot
from league_ms.real.errors import MissingTaskObjectError, TrajectoryLimitError
from league_ms.real.limits import TrajectoryLimits, check_trajectory
from league_ms.real.loop import LoopStatus, RealLoop, RealLoopConfig
from league_ms.real.sim_robot import SimRobot, SimRobotConfig
from league_ms.real.streaming import ROBOT_LIMITS
from league_ms.real.trajectory import JointTrajectory


def test_dry_run_stack_three_with_the_simulator_as_robot(tmp_path, capsys):
    out = tmp_path / "run"
    rc = real_main(RealConfig("StackThreeAtTarget", seed=3, dry_run=True, out=str(out)))
    printed = capsys.readouterr().out
    assert rc == 0, printed
    report = json.loads((out / "report.json").read_text())
    assert report["status"] == "SUCCESS"
    executed = report["executed_skills"]
    assert len(executed) >= 6 and executed[-1].startswith("Place(cube3")
    goal = {"On(cube1, target)", "On(cube2, cube1)", "On(cube3, cube2)"}
    assert goal <= set(report["steps"][-1]["atoms"])  # perceived, not simulated
    for step in report["steps"][:-1]:
        assert step["confirmed"] is True, step  # the real outcome matched the simulated one
        assert step["execution"]["robot"] == "sim"
        assert step["execution"]["max_tracking_error"] < 0.1
        json_file, csv_file = map(out.joinpath, [p.split("/")[-1] for p in step["trajectory"]])
        tr = JointTrajectory.from_json(json_file)
        assert tr.meta["operator"] == step["operator"] and tr.meta["time_scale"] == 2.0
        assert check_trajectory(tr) == ()
        np.testing.assert_allclose(JointTrajectory.from_csv(csv_file).q, tr.q, atol=1e-8)
        image = cv2.imread(str(out / step["image"].split("/")[-1]))
        assert image.shape == (1080, 1920, 3)
    assert (out / report["steps"][-1]["image"].split("/")[-1]).is_file()
    meta = json.loads((out / "meta.json").read_text())
    assert meta["robot"] == "sim" and "cube1 -> actor pose 'cube1'" in meta["bindings"]
    assert "SUCCESS" in printed


def test_dry_run_from_recorded_images(stack_world, tmp_path):
    """`--source images:DIR --dry-run`: frames from a folder, no robot; the second perception
    still shows the first scene, so the executed Pick is reported as not confirmed."""
    w = stack_world
    w.real.env.reset(seed=3)
    frames = tmp_path / "frames"
    frames.mkdir()
    image = w.source.render()
    for k in range(10):
        write_image(frames / f"{k:03d}.png", image)
    out = tmp_path / "run"
    rc = real_main(
        RealConfig(
            "StackThreeAtTarget",
            source=f"images:{frames}",
            dry_run=True,
            out=str(out),
            max_steps=1,
        )
    )
    assert rc == 1
    report = json.loads((out / "report.json").read_text())
    assert report["status"] == "MAX_STEPS" and report["executed_skills"] == ["Pick(cube1, table)"]
    first = report["steps"][0]
    assert first["execution"]["robot"] == "dry-run" and first["confirmed"] is False
    # the images still show cube1 on the table, and the fingers that closed around it there
    # have lifted on (the skill's follow-through past Holding): nothing in the hand
    assert first["unexpected_after"] == ["HandEmpty()", "On(cube1, table)"]
    assert first["missing_after"] == ["Clear(table)", "Holding(cube1)"]
    assert JointTrajectory.from_json(out / "step_00_Pick_cube1_table.json").duration > 1.0


def test_source_without_robot_needs_an_address(capsys):
    rc = real_main(RealConfig("StackThreeAtTarget", source="realsense"))
    assert rc == 2 and "--robot-ip" in capsys.readouterr().err


# ------------------------------------------------------------------------------ refusals
def _loop(world, image, out, robot=None, **cfg):
    """A loop whose camera always sees `image` (the filter window takes 5 frames)."""
    robot = robot or RecordingRobot(world.real.state().q)
    source = CallableSource(lambda: image, "test")
    config = RealLoopConfig(out_dir=out, **cfg)
    loop = RealLoop(
        world.plan,
        scripted_skills(world.plan),
        world.perceiver,
        source,
        robot,
        world.bindings,
        config,
    )
    return loop.run(), robot


def _no_trajectories(out) -> bool:
    return not list(out.glob("*.json")) or [p.name for p in out.glob("*.json")] == ["report.json"]


def test_wrong_size_image_refuses(stack_world, tmp_path):
    image = np.zeros((720, 1280, 3), np.uint8)
    report, robot = _loop(stack_world, image, tmp_path)
    assert report.status is LoopStatus.REFUSED and isinstance(report.error, ImageSizeError)
    assert robot.trajectories == [] and _no_trajectories(tmp_path)
    saved = json.loads((tmp_path / "report.json").read_text())
    assert saved["status"] == "REFUSED" and "ImageSizeError" in saved["error"]


def test_occluded_object_refuses_before_planning(stack_world, tmp_path):
    w = stack_world
    w.real.env.reset(seed=3)
    image = w.source.render()
    dets = w.perceiver.detect(image)
    covered = image.copy()
    for tid in w.config.object("cube1").tag_ids:
        if tid in dets.by_id:
            c = dets.by_id[tid].corners
            quad = np.round(c.mean(0) + 1.6 * (c - c.mean(0))).astype(np.int32)
            cv2.fillConvexPoly(covered, quad, (150, 140, 130))
    report, robot = _loop(w, covered, tmp_path)
    assert report.status is LoopStatus.REFUSED
    assert isinstance(report.error, MissingTaskObjectError) and set(report.error.reasons) == {
        "cube1"
    }
    assert robot.trajectories == [] and _no_trajectories(tmp_path)
    assert report.steps[0].plan == [] and (tmp_path / "step_00.png").is_file()


def test_limit_violation_refuses_and_sends_nothing(stack_world, tmp_path):
    w = stack_world
    w.real.env.reset(seed=3)
    robot = SimRobot(w.real.env)  # the stand-in itself: it must not move
    q0 = robot.state().q.copy()
    low_ceiling = TrajectoryLimits(workspace_high=(0.95, 0.6, 0.12))
    report, _ = _loop(w, w.source.render(), tmp_path, robot=robot, limits=low_ceiling)
    assert report.status is LoopStatus.REFUSED
    assert isinstance(report.error, TrajectoryLimitError)
    assert [v.joint for v in report.error.violations] == ["tcp.z"]
    assert "Pick(cube1, table)" in str(report.error) and "at t=" in str(report.error)
    np.testing.assert_allclose(robot.state().q, q0, atol=1e-6)
    assert _no_trajectories(tmp_path)
    assert report.steps[0].run is not None and report.steps[0].run.success  # it ran in sim only


def test_robot_own_stream_check_refuses_before_anything_is_written(stack_world, tmp_path):
    """The loop's limits pass the skill's samples; the robot's (here 5 % of the velocity limits)
    refuse the targets it would stream: the loop asks the robot before writing or moving."""
    w = stack_world
    w.real.env.reset(seed=3)
    slow = SimRobotConfig(limits=replace(ROBOT_LIMITS, velocity_scale=0.05))
    robot = SimRobot(w.real.env, slow)
    q0 = robot.state().q.copy()
    report, _ = _loop(w, w.source.render(), tmp_path, robot=robot)
    assert report.status is LoopStatus.REFUSED
    assert isinstance(report.error, TrajectoryLimitError)
    assert str(report.error).startswith("sim: position targets")
    assert {v.kind.name for v in report.error.violations} == {"VELOCITY"}
    np.testing.assert_allclose(robot.state().q, q0, atol=1e-6)
    assert _no_trajectories(tmp_path) and report.steps[0].execution is None


class _Idle:
    """A skill that never moves: its effects are never reached."""

    operator = "Pick"

    def reset(self, env, mask):
        pass

    def act(self, env, op_ids, mask):
        a = torch.zeros((env.num_envs, 5))
        a[:, 4] = 1.0
        return a


def test_failed_skill_in_sim_sends_nothing(stack_world, tmp_path):
    w = stack_world
    w.real.env.reset(seed=3)
    robot = RecordingRobot(REST_QPOS[:7])
    image = w.source.render()
    loop = RealLoop(
        w.plan,
        {"Pick": _Idle(), "Place": _Idle()},
        w.perceiver,
        CallableSource(lambda: image),
        robot,
        w.bindings,
        RealLoopConfig(out_dir=tmp_path, execution=ExecutionConfig(horizon=3)),
    )
    report = loop.run()
    assert report.status is LoopStatus.SKILL_FAILED and report.error is None
    assert report.steps[0].run.reason == "horizon" and robot.trajectories == []
    assert _no_trajectories(tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 4, 6])
def test_dry_run_stack_three_more_seeds(tmp_path, seed):
    rc = real_main(RealConfig("StackThreeAtTarget", seed=seed, dry_run=True, out=str(tmp_path)))
    report = json.loads((tmp_path / "report.json").read_text())
    assert rc == 0, report
    assert all(s["confirmed"] for s in report["steps"][:-1])


@pytest.mark.slow
def test_dry_run_stow_object_with_the_simulator_as_robot(tmp_path):
    """All eight skills; the stowed items vanish into closed drawers and are kept there."""
    cfg = RealConfig("StowObject", seed=0, dry_run=True, out=str(tmp_path), horizon=100)
    assert real_main(cfg) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    assert len(report["executed_skills"]) == 8
    assert all(s["confirmed"] for s in report["steps"][:-1])
    last = report["steps"][-1]
    assert {"InCabinet(item0, cabinet0)", "InCabinet(item1, cabinet1)", "AllClosed()"} <= set(
        last["atoms"]
    )
    assert any("item1: not seen, kept its simulated pose" in line for line in last["sync"])
