"""The drawer-task base: graspables, drawer cabinets and the skill contract they share.

`ArticulatedTaskEnv` is the base of StowHammer, StowObject and MakeCoffee: the predicates
HandEmpty, Holding, Resting, InCabinet, Open, Closed, AllClosed, DrawerOpen, the rewards and
transition primitives of Pick, Place, Pull and Push are defined here once, so they mean the same
in every subclass (docs/skill_contract.md). The pieces themselves (cabinets, the coffee machine)
are league_ms.envs.pieces; frame maths is league_ms.envs.geometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import torch
from mani_skill.utils.structs import Actor

from league_ms.envs import control
from league_ms.envs.base import (
    FeatureLayout,
    LeagueTaskEnv,
    StepState,
    TaskDefinitionError,
    TaskEnvConfig,
    classifier,
    operator_reward,
)
from league_ms.envs.geometry import (
    body_z_axis,
    from_local,
    local_x_axis,
    reduce_angle,
    to_local,
    wrap_angle,
    wrist_neutral_yaw,
    yaw_of,
)
from league_ms.envs.grasp import GraspDetector, PairwiseContactForces
from league_ms.envs.pieces import DrawerCabinet, DrawerCabinetGeometry
from league_ms.envs.scripted import ScriptedSkillConfig, WaypointController
from league_ms.envs.transitions import (
    ObjectFrame,
    TransitionGoal,
    approach_goal,
    carry_goal,
    transition,
)

HANDLE_GRIP = 0.0
"""Gripper command at a handle: half open (3 cm between the fingers), because the bar stands
only 3 cm off the drawer front and another drawer's handle can be a few centimetres away."""

AT_BAR_RADIUS = 0.06
"""A TCP this close (m) to a handle bar (along the pull axis and vertically) is at the bar
(`ArticulatedTaskEnv.release_grip`)..."""
AT_BAR_CLEARANCE = 0.03
"""...within this far (m) past either end of the bar: the fingers' half width and a margin."""
BAR_INWARD = 0.01
"""A TCP at a bar and more than this (m) on the drawer-front side of it is inward of the bar
(`ArticulatedTaskEnv.release_grip`: no opening there)."""
NUDGE_BAND = 0.01
"""A drawer this far (m) past `closed_extension`, or Closed, gets a primitive's closing nudge
(`ArticulatedTaskEnv.closing_nudge`)."""

# --------------------------------------------------------------------------------------------
# The skill contract shared by the drawer tasks (docs/skill_contract.md)

GRASPABLE_TYPE = "graspable"
"""PDDL type of everything Pick takes (hammers, pods, items are its subtypes)."""
CABINET_TYPE = "cabinet"
"""PDDL type of everything Pull and Push take."""

GRASPABLE_LAYOUT = FeatureLayout((("half_size", 3),))
"""x(o) of a graspable: grasp-frame pose (7), half extents of the grasped part (3)."""
CABINET_LAYOUT = FeatureLayout((("extension", 1), ("travel", 1)))
"""x(c) of a cabinet: handle-frame pose (7), drawer extension (1, m), joint travel (1, m)."""


@dataclass(frozen=True)
class GraspableSpec:
    """Geometry of one graspable object that the contract's predicates and rewards need."""

    half_size: tuple[float, float, float]
    """Half extents of the grasped part (hammer handle, pod body) about the grasp frame."""
    rest_height: float
    """Height of the grasp frame above a surface the object lies upright on."""


@dataclass
class ArticulatedTaskConfig(TaskEnvConfig):
    """Thresholds and reward constants of the drawer-task contract (equal in every such task)."""

    cabinet: DrawerCabinetGeometry = field(default_factory=DrawerCabinetGeometry)
    """Geometry of every cabinet of the task."""
    open_extension: float = 0.12
    """Open(c): the drawer extension is at least this (m); most of the tray is then outside."""
    closed_extension: float = 0.01
    """Closed(c): the drawer extension is at most this (m)."""
    rest_tolerance: float = 0.01
    """Resting(o): the grasp frame is within this of its rest height over the support (m)."""
    upright_tolerance: float = math.radians(20)
    """Resting(o) also needs the object's z axis within this angle of vertical (rad)."""
    lift_height: float = 0.05
    """Clearance above the support (m) that completes the Pick reward's lift term."""
    reach_scale: float = 10.0
    """Distance scale of the reach terms 1 - tanh(scale * d) (1/m; robosuite's 10)."""
    contact_force: float = 0.5
    """Minimum finger contact force (N) that counts as touching a drawer."""
    pick_lift: float = 0.12
    """Height (m, base frame) the scripted Pick lifts to."""


class ArticulatedTaskEnv(LeagueTaskEnv):
    """Base of StowHammer, StowObject and MakeCoffee: graspables, drawer cabinets, the contract.

    The predicates HandEmpty, Holding, Resting, InCabinet, Open, Closed, AllClosed, DrawerOpen
    and the rewards of Pick, Place, Pull and Push are defined here once, so they mean the same in
    every subclass (docs/skill_contract.md). A subclass builds its pieces in `_load_task_scene`
    and hands them to `_register_pieces`; it adds its own objects through `_other_poses_world`,
    `_other_feature_extras` and `_other_relations`.
    """

    FEATURE_LAYOUTS: ClassVar[dict[str, FeatureLayout]] = {
        GRASPABLE_TYPE: GRASPABLE_LAYOUT,
        CABINET_TYPE: CABINET_LAYOUT,
    }
    CONFIG_CLASS = ArticulatedTaskConfig
    PICK_YAW_PERIOD: ClassVar[float] = math.pi
    """Grasp symmetry of the scripted Pick (pi: elongated objects grasped across their axis)."""
    REFERENCE_CABINET: ClassVar[str] = "cabinet0"
    """The cabinet every drawer is shown as to Pull and Push (`drawer_frame`)."""
    config: ArticulatedTaskConfig

    # ----------------------------------------------------------------------------------------
    # Pieces

    def _register_pieces(
        self,
        graspables: dict[str, Actor],
        specs: dict[str, GraspableSpec],
        cabinets: dict[str, DrawerCabinet],
    ) -> None:
        """Bind the built actors and cabinets to the PDDL objects of the graspable/cabinet types."""
        want_g = {o.name for o in self.objects if o.is_instance(self.types[GRASPABLE_TYPE])}
        want_c = {o.name for o in self.objects if o.is_instance(self.types[CABINET_TYPE])}
        for what, got, want in (
            ("graspables", set(graspables), want_g),
            ("graspable specs", set(specs), want_g),
            ("cabinets", set(cabinets), want_c),
        ):
            if got != want:
                raise TaskDefinitionError(
                    f"{type(self).__name__}: {what} built for {sorted(got)} but the PDDL objects "
                    f"are {sorted(want)}"
                )
        dev = self.device
        self.graspable_names = sorted(want_g)
        self.cabinet_names = sorted(want_c)
        self.graspables = [graspables[n] for n in self.graspable_names]
        self.cabinets = [cabinets[n] for n in self.cabinet_names]
        self.specs = [specs[n] for n in self.graspable_names]
        self._g_cols = [self.object_index[n] for n in self.graspable_names]
        self._c_cols = [self.object_index[n] for n in self.cabinet_names]
        self._g_ids = torch.tensor(self._g_cols, device=dev)
        self._c_ids = torch.tensor(self._c_cols, device=dev)
        n_obj = len(self.objects)
        self._g_slot = torch.zeros(n_obj, dtype=torch.long, device=dev)
        self._g_slot[self._g_ids] = torch.arange(len(self._g_ids), device=dev)
        self._c_slot = torch.zeros(n_obj, dtype=torch.long, device=dev)
        self._c_slot[self._c_ids] = torch.arange(len(self._c_ids), device=dev)
        self._half = torch.tensor([s.half_size for s in self.specs], device=dev)  # [G, 3]
        self._rest = torch.tensor([s.rest_height for s in self.specs], device=dev)  # [G]
        g = self.config.cabinet
        self._interior = torch.tensor(g.interior_in_handle, device=dev)
        drawers = [c.drawer for c in self.cabinets]
        # one contact scan per step for grasps of objects and handles, one for handle touches
        self._grasp = GraspDetector(self.agent, [*self.graspables, *drawers])
        self._touch = PairwiseContactForces(
            self.scene,
            [(f, d) for f in (self.agent.finger1_link, self.agent.finger2_link) for d in drawers],
        )
        n_cab = len(self.cabinets)
        self._handle_known = torch.zeros((self.num_envs, 2, n_cab), dtype=torch.bool, device=dev)
        self._handle_flags = self._handle_known.clone()

    # ----------------------------------------------------------------------------------------
    # Hooks for subclasses with more objects

    def _other_poses_world(self) -> dict[str, torch.Tensor]:
        """Object name -> [N, 7] world pose for objects that are neither graspable nor cabinet."""
        return {}

    def _other_feature_extras(self) -> dict[str, torch.Tensor]:
        """Object name -> [N, d] extras for the other objects (their layout order)."""
        return {}

    def _other_relations(self, pose: torch.Tensor) -> dict[str, torch.Tensor]:
        """More StepState.extra entries (given base-frame poses)."""
        return {}

    # ----------------------------------------------------------------------------------------
    # Features

    def _object_poses_world(self) -> torch.Tensor:
        n = self.num_envs
        out = torch.zeros((n, len(self.objects), 7), device=self.device)
        for i, actor in zip(self._g_cols, self.graspables, strict=True):
            out[:, i] = actor.pose.raw_pose
        for i, cab in zip(self._c_cols, self.cabinets, strict=True):
            out[:, i] = cab.handle_pose()
        for name, p in self._other_poses_world().items():
            out[:, self.object_index[name]] = p
        return out

    def _object_grasped(self) -> torch.Tensor:
        """Graspable flags; the handle grasp and touch flags of the same contacts are kept for
        `_step_state_extra` (the base calls both, in this order, once per step)."""
        n_g, n_c = len(self.graspables), len(self.cabinets)
        flags = self._grasp()
        forces = torch.linalg.norm(self._touch.forces(), dim=-1)  # [N, 2 * C]
        touched = (forces >= self.config.contact_force).reshape(-1, 2, n_c).any(1)
        fresh = torch.stack([flags[:, n_g:], touched.expand(self.num_envs, n_c)], dim=1)
        # right after a reset or restore the contacts are stale: use the flags known then
        self._handle_flags = torch.where(
            self._grasp_stale[:, None, None], self._handle_known, fresh
        )
        out = torch.zeros((self.num_envs, len(self.objects)), dtype=torch.bool, device=self.device)
        out[:, self._g_ids] = flags[:, :n_g]
        return out

    def extensions(self) -> torch.Tensor:
        """[N, n_cabinets] drawer extensions (m), cabinets in name order."""
        return torch.stack([c.extension for c in self.cabinets], dim=1)

    def _feature_extras(self) -> dict[str, torch.Tensor]:
        n = self.num_envs
        out = {name: self._half[k].expand(n, 3) for k, name in enumerate(self.graspable_names)}
        ext = self.extensions()
        travel = torch.full((n, 1), self.config.cabinet.travel, device=self.device)
        for k, name in enumerate(self.cabinet_names):
            out[name] = torch.cat([ext[:, k : k + 1], travel], dim=-1)
        out.update(self._other_feature_extras())
        return out

    def _task_state(self) -> dict[str, torch.Tensor]:
        """Handle grasp/touch flags [N, 2, C]: contacts are stale right after a restore."""
        self.step_state()
        return {"handle_flags": self._handle_flags}

    def _set_task_state(self, state, env_idx: torch.Tensor) -> None:
        if "handle_flags" in state:
            self._handle_known[env_idx] = state["handle_flags"].to(self.device)

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict) -> None:
        super()._initialize_episode(env_idx, options)
        self._handle_known[env_idx] = False  # episodes start with the gripper off every handle

    def _step_state_extra(self, pose: torch.Tensor) -> dict[str, torch.Tensor]:
        """Contract relations once per step (all [N, ...], cabinets and graspables in name order).

        ext [N, C] extension; tray [N, C, 3] centre of the tray floor (top face); local
        [N, G, C, 3] each graspable's grasp point in each handle frame, relative to that centre;
        in_cab [N, G, C]; support [N, G] height of the surface under each graspable (the table
        top 0, or the floor of the tray it is over); clearance [N, G] grasp-frame height above
        its rest height on that surface; resting [N, G]; handle_grasped / handle_touched [N, C].
        """
        cfg, geo = self.config, self.config.cabinet
        g = pose[:, self._g_ids]  # [N, G, 7]
        h = pose[:, self._c_ids]  # [N, C, 7]
        tray = from_local(h, self._interior)  # [N, C, 3]
        tray_frame = torch.cat([tray, h[..., 3:]], dim=-1)
        local = to_local(tray_frame[:, None], g[:, :, None, :3])  # [N, G, C, 3]
        inside_xy = (local[..., 0].abs() <= geo.tray_depth / 2) & (
            local[..., 1].abs() <= geo.tray_width / 2
        )
        above_floor = local[..., 2] >= -0.005
        in_cab = inside_xy & above_floor & (local[..., 2] <= geo.tray_wall_height + 0.01)
        over_tray = inside_xy & above_floor
        tray_z = tray[..., 2][:, None].expand_as(local[..., 2])
        support = torch.where(over_tray, tray_z, torch.zeros_like(tray_z)).amax(-1)  # [N, G]
        support = torch.maximum(support, torch.zeros_like(support))
        clearance = g[..., 2] - self._rest - support
        upright = body_z_axis(g[..., 3:])[..., 2] >= math.cos(cfg.upright_tolerance)
        resting = (clearance.abs() < cfg.rest_tolerance) & upright
        extra = {
            "ext": self.extensions(),
            "tray": tray,
            "in_cab": in_cab,
            "support": support,
            "clearance": clearance,
            "resting": resting,
            "handle_grasped": self._handle_flags[:, 0],
            "handle_touched": self._handle_flags[:, 1],
        }
        extra.update(self._other_relations(pose))
        return extra

    # ----------------------------------------------------------------------------------------
    # Predicates (the contract vocabulary)

    def _gs(self, o: torch.Tensor) -> torch.Tensor:
        return self._g_slot[o]

    def _cs(self, c: torch.Tensor) -> torch.Tensor:
        return self._c_slot[c]

    @classifier("HandEmpty")
    def classify_hand_empty(self, s: StepState) -> torch.Tensor:
        """The Panda grasps no graspable object (a drawer handle does not count)."""
        return ~s.grasped.any(-1)

    @classifier("Holding")
    def classify_holding(self, s: StepState, o: torch.Tensor) -> torch.Tensor:
        """Both fingers push on o along their closing direction (league_ms.envs.grasp)."""
        return s.take(s.grasped, o)

    @classifier("Resting")
    def classify_resting(self, s: StepState, o: torch.Tensor) -> torch.Tensor:
        """o lies upright on the table top or a tray floor: grasp frame within rest_tolerance of
        its rest height over the surface under it, z axis within upright_tolerance of vertical."""
        return s.extra["resting"][s.env_arange, self._gs(o)]

    @classifier("InCabinet")
    def classify_in_cabinet(self, s: StepState, o: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """o's grasp point is inside c's tray: within its inner footprint and below its walls
        (+1 cm), whether the drawer is open or closed."""
        return s.extra["in_cab"][s.env_arange, self._gs(o), self._cs(c)]

    @classifier("Open")
    def classify_open(self, s: StepState, c: torch.Tensor) -> torch.Tensor:
        """c's drawer extension >= open_extension."""
        return s.extra["ext"][s.env_arange, self._cs(c)] >= self.config.open_extension

    @classifier("Closed")
    def classify_closed(self, s: StepState, c: torch.Tensor) -> torch.Tensor:
        """c's drawer extension <= closed_extension."""
        return s.extra["ext"][s.env_arange, self._cs(c)] <= self.config.closed_extension

    @classifier("AllClosed")
    def classify_all_closed(self, s: StepState) -> torch.Tensor:
        """Every cabinet is Closed."""
        return (s.extra["ext"] <= self.config.closed_extension).all(-1)

    @classifier("DrawerOpen")
    def classify_drawer_open(self, s: StepState) -> torch.Tensor:
        """Some cabinet is Open (the STRIPS complement of AllClosed while one drawer is open)."""
        return (s.extra["ext"] >= self.config.open_extension).any(-1)

    # ----------------------------------------------------------------------------------------
    # Operator rewards (the contract: identical in every drawer task)

    def _reach(self, d: torch.Tensor) -> torch.Tensor:
        return 1.0 - torch.tanh(self.config.reach_scale * d)

    @operator_reward("Pick")
    def reward_pick(self, s: StepState, o: torch.Tensor) -> torch.Tensor:
        """Pick(o), robosuite-style stages, each in [0, 1], sum / 3:

        - reach = 1 - tanh(10 d), d = |TCP - o's grasp point| (m);
        - grasp = 1 if Holding(o);
        - lift = grasp * clip(clearance / lift_height, 0, 1), clearance = height of o's grasp
          frame above its rest height on the surface under it (table top or tray floor).
        1 exactly when the effects hold (Holding(o), not HandEmpty, not Resting(o)).
        """
        obj = s.take(s.pose, o)[:, 0, :3]
        reach = self._reach(torch.linalg.norm(s.tcp[:, :3] - obj, dim=-1))
        grasp = s.take(s.grasped, o)[:, 0].float()
        clearance = s.extra["clearance"][s.env_arange, self._gs(o)][:, 0]
        lift = grasp * (clearance / self.config.lift_height).clamp(0.0, 1.0)
        return (reach + grasp + lift) / 3.0

    @operator_reward("Place")
    def reward_place(self, s: StepState, o: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """Place(o, c), stages each in [0, 1], sum / 3:

        - carry = (1 - tanh(10 d)) while Holding(o) or InCabinet(o, c), d = |o's grasp point -
          its rest point in c's tray| (m; the tray floor centre raised by o's rest height);
        - stowed = 1 if InCabinet(o, c) and Resting(o);
        - release = stowed * commanded gripper opening (0 closing .. 1 fully open;
          `StepState.gripper_command`).
        1 exactly when the effects hold (HandEmpty, InCabinet(o, c), Resting(o), not Holding(o)).
        """
        gs, cs = self._gs(o), self._cs(c)
        obj = s.take(s.pose, o)[:, 0, :3]
        goal = s.extra["tray"][s.env_arange, cs][:, 0].clone()
        goal[:, 2] = goal[:, 2] + self._rest[gs][:, 0]
        d = torch.linalg.norm(obj - goal, dim=-1)
        inside = s.extra["in_cab"][s.env_arange, gs, cs][:, 0]
        held = s.take(s.grasped, o)[:, 0]
        carry = (held | inside).float() * self._reach(d)
        stowed = (inside & s.extra["resting"][s.env_arange, gs][:, 0]).float()
        return (carry + stowed + stowed * s.gripper_command) / 3.0

    @operator_reward("Pull")
    def reward_pull(self, s: StepState, c: torch.Tensor) -> torch.Tensor:
        """Pull(c) (open the drawer), stages each in [0, 1], sum / 3:

        - reach = 1 - tanh(10 d), d = |TCP - handle bar centre| (m);
        - grasp = 1 while both fingers grasp c's drawer (handle);
        - opened = clip(extension / open_extension, 0, 1).
        1 exactly when the effects hold (Open(c), DrawerOpen, not Closed(c), not AllClosed).
        """
        cs = self._cs(c)
        handle = s.take(s.pose, c)[:, 0, :3]
        reach = self._reach(torch.linalg.norm(s.tcp[:, :3] - handle, dim=-1))
        grasp = s.extra["handle_grasped"][s.env_arange, cs][:, 0].float()
        ext = s.extra["ext"][s.env_arange, cs][:, 0]
        opened = (ext / self.config.open_extension).clamp(0.0, 1.0)
        return (reach + grasp + opened) / 3.0

    @operator_reward("Push")
    def reward_push(self, s: StepState, c: torch.Tensor) -> torch.Tensor:
        """Push(c) (close the drawer), stages each in [0, 1], sum / 3:

        - reach = 1 - tanh(10 d), d = |TCP - handle bar centre| (m);
        - touch = 1 while a finger pushes on c's drawer (>= contact_force);
        - closed = clip((open_extension - extension) / (open_extension - closed_extension), 0, 1).
        1 exactly when the effects hold (Closed(c), AllClosed, not Open(c), not DrawerOpen).
        """
        cfg, cs = self.config, self._cs(c)
        handle = s.take(s.pose, c)[:, 0, :3]
        reach = self._reach(torch.linalg.norm(s.tcp[:, :3] - handle, dim=-1))
        touch = s.extra["handle_touched"][s.env_arange, cs][:, 0].float()
        ext = s.extra["ext"][s.env_arange, cs][:, 0]
        span = cfg.open_extension - cfg.closed_extension
        closed = ((cfg.open_extension - ext) / span).clamp(0.0, 1.0)
        return (reach + touch + closed) / 3.0

    # ----------------------------------------------------------------------------------------
    # Transition primitives of the contract operators (paper Sec. III-B)

    @transition("Pick", target=0)
    def transition_pick(self, s: StepState, args: torch.Tensor, height: float) -> TransitionGoal:
        """TCP `height` above ?o's grasp point, open, at the grasp yaw (symmetry
        `PICK_YAW_PERIOD`) nearest the wrist's centre, as the scripted Pick grasps."""
        obj = s.take(s.pose, args[:, :1])[:, 0]
        yaw = wrist_neutral_yaw(yaw_of(obj[:, 3:]), self.PICK_YAW_PERIOD, obj[:, :3])
        return approach_goal(obj[:, :3], yaw, height, control.GRIPPER_OPEN)

    @transition("Place", target=1, held=0)
    def transition_place(self, s: StepState, args: torch.Tensor, height: float) -> TransitionGoal:
        """The held ?o carried, closed, to `height` above its rest point in ?c's open tray (the
        tray floor centre raised by o's rest height), its x axis turned onto the tray's long
        axis by the smaller of the two equivalent turns, wrist-neutral."""
        o, cab = args[:, :1], args[:, 1:2]
        obj = s.take(s.pose, o)[:, 0]
        handle = s.take(s.pose, cab)[:, 0]
        rest = s.extra["tray"][s.env_arange, self._cs(cab)][:, 0].clone()
        rest[:, 2] = rest[:, 2] + self._rest[self._gs(o)][:, 0]
        turn = reduce_angle(
            wrap_angle(yaw_of(handle[:, 3:]) + math.pi / 2 - yaw_of(obj[:, 3:])), math.pi
        )
        tcp_yaw = yaw_of(s.tcp[:, 3:])
        turn = wrap_angle(wrist_neutral_yaw(tcp_yaw + turn, math.pi, rest) - tcp_yaw)
        return carry_goal(s.tcp, obj, rest, height, turn=turn)

    def _at_bar(self, s: StepState) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """([N, C] bool: the TCP is at c's handle bar, [N, C] bool: ...and more than
        `BAR_INWARD` inward of it, between bar and drawer front, [N, C, 7] the handle frames:
        x = pull axis, y = along the bar)."""
        handles = s.pose[:, self._c_ids]
        local = to_local(handles, s.tcp[:, None, :3])
        half = self.config.cabinet.handle_length / 2 + AT_BAR_CLEARANCE
        at_bar = (
            (local[..., 0].abs() < AT_BAR_RADIUS)
            & (local[..., 2].abs() < AT_BAR_RADIUS)
            & (local[..., 1].abs() < half)
        )
        return at_bar, at_bar & (local[..., 0] < -BAR_INWARD), handles

    def release_grip(self, s: StepState) -> torch.Tensor:
        """[N] the widest gripper command a primitive opens to before it has risen off the TCP's
        handle bar: `HANDLE_GRIP` at a bar, else fully open (1). Why: the bar stands 3 cm off
        the drawer front, so fingers opened wide there push the drawer in (an open drawer lost
        Open before Pick acted), and fingers still closed on it drag it along as they rise."""
        at_bar, inward, _ = self._at_bar(s)
        grip = torch.where(at_bar.any(dim=-1), HANDLE_GRIP, 1.0)
        # Inward of the bar (between it and the drawer front, where a Push may end), opening
        # moves the outer finger onto the bar's inner face and pushes the drawer out (7 -> 20
        # mm after a learned Push): keep the fingers as they are until the primitive has risen.
        return torch.where(inward.any(dim=-1), self.gripper_hold_action(), grip)

    def closing_nudge(self, s: StepState) -> torch.Tensor:
        """[N, 3] unit direction (base frame) a primitive first pushes along, at bar height,
        before it rises: into the cabinet, where the TCP is at the bar of a drawer that is
        Closed or within `NUDGE_BAND` of it; else zero. Why: a Push ends the step Closed first
        holds, at the threshold, and the arm letting go of the bar moved that drawer 2-3 mm
        back out, so the next skill started with Closed lost (a side effect it never caused)."""
        at_bar, inward, handles = self._at_bar(s)
        # not from inward of the bar: the fingers are past it, pushing on the drawer front's
        # top edge, and a nudge there dragged the drawer out (7 -> 27 mm after a learned Push)
        near = at_bar & ~inward & (s.extra["ext"] <= self.config.closed_extension + NUDGE_BAND)
        rows = torch.arange(handles.shape[0], device=handles.device)
        k = near.float().argmax(dim=-1)
        inward = -local_x_axis(handles[rows, k, 3:])
        inward[:, 2] = 0.0
        inward = inward / inward.norm(dim=-1, keepdim=True).clamp(min=1e-9)
        return torch.where(near.any(dim=-1)[:, None], inward, torch.zeros_like(inward))

    def drawer_frame(self, feats: dict[str, torch.Tensor], obj: torch.Tensor) -> ObjectFrame:
        """Pull's and Push's object frame (league_ms.envs.extract): every drawer is shown as
        the drawer of `REFERENCE_CABINET`, its carcass moved and turned onto that one's, so
        one policy pulls and pushes each drawer along its own axis (StowHammer's cabinet1
        stands to the left and opens along -y; cabinet0 in front opens toward the robot). The
        point moved is where the handle is when the drawer is closed (the handle less its
        extension along its outward x axis), a point of the carcass: the drawer still moves in
        the frame as it opens. The reference cabinet is shown as it is, jitter included."""
        closed, yaw = [], []
        for name in self.cabinet_names:
            x = feats[name]
            out = local_x_axis(x[:, 3:7])
            ext = x[:, self.feature_layout(name).slice("extension")]
            closed.append(x[:, :2] - ext * out[:, :2])
            yaw.append(yaw_of(x[:, 3:7]))
        closed_t, yaw_t = torch.stack(closed, 1), torch.stack(yaw, 1)  # [N, C, 2], [N, C]
        rows = torch.arange(len(obj), device=obj.device)
        k = self._c_slot[obj]
        ref = self.cabinet_names.index(self.REFERENCE_CABINET)
        return ObjectFrame(
            pivot=closed_t[rows, k],
            to=closed_t[:, ref],
            turn=wrap_angle(yaw_t[rows, k] - yaw_t[:, ref]),
            fold_half_turn=True,  # Pull and Push start with an empty gripper
        )

    def _handle_goal(self, s: StepState, args: torch.Tensor, height: float) -> TransitionGoal:
        handle = s.take(s.pose, args[:, :1])[:, 0]
        hp = handle[:, :3]
        yaw = wrist_neutral_yaw(yaw_of(handle[:, 3:]) + math.pi / 2, math.pi, hp)
        return approach_goal(hp, yaw, height, HANDLE_GRIP)

    @transition("Pull", target=0, frame="drawer_frame")
    def transition_pull(self, s: StepState, args: torch.Tensor, height: float) -> TransitionGoal:
        """TCP `height` above the centre of ?c's handle bar, fingers across the bar, half
        open (`HANDLE_GRIP`), as the scripted Pull grasps it."""
        return self._handle_goal(s, args, height)

    @transition("Push", target=0, frame="drawer_frame")
    def transition_push(self, s: StepState, args: torch.Tensor, height: float) -> TransitionGoal:
        """As Pull: `height` above ?c's handle bar (of the open drawer), fingers across it."""
        return self._handle_goal(s, args, height)

    # ----------------------------------------------------------------------------------------
    # Scripted skills

    def waypoint_controllers(
        self, config: ScriptedSkillConfig | None = None
    ) -> dict[str, WaypointController]:
        """Privileged waypoint controllers for the contract operators in this task's domain."""
        from league_ms.envs import scripted_articulated as sa

        skills: dict[str, WaypointController] = {
            "Pick": sa.WristNeutralPick(
                self, self.PICK_YAW_PERIOD, lift_height=self.config.pick_lift, config=config
            ),
            "Place": sa.PlaceInDrawer(self, config),
            "Pull": sa.PullDrawer(self, config),
            "Push": sa.PushDrawer(self, config),
        }
        return {k: v for k, v in skills.items() if k in self.symbols.domain.operators}
