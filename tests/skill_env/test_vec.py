"""SkillEnv behind the learners' batched-env protocol: directly and through gym vector envs."""

from __future__ import annotations

import torch

from league_ms.envs.factory import SkillEnvSpec, make_skill_vec_env
from league_ms.envs.skill_env import SkillEnv, SkillEnvConfig
from league_ms.learning.replay_buffer import ReplayBuffer
from league_ms.learning.vec_env import BatchedEnv


def test_skill_env_is_a_batched_env_and_tags_instances(task_env, approached_pool):
    se = SkillEnv(task_env, approached_pool)
    assert isinstance(se, BatchedEnv)
    buf = ReplayBuffer(16, se.obs_dim, se.act_dim, operator="Pick")
    se.register_instances(buf)
    assert buf.instances == se.instance_labels
    obs = se.reset(seed=0)
    r = se.step(torch.zeros(1, 5))
    buf.add(
        obs,
        torch.zeros(1, 5),
        r.reward,
        r.info["final_obs"],
        r.terminated.float(),
        r.info["instance"],
    )
    label = str(task_env.ground_operators[int(r.info["ground_op"][0])])
    assert buf.instances[int(buf.instance[0])] == label
    assert label in approached_pool.labels()


def test_gym_vector_workers_follow_the_step_contract(approached_pool):
    spec = SkillEnvSpec(approached_pool, SkillEnvConfig(horizon=3))
    vec = make_skill_vec_env(spec, workers=2, asynchronous=False)
    try:
        obs = vec.reset(seed=0)
        assert obs.shape == (2, vec.obs_dim) and vec.act_dim == 5
        steps = 0
        for steps in range(1, 4):  # noqa: B007
            r = vec.step(torch.zeros(2, 5))
        assert bool(r.truncated.all()) and not bool(r.terminated.any())
        # auto-reset in the same step: final_obs is s_3, obs the next episode's first state
        assert not torch.allclose(r.obs, r.info["final_obs"], atol=1e-3)
        assert r.info["success"].dtype == torch.bool and r.reward.shape == (2,)
        assert bool((r.reward <= 0).all())  # absorbing rewards: R_psi - 1
    finally:
        vec.close()
