"""Shared fixtures: one CPU StackAtTarget env and small Pick start-state pools (built once)."""

from __future__ import annotations

import pytest

from league_ms.envs.factory import make_task_env
from league_ms.envs.primitives import ScriptedPrimitive
from league_ms.envs.start_pool import (
    CollectConfig,
    StartStatePool,
    approach_start_states,
    collect_start_states,
)


@pytest.fixture(scope="session")
def task_env():
    env = make_task_env("StackAtTarget-v0")
    yield env
    env.close()


@pytest.fixture(scope="session")
def pick_pool(task_env) -> StartStatePool:
    """Pick start states at the task's initial states: both cubes, table and target supports."""
    pool = collect_start_states(task_env, "Pick", 12, seed=0, config=CollectConfig(progress=False))
    labels = set(pool.labels())
    assert {"Pick(cube1, table)", "Pick(cube2, target)"} <= labels, labels
    return pool


@pytest.fixture(scope="session")
def approached_pool(task_env, pick_pool) -> StartStatePool:
    pool, dropped = approach_start_states(
        task_env, pick_pool, ScriptedPrimitive("Pick"), progress=False
    )
    assert dropped == 0
    return pool


def row_of(pool: StartStatePool, label: str) -> int:
    return pool.labels().index(label)
