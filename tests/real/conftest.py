"""Shared worlds for the rendered tests: a "real" env (SimRobot) with its tagged renderer, a
planning env, the task's perception config from configs/real/, bindings and a Perceiver.

Rendering on lavapipe costs a one-off shader start-up (~15-20 s) per process and ~1.5-2.5 s per
1280x720 frame, so each world is built once per session and tests move bodies around in it.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from league_ms.envs.factory import make_task_env
from league_ms.perception import Perceiver, PerceptionConfig, load_perception_config
from league_ms.perception.geometry import pose_distance
from league_ms.real.bindings import SyncBindings, required_objects, resolve_bindings
from league_ms.real.sim_camera import SimTagSource
from league_ms.real.sim_robot import SimRobot
from league_ms.real.sync import matrix_of, world_from_base

CONFIGS = Path(__file__).resolve().parents[2] / "configs" / "real"
POS_TOL, ROT_TOL = 0.005, 2.0


@dataclass
class World:
    real: SimRobot
    plan: Any
    config: PerceptionConfig
    bindings: SyncBindings
    source: SimTagSource
    perceiver: Perceiver

    def hold(self, steps: int = 1) -> None:
        """Step the real env holding the arm where it is, gripper open."""
        env = self.real.env
        for _ in range(steps):
            q = env.agent.robot.get_qpos()[:, :7]
            env.step(torch.cat([q, torch.zeros(1, 7), torch.ones(1, 1)], 1))

    def write_state(self, edit) -> None:
        """Edit the real env's state dict in place (`edit(state)`), restore it, settle."""
        env = self.real.env
        state = copy.deepcopy(env.get_state_dict())
        edit(state)
        env.set_state_dict(state)
        self.hold(8)

    def true_world_pose(self, name: str) -> np.ndarray:
        scene = self.real.env.scene
        if name in scene.actors:
            return matrix_of(scene.actors[name].pose.raw_pose[0])
        if name in scene.articulations:
            return matrix_of(scene.articulations[name].pose.raw_pose[0])
        T = np.eye(4)
        T[:3, 3] = self.real.env.get_state_dict()["task"][f"{name}_pos"][0].numpy()
        return T

    def assert_estimate_accurate(self, estimate) -> None:
        T_wb = world_from_base(self.real.env)
        for name, obj in estimate.objects.items():
            dt, dr = pose_distance(T_wb @ obj.T_base_obj, self.true_world_pose(name))
            pos_only = name == "target"  # a task-state position has no orientation in the sim
            assert dt < POS_TOL and (pos_only or dr < ROT_TOL), (
                f"{name}: {1000 * dt:.2f} mm, {dr:.2f} deg"
            )


def _world(task: str, config: str, seed: int) -> World:
    real = SimRobot.make(task, seed)
    cfg = load_perception_config(CONFIGS / config, required_objects(real.env))
    bindings = resolve_bindings(real.env, cfg)
    plan = make_task_env(task)
    plan.reset(seed=seed + 1000)
    return World(real, plan, cfg, bindings, SimTagSource(real.env, cfg, bindings), Perceiver(cfg))


@pytest.fixture(scope="session")
def stack_world():
    world = _world("StackThreeAtTarget-v0", "stack_three_at_target.yaml", 3)
    yield world
    world.plan.close()
    world.real.close()


@pytest.fixture(scope="session")
def stow_world():
    world = _world("StowObject-v0", "stow_object.yaml", 3)
    yield world
    world.plan.close()
    world.real.close()
