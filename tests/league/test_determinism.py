"""Evaluation is independent of what ran before it in the process (issue 17): the same goals and
seeds give the same episodes, bit for bit, in either order. PhysX state that a reset does not
reach (league_ms.league.evaluation.fresh_episode_options) used to make resting cubes fall asleep
later after some histories, so the training goal after test_swapped gave 0.957 (28/32) where it
gave 0.919 (26/32) alone; evaluation episodes now start in a rebuilt scene."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from league_ms.league.commands import _exec_config, load_skills
from league_ms.league.evaluation import evaluate_goal, fresh_episode_options
from league_ms.league.execution import ExecutionConfig, make_primitives, try_solve_task
from league_ms.league.skills import scripted_skills

SHIPPED = str(Path(__file__).resolve().parents[2] / "skills" / "stack_at_target")
TASK = "StackAtTarget-v0"


def _env_and_skills():
    from league_ms.envs.factory import make_task_env

    env = make_task_env(TASK)
    return env, load_skills(env, SHIPPED)


def _evaluate(env, skills, goal: str, episodes: int, seed: int):
    """Per-episode progress and the full simulator + task state at the end of each episode."""
    states: list[dict] = []
    ev = evaluate_goal(
        env,
        skills,
        goal,
        episodes,
        seed,
        _exec_config(TASK, None, SHIPPED),
        lambda done, result: states.append(env.get_state_dict()),
    )
    return ev.progress, states


def _assert_same(a, b, what: str) -> None:
    (pa, sa), (pb, sb) = a, b
    assert pa == pb, what
    for k, (x, y) in enumerate(zip(sa, sb, strict=True)):
        _assert_same_tree(x, y, f"{what}, episode {k}")


def _assert_same_tree(x, y, where: str) -> None:
    if isinstance(x, dict):
        assert x.keys() == y.keys(), where
        for key in x:
            _assert_same_tree(x[key], y[key], f"{where}: {key}")
    elif torch.is_tensor(x):
        assert torch.equal(x, y), f"{where}: max |diff| {float((x - y).abs().max()):.3g}"
    else:
        assert x == y, where


class _Stop(Exception):
    pass


def _run_for(env, seed: int, steps: int) -> None:
    """The first `steps` control steps of a scripted (waypoint) execution of episode `seed`."""
    cfg = ExecutionConfig(approach="scripted")
    env.reset(seed=seed)
    count = [0]
    step = env.step

    def counted(action):
        if count[0] == steps:
            raise _Stop
        count[0] += 1
        return step(action)

    env.step = counted
    try:
        try_solve_task(env, scripted_skills(env), cfg, make_primitives(cfg))
    except _Stop:
        pass
    finally:
        del env.step


def _resting(env, seed: int, options: dict, steps: int = 14) -> torch.Tensor:
    """Reset to `seed` with `options`, hold the robot still: the cubes' states [steps, 26]."""
    env.reset(seed=seed, options=options)
    out = []
    for _ in range(steps):
        action = torch.zeros((1, 5))
        action[:, 4] = env.gripper_hold_action()
        env.step(action)
        state = env.get_state_dict()["actors"]
        out.append(torch.cat([state["cube1"], state["cube2"]], -1))
    return torch.cat(out)


def test_an_evaluation_episode_starts_clear_of_the_last_ones_physx_state():
    """The state behind the issue, pinned: 80 scripted steps of seed 2 end with cube2 in the
    fingers; after them a plain reset to seed 1 lets the resting cubes fall asleep later than in a
    fresh env (their states differ by up to 3e-3 from step 8 on, the step they fall asleep at in
    the fresh env), even with every body's sleep filter cleared (`put_to_sleep` + `wake_up`).
    evaluate_goal's reset options give the fresh env's states bit for bit."""
    from league_ms.envs.factory import make_task_env

    fresh, used = make_task_env(TASK), make_task_env(TASK)
    try:
        assert fresh_episode_options(fresh) == {"reconfigure": True}  # CPU
        expected = _resting(fresh, 1, {})
        _run_for(used, 2, 80)
        got = _resting(used, 1, fresh_episode_options(used))
    finally:
        fresh.close()
        used.close()
    assert torch.equal(got, expected), f"max |diff| {float((got - expected).abs().max()):.3g}"


def test_two_goals_give_the_same_episodes_in_either_order():
    """Seed 10006 of the training goal is one whose resting cube used to fall asleep at another
    sub-step after any earlier episode (a 1e-6 m difference, then 0.4229 vs 0.4225 progress)."""
    first, skills1 = _env_and_skills()
    second, skills2 = _env_and_skills()
    try:
        train_first = _evaluate(first, skills1, "train", 1, 10006)
        swapped_after = _evaluate(first, skills1, "test_swapped", 1, 10000)
        swapped_first = _evaluate(second, skills2, "test_swapped", 1, 10000)
        train_after = _evaluate(second, skills2, "train", 1, 10006)
        again = _evaluate(first, skills1, "train", 1, 10006)  # a third time, same env
    finally:
        first.close()
        second.close()
    _assert_same(train_first, train_after, "train alone vs after test_swapped")
    _assert_same(swapped_first, swapped_after, "test_swapped alone vs after train")
    _assert_same(train_first, again, "train again in the same env")


@pytest.mark.slow
def test_32_episodes_of_two_goals_in_either_order():
    """The issue's numbers: 32 episodes of each goal, both orders, one process."""
    env, skills = _env_and_skills()
    try:
        train = _evaluate(env, skills, "train", 32, 10000)
        swapped = _evaluate(env, skills, "test_swapped", 32, 10000)
        train_after = _evaluate(env, skills, "train", 32, 10000)
        swapped_after = _evaluate(env, skills, "test_swapped", 32, 10000)
    finally:
        env.close()
    _assert_same(train, train_after, "train before vs after test_swapped")
    _assert_same(swapped, swapped_after, "test_swapped before vs after train")
