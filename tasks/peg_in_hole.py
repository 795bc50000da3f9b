"""PegInHole (paper Sec. III-A running example, Sec. IV-A): insert two pegs into two side holes.

Objects (tasks/pddl/peg_in_hole): `peg1`, `peg2` (square pegs lying on the table) and `hole1`,
`hole2`: two horizontal blind holes in the -x face of one fixed block (kinematic: the robot cannot
move it; each reset places it). Operators Pick(?p) and Insert(?p, ?h). Goals: `train` peg1->hole1
and peg2->hole2; `test_swapped` peg1->hole2, peg2->hole1; `test_peg1_hole2` only peg1->hole2.

Geometry is the same in every env and built once per reconfiguration (ManiSkill's
PegInsertionSide rebuilds per-env pegs and boxes on every reset). Hole clearance is
`hole_clearance` per side (4 mm by default) around a 3 cm square peg.

Features: a peg's x(o) is its centre pose + half sizes (3); a hole's is the pose of its mouth
frame (origin at the centre of the opening, x axis along the hole into the block) + half size
(1) + depth (1).

Predicates:
- In(p, h): the peg end pointing into the hole lies at least `min_insertion` inside it (along the
  hole axis, not past its bottom), within the hole's cross-section (+ 3 mm), and the peg axis is
  within `max_insert_angle` of the hole axis.
- IsClear(h): no peg is In h.  OnTable(p): the peg's centre is within 1 cm of its lying height
  and it is In no hole.  Holding(p): the Panda grasps p.  HandEmpty(): it grasps no peg.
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
from league_ms.envs.base import (
    FeatureLayout,
    LeagueTaskEnv,
    StepState,
    TaskEnvConfig,
    classifier,
    operator_reward,
)
from league_ms.envs.building import SideHoleBlockGeometry, build_box_actor, build_side_hole_block
from league_ms.envs.geometry import (
    local_x_axis,
    nearest_symmetric_yaw,
    quat_apply,
    wrap_angle,
    yaw_of,
    yaw_quat,
)
from league_ms.envs.grasp import GraspDetector
from league_ms.envs.sampling import sample_xy
from league_ms.envs.scripted import (
    GRASP_PERIOD_PEG,
    ScriptedSkillConfig,
    SideInsert,
    TopDownPick,
    WaypointController,
)
from league_ms.envs.transitions import (
    ObjectFrame,
    TransitionGoal,
    approach_goal,
    carry_goal,
    transition,
)

PDDL_DIR = Path(__file__).parent / "pddl" / "peg_in_hole"


@dataclass
class PegInHoleConfig(TaskEnvConfig):
    """Geometry, tolerances and reset distribution of PegInHole."""

    peg_half_length: float = 0.06
    """Half length of each peg along its axis (m)."""
    peg_half_width: float = 0.015
    """Half side of the pegs' square cross-section (m)."""
    hole_clearance: float = 0.004
    """Gap between peg and hole wall on each side (m)."""
    hole_depth: float = 0.065
    """Depth of the blind holes (m)."""
    hole_height: float = 0.07
    """Height of the hole axes above the table (m): above the lying pegs, so a carried peg
    clears them on its way in."""
    hole_spacing: float = 0.11
    """Lateral distance between the two holes' axes (m)."""
    min_insertion: float = 0.02
    """In(p, h) needs the leading peg end at least this deep in the hole (m)."""
    seat_depth: float = 0.04
    """Depth of the leading end (m) from which a released peg comes to rest In its hole: where
    the Insert reward's depth term saturates and where the scripted Insert releases. Why not
    `min_insertion`: a released peg droops about the mouth's edge until the hole's clearance
    stops it, and slides out as it does. Pushed to 4 cm by the scripted Insert (seeds 0-2; its
    end 3.6-3.7 cm in at the release), the pegs came to rest 3.4-3.5 cm in at 13 deg (In);
    pushed to 3 cm, at 2.1 cm and 21 deg (not In: past `max_insert_angle`), though Insert's
    effects held at the release. A depth term full at 2 cm gave a learner no reason to push
    the last 1.5 cm. Past ~4.5 cm the fingers, holding the peg at its centre, meet the block."""
    approach_depth: float = 0.05
    """How far out from the mouth (m) the Insert reward's depth term starts to count: beyond
    the transition primitive's 4 cm standoff, so moving the lined-up peg towards the hole pays
    from where Insert starts (a term that counted only inside the hole was flat there)."""
    align_scale: float = 0.01
    """Distance (m) of the held peg's ends from the hole axis (leading end plus centre) at which
    the Insert reward's align term has fallen to 1 - tanh(1) = 0.24: the hole's scale (4 mm
    clearance), not the reach scale. At the reach scale (0.1 m) a peg yawed or drooping in a
    half-opened grasp, 1 cm off the axis and jammed 2.4 cm in, still scored 0.89 on align, and
    a learner settled there (the one-command run of 2026-12-18, rounds 9-29)."""
    max_insert_angle: float = math.radians(20)
    """In(p, h) needs the peg axis within this angle of the hole axis (rad)."""
    block_xy_low: tuple[float, float] = (0.11, -0.04)
    """Lower corner of the block centre's xy sampling box (world frame, m)."""
    block_xy_high: tuple[float, float] = (0.14, 0.04)
    """Upper corner of that box."""
    block_yaw_range: float = 0.2
    """The block's yaw is uniform in [-range, range] (rad); its holes face the robot."""
    peg_xy_low: tuple[float, float] = (-0.22, -0.22)
    """Lower corner of the pegs' xy sampling box (world frame, m)."""
    peg_xy_high: tuple[float, float] = (-0.1, 0.22)
    """Upper corner of that box."""
    peg_yaw_range: float = 0.5
    """Each peg's axis yaw is uniform in [-range, range] around +x (rad)."""
    peg_separation: float = 0.14
    """Minimum distance between the two pegs' centres (m)."""
    lift_height: float = 0.05
    """Lift (m above the lying height) that completes the Pick reward's lift term."""
    colors: dict[str, list[float]] = field(
        default_factory=lambda: {
            "peg1": [0.93, 0.45, 0.34, 1],
            "peg2": [0.25, 0.45, 0.9, 1],
            "block": [1.0, 0.82, 0.54, 1],
        }
    )
    """Render colours (RGBA)."""

    def __post_init__(self) -> None:
        if not self.approach_depth > 0:
            raise ValueError(
                f"PegInHoleConfig: approach_depth must be > 0, got {self.approach_depth}"
            )
        if not self.align_scale > 0:
            raise ValueError(f"PegInHoleConfig: align_scale must be > 0, got {self.align_scale}")
        if not self.min_insertion < self.seat_depth <= self.hole_depth:
            raise ValueError(
                f"PegInHoleConfig: seat_depth {self.seat_depth} must lie in (min_insertion "
                f"{self.min_insertion}, hole_depth {self.hole_depth}]"
            )


@register_env("PegInHole-v0", max_episode_steps=400)
class PegInHoleEnv(LeagueTaskEnv):
    """Two pegs and a block with two side holes; see the module docstring."""

    PDDL_DIR = PDDL_DIR
    CONFIG_CLASS = PegInHoleConfig
    FEATURE_LAYOUTS: ClassVar[dict[str, FeatureLayout]] = {
        "peg": FeatureLayout((("half_size", 3),)),
        "hole": FeatureLayout((("half_size", 1), ("depth", 1))),
    }
    RENDER_CAMERA_EYE = (-0.2, -0.55, 0.35)  # looking at the holes in the block's -x face
    RENDER_CAMERA_TARGET = (0.08, 0.0, 0.05)
    config: PegInHoleConfig

    # ----------------------------------------------------------------------------------------
    # Scene

    def _load_task_scene(self, options: dict) -> None:
        cfg = self.config
        L, r = cfg.peg_half_length, cfg.peg_half_width
        hole_half = r + cfg.hole_clearance
        self.geometry = SideHoleBlockGeometry(
            half_extents=(0.04, cfg.hole_spacing / 2 + hole_half + 0.025, cfg.hole_height - 0.015),
            hole_half_size=hole_half,
            hole_depth=cfg.hole_depth,
            hole_y=(-cfg.hole_spacing / 2, cfg.hole_spacing / 2),
            hole_z=cfg.hole_height,
        )
        self.pegs = [
            build_box_actor(
                self.scene, name, [L, r, r], cfg.colors[name], sapien.Pose(p=[-0.15, y, r])
            )
            for name, y in (("peg1", -0.1), ("peg2", 0.1))
        ]
        self.block = build_side_hole_block(
            self.scene, "block", self.geometry, cfg.colors["block"], sapien.Pose(p=[0.12, 0, 0])
        )
        self._grasp = GraspDetector(self.agent, self.pegs)
        dev = self.device
        self._peg_cols = [self.object_index["peg1"], self.object_index["peg2"]]
        self._hole_cols = [self.object_index["hole1"], self.object_index["hole2"]]
        self._peg_ids = torch.tensor(self._peg_cols, device=dev)
        self._hole_ids = torch.tensor(self._hole_cols, device=dev)
        # object index -> position among the pegs / among the holes ([N, peg, hole] relations)
        self._peg_slot = torch.zeros(len(self.objects), dtype=torch.long, device=dev)
        self._peg_slot[self._peg_ids] = torch.arange(2, device=dev)
        self._hole_slot = torch.zeros(len(self.objects), dtype=torch.long, device=dev)
        self._hole_slot[self._hole_ids] = torch.arange(2, device=dev)
        # hole1 is the hole at -y in the block frame (the robot's right), hole2 at +y
        self._mouths = torch.tensor(self.geometry.hole_mouths(), device=dev)  # [2, 3]
        self._hole_half = hole_half

    def _initialize_task(self, env_idx: torch.Tensor, options: dict) -> None:
        cfg = self.config
        b, dev = len(env_idx), self.device
        rng = self._batched_episode_rng[env_idx]
        block_xy = torch.as_tensor(
            rng.uniform(cfg.block_xy_low, cfg.block_xy_high), dtype=torch.float32, device=dev
        )
        block_yaw = torch.as_tensor(
            rng.uniform(-cfg.block_yaw_range, cfg.block_yaw_range), dtype=torch.float32, device=dev
        )
        self.block.set_pose(
            Pose.create_from_pq(
                p=torch.cat([block_xy, torch.zeros((b, 1), device=dev)], 1), q=yaw_quat(block_yaw)
            )
        )
        lo, hi = cfg.peg_xy_low, cfg.peg_xy_high
        p1 = sample_xy(rng, lo, hi, device=dev, what="peg1")
        p2 = sample_xy(rng, lo, hi, [(p1, cfg.peg_separation)], device=dev, what="peg2")
        yaws = torch.as_tensor(
            rng.uniform(-cfg.peg_yaw_range, cfg.peg_yaw_range, size=2),
            dtype=torch.float32,
            device=dev,
        )
        z = torch.full((b, 1), cfg.peg_half_width, device=dev)
        for peg, xy, yaw in ((self.pegs[0], p1, yaws[:, 0]), (self.pegs[1], p2, yaws[:, 1])):
            peg.set_pose(Pose.create_from_pq(p=torch.cat([xy, z], 1), q=yaw_quat(yaw)))

    # ----------------------------------------------------------------------------------------
    # Features

    def _object_poses_world(self) -> torch.Tensor:
        block = self.block.pose.raw_pose  # [N, 7]
        n = block.shape[0]
        q = block[:, None, 3:].expand(n, 2, 4)
        mouths = block[:, None, :3] + quat_apply(q, self._mouths[None].expand(n, 2, 3))
        poses = [None] * len(self.objects)
        for k in range(2):
            poses[self._peg_cols[k]] = self.pegs[k].pose.raw_pose
            poses[self._hole_cols[k]] = torch.cat([mouths[:, k], q[:, k]], -1)
        return torch.stack(poses, dim=1)

    def _object_grasped(self) -> torch.Tensor:
        out = torch.zeros((self.num_envs, len(self.objects)), dtype=torch.bool, device=self.device)
        out[:, self._peg_ids] = self._grasp()
        return out

    def _feature_extras(self) -> dict[str, torch.Tensor]:
        n, cfg = self.num_envs, self.config
        peg = torch.tensor(
            [cfg.peg_half_length, cfg.peg_half_width, cfg.peg_half_width], device=self.device
        ).expand(n, 3)
        hole = torch.tensor([self._hole_half, cfg.hole_depth], device=self.device).expand(n, 2)
        return {"peg1": peg, "peg2": peg, "hole1": hole, "hole2": hole}

    def _step_state_extra(self, pose: torch.Tensor) -> dict[str, torch.Tensor]:
        """Peg/hole relations once per step: insertion geometry for every (peg, hole) pair."""
        cfg = self.config
        pegs, holes = pose[:, self._peg_ids], pose[:, self._hole_ids]  # [N, 2, 7]
        u = local_x_axis(pegs[..., 3:])  # peg axes [N, 2, 3]
        a = local_x_axis(holes[..., 3:])  # hole axes (into the block) [N, 2, 3]
        cos = (u[:, :, None] * a[:, None]).sum(-1)  # [N, peg, hole]
        sign = torch.where(cos >= 0, 1.0, -1.0)
        lead = pegs[:, :, None, :3] + (sign * cfg.peg_half_length)[..., None] * u[:, :, None]
        rel = lead - holes[:, None, :, :3]  # lead end relative to the mouth [N, peg, hole, 3]
        depth = (rel * a[:, None]).sum(-1)
        lateral = rel - depth[..., None] * a[:, None]
        lateral_z = lateral[..., 2].abs()
        lateral_y = torch.linalg.norm(lateral[..., :2], dim=-1)
        margin = self._hole_half + 0.003
        inserted = (
            (depth >= cfg.min_insertion)
            & (depth <= cfg.hole_depth + 0.005)
            & (lateral_y <= margin)
            & (lateral_z <= margin)
            & (cos.abs() >= math.cos(cfg.max_insert_angle))
        )
        in_any = inserted.any(-1)  # [N, peg]
        on_table = ((pegs[..., 2] - cfg.peg_half_width).abs() < 0.01) & ~in_any
        # per-pair lateral offset of the peg centre from the hole axis, for the Insert reward
        c_rel = pegs[:, :, None, :3] - holes[:, None, :, :3]
        c_lat = c_rel - (c_rel * a[:, None]).sum(-1, keepdim=True) * a[:, None]
        return {
            "inserted": inserted,
            "depth": depth,
            "lead_lateral": torch.linalg.norm(lateral, dim=-1),
            "centre_lateral": torch.linalg.norm(c_lat, dim=-1),
            "on_table": on_table,
        }

    def _pair(self, s: StepState, key: str, p: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        """Look up a [N, peg, hole] relation for object indices p, h ([B, K]) -> [N, K]."""
        return s.extra[key][s.env_arange, self._peg_slot[p], self._hole_slot[h]]

    # ----------------------------------------------------------------------------------------
    # Predicates

    @classifier("HandEmpty")
    def classify_hand_empty(self, s: StepState) -> torch.Tensor:
        return ~s.grasped.any(-1)

    @classifier("Holding")
    def classify_holding(self, s: StepState, p: torch.Tensor) -> torch.Tensor:
        return s.take(s.grasped, p)

    @classifier("OnTable")
    def classify_on_table(self, s: StepState, p: torch.Tensor) -> torch.Tensor:
        return s.extra["on_table"][s.env_arange, self._peg_slot[p]]

    @classifier("In")
    def classify_in(self, s: StepState, p: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        return self._pair(s, "inserted", p, h)

    @classifier("IsClear")
    def classify_is_clear(self, s: StepState, h: torch.Tensor) -> torch.Tensor:
        return ~s.extra["inserted"].any(1)[s.env_arange, self._hole_slot[h]]

    # ----------------------------------------------------------------------------------------
    # Scripted skills and operator rewards

    def waypoint_controllers(
        self, config: ScriptedSkillConfig | None = None
    ) -> dict[str, WaypointController]:
        """Privileged waypoint controllers per lifted operator (league_ms.envs.scripted)."""
        cfg = self.config
        return {
            "Pick": TopDownPick(self, GRASP_PERIOD_PEG, lift_height=0.12, config=config),
            "Insert": SideInsert(self, cfg.peg_half_length, depth=cfg.seat_depth, config=config),
        }

    # ----------------------------------------------------------------------------------------
    # Transition primitives (paper Sec. III-B)

    @transition("Pick", target=0)
    def transition_pick(self, s: StepState, args: torch.Tensor, height: float) -> TransitionGoal:
        """TCP `height` above peg ?p's centre, open, fingers across the peg (the grasp yaw,
        modulo a half turn, nearest the controller's)."""
        peg = s.take(s.pose, args[:, :1])[:, 0]
        target_yaw = yaw_of(self.arm_target()[1])
        yaw = nearest_symmetric_yaw(target_yaw, yaw_of(peg[:, 3:]), GRASP_PERIOD_PEG)
        return approach_goal(peg[:, :3], yaw, height, control.GRIPPER_OPEN)

    def hole_frame(self, feats: dict[str, torch.Tensor], obj: torch.Tensor) -> ObjectFrame:
        """Insert's object frame (league_ms.envs.extract): every hole is shown as hole1, its
        mouth moved onto hole1's, and turned so that its axis points along the base's +x
        (the block's yaw taken out), so dx pushes along the hole axis whatever the block's yaw.
        Why the move: the one Insert policy, learned mostly on hole1 (the first insertion of
        the training goal), put peg1 into hole2, 11 cm to the left, in about half the attempts
        (test goal 2). Why the turn: from the primitive's pre-insert pose, 8 steps of a constant
        1 cm push along the hole axis, then opening, inserted 10 of 10 (seeds 600-609, block
        yaws -0.19..0.15 rad); the same push along base x inserted 2 of 10, those with the
        block within 0.04 rad of square. Without the turn a policy must learn a dx/dy ratio
        that depends on the block's yaw, to within the hole's clearance (~3 deg)."""
        mouths = torch.stack([feats[self.objects[i].name][:, :7] for i in self._hole_cols], 1)
        rows = torch.arange(len(obj), device=obj.device)
        own, ref = mouths[rows, self._hole_slot[obj]], mouths[:, 0]  # hole1 first
        return ObjectFrame(pivot=own[:, :2], to=ref[:, :2], turn=yaw_of(own[:, 3:7]))

    @transition("Insert", target=1, held=0, frame="hole_frame")
    def transition_insert(self, s: StepState, args: torch.Tensor, height: float) -> TransitionGoal:
        """The pre-insert pose: the held peg ?p on the axis of hole ?h, its end that points
        into the hole leading, `height` out from the hole's mouth (the side-hole reading of the
        paper's "0.04 m higher"); the peg is turned about the vertical onto the hole axis."""
        peg = s.take(s.pose, args[:, :1])[:, 0]
        hole = s.take(s.pose, args[:, 1:2])[:, 0]
        u, a = local_x_axis(peg[:, 3:]), local_x_axis(hole[:, 3:])
        lead = torch.where(((u * a).sum(-1) >= 0)[:, None], u, -u)
        turn = wrap_angle(torch.atan2(a[:, 1], a[:, 0]) - torch.atan2(lead[:, 1], lead[:, 0]))
        centre_at_mouth = hole[:, :3] - self.config.peg_half_length * a
        return carry_goal(s.tcp, peg, centre_at_mouth, height, turn=turn, along=-a)

    @operator_reward("Pick")
    def reward_pick(self, s: StepState, p: torch.Tensor) -> torch.Tensor:
        """Pick(p), robosuite-style stages, each in [0, 1], sum / 3:

        - reach = 1 - tanh(10 d), d = |TCP - peg centre| (m) (the paper's Pick reward);
        - grasp = 1 if Holding(p);
        - lift = grasp * clip((z_p - peg half width) / lift_height, 0, 1).
        1 exactly when the effects hold (Holding(p), not HandEmpty, not OnTable(p)).
        """
        peg = s.take(s.pose, p)[:, 0, :3]
        d = torch.linalg.norm(s.tcp[:, :3] - peg, dim=-1)
        reach = 1.0 - torch.tanh(10.0 * d)
        grasp = s.take(s.grasped, p)[:, 0].float()
        lift = ((peg[:, 2] - self.config.peg_half_width) / self.config.lift_height).clamp(0, 1)
        return (reach + grasp + grasp * lift) / 3.0

    @operator_reward("Insert")
    def reward_insert(self, s: StepState, p: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        """Insert(p, h), stages each in [0, 1], sum / 3:

        - align = (1 - tanh((e + c) / align_scale)) while Holding(p) or In(p, h), where e and c
          are the distances (m) of the peg's leading end and of its centre from the hole axis
          line: steep at the hole's scale, so a peg that yaws or droops in the grasp on its way
          in loses most of it;
        - depth = clip((d + approach_depth) / (seat_depth + approach_depth), 0, 1), d the depth
          of the leading end (m, negative outside the mouth), counted only while the leading end
          is within the hole's cross-section (lined up): it rises from `approach_depth` out,
          beyond where the primitive leaves the peg, and is full at `seat_depth`, not at
          `min_insertion`, because only a peg released from there stays In;
        - release = In(p, h) * commanded gripper opening (`StepState.gripper_command`) * seated,
          seated = clip((d - min_insertion) / (seat_depth - min_insertion), 0, 1): opening pays
          only as the peg nears the seat. (It paid in proportion to the depth term, 0.82 at
          2.4 cm, and a learner half-opened there: the peg drooped in the loose grasp, jammed,
          and In broke when it let go.)
        1 exactly when the effects hold (In(p, h), HandEmpty, not Holding(p), not IsClear(h)).
        """
        held = s.take(s.grasped, p)[:, 0]
        inserted = self._pair(s, "inserted", p, h)[:, 0]
        e = self._pair(s, "lead_lateral", p, h)[:, 0]
        c = self._pair(s, "centre_lateral", p, h)[:, 0]
        cfg = self.config
        align = (held | inserted).float() * (1.0 - torch.tanh((e + c) / cfg.align_scale))
        lined_up = (e <= self._hole_half).float()
        out, seat = cfg.approach_depth, cfg.seat_depth
        d = self._pair(s, "depth", p, h)[:, 0]
        depth = lined_up * ((d + out) / (seat + out)).clamp(0, 1)
        seated = ((d - cfg.min_insertion) / (seat - cfg.min_insertion)).clamp(0, 1)
        release = inserted.float() * s.gripper_command * seated
        return (align + depth + release) / 3.0
