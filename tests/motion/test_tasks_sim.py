"""The approach primitive on the LEAGUE tasks (StackAtTarget, StowHammer) in their 5-DoF mode.

Targets are the operators' objects by their symbolic names: actors (cubes, hammers), task objects
without a body (the target region, the table parking spot) and cabinets (drawer tasks).
"""

from __future__ import annotations

import gymnasium as gym
import pytest
import torch

import tasks.stack_at_target  # registers StackAtTarget-v0
import tasks.stow_hammer  # noqa: F401 (registers StowHammer-v0)
from league_ms.motion.approach import ApproachConfig
from league_ms.motion.primitive import ApproachPrimitive
from tests.motion.test_primitive_sim import _check_approach


@pytest.fixture(scope="module")
def prim():
    p = ApproachPrimitive(ApproachConfig())
    yield p
    p.close()


def _five_dof_hold(env):
    """Zero 5-DoF actions after the primitive keep the TCP still: the skill can take over."""
    base = env.unwrapped
    assert base.control_mode == "pd_ee_5dof"
    tcp = base.agent.tcp.pose.raw_pose[0, :3].clone()
    for _ in range(5):
        env.step(torch.zeros((1, 5)))
    assert torch.linalg.norm(base.agent.tcp.pose.raw_pose[0, :3] - tcp) < 1e-3


@pytest.mark.parametrize(
    ("task", "seed", "targets"),
    [
        ("StackAtTarget-v0", 0, ("cube1", "target")),
        ("StackAtTarget-v0", 7, ("cube2", "table")),
        ("StowHammer-v0", 0, ("hammer0", "cabinet1")),
    ],
)
def test_task_approaches(prim, task, seed, targets):
    env = gym.make(task, obs_mode="state", render_backend="none")
    try:
        env.reset(seed=seed)
        for name in targets:  # chained: the second approach starts where the first ended
            _check_approach(env, prim, name)
        _five_dof_hold(env)
    finally:
        env.close()
