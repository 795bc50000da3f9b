"""Transition primitives (paper Sec. III-B): run the primitive a task declares for an operator.

The task says where each operator's primitive ends (`@transition`, league_ms.envs.transitions):
the TCP 0.04 m from the object of interest (approach), or the held object 0.04 m from its
placement position (carry). This module moves the robot there and reports which envs arrived.

A primitive is a *per-env phase*: `begin(env, op_ids, mask)` starts it in the envs of a mask,
then every step `act(env)` gives the 5-DoF actions of the envs still in it (the caller steps
all envs at once, policies acting in the others) and `after_step(env)` ends it where it is
done. `active` and `reached` are per-env masks. `primitive(env, op_ids, mask)` runs it to the
end in those envs, the others holding still (what an env with one row, or a reset, wants).

- `ScriptedPrimitive`: 5-DoF waypoints: rise to the transit height, over the goal, down to it.
  The goal is re-read every step (grasp offsets, moving parts); nothing is collision-checked.
- `MotionPrimitive` (league_ms.envs.motion_primitive): an OMPL joint path, executed by driving
  the arm joints of its envs alone while every env stays in the 5-DoF control mode; envs whose
  plan fails continue with the scripted primitive.
- `make_primitive(env, operator, mode)` builds the one the task declares (None where it declares
  none); `Primitives` keeps one per lifted operator and runs them as phases for a plan runner.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import torch

from league_ms.constants import APPROACH_HEIGHT
from league_ms.envs import control
from league_ms.envs.scripted import Phase, ScriptedSkillConfig, WaypointController
from league_ms.envs.transitions import TransitionGoal

if TYPE_CHECKING:  # the OMPL primitive imports this module
    from league_ms.envs.motion_primitive import MotionPrimitive

PrimitiveMode = Literal["none", "scripted", "motion"]
PRIMITIVE_MODES: tuple[str, ...] = ("none", "scripted", "motion")

_ANY_YAW = 2 * math.pi


@dataclass
class PrimitiveStats:
    """What one primitive did, summed over its runs (envs, not calls)."""

    runs: int = 0
    """Envs the primitive ran in."""
    reached: int = 0
    """...of which ended at the goal."""
    planned: int = 0
    """Envs whose OMPL plan succeeded and whose executed path reached the goal."""
    fallbacks: int = 0
    """Envs handed to the scripted fallback (OMPL only)."""
    fallback_reasons: Counter = field(default_factory=Counter)
    """Why: the motion status (ik_failed, no_path, ...), "not_reached" or "dropped"."""
    steps: int = 0
    """Control steps spent in the primitive, summed over envs."""

    def record(self) -> dict[str, Any]:
        return {
            "runs": self.runs,
            "reached": self.reached,
            "planned": self.planned,
            "fallbacks": self.fallbacks,
            "fallback_reasons": dict(self.fallback_reasons),
            "steps": self.steps,
        }


def _args(env: Any, op_ids: torch.Tensor) -> torch.Tensor:
    return env.operator_args(env.ground_operator_ids(op_ids))


def run_to_end(primitive: Any, env: Any, op_ids: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Run `primitive` in envs `mask` until it ends there, the other envs holding still."""
    primitive.begin(env, op_ids, mask)
    while bool(primitive.active_in(env).any()):
        hold = torch.zeros((env.num_envs, control.ACTION_DIM), device=env.device)
        hold[:, 4] = env.gripper_hold_action()
        act = primitive.act(env)
        env.step(torch.where(primitive.active_in(env)[:, None], act, hold))
        primitive.after_step(env)
    return primitive.reached_in(env) & mask


# ------------------------------------------------------------------------------------------
# Scripted: waypoints on the 5-DoF controller


OPEN_STEPS = 8
"""An approach first opens the gripper, in place, for this many control steps where it holds it
more closed than its goal's grip (both primitives)."""


SETTLE_LAG = 0.005
"""An approach whose arm controller's target lags the measured TCP by more than this (m) first
eases the target onto the TCP, holding still (both primitives)..."""
SETTLE_STEP = 0.1
"""...by at most this much (m) per control step: the controller's per-step limit. Easing it on
at 2 cm per step let a drawer that a learned Push had just closed (pressing down on its bar)
spring 11 mm back out; at once, 1.8 mm..."""
SETTLE_STEPS = 8
"""...for at most this many control steps."""


def target_lag(env: Any, s: Any = None) -> torch.Tensor:
    """[N] distance (m) from the arm controller's target to the measured TCP (0 without one)."""
    s = s if s is not None else env.step_state()
    target = env.arm_target()
    if target is None:
        return torch.zeros_like(s.tcp[:, 0])
    return torch.linalg.norm(target[0] - s.tcp[:, :3], dim=-1)


NUDGE_STEPS = 6
"""An approach from the bar of a just-closed drawer first pushes it in for this many control
steps (the task's `closing_nudge`; both primitives)..."""
NUDGE_LEAD = 0.01
"""...keeping the controller's target this far (m) ahead of the TCP, into the cabinet."""


def closing_nudge(env: Any, s: Any = None) -> torch.Tensor:
    """[N, 3] direction an approach first pushes along before it rises: the task's
    `closing_nudge(s)` (into a just-closed drawer, in the drawer tasks), zero where it has none."""
    s = s if s is not None else env.step_state()
    if not hasattr(env, "closing_nudge"):
        return torch.zeros_like(s.tcp[:, :3])
    return env.closing_nudge(s)


def release_grip(env: Any, s: Any = None) -> torch.Tensor:
    """[N] the widest gripper command a primitive opens to before its first rise: the task's
    `release_grip(s)` (half open at a handle bar, in the drawer tasks), fully open (1) else."""
    s = s if s is not None else env.step_state()
    if not hasattr(env, "release_grip"):
        return torch.ones_like(s.tcp[:, 0])
    return env.release_grip(s)


class _GoalWaypoints(WaypointController):
    """Release (an approach opening the gripper in place), rise to the transit height, move over
    the goal, descend onto it, hold (phase 3)."""

    def __init__(
        self, env: Any, operator: str, height: float, config: ScriptedSkillConfig | None = None
    ) -> None:
        super().__init__(env, config)
        self.operator, self.height = operator, height
        n = env.num_envs
        self._opening = torch.zeros(n, dtype=torch.bool, device=env.device)
        self._settling = torch.zeros(n, dtype=torch.bool, device=env.device)
        self._nudging = torch.zeros(n, dtype=torch.bool, device=env.device)
        self._opened_steps = torch.zeros(n, dtype=torch.long, device=env.device)

    def reset(self, mask: torch.Tensor | None = None) -> None:
        super().reset(mask)
        fresh = torch.ones_like(self._opening) if mask is None else mask
        self._opened_steps[fresh] = -1  # the first phases() call decides whether to open

    def _releasing(self, s: Any, grip: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """([N] bool: envs that hold still, at the TCP, before they rise; [N] bool: envs that
        snap the controller's target onto the TCP this step). Why: a gripper closed on a handle
        bar that opens while it rises drags the bar up and the drawer out (7.7 -> 13 mm, past
        Closed), and a learned Push ended with the controller's target 6 cm out and 9 cm under
        the TCP, hooked on the bar: the first rise pulled that drawer 65 mm open again."""
        fresh = self._opened_steps < 0
        if bool(fresh.any()):  # decided once per run, at its first step
            hold = self.env.gripper_hold_action()
            self._opening = torch.where(fresh, hold < grip - 0.1, self._opening)
            if self.env.transitions[self.operator].held is None:  # approaches only
                lagging = target_lag(self.env, s) > SETTLE_LAG
                self._settling = torch.where(fresh, lagging, self._settling)
                nudge = closing_nudge(self.env, s).norm(dim=-1) > 0
                self._nudging = torch.where(fresh, nudge, self._nudging)
        self._opened_steps = torch.where(fresh, 0, self._opened_steps + 1)
        k = self._opened_steps
        snap = self._settling & (k < 1)
        held = (self._opening & (k < OPEN_STEPS)) | (self._nudging & (k < NUDGE_STEPS))
        return snap | held, snap

    def phases(self, s: Any, args: torch.Tensor) -> list[Phase]:
        c = self.cfg
        g = self.env.transition_goal(self.operator, args, self.height, s)
        transit = g.transit_z
        if transit is None:
            transit = torch.full_like(g.tcp_yaw, c.safe_height)
        hold = self._hold(s)
        first_grip = torch.minimum(torch.full_like(g.tcp_yaw, g.grip), release_grip(self.env, s))
        releasing, snap = self._releasing(s, first_grip)
        rise = hold.clone()
        rise[:, 2] = torch.maximum(rise[:, 2], transit)
        # in place = where the TCP is, not the controller's target: a Pull that ended pulling
        # against the drawer left its target 1-2 cm out, and holding that dragged the drawer out
        if bool(releasing.any()):
            still = s.tcp[:, :3] + NUDGE_LEAD * closing_nudge(self.env, s)
            rise = torch.where(releasing[:, None], still, rise)
        high = g.tcp_pos.clone()
        high[:, 2] = torch.maximum(high[:, 2], transit)
        _, ctrl_yaw = self.controller_target()
        return [
            Phase(
                rise,
                ctrl_yaw,
                first_grip,
                0.02,
                max_step=torch.where(snap, control.POS_SCALE, c.max_step),
                yaw_tol=_ANY_YAW,
                wait=releasing,
            ),
            Phase(high, g.tcp_yaw, g.grip, 0.01),
            Phase(g.tcp_pos, g.tcp_yaw, g.grip, 0.004, dwell=3, max_step=c.max_step / 2),
            Phase(self._hold(s), g.tcp_yaw, g.grip, 1.0),
        ]


@dataclass
class _ScriptedRun:
    """Per-env phase state of a scripted primitive in one env batch."""

    skill: _GoalWaypoints
    args: torch.Tensor
    active: torch.Tensor
    reached: torch.Tensor
    steps: torch.Tensor


class ScriptedPrimitive:
    """The task's transition primitive for `operator`, driven through 5-DoF waypoints.

    An env gives up after `max_steps` control steps (it stays where it got to, not reached).
    """

    LAST_PHASE = 3

    def __init__(
        self,
        operator: str,
        height: float = APPROACH_HEIGHT,
        max_steps: int = 80,
        config: ScriptedSkillConfig | None = None,
    ) -> None:
        self.operator, self.height, self.max_steps = operator, height, max_steps
        self.config = config
        self.stats = PrimitiveStats()
        self._runs: dict[int, _ScriptedRun] = {}

    def _run(self, env: Any) -> _ScriptedRun:
        key = id(env)
        if key not in self._runs:
            n, dev = env.num_envs, env.device
            arity = env.op_tables.args.shape[1]
            self._runs[key] = _ScriptedRun(
                _GoalWaypoints(env, self.operator, self.height, self.config),
                torch.zeros((n, arity), dtype=torch.long, device=dev),
                torch.zeros(n, dtype=torch.bool, device=dev),
                torch.zeros(n, dtype=torch.bool, device=dev),
                torch.zeros(n, dtype=torch.long, device=dev),
            )
        return self._runs[key]

    def active_in(self, env: Any) -> torch.Tensor:
        return self._run(env).active

    def reached_in(self, env: Any) -> torch.Tensor:
        return self._run(env).reached

    def goal(self, env: Any, op_ids: torch.Tensor) -> TransitionGoal:
        """The goal of every env for ground operators `op_ids` [N], as of now."""
        return env.transition_goal(self.operator, _args(env, op_ids), self.height)

    def begin(self, env: Any, op_ids: torch.Tensor, mask: torch.Tensor) -> None:
        r = self._run(env)
        r.skill.reset(mask)
        r.args = torch.where(mask[:, None], _args(env, op_ids), r.args)
        r.active |= mask
        r.reached &= ~mask
        r.steps[mask] = 0
        self.stats.runs += int(mask.sum())

    def act(self, env: Any) -> torch.Tensor:
        """[N, 5] actions (meaningful in the active envs)."""
        r = self._run(env)
        return r.skill.act(r.args)

    def after_step(self, env: Any) -> torch.Tensor:
        """Count the step; end the phase where the goal is held or time ran out. bool [N] ended."""
        r = self._run(env)
        r.steps += r.active.long()
        self.stats.steps += int(r.active.sum())
        arrived = r.skill.phase >= self.LAST_PHASE
        ended = r.active & (arrived | (r.steps >= self.max_steps))
        r.reached |= ended & arrived
        r.active &= ~ended
        self.stats.reached += int((ended & arrived).sum())
        return ended

    def __call__(self, env: Any, op_ids: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Run to the end in envs `mask` ([N] bool); bool [N] reached."""
        return run_to_end(self, env, op_ids, mask)

    def close(self) -> None:
        pass


# ------------------------------------------------------------------------------------------
# Construction


def make_primitive(
    env: Any,
    operator: str,
    mode: str,
    height: float = APPROACH_HEIGHT,
    max_steps: int = 80,
    seed: int = 0,
    workers: int = 0,
) -> ScriptedPrimitive | MotionPrimitive | None:
    """The transition primitive `env`'s task declares for `operator`, run as `mode` ("none",
    "scripted", "motion"); None for mode "none" or an operator without a primitive."""
    if mode not in PRIMITIVE_MODES:
        raise ValueError(f"primitive mode must be one of {PRIMITIVE_MODES}, got {mode!r}")
    if mode == "none" or operator not in env.transitions:
        return None
    scripted = ScriptedPrimitive(operator, height, max_steps)
    if mode == "scripted":
        return scripted
    from league_ms.envs.motion_primitive import MotionPrimitive

    return MotionPrimitive(operator, height, workers, seed, fallback=scripted)


class Primitives:
    """The transition primitive of every lifted operator, built on first use, run as per-env
    phases (Alg. 2). `spec_of(operator)` says how each runs: an object with `primitive` (a mode
    of PRIMITIVE_MODES) and `approach_height` (league_ms.league.execution.OperatorSpec)."""

    def __init__(self, spec_of: Callable[[str], Any], seed: int = 0, max_steps: int = 80) -> None:
        self.spec_of, self.seed, self.max_steps = spec_of, seed, max_steps
        self._by_operator: dict[str, ScriptedPrimitive | MotionPrimitive | None] = {}

    def get(self, env: Any, operator: str) -> ScriptedPrimitive | MotionPrimitive | None:
        if operator not in self._by_operator:
            spec = self.spec_of(operator)
            self._by_operator[operator] = make_primitive(
                env, operator, spec.primitive, spec.approach_height, self.max_steps, self.seed
            )
        return self._by_operator[operator]

    def _running(self) -> list[ScriptedPrimitive | MotionPrimitive]:
        return [p for p in self._by_operator.values() if p is not None]

    def begin(self, env: Any, op_ids: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Start each env's primitive in envs `mask`; bool [N]: the envs that got one."""
        started = torch.zeros_like(mask)
        for _, name, group in env.op_tables.groups(op_ids, mask):
            primitive = self.get(env, name)
            if primitive is not None:
                primitive.begin(env, op_ids, group)
                started |= group
        return started

    def active(self, env: Any) -> torch.Tensor:
        """bool [N]: envs inside some primitive."""
        out = torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)
        for p in self._running():
            if id(env) in p._runs:
                out |= p.active_in(env)
        return out

    def act(self, env: Any, action: torch.Tensor) -> torch.Tensor:
        """`action` [N, 5] with the rows of envs inside a primitive replaced by its actions."""
        for p in self._running():
            if id(env) in p._runs and bool(p.active_in(env).any()):
                action = torch.where(p.active_in(env)[:, None], p.act(env), action)
        return action

    def after_step(self, env: Any) -> tuple[torch.Tensor, torch.Tensor]:
        """(ended, reached): bool [N] envs whose primitive ended this step, and where it ended
        at its goal."""
        ended = torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)
        reached = torch.zeros_like(ended)
        for p in self._running():
            if id(env) in p._runs and bool(p.active_in(env).any()):
                done = p.after_step(env)
                ended |= done
                reached |= done & p.reached_in(env)
        return ended, reached

    def __call__(self, env: Any, op_ids: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Run every env's primitive to its end in envs `mask`; bool [N] reached (True where an
        env's operator has none)."""
        reached = torch.ones_like(mask)
        for _, name, group in env.op_tables.groups(op_ids, mask):
            primitive = self.get(env, name)
            if primitive is not None:
                reached = torch.where(group, primitive(env, op_ids, group), reached)
        return reached

    def stats(self) -> dict[str, dict[str, Any]]:
        """Operator -> its primitive's `PrimitiveStats.record()` (operators that ran one)."""
        return {op: p.stats.record() for op, p in self._by_operator.items() if p is not None}

    def close(self) -> None:
        for p in self._running():
            p.close()
