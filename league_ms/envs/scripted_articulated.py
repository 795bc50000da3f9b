"""Privileged scripted skills for the articulated operators: Place (into a drawer), Pull, Push,
InsertHolder and CloseLid, and Pick (league_ms.envs.scripted.TopDownPick with a wrist-neutral
grasp yaw).

Same machinery as league_ms.envs.scripted: batched phase machines on the 5-DoF action whose goals
are recomputed every step from the current object features, so they close the loop on moving
handles, lids and grasp offsets. They read the contract relations of ArticulatedTaskEnv
(StepState.extra: "ext", "tray", ...) and, for the coffee machine, "lid_angle".

Handle grasp: the gripper comes down on the handle bar with its fingers across the bar (closing
along the drawer's sliding axis) and half open (`grip=0`: 3 cm between the fingers), because the
bar stands only 3 cm off the drawer front and, in StowHammer, the other drawer's handle can be a
few centimetres away.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch

from league_ms.envs import control
from league_ms.envs.base import StepState
from league_ms.envs.geometry import from_local, local_x_axis, wrap_angle, yaw_of
from league_ms.envs.geometry import reduce_angle as _reduce
from league_ms.envs.geometry import wrist_neutral_yaw as _comfortable
from league_ms.envs.pieces import lid_point
from league_ms.envs.scripted import Phase, ScriptedSkillConfig, TopDownPick, WaypointController

if TYPE_CHECKING:
    from league_ms.envs.articulated import ArticulatedTaskEnv

_ANY = 2 * math.pi
_OPEN, _CLOSED, _HALF = control.GRIPPER_OPEN, control.GRIPPER_CLOSED, 0.0


class WristNeutralPick(TopDownPick):
    """TopDownPick whose grasp yaw is the symmetric one nearest the object's heading from the
    robot (`_comfortable`) rather than nearest the current yaw.

    After a Pull the hand is turned across the drawer, and an object in or beside the drawer is
    grasped a quarter turn from there: both symmetric grasps are then equally near, and taking
    the wrong one runs the Panda's last joint onto its limit. Only the grasp yaw of TopDownPick's
    approach and descent phases (1 and 2) changes.
    """

    def phases(self, s: StepState, args: torch.Tensor) -> list[Phase]:
        phases = super().phases(s, args)
        obj = s.take(s.pose, args[:, :1])[:, 0]
        yaw = _comfortable(yaw_of(obj[:, 3:]), self.yaw_period, obj[:, :3])
        for phase in phases[1:3]:
            phase.yaw = yaw
        return phases


class _HandleSkill(WaypointController):
    """Grasp the handle bar of cabinet args[:, 0] and move it to extension `target(ext)`."""

    env: ArticulatedTaskEnv

    def target_extension(self, travel: float) -> float:
        raise NotImplementedError

    def phases(self, s: StepState, args: torch.Tensor) -> list[Phase]:
        c, env = self.cfg, self.env
        cab = args[:, :1]
        handle = s.take(s.pose, cab)[:, 0]
        hp, hq = handle[:, :3], handle[:, 3:]
        axis = local_x_axis(hq)  # pull direction
        ext = s.extra["ext"][s.env_arange, env._cs(cab)][:, 0]
        _, ctrl_yaw = self.controller_target()
        yaw = _comfortable(yaw_of(hq) + math.pi / 2, math.pi, hp)
        goal_ext = self.target_extension(env.config.cabinet.travel)
        goal = hp + (goal_ext - ext)[:, None] * axis
        above = hp + torch.tensor([0.0, 0.0, c.approach_height], device=hp.device)
        return [
            Phase(self._rise(s), ctrl_yaw, _OPEN, 0.02, yaw_tol=_ANY),  # let go of anything
            Phase(above, yaw, _HALF, 0.01),
            Phase(hp, yaw, _HALF, 0.004, max_step=c.max_step / 2),
            Phase(self._hold(s), yaw, _CLOSED, 1.0, dwell=c.grip_steps, yaw_tol=_ANY),
            Phase(goal, yaw, _CLOSED, 0.006, max_step=c.slow_step, yaw_tol=_ANY),
            Phase(self._hold(s), yaw, _HALF, 1.0, dwell=c.grip_steps, yaw_tol=_ANY),
            Phase(self._rise(s), yaw, _HALF, 0.02, yaw_tol=_ANY),
        ]


class PullDrawer(_HandleSkill):
    """Pull(?c): grasp the handle, pull the drawer out to nearly its full travel, let go."""

    operator = "Pull"

    def target_extension(self, travel: float) -> float:
        return travel - 0.005


class PushDrawer(_HandleSkill):
    """Push(?c): grasp the handle, push the drawer shut (extension 0), let go."""

    operator = "Push"

    def target_extension(self, travel: float) -> float:
        return 0.0


class PlaceInDrawer(WaypointController):
    """Place(?o, ?c): carry o over c's open tray, turn its axis along the tray, lower, release.

    The held object's x axis (a hammer's handle) is turned onto the tray's long axis (the
    handle bar direction) by the smaller of the two equivalent rotations; the grasp offset is
    re-measured every step, so the object's grasp point lands on the tray centre.
    """

    operator = "Place"
    env: ArticulatedTaskEnv

    def phases(self, s: StepState, args: torch.Tensor) -> list[Phase]:
        c, env = self.cfg, self.env
        o, cab = args[:, :1], args[:, 1:2]
        obj = s.take(s.pose, o)[:, 0]
        handle = s.take(s.pose, cab)[:, 0]
        rest = s.extra["tray"][s.env_arange, env._cs(cab)][:, 0].clone()
        rest[:, 2] = rest[:, 2] + env._rest[env._gs(o)][:, 0]
        turn = _reduce(
            wrap_angle(yaw_of(handle[:, 3:]) + math.pi / 2 - yaw_of(obj[:, 3:])), math.pi
        )
        yaw = _comfortable(yaw_of(s.tcp[:, 3:]) + turn, math.pi, rest)
        offset = s.tcp[:, :3] - obj[:, :3]
        z = torch.tensor([0.0, 0.0, 1.0], device=obj.device)
        carry = rest + offset
        carry[:, 2] = torch.clamp(carry[:, 2] + c.approach_height, min=c.safe_height)
        _, ctrl_yaw = self.controller_target()
        return [
            Phase(self._rise(s), ctrl_yaw, _CLOSED, 0.02, yaw_tol=_ANY),
            Phase(carry, yaw, _CLOSED, 0.01),
            Phase(rest + offset + 0.03 * z, yaw, _CLOSED, 0.006),
            Phase(rest + offset + 0.006 * z, yaw, _CLOSED, 0.004, max_step=c.slow_step),
            Phase(self._hold(s), ctrl_yaw, _OPEN, 1.0, dwell=c.grip_steps, yaw_tol=_ANY),
            Phase(self._rise(s), ctrl_yaw, _OPEN, 0.02, yaw_tol=_ANY),
        ]


class InsertHolder(WaypointController):
    """InsertHolder(?o, ?m): carry the pod over the holder, square it to the cavity, lower it
    onto the mouth, let it drop into the holder, rise.

    The fingertips reach only 1.1 cm below the TCP (the pod's centre) and cannot enter the
    cavity, so the pod is let go with its bottom `release_height` above the mouth, lined up
    within the 6 mm clearance. The fingers close along the machine's y axis (the hinge axis),
    which keeps the Panda's 20 cm palm beside the open lid instead of over it.
    """

    operator = "InsertHolder"
    env: ArticulatedTaskEnv

    def __init__(
        self,
        env: ArticulatedTaskEnv,
        release_height: float = 0.003,
        config: ScriptedSkillConfig | None = None,
    ) -> None:
        super().__init__(env, config)
        self.release_height = release_height

    def phases(self, s: StepState, args: torch.Tensor) -> list[Phase]:
        c, env = self.cfg, self.env
        o, m = args[:, :1], args[:, 1:2]
        pod = s.take(s.pose, o)[:, 0]
        mouth = s.take(s.pose, m)[:, 0]
        rest = env._rest[env._gs(o)][:, 0]
        # the palm (20 cm along the finger axis) must lie along the hinge, clear of the open lid:
        # turn the TCP onto the machine's axes modulo pi, then square the pod modulo pi/2
        tcp_yaw = yaw_of(s.tcp[:, 3:])
        target = _comfortable(yaw_of(mouth[:, 3:]), math.pi, mouth[:, :3])
        turn = wrap_angle(target - tcp_yaw)
        turn = turn + _reduce(wrap_angle(target - yaw_of(pod[:, 3:]) - turn), math.pi / 2)
        yaw = tcp_yaw + turn
        offset = s.tcp[:, :3] - pod[:, :3]
        z = torch.tensor([0.0, 0.0, 1.0], device=pod.device)
        centre = mouth[:, :3] + offset
        high = centre + (rest + c.approach_height)[:, None] * z
        high[:, 2] = torch.clamp(high[:, 2], min=c.safe_height)
        _, ctrl_yaw = self.controller_target()
        return [
            Phase(self._rise(s), ctrl_yaw, _CLOSED, 0.02, yaw_tol=_ANY),
            Phase(high, yaw, _CLOSED, 0.01),
            Phase(centre + (rest + 0.015)[:, None] * z, yaw, _CLOSED, 0.004),
            Phase(
                centre + (rest + self.release_height)[:, None] * z,
                yaw,
                _CLOSED,
                0.0025,
                dwell=3,
                max_step=c.slow_step,
            ),
            Phase(self._hold(s), ctrl_yaw, _OPEN, 1.0, dwell=c.grip_steps, yaw_tol=_ANY),
            Phase(self._rise(s), ctrl_yaw, _OPEN, 0.02, yaw_tol=_ANY),
        ]


class CloseLid(WaypointController):
    """CloseLid(?m): go over and behind the open lid, push its top face forward past vertical
    along its arc, after which gravity closes it, and press it down.

    Points on the lid are P(phi, r, eps) = hinge + r (-cos phi, 0, sin phi) + eps (sin phi, 0,
    cos phi) in the machine body axes: r along the lid from the hinge, eps along the normal of
    its top face (the side the gripper pushes from). The fingers push `edge_margin` below the
    free edge, so the palm (3.4 cm above the TCP) stays above the whole lid; the push goal leads
    the measured lid angle by `lead`, so the fingers stay on the lid while it turns.
    """

    operator = "CloseLid"
    env: ArticulatedTaskEnv

    def __init__(
        self,
        env: ArticulatedTaskEnv,
        edge_margin: float = 0.015,
        lead: float = 0.5,
        final_angle: float = 0.6,
        config: ScriptedSkillConfig | None = None,
    ) -> None:
        super().__init__(env, config)
        self.radius = env.machine.geometry.lid_length - edge_margin
        self.lead, self.final_angle = lead, final_angle

    def _point(self, holder: torch.Tensor, phi: torch.Tensor, r: float, eps: float) -> torch.Tensor:
        return lid_point(holder, phi, r, eps, self.env.machine.geometry)

    def phases(self, s: StepState, args: torch.Tensor) -> list[Phase]:
        c, g = self.cfg, self.env.machine.geometry
        m = args[:, :1]
        holder = s.take(s.pose, m)[:, 0]
        angle = s.extra["lid_angle"]
        yaw = _comfortable(yaw_of(holder[:, 3:]), math.pi, holder[:, :3])
        top = g.lid_length + 0.06  # above the open lid's free edge
        behind = from_local(
            holder,
            torch.tensor(g.hinge, device=holder.device)
            - torch.tensor(g.holder_mouth, device=holder.device)
            + torch.tensor([0.08, 0.0, top], device=holder.device),
        )
        high = self._hold(s).clone()
        high[:, 2] = torch.maximum(high[:, 2], behind[:, 2])
        start = self._point(holder, angle, self.radius, 0.03)
        push_to = torch.clamp(angle - self.lead, min=self.final_angle)
        push = self._point(holder, push_to, self.radius, 0.012)
        press = self._point(holder, torch.zeros_like(angle), g.lid_length / 2, 0.012)
        return [
            Phase(high, yaw, _OPEN, 0.02, yaw_tol=_ANY),  # let go of whatever the hand holds
            Phase(behind, yaw, _CLOSED, 0.015),
            Phase(start, yaw, _CLOSED, 0.008),
            Phase(push, yaw, _CLOSED, 0.012, max_step=c.max_step / 2),
            Phase(press, yaw, _CLOSED, 0.008, max_step=c.max_step / 2),
            Phase(self._rise(s), yaw, _CLOSED, 0.02, yaw_tol=_ANY),
        ]
