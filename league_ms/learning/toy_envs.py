"""Small continuous-control problems with no simulator, batched in torch, for learner tests.

`PointReach` is a reach-to-goal task shaped like a LEAGUE skill: the observation is
[agent state | goal], the reward is the Pick-style 1 - tanh(k * distance) in [0, 1], and
success means being within `success_radius` of the goal when the episode ends at the horizon
(optionally the episode terminates as soon as the goal is reached).
It runs thousands of envs per millisecond on a CPU, so SAC and PPO tests measure the learners,
not a physics engine. With `inertia=True` the agent is a damped point mass driven by forces
(velocity in the observation), a harder credit-assignment problem.

`PointReachGym` wraps one PointReach as a numpy `gymnasium.Env`, to exercise the
AsyncVectorEnv adapter exactly the way SkillEnv workers are used on CPU.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from league_ms.learning.vec_env import StepResult


@dataclass
class PointReachConfig:
    """A batched point reaching a random goal in the box [-1, 1]^dim."""

    num_envs: int = 16
    """Number of environments stepped together."""
    dim: int = 2
    """Dimension of the position space."""
    horizon: int = 50
    """Steps before an episode is truncated."""
    max_step: float = 0.1
    """Displacement per step at |action| = 1 (or force scale with inertia)."""
    success_radius: float = 0.05
    """The goal counts as reached within this distance; the episode then terminates."""
    reward_sharpness: float = 5.0
    """k in the reward 1 - tanh(k * distance)."""
    inertia: bool = False
    """Double integrator: actions are forces, velocity is part of the state and observation."""
    damping: float = 0.2
    """Fraction of velocity lost per step when `inertia` is on."""
    terminate_on_success: bool = False
    """End the episode when the goal is reached. Off by default: with a dense reward in [0, 1],
    ending the episode forfeits the reward of staying near the goal, so a learner prefers to
    hover just outside the radius; with it off, success is judged at the end of the episode."""
    autoreset: bool = True
    """Reset finished envs in the same step (the batched-env contract); off for the gym wrapper."""
    device: str = "cpu"
    """Where the state tensors live."""


class PointReach:
    """A `BatchedEnv` (and `StatefulEnv`): see `PointReachConfig`."""

    def __init__(self, cfg: PointReachConfig | None = None, seed: int = 0) -> None:
        self.cfg = cfg or PointReachConfig()
        c = self.cfg
        self.num_envs = c.num_envs
        self.device = torch.device(c.device)
        self.act_dim = c.dim
        self.obs_dim = (3 if c.inertia else 2) * c.dim
        self.action_low = -torch.ones(c.dim, device=self.device)
        self.action_high = torch.ones(c.dim, device=self.device)
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(seed)
        n = c.num_envs
        self.pos = torch.zeros(n, c.dim, device=self.device)
        self.vel = torch.zeros(n, c.dim, device=self.device)
        self.goal = torch.zeros(n, c.dim, device=self.device)
        self.t = torch.zeros(n, dtype=torch.long, device=self.device)
        self._reset_idx(torch.ones(n, dtype=torch.bool, device=self.device))

    def _uniform(self, n: int) -> torch.Tensor:
        u = torch.rand(n, self.cfg.dim, generator=self.generator, device=self.device)
        return 2.0 * u - 1.0

    def _reset_idx(self, mask: torch.Tensor) -> None:
        n = self.num_envs
        # Sample for all envs and select, so the RNG stream does not depend on how many reset.
        pos, goal = self._uniform(n), self._uniform(n)
        m = mask[:, None]
        self.pos = torch.where(m, pos, self.pos)
        self.goal = torch.where(m, goal, self.goal)
        self.vel = torch.where(m, torch.zeros_like(self.vel), self.vel)
        self.t = torch.where(mask, torch.zeros_like(self.t), self.t)

    def _obs(self) -> torch.Tensor:
        parts = [self.pos, self.vel, self.goal] if self.cfg.inertia else [self.pos, self.goal]
        return torch.cat(parts, dim=-1)

    def distance(self) -> torch.Tensor:
        return torch.linalg.vector_norm(self.goal - self.pos, dim=-1)

    def reset(self, seed: int | None = None) -> torch.Tensor:
        if seed is not None:
            self.generator.manual_seed(seed)
        self._reset_idx(torch.ones(self.num_envs, dtype=torch.bool, device=self.device))
        return self._obs()

    def step(self, action: torch.Tensor) -> StepResult:
        c = self.cfg
        a = action.to(self.device, torch.float32).clamp(-1.0, 1.0)
        if c.inertia:
            self.vel = (1.0 - c.damping) * self.vel + c.max_step * a
            self.pos = (self.pos + self.vel).clamp(-1.0, 1.0)
        else:
            self.pos = (self.pos + c.max_step * a).clamp(-1.0, 1.0)
        self.t = self.t + 1
        d = self.distance()
        reward = 1.0 - torch.tanh(c.reward_sharpness * d)
        success = d < c.success_radius
        terminated = success if c.terminate_on_success else torch.zeros_like(success)
        truncated = (self.t >= c.horizon) & ~terminated
        final_obs = self._obs()
        done = terminated | truncated
        if c.autoreset:
            self._reset_idx(done)
            obs = self._obs()
        else:
            obs = final_obs
        return StepResult(
            obs, reward, terminated, truncated, {"final_obs": final_obs, "success": success}
        )

    def close(self) -> None:
        pass

    def state_dict(self) -> dict[str, Any]:
        return {
            "pos": self.pos.clone(),
            "vel": self.vel.clone(),
            "goal": self.goal.clone(),
            "t": self.t.clone(),
            "generator": self.generator.get_state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.pos = state["pos"].to(self.device)
        self.vel = state["vel"].to(self.device)
        self.goal = state["goal"].to(self.device)
        self.t = state["t"].to(self.device)
        self.generator.set_state(state["generator"].cpu())

    def greedy_action(self) -> torch.Tensor:
        """The obvious controller (head for the goal); a reference for what "solved" means."""
        return ((self.goal - self.pos) / self.cfg.max_step).clamp(-1.0, 1.0)


class PointReachGym(gym.Env):
    """One PointReach as a numpy `gymnasium.Env` (the vector env, not the toy, auto-resets)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, cfg: PointReachConfig | None = None) -> None:
        base = cfg or PointReachConfig()
        self.inner = PointReach(
            PointReachConfig(
                **{**base.__dict__, "num_envs": 1, "autoreset": False, "device": "cpu"}
            )
        )
        d = self.inner.obs_dim
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (d,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self.inner.act_dim,), np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(2**31))
        return self.inner.reset(seed)[0].numpy(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        r = self.inner.step(torch.as_tensor(action, dtype=torch.float32).reshape(1, -1))
        return (
            r.obs[0].numpy(),
            float(r.reward[0]),
            bool(r.terminated[0]),
            bool(r.truncated[0]),
            {"success": bool(r.info["success"][0])},
        )
