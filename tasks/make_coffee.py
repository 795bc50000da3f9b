"""MakeCoffee (paper Sec. IV-A, IV-D): pod out of a closed drawer, into the machine, close all.

Objects (tasks/pddl/make_coffee): `pod` (a graspable box), `cabinet` (one drawer; the pod lies
in its tray) and `machine` (a coffee machine: a body with a square pod holder in its top and a
lid hinged at its back top edge, which starts open, resting past vertical). Operators Pick, Pull,
Push (the drawer-task contract, identical to StowHammer's: docs/skill_contract.md), InsertHolder
and CloseLid. Goal: InHolder(pod, machine), LidClosed(machine), Closed(cabinet).

The cabinet stands where StowHammer's cabinet0 stands (opening toward the robot), so a Pull or
Push skill trained there meets the same handle poses here; the machine stands to its left.

MakeCoffee-only predicates:
- InHolder(o, m): the pod sits in the cavity: its centre within the cavity's clearance (+3 mm)
  of the cavity axis and its bottom within 5 mm (below) .. 1 cm (above) of the cavity floor.
- LidOpen(m): lid angle >= `lid_open_angle` (past vertical, clear of the holder);
  LidClosed(m): lid angle <= `lid_closed_angle`.

Features x(machine): holder-frame pose (7), holder half size and depth (2), lid angle (1), lid
free-edge centre in the base frame (3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import sapien
import torch
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs import Pose

from league_ms.envs import control
from league_ms.envs.articulated import (
    CABINET_LAYOUT,
    CABINET_TYPE,
    GRASPABLE_LAYOUT,
    GRASPABLE_TYPE,
    ArticulatedTaskConfig,
    ArticulatedTaskEnv,
    GraspableSpec,
)
from league_ms.envs.base import FeatureLayout, StepState, classifier, operator_reward
from league_ms.envs.building import build_box_actor
from league_ms.envs.geometry import (
    compose,
    from_local,
    reduce_angle,
    to_local,
    wrap_angle,
    wrist_neutral_yaw,
    yaw_of,
    yaw_quat,
)
from league_ms.envs.pieces import (
    CoffeeMachineGeometry,
    build_coffee_machine,
    build_drawer_cabinet,
    lid_edge,
    lid_point,
)
from league_ms.envs.scripted import ScriptedSkillConfig, WaypointController
from league_ms.envs.transitions import TransitionGoal, approach_goal, carry_goal, transition

PDDL_DIR = Path(__file__).parent / "pddl" / "make_coffee"

MACHINE_LAYOUT = FeatureLayout((("holder_size", 2), ("lid_angle", 1), ("lid_edge", 3)))
"""x(machine): holder frame (7), [holder half size, depth] (2), lid angle (1), lid edge (3)."""


@dataclass
class MakeCoffeeConfig(ArticulatedTaskConfig):
    """Layout, reset distribution and the machine thresholds of MakeCoffee."""

    pod_half_size: tuple[float, float, float] = (0.015, 0.015, 0.014)
    """Half extents of the pod box (it fits the closed drawer and the holder)."""
    machine: CoffeeMachineGeometry = field(default_factory=CoffeeMachineGeometry)
    """Coffee machine geometry."""
    cabinet_xy: tuple[float, float] = (0.23, -0.1)
    """Cabinet centre (world frame, m): StowHammer's cabinet0 position."""
    cabinet_yaw: float = 0.0
    """Cabinet heading: its drawer opens toward the robot (-x)."""
    machine_xy: tuple[float, float] = (-0.02, 0.17)
    """Machine body centre (world frame, m), left of the open drawer's path."""
    machine_yaw: float = math.pi / 2
    """Machine heading: its front (holder side) faces the cabinet (-y) and its hinged lid opens
    away from it, so the arm's way between drawer and holder never passes the open lid."""
    jitter: float = 0.02
    """Cabinet and machine xy shift by U(-jitter, jitter) at every reset (m)."""
    pod_front_range: tuple[float, float] = (0.0, 0.03)
    """Pod position along the pull direction from the tray centre (m): the front part, which
    an open drawer exposes."""
    pod_side_range: float = 0.025
    """Pod position across the tray: U(-range, range) (m); open fingers reach 7 cm either side."""
    pod_yaw_range: float = 0.3
    """Pod heading: the drawer's pull direction + U(-range, range) (rad)."""
    lid_open_angle: float = 1.5
    """LidOpen(m): lid angle at least this (rad)."""
    lid_closed_angle: float = 0.05
    """LidClosed(m): lid angle at most this (rad)."""
    close_lid_margin: float = 0.015
    """Distance (m) below the lid's free edge where CloseLid pushes (its primitive's point)."""
    colors: dict[str, list[float]] = field(
        default_factory=lambda: {
            "pod": [0.55, 0.3, 0.15, 1],
            "carcass": [0.85, 0.78, 0.62, 1],
            "drawer": [0.3, 0.55, 0.35, 1],
            "machine": [0.2, 0.2, 0.22, 1],
            "lid": [0.7, 0.1, 0.1, 1],
        }
    )
    """Render colours (RGBA)."""


@register_env("MakeCoffee-v0", max_episode_steps=600)
class MakeCoffeeEnv(ArticulatedTaskEnv):
    """A pod in a drawer and a coffee machine with a hinged lid; see the module docstring."""

    PDDL_DIR = PDDL_DIR
    CONFIG_CLASS = MakeCoffeeConfig
    FEATURE_LAYOUTS: ClassVar[dict[str, FeatureLayout]] = {
        GRASPABLE_TYPE: GRASPABLE_LAYOUT,
        CABINET_TYPE: CABINET_LAYOUT,
        "machine": MACHINE_LAYOUT,
    }
    PICK_YAW_PERIOD = math.pi
    """The pod is grasped across its y axis: with its x axis along the drawer's sliding axis
    (as reset), the fingers close across the tray, where the open fingers fit."""
    REFERENCE_CABINET = "cabinet"
    """The one cabinet frames Pull and Push (it stands where StowHammer's cabinet0 does)."""
    config: MakeCoffeeConfig

    # ----------------------------------------------------------------------------------------
    # Scene

    def _load_task_scene(self, options: dict) -> None:
        cfg = self.config
        x, y = cfg.cabinet_xy
        pose = sapien.Pose(p=[x, y, 0.0], q=yaw_quat(torch.tensor(cfg.cabinet_yaw)).tolist())
        cabinet = build_drawer_cabinet(
            self.scene, "cabinet", cfg.cabinet, cfg.colors["carcass"], cfg.colors["drawer"], pose
        )
        hx, hy, hz = cfg.pod_half_size
        pod = build_box_actor(
            self.scene, "pod", [hx, hy, hz], cfg.colors["pod"], sapien.Pose(p=[-0.2, 0, hz])
        )
        mx, my = cfg.machine_xy
        self.machine = build_coffee_machine(
            self.scene,
            "machine",
            cfg.machine,
            cfg.colors["machine"],
            cfg.colors["lid"],
            sapien.Pose(p=[mx, my, 0.0], q=yaw_quat(torch.tensor(cfg.machine_yaw)).tolist()),
        )
        spec = GraspableSpec(cfg.pod_half_size, rest_height=hz)
        self._register_pieces({"pod": pod}, {"pod": spec}, {"cabinet": cabinet})
        self._machine_id = self.object_index["machine"]
        g = cfg.machine
        self._holder_extras = torch.tensor([g.holder_half_size, g.holder_depth], device=self.device)

    def _initialize_task(self, env_idx: torch.Tensor, options: dict) -> None:
        cfg = self.config
        b, dev = len(env_idx), self.device
        rng = self._batched_episode_rng[env_idx]

        def uniform(lo, hi, size=None) -> torch.Tensor:
            return torch.as_tensor(rng.uniform(lo, hi, size=size), dtype=torch.float32).to(dev)

        cab = self.cabinets[0]
        cab_p = torch.tensor([*cfg.cabinet_xy, 0.0], device=dev).repeat(b, 1)
        cab_p[:, :2] += uniform(-cfg.jitter, cfg.jitter, size=2)
        cab_q = yaw_quat(torch.full((b,), cfg.cabinet_yaw, device=dev))
        cab.articulation.set_pose(Pose.create_from_pq(p=cab_p, q=cab_q))
        cab.set_extension(torch.zeros(b, device=dev))
        m_p = torch.tensor([*cfg.machine_xy, 0.0], device=dev).repeat(b, 1)
        m_p[:, :2] += uniform(-cfg.jitter, cfg.jitter, size=2)
        m_q = yaw_quat(torch.full((b,), cfg.machine_yaw, device=dev))
        self.machine.articulation.set_pose(Pose.create_from_pq(p=m_p, q=m_q))
        self.machine.set_lid_angle(torch.full((b,), cfg.machine.lid_max_angle, device=dev))
        # the pod lies in the closed tray: offsets in the handle frame of the closed drawer
        geo = cfg.cabinet
        frame = compose(torch.cat([cab_p, cab_q], -1), geo.handle_in_link)
        off = torch.stack(
            [
                uniform(*cfg.pod_front_range),
                uniform(-cfg.pod_side_range, cfg.pod_side_range),
                torch.full((b,), 0.0, device=dev),
            ],
            dim=-1,
        ) + torch.tensor(geo.interior_in_handle, device=dev)
        pos = from_local(frame, off)
        pos[:, 2] = pos[:, 2] + cfg.pod_half_size[2]
        yaw = cfg.cabinet_yaw + math.pi + uniform(-cfg.pod_yaw_range, cfg.pod_yaw_range)
        self.graspables[0].set_pose(Pose.create_from_pq(p=pos, q=yaw_quat(yaw)))

    # ----------------------------------------------------------------------------------------
    # Machine features and relations

    def _other_poses_world(self) -> dict[str, torch.Tensor]:
        return {"machine": self.machine.holder_pose()}

    def _other_feature_extras(self) -> dict[str, torch.Tensor]:
        s = self.step_state()
        n = self.num_envs
        angle = s.extra["lid_angle"][:, None]
        return {
            "machine": torch.cat(
                [self._holder_extras.expand(n, 2), angle, s.extra["lid_edge"]], dim=-1
            )
        }

    def _other_relations(self, pose: torch.Tensor) -> dict[str, torch.Tensor]:
        """lid_angle [N], lid_edge [N, 3], pod_in_holder [N, G] and pod_local [N, G, 3] (each
        graspable's grasp point in the holder frame)."""
        g = self.config.machine
        holder = pose[:, self._machine_id]  # [N, 7]
        angle = self.machine.lid_angle
        local = to_local(holder[:, None], pose[:, self._g_ids, :3])  # [N, G, 3]
        lateral = torch.linalg.norm(local[..., :2], dim=-1)
        clearance = g.holder_half_size - self._half[:, :2].amax(-1)  # [G]
        bottom = local[..., 2] - self._rest  # [N, G] grasp-frame height minus rest height
        seated = (bottom >= -g.holder_depth - 0.005) & (bottom <= -g.holder_depth + 0.01)
        return {
            "lid_angle": angle,
            "lid_edge": lid_edge(holder, angle, g),
            "pod_local": local,
            "pod_lateral": lateral,
            "pod_in_holder": seated & (lateral <= clearance + 0.003),
        }

    # ----------------------------------------------------------------------------------------
    # MakeCoffee predicates

    @classifier("InHolder")
    def classify_in_holder(self, s: StepState, o: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        """The pod sits in the holder cavity (see the module docstring)."""
        return s.extra["pod_in_holder"][s.env_arange, self._gs(o)]

    @classifier("LidOpen")
    def classify_lid_open(self, s: StepState, m: torch.Tensor) -> torch.Tensor:
        """Lid angle >= lid_open_angle."""
        return (s.extra["lid_angle"] >= self.config.lid_open_angle)[:, None].expand(-1, m.shape[1])

    @classifier("LidClosed")
    def classify_lid_closed(self, s: StepState, m: torch.Tensor) -> torch.Tensor:
        """Lid angle <= lid_closed_angle."""
        closed = s.extra["lid_angle"] <= self.config.lid_closed_angle
        return closed[:, None].expand(-1, m.shape[1])

    # ----------------------------------------------------------------------------------------
    # MakeCoffee rewards and skills

    @operator_reward("InsertHolder")
    def reward_insert_holder(self, s: StepState, o: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        """InsertHolder(o, m), stages each in [0, 1], sum / 3:

        - align = (1 - tanh(10 e)) while Holding(o) or InHolder(o, m), e = horizontal distance
          (m) of the pod's centre from the cavity axis;
        - depth = clip(-(pod bottom height below the mouth) / holder_depth, 0, 1), counted only
          while the pod is within the cavity's clearance of the axis (lined up);
        - release = InHolder(o, m) * commanded gripper opening (`StepState.gripper_command`).
        1 exactly when the effects hold (InHolder(o, m), HandEmpty, not Holding(o)).
        """
        gs = self._gs(o)[:, 0]
        g = self.config.machine
        lateral = s.extra["pod_lateral"][s.env_arange[:, 0], gs]
        local_z = s.extra["pod_local"][s.env_arange[:, 0], gs, 2]
        held = s.take(s.grasped, o)[:, 0]
        inside = s.extra["pod_in_holder"][s.env_arange[:, 0], gs]
        align = (held | inside).float() * self._reach(lateral)
        lined_up = (lateral <= g.holder_half_size - self._half[gs, :2].amax(-1)).float()
        depth = lined_up * (-(local_z - self._rest[gs]) / g.holder_depth).clamp(0.0, 1.0)
        return (align + depth + inside.float() * s.gripper_command) / 3.0

    @operator_reward("CloseLid")
    def reward_close_lid(self, s: StepState, m: torch.Tensor) -> torch.Tensor:
        """CloseLid(m), stages each in [0, 1], sum / 2:

        - reach = 1 - tanh(10 d), d = |TCP - lid's free-edge centre| (m);
        - closing = clip((lid_max_angle - angle) / (lid_max_angle - lid_closed_angle), 0, 1).
        1 exactly when the effects hold (LidClosed(m), not LidOpen(m)).
        """
        cfg = self.config
        reach = self._reach(torch.linalg.norm(s.tcp[:, :3] - s.extra["lid_edge"], dim=-1))
        top = cfg.machine.lid_max_angle
        closing = ((top - s.extra["lid_angle"]) / (top - cfg.lid_closed_angle)).clamp(0.0, 1.0)
        return (reach + closing) / 2.0

    @transition("InsertHolder", target=1, held=0)
    def transition_insert_holder(
        self, s: StepState, args: torch.Tensor, height: float
    ) -> TransitionGoal:
        """The held pod ?o carried, closed, to `height` above the holder slot of ?m (its bottom
        `height` above the cavity mouth, centred on the cavity axis), squared to the cavity, the
        palm along the hinge (clear of the open lid), as the scripted InsertHolder carries it."""
        o, m = args[:, :1], args[:, 1:2]
        pod = s.take(s.pose, o)[:, 0]
        mouth = s.take(s.pose, m)[:, 0]
        tcp_yaw = yaw_of(s.tcp[:, 3:])
        target = wrist_neutral_yaw(yaw_of(mouth[:, 3:]), math.pi, mouth[:, :3])
        turn = wrap_angle(target - tcp_yaw)
        turn = turn + reduce_angle(wrap_angle(target - yaw_of(pod[:, 3:]) - turn), math.pi / 2)
        rest = mouth[:, :3].clone()
        rest[:, 2] = rest[:, 2] + self._rest[self._gs(o)][:, 0]
        return carry_goal(s.tcp, pod, rest, height, turn=turn)

    @transition("CloseLid", target=0)
    def transition_close_lid(
        self, s: StepState, args: torch.Tensor, height: float
    ) -> TransitionGoal:
        """TCP `height` off the lid's top face (along its normal), at the point the scripted
        CloseLid pushes (`close_lid_margin` below the free edge), gripper closed, yaw along the
        machine's axes; the scripted primitive rises above the open lid first (`transit_z`)."""
        g = self.config.machine
        holder = s.take(s.pose, args[:, :1])[:, 0]
        angle = s.extra["lid_angle"]
        goal = lid_point(holder, angle, g.lid_length - self.config.close_lid_margin, height, g)
        yaw = wrist_neutral_yaw(yaw_of(holder[:, 3:]), math.pi, holder[:, :3])
        over = lid_point(holder, torch.zeros_like(angle), 0.0, g.lid_length + 0.06, g)
        return approach_goal(
            goal, yaw, 0.0, control.GRIPPER_CLOSED, transit_z=torch.maximum(over[:, 2], goal[:, 2])
        )

    def waypoint_controllers(
        self, config: ScriptedSkillConfig | None = None
    ) -> dict[str, WaypointController]:
        """The contract controllers (Pick, Pull, Push) plus InsertHolder and CloseLid."""
        from league_ms.envs import scripted_articulated as sa

        skills = super().waypoint_controllers(config)
        skills["InsertHolder"] = sa.InsertHolder(self, config=config)
        skills["CloseLid"] = sa.CloseLid(
            self, edge_margin=self.config.close_lid_margin, config=config
        )
        return skills
