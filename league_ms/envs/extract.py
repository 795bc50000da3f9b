"""EXTRACT(x, op) (paper Sec. III-B, feudal state abstraction): a skill's observation.

The robot state followed by the features x(o) of the operator's parameter objects, in parameter
order, and nothing else, so every ground instance of a lifted operator shares one policy
(Pick(cube1, table) and Pick(cube2, target) differ only in what fills the slots). With
`full_state` every object's features and a one-hot of the binding instead (the Symb+RL
ablation). The layout depends on the lifted operator only; it is saved with the skill's weights.

Object frame: where the task declares a `frame` for the operator's transition primitive
(`@transition(..., frame="method")`), the observation is taken with the scene moved and turned
about the vertical as that method says (an `ObjectFrame`: StowHammer shows every drawer as
cabinet0's), and the policy's dx, dy are turned back before they reach the controller
(`SkillObservation.env_action`). Why: Pull of a drawer in front of the robot that opens toward
it and Pull of one to its left that opens sideways are one motion in the drawer's frame but two
in the base frame; the one shared policy, learned on the first, pulled the second diagonally
until it bound (and, shown it turned but not moved, it still pushed toward where the first
drawer stands). z is left alone: heights mean the same everywhere.
"""

from __future__ import annotations

from typing import Any

import torch

from league_ms.envs import control
from league_ms.envs.geometry import quat_multiply, turn_xy, yaw_quat
from league_ms.envs.symbolic_env import POSE_DIM
from league_ms.envs.transitions import ObjectFrame
from league_ms.learning.layout import ObservationLayout
from league_ms.symbolic.structs import LiftedOperator

ROBOT_SEGMENTS: tuple[tuple[str, int], ...] = (
    ("robot.tcp_pos", 3),
    ("robot.tcp_rot6d", 6),
    ("robot.gripper_opening", 1),
    ("robot.target_lead", 3),
)
"""The robot state at the head of every skill observation (robot base frame):

TCP position (m); TCP orientation as the first two columns of its rotation matrix (continuous,
unlike a quaternion of a downward gripper, whose w hovers around 0 where the sign flips); the
finger opening in [0, 1]; and how far the 5-DoF controller's target leads the TCP, in units of
one full-scale action step (0.1 m): hidden state otherwise, since pd_ee_target_delta_pose
integrates on the target, which runs ahead of a blocked or lagging arm.
"""

REL_TCP = "rel_tcp"
"""Per-object segment `<object>.rel_tcp`: object position minus TCP position (m, base frame),
robosuite's `gripper_to_<object>_pos` observable. The same numbers are in the absolute poses,
but a reaching policy learns far faster from the difference than from two ~0.6 m values."""


class SkillEnvError(RuntimeError):
    """A SkillEnv was set up inconsistently (operator, pool, control mode, config)."""


def quat_to_rot6d(q: torch.Tensor) -> torch.Tensor:
    """[..., 6]: first two columns of the rotation matrix of wxyz quaternions q [..., 4]."""
    w, x, y, z = q.unbind(-1)
    c0 = torch.stack((1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)), -1)
    c1 = torch.stack((2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)), -1)
    return torch.cat((c0, c1), -1)


class SkillObservation:
    """EXTRACT(x, op) for one lifted operator of a task: a fixed layout, batched over envs.

    A parameter may be bound by objects of different types (Pick's ?s: a cube, the target or
    the table); its segments are the union of those types' feature blocks by name, in order of
    first appearance, and an object without a block gets zeros there. So the observation size
    depends on the lifted operator only, and Pick(cube1, table) and Pick(cube2, target) share
    one policy. The result is used by SkillEnv and by whoever executes the skill (the planner).
    """

    def __init__(
        self,
        env: Any,
        operator: LiftedOperator | str,
        full_state: bool = False,
        relative_positions: bool = True,
    ) -> None:
        name = operator.name if isinstance(operator, LiftedOperator) else operator
        ops = {op.name: op for op in env.operators}
        if name not in ops:
            raise SkillEnvError(f"{type(env).__name__} has no lifted operator {name!r}")
        self.env = env
        self.operator = ops[name]
        self.full_state = full_state
        self.relative_positions = relative_positions
        segments: list[tuple[str, int]] = list(ROBOT_SEGMENTS)
        # per slot: (segment-name prefix, [(block name, size)], objects that may fill it)
        self._slots: list[tuple[str, list[tuple[str, int]], list[int]]] = []
        if full_state:
            for i, o in enumerate(env.objects):
                lay = env.feature_layout(o)
                self._slots.append((o.name, [("pose", POSE_DIM), *lay.extras], [i]))
            for v in self.operator.parameters:
                segments.append((f"{v.name}.onehot", len(env.objects)))
        else:
            for v in self.operator.parameters:
                members = [i for i, o in enumerate(env.objects) if o.is_instance(v.type)]
                if not members:
                    raise SkillEnvError(
                        f"{type(env).__name__}: no object can bind {v} of {self.operator.name}"
                    )
                blocks: dict[str, int] = {"pose": POSE_DIM}
                for i in members:
                    for block, size in env.feature_layout(env.objects[i]).extras:
                        if blocks.setdefault(block, size) != size:
                            raise SkillEnvError(
                                f"feature block {block!r} has sizes {blocks[block]} and {size} "
                                f"among the objects that can bind {v} of {self.operator.name}"
                            )
                self._slots.append((v.name, list(blocks.items()), members))
        slot_segments = []
        for prefix, blocks, _ in self._slots:
            slot_segments += [(f"{prefix}.{b}", n) for b, n in blocks]
            if relative_positions:
                slot_segments.append((f"{prefix}.{REL_TCP}", 3))
        if full_state:  # objects first, then the binding one-hots after them
            segments = (
                segments[: len(ROBOT_SEGMENTS)] + slot_segments + segments[len(ROBOT_SEGMENTS) :]
            )
        else:
            segments += slot_segments
        self.layout = ObservationLayout.of(segments)
        self.dim = self.layout.dim
        self._n_objects = len(env.objects)
        spec = None if full_state else env.transitions.get(self.operator.name)
        self.frame_param: int | None = None
        """Parameter whose object frames the observation (None: the base frame)."""
        self.frame_method: str | None = None
        """The env method that frames it (`TransitionSpec.frame`)."""
        if spec is not None and spec.frame is not None:
            self.frame_param, self.frame_method = spec.target, spec.frame

    def object_frame(
        self, op_ids: torch.Tensor, feats: dict[str, torch.Tensor] | None = None
    ) -> ObjectFrame | None:
        """Where the skill sees its framing object, per env; None without an object frame."""
        if self.frame_param is None:
            return None
        env = self.env
        obj = env.op_tables.args[env.ground_operator_ids(op_ids)][:, self.frame_param]
        feats = env.object_features() if feats is None else feats
        return getattr(env, self.frame_method)(feats, obj)

    def env_action(self, action: torch.Tensor, op_ids: torch.Tensor) -> torch.Tensor:
        """The policy's [N, 5] action as the controller takes it: dx, dy turned from the
        object frame back into the base frame (unchanged without an object frame; dz, dyaw and
        the gripper mean the same in both)."""
        frame = self.object_frame(op_ids)
        if frame is None:
            return action
        out = action.clone()
        out[:, :2] = turn_xy(action[:, :2], frame.turn)
        return out

    def robot_state(self) -> torch.Tensor:
        env = self.env
        s = env.step_state()
        tcp = s.tcp
        target = env.arm_target()
        lead = torch.zeros_like(tcp[:, :3]) if target is None else target[0] - tcp[:, :3]
        return torch.cat(
            [
                tcp[:, :3],
                quat_to_rot6d(tcp[:, 3:]),
                s.gripper_opening[:, None],
                lead / control.POS_SCALE,
            ],
            -1,
        )

    def _slot_table(self, feats: dict[str, torch.Tensor], blocks, members) -> torch.Tensor:
        """[N, n_objects, D] features of every object laid out in one slot's blocks."""
        env = self.env
        n, dev = env.num_envs, env.device
        width = sum(size for _, size in blocks)
        table = torch.zeros((n, self._n_objects, width), device=dev)
        for i in members:
            o = env.objects[i]
            lay = env.feature_layout(o)
            x = feats[o.name]
            col = 0
            for block, size in blocks:
                if block == "pose" or block in dict(lay.extras):
                    table[:, i, col : col + size] = x[:, lay.slice(block)]
                col += size
        return table

    def __call__(self, op_ids: torch.Tensor) -> torch.Tensor:
        """[N, dim] observations for ground operators `op_ids` ([N] env.ground_operators ids)."""
        env = self.env
        ids = env.ground_operator_ids(op_ids)
        if bool((env.op_tables.lifted[ids] != env.operators.index(self.operator)).any()):
            raise SkillEnvError(f"EXTRACT of {self.operator.name} got another operator's ids")
        args = env.op_tables.args[ids]  # [N, max_arity]
        feats = env.object_features()
        robot = self.robot_state()
        arange = torch.arange(env.num_envs, device=env.device)
        xs = []
        for p, (_, blocks, members) in enumerate(self._slots):
            table = self._slot_table(feats, blocks, members)
            xs.append(table[:, members[0]] if self.full_state else table[arange, args[:, p]])
        frame = self.object_frame(op_ids, feats)
        if frame is not None:  # the scene turned by -turn about the pivot, the pivot moved
            f = (-frame.turn, frame.pivot, frame.to)
            robot = _frame_robot(robot, *f, fold=frame.fold_half_turn)
            xs = [_frame_pose(x, *f) for x in xs]
        parts = [robot]
        for x in xs:
            parts.append(x)
            if self.relative_positions:
                parts.append(x[:, :3] - robot[:, :3])
        if self.full_state:
            for p in range(len(self.operator.parameters)):
                parts.append(torch.nn.functional.one_hot(args[:, p], self._n_objects).float())
        return torch.cat(parts, -1)


def _frame_point(
    p: torch.Tensor, turn: torch.Tensor, pivot: torch.Tensor, to: torch.Tensor
) -> torch.Tensor:
    """[N, 3] points turned by `turn` about the vertical through `pivot` [N, 2] (x, y), the
    pivot then moved to `to` [N, 2]; z unchanged."""
    out = p.clone()
    out[:, :2] = to + turn_xy(p[:, :2] - pivot, turn)
    return out


def _frame_robot(
    robot: torch.Tensor,
    turn: torch.Tensor,
    pivot: torch.Tensor,
    to: torch.Tensor,
    fold: bool = False,
) -> torch.Tensor:
    """ROBOT_SEGMENTS in the object frame: the TCP position moved with the scene, both rotation
    columns and the controller's lead (directions) turned; `fold`: the gripper's half turn
    folded (`ObjectFrame.fold_half_turn`)."""
    out = robot.clone()
    out[:, 0:3] = _frame_point(robot[:, 0:3], turn, pivot, to)
    for col in (3, 6, 10):  # rot6d column 0, column 1, target lead
        out[:, col : col + 2] = turn_xy(robot[:, col : col + 2], turn)
    if not fold:
        return out
    # The parallel gripper is the same gripper turned a half turn about its axis, and the
    # primitive picks whichever half turn keeps the wrist near its centre, which differs
    # between a drawer in front and one to the side. Show the one whose x axis points along
    # the frame's +y (a half turn about the tool axis negates both rotation columns), so
    # the policy sees one grasp, not two.
    flip = out[:, 4] < 0.0
    out[:, 3:9] = torch.where(flip[:, None], -out[:, 3:9], out[:, 3:9])
    return out


def _frame_pose(
    x: torch.Tensor, turn: torch.Tensor, pivot: torch.Tensor, to: torch.Tensor
) -> torch.Tensor:
    """An object's features in the object frame: its pose (position, wxyz quaternion) moved and
    turned with the scene; the extras after the pose (sizes, extensions) stay as they are."""
    out = x.clone()
    out[:, 0:3] = _frame_point(x[:, 0:3], turn, pivot, to)
    out[:, 3:7] = quat_multiply(yaw_quat(turn), x[:, 3:7])
    return out
