"""The real-robot loop (paper Sec. IV-E): before every skill, perceive and re-plan.

    repeat until the goal holds or max_steps:
        frames  <- source (the filter window)           perceive -> SceneEstimate
        sync(planning env, estimate, robot joints)      refuse if a task object is missing
        goal holds in the synced state?  -> done
        plan <- SEARCH(parse(synced env), goal)         (re-planned every step)
        run plan[0] in the simulator (approach + skill), recording the joint trajectory
        skill failed in sim?             -> stop, nothing is sent
        slow it down time_scale times, then fit it to the checks (`league_ms.real.retiming`):
            the loop's (joint / velocity / workspace limits, start = robot joints) and
            robot.check (what the robot will stream, with accelerations and jerks); where only
            velocities, accelerations or jerks are refused, stretch the intervals there, ask again
        write it (JSON + CSV) and an annotated image; robot.execute(exactly that) open-loop

The next iteration's perception then shows whether the real outcome matched the simulated one
(`StepRecord.confirmed`). Refusals (a missing object, a limit violation, a robot error, a bad
image) end the loop with `LoopStatus.REFUSED` and the typed error in the report: no trajectory
is produced from a bad estimate and nothing partial reaches the robot.
"""

from __future__ import annotations

import enum
import json
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from league_ms.league.execution import ExecutionConfig
from league_ms.league.skills import SkillPolicy
from league_ms.perception.errors import PerceptionError
from league_ms.perception.filtering import SceneEstimate
from league_ms.perception.pipeline import Perceiver
from league_ms.perception.sources import FrameSource
from league_ms.real.annotate import write_annotated
from league_ms.real.bindings import SyncBindings
from league_ms.real.errors import RealError
from league_ms.real.limits import TrajectoryLimits, require_within_limits
from league_ms.real.retiming import Retiming, fit_to_robot
from league_ms.real.robot import ExecutionReport, RobotInterface
from league_ms.real.skill_run import SimSkillRunner, SkillRun
from league_ms.real.sync import SyncConfig, SyncReport, sync
from league_ms.real.trajectory import JointTrajectory
from league_ms.symbolic.search import PlanningFailure, PlanningTimeout, plan_task
from league_ms.symbolic.structs import GroundAtom, GroundOperator


class LoopStatus(enum.Enum):
    """How a real-loop run ended."""

    SUCCESS = "the goal holds in the perceived state"
    MAX_STEPS = "the step limit was reached before the goal"
    NO_PLAN = "no plan from the perceived state"
    SKILL_FAILED = "a skill did not reach its effects in the simulator; nothing was sent"
    REFUSED = "refused (perception, sync, trajectory limits or robot); see the error"


@dataclass(frozen=True)
class RealLoopConfig:
    """Settings of the perceive-sync-plan-simulate-execute loop."""

    max_steps: int = 20
    """Skills executed at most before giving up."""
    frames: int | None = None
    """Frames perceived per step (default: the perception filter window)."""
    execution: ExecutionConfig = field(default_factory=ExecutionConfig)
    """Skill horizon, transition primitive, verification and planner of each simulated step."""
    sync: SyncConfig = field(default_factory=SyncConfig)
    limits: TrajectoryLimits = field(default_factory=TrajectoryLimits)
    time_scale: float = 2.0
    """Execute trajectories this many times slower than simulated. The 5-DoF skills move the
    simulated arm faster than the Panda's joint velocity limits allow, so at 1x the limit check
    refuses them; 2x keeps every joint inside and halves the tracking lag."""
    max_stretch: float = 4.0
    """Where the checks still refuse a velocity, acceleration or jerk after `time_scale`, the
    sample intervals there are slowed down further, by at most this factor; a trajectory that
    needs more is refused (`league_ms.real.retiming`)."""
    max_retime_checks: int = 50
    """How many times the checks may run on one trajectory while it is being slowed down."""
    start_tolerance: float = 0.05
    """Largest distance (rad, any joint) between a trajectory's start and the robot's joints."""
    follow_through: int = 5
    """Control steps a skill keeps acting in the simulator after its effects first hold, for as
    long as they go on holding; the trajectory ends at the last step they held. Why: a skill
    stopped the step its effect classifier flips leaves the world at the threshold (a Push at
    9.6 mm against Closed's 10 mm), and the robot's replay of it landed on the wrong side."""
    out_dir: Path | None = None
    """Where trajectories, annotated images and report.json go (None: nothing is written)."""

    def __post_init__(self) -> None:
        if self.max_steps < 1:
            raise ValueError(f"RealLoopConfig.max_steps must be >= 1, got {self.max_steps}")
        if not self.time_scale > 0:
            raise ValueError(f"RealLoopConfig.time_scale must be > 0, got {self.time_scale}")
        if not self.max_stretch >= 1.0:
            raise ValueError(f"RealLoopConfig.max_stretch must be >= 1, got {self.max_stretch}")
        if self.max_retime_checks < 1:
            raise ValueError(
                f"RealLoopConfig.max_retime_checks must be >= 1, got {self.max_retime_checks}"
            )
        if self.frames is not None and self.frames < 1:
            raise ValueError(f"RealLoopConfig.frames must be >= 1, got {self.frames}")
        if self.follow_through < 0:
            raise ValueError(
                f"RealLoopConfig.follow_through must be >= 0, got {self.follow_through}"
            )


@dataclass
class StepRecord:
    """One iteration of the loop."""

    index: int
    atoms: frozenset[GroundAtom] | None = None
    """Parsed state after the sync (None if perception or the sync refused)."""
    sync: SyncReport | None = None
    plan: list[GroundOperator] = field(default_factory=list)
    run: SkillRun | None = None
    retiming: Retiming | None = None
    """How the simulated trajectory was slowed down to pass the checks (what was executed)."""
    execution: ExecutionReport | None = None
    trajectory_files: tuple[Path, ...] = ()
    image_file: Path | None = None
    confirmed: bool | None = None
    """After the NEXT perception: does the real outcome contain F(x, w), without the atoms the
    operator deletes? (None: not known)."""
    missing_after: tuple[str, ...] = ()
    """Expected atoms the next perception did not find."""
    unexpected_after: tuple[str, ...] = ()
    """Atoms the operator deletes that the next perception still found."""
    error: str | None = None
    seconds: dict[str, float] = field(default_factory=dict)

    @property
    def operator(self) -> GroundOperator | None:
        return self.plan[0] if self.plan else None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "index": self.index,
            "atoms": sorted(map(str, self.atoms)) if self.atoms is not None else None,
            "plan": [str(op) for op in self.plan],
            "operator": str(self.operator) if self.operator else None,
            "confirmed": self.confirmed,
            "missing_after": list(self.missing_after),
            "unexpected_after": list(self.unexpected_after),
            "error": self.error,
            "seconds": {k: round(v, 3) for k, v in self.seconds.items()},
            "image": str(self.image_file) if self.image_file else None,
            "trajectory": [str(p) for p in self.trajectory_files],
        }
        if self.sync is not None:
            out["sync"] = self.sync.summary()
        if self.run is not None:
            out["sim"] = {
                "success": self.run.success,
                "reason": self.run.reason,
                "steps": self.run.steps,
                "duration_s": self.run.trajectory.duration,
            }
        if self.retiming is not None:
            out["retiming"] = self.retiming.summary()
        if self.execution is not None:
            e = self.execution
            out["execution"] = {
                "robot": e.robot,
                "samples": e.samples,
                "duration_s": e.duration,
                "max_tracking_error": e.max_tracking_error,
                "final_error": e.final_error,
                "gripper_events": e.gripper_events,
            }
        return out


@dataclass
class RealRunReport:
    """Everything a run did, and why it stopped."""

    status: LoopStatus
    steps: list[StepRecord]
    error: Exception | None = None
    """The typed refusal (LoopStatus.REFUSED), else None."""

    @property
    def success(self) -> bool:
        return self.status is LoopStatus.SUCCESS

    @property
    def executed(self) -> list[StepRecord]:
        return [s for s in self.steps if s.execution is not None]

    def to_dict(self) -> dict[str, Any]:
        return {
            "status": self.status.name,
            "message": self.status.value,
            "error": None if self.error is None else f"{type(self.error).__name__}: {self.error}",
            "executed_skills": [str(s.operator) for s in self.executed],
            "steps": [s.to_dict() for s in self.steps],
        }


def _step_name(k: int, op: GroundOperator | None) -> str:
    if op is None:
        return f"step_{k:02d}"
    args = "_".join(o.name for o in op.objects)
    return f"step_{k:02d}_{op.name}_{args}" if args else f"step_{k:02d}_{op.name}"


class RealLoop:
    """Drives one robot through a task; see the module docstring."""

    def __init__(
        self,
        env: Any,
        skills: Mapping[str, SkillPolicy],
        perceiver: Perceiver,
        source: FrameSource,
        robot: RobotInterface,
        bindings: SyncBindings,
        config: RealLoopConfig | None = None,
        on_step: Callable[[StepRecord], None] | None = None,
        on_sync: Callable[[StepRecord], None] | None = None,
    ) -> None:
        self.env = env.unwrapped
        self.perceiver = perceiver
        self.source = source
        self.robot = robot
        self.bindings = bindings
        self.config = config or RealLoopConfig()
        self.runner = SimSkillRunner(
            self.env, skills, self.config.execution, follow_through=self.config.follow_through
        )
        self.on_step = on_step
        """Called after every step (progress display)."""
        self.on_sync = on_sync
        """Called right after every successful sync, before anything moves (evaluation)."""

    # ------------------------------------------------------------------------------ pieces
    def perceive(self) -> tuple[SceneEstimate, Any]:
        n = self.config.frames or self.perceiver.config.filter.window
        frames = [self.source.read().image for _ in range(n)]
        return self.perceiver.perceive(frames), frames[-1]

    def _plan(self) -> list[GroundOperator]:
        ex = self.config.execution
        return plan_task(
            self.env.task(0), self.env.operators, search=ex.search, heuristic=ex.heuristic
        ).plan

    def _write_image(self, rec: StepRecord, image: Any, est: SceneEstimate, status: list[str]):
        out = self.config.out_dir
        if out is None:
            return
        rec.image_file = write_annotated(
            out / f"{_step_name(rec.index, rec.operator)}.png", image, est, status
        )

    # ------------------------------------------------------------------------------ run
    def run(self) -> RealRunReport:
        cfg = self.config
        steps: list[StepRecord] = []
        previous: StepRecord | None = None
        status, error = LoopStatus.MAX_STEPS, None
        for k in range(cfg.max_steps + 1):
            rec = StepRecord(k)
            steps.append(rec)
            try:
                status = self._step(rec, previous, final=k == cfg.max_steps)
            except (RealError, PerceptionError) as e:
                rec.error = f"{type(e).__name__}: {e}"
                status, error = LoopStatus.REFUSED, e
            if self.on_step is not None:
                self.on_step(rec)
            if status is not None:
                break
            previous = rec
        report = RealRunReport(status, steps, error)
        self._write_report(report)
        return report

    def _step(self, rec: StepRecord, previous: StepRecord | None, final: bool) -> LoopStatus | None:
        cfg, env = self.config, self.env
        t0 = time.perf_counter()
        estimate, image = self.perceive()
        rec.seconds["perceive"] = time.perf_counter() - t0
        status = [f"step {rec.index}: perceived {len(estimate.objects)} object(s)"]
        try:
            t0 = time.perf_counter()
            rec.sync = sync(env, estimate, self.bindings, self.robot.state(), cfg.sync)
            rec.seconds["sync"] = time.perf_counter() - t0
        except RealError as e:
            self._write_image(rec, image, estimate, [*status, f"REFUSED: {e}"])
            raise
        rec.atoms = rec.sync.atoms
        if self.on_sync is not None:
            self.on_sync(rec)
        if previous is not None and previous.run is not None:
            op = previous.run.operator
            lost = previous.run.expected - rec.atoms
            kept = (op.delete_effects - op.add_effects) & rec.atoms
            previous.confirmed = not lost and not kept
            previous.missing_after = tuple(sorted(map(str, lost)))
            previous.unexpected_after = tuple(sorted(map(str, kept)))
        if bool(env.goal_holds()[0]):
            self._write_image(rec, image, estimate, [*status, "goal holds"])
            return LoopStatus.SUCCESS
        if final:
            self._write_image(rec, image, estimate, [*status, "step limit reached"])
            return LoopStatus.MAX_STEPS
        try:
            rec.plan = self._plan()
        except (PlanningFailure, PlanningTimeout) as e:
            rec.error = f"{type(e).__name__}: {e}"
            self._write_image(rec, image, estimate, [*status, f"no plan: {e}"])
            return LoopStatus.NO_PLAN
        op = rec.plan[0]
        status.append(f"plan ({len(rec.plan)}): {', '.join(map(str, rec.plan))}")
        t0 = time.perf_counter()
        rec.run = self.runner.run(op, step=rec.index)
        rec.seconds["simulate"] = time.perf_counter() - t0
        if not rec.run.success:
            rec.error = f"{op} failed in the simulator ({rec.run.reason})"
            self._write_image(rec, image, estimate, [*status, rec.error])
            return LoopStatus.SKILL_FAILED
        q_robot = self.robot.state().q

        def checks(traj: JointTrajectory) -> None:
            require_within_limits(traj, cfg.limits, q_robot, cfg.start_tolerance, where=str(op))
            # what the robot will stream (its first sample replaced by the measured joints, or
            # its controller-rate spline) is checked too, before a file is written; `execute`
            # checks it once more itself
            self.robot.check(traj)

        try:
            rec.retiming = fit_to_robot(
                rec.run.trajectory,
                checks,
                cfg.time_scale,
                cfg.max_stretch,
                cfg.max_retime_checks,
            )
        except RealError as e:
            self._write_image(rec, image, estimate, [*status, f"REFUSED: {e}"])
            raise
        traj = rec.retiming.trajectory
        name = _step_name(rec.index, op)
        if cfg.out_dir is not None:
            rec.trajectory_files = (
                traj.to_json(cfg.out_dir / f"{name}.json"),
                traj.to_csv(cfg.out_dir / f"{name}.csv"),
            )
        fit = rec.retiming
        what = f"execute {op}: {len(traj)} samples, {traj.duration:.2f} s"
        if fit.stretched_intervals:
            what += f" ({fit.stretched_intervals} intervals up to {fit.max_stretch:.2f}x slower)"
        self._write_image(rec, image, estimate, [*status, what])
        t0 = time.perf_counter()
        rec.execution = self.robot.execute(traj)
        rec.seconds["execute"] = time.perf_counter() - t0
        return None

    def _write_report(self, report: RealRunReport) -> None:
        out = self.config.out_dir
        if out is None:
            return
        out.mkdir(parents=True, exist_ok=True)
        (out / "report.json").write_text(json.dumps(report.to_dict(), indent=1))


def run_real_loop(
    env: Any,
    skills: Mapping[str, SkillPolicy],
    perceiver: Perceiver,
    source: FrameSource,
    robot: RobotInterface,
    bindings: SyncBindings,
    config: RealLoopConfig | None = None,
) -> RealRunReport:
    """`RealLoop(...).run()` in one call."""
    return RealLoop(env, skills, perceiver, source, robot, bindings, config).run()


__all__: Sequence[str] = (
    "LoopStatus",
    "RealLoop",
    "RealLoopConfig",
    "RealRunReport",
    "StepRecord",
    "run_real_loop",
)
