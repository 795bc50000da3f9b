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

import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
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
from league_ms.envs.transitions import TransitionGoal, TransitionSpec
from league_ms.symbolic.grounding import ground
from league_ms.symbolic.parse import AtomIndex
from league_ms.symbolic.pddl import Domain, Problem, read_domain, read_problem
from league_ms.symbolic.structs import GroundAtom, GroundOperator, Object, Predicate, Task

POSE_DIM = 7
"""Position (3) + wxyz quaternion (4), robot base frame: the first features of every x(o)."""

SHAPED_REWARD_CAP = 0.99
"""Shaped rewards are capped here, so R_psi = 1 holds exactly when the effects hold."""

ROBOT_BASE_POSE = sapien.Pose(p=[-0.615, 0.0, 0.0])
"""Where the Panda stands (ManiSkill's tabletop convention; the table top is z = 0)."""

REST_QPOS = np.array(
    [0.0, np.pi / 8, 0.0, -np.pi * 5 / 8, 0.0, np.pi * 3 / 4, np.pi / 4, 0.04, 0.04]
)
"""Panda rest configuration (ManiSkill's `rest` keyframe); TCP pointing down, fingers open."""


def task_progress(
    stage: torch.Tensor, stage_reward: torch.Tensor, plan_len: torch.Tensor
) -> torch.Tensor:
    """Task progress (paper Sec. IV-B), the one definition every method reports.

    (completed plan operators + R_psi of the operator being executed) / plan length, in [0, 1]:
    the summed rewards of the plan's stages, normalised. `stage` counts the plan operators whose
    effects were reached in order; once stage == plan_len the progress is 1. Plan-free methods
    are scored along the env's oracle plan. An empty plan (goal true at the start) gives 1.
    """
    length = plan_len.clamp(min=1).to(stage_reward.dtype)
    r = torch.where(stage >= plan_len, torch.zeros_like(stage_reward), stage_reward)
    progress = (stage.to(stage_reward.dtype) + r) / length
    return torch.where(plan_len > 0, progress.clamp(0.0, 1.0), torch.ones_like(progress))


class TaskDefinitionError(ValueError):
    """A task's PDDL files and its Python bindings disagree (missing classifier, object, ...)."""


class TaskPlanError(RuntimeError):
    """The oracle planner found no plan for an env's parsed initial state and goal."""


# --------------------------------------------------------------------------------------------
# Declarations used by task subclasses


@dataclass(frozen=True)
class FeatureLayout:
    """The type-specific part of x(o), after the 7 pose values: named blocks with sizes."""

    extras: tuple[tuple[str, int], ...] = ()

    @property
    def dim(self) -> int:
        return POSE_DIM + sum(n for _, n in self.extras)

    def slice(self, name: str) -> slice:
        """Where feature block `name` ('pose' or an extra) sits inside x(o)."""
        if name == "pose":
            return slice(0, POSE_DIM)
        start = POSE_DIM
        for block, n in self.extras:
            if block == name:
                return slice(start, start + n)
            start += n
        raise KeyError(f"feature {name!r} is not in layout {['pose', *dict(self.extras)]}")


def classifier(predicate: str) -> Callable[[Callable], Callable]:
    """Mark a LeagueTaskEnv method as the batched classifier c_psi of PDDL predicate `predicate`."""

    def mark(fn: Callable) -> Callable:
        fn._league_classifier = predicate  # type: ignore[attr-defined]
        return fn

    return mark


def operator_reward(operator: str) -> Callable[[Callable], Callable]:
    """Mark a LeagueTaskEnv method as the shaped reward of lifted operator `operator`."""

    def mark(fn: Callable) -> Callable:
        fn._league_reward = operator  # type: ignore[attr-defined]
        return fn

    return mark


@dataclass
class TaskEnvConfig:
    """Settings shared by every LEAGUE task (task configs subclass this)."""

    robot_init_qpos_noise: float = 0.02
    """Std-dev (rad) of the Gaussian noise added to the Panda's rest joints at reset."""
    plan_search: str = "astar"
    """Search used for the oracle plan behind `task_progress` (see league_ms.symbolic.search)."""
    plan_heuristic: str = "hmax"
    """Heuristic of that search."""
    max_plan_len: int = 16
    """Capacity of the per-env plan buffer; a longer oracle plan raises TaskPlanError."""


@dataclass
class StepState:
    """Everything the classifiers and rewards read, computed once per env step (batched)."""

    pose: torch.Tensor
    """[N, n_objects, 7] object poses in the robot base frame (wxyz quaternions)."""
    tcp: torch.Tensor
    """[N, 7] TCP pose in the robot base frame."""
    gripper_opening: torch.Tensor
    """[N] finger opening in [0, 1] (1 = fully open)."""
    gripper_command: torch.Tensor
    """[N] how far the last action told the gripper to open, in [0, 1]: the gripper controller's
    finger target mapped linearly over its range (0 = the closing command -1, 1 = fully open).
    Rewards for letting go read this rather than `gripper_opening`: fingers squeezing an object
    stall on it, so the measured opening is flat (about half open on a 4 cm cube) over most of
    the gripper channel and gives an exploring policy no hint that opening pays."""
    grasped: torch.Tensor
    """[N, n_objects] bool: the Panda grasps the object (contact-force test)."""
    extra: dict[str, torch.Tensor] = field(default_factory=dict)
    """Task-specific batched quantities (velocities, derived frames, ...)."""
    env_arange: torch.Tensor = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.env_arange = torch.arange(self.pose.shape[0], device=self.pose.device)[:, None]

    @property
    def num_envs(self) -> int:
        return self.pose.shape[0]

    def take(self, t: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """Gather per-object values: t [N, n_obj, ...], idx [B, K] (B in {1, N}) -> [N, K, ...]."""
        return t[self.env_arange, idx]


@dataclass(frozen=True)
class TaskSymbols:
    """A task's PDDL definition: the domain and one problem per named goal (same objects)."""

    domain: Domain
    problems: dict[str, Problem]
    objects: tuple[Object, ...]
    """Sorted by name: the object order of features, poses and index tensors."""


@functools.cache
def load_task_symbols(pddl_dir: Path) -> TaskSymbols:
    """Read `domain.pddl` and every other `*.pddl` (a goal named by its stem) in `pddl_dir`."""
    pddl_dir = Path(pddl_dir)
    domain_file = pddl_dir / "domain.pddl"
    if not domain_file.is_file():
        raise TaskDefinitionError(f"no domain.pddl in {pddl_dir}")
    domain = read_domain(domain_file)
    problems = {
        p.stem: read_problem(p, domain)
        for p in sorted(pddl_dir.glob("*.pddl"))
        if p.name != "domain.pddl"
    }
    if not problems:
        raise TaskDefinitionError(f"{pddl_dir} has a domain but no problem (goal) files")
    object_sets = {name: frozenset(p.task.objects) for name, p in problems.items()}
    first_name, first = next(iter(object_sets.items()))
    for name, objs in object_sets.items():
        if objs != first:
            raise TaskDefinitionError(
                f"{pddl_dir}: problem {name!r} declares objects {sorted(map(str, objs))}, but "
                f"{first_name!r} declares {sorted(map(str, first))}; all goals of a task must "
                "share one object set"
            )
    return TaskSymbols(domain, problems, tuple(sorted(first)))


# --------------------------------------------------------------------------------------------
# The environment base class


class LeagueTaskEnv(BaseEnv):
    """Base of all LEAGUE tasks; see the module docstring for how to add one.

    Extra constructor arguments (besides BaseEnv's): `goal` (a problem name from PDDL_DIR, default
    TRAIN_GOAL), `config` (a TaskEnvConfig subclass instance) and `control_mode` which defaults
    to "pd_ee_5dof" (the paper's 5-DoF action, league_ms.envs.control); any ManiSkill Panda mode
    such as "pd_ee_target_delta_pose" or "pd_joint_delta_pos" is passed through unchanged.
    """

    SUPPORTED_ROBOTS: ClassVar[list[str]] = ["panda"]
    SUPPORTED_REWARD_MODES = ("normalized_dense", "dense", "sparse", "none")
    PDDL_DIR: ClassVar[Path]
    TRAIN_GOAL: ClassVar[str] = "train"
    FEATURE_LAYOUTS: ClassVar[Mapping[str, FeatureLayout]] = {}
    CONFIG_CLASS: ClassVar[type[TaskEnvConfig]] = TaskEnvConfig
    RENDER_CAMERA_EYE: ClassVar[tuple[float, float, float]] = (0.35, -0.5, 0.45)
    """Where the 512x512 human render camera sits (world frame) ..."""
    RENDER_CAMERA_TARGET: ClassVar[tuple[float, float, float]] = (-0.02, 0.0, 0.02)
    """... and the point it looks at."""
    _classifier_methods: ClassVar[dict[str, str]] = {}
    _reward_methods: ClassVar[dict[str, str]] = {}
    _transition_methods: ClassVar[dict[str, tuple[str, TransitionSpec]]] = {}

    agent: Panda

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        classifiers: dict[str, str] = {}
        rewards: dict[str, str] = {}
        transitions: dict[str, tuple[str, TransitionSpec]] = {}
        for klass in reversed(cls.__mro__):
            for attr, value in vars(klass).items():
                if hasattr(value, "_league_classifier"):
                    classifiers[value._league_classifier] = attr
                if hasattr(value, "_league_reward"):
                    rewards[value._league_reward] = attr
                if hasattr(value, "_league_transition"):
                    transitions[value._league_transition.operator] = (
                        attr,
                        value._league_transition,
                    )
        cls._classifier_methods = classifiers
        cls._reward_methods = rewards
        cls._transition_methods = transitions

    def __init__(
        self,
        *args: Any,
        goal: str | None = None,
        config: TaskEnvConfig | None = None,
        robot_uids: str = "panda",
        control_mode: str | None = control.FIVE_DOF_CONTROL_MODE,
        **kwargs: Any,
    ) -> None:
        self.config = config if config is not None else self.CONFIG_CLASS()
        if not isinstance(self.config, self.CONFIG_CLASS):
            raise TypeError(
                f"{type(self).__name__} needs a {self.CONFIG_CLASS.__name__} config, got "
                f"{type(self.config).__name__}"
            )
        self.symbols = load_task_symbols(Path(self.PDDL_DIR))
        self.goal_names: tuple[str, ...] = tuple(self.symbols.problems)
        self.goal_name = goal if goal is not None else self.TRAIN_GOAL
        if self.goal_name not in self.symbols.problems:
            raise TaskDefinitionError(
                f"{type(self).__name__}: unknown goal {self.goal_name!r}; goals in "
                f"{self.PDDL_DIR}: {list(self.goal_names)}"
            )
        self._five_dof = control_mode == control.FIVE_DOF_CONTROL_MODE
        self._setup_symbols()
        self._cache_version = 0
        self._state_cache: tuple[int, StepState] | None = None
        self._atoms_cache: tuple[int, torch.Tensor] | None = None
        self._plan_pending: torch.Tensor | None = None
        self._plan_cache: dict[tuple[bytes, str], list[GroundOperator]] = {}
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

    # ----------------------------------------------------------------------------------------
    # Symbolic set-up (once per env instance)

    def _setup_symbols(self) -> None:
        domain = self.symbols.domain
        self.objects: tuple[Object, ...] = self.symbols.objects
        self.object_index: dict[str, int] = {o.name: i for i, o in enumerate(self.objects)}
        self.types = domain.types
        missing = sorted(set(domain.predicates) - set(self._classifier_methods))
        if missing:
            raise TaskDefinitionError(
                f"{type(self).__name__}: no @classifier for predicate(s) {missing} of domain "
                f"{domain.name}"
            )
        missing = sorted(set(domain.operators) - set(self._reward_methods))
        if missing:
            raise TaskDefinitionError(
                f"{type(self).__name__}: no @operator_reward for operator(s) {missing} of domain "
                f"{domain.name}"
            )
        for o in self.objects:
            self.feature_layout(o)  # raises early when a type has no layout
        for name, (_, spec) in self._transition_methods.items():
            op = domain.operators.get(name)
            if op is None:
                continue  # a shared base declares it for tasks whose domains have it
            arity = len(op.parameters)
            if spec.target >= arity or (spec.held is not None and spec.held >= arity):
                raise TaskDefinitionError(
                    f"{type(self).__name__}: @transition of {name} names parameter "
                    f"{max(spec.target, spec.held or 0)}, but {name} has {arity}"
                )
        self.predicates: tuple[Predicate, ...] = tuple(
            p.with_classifier(functools.partial(_classify_one, p.name))
            for p in domain.predicates.values()
        )
        self.operators = tuple(domain.operators.values())
        self.atom_index = AtomIndex.build(self.objects, self.predicates)
        self.ground_operators: tuple[GroundOperator, ...] = tuple(
            ground(self.objects, self.operators)
        )
        self.ground_operator_index = {op: i for i, op in enumerate(self.ground_operators)}

    def _setup_device_tables(self) -> None:
        """Index tensors on self.device: predicate blocks, ground-operator masks, goal masks."""
        dev = self.device
        self._pred_blocks: list[tuple[str, int, int, list[torch.Tensor]]] = []
        start = 0
        atoms = self.atom_index.atoms
        for pred in self.predicates:
            end = start
            while end < len(atoms) and atoms[end].predicate.name == pred.name:
                end += 1
            if end == start:
                continue
            args = [
                torch.tensor(
                    [self.object_index[a.objects[i].name] for a in atoms[start:end]], device=dev
                )[None]
                for i in range(pred.arity)
            ]
            self._pred_blocks.append((self._classifier_methods[pred.name], start, end, args))
            start = end
        n_ops, n_atoms = len(self.ground_operators), len(self.atom_index)
        max_arity = max((len(op.objects) for op in self.ground_operators), default=0)
        lifted_names = [op.name for op in self.operators]
        self._op_lifted = torch.tensor(
            [lifted_names.index(op.name) for op in self.ground_operators], device=dev
        )
        op_args = torch.zeros((n_ops, max(max_arity, 1)), dtype=torch.long)
        add = torch.zeros((n_ops, n_atoms), dtype=torch.bool)
        dele = torch.zeros((n_ops, n_atoms), dtype=torch.bool)
        for g, op in enumerate(self.ground_operators):
            for i, o in enumerate(op.objects):
                op_args[g, i] = self.object_index[o.name]
            add[g] = self.atom_index.mask(op.add_effects)
            dele[g] = self.atom_index.mask(op.delete_effects - op.add_effects)
        self._op_args, self._op_add, self._op_del = op_args.to(dev), add.to(dev), dele.to(dev)
        self._goal_masks = {
            name: self.atom_index.mask(p.goal).to(dev) for name, p in self.symbols.problems.items()
        }
        self._base_p = torch.tensor(ROBOT_BASE_POSE.p, dtype=torch.float32, device=dev)
        q = torch.tensor(ROBOT_BASE_POSE.q, dtype=torch.float32, device=dev)
        self._base_q_inv = q * torch.tensor([1.0, -1.0, -1.0, -1.0], device=dev)
        self._base_rotated = not torch.allclose(q, torch.tensor([1.0, 0, 0, 0], device=dev))
        n = self.num_envs
        self._grasp_stale = torch.zeros(n, dtype=torch.bool, device=dev)
        self._grasp_known = torch.zeros((n, len(self.objects)), dtype=torch.bool, device=dev)
        self.plan_ops = torch.zeros((n, self.config.max_plan_len), dtype=torch.long, device=dev)
        self.plan_len = torch.ones(n, dtype=torch.long, device=dev)
        self.plan_stage = torch.zeros(n, dtype=torch.long, device=dev)

    def feature_layout(self, obj: Object | str) -> FeatureLayout:
        """x(o)'s layout for an object (by its type, else the nearest ancestor type with one)."""
        o = obj if isinstance(obj, Object) else self.objects[self.object_index[obj]]
        for t in o.type.ancestors:
            if t.name in self.FEATURE_LAYOUTS:
                return self.FEATURE_LAYOUTS[t.name]
        raise TaskDefinitionError(
            f"{type(self).__name__}: no FeatureLayout for type {o.type} of object {o} (or any "
            f"of its ancestors {[t.name for t in o.type.ancestors]})"
        )

    @property
    def goal(self) -> frozenset[GroundAtom]:
        return self.symbols.problems[self.goal_name].goal

    def set_goal(self, goal_name: str) -> None:
        """Switch the task goal: `success` follows at once, the oracle plan (and so the task
        progress) from each env's next reset."""
        if goal_name not in self.symbols.problems:
            raise TaskDefinitionError(f"unknown goal {goal_name!r}; goals: {list(self.goal_names)}")
        self.goal_name = goal_name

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

    # ----------------------------------------------------------------------------------------
    # Hooks for task subclasses

    def _load_task_scene(self, options: dict) -> None:
        raise NotImplementedError

    def _initialize_task(self, env_idx: torch.Tensor, options: dict) -> None:
        raise NotImplementedError

    def _object_poses_world(self) -> torch.Tensor:
        """[N, n_objects, 7] world poses in `self.objects` order."""
        raise NotImplementedError

    def _object_grasped(self) -> torch.Tensor:
        """[N, n_objects] bool; default: nothing is graspable."""
        return torch.zeros((self.num_envs, len(self.objects)), dtype=torch.bool, device=self.device)

    def _feature_extras(self) -> dict[str, torch.Tensor]:
        """Object name -> [N, d] type-specific features (layout order); default: none."""
        return {}

    def _step_state_extra(self, pose: torch.Tensor) -> dict[str, torch.Tensor]:
        """Task-specific quantities to cache in StepState.extra (given base-frame poses)."""
        return {}

    def scripted_skills(self, config: Any = None) -> dict[str, Any]:
        """Lifted operator name -> privileged scripted skill (league_ms.envs.scripted)."""
        raise NotImplementedError(f"{type(self).__name__} defines no scripted skills")

    def support_top(self, s: StepState, sup: torch.Tensor) -> torch.Tensor:
        """[N, K, 3] resting point of a placed object on supports `sup` (tasks with Place)."""
        raise NotImplementedError(f"{type(self).__name__} has no placement supports")

    @property
    def transitions(self) -> dict[str, TransitionSpec]:
        """Lifted operator -> its transition primitive, as the task declares it (`@transition`);
        operators missing here have none."""
        ops = self.symbols.domain.operators
        return {name: spec for name, (_, spec) in self._transition_methods.items() if name in ops}

    def transition_goal(
        self, operator: str, args: torch.Tensor, height: float, s: StepState | None = None
    ) -> TransitionGoal:
        """Where the transition primitive of `operator` ends for ground arguments `args`
        ([N, arity] object indices), `height` from the object or placement position."""
        if operator not in self.transitions:
            raise KeyError(f"{type(self).__name__} declares no transition primitive for {operator}")
        attr, _ = self._transition_methods[operator]
        return getattr(self, attr)(s if s is not None else self.step_state(), args, height)

    def _task_state(self) -> dict[str, torch.Tensor]:
        """Non-simulator task state ([N, ...] tensors) that save/restore must carry."""
        return {}

    def _set_task_state(self, state: Mapping[str, torch.Tensor], env_idx: torch.Tensor) -> None:
        """Restore `_task_state()` entries (batch = len(env_idx)) into envs env_idx."""

    # ----------------------------------------------------------------------------------------
    # Features and atoms (cached per step)

    def _invalidate(self) -> None:
        self._cache_version += 1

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

    def current_atoms(self) -> torch.Tensor:
        """bool [N, n_atoms] ground atoms of the current state (columns: self.atom_index)."""
        if self._atoms_cache is not None and self._atoms_cache[0] == self._cache_version:
            return self._atoms_cache[1]
        s = self.step_state()
        out = torch.empty(
            (self.num_envs, len(self.atom_index)), dtype=torch.bool, device=self.device
        )
        for method, start, end, args in self._pred_blocks:
            vals = getattr(self, method)(s, *args)
            out[:, start:end] = vals.reshape(self.num_envs, -1)
        self._atoms_cache = (self._cache_version, out)
        return out

    def object_features(self) -> dict[str, torch.Tensor]:
        """x(o) for every object: name -> [N, dim] (pose in the robot base frame, then extras)."""
        s = self.step_state()
        extras = self._feature_extras()
        out = {}
        for i, o in enumerate(self.objects):
            parts = [s.pose[:, i]]
            if o.name in extras:
                parts.append(extras[o.name])
            x = torch.cat(parts, dim=-1)
            want = self.feature_layout(o).dim
            if x.shape[-1] != want:
                raise TaskDefinitionError(
                    f"x({o}) has {x.shape[-1]} values, its layout says {want}"
                )
            out[o.name] = x
        return out

    def symbolic_state(self, env_idx: int = 0) -> frozenset[GroundAtom]:
        """One env's parsed symbolic state x_Psi (paper Eq. 1) as a frozenset of ground atoms."""
        return self.atom_index.row_to_atoms(self.current_atoms()[env_idx].cpu())

    def task(self, env_idx: int = 0, goal_name: str | None = None) -> Task:
        """The planning task of one env: its objects, parsed initial atoms and a goal."""
        goal = self.symbols.problems[goal_name or self.goal_name].goal
        return Task(frozenset(self.objects), self.symbolic_state(env_idx), goal)

    # ----------------------------------------------------------------------------------------
    # Operators: effects and rewards

    def ground_operator_ids(
        self, op: GroundOperator | Sequence[GroundOperator] | torch.Tensor
    ) -> torch.Tensor:
        """[N] long ids into `self.ground_operators` (one op for all envs, one per env, or ids)."""
        if isinstance(op, torch.Tensor):
            ids = op.to(self.device, torch.long).reshape(-1)
        elif isinstance(op, GroundOperator):
            ids = torch.full((self.num_envs,), self._op_id(op), device=self.device)
        else:
            ids = torch.tensor([self._op_id(o) for o in op], device=self.device)
        if ids.shape[0] != self.num_envs:
            raise ValueError(
                f"need one ground operator per env ({self.num_envs}), got {ids.shape[0]}"
            )
        return ids

    def operator_args(
        self, op: GroundOperator | Sequence[GroundOperator] | torch.Tensor
    ) -> torch.Tensor:
        """[N, max_arity] object indices (into self.objects) of each env's ground operator;
        columns past an operator's arity are 0 padding."""
        return self._op_args[self.ground_operator_ids(op)]

    def goal_holds(
        self, atoms: torch.Tensor | None = None, goal_name: str | None = None
    ) -> torch.Tensor:
        """bool [N]: every atom of the goal (default: the env's goal) holds."""
        atoms = self.current_atoms() if atoms is None else atoms
        return (atoms | ~self._goal_masks[goal_name or self.goal_name]).all(-1)

    def _op_id(self, op: GroundOperator) -> int:
        try:
            return self.ground_operator_index[op]
        except KeyError:
            raise KeyError(f"{op} is not a ground operator of {type(self).__name__}") from None

    def effects_hold(
        self,
        op: GroundOperator | Sequence[GroundOperator] | torch.Tensor,
        atoms: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """bool [N]: EFF+ atoms hold and EFF- atoms (not re-added) do not, per env."""
        ids = self.ground_operator_ids(op)
        atoms = self.current_atoms() if atoms is None else atoms
        return self._effects_hold_ids(ids, atoms)

    def _effects_hold_ids(self, ids: torch.Tensor, atoms: torch.Tensor) -> torch.Tensor:
        add, dele = self._op_add[ids], self._op_del[ids]
        return (atoms | ~add).all(-1) & ~(atoms & dele).any(-1)

    def operator_reward(
        self,
        op: GroundOperator | Sequence[GroundOperator] | torch.Tensor,
        action: torch.Tensor | None = None,
        atoms: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """R_psi(x, a, op) in [0, 1] per env: 1 exactly where op's effects hold, else shaped.

        `op` is one GroundOperator (all envs), one per env, or a [N] tensor of ground-operator ids,
        so envs running different ground operators (even of different lifted operators) share one
        call. `action` is accepted for the paper's signature; the shaping terms are state-based.
        """
        ids = self.ground_operator_ids(op)
        atoms = self.current_atoms() if atoms is None else atoms
        return self._operator_reward_ids(ids, atoms)

    def _operator_reward_ids(self, ids: torch.Tensor, atoms: torch.Tensor) -> torch.Tensor:
        s = self.step_state()
        lifted = self._op_lifted[ids]
        args = self._op_args[ids]
        shaped = torch.zeros(self.num_envs, device=self.device)
        for li, lop in enumerate(self.operators):
            r = getattr(self, self._reward_methods[lop.name])(
                s, *[args[:, i : i + 1] for i in range(len(lop.parameters))]
            )
            shaped = torch.where(lifted == li, r.reshape(-1), shaped)
        shaped = shaped.clamp(0.0, SHAPED_REWARD_CAP)
        return torch.where(self._effects_hold_ids(ids, atoms), 1.0, shaped)

    # ----------------------------------------------------------------------------------------
    # Oracle plan and task progress

    def oracle_plan(self, env_idx: int = 0) -> list[GroundOperator]:
        """The plan behind task_progress for one env (planned at its last reset)."""
        n = int(self.plan_len[env_idx])
        return [self.ground_operators[i] for i in self.plan_ops[env_idx, :n].tolist()]

    def _plan_pending_envs(self, atoms: torch.Tensor) -> None:
        from league_ms.symbolic.search import PlanningFailure, PlanningTimeout, plan_task

        idx = self._plan_pending
        self._plan_pending = None
        rows = atoms[idx].cpu()
        goal = self.goal
        plans: dict[bytes, list[int]] = {}
        ops, lens = [], []
        for row in rows:
            key = row.numpy().tobytes()
            if key not in plans:
                cached = self._plan_cache.get((key, self.goal_name))
                if cached is None:
                    init = self.atom_index.row_to_atoms(row)
                    try:
                        result = plan_task(
                            Task(frozenset(self.objects), init, goal),
                            self.operators,
                            search=self.config.plan_search,
                            heuristic=self.config.plan_heuristic,
                        )
                    except (PlanningFailure, PlanningTimeout) as e:
                        raise TaskPlanError(
                            f"{type(self).__name__}: no oracle plan for goal {self.goal_name!r} "
                            f"from {sorted(map(str, init))}: {e}"
                        ) from e
                    cached = result.plan
                    self._plan_cache[(key, self.goal_name)] = cached
                if len(cached) > self.config.max_plan_len:
                    raise TaskPlanError(
                        f"oracle plan of {len(cached)} steps exceeds max_plan_len="
                        f"{self.config.max_plan_len}"
                    )
                plans[key] = [self.ground_operator_index[o] for o in cached]
            p = plans[key]
            ops.append(p + [0] * (self.config.max_plan_len - len(p)))
            lens.append(len(p))
        self.plan_ops[idx] = torch.tensor(ops, device=self.device)
        self.plan_len[idx] = torch.tensor(lens, device=self.device)

    def evaluate(self) -> dict[str, torch.Tensor]:
        """Atoms once per step, goal success, oracle-plan stage advance and task progress.

        info["task_progress"] is `task_progress(stage, R_psi(x, plan[stage]), len(plan))`; the
        stage advances when the current plan operator's effects hold and never goes back.
        """
        atoms = self.current_atoms()
        if self._plan_pending is not None:
            self._plan_pending_envs(atoms)
        success = self.goal_holds(atoms)
        length = self.plan_len
        done = self.plan_stage >= length
        cur = self.plan_ops.gather(
            1, self.plan_stage.clamp(max=self.config.max_plan_len - 1)[:, None]
        )[:, 0]
        advance = ~done & self._effects_hold_ids(cur, atoms)
        self.plan_stage += advance.long()
        done = self.plan_stage >= length
        cur = self.plan_ops.gather(
            1, self.plan_stage.clamp(max=self.config.max_plan_len - 1)[:, None]
        )[:, 0]
        r_cur = self._operator_reward_ids(cur, atoms)
        progress = task_progress(self.plan_stage, r_cur, length)
        return {
            "success": success,
            "atoms": atoms,
            "plan_stage": self.plan_stage.clone(),
            "task_progress": progress,
            "stage_reward": torch.where(done, 1.0, r_cur),
        }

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


def _classify_one(predicate: str, env: LeagueTaskEnv, objects: Sequence[Object]) -> torch.Tensor:
    """Predicate.classifier for symbolic `parse()`: one ground atom, all envs -> bool [N]."""
    s = env.step_state()
    args = [torch.tensor([[env.object_index[o.name]]], device=env.device) for o in objects]
    out = getattr(env, env._classifier_methods[predicate])(s, *args)
    return out.reshape(env.num_envs, -1)[:, 0]


def _select_rows(tree: Any, idx: torch.Tensor) -> Any:
    if isinstance(tree, dict):
        return {k: _select_rows(v, idx) for k, v in tree.items()}
    if isinstance(tree, torch.Tensor):
        return tree[idx.to(tree.device)].clone()
    return tree
