"""Transition primitives (paper Sec. III-B): run the primitive a task declares for an operator.

The task says where each operator's primitive ends (`@transition`, league_ms.envs.transitions):
the TCP 0.04 m from the object of interest (approach), or the held object 0.04 m from its
placement position (carry). This module moves the robot there, in the envs of a mask, and
reports which envs arrived:

- `MotionPrimitive` plans with OMPL (league_ms.motion: IK, collision-free joint path with the
  held object in the collision model, time parameterisation) and executes the path through
  joint-position targets. Envs whose plan fails, or whose executed path ends off the goal, fall
  back to the scripted primitive; `stats` counts both.
- `ScriptedPrimitive` drives the 5-DoF controller through waypoints: rise to the transit height,
  over the goal, down to it. The goal is re-read every step, so grasp offsets and moving parts
  are followed; nothing is collision-checked.
- `make_primitive(env, operator, mode)` builds the one the task declares (None where it declares
  none); `Primitives` keeps one per lifted operator for plan execution (Alg. 2).

Envs outside the mask hold still (arm target and gripper) while the others move.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Collection
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import torch

from league_ms.envs import control
from league_ms.envs.base import LeagueTaskEnv, StepState
from league_ms.envs.scripted import Phase, ScriptedSkillConfig, WaypointSkill
from league_ms.envs.transitions import APPROACH_HEIGHT, TransitionGoal

PrimitiveMode = Literal["none", "scripted", "motion"]
PRIMITIVE_MODES: tuple[str, ...] = ("none", "scripted", "motion")

_ANY_YAW = 2 * math.pi


@dataclass
class PrimitiveStats:
    """What one primitive did, summed over its calls (envs, not calls)."""

    runs: int = 0
    """Envs the primitive ran in."""
    reached: int = 0
    """...of which ended at the goal."""
    planned: int = 0
    """Envs whose OMPL plan succeeded and whose executed path reached the goal."""
    fallbacks: int = 0
    """Envs handed to the scripted fallback (OMPL only)."""
    fallback_reasons: Counter = field(default_factory=Counter)
    """Why: the motion status (ik_failed, no_path, ...) or "not_reached"."""

    def record(self) -> dict[str, Any]:
        return {
            "runs": self.runs,
            "reached": self.reached,
            "planned": self.planned,
            "fallbacks": self.fallbacks,
            "fallback_reasons": dict(self.fallback_reasons),
        }


# ------------------------------------------------------------------------------------------
# Scripted: waypoints on the 5-DoF controller


class _GoalWaypoints(WaypointSkill):
    """Rise to the transit height, move over the goal, descend onto it, hold (phase 3)."""

    def __init__(
        self,
        env: LeagueTaskEnv,
        operator: str,
        height: float,
        config: ScriptedSkillConfig | None = None,
    ) -> None:
        super().__init__(env, config)
        self.operator, self.height = operator, height

    def phases(self, s: StepState, args: torch.Tensor) -> list[Phase]:
        c = self.cfg
        g = self.env.transition_goal(self.operator, args, self.height, s)
        transit = (
            g.transit_z if g.transit_z is not None else torch.full_like(g.tcp_yaw, c.safe_height)
        )
        rise = self._hold(s).clone()
        rise[:, 2] = torch.maximum(rise[:, 2], transit)
        high = g.tcp_pos.clone()
        high[:, 2] = torch.maximum(high[:, 2], transit)
        _, ctrl_yaw = self.controller_target()
        return [
            Phase(rise, ctrl_yaw, g.grip, 0.02, yaw_tol=_ANY_YAW),
            Phase(high, g.tcp_yaw, g.grip, 0.01),
            Phase(g.tcp_pos, g.tcp_yaw, g.grip, 0.004, dwell=3, max_step=c.max_step / 2),
            Phase(self._hold(s), g.tcp_yaw, g.grip, 1.0),
        ]


class ScriptedPrimitive:
    """The task's transition primitive for `operator`, driven through 5-DoF waypoints.

    Gives up after `max_steps` control steps (the env stays where it got to and counts as not
    reached).
    """

    def __init__(
        self,
        operator: str,
        height: float = APPROACH_HEIGHT,
        max_steps: int = 80,
        config: ScriptedSkillConfig | None = None,
    ) -> None:
        self.operator, self.height, self.max_steps, self.config = (
            operator,
            height,
            max_steps,
            config,
        )
        self.stats = PrimitiveStats()
        self._skills: dict[int, _GoalWaypoints] = {}

    def _skill(self, env: LeagueTaskEnv) -> _GoalWaypoints:
        key = id(env)
        if key not in self._skills:
            self._skills[key] = _GoalWaypoints(env, self.operator, self.height, self.config)
        return self._skills[key]

    def goal(self, env: LeagueTaskEnv, op_ids: torch.Tensor) -> TransitionGoal:
        """The goal of every env for ground operators `op_ids` [N], as of now."""
        return env.transition_goal(self.operator, _args(env, op_ids), self.height)

    def __call__(
        self, env: LeagueTaskEnv, op_ids: torch.Tensor, mask: torch.Tensor
    ) -> torch.Tensor:
        """Run in envs `mask` ([N] bool) for ground operators `op_ids` [N]; bool [N] reached."""
        skill = self._skill(env)
        skill.reset(mask)
        args = _args(env, op_ids)
        last = 3
        hold = torch.zeros((env.num_envs, control.ACTION_DIM), device=env.device)
        hold[:, 4] = control.gripper_hold_action(env.agent)
        for _ in range(self.max_steps):
            if bool(((skill.phase >= last) | ~mask).all()):
                break
            env.step(torch.where(mask[:, None], skill.act(args), hold))
        reached = mask & (skill.phase >= last)
        self.stats.runs += int(mask.sum())
        self.stats.reached += int(reached.sum())
        return reached

    def close(self) -> None:
        pass


def _args(env: LeagueTaskEnv, op_ids: torch.Tensor) -> torch.Tensor:
    return env.operator_args(env.ground_operator_ids(op_ids))


# ------------------------------------------------------------------------------------------
# OMPL: collision-free joint paths, scripted fallback


def goal_matrices(env: LeagueTaskEnv, goal: TransitionGoal) -> np.ndarray:
    """[N, 4, 4] env-frame TCP poses of a goal (gripper down, yawed), for the motion planner."""
    from league_ms.motion.ik import _GRIPPER_DOWN
    from league_ms.motion.scene_model import pose_to_matrix

    base = env.agent.robot.pose.raw_pose.detach().cpu().numpy()
    pos = goal.tcp_pos.detach().cpu().numpy()
    yaw = goal.tcp_yaw.detach().cpu().numpy()
    out = np.zeros((len(pos), 4, 4))
    for i in range(len(pos)):
        c, s = math.cos(float(yaw[i])), math.sin(float(yaw[i]))
        local = np.eye(4)
        local[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ _GRIPPER_DOWN
        local[:3, 3] = pos[i]
        out[i] = pose_to_matrix(base[min(i, len(base) - 1)]) @ local
    return out


class MotionPrimitive:
    """The task's transition primitive for `operator`, planned with OMPL and executed as a
    joint path; envs the planner cannot serve run `fallback` (the scripted primitive) instead.

    `workers` > 0 plans in that many processes (league_ms.motion.PlanningPool); each env starts
    moving as soon as its own plan is ready.
    """

    def __init__(
        self,
        operator: str,
        height: float = APPROACH_HEIGHT,
        workers: int = 0,
        seed: int = 0,
        fallback: ScriptedPrimitive | None = None,
        ignore: Collection[str] = (),
    ) -> None:
        from league_ms.motion import ApproachConfig, PlanningPool

        self.operator, self.height = operator, height
        self.config = ApproachConfig(height=height, yaw_symmetry=1)
        self.pool = PlanningPool(self.config, workers, seed)
        self.fallback = fallback
        self.ignore = tuple(ignore)
        self.stats = PrimitiveStats()

    def _held_actor(self, env: LeagueTaskEnv, args: torch.Tensor, i: int) -> str | None:
        spec = env.transitions[self.operator]
        if spec.held is None:
            return None
        name = env.objects[int(args[i, spec.held])].name
        return name if name in env.scene.actors else None

    def __call__(
        self, env: LeagueTaskEnv, op_ids: torch.Tensor, mask: torch.Tensor
    ) -> torch.Tensor:
        from league_ms.motion import ApproachRequest, execute_approaches
        from league_ms.motion.scene_model import snapshot_scene

        args = _args(env, op_ids)
        spec = env.transitions[self.operator]
        if spec.held is None:
            grip = env.transition_goal(self.operator, args, self.height).grip
            _open_gripper_first(env, mask, grip)
        else:
            _lift_first(env, mask)
        goal = env.transition_goal(self.operator, args, self.height)
        targets = goal_matrices(env, goal)
        which = mask.nonzero()[:, 0].tolist()
        requests = [
            ApproachRequest(
                snapshot_scene(env, i, held=self._held_actor(env, args, i), ignore=self.ignore),
                targets[i],
            )
            for i in which
        ]
        plans: list[Any] = [None] * env.num_envs
        for i, fut in zip(which, self.pool.submit(requests), strict=True):
            plans[i] = fut
        with _joint_actions(env):
            reports = execute_approaches(env, plans, self.config)
        env._invalidate()
        reached = torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)
        retry = torch.zeros_like(reached)
        for r in reports:
            if r.env_idx not in which:
                continue
            if r.reached:
                reached[r.env_idx] = True
                self.stats.planned += 1
            else:
                retry[r.env_idx] = True
                self.stats.fallback_reasons[
                    r.status.value if not r.status.ok else "not_reached"
                ] += 1
        if spec.held is not None:  # a carry that lost its object has not arrived
            held = env.step_state().grasped[torch.arange(env.num_envs), args[:, spec.held]]
            lost = reached & ~held
            reached &= held
            if bool(lost.any()):
                self.stats.planned -= int(lost.sum())
                self.stats.fallback_reasons["dropped"] += int(lost.sum())
                retry |= lost
        self.stats.runs += len(which)
        if bool(retry.any()) and self.fallback is not None:
            self.stats.fallbacks += int(retry.sum())
            reached |= self.fallback(env, op_ids, retry)
        self.stats.reached += int(reached.sum())
        return reached

    def close(self) -> None:
        self.pool.close()


def _open_gripper_first(
    env: LeagueTaskEnv, mask: torch.Tensor, grip: float, steps: int = 8
) -> None:
    """Open the gripper to `grip`, arm held, in the envs of `mask` that hold it more closed.

    A skill ends as soon as its effects hold: a Pull ends with the fingers still around the
    handle bar, and the planner (which keeps the fingers as they are) finds no way out of it.
    """
    hold = control.gripper_hold_action(env.agent)
    opening = mask & (hold < grip - 0.1)
    if not bool(opening.any()):
        return
    action = torch.zeros((env.num_envs, control.ACTION_DIM), device=env.device)
    action[:, 4] = torch.where(opening, torch.full_like(hold, grip), hold)
    for _ in range(steps):
        env.step(action)


def _lift_first(env: LeagueTaskEnv, mask: torch.Tensor, dz: float = 0.05, steps: int = 12) -> None:
    """Lift the held object `dz` straight up, gripper kept, in the envs of `mask`.

    A Pick ends as soon as the object is off its support, so a carry starts with the object
    still inside a tray or touching the table; a planned path from there may drag it through
    a wall and knock it out of the hand. The scripted primitive rises first for the same reason.
    """
    z0 = env.step_state().tcp[:, 2].clone()
    action = torch.zeros((env.num_envs, control.ACTION_DIM), device=env.device)
    action[:, 4] = control.gripper_hold_action(env.agent)
    for _ in range(steps):
        rising = mask & (env.step_state().tcp[:, 2] < z0 + dz)
        if not bool(rising.any()):
            break
        action[:, 2] = torch.where(rising, 0.25, 0.0)  # 2.5 cm per step at most
        env.step(action)


class _joint_actions:
    """Let joint-position actions through LeagueTaskEnv's 5-DoF action mapping meanwhile.

    LeagueTaskEnv maps every tensor action as a 5-DoF action while it is in 5-DoF mode; the
    motion primitive switches the agent to pd_joint_pos and steps joint targets, so the mapping
    is suspended for as long as it runs.
    """

    def __init__(self, env: LeagueTaskEnv) -> None:
        self.env = env

    def __enter__(self) -> None:
        self.saved = self.env._five_dof
        self.env._five_dof = False

    def __exit__(self, *exc: object) -> None:
        self.env._five_dof = self.saved


# ------------------------------------------------------------------------------------------
# Construction


def make_primitive(
    env: LeagueTaskEnv,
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
    return MotionPrimitive(operator, height, workers, seed, fallback=scripted)


class Primitives:
    """The transition primitive of every lifted operator, built on first use (Alg. 2).

    Operators in `skip` run without one (an ablation).
    """

    def __init__(
        self,
        mode: str,
        height: float = APPROACH_HEIGHT,
        skip: Collection[str] = (),
        seed: int = 0,
        max_steps: int = 80,
    ) -> None:
        if mode not in PRIMITIVE_MODES:
            raise ValueError(f"primitive mode must be one of {PRIMITIVE_MODES}, got {mode!r}")
        self.mode, self.height, self.skip = mode, height, frozenset(skip)
        self.seed, self.max_steps = seed, max_steps
        self._by_operator: dict[str, ScriptedPrimitive | MotionPrimitive | None] = {}

    def get(self, env: LeagueTaskEnv, operator: str) -> ScriptedPrimitive | MotionPrimitive | None:
        if operator not in self._by_operator:
            mode = "none" if operator in self.skip else self.mode
            self._by_operator[operator] = make_primitive(
                env, operator, mode, self.height, self.max_steps, self.seed
            )
        return self._by_operator[operator]

    def __call__(
        self, env: LeagueTaskEnv, op_ids: torch.Tensor, mask: torch.Tensor
    ) -> torch.Tensor:
        """Run each env's primitive in envs `mask`; bool [N] reached (True: no primitive)."""
        reached = torch.ones_like(mask)
        lifted = env._op_lifted[op_ids]
        for li, op in enumerate(env.operators):
            group = mask & (lifted == li)
            if not bool(group.any()):
                continue
            primitive = self.get(env, op.name)
            if primitive is not None:
                reached = torch.where(group, primitive(env, op_ids, group), reached)
        return reached

    def stats(self) -> dict[str, dict[str, Any]]:
        """Operator -> its primitive's `PrimitiveStats.record()` (operators that ran one)."""
        return {op: p.stats.record() for op, p in self._by_operator.items() if p is not None}

    def close(self) -> None:
        for p in self._by_operator.values():
            if p is not None:
                p.close()
