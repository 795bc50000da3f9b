"""Privileged scripted skills: waypoint controllers on the 5-DoF action, one per lifted operator.

They read the ground operator's object features (exact poses, so "privileged") and drive the TCP
through phases such as above -> descend -> close -> lift. They exist to prove each task solvable,
to exercise predicates and rewards in tests, and to serve as the Symb+MP baseline's executor.
Wrapped as a skill policy, a controller is a `ScriptedSkill` ("skill" always means a policy for
one lifted operator).

A waypoint controller (`WaypointController`, built by the task's `waypoint_controllers()`) runs
batched: `act(args)` takes [N, arity] object indices (so envs can run different
ground operators of the same lifted operator) and keeps one phase counter per env. Each phase
gives a TCP goal (position in the robot base frame, yaw, gripper), a tolerance and a dwell; the
action moves the controller's *target* pose toward the goal by at most `max_step` per step, so
the commanded pose converges exactly (pd_ee_target_delta_pose integrates on the target).

`execute_plan(env, plan)` is the small executor the tests use: for each ground operator it runs
the operator's controller until the effects hold in every env or `horizon` steps pass, and
records the steps, the effect check and the R_psi trace.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch

from league_ms.envs import control
from league_ms.envs.base import LeagueTaskEnv, StepState
from league_ms.envs.geometry import local_x_axis, nearest_symmetric_yaw, wrap_angle, yaw_of
from league_ms.symbolic.structs import GroundOperator

_ANY = 2 * math.pi  # yaw tolerance of phases that do not care about yaw

GRASP_PERIOD_CUBE = math.pi / 2
"""A cube's top-down grasp repeats every quarter turn."""
GRASP_PERIOD_PEG = math.pi
"""A peg grasped across its width repeats every half turn."""


class ScriptedSkillError(RuntimeError):
    """A scripted skill was used in a setting it does not support (control mode, operator)."""


@dataclass
class ScriptedSkillConfig:
    """Speeds and tolerances of the waypoint controllers."""

    max_step: float = 0.025
    """Largest TCP target displacement per control step (m); 0.5 m/s at 20 Hz."""
    slow_step: float = 0.006
    """Displacement per step for contact phases (descend with a cube, insertion)."""
    max_yaw_step: float = 0.1
    """Largest yaw change per step (rad)."""
    pos_tol: float = 0.006
    """A waypoint is reached within this TCP distance (m) ..."""
    yaw_tol: float = 0.04
    """... and this yaw error (rad)."""
    safe_height: float = 0.14
    """TCP height (m above the table) for transfers between objects."""
    grip_steps: int = 8
    """Steps to hold still while the gripper closes or opens."""
    approach_height: float = 0.08
    """Height above a grasp or place point at which descents start (m)."""


@dataclass
class Phase:
    """One waypoint: TCP goal (base frame) + gripper command, with its completion rule."""

    pos: torch.Tensor
    """[N, 3] TCP goal position."""
    yaw: torch.Tensor
    """[N] TCP goal yaw."""
    grip: float | torch.Tensor
    """+1 open, -1 closed (held during the phase); a float or [N] per env."""
    tol: float
    """Position tolerance (m)."""
    dwell: int = 1
    """Consecutive steps within tolerance before the next phase starts."""
    max_step: float | torch.Tensor | None = None
    """Per-step displacement limit (a float or [N] per env); None = the config's max_step."""
    yaw_tol: float | None = None
    """Yaw tolerance (rad); None = the config's yaw_tol."""
    wait: torch.Tensor | None = None
    """[N] bool: envs that may not leave this phase yet, reached or not (None = none)."""


class WaypointController:
    """Base of the waypoint controllers: a batched phase machine over `phases(s, args)`."""

    operator: str = ""

    def __init__(self, env: LeagueTaskEnv, config: ScriptedSkillConfig | None = None) -> None:
        if env.control_mode != control.FIVE_DOF_CONTROL_MODE:
            raise ScriptedSkillError(
                f"scripted skills drive the 5-DoF action; env control_mode is {env.control_mode!r}"
            )
        self.env = env
        self.cfg = config if config is not None else ScriptedSkillConfig()
        n = env.num_envs
        self.phase = torch.zeros(n, dtype=torch.long, device=env.device)
        self.timer = torch.zeros(n, dtype=torch.long, device=env.device)

    def reset(self, mask: torch.Tensor | None = None) -> None:
        """Restart the phase machine (in envs `mask`, default all) for a new ground operator."""
        if mask is None:
            self.phase.zero_()
            self.timer.zero_()
        else:
            self.phase[mask] = 0
            self.timer[mask] = 0

    def phases(self, s: StepState, args: torch.Tensor) -> list[Phase]:
        raise NotImplementedError

    def controller_target(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The arm controller's current target TCP pose (base frame): position [N, 3], yaw [N]."""
        p, q = self.env.arm_target()
        return p, yaw_of(q)

    def act(self, args: torch.Tensor) -> torch.Tensor:
        """[N, 5] actions for ground operators with object indices `args` [N, arity]."""
        s = self.env.step_state()
        phases = self.phases(s, args)
        n, last = s.num_envs, len(phases) - 1
        ph = self.phase.clamp(max=last)
        ar = torch.arange(n, device=s.pose.device)
        pos = torch.stack([p.pos for p in phases])[ph, ar]
        yaw = torch.stack([p.yaw.expand(n) for p in phases])[ph, ar]
        dev = s.pose.device
        grip = torch.stack([torch.as_tensor(p.grip, device=dev).expand(n) for p in phases])[ph, ar]
        tol = torch.tensor([p.tol for p in phases], device=dev)[ph]
        dwell = torch.tensor([p.dwell for p in phases], device=dev)[ph]
        step = torch.stack(
            [
                torch.as_tensor(
                    self.cfg.max_step if p.max_step is None else p.max_step, device=dev
                ).expand(n)
                for p in phases
            ]
        )[ph, ar]
        yaw_tol = torch.tensor([p.yaw_tol or self.cfg.yaw_tol for p in phases], device=dev)[ph]
        tcp_p, tcp_yaw = s.tcp[:, :3], yaw_of(s.tcp[:, 3:])
        reached = (torch.linalg.norm(pos - tcp_p, dim=-1) < tol) & (
            wrap_angle(yaw - tcp_yaw).abs() < yaw_tol
        )
        no_wait = torch.zeros(n, dtype=torch.bool, device=dev)
        wait = torch.stack([no_wait if p.wait is None else p.wait for p in phases])[ph, ar]
        reached = reached & ~wait
        self.timer = torch.where(reached, self.timer + 1, torch.zeros_like(self.timer))
        advance = (self.timer >= dwell) & (self.phase < last)
        self.phase = self.phase + advance.long()
        self.timer = torch.where(advance, torch.zeros_like(self.timer), self.timer)
        ctrl_p, ctrl_yaw = self.controller_target()
        delta = pos - ctrl_p
        norm = torch.linalg.norm(delta, dim=-1, keepdim=True)
        delta = delta * torch.clamp(step[:, None] / norm.clamp(min=1e-9), max=1.0)
        dyaw = wrap_angle(yaw - ctrl_yaw).clamp(-self.cfg.max_yaw_step, self.cfg.max_yaw_step)
        return torch.cat(
            [
                delta / control.POS_SCALE,
                (dyaw / control.YAW_SCALE)[:, None],
                grip[:, None],
            ],
            dim=-1,
        ).clamp(-1.0, 1.0)

    # helpers shared by the concrete skills
    def _hold(self, s: StepState) -> torch.Tensor:
        return self.controller_target()[0]

    def _rise(self, s: StepState) -> torch.Tensor:
        p = self.controller_target()[0].clone()
        p[:, 2] = p[:, 2].clamp(min=self.cfg.safe_height)
        return p


class TopDownPick(WaypointController):
    """Pick(?o, ...): rise, move above o with a symmetric grasp yaw, descend, close, lift.

    `yaw_period` is the grasp symmetry of the object's footprint: pi/2 for a cube, pi for a
    peg lying along its x axis (fingers close across its width).
    """

    operator = "Pick"

    def __init__(
        self,
        env: LeagueTaskEnv,
        yaw_period: float,
        lift_height: float = 0.12,
        config: ScriptedSkillConfig | None = None,
    ) -> None:
        super().__init__(env, config)
        self.yaw_period = yaw_period
        self.lift_height = lift_height

    def phases(self, s: StepState, args: torch.Tensor) -> list[Phase]:
        c = self.cfg
        obj = s.take(s.pose, args[:, :1])[:, 0]
        p, q = obj[:, :3], obj[:, 3:]
        _, ctrl_yaw = self.controller_target()
        grasp_yaw = nearest_symmetric_yaw(ctrl_yaw, yaw_of(q), self.yaw_period)
        above = p + torch.tensor([0.0, 0.0, c.approach_height], device=p.device)
        lift = self._hold(s).clone()
        lift[:, 2] = self.lift_height
        open_, closed = control.GRIPPER_OPEN, control.GRIPPER_CLOSED
        return [
            Phase(self._rise(s), ctrl_yaw, open_, 0.02, yaw_tol=_ANY),
            Phase(above, grasp_yaw, open_, 0.012),
            Phase(p, grasp_yaw, open_, 0.005, max_step=c.max_step / 2),
            Phase(self._hold(s), ctrl_yaw, closed, 1.0, dwell=c.grip_steps, yaw_tol=_ANY),
            Phase(lift, ctrl_yaw, closed, 0.01, yaw_tol=_ANY),
            Phase(self._hold(s), ctrl_yaw, closed, 1.0, yaw_tol=_ANY),
        ]


class PlaceOnSupport(WaypointController):
    """Place(?o, ?s): carry o above s's resting point, lower it until it nearly touches, open.

    Goals are corrected by the grasp offset (TCP minus object), so an off-centre grasp still
    places the object's centre on the resting point `env.support_top(s, sup)`.
    """

    operator = "Place"

    def phases(self, s: StepState, args: torch.Tensor) -> list[Phase]:
        c = self.cfg
        obj = s.take(s.pose, args[:, :1])[:, 0, :3]
        rest = self.env.support_top(s, args[:, 1:2])[:, 0]
        offset = s.tcp[:, :3] - obj
        z = torch.tensor([0.0, 0.0, 1.0], device=obj.device)
        _, ctrl_yaw = self.controller_target()
        carry = rest + offset
        carry[:, 2] = (carry[:, 2] + c.approach_height).clamp(min=c.safe_height)
        open_, closed = control.GRIPPER_OPEN, control.GRIPPER_CLOSED
        return [
            Phase(self._rise(s), ctrl_yaw, closed, 0.02, yaw_tol=_ANY),
            Phase(carry, ctrl_yaw, closed, 0.01),
            Phase(rest + offset + 0.03 * z, ctrl_yaw, closed, 0.006),
            Phase(rest + offset + 0.004 * z, ctrl_yaw, closed, 0.004, max_step=c.slow_step),
            Phase(self._hold(s), ctrl_yaw, open_, 1.0, dwell=c.grip_steps, yaw_tol=_ANY),
            Phase(self._hold(s), ctrl_yaw, open_, 1.0, yaw_tol=_ANY),
        ]


class SideInsert(WaypointController):
    """Insert(?peg, ?hole): align the held peg with the hole axis in front of it, push, release.

    Uses the hole frame (x(o) pose of a hole: origin at the mouth, x axis into the block) and the
    peg axis; the peg end pointing into the hole leads. Translation and yaw goals are closed on
    the peg's measured pose, so grasp offsets are corrected on the way in.
    """

    operator = "Insert"

    def __init__(
        self,
        env: LeagueTaskEnv,
        half_length: float,
        depth: float = 0.04,
        standoff: float = 0.03,
        config: ScriptedSkillConfig | None = None,
    ) -> None:
        super().__init__(env, config)
        self.half_length = half_length
        self.depth = depth
        self.standoff = standoff

    def phases(self, s: StepState, args: torch.Tensor) -> list[Phase]:
        c, L = self.cfg, self.half_length
        peg = s.take(s.pose, args[:, :1])[:, 0]
        hole = s.take(s.pose, args[:, 1:2])[:, 0]
        centre, u = peg[:, :3], local_x_axis(peg[:, 3:])
        mouth, a = hole[:, :3], local_x_axis(hole[:, 3:])
        lead = torch.where(((u * a).sum(-1) >= 0)[:, None], u, -u)
        turn = wrap_angle(torch.atan2(a[:, 1], a[:, 0]) - torch.atan2(lead[:, 1], lead[:, 0]))
        tcp_p, tcp_yaw = s.tcp[:, :3], yaw_of(s.tcp[:, 3:])
        yaw = tcp_yaw + turn
        offset = tcp_p - centre  # grasp offset, re-measured every step (closed loop)
        pre = mouth - (L + self.standoff) * a + offset
        high = pre.clone()
        high[:, 2] = (high[:, 2] + 0.05).clamp(min=c.safe_height)
        inside = mouth + (self.depth - L) * a + offset
        open_, closed = control.GRIPPER_OPEN, control.GRIPPER_CLOSED
        _, ctrl_yaw = self.controller_target()
        return [
            Phase(self._rise(s), ctrl_yaw, closed, 0.02, yaw_tol=_ANY),
            Phase(high, yaw, closed, 0.01),
            Phase(pre, yaw, closed, 0.003, max_step=c.max_step / 2),
            Phase(inside, yaw, closed, 0.004, max_step=c.slow_step),
            Phase(self._hold(s), ctrl_yaw, open_, 1.0, dwell=c.grip_steps, yaw_tol=_ANY),
            Phase(self._hold(s), ctrl_yaw, open_, 1.0, yaw_tol=_ANY),
        ]


# --------------------------------------------------------------------------------------------
# The scripted skills as the plan runner's skill policies


def _own_ids(env: LeagueTaskEnv, operator: str, op_ids: torch.Tensor, mask: torch.Tensor):
    """op_ids with the rows outside `mask` replaced by an instance of `operator` (EXTRACT and the
    scripted skills need a valid binding of their own operator in every row)."""
    li = [op.name for op in env.operators].index(operator)
    placeholder = int((env.op_tables.lifted == li).nonzero()[0, 0])
    return torch.where(mask, op_ids, torch.full_like(op_ids, placeholder))


class ScriptedSkill:
    """A scripted skill: the task's privileged waypoint controller for one lifted operator, as a
    skill policy (league_ms.league.skills.SkillPolicy)."""

    def __init__(self, operator: str, config: Any = None, skill: Any = None) -> None:
        self.operator = operator
        self.config = config
        self._skills: dict[int, Any] = {}
        self._given = skill
        """A built WaypointController to use (its env's), instead of the task's own."""

    def _skill(self, env: LeagueTaskEnv) -> Any:
        if self._given is not None:
            return self._given
        key = id(env)
        if key not in self._skills:
            skills = env.waypoint_controllers(self.config)
            if self.operator not in skills:
                raise KeyError(f"{type(env).__name__} has no scripted skill for {self.operator}")
            self._skills[key] = skills[self.operator]
        return self._skills[key]

    def reset(self, env: LeagueTaskEnv, mask: torch.Tensor) -> None:
        self._skill(env).reset(mask)

    def act(self, env: LeagueTaskEnv, op_ids: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        args = env.operator_args(_own_ids(env, self.operator, op_ids, mask))
        return self._skill(env).act(args)


def scripted_skills(env: LeagueTaskEnv) -> dict[str, ScriptedSkill]:
    """A ScriptedSkill for every lifted operator of the task."""
    return {op.name: ScriptedSkill(op.name) for op in env.operators}


# --------------------------------------------------------------------------------------------
# Executor


@dataclass
class OperatorOutcome:
    """What one ground operator's scripted execution did."""

    operator: GroundOperator
    steps: int
    effects_held: torch.Tensor
    """bool [N]: EFF+ present and EFF- absent at the end, per env."""
    preconditions_held: torch.Tensor
    """bool [N]: PRE held when the operator started."""
    rewards: torch.Tensor = field(repr=False)
    """[steps, N] R_psi after every step."""
    progress: torch.Tensor = field(repr=False)
    """[steps, N] task_progress after every step."""


@dataclass
class PlanExecution:
    """The scripted execution of a whole plan (one OperatorOutcome per ground operator)."""

    outcomes: list[OperatorOutcome]
    success: torch.Tensor
    """bool [N]: the env's goal holds at the end."""
    task_progress: torch.Tensor
    """[N] task progress at the end."""

    @property
    def all_effects_held(self) -> bool:
        return all(bool(o.effects_held.all()) for o in self.outcomes)


def execute_plan(
    env,
    plan: Sequence[GroundOperator],
    horizon: int = 150,
    skills: dict[str, WaypointController] | None = None,
    on_step: Callable[[GroundOperator, int, dict], None] | None = None,
) -> PlanExecution:
    """Run `plan` in every env with waypoint controllers (the task's own unless given).

    `env` may be wrapped (steps go through the wrappers). Each env runs through the plan on its
    own (league_ms.envs.plan_runner): an operator runs until its effects hold in that env or
    `horizon` steps pass, then the env goes on. An operator's traces are [steps, N], `steps`
    the longest env's; an env that finished it sooner repeats its last value.
    """
    from league_ms.envs.plan_runner import PlanRunner

    base: LeagueTaskEnv = env.unwrapped
    waypoints = skills if skills is not None else base.waypoint_controllers()
    missing = sorted({op.name for op in plan} - set(waypoints))
    if missing:
        raise ScriptedSkillError(f"no scripted skill for operator {missing[0]}")
    policies = {name: ScriptedSkill(name, skill=w) for name, w in waypoints.items()}
    n = base.num_envs
    traces: list[dict[str, list]] = [
        {"rewards": [[] for _ in range(n)], "progress": [[] for _ in range(n)], "pre": None}
        for _ in plan
    ]

    def record_start(idx: torch.Tensor, ops: list[GroundOperator]) -> None:
        atoms = base.current_atoms()
        for i in idx.tolist():
            stage = runner.cursor[i]
            pre = base.op_tables.preconditions_hold(base.ground_operator_ids(plan[stage]), atoms)
            if traces[stage]["pre"] is None:
                traces[stage]["pre"] = pre.clone()
            traces[stage]["pre"][i] = pre[i]

    runner = PlanRunner(base, policies, None, horizon, record_start, stepper=env)
    runner.load([list(plan) for _ in range(n)])
    while bool(runner.running.any()):
        stages = list(runner.cursor)
        running = runner.running.clone()
        ends = runner.step()
        info = runner.last_info
        rewards = base.operator_reward(runner.op_ids, atoms=info["atoms"])
        for i in running.nonzero()[:, 0].tolist():
            tr = traces[stages[i]]
            tr["rewards"][i].append(rewards[i])
            tr["progress"][i].append(info["task_progress"][i])
        if on_step is not None:
            for k in sorted({stages[i] for i in running.nonzero()[:, 0].tolist()}):
                on_step(plan[k], len(traces[k]["rewards"][0]), info)
        for e in ends:
            runner.advance(e.env)  # the next operator, whether or not the effects hold
    outcomes = []
    for k, op in enumerate(plan):
        tr = traces[k]
        steps = max((len(r) for r in tr["rewards"]), default=0)
        outcomes.append(
            OperatorOutcome(
                op,
                steps,
                _held_after(tr, base),
                tr["pre"] if tr["pre"] is not None else torch.zeros(n, dtype=torch.bool),
                _stack_padded(tr["rewards"], steps, base.device),
                _stack_padded(tr["progress"], steps, base.device),
            )
        )
    success = base.goal_holds()
    final = runner.last_info.get("task_progress", torch.zeros(n, device=base.device))
    return PlanExecution(outcomes, success, final)


def _held_after(trace: dict, env: LeagueTaskEnv) -> torch.Tensor:
    """bool [N]: the operator's effects held when each env left it (R_psi = 1 exactly then)."""
    last = [r[-1] if r else torch.tensor(0.0) for r in trace["rewards"]]
    return torch.stack([torch.as_tensor(v) for v in last]).to(env.device) >= 1.0


def _stack_padded(rows: list[list[torch.Tensor]], steps: int, device) -> torch.Tensor:
    """[steps, N] from per-env traces of different lengths (a short one repeats its last)."""
    cols = []
    for r in rows:
        vals = [torch.as_tensor(v, device=device).float() for v in r] or [
            torch.tensor(0.0, device=device)
        ]
        vals += [vals[-1]] * (steps - len(vals))
        cols.append(torch.stack(vals[: max(steps, 1)]))
    return torch.stack(cols, dim=1) if cols else torch.zeros((steps, 0), device=device)
