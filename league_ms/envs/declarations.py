"""What a LEAGUE task declares: feature layouts, the classifier and reward decorators, the
per-step `StepState` they read, the task config, the PDDL it is defined by, task progress.

Task modules import these through league_ms.envs.base (the task-authoring API); the machinery
that uses them is league_ms.envs.symbolic_env.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import torch

from league_ms.symbolic.pddl import Domain, Problem, read_domain, read_problem
from league_ms.symbolic.structs import Object

POSE_DIM = 7
"""Position (3) + wxyz quaternion (4), robot base frame: the first features of every x(o)."""

SHAPED_REWARD_CAP = 0.99
"""Shaped rewards are capped here, so R_psi = 1 holds exactly when the effects hold."""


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
    """Mark a task env method as the batched classifier c_psi of PDDL predicate `predicate`."""

    def mark(fn: Callable) -> Callable:
        fn._league_classifier = predicate  # type: ignore[attr-defined]
        return fn

    return mark


def operator_reward(operator: str) -> Callable[[Callable], Callable]:
    """Mark a task env method as the shaped reward of lifted operator `operator`."""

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
