"""One batched plan runner: per-env plans and cursors, transition primitives as per-env phases.

Every env of a batched task env carries its own plan (a list of ground operators) and a cursor
into it. An env at the start of a stage runs the transition primitive of the stage's operator
(if it has one) and then the operator's skill; envs in their primitive phase take primitive
actions while the others take their skills' actions, in the same `env.step`, so no env waits
for another and an env's trajectory does not depend on what the rest of the batch does.

    runner = PlanRunner(env, skills, primitives, horizon=60)
    runner.load(plans)                       # one plan per env (empty: nothing to do)
    while runner.running.any():
        ends = runner.step()                 # starts, one env.step, ends
        for e in ends:                       # the caller decides what follows a stage
            runner.advance(e.env) | runner.stop(e.env) | runner.restart(e.env, plan)

A stage ends when its skill's effects hold, or after `horizon` skill steps. `on_start(idx, ops)`
is called for the envs about to start a stage, before their primitive moves them (so the start
state can be recorded or the env stopped). Steps are counted per env: `policy_steps` (skill
phase) and `primitive_steps`; finished or idle envs cost nothing.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import torch

from league_ms.envs import control
from league_ms.symbolic.structs import GroundOperator

IDLE, START, PRIMITIVE, SKILL = 0, 1, 2, 3
"""Per-env phase: no stage (done or stopped), about to start one, in its primitive, in its
skill."""


@dataclass
class StageEnd:
    """One stage that ended this step."""

    env: int
    stage: int
    """Index of the operator in the env's plan."""
    op: GroundOperator
    effects: bool
    """The operator's effects hold (else the skill ran out of its horizon)."""
    steps: int
    """Skill steps the stage took."""
    reward: float
    """R_psi at the end, in [0, 1]."""
    primitive_reached: bool
    """The stage's transition primitive ended at its goal (True if it had none)."""


class PlanRunner:
    """Runs per-env plans on a batched task env (see the module docstring)."""

    def __init__(
        self,
        env: Any,
        skills: Mapping[str, Any],
        primitives: Any | None = None,
        horizon: int = 60,
        on_start: Callable[[torch.Tensor, list[GroundOperator]], None] | None = None,
        stepper: Any | None = None,
    ) -> None:
        self.env = env.unwrapped if hasattr(env, "unwrapped") else env
        self.stepper = stepper if stepper is not None else env
        """What `step` is called on (a wrapper such as a video recorder, else the env)."""
        self.skills = skills
        self.primitives = primitives
        self.horizon = horizon
        self.on_start = on_start
        n, dev = self.env.num_envs, self.env.device
        self.plans: list[list[GroundOperator]] = [[] for _ in range(n)]
        self.cursor = [0] * n
        self.phase = torch.full((n,), IDLE, dtype=torch.long, device=dev)
        self.op_ids = torch.zeros(n, dtype=torch.long, device=dev)
        self.t = torch.zeros(n, dtype=torch.long, device=dev)
        """Skill steps of each env's current stage."""
        self.reached = torch.ones(n, dtype=torch.bool, device=dev)
        """Whether each env's current stage's primitive ended at its goal."""
        self.policy_steps = torch.zeros(n, dtype=torch.long, device=dev)
        self.primitive_steps = torch.zeros(n, dtype=torch.long, device=dev)
        self.last_info: dict = {}

    # -------------------------------------------------------------------------- control
    def load(self, plans: Sequence[list[GroundOperator]], mask: torch.Tensor | None = None) -> None:
        """Give envs (of `mask`, default all) new plans from their first operator."""
        n = self.env.num_envs
        if len(plans) != n:
            raise ValueError(f"PlanRunner.load: {len(plans)} plans for {n} envs")
        for i in range(n):
            if mask is None or bool(mask[i]):
                self.plans[i] = list(plans[i])
                self.cursor[i] = 0
                self.phase[i] = START if plans[i] else IDLE

    @property
    def running(self) -> torch.Tensor:
        """bool [N]: envs with a stage to run."""
        return self.phase != IDLE

    def advance(self, i: int) -> None:
        """Env i goes on to its plan's next operator (or finishes)."""
        self.cursor[i] += 1
        self.phase[i] = START if self.cursor[i] < len(self.plans[i]) else IDLE

    def stop(self, i: int) -> None:
        """Env i runs nothing more."""
        self.phase[i] = IDLE

    def restart(self, i: int, plan: list[GroundOperator] | None = None) -> None:
        """Env i starts its current stage again, or `plan` from its first operator."""
        if plan is not None:
            self.plans[i], self.cursor[i] = list(plan), 0
        self.phase[i] = START if self.cursor[i] < len(self.plans[i]) else IDLE

    def current(self, i: int) -> GroundOperator:
        return self.plans[i][self.cursor[i]]

    # -------------------------------------------------------------------------- one step
    def _start_stages(self) -> None:
        env = self.env
        starting = self.phase == START
        if not bool(starting.any()):
            return
        idx = starting.nonzero()[:, 0]
        for i in idx.tolist():
            self.op_ids[i] = env.ground_operator_index[self.current(i)]
        if self.on_start is not None:
            self.on_start(idx, [self.current(i) for i in idx.tolist()])
            starting = self.phase == START  # the hook may have stopped some
            if not bool(starting.any()):
                return
        self.t[starting] = 0
        self.reached[starting] = True
        in_primitive = torch.zeros_like(starting)
        if self.primitives is not None:
            in_primitive = self.primitives.begin(env, self.op_ids, starting)
            # a primitive may end inside begin (nothing to do); those envs go to their skill
            in_primitive &= self.primitives.active(env)
        self.phase[starting & in_primitive] = PRIMITIVE
        self._begin_skills(starting & ~in_primitive)

    def _begin_skills(self, mask: torch.Tensor) -> None:
        if not bool(mask.any()):
            return
        self.phase[mask] = SKILL
        for _, name, group in self.env.op_tables.groups(self.op_ids, mask):
            self.skills[name].reset(self.env, group)

    def step(self) -> list[StageEnd]:
        """Start pending stages, step every env once, end the stages that are done."""
        env = self.env
        self._start_stages()
        if not bool(self.running.any()):
            return []
        n, dev = env.num_envs, env.device
        action = torch.zeros((n, control.ACTION_DIM), device=dev)
        action[:, 4] = env.gripper_hold_action()
        skill = self.phase == SKILL
        for _, name, group in env.op_tables.groups(self.op_ids, skill):
            action = torch.where(
                group[:, None], self.skills[name].act(env, self.op_ids, group).to(dev), action
            )
        in_primitive = self.phase == PRIMITIVE
        if self.primitives is not None and bool(in_primitive.any()):
            action = self.primitives.act(env, action)
        self.last_info = self.stepper.step(action)[-1]
        self.policy_steps += skill.long()
        self.primitive_steps += in_primitive.long()
        self.t += skill.long()
        if self.primitives is not None and bool(in_primitive.any()):
            ended, reached = self.primitives.after_step(env)
            ended &= in_primitive
            self.reached = torch.where(ended, reached, self.reached)
            self._begin_skills(ended)
        if not bool(skill.any()):
            return []
        atoms = env.current_atoms()
        held = env.op_tables.effects_hold(self.op_ids, atoms) & skill
        done = held | (skill & (self.t >= self.horizon))
        if not bool(done.any()):
            return []
        reward = env.operator_reward(self.op_ids, atoms=atoms)
        ends = []
        for i in done.nonzero()[:, 0].tolist():
            ends.append(
                StageEnd(
                    i,
                    self.cursor[i],
                    self.current(i),
                    bool(held[i]),
                    int(self.t[i]),
                    float(reward[i]),
                    bool(self.reached[i]),
                )
            )
            self.phase[i] = IDLE  # until the caller advances, stops or restarts it
        return ends

    def run(self, on_end: Callable[[StageEnd], None] | None = None) -> None:
        """Step until no env runs; by default a stage that ends goes on to the next operator
        when its effects hold and stops its env otherwise (`on_end` decides instead)."""
        while bool(self.running.any()):
            for e in self.step():
                if on_end is not None:
                    on_end(e)
                elif e.effects:
                    self.advance(e.env)
                else:
                    self.stop(e.env)
