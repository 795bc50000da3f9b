"""The batched-env protocol the learners train on, with adapters for CPU and GPU vector envs.

SAC and PPO see one interface whatever runs underneath: N environments stepped together, torch
tensors in and out with a leading num_envs dimension on `env.device`, same-step auto-reset, and
the true next observation of every env in `info["final_obs"]`. Two adapters provide it:

* `GymVectorAdapter` over `gymnasium.vector.AsyncVectorEnv` / `SyncVectorEnv` (CPU simulation,
  one process per env; numpy <-> torch at the boundary);
* `ManiSkillVectorAdapter` over ManiSkill's `ManiSkillVectorEnv` (GPU simulation, already torch).

The toy problems in `toy_envs` implement the protocol directly; the SkillEnv is wrapped by either
adapter depending on the backend.

Step contract (what the learners rely on):
    obs, reward, terminated, truncated, info = env.step(action)       # action [N, act_dim]
    obs        [N, obs_dim] float   observation after the step; for done envs, after reset
    reward     [N] float
    terminated [N] bool             episode ended in a terminal state (no bootstrap)
    truncated  [N] bool             episode ended by a time limit (bootstrap from final_obs)
    info["final_obs"] [N, obs_dim]  s_{t+1} for every env (== obs where not done)
    info["success"]   [N] bool      task success at s_{t+1} (before any reset)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
import torch


class VecEnvError(RuntimeError):
    """A wrapped vector env does not satisfy the batched-env contract (names what is off)."""


class StepResult(NamedTuple):
    obs: torch.Tensor
    reward: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor
    info: dict[str, Any]


@runtime_checkable
class BatchedEnv(Protocol):
    """N environments stepped together; see the module docstring for the step contract."""

    num_envs: int
    obs_dim: int
    act_dim: int
    device: torch.device
    action_low: torch.Tensor
    """[act_dim] lower action bound on `device`."""
    action_high: torch.Tensor

    def reset(self, seed: int | None = None) -> torch.Tensor: ...

    def step(self, action: torch.Tensor) -> StepResult: ...

    def close(self) -> None: ...


@runtime_checkable
class StatefulEnv(Protocol):
    """An env whose full state (incl. its RNG) can be saved, for bit-exact training resumes."""

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...


def _box_dim(space: Any, what: str) -> int:
    shape = getattr(space, "shape", None)
    if shape is None or len(shape) != 1:
        raise VecEnvError(
            f"{what} space must be a flat Box of shape (d,), got {space!r}; "
            "flatten dict observations before wrapping"
        )
    return int(shape[0])


class GymVectorAdapter:
    """A gymnasium vector env (numpy, CPU workers) as a `BatchedEnv` (torch on `device`).

    The env must auto-reset in SAME_STEP mode, so that `final_obs` comes with the transition
    that ended the episode; `make_gym_vector_env` builds one that way.
    """

    def __init__(self, vec_env: Any, device: str | torch.device = "cpu") -> None:
        import gymnasium as gym

        mode = vec_env.metadata.get("autoreset_mode")
        if mode != gym.vector.AutoresetMode.SAME_STEP:
            raise VecEnvError(
                f"{type(vec_env).__name__} uses autoreset_mode={mode}; construct it with "
                "autoreset_mode=gymnasium.vector.AutoresetMode.SAME_STEP (make_gym_vector_env does)"
            )
        self.env = vec_env
        self.num_envs = int(vec_env.num_envs)
        self.obs_dim = _box_dim(vec_env.single_observation_space, "observation")
        self.act_dim = _box_dim(vec_env.single_action_space, "action")
        self.device = torch.device(device)
        space = vec_env.single_action_space
        self.action_low = torch.as_tensor(space.low, dtype=torch.float32, device=self.device)
        self.action_high = torch.as_tensor(space.high, dtype=torch.float32, device=self.device)

    def _tensor(self, x: Any, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        return torch.as_tensor(np.asarray(x), dtype=dtype, device=self.device)

    def reset(self, seed: int | None = None) -> torch.Tensor:
        obs, _ = self.env.reset(seed=seed)
        return self._tensor(obs)

    def step(self, action: torch.Tensor) -> StepResult:
        act = action.detach().to("cpu", torch.float32).numpy()
        obs_np, rew, term, trunc, info = self.env.step(act)
        obs = self._tensor(obs_np)
        final_obs = obs.clone()
        success = np.zeros(self.num_envs, dtype=bool)
        if "success" in info:
            success = np.asarray(info["success"], dtype=bool) & info.get("_success", True)
        done_mask = info.get("_final_obs")
        if done_mask is not None:
            final_info = info.get("final_info", {})
            fin_success = np.asarray(final_info.get("success", success), dtype=bool)
            fin_success = fin_success & final_info.get("_success", "success" in final_info)
            for i in np.flatnonzero(done_mask):
                final_obs[i] = self._tensor(info["final_obs"][i])
            success = np.where(done_mask, fin_success, success)
        return StepResult(
            obs,
            self._tensor(rew),
            self._tensor(term, torch.bool),
            self._tensor(trunc, torch.bool),
            {"final_obs": final_obs, "success": self._tensor(success, torch.bool), "raw": info},
        )

    def close(self) -> None:
        self.env.close()


def make_gym_vector_env(
    env_fns: Sequence[Callable[[], Any]],
    device: str | torch.device = "cpu",
    asynchronous: bool = True,
    context: str | None = None,
) -> GymVectorAdapter:
    """CPU parallelism: one worker process per env (`AsyncVectorEnv`), or in-process (`Sync`).

    For ManiSkill CPU envs pass `context="forkserver"` and import task modules inside the thunks.
    """
    import gymnasium as gym

    mode = gym.vector.AutoresetMode.SAME_STEP
    if asynchronous:
        vec = gym.vector.AsyncVectorEnv(list(env_fns), context=context, autoreset_mode=mode)
    else:
        vec = gym.vector.SyncVectorEnv(list(env_fns), autoreset_mode=mode)
    return GymVectorAdapter(vec, device)


class ManiSkillVectorAdapter:
    """ManiSkill's `ManiSkillVectorEnv` (GPU or single CPU env, torch already) as a `BatchedEnv`.

    ManiSkill already auto-resets in the same step; the adapter renames `final_observation`
    to `final_obs`, takes done envs' success from `final_info`, and makes every output a tensor
    of the documented shape (a single CPU env can return Python bools).
    """

    def __init__(self, vec_env: Any) -> None:
        if not getattr(vec_env, "auto_reset", True):
            raise VecEnvError("ManiSkillVectorEnv must be created with auto_reset=True")
        self.env = vec_env
        self.num_envs = int(vec_env.num_envs)
        self.obs_dim = _box_dim(vec_env.single_observation_space, "observation")
        self.act_dim = _box_dim(vec_env.single_action_space, "action")
        self.device = torch.device(vec_env.device)
        space = vec_env.single_action_space
        self.action_low = torch.as_tensor(space.low, dtype=torch.float32, device=self.device)
        self.action_high = torch.as_tensor(space.high, dtype=torch.float32, device=self.device)

    def _flag(self, x: Any) -> torch.Tensor:
        return torch.as_tensor(x, device=self.device).to(torch.bool).reshape(self.num_envs)

    def reset(self, seed: int | None = None) -> torch.Tensor:
        obs, _ = self.env.reset(seed=seed)
        return self._obs(obs)

    def _obs(self, obs: Any) -> torch.Tensor:
        if not isinstance(obs, torch.Tensor):
            raise VecEnvError(
                f"ManiSkill observation is a {type(obs).__name__}; use obs_mode='state' (flat)"
            )
        return obs.to(torch.float32).reshape(self.num_envs, self.obs_dim)

    def step(self, action: torch.Tensor) -> StepResult:
        obs, rew, term, trunc, info = self.env.step(action.to(self.device))
        obs = self._obs(obs)
        term, trunc = self._flag(term), self._flag(trunc)
        zeros = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        success = self._flag(info["success"]) if "success" in info else zeros
        final_obs = obs
        if "final_observation" in info:
            done = self._flag(info["_final_observation"])
            final_obs = torch.where(done[:, None], self._obs(info["final_observation"]), obs)
            fin = info.get("final_info", {})
            fin_success = self._flag(fin["success"]) if "success" in fin else zeros
            success = torch.where(done, fin_success, success)
        reward = torch.as_tensor(rew, device=self.device, dtype=torch.float32).reshape(
            self.num_envs
        )
        return StepResult(
            obs, reward, term, trunc, {"final_obs": final_obs, "success": success, "raw": info}
        )

    def close(self) -> None:
        self.env.close()


def make_maniskill_vector_env(
    env_id: str, num_envs: int, **env_kwargs: Any
) -> ManiSkillVectorAdapter:
    """`gym.make(env_id, num_envs=...)` -> `ManiSkillVectorEnv` -> adapter (GPU batching)."""
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401  (registers the ManiSkill tasks)
    from mani_skill.vector.wrappers.gymnasium import ManiSkillVectorEnv

    env_kwargs.setdefault("obs_mode", "state")
    env = gym.make(env_id, num_envs=num_envs, **env_kwargs)
    return ManiSkillVectorAdapter(ManiSkillVectorEnv(env, auto_reset=True))


def scale_action(action: torch.Tensor, low: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """Map a policy action in [-1, 1] onto the env's box [low, high]."""
    return low + 0.5 * (action + 1.0) * (high - low)
