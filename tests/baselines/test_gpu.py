"""GPU tier: the plan-free baselines over many ManiSkill envs in one process (physx_cuda).

The CPU tests run num_envs=1; these check the batched paths (partial resets, ladder rows put
into some envs only, decisions of envs whose primitives end at different steps).
"""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from league_ms.baselines.config import CRLConfig
from league_ms.baselines.crl import ReverseCurriculum, record_ladder
from league_ms.baselines.flat_env import FlatTaskEnv, evaluate_flat
from league_ms.envs.factory import make_task_env
from league_ms.methods import method_runner
from tests.baselines.test_methods import TINY, make_run

pytestmark = pytest.mark.gpu


@pytest.fixture(scope="module")
def gpu_env():
    env = make_task_env("StackAtTarget-v0", num_envs=8, sim_backend="physx_cuda")
    yield env
    env.close()


def test_batched_flat_env_resets_finished_envs_only(gpu_env) -> None:
    flat = FlatTaskEnv(gpu_env, steps_per_stage=2)
    obs = flat.reset(0)
    assert obs.shape == (8, flat.obs_dim) and obs.device.type == "cuda"
    limits = flat.limit.clone()  # 2 x (4 or 6) stages: 8 or 12 steps
    for t in range(1, int(limits.max()) + 1):
        # standing still completes nothing: each env truncates exactly at its own limit, and
        # its next episode (limit >= 8 from its reset) ends after this loop
        r = flat.step(torch.zeros(8, 5, device="cuda"))
        assert torch.equal(r.info["done"], limits == t)
    ev = evaluate_flat(flat, lambda o: torch.zeros(o.shape[0], 5, device="cuda"), "train", 12, 7)
    assert len(ev.progress) == 12 and all(0.0 <= p <= 1.0 for p in ev.progress)


def test_ladder_rows_go_into_the_reset_envs(gpu_env) -> None:
    ladder, _ = record_ladder(gpu_env, episodes=8, seed=0, horizon=150)
    assert ladder.rungs >= 4 and bool((ladder.remaining == 1).any())
    cur = ReverseCurriculum(CRLConfig(replay_prob=0.0))
    cur.ladder = ladder
    flat = FlatTaskEnv(gpu_env, steps_per_stage=50, sampler=cur.sampler)
    flat.reset(3)
    left = gpu_env.plan_len - gpu_env.plan_stage
    assert bool((left == 1).all()) and bool((flat.tag == 1).all())


@pytest.mark.parametrize("method", ["sac", "crl", "hrl"])
def test_flat_methods_run_batched(tmp_path, method) -> None:
    cfg = replace(TINY, sim_backend="gpu", num_envs=8)
    cfg = replace(cfg, curriculum=replace(cfg.curriculum, budget_steps=4000, train_steps=400))
    cfg, run = make_run(tmp_path, method, cfg)
    state = method_runner(method)(cfg, run, resume=False, progress=False)
    assert state.env_steps >= 400 and state.round >= 1
    evals = [r for r in run.metrics() if r["kind"] == "eval"]
    assert evals and evals[-1]["episodes"] == 1
