"""The symbolic side of a LEAGUE task env (paper Sec. III-A), free of any simulator.

`SymbolicTaskMixin` holds everything that turns a batched state into symbols and rewards: the
task's PDDL (`PDDL_DIR`), the predicates bound to `@classifier` methods, the lifted operators
bound to `@operator_reward` methods and (optionally) `@transition` goals, the ground-operator
tables (`op_tables`), the atom tensor of the current state (PARSE, computed once per step),
effects, rewards R_psi, goals, the oracle plan and task progress. A concrete env provides the
physics: `step_state()` (the batched StepState the classifiers read), `num_envs`, `device`,
and calls `_init_symbolic` then `_setup_symbolic_tables` once its device is known.

`LeagueTaskEnv` (league_ms.envs.base) is this mixin over ManiSkill's BaseEnv; the pure-torch
stand-in of league_ms.envs.standin is this mixin over a few tensors, so the planner-facing loop
is tested with many envs on a CPU.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar

import torch

from league_ms.envs.declarations import (  # noqa: F401  (re-exported for league_ms.envs.base)
    POSE_DIM,
    SHAPED_REWARD_CAP,
    FeatureLayout,
    StepState,
    TaskDefinitionError,
    TaskEnvConfig,
    TaskPlanError,
    TaskSymbols,
    classifier,
    load_task_symbols,
    operator_reward,
    task_progress,
)
from league_ms.envs.operator_tables import OperatorTables
from league_ms.envs.transitions import TransitionGoal, TransitionSpec
from league_ms.symbolic.grounding import ground
from league_ms.symbolic.parse import AtomIndex
from league_ms.symbolic.structs import GroundAtom, GroundOperator, Object, Predicate, Task

# --------------------------------------------------------------------------------------------
# The mixin


class SymbolicTaskMixin:
    """Symbols, rewards, goals and the oracle plan of a batched task env (module docstring)."""

    PDDL_DIR: ClassVar[Path]
    TRAIN_GOAL: ClassVar[str] = "train"
    FEATURE_LAYOUTS: ClassVar[Mapping[str, FeatureLayout]] = {}
    CONFIG_CLASS: ClassVar[type[TaskEnvConfig]] = TaskEnvConfig
    _classifier_methods: ClassVar[dict[str, str]] = {}
    _reward_methods: ClassVar[dict[str, str]] = {}
    _transition_methods: ClassVar[dict[str, tuple[str, TransitionSpec]]] = {}

    num_envs: int
    device: torch.device
    config: TaskEnvConfig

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

    def _init_symbolic(self, goal: str | None, config: TaskEnvConfig | None) -> None:
        """Read the task's PDDL, bind its symbols and pick the goal (before the env exists)."""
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
        self._setup_symbols()
        self._cache_version = 0
        self._state_cache: tuple[int, StepState] | None = None
        self._atoms_cache: tuple[int, torch.Tensor] | None = None
        self._plan_pending: torch.Tensor | None = None
        self._plan_cache: dict[tuple[bytes, str], list[GroundOperator]] = {}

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

    def _setup_symbolic_tables(self) -> None:
        """Index tensors on self.device: predicate blocks, ground-operator tables, goal masks,
        the per-env oracle-plan buffers."""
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
        self.op_tables = OperatorTables.build(
            self.ground_operators, self.operators, self.objects, self.atom_index, dev
        )
        self._goal_masks = {
            name: self.atom_index.mask(p.goal).to(dev) for name, p in self.symbols.problems.items()
        }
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

    def waypoint_controllers(self, config: Any = None) -> dict[str, Any]:
        """Lifted operator name -> privileged waypoint controller (league_ms.envs.scripted)."""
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

    def _invalidate(self) -> None:
        self._cache_version += 1

    def current_atoms(self) -> torch.Tensor:
        """PARSE (paper Eq. 1), batched: bool [N, n_atoms], the ground atoms of every env's
        current state (columns: self.atom_index), one classifier call per predicate, computed
        at most once per step (league_ms.symbolic.parse.parse_per_atom is its test oracle)."""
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
        return self.op_tables.args[self.ground_operator_ids(op)]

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
        return self.op_tables.effects_hold(ids, atoms)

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
        lifted = self.op_tables.lifted[ids]
        args = self.op_tables.args[ids]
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


def _classify_one(
    predicate: str, env: SymbolicTaskMixin, objects: Sequence[Object]
) -> torch.Tensor:
    """Predicate.classifier for `parse_per_atom`: one ground atom, all envs -> bool [N]."""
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
