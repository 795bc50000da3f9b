"""Evaluation is independent of what ran before it in the process (issue 17): the same goals and
seeds give the same episodes, bit for bit, in either order. A resting cube's contact pairs and
sleep state used to survive `reset` in PhysX, so the training goal after test_swapped gave
0.957 (28/32) where it gave 0.919 (26/32) alone."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from league_ms.league.commands import _exec_config, load_skills
from league_ms.league.evaluation import evaluate_goal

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
