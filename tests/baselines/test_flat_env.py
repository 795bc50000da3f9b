"""The plan-free baselines' task env: staged reward at oracle-plan milestones, resets, evaluation.

The scripted skills walk each env's oracle plan through FlatTaskEnv.step, so the reward the
learner would see is read at the exact step each stage's effects first hold.
"""

from __future__ import annotations

import pytest
import torch

from league_ms.baselines.config import CRLConfig
from league_ms.baselines.crl import ReverseCurriculum, record_ladder
from league_ms.baselines.flat_env import FlatEnvError, FlatTaskEnv, evaluate_flat
from league_ms.envs.factory import make_task_env
from league_ms.league.skills import scripted_skills


@pytest.fixture(scope="module")
def task_env():
    env = make_task_env("StackAtTarget-v0")
    yield env
    env.close()


def walk_plan(flat: FlatTaskEnv, seed: int, max_steps: int = 900):
    """Scripted skills along env 0's oracle plan; (plan, rewards at milestones, all rewards)."""
    env = flat.env
    flat.reset(seed)
    plan = env.oracle_plan(0)
    skills = scripted_skills(env)
    mask = torch.ones(1, dtype=torch.bool)
    milestones: list[float] = []
    rewards: list[tuple[int, float]] = []
    k = 0
    skills[plan[0].name].reset(env, mask)
    for _ in range(max_steps):
        ids = env.ground_operator_ids(plan[k])
        r = flat.step(skills[plan[k].name].act(env, ids, mask))
        if r.info["done"][0]:
            milestones.append(float(r.reward[0]))
            assert bool(r.terminated[0]) and bool(r.info["success"][0])
            return plan, milestones, rewards
        if bool(env.effects_hold(ids)[0]):
            milestones.append(float(r.reward[0]))
            k += 1
            skills[plan[k].name].reset(env, mask)
        rewards.append((k, float(r.reward[0])))  # k stages complete after this step
    raise AssertionError(f"seed {seed}: scripted plan {plan} did not finish in {max_steps} steps")


@pytest.mark.parametrize("seed", [0, 1])
def test_staged_reward_equals_stage_count_at_milestones(task_env, seed) -> None:
    flat = FlatTaskEnv(task_env, steps_per_stage=300)
    plan, milestones, rewards = walk_plan(flat, seed)
    length = len(plan)
    assert length == (4 if seed == 0 else 6)  # seed 1 starts with cube2 blocking the target
    assert len(milestones) == length
    # stage k reached: the reward is k + R_psi(next stage) with R_psi < 1, so it counts k stages
    for k, r in enumerate(milestones[:-1], start=1):
        assert int(r) == k, (k, r, plan)
    assert milestones[-1] == pytest.approx(length)  # the goal: every stage's reward complete
    # in between, with k stages complete the reward is within [k, k + 1)
    for k, r in rewards:
        assert k - 1e-6 <= r < k + 1, (k, r)


def test_normalized_reward_is_task_progress_and_episodes_truncate(task_env) -> None:
    flat = FlatTaskEnv(task_env, reward="normalized", steps_per_stage=3)
    obs = flat.reset(7)
    assert obs.shape == (1, flat.obs_dim) and flat.layout.dim == flat.obs_dim
    limit = int(flat.limit[0])
    assert limit == 3 * int(task_env.plan_len[0])
    for t in range(1, limit + 1):
        r = flat.step(torch.zeros(1, 5))
        assert float(r.reward[0]) == pytest.approx(float(r.info["progress"][0]))
        assert bool(r.truncated[0]) == (t == limit)
    assert int(flat.t[0]) == 0  # auto-reset after the truncation
    with pytest.raises(FlatEnvError, match="reward must be"):
        FlatTaskEnv(task_env, reward="sparse")


def test_evaluate_flat_uses_fixed_seeds_and_restores_the_goal(task_env) -> None:
    flat = FlatTaskEnv(task_env, steps_per_stage=2)

    def still(obs: torch.Tensor) -> torch.Tensor:
        return torch.zeros(obs.shape[0], 5)

    a = evaluate_flat(flat, still, "test_swapped", 2, seed=123)
    b = evaluate_flat(flat, still, "test_swapped", 2, seed=123)
    assert a.goal == "test_swapped" and len(a.progress) == 2
    assert a.progress == b.progress and not any(a.success)
    assert task_env.goal_name == "train"


def test_reverse_curriculum_starts_from_recorded_stage_states(task_env) -> None:
    ladder, steps = record_ladder(task_env, episodes=1, seed=0, horizon=150)
    assert steps > 0 and ladder.rungs == 4  # seed 0 has a 4-stage plan: rows with 4..1 to go
    assert sorted(ladder.remaining.tolist()) == [1, 2, 3, 4]
    cur = ReverseCurriculum(CRLConfig(window=2, threshold=0.5, replay_prob=0.0))
    cur.ladder = ladder
    flat = FlatTaskEnv(task_env, steps_per_stage=50, sampler=cur.sampler)
    flat.reset(99)
    # rung 1: one stage to go, so the oracle stage restored from the ladder is the last one
    assert int(flat.tag[0]) == 1
    assert int(task_env.plan_len[0] - task_env.plan_stage[0]) == 1
    assert int(flat.limit[0]) == 50
    cur.on_done(torch.tensor([1, 1]), torch.tensor([True, False]))
    assert cur.rung == 2 and cur.record() == {"rung": 2}
    flat.reset(99)
    assert int(task_env.plan_len[0] - task_env.plan_stage[0]) == 2
    cur.rung = ladder.rungs + 1  # past the last rung: true initial states
    flat.reset(99)
    assert int(flat.tag[0]) == 0 and int(task_env.plan_stage[0]) == 0
    assert cur.record() == {"rung": 0}
