"""Skill policies as the task executor sees them: one per lifted operator, batched over envs.

A `SkillPolicy` acts for every env at once; the executor passes a mask of the envs currently
running this skill and ignores the other rows. Ground instances of one lifted operator share one
policy: Pick(cube1, table) and Pick(cube2, target) differ only in the EXTRACT observation.

- `LearnedSkill`: a SAC / PPO learner over EXTRACT(x, op) (league_ms.envs.skill_env).
- `ScriptedSkill`: the privileged waypoint controller of the task (league_ms.envs.scripted);
  stands in for learned skills in tests and is the Symb+MP baseline's skill.
"""

from __future__ import annotations

from typing import Any, Protocol

import torch

from league_ms.envs.base import LeagueTaskEnv
from league_ms.envs.extract import SkillObservation
from league_ms.envs.scripted import ScriptedSkill, _own_ids, scripted_skills  # noqa: F401


class SkillPolicy(Protocol):
    operator: str

    def reset(self, env: LeagueTaskEnv, mask: torch.Tensor) -> None:
        """A new ground operator starts in envs `mask`."""

    def act(self, env: LeagueTaskEnv, op_ids: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """[N, 5] actions; rows outside `mask` are ignored by the caller."""


class LearnedSkill:
    """A trained learner acting on the skill's EXTRACT observation (deterministic by default)."""

    def __init__(
        self, operator: str, learner: Any, full_state: bool = False, deterministic: bool = True
    ) -> None:
        self.operator = operator
        self.learner = learner
        self.full_state = full_state
        self.deterministic = deterministic
        self._extract: dict[int, SkillObservation] = {}

    def observation(self, env: LeagueTaskEnv) -> SkillObservation:
        key = id(env)
        if key not in self._extract:
            self._extract[key] = SkillObservation(env, self.operator, self.full_state)
            obs_dim = getattr(self.learner, "obs_dim", None)
            if obs_dim is not None and obs_dim != self._extract[key].dim:
                raise ValueError(
                    f"skill {self.operator}: learner expects {obs_dim} observation values, "
                    f"{type(env).__name__} gives {self._extract[key].dim}"
                )
        return self._extract[key]

    def reset(self, env: LeagueTaskEnv, mask: torch.Tensor) -> None:
        pass  # the policies are memoryless MLPs

    @torch.no_grad()
    def act(self, env: LeagueTaskEnv, op_ids: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        extract = self.observation(env)
        ids = _own_ids(env, self.operator, op_ids, mask)
        action = self.learner.act(extract(ids), deterministic=self.deterministic)
        return extract.env_action(torch.as_tensor(action, device=env.device), ids)
