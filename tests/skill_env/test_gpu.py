"""GPU tier: the same SkillEnv over many ManiSkill envs in one process (physx_cuda)."""

from __future__ import annotations

import pytest
import torch

from league_ms.envs.factory import make_task_env
from league_ms.envs.skill_env import SkillEnv, SkillEnvConfig
from league_ms.envs.start_pool import CollectConfig, collect_start_states

pytestmark = pytest.mark.gpu


@pytest.fixture(scope="module")
def gpu_env():
    env = make_task_env("StackAtTarget-v0", num_envs=8, sim_backend="physx_cuda")
    yield env
    env.close()


def test_batched_pool_collection_and_partial_resets_on_gpu(gpu_env):
    pool = collect_start_states(gpu_env, "Pick", 16, seed=0, config=CollectConfig(progress=False))
    assert len(pool) == 16
    se = SkillEnv(gpu_env, pool, SkillEnvConfig(horizon=4, approach="scripted"), seed=0)
    obs = se.reset(seed=0)
    assert obs.shape == (8, se.obs_dim) and obs.device.type == "cuda"
    assert bool(se.approach_reached.all())
    # rows 0..7 restored into envs 7..0: each env's observation is its row's own start state
    rows = torch.arange(8)
    want = torch.stack([se.reset_to([int(r)], torch.tensor([0]))[0] for r in rows])
    got = se.reset_to(rows.flip(0))
    assert torch.allclose(got, want.flip(0), atol=1e-4)
    g = torch.Generator(device="cuda").manual_seed(0)
    for _ in range(4):
        r = se.step(torch.rand(8, 5, device="cuda", generator=g) * 2 - 1)
        r_psi = r.info["r_psi"]
        assert r_psi.shape == (8,) and bool(((r_psi >= 0) & (r_psi <= 1)).all())
    assert bool((r.truncated | r.terminated).all())  # horizon 4: every env ended by now
    assert bool((se.t == 0).all())
