"""Run ONE plan step in the synced simulator and record the joint trajectory it took.

The real loop re-perceives before every skill, so unlike `league_ms.league.execution.
try_solve_task` (which runs a whole plan) it executes a single ground operator: the transition
primitive (as the executor configures it), then the skill policy until the operator's effects
hold or the horizon H runs out, and verifies F(x, w) the same way. Everything the arm does in
between is recorded at every control step, the approach included, because the robot must do
all of it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch

from league_ms.league.execution import ExecutionConfig, make_primitives
from league_ms.league.skills import SkillPolicy
from league_ms.real.recording import record_trajectory
from league_ms.real.trajectory import JointTrajectory
from league_ms.symbolic.structs import GroundAtom, GroundOperator


@dataclass(frozen=True, eq=False)
class SkillRun:
    """Outcome of one ground operator in the simulator."""

    operator: GroundOperator
    success: bool
    """Effects hold and (verify="full") no expected atom was lost."""
    reason: str
    """"ok", "horizon" (effects not reached in H steps) or "side_effects"."""
    steps: int
    """Control steps recorded (approach + skill)."""
    policy_steps: int
    trajectory: JointTrajectory
    expected: frozenset[GroundAtom]
    """F(x, w): the symbolic state the operator should produce."""
    reached: frozenset[GroundAtom]
    """The parsed state when the run ended."""


class SimSkillRunner:
    """Runs single ground operators of `env` (num_envs = 1) with the given skill policies."""

    def __init__(
        self,
        env: Any,
        skills: Mapping[str, SkillPolicy],
        config: ExecutionConfig | None = None,
        follow_through: int = 0,
    ) -> None:
        self.env = env.unwrapped
        self.follow_through = follow_through
        """Steps the skill keeps acting after its effects first hold, while they hold
        (`RealLoopConfig.follow_through`); the trajectory ends at the last step they held."""
        if self.env.num_envs != 1:
            raise ValueError(f"SimSkillRunner drives one env, got num_envs={self.env.num_envs}")
        self.skills = dict(skills)
        self.config = config or ExecutionConfig()
        self._primitives = make_primitives(self.config)

    def _approach(self, op: GroundOperator) -> Any:
        return self._primitives.get(self.env, op.name)

    def run(self, op: GroundOperator, **meta: Any) -> SkillRun:
        env, cfg = self.env, self.config
        if op.name not in self.skills:
            raise KeyError(f"no skill policy for {op.name} (have {sorted(self.skills)})")
        skill = self.skills[op.name]
        ids = env.ground_operator_ids(op)
        mask = torch.ones(env.num_envs, dtype=torch.bool, device=env.device)
        before = env.symbolic_state(0)
        expected = op.apply(before)
        held, t = False, 0
        with record_trajectory(env) as rec:
            approach = self._approach(op)
            if approach is not None:
                approach(env, ids, mask)
            skill.reset(env, mask)
            while t < cfg.horizon and not held:
                env.step(skill.act(env, ids, mask).to(env.device))
                t += 1
                held = bool(env.effects_hold(ids)[0])
            reached = env.symbolic_state(0)
            kept = rec.steps
            for _ in range(self.follow_through if held else 0):
                env.step(skill.act(env, ids, mask).to(env.device))
                if not bool(env.effects_hold(ids)[0]):
                    break
                t += 1
                reached, kept = env.symbolic_state(0), rec.steps
            rec.truncate(kept)
        if not held:
            reason = "horizon"
        elif cfg.verify == "full" and not expected <= reached:
            reason = "side_effects"
        else:
            reason = "ok"
        traj = rec.trajectory(operator=str(op), **meta)
        return SkillRun(op, reason == "ok", reason, rec.steps, t, traj, expected, reached)
