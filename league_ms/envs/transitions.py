"""What a task declares about its transition primitives (paper Sec. III-B).

Before a skill's policy acts, a transition primitive brings the robot to `APPROACH_HEIGHT`
(0.04 m) from "the object or placement position of interest that was identified by the task
planning". Each task says, next to its operators, which parameter that is and where exactly the
primitive ends, with one decorated method per operator:

    @transition("Place", target=1, held=0)
    def transition_place(self, s, args, height):
        return carry_goal(s, args[:, 0], self.support_top(s, args[:, 1:2])[:, 0], height=height)

`target` is the parameter whose object or placement position is of interest, `held` the
parameter of an object the gripper holds when the operator starts (the primitive then carries
it). An operator without a decorated method has no primitive. The methods return a
`TransitionGoal` (TCP position and yaw in the robot base frame, the gripper command to hold);
the executors (league_ms.envs.primitives) take it from there, with OMPL or with waypoints.

This module is torch only, so task modules and the env base can import it freely.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch

from league_ms.envs import control
from league_ms.envs.geometry import turn_xy, wrap_angle, yaw_of

SAFE_HEIGHT = 0.14
"""Default transit height of the scripted primitive (m above the table): clear of every object
that lies on the table in the tasks."""


@dataclass(frozen=True)
class TransitionSpec:
    """The transition primitive of one lifted operator."""

    operator: str
    target: int
    """Parameter whose object or placement position is of interest."""
    held: int | None = None
    """Parameter of the object the gripper holds at the start (a carrying primitive), or None."""
    frame: str | None = None
    """If set, the name of the env method that frames the skill (league_ms.envs.extract):
    `method(features, obj)` with the env's `object_features()` and the [N] target objects
    returns `ObjectFrame` (pivot, to, turn). The skill's observation is taken with the scene
    turned by -turn about the vertical through pivot and pivot moved to `to`, and the policy's
    dx, dy are turned back. So one lifted policy serves instances whose objects stand elsewhere
    and face other ways (a drawer in front of the robot that opens toward it, and one to its
    left that opens sideways)."""

    def __post_init__(self) -> None:
        if self.target < 0 or (self.held is not None and self.held < 0):
            raise ValueError(f"transition of {self.operator}: parameters must be >= 0")
        if self.held is not None and self.held == self.target:
            raise ValueError(
                f"transition of {self.operator}: the held object (parameter {self.held}) "
                "cannot also be the placement target"
            )

    @property
    def kind(self) -> str:
        """ "carry" (the held object is carried to its placement position) or "approach"."""
        return "carry" if self.held is not None else "approach"


@dataclass
class ObjectFrame:
    """Where a skill sees its target object (`TransitionSpec.frame`), per env, base frame."""

    pivot: torch.Tensor
    """[N, 2] the point of the object that is moved (x, y; m)."""
    to: torch.Tensor
    """[N, 2] where it is shown."""
    turn: torch.Tensor
    """[N] the object's heading minus the heading it is shown with (rad)."""
    fold_half_turn: bool = False
    """Show the gripper in whichever of its two half turns about the tool axis points its x
    axis along the frame's +y: right for an empty parallel gripper (the two look alike), wrong
    for one holding an object off centre."""


@dataclass
class TransitionGoal:
    """Where a transition primitive ends, per env (robot base frame, batched)."""

    tcp_pos: torch.Tensor
    """[N, 3] TCP goal position (m)."""
    tcp_yaw: torch.Tensor
    """[N] TCP goal yaw (rad); the gripper always points down (5-DoF control)."""
    grip: float
    """Gripper command held during the primitive: +1 open, 0 half open, -1 closed."""
    transit_z: torch.Tensor | None = None
    """[N] height the scripted primitive rises to before it moves over the goal (None: the
    config's safe height). Set where something tall stands beside the goal (an open lid)."""
    held_pos: torch.Tensor | None = None
    """[N, 3] goal position of the held object's frame (carrying primitives), for checks."""
    held_yaw: torch.Tensor | None = None
    """[N] goal yaw of the held object."""


def transition(
    operator: str,
    target: int,
    held: int | None = None,
    frame: str | None = None,
) -> Callable[[Callable], Callable]:
    """Mark a LeagueTaskEnv method as the transition goal of lifted operator `operator`
    (`frame`: the skill's object frame, see `TransitionSpec.frame`).

    The method is called as `method(s: StepState, args: [N, arity] object indices, height: m)`
    and returns a `TransitionGoal`; it is re-evaluated on every step of the scripted primitive,
    so goals that depend on the grasp offset or on moving parts close the loop.
    """
    spec = TransitionSpec(operator, target, held, frame)

    def mark(fn: Callable) -> Callable:
        fn._league_transition = spec  # type: ignore[attr-defined]
        return fn

    return mark


def approach_goal(
    point: torch.Tensor,
    yaw: torch.Tensor,
    height: float,
    grip: float,
    transit_z: torch.Tensor | None = None,
) -> TransitionGoal:
    """TCP `height` above `point` [N, 3] with yaw `yaw` [N], gripper at `grip`."""
    up = torch.tensor([0.0, 0.0, height], device=point.device, dtype=point.dtype)
    return TransitionGoal(point + up, yaw, grip, transit_z)


def carry_goal(
    tcp: torch.Tensor,
    held: torch.Tensor,
    rest: torch.Tensor,
    height: float,
    turn: torch.Tensor | None = None,
    along: torch.Tensor | None = None,
) -> TransitionGoal:
    """Carry the held object (pose `held` [N, 7]) to `height` from its resting point `rest`
    [N, 3], turned about the vertical by `turn` [N] (default 0), gripper closed.

    `tcp` [N, 7] is the TCP pose now. `along` [N, 3] (unit) is the direction the object leaves
    along to reach `height` (default straight up); a side insertion passes the hole axis
    reversed. The grasp is rigid, so the TCP goal is the object goal plus the grasp offset
    (TCP minus object) turned with it: the object, not the TCP, ends at the goal.
    """
    dev = held.device
    if turn is None:
        turn = torch.zeros(held.shape[0], device=dev)
    if along is None:
        along = torch.tensor([0.0, 0.0, 1.0], device=dev).expand_as(rest)
    goal = rest + height * along
    offset = tcp[:, :3] - held[:, :3]
    turned = torch.cat((turn_xy(offset[:, :2], turn), offset[:, 2:3]), -1)
    tcp_yaw = wrap_angle(yaw_of(tcp[:, 3:]) + turn)
    held_yaw = wrap_angle(yaw_of(held[:, 3:]) + turn)
    return TransitionGoal(goal + turned, tcp_yaw, control.GRIPPER_CLOSED, None, goal, held_yaw)


def goal_error(
    env: Any, spec: TransitionSpec, goal: TransitionGoal, args: torch.Tensor
) -> tuple[float, float]:
    """(m, deg) between where env 0's primitive ended and its goal: the TCP for an approach, the
    held object for a carry (whose yaw counts modulo a half turn: the held objects are
    half-turn symmetric)."""
    s = env.step_state()
    if spec.held is None:
        dp = torch.linalg.norm(s.tcp[0, :3] - goal.tcp_pos[0])
        da = wrap_angle(yaw_of(s.tcp[:1, 3:]) - goal.tcp_yaw[:1])[0].abs()
    else:
        obj = s.pose[0, int(args[0, spec.held])]
        dp = torch.linalg.norm(obj[:3] - goal.held_pos[0])
        d = wrap_angle(yaw_of(obj[None, 3:]) - goal.held_yaw[:1])[0].abs()
        da = torch.minimum(d, (d - math.pi).abs())
    return float(dp), math.degrees(float(da))
