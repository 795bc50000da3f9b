"""The planner-facing loop with many envs on a CPU, on the pure-torch stand-in env.

What holds at N = 8 (where ManiSkill's CPU backend runs one env): every env of a batch does
exactly what it does alone (no whole-batch hold waves: its primitive is a per-env phase), only
the steps of envs that run are counted (policy and primitive steps apart), SkillEnv auto-resets
run the primitive as a phase whose steps are not policy steps, and SAC learns only from those.
"""

from __future__ import annotations

import pytest
import torch

from league_ms.envs.plan_runner import PlanRunner
from league_ms.envs.primitives import ScriptedPrimitive
from league_ms.envs.skill_env import SkillEnv, SkillEnvConfig
from league_ms.envs.standin import StandInStackEnv
from league_ms.envs.start_pool import CollectConfig, StartStatePool, collect_start_states
from league_ms.league.execution import ExecutionConfig, try_solve_task
from league_ms.league.skills import scripted_skills

N = 8
CFG = ExecutionConfig(horizon=150, approach="scripted")


def _attempts(res, i):
    return [(str(a.ground_op), a.success, a.steps) for a in res.attempts if a.env_idx == i]


@pytest.fixture(scope="module")
def batch():
    env = StandInStackEnv(N, seed=100)
    return env, try_solve_task(env, scripted_skills(env), CFG)


def test_every_env_of_a_batch_does_what_it_does_alone(batch) -> None:
    env, res = batch
    assert bool(res.success.all()) and torch.allclose(res.progress, torch.ones(N))
    for i in range(N):
        solo = StandInStackEnv(1, seed=100 + i)
        alone = try_solve_task(solo, scripted_skills(solo), CFG)
        assert _attempts(res, i) == _attempts(alone, 0), i
        torch.testing.assert_close(
            env.step_state().pose[i], solo.step_state().pose[0], atol=1e-6, rtol=0
        )


def test_only_the_steps_of_envs_that_run_are_counted(batch) -> None:
    _, res = batch
    assert res.env_steps == res.policy_steps + res.primitive_steps
    assert res.primitive_steps > 0 and res.policy_steps == sum(a.steps for a in res.attempts)
    solos = []
    for i in range(N):
        solo = StandInStackEnv(1, seed=100 + i)
        solos.append(try_solve_task(solo, scripted_skills(solo), CFG).env_steps)
    assert res.env_steps == sum(solos)  # the batch's idle envs cost nothing
    env = StandInStackEnv(N, seed=100)
    before = env.get_state_dict()
    mask = torch.arange(N) < 3
    part = try_solve_task(env, scripted_skills(env), CFG, mask=mask)
    assert part.env_steps == sum(solos[:3])
    assert [len(p) for p in part.plans] == [4, 4, 4, 0, 0, 0, 0, 0]
    after = env.get_state_dict()
    for k in ("cube_pos", "tcp"):  # envs outside the mask did not move
        torch.testing.assert_close(after["standin"][k][3:], before["standin"][k][3:])


def test_primitives_are_per_env_phases_that_overlap_skills() -> None:
    env = StandInStackEnv(N, seed=7)
    skills = scripted_skills(env)
    phases = []

    class Probe(PlanRunner):
        def step(self):
            phases.append(self.phase.clone())
            return super().step()

    from league_ms.league.execution import make_primitives

    runner = Probe(env, skills, make_primitives(CFG), 150)
    runner.load([env.oracle_plan(i) for i in range(N)])
    runner.run()
    seen = torch.stack(phases)
    from league_ms.envs.plan_runner import PRIMITIVE, SKILL

    # in some step one env was in its primitive while another acted by its skill
    assert bool(((seen == PRIMITIVE).any(1) & (seen == SKILL).any(1)).any())
    assert int(runner.primitive_steps.sum()) > 0


def test_failures_keep_their_start_state_and_retries_restart_the_stage() -> None:
    env = StandInStackEnv(4, seed=3)
    skills = scripted_skills(env)

    class Idle:
        operator = "Place"

        def reset(self, env, mask):
            pass

        def act(self, env, op_ids, mask):
            out = torch.zeros((env.num_envs, 5))
            out[:, 4] = -1.0  # keep holding the cube, never place it
            return out

    skills["Place"] = Idle()
    cfg = ExecutionConfig(horizon=40, approach="scripted", on_failure="retry", max_retries=1)
    res = try_solve_task(env, skills, cfg)
    assert not bool(res.success.any())
    assert len(res.failures) == 2 * 4  # each env: the first Place and its one retry
    for f in res.failures:
        assert f.operator == "Place" and f.reason == "horizon"
        assert bool(f.state["task"]["grasped"][0].any())  # recorded holding the cube


def test_start_states_collected_in_a_batch_equal_the_solo_ones() -> None:
    cfg = CollectConfig(progress=False)
    batched = collect_start_states(StandInStackEnv(4), "Place", 4, seed=20, config=cfg)
    got = batched.rows(list(range(4)))["standin"]["cube_pos"]  # in the order envs got there
    for k in range(4):  # env k of the batch reset with seed 20 + k, as the solo env does
        solo = collect_start_states(StandInStackEnv(1), "Place", 1, seed=20 + k, config=cfg)
        want = solo.rows([0])["standin"]["cube_pos"]
        assert any(torch.allclose(got[j], want[0], atol=1e-6) for j in range(4)), k


@pytest.fixture(scope="module")
def place_pool() -> StartStatePool:
    return collect_start_states(
        StandInStackEnv(4), "Place", 8, seed=30, config=CollectConfig(progress=False)
    )


def test_skill_env_resets_run_the_primitive_as_a_phase(place_pool) -> None:
    env = StandInStackEnv(N, seed=0)
    se = SkillEnv(env, place_pool, SkillEnvConfig("Place", horizon=5, approach="scripted"))
    se.reset(seed=1)
    assert bool(se.in_primitive.all())  # every reset starts with the carrying primitive
    hold = torch.zeros((N, 5))
    hold[:, 4] = -1.0
    active_steps = torch.zeros(N, dtype=torch.long)
    inactive_steps = torch.zeros(N, dtype=torch.long)
    for _ in range(120):
        r = se.step(hold)
        act = r.info["active"]
        assert not bool((r.terminated | r.truncated)[~act].any())  # no episode ends off-policy
        assert bool((r.reward[~act] == 0).all())
        active_steps += act.long()
        inactive_steps += (~act).long()
    assert bool((active_steps > 0).all()) and bool((inactive_steps > 0).all())
    assert se.policy_steps == int(active_steps.sum())
    assert se.primitive_steps == int(inactive_steps.sum())
    # after its primitive each episode lasts exactly the horizon of policy steps
    assert bool((se.t <= 5).all())


def test_the_primitive_of_a_batched_reset_ends_where_a_solo_one_does(place_pool) -> None:
    cfg = SkillEnvConfig("Place", horizon=200, approach="scripted")
    batch = SkillEnv(StandInStackEnv(N), place_pool, cfg)
    batch.reset_to(list(range(N)))
    still = torch.zeros((N, 5))
    still[:, 4] = -1.0  # envs done with their primitive hold still, the cube in the hand
    for _ in range(100):
        if not bool(batch.in_primitive.any()):
            break
        batch.step(still)
    assert not bool(batch.in_primitive.any())
    for k in range(N):
        solo = SkillEnv(StandInStackEnv(1), place_pool, cfg, approach=ScriptedPrimitive("Place"))
        solo.reset_to([k])  # one env: the primitive runs inside the reset
        torch.testing.assert_close(
            batch.env.step_state().pose[k], solo.env.step_state().pose[0], atol=1e-6, rtol=0
        )


def test_sac_learns_only_from_policy_steps(place_pool) -> None:
    from league_ms.learning.sac import SACConfig, train_sac

    runs = {}
    for cap in (0, 1):
        se = SkillEnv(
            StandInStackEnv(N), place_pool, SkillEnvConfig("Place", 10, approach="scripted")
        )
        cfg = SACConfig(
            hidden=(16, 16),
            learning_starts=48,
            batch_size=16,
            updates_per_step=0.5,
            max_updates_per_step=cap,
        )
        result = train_sac(se, cfg, total_steps=240, progress=False)
        assert result.learner.env_steps == len(result.buffer) == se.policy_steps >= 240
        assert se.primitive_steps > 0
        runs[cap] = result
    # 0.5 updates per policy transition once learning starts (after 48 of ~240)
    assert 0.35 <= runs[0].utd <= 0.5
    # capped at 1 update per step, on larger minibatches: the same ratio, fewer updates
    assert runs[1].utd == pytest.approx(runs[0].utd, abs=0.03)
    assert runs[1].learner.num_updates < runs[0].learner.num_updates
