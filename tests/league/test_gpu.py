"""GPU (physx_cuda) checks of the batched loop: the six tasks at N = 16, Alg. 2 at N = 32 with
plans of different lengths, one curriculum round at N = 16 without a GPU-memory leak, and
SkillEnv throughput at N = 256 (written to $GPU_CHECK_OUT/skill_env_gpu.json when set).

Skipped without CUDA (tests/conftest.py); `scripts/gpu_check.sh` runs them and fails on a skip.
The motion stack is not on the bundled GPU machine, so everything here uses scripted primitives.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import replace
from pathlib import Path

import pytest
import torch

import tasks  # noqa: F401  (registers the envs)
from league_ms.envs import control
from league_ms.envs.factory import make_task_env
from league_ms.envs.skill_env import SkillEnv, SkillEnvConfig
from league_ms.envs.start_pool import CollectConfig, collect_start_states
from league_ms.league.execution import ExecutionConfig, try_solve_task
from league_ms.league.skills import scripted_skills

pytestmark = pytest.mark.gpu

TASKS = (
    "StackAtTarget-v0",
    "PegInHole-v0",
    "StowHammer-v0",
    "MakeCoffee-v0",
    "StackThreeAtTarget-v0",
    "StowObject-v0",
)
SCRIPTED = ExecutionConfig(horizon=250, approach="scripted")


@pytest.mark.parametrize("env_id", TASKS)
def test_each_task_steps_resets_partially_restores_a_subset_and_runs_its_plans(env_id) -> None:
    n = 16
    env = make_task_env(env_id, num_envs=n, sim_backend="physx_cuda")
    try:
        env.reset(seed=list(range(n)))
        for _ in range(3):
            env.step(torch.zeros((n, control.ACTION_DIM), device=env.device))
        # a partial reset keeps the other envs' controller targets
        arm = control.arm_target_pose(env.agent).raw_pose.clone()
        grip = control.gripper_target_qpos(env.agent).clone()
        idx = torch.tensor([1, 5], device=env.device)
        env.reset(options={"env_idx": idx})
        keep = torch.ones(n, dtype=torch.bool, device=env.device)
        keep[idx] = False
        torch.testing.assert_close(control.arm_target_pose(env.agent).raw_pose[keep], arm[keep])
        torch.testing.assert_close(control.gripper_target_qpos(env.agent)[keep], grip[keep])
        # restoring a subset writes those envs and leaves the others where they are
        subset = torch.tensor([2, 3], device=env.device)
        saved = env.get_state_dict(subset)
        tcp_saved = env.step_state().tcp[subset].clone()
        for _ in range(3):
            env.step(torch.full((n, control.ACTION_DIM), 0.3, device=env.device))
        moved = env.step_state().tcp.clone()
        env.set_state_dict(saved, subset)
        now = env.step_state().tcp
        rest = ~torch.isin(torch.arange(n, device=env.device), subset)
        torch.testing.assert_close(now[rest], moved[rest])
        torch.testing.assert_close(now[subset], tcp_saved, atol=1e-4, rtol=0)
        assert not torch.allclose(tcp_saved, moved[subset], atol=1e-3)
        # every env runs its own oracle plan with the scripted skills and primitives
        env.reset(seed=list(range(100, 100 + n)))
        res = try_solve_task(env, scripted_skills(env), SCRIPTED)
        assert res.env_steps == res.policy_steps + res.primitive_steps
        assert float(res.success.float().mean()) >= 0.75, (env_id, res.success.tolist())
    finally:
        env.close()


def test_alg2_with_plans_of_different_lengths_and_a_mask_at_n32() -> None:
    n = 32
    env = make_task_env("StackAtTarget-v0", num_envs=n, sim_backend="physx_cuda")
    try:
        env.reset(seed=list(range(n)))
        res = try_solve_task(env, scripted_skills(env), SCRIPTED)
        lengths = {len(p) for p in res.plans}
        assert lengths >= {4, 6}, lengths  # cube2 starts on the target in some envs
        assert float(res.success.float().mean()) >= 0.8
        per_env = {}
        for a in res.attempts:
            per_env[a.env_idx] = per_env.get(a.env_idx, 0) + a.steps
        assert res.policy_steps == sum(per_env.values())
        env.reset(seed=list(range(n)))
        before = env.step_state().pose.clone()
        mask = torch.arange(n, device=env.device) < 8
        part = try_solve_task(env, scripted_skills(env), SCRIPTED, mask=mask)
        assert all(not p for p in part.plans[8:])
        torch.testing.assert_close(env.step_state().pose[8:], before[8:], atol=2e-3, rtol=0)
    finally:
        env.close()


def test_a_curriculum_round_at_n16_does_not_leak_gpu_memory(tmp_path) -> None:
    from league_ms.config import dump_config
    from league_ms.league.config import CurriculumConfig, EvalConfig, LeagueConfig
    from league_ms.league.curriculum import run_curriculum
    from league_ms.league.runs import RunDir
    from league_ms.learning.sac import SACConfig

    base = LeagueConfig(
        task="StackAtTarget-v0",
        sim_backend="gpu",
        num_envs=16,
        execution=ExecutionConfig(horizon=20, approach="scripted"),
        curriculum=CurriculumConfig(
            episodes_per_round=16, train_steps=16 * 40, max_rounds=1, scripted=("Place",)
        ),
        sac=SACConfig(hidden=(64, 64), learning_starts=64, batch_size=64, max_updates_per_step=4),
        eval=EvalConfig(episodes=16, every_rounds=1),
    )
    run = RunDir.create(tmp_path, base.task, "league", 0, dump_config(base))
    run_curriculum(base, run, progress=False)
    torch.cuda.synchronize()
    after_one = torch.cuda.memory_allocated()
    more = replace(base, curriculum=replace(base.curriculum, max_rounds=3))
    state = run_curriculum(more, run, resume=True, progress=False)
    torch.cuda.synchronize()
    grown = torch.cuda.memory_allocated() - after_one
    rounds = [r for r in run.metrics() if r["kind"] == "round"]
    assert [r["round"] for r in rounds] == [1, 2, 3] and state.round == 3
    assert rounds[0]["episodes"] == 16  # episodes_per_round, not a multiple of the batch
    assert set(rounds[-1]["steps_by_kind"]) >= {"execution_policy", "training_policy"}
    assert grown < 64 * 2**20, f"GPU memory grew {grown / 2**20:.1f} MiB over two rounds"


def test_skill_env_throughput_at_n256() -> None:
    n = 256
    env = make_task_env("StackAtTarget-v0", num_envs=n, sim_backend="physx_cuda")
    try:
        pool = collect_start_states(env, "Pick", n, seed=0, config=CollectConfig(progress=False))
        se = SkillEnv(env, pool, SkillEnvConfig("Pick", horizon=50, approach="scripted"))
        se.reset(seed=0)
        action = torch.zeros((n, control.ACTION_DIM), device=env.device)
        for _ in range(5):  # warm-up
            se.step(action)
        torch.cuda.synchronize()
        t0, p0 = time.perf_counter(), se.policy_steps + se.primitive_steps
        steps = 60
        for _ in range(steps):
            se.step(action)
        torch.cuda.synchronize()
        seconds = time.perf_counter() - t0
        env_steps = se.policy_steps + se.primitive_steps - p0
        assert env_steps == n * steps
        record = {
            "num_envs": n,
            "batched_steps_per_s": steps / seconds,
            "env_steps_per_s": env_steps / seconds,
            "policy_fraction": se.policy_steps / max(se.policy_steps + se.primitive_steps, 1),
            "device": torch.cuda.get_device_name(0),
        }
        out = os.environ.get("GPU_CHECK_OUT")
        if out:
            Path(out).mkdir(parents=True, exist_ok=True)
            (Path(out) / "skill_env_gpu.json").write_text(json.dumps(record, indent=1))
        assert record["env_steps_per_s"] > 0
    finally:
        env.close()
