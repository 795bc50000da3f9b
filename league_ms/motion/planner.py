"""Joint-space planning with OMPL 2.0.1 (nanobind) against a `CollisionChecker`.

RRTConnect by default (any geometric planner of the wheel by name), several IK goals at once via
`GoalStates`, stop at the first exact solution, then shortcut + vertex reduction, then a dense
re-check in the `exact` view (see `collision`). A path that fails the dense check is re-planned
while time is left; no unchecked path is ever returned.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from league_ms.motion.collision import CollisionChecker
from league_ms.motion.result import MotionError, MotionResult, MotionStatus, MotionTimings

PLANNERS = (
    "RRTConnect",
    "RRT",
    "RRTstar",
    "InformedRRTstar",
    "SORRTstar",
    "AORRTC",
    "BITstar",
    "FMT",
    "BFMT",
    "KPIECE1",
    "BKPIECE1",
    "LBKPIECE1",
)
"""Geometric planners of the `ompl==2.0.1` wheel that work with a Python validity checker.

The asymptotically optimal ones (RRTstar, InformedRRTstar, SORRTstar, BITstar, FMT, BFMT) keep
refining until the time limit. PRM and PRMstar are left out: they grow their roadmap in a second
C++ thread that calls the Python checker while `solve()` holds the GIL, and deadlock (measured).
"""
UNSUPPORTED_PLANNERS = ("PRM", "PRMstar")

ou.setLogLevel(ou.LOG_ERROR)


_ompl_seed: int | None = None


def seed_ompl(seed: int) -> int:
    """Seed OMPL's global RNG once per process; returns the seed in effect.

    OMPL 2.0.1 accepts a seed only before its first RNG exists (later calls print an error and do
    nothing), so only the first call of a process seeds; later ones return the earlier seed.
    Plans are therefore reproducible per process run, not per call; IK seeds are per call.
    """
    global _ompl_seed
    if _ompl_seed is None:
        ou.RNG.setSeed(int(seed))
        _ompl_seed = int(seed)
    return _ompl_seed


@dataclass(frozen=True)
class PlannerConfig:
    """Search, simplification and validity-resolution settings of the joint-space planner."""

    planner: str = "RRTConnect"
    """OMPL geometric planner name (one of `PLANNERS`)."""
    time_limit: float = 1.0
    """Seconds for the search (stops earlier at the first exact solution)."""
    simplify: bool = True
    """Shortcut the raw path and drop redundant vertices (far shorter, smoother motions)."""
    simplify_steps: int = 40
    """Max shortcut attempts per simplification pass (OMPL's default scales with path size)."""
    resolution: float = 0.01
    """OMPL edge-check spacing as a fraction of the joint space extent (0.01 = 0.13 rad)."""
    range: float = 0.0
    """Planner step size in rad; 0 keeps OMPL's default (0.2 x extent for RRTConnect)."""
    replans: int = 2
    """Extra searches after a dense-check failure (edges then checked at the dense spacing)."""
    restart_after: float = 0.0
    """Seconds after which an unfinished search starts over with a fresh tree, within
    `time_limit` (0: never). Restarts cut RRTConnect's heavy tail where one tree got stuck, but
    lose the progress of the trees that were escaping a narrow passage (StowHammer's Pick after a
    Pull found fewer paths with restarts)."""

    def __post_init__(self) -> None:
        if self.planner in UNSUPPORTED_PLANNERS:
            raise MotionError(
                f"OMPL planner {self.planner!r} deadlocks with a Python validity checker "
                f"(multi-threaded roadmap); choose from {PLANNERS}"
            )
        if self.planner not in PLANNERS:
            raise MotionError(f"unknown OMPL planner {self.planner!r}; choose from {PLANNERS}")
        if self.resolution <= 0 or self.time_limit < 0:
            raise MotionError(
                f"resolution={self.resolution} must be > 0 and time_limit={self.time_limit} >= 0"
            )


def _make_planner(si: ob.SpaceInformation, cfg: PlannerConfig) -> ob.Planner:
    planner = getattr(og, cfg.planner)(si)
    if cfg.range > 0 and hasattr(planner, "setRange"):
        planner.setRange(cfg.range)
    return planner


class _DenseMotionValidator(ob.MotionValidator):
    """Checks an edge at the dense re-check's spacing (no robot point moves > 1 cm per check).

    Slower than OMPL's discrete validator (a Python loop, more states), so it is used only to
    re-plan after a path failed the dense re-check: every edge it accepts passes that check.
    """

    def __init__(self, si: ob.SpaceInformation, checker: CollisionChecker, dof: int) -> None:
        super().__init__(si)
        self.checker = checker
        self.dof = dof

    def checkMotion(self, s1: ob.State, s2: ob.State) -> bool:
        qa = np.array(s1[0 : self.dof])
        qb = np.array(s2[0 : self.dof])
        n = self.checker.segment_steps(qa, qb)
        return all(self.checker.is_valid(qa + (k / n) * (qb - qa)) for k in range(1, n + 1))


def _setup(
    checker: CollisionChecker,
    start: np.ndarray,
    goals: list[np.ndarray],
    cfg: PlannerConfig,
    dense_edges: bool,
) -> og.SimpleSetup:
    """A fresh OMPL problem; `dense_edges` swaps in the dense-spacing motion validator."""
    robot = checker.robot
    dof = len(robot.lower)
    space = ob.RealVectorStateSpace(dof)
    bounds = ob.RealVectorBounds(dof)
    for i in range(dof):
        bounds.setLow(i, float(robot.lower[i]))
        bounds.setHigh(i, float(robot.upper[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(lambda s: checker.is_valid(np.array(s[0:dof])))
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(cfg.resolution)
    if dense_edges:
        validator = _DenseMotionValidator(si, checker, dof)
        si.setMotionValidator(validator)
        ss._league_validator = validator  # keep the Python object alive with the setup
    start_state = space.allocState()
    start_state[0:dof] = [float(v) for v in np.clip(start, robot.lower, robot.upper)]
    ss.setStartState(start_state)
    goal_states = ob.GoalStates(si)
    for g in goals:
        st = space.allocState()
        st[0:dof] = [float(v) for v in g]
        goal_states.addState(st)
    ss.setGoal(goal_states)
    ss.setPlanner(_make_planner(si, cfg))
    return ss


def _unsolved(
    status: Any, timed_out: bool, cfg: PlannerConfig, env_idx: int, timings: MotionTimings
) -> MotionResult:
    if timed_out:
        message = (
            f"{cfg.planner} found no exact path within {cfg.time_limit:.3g} s "
            f"(planner status {status.asString()})"
        )
        return MotionResult(MotionStatus.TIMEOUT, message, env_idx=env_idx, timings=timings)
    message = f"{cfg.planner} failed with planner status {status.asString()}"
    return MotionResult(MotionStatus.NO_PATH, message, env_idx=env_idx, timings=timings)


def _simplified(
    path: Any, si: Any, cfg: PlannerConfig, dof: int, timings: MotionTimings
) -> np.ndarray:
    """The solution path shortened (vertex reduction, rope shortcuts) as [K, dof] waypoints."""
    t0 = time.perf_counter()
    if cfg.simplify:
        simplifier = og.PathSimplifier(si)
        simplifier.reduceVertices(path, cfg.simplify_steps)
        simplifier.ropeShortcutPath(path)
        simplifier.reduceVertices(path, cfg.simplify_steps)
    timings.simplify += time.perf_counter() - t0
    return np.array([path.getState(i)[0:dof] for i in range(path.getStateCount())], dtype=float)


def plan_joint_path(
    checker: CollisionChecker,
    start: np.ndarray,
    goals: list[np.ndarray],
    config: PlannerConfig | None = None,
    timings: MotionTimings | None = None,
) -> MotionResult:
    """Plan from `start` to any of `goals` (collision-free IK solutions) in the padded view.

    A path that fails the dense re-check (it clipped an obstacle between two edge checks, which
    can happen where the padding is relaxed, next to the goal) is re-planned, up to `replans`
    times within the time limit, with edges checked at the dense re-check's own spacing.
    """
    cfg = config or PlannerConfig()
    timings = timings or MotionTimings()
    dof = len(checker.robot.lower)
    checker.set_goals(goals)

    deadline = time.perf_counter() + cfg.time_limit
    message = ""
    attempt = 0
    while attempt <= cfg.replans:
        remaining = deadline - time.perf_counter()
        if remaining <= 0:
            break
        ss = _setup(checker, start, goals, cfg, dense_edges=attempt > 0)
        si = ss.getSpaceInformation()
        t0 = time.perf_counter()
        budget = min(remaining, cfg.restart_after) if cfg.restart_after > 0 else remaining
        ptc = ob.plannerOrTerminationCondition(
            ob.timedPlannerTerminationCondition(budget),
            ob.exactSolnPlannerTerminationCondition(ss.getProblemDefinition()),
        )
        status = ss.solve(ptc)
        timings.plan += time.perf_counter() - t0
        if status.getStatus() != ob.PlannerStatus.EXACT_SOLUTION:
            timed_out = status.getStatus() in (
                ob.PlannerStatus.TIMEOUT,
                ob.PlannerStatus.APPROXIMATE_SOLUTION,
            )
            if timed_out and deadline - time.perf_counter() > 0.01:
                continue  # a restart: a fresh tree, the same attempt
            return _unsolved(status, timed_out, cfg, checker.scene.env_idx, timings)
        waypoints = _simplified(ss.getSolutionPath(), si, cfg, dof, timings)
        t0 = time.perf_counter()
        bad = checker.first_invalid_state(waypoints)
        timings.check += time.perf_counter() - t0
        if bad is None:
            goal = min(goals, key=lambda g: float(np.abs(g - waypoints[-1]).max()))
            return MotionResult(
                MotionStatus.SUCCESS,
                "",
                env_idx=checker.scene.env_idx,
                path=waypoints,
                goal_qpos=goal,
                timings=timings,
            )
        pairs = checker.colliding_pairs(bad)
        message = f"dense re-check found a collision {pairs} on attempt {attempt + 1}"
        attempt += 1
    return MotionResult(
        MotionStatus.NO_PATH if message else MotionStatus.TIMEOUT,
        message or f"time limit {cfg.time_limit:.3g} s spent before a checked path was found",
        env_idx=checker.scene.env_idx,
        timings=timings,
    )
