"""LeagueTaskEnv: a ManiSkill3 task with LEAGUE's symbolic interface (paper Sec. III-A).

A task is a Panda on a table plus typed objects o, each with a feature vector x(o) (pose: position
and wxyz quaternion in the robot base frame, then type-specific features). The task's PDDL domain
names predicates and lifted operators; the env binds every predicate to a batched classifier and
every lifted operator to a dense operator-guided reward R_psi in [0, 1]. Per step, `evaluate()`
computes the ground-atom tensor once (`info["atoms"]`, bool [num_envs, n_atoms], columns in
`self.atom_index` order), success (the goal atoms hold) and the task progress along the oracle plan.

Everything per step is batched over envs on `self.device`: classifiers and rewards take object
indices as tensors, so one call serves all envs even when they execute different ground operators.
Python loops run over predicates and lifted operators (a handful), never over envs.

How to add a task (see tasks/stack_at_target.py for a complete one)
------------------------------------------------------------------
1. Write `tasks/pddl/<task>/domain.pddl` (predicates + operators) and one problem file per goal:
   `train.pddl` and named test goals `test_<name>.pddl`. All problems must declare the same
   objects; their `:init` is a placeholder (the env parses the real initial state).
2. Subclass `LeagueTaskEnv`, register it with `@register_env("<Task>-v0", max_episode_steps=...)`,
   and set the class attributes `PDDL_DIR` (that folder) and `FEATURE_LAYOUTS` (type name ->
   `FeatureLayout` of the extras after the pose; subtypes fall back to their parent's layout).
3. Build the scene in `_load_task_scene(options)` (use `league_ms.envs.building`; the table and
   robot already exist) and place objects in `_initialize_task(env_idx, options)` with
   `self._batched_episode_rng[env_idx]` for per-env randomness.
4. Implement `_object_poses_world()` -> [num_envs, n_objects, 7] world poses in `self.objects`
   order, and optionally `_object_grasped()` and `_feature_extras()`.
5. Bind each PDDL predicate with a method decorated `@classifier("Name")`: it receives the cached
   `StepState` and one index tensor per argument (shape [B, K], B in {1, num_envs}) and returns a
   bool [num_envs, K]. Bind each lifted operator with `@operator_reward("Name")`: it receives the
   `StepState` and per-env index tensors [num_envs, 1] and returns the *shaped* reward in [0, 1];
   the base sets R = 1 exactly where the ground operator's effects hold (and caps the shaped value
   below 1 elsewhere). Document every term in the method's docstring.
6. Give each operator that has an object or placement position of interest its transition
   primitive: a method decorated `@transition("Name", target=i, held=j)` returning the
   primitive's `TransitionGoal` (league_ms.envs.transitions); the executors use it.
7. Put any non-simulator task state (e.g. a target pose) in `_task_state()` / `_set_task_state()`
   so save/restore round-trips it, and import the module in `tasks/__init__.py`.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import sapien
import torch
from mani_skill.agents.robots import Panda
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.scene_builder.table import TableSceneBuilder
from mani_skill.utils.structs import Pose

from league_ms.envs import control
from league_ms.envs.geometry import quat_apply, quat_multiply
from league_ms.envs.symbolic_env import (  # noqa: F401  (the task-authoring API, re-exported)
    POSE_DIM,
    SHAPED_REWARD_CAP,
    FeatureLayout,
    StepState,
    SymbolicTaskMixin,
    TaskDefinitionError,
    TaskEnvConfig,
    TaskPlanError,
    TaskSymbols,
    _select_rows,
    classifier,
    load_task_symbols,
    operator_reward,
    task_progress,
)
from league_ms.envs.transitions import transition  # noqa: F401

ROBOT_BASE_POSE = sapien.Pose(p=[-0.615, 0.0, 0.0])
"""Where the Panda stands (ManiSkill's tabletop convention; the table top is z = 0)."""

REST_QPOS = np.array(
    [0.0, np.pi / 8, 0.0, -np.pi * 5 / 8, 0.0, np.pi * 3 / 4, np.pi / 4, 0.04, 0.04]
)
"""Panda rest configuration (ManiSkill's `rest` keyframe); TCP pointing down, fingers open."""


# --------------------------------------------------------------------------------------------
# The environment base class


class LeagueTaskEnv(SymbolicTaskMixin, BaseEnv):
    """Base of all LEAGUE tasks; see the module docstring for how to add one.

    Extra constructor arguments (besides BaseEnv's): `goal` (a problem name from PDDL_DIR, default
    TRAIN_GOAL), `config` (a TaskEnvConfig subclass instance) and `control_mode` which defaults
    to "pd_ee_5dof" (the paper's 5-DoF action, league_ms.envs.control); any ManiSkill Panda mode
    such as "pd_ee_target_delta_pose" or "pd_joint_delta_pos" is passed through unchanged.
    The symbols, rewards and oracle plan come from SymbolicTaskMixin (league_ms.envs.symbolic_env).
    """

    SUPPORTED_ROBOTS: ClassVar[list[str]] = ["panda"]
    SUPPORTED_REWARD_MODES = ("normalized_dense", "dense", "sparse", "none")
    RENDER_CAMERA_EYE: ClassVar[tuple[float, float, float]] = (0.35, -0.5, 0.45)
    """Where the 512x512 human render camera sits (world frame) ..."""
    RENDER_CAMERA_TARGET: ClassVar[tuple[float, float, float]] = (-0.02, 0.0, 0.02)
    """... and the point it looks at."""

    agent: Panda

    def __init__(
        self,
        *args: Any,
        goal: str | None = None,
        config: TaskEnvConfig | None = None,
        robot_uids: str = "panda",
        control_mode: str | None = control.FIVE_DOF_CONTROL_MODE,
        **kwargs: Any,
    ) -> None:
        self._init_symbolic(goal, config)
        self._five_dof = control_mode == control.FIVE_DOF_CONTROL_MODE
        self._arm_drive: tuple[torch.Tensor, torch.Tensor] | None = None
        super().__init__(
            *args,
            robot_uids=robot_uids,
            control_mode=control.BASE_CONTROL_MODE if self._five_dof else control_mode,
            **kwargs,
        )
        if self._five_dof:
            self.action_space, self.single_action_space = control.five_dof_action_space(
                self.num_envs
            )

    def reset(self, *, seed: Any = None, options: dict | None = None) -> Any:
        """ManiSkill's reset; a partial one (`options["env_idx"]`) keeps the controller targets
        of the other envs, which ManiSkill 3.0.1 resets in every env (its controllers reset
        after the reset mask is set back to all envs): a gripper squeezing a cube would get
        its measured (stalled) opening as target and let go, an integrating arm target would
        jump to the TCP."""
        idx = (options or {}).get("env_idx")
        if idx is None or not hasattr(self, "agent") or self.agent is None:
            return super().reset(seed=seed, options=options)
        keep = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        keep[torch.as_tensor(idx, device=self.device)] = False
        arm = control.arm_target_pose(self.agent)
        arm_raw = arm.raw_pose.clone() if arm is not None else None
        grip = control.gripper_target_qpos(self.agent)
        grip = grip.clone() if grip is not None else None
        out = super().reset(seed=seed, options=options)
        if bool(keep.any()):
            if arm_raw is not None:
                raw = control.arm_target_pose(self.agent).raw_pose.clone()
                raw[keep] = arm_raw[keep]
                self.agent.controller.controllers["arm"]._target_pose = Pose.create(raw)
            if grip is not None:
                control.restore_gripper_target(self.agent, grip[keep], keep.nonzero()[:, 0])
        return out

    def _setup_device_tables(self) -> None:
        """The symbolic tables (SymbolicTaskMixin) and the robot base transform, on self.device."""
        self._setup_symbolic_tables()
        dev = self.device
        self._base_p = torch.tensor(ROBOT_BASE_POSE.p, dtype=torch.float32, device=dev)
        q = torch.tensor(ROBOT_BASE_POSE.q, dtype=torch.float32, device=dev)
        self._base_q_inv = q * torch.tensor([1.0, -1.0, -1.0, -1.0], device=dev)
        self._base_rotated = not torch.allclose(q, torch.tensor([1.0, 0, 0, 0], device=dev))

    # ----------------------------------------------------------------------------------------
    # ManiSkill hooks

    @property
    def control_mode(self) -> str:
        return control.FIVE_DOF_CONTROL_MODE if self._five_dof else self.agent.control_mode

    @property
    def _default_sensor_configs(self) -> list[CameraConfig]:
        pose = sapien_utils.look_at(eye=[0.3, 0, 0.6], target=[-0.1, 0, 0.1])
        return [CameraConfig("base_camera", pose, 128, 128, np.pi / 2, 0.01, 100)]

    @property
    def _default_human_render_camera_configs(self) -> CameraConfig:
        pose = sapien_utils.look_at(list(self.RENDER_CAMERA_EYE), list(self.RENDER_CAMERA_TARGET))
        return CameraConfig("render_camera", pose, 512, 512, 1, 0.01, 100)

    def _load_agent(self, options: dict) -> None:
        super()._load_agent(options, ROBOT_BASE_POSE)
        # a reconfigure (evaluate_goal rebuilds the scene per episode) makes a new robot: the
        # joints cached for drive_arm_joints belong to the old one
        self.__dict__.pop("_arm_joints", None)

    def _load_scene(self, options: dict) -> None:
        self._setup_device_tables()
        self.table_scene = TableSceneBuilder(self, self.config.robot_init_qpos_noise)
        self.table_scene.build()
        self._load_task_scene(options)

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict) -> None:
        # The table is kinematic and never moves, so TableSceneBuilder.initialize (which would draw
        # the robot noise from env 0's RNG for every env) is not needed: each env uses its own RNG.
        with torch.device(self.device):
            noise = self._batched_episode_rng[env_idx].normal(
                0, self.config.robot_init_qpos_noise, len(REST_QPOS)
            )
            qpos = torch.as_tensor(REST_QPOS[None] + noise, dtype=torch.float32, device=self.device)
            qpos[:, -2:] = 0.04
            self.agent.reset(qpos)
            self.agent.robot.set_pose(ROBOT_BASE_POSE)
            self._initialize_task(env_idx, options)
        self.plan_stage[env_idx] = 0
        self._grasp_known[env_idx] = False  # episodes start with an open, empty gripper
        self._grasp_stale[env_idx] = True
        self._plan_pending = env_idx.clone()
        self._invalidate()

    def _after_control_step(self) -> None:
        self._grasp_stale[:] = False  # contacts are fresh again
        self._invalidate()

    def _step_action(self, action: Any) -> Any:
        if self._five_dof and action is not None and not isinstance(action, dict):
            a = torch.as_tensor(action, dtype=torch.float32, device=self.device)
            action = control.five_dof_to_ee_delta_pose(a)
            target = control.arm_target_pose(self.agent)
            if target is not None:
                tcp = self.agent.controller.controllers["arm"].ee_pose_at_base
                action = control.limit_target_lead(action, target.p, tcp.p)
        return super()._step_action(action)

    def step_state(self) -> StepState:
        """The StepState of the current simulator state (computed at most once per step)."""
        if self._state_cache is not None and self._state_cache[0] == self._cache_version:
            return self._state_cache[1]
        pose = self._to_base_frame(self._object_poses_world())
        tcp = self._to_base_frame(self.agent.tcp.pose.raw_pose)
        qpos = self.agent.robot.get_qpos()
        opening = (qpos[:, -2:].sum(-1) / 0.08).clamp(0.0, 1.0)
        command = self._gripper_command(opening)
        grasped = self._object_grasped()
        # Contact forces come from the last physics step, so right after a reset or a state
        # restore they describe the old state; use the flags known for the new one instead.
        grasped = torch.where(self._grasp_stale[:, None], self._grasp_known, grasped)
        s = StepState(pose, tcp, opening, command, grasped, self._step_state_extra(pose))
        self._state_cache = (self._cache_version, s)
        return s

    def _gripper_command(self, opening: torch.Tensor) -> torch.Tensor:
        """[N] the gripper controller's finger target in [0, 1] over its range (StepState);
        the measured opening where the control mode has no joint-position gripper."""
        target = control.gripper_target_qpos(self.agent)
        if target is None:
            return opening
        ctrl = self.agent.controller.controllers["gripper"]
        lo = float(np.asarray(ctrl.config.lower, dtype=np.float64).ravel()[0])
        hi = float(np.asarray(ctrl.config.upper, dtype=np.float64).ravel()[0])
        return ((target[:, 0] - lo) / (hi - lo)).clamp(0.0, 1.0).to(opening.dtype)

    def _to_base_frame(self, world: torch.Tensor) -> torch.Tensor:
        """World poses [..., 7] -> robot base frame. The Panda's root never moves (fixed base at
        ROBOT_BASE_POSE), so this is a constant transform: a subtraction when it has no rotation."""
        p = world[..., :3] - self._base_p
        if self._base_rotated:
            q_inv = self._base_q_inv.expand((*world.shape[:-1], 4))
            return torch.cat([quat_apply(q_inv, p), quat_multiply(q_inv, world[..., 3:])], -1)
        return torch.cat([p, world[..., 3:]], -1)

    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict) -> torch.Tensor:
        """Staged oracle-plan reward for plan-free baselines: stages achieved + current R_psi."""
        return info["task_progress"] * self.plan_len.float()

    def compute_normalized_dense_reward(
        self, obs: Any, action: torch.Tensor, info: dict
    ) -> torch.Tensor:
        return info["task_progress"]

    def _get_obs_extra(self, info: dict) -> dict[str, torch.Tensor]:
        s = self.step_state()
        obs = {"tcp_pose": s.tcp}
        if self.obs_mode_struct.use_state:
            obs.update({f"x_{name}": x for name, x in self.object_features().items()})
        return obs

    # ----------------------------------------------------------------------------------------
    # Save / restore

    # ----------------------------------------------------------------------------------------
    # Scene hooks of task subclasses (their symbolic hooks: SymbolicTaskMixin)

    def _load_task_scene(self, options: dict) -> None:
        raise NotImplementedError

    def _initialize_task(self, env_idx: torch.Tensor, options: dict) -> None:
        raise NotImplementedError

    # ----------------------------------------------------------------------------------------
    # Controller state the skills and primitives read (league_ms.envs.control)

    def arm_target(self) -> tuple[torch.Tensor, torch.Tensor] | None:
        """The 5-DoF controller's target TCP pose, robot base frame: ([N, 3], [N, 4] wxyz), or
        None where the arm tracks no pose target (joint-space modes)."""
        target = control.arm_target_pose(self.agent)
        return None if target is None else (target.p, target.q)

    def gripper_hold_action(self) -> torch.Tensor:
        """[N] normalised gripper action that keeps each env's current finger target."""
        return control.gripper_hold_action(self.agent)

    def drive_arm_joints(self, env_mask: torch.Tensor, qpos: torch.Tensor) -> None:
        """For the next control step only: drive the arm joints of the envs in `env_mask` to
        `qpos` [N, 7] instead of where the 5-DoF controller would send them (a motion primitive
        executing a joint path in some envs while policies act in the others)."""
        self._arm_drive = (env_mask.to(self.device).clone(), qpos.to(self.device).clone())

    def resync_arm_target(self, env_mask: torch.Tensor) -> None:
        """Set the 5-DoF controller's target to the measured TCP pose in the envs of `env_mask`
        (after `drive_arm_joints` moved them), the other envs' targets untouched."""
        control.resync_controller_targets(self.agent.controller, env_mask.to(self.device))

    def _before_control_step(self) -> None:
        super()._before_control_step()
        if self._arm_drive is None:
            return
        mask, qpos = self._arm_drive
        self._arm_drive = None
        robot = self.agent.robot
        if not hasattr(self, "_arm_joints"):
            from league_ms.motion.robot_model import ARM_JOINTS

            self._arm_joints = [robot.joints_map[name] for name in ARM_JOINTS]
        if self.gpu_sim_enabled:
            saved = self.scene._reset_mask.clone()
            self.scene._reset_mask[:] = False
            self.scene._reset_mask[mask] = True
            try:
                robot.set_joint_drive_targets(qpos[mask], joints=self._arm_joints)
            finally:
                self.scene._reset_mask = saved
            self.scene.px.gpu_apply_articulation_target_position()
        elif bool(mask[0]):
            robot.set_joint_drive_targets(qpos[:1], joints=self._arm_joints)

    def get_state_dict(self, env_idx: torch.Tensor | None = None) -> dict:
        """Simulator + controller + task state (oracle plan, stage, task extras), [N, ...] each.

        With `env_idx`, only those envs' rows (the batch set_state_dict(state, env_idx) expects).
        """
        state = super().get_state_dict()
        grip = control.gripper_target_qpos(self.agent)
        if grip is not None:
            state.setdefault("controller", {})["gripper"] = {"target_qpos": grip.clone()}
        state["task"] = {
            "plan_ops": self.plan_ops.clone(),
            "plan_len": self.plan_len.clone(),
            "plan_stage": self.plan_stage.clone(),
            "grasped": self.step_state().grasped.clone(),
            **{k: v.clone() for k, v in self._task_state().items()},
        }
        if env_idx is not None:
            state = _select_rows(state, torch.as_tensor(env_idx, device=self.device))
        return state

    def set_state_dict(self, state: dict, env_idx: torch.Tensor | None = None) -> None:
        """Restore envs env_idx (all if None) from a state with batch = len(env_idx).

        Task state goes first, under a reset mask of env_idx (so task setters see the same batch
        as in `_initialize_task`); the simulator state follows, and BaseEnv then pushes all
        pose changes to the GPU buffers in one go.
        """
        idx = (
            torch.arange(self.num_envs, device=self.device)
            if env_idx is None
            else torch.as_tensor(env_idx, device=self.device)
        )
        task = state.get("task")
        if task is not None:
            self.plan_ops[idx] = task["plan_ops"].to(self.device)
            self.plan_len[idx] = task["plan_len"].to(self.device)
            self.plan_stage[idx] = task["plan_stage"].to(self.device)
            if "grasped" in task:
                self._grasp_known[idx] = task["grasped"].to(self.device)
                self._grasp_stale[idx] = True
            mask = self.scene._reset_mask.clone()
            self.scene._reset_mask[:] = False
            self.scene._reset_mask[idx] = True
            try:
                self._set_task_state(task, idx)
            finally:
                self.scene._reset_mask = mask
        sim = {k: v for k, v in state.items() if k in ("actors", "articulations")}
        super().set_state_dict(sim, env_idx)
        target = state.get("controller", {}).get("arm", {}).get("target_pose")
        current = control.arm_target_pose(self.agent)
        if target is not None and current is not None:
            raw = current.raw_pose.clone()
            raw[idx] = target.to(self.device)
            self.agent.controller.controllers["arm"]._target_pose = Pose.create(raw)
        grip = state.get("controller", {}).get("gripper", {}).get("target_qpos")
        if grip is not None:
            control.restore_gripper_target(self.agent, grip, idx)
        self._invalidate()
