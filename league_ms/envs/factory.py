"""Building task envs and SkillEnvs: in this process (GPU, or tests), or in CPU worker processes.

On a GPU one SkillEnv over N ManiSkill envs is trained directly (`make_skill_env`); on the CPU
each worker process runs a num_envs=1 SkillEnv inside `SkillGymEnv`, and `make_skill_vec_env`
joins them with `gymnasium.vector.AsyncVectorEnv` through the learners' `GymVectorAdapter`.
"""

from __future__ import annotations

import functools
import importlib
from dataclasses import dataclass, field
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from league_ms.envs import control
from league_ms.envs.base import LeagueTaskEnv
from league_ms.envs.extract import SkillEnvError
from league_ms.envs.skill_env import SkillEnv, SkillEnvConfig
from league_ms.envs.start_pool import StartStateError, StartStatePool
from league_ms.learning.layout import ObservationLayout
from league_ms.learning.vec_env import GymVectorAdapter, make_gym_vector_env


@dataclass
class SkillEnvSpec:
    """Everything a process needs to build a SkillEnv (picklable, for CPU worker processes)."""

    pool: StartStatePool
    """Start states (their task decides the env unless `env_id` is given)."""
    skill: SkillEnvConfig = field(default_factory=SkillEnvConfig)
    env_id: str = "StackAtTarget-v0"
    """Registered gymnasium id of the LeagueTaskEnv."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Extra constructor arguments of the task env (goal, config, ...)."""
    sim_backend: str = "cpu"
    """"cpu" (one env per process) or "physx_cuda" (many envs in one process)."""


def make_task_env(
    env_id: str, num_envs: int = 1, sim_backend: str = "cpu", **kwargs: Any
) -> LeagueTaskEnv:
    """The unwrapped task env for skill training: no observations of its own, no reward, no
    rendering, 5-DoF control (the SkillEnv computes observation, reward and time limit)."""
    importlib.import_module("tasks")  # registers the task envs (also inside worker processes)
    opts: dict[str, Any] = {
        "obs_mode": "none",
        "reward_mode": "none",
        "render_backend": "none",
        "control_mode": control.FIVE_DOF_CONTROL_MODE,
    }
    opts.update(kwargs)
    env = gym.make(env_id, num_envs=num_envs, sim_backend=sim_backend, **opts).unwrapped
    if not isinstance(env, LeagueTaskEnv):
        raise SkillEnvError(f"{env_id} is a {type(env).__name__}, not a LeagueTaskEnv")
    return env


def make_skill_env(spec: SkillEnvSpec, num_envs: int = 1, seed: int = 0) -> SkillEnv:
    """A SkillEnv over a fresh task env (num_envs > 1 needs a GPU sim_backend)."""
    env = make_task_env(spec.env_id, num_envs, spec.sim_backend, **spec.env_kwargs)
    try:
        spec.pool.check_env(env)
    except StartStateError as e:
        env.close()
        raise SkillEnvError(str(e)) from e
    return SkillEnv(env, spec.pool, spec.skill, seed=seed)


class SkillGymEnv(gym.Env):
    """One CPU SkillEnv (num_envs=1) as a numpy `gymnasium.Env`, for AsyncVectorEnv workers.

    Auto-reset is left to the vector env; `info` carries success and R_psi of the step.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, spec: SkillEnvSpec) -> None:
        skill = SkillEnvConfig(**{**spec.skill.__dict__, "autoreset": False})
        self.inner = make_skill_env(
            SkillEnvSpec(spec.pool, skill, spec.env_id, spec.env_kwargs, "cpu"), 1
        )
        d = self.inner.obs_dim
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (d,), np.float32)
        high = np.asarray(skill.action_bound, dtype=np.float32)
        self.action_space = gym.spaces.Box(-high, high, dtype=np.float32)

    @property
    def layout(self) -> ObservationLayout:
        return self.inner.layout

    @property
    def primitive_steps(self) -> int:
        """Transition-primitive steps this worker's SkillEnv took (its resets)."""
        return self.inner.primitive_steps

    def set_pool(self, pool: StartStatePool) -> None:
        """Reset from `pool` from now on (a curriculum round swaps the failure states)."""
        self.inner.set_pool(pool)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(2**31))
        return self.inner.reset(seed)[0].cpu().numpy(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        r = self.inner.step(torch.as_tensor(action, dtype=torch.float32).reshape(1, -1))
        info = {
            "success": bool(r.info["success"][0]),
            "r_psi": float(r.info["r_psi"][0]),
            "instance": int(r.info["instance"][0]),
        }
        return (
            r.obs[0].cpu().numpy(),
            float(r.reward[0]),
            bool(r.terminated[0]),
            bool(r.truncated[0]),
            info,
        )

    def close(self) -> None:
        self.inner.close()


def make_skill_vec_env(
    spec: SkillEnvSpec, workers: int = 2, asynchronous: bool = True
) -> GymVectorAdapter:
    """CPU training env: `workers` processes with one SkillGymEnv each, as a BatchedEnv.

    Workers start with the forkserver method and import the task modules themselves; each gets
    a copy of the pool. `asynchronous=False` runs them in this process (tests, debugging).
    """
    fns = [functools.partial(SkillGymEnv, spec) for _ in range(workers)]
    return make_gym_vector_env(fns, "cpu", asynchronous, "forkserver" if asynchronous else None)
