"""Fit a recorded trajectory to what the robot accepts: slow it down where it is too fast.

The simulator records its arm at 20 Hz as the PD controller moved it, and a skill ends the moment
its effects hold, often with the arm still moving. A robot streams the samples at its own rate
from the measured joints, at rest before the first and after the last
(`league_ms.real.streaming`), so such an ending is a stop within one control period, and a
sharp velocity change of the simulated arm is an acceleration or jerk the Panda refuses.
Scaling time uniformly (`RealLoopConfig.time_scale`) does not remove either for every skill.

`fit_to_robot` asks the robot's own check (and the loop's) and, as long as it refuses nothing
but velocities, accelerations or jerks, stretches the sample intervals around each violation by
the factor that brings it inside (the velocity ratio, the square root of the acceleration's,
the cube root of the jerk's, each 1 % beyond), then asks again, until the check passes. The
samples and the gripper command at each stay as recorded: only their timing changes, and only
where it has to. Any other refusal (a joint position, the TCP box, the start, the gripper) is
raised at once, and so is the robot's refusal once an interval would need more than
`max_stretch`. The robot is then given exactly the trajectory that passed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from league_ms.real.errors import TrajectoryLimitError
from league_ms.real.trajectory import F64, JointTrajectory, LimitKind

RETIMABLE = {LimitKind.VELOCITY: 1.0, LimitKind.ACCELERATION: 0.5, LimitKind.JERK: 1.0 / 3.0}
"""The limits slowing down fixes, and the power of (value / limit) that stretching the
intervals around a violation by undoes (velocities scale with 1 / stretch, finite-difference
accelerations of the samples with its square, jerks with its cube)."""

MARGIN = 1.01
"""Each stretch goes this much beyond the ratio that would just reach the limit."""


@dataclass(frozen=True, eq=False)
class Retiming:
    """The trajectory `fit_to_robot` found, and how it was slowed down."""

    trajectory: JointTrajectory
    """What passed the checks; the loop writes and executes exactly this."""
    time_scale: float
    """The uniform slow-down applied first."""
    stretch: F64
    """[T-1] factor by which each sample interval lasts longer on top of `time_scale`."""
    checks: int
    """How many times the checks ran."""

    @property
    def max_stretch(self) -> float:
        return float(self.stretch.max()) if len(self.stretch) else 1.0

    @property
    def stretched_intervals(self) -> int:
        return int(np.sum(self.stretch > 1.0))

    def summary(self) -> dict[str, Any]:
        return {
            "time_scale": self.time_scale,
            "max_stretch": round(self.max_stretch, 4),
            "stretched_intervals": self.stretched_intervals,
            "intervals": len(self.stretch),
            "checks": self.checks,
            "duration_s": round(self.trajectory.duration, 4),
        }


def _window(t: F64, lo: float, hi: float) -> slice:
    """The sample intervals overlapping [lo, hi] (trajectory clock), one more on each side."""
    n = len(t) - 1
    first = int(np.searchsorted(t, lo - 1e-9, side="left")) - 2
    last = int(np.searchsorted(t, hi + 1e-9, side="right")) + 1
    return slice(min(max(first, 0), n - 1), min(max(last, 1), n))


def _stretched(base: JointTrajectory, f: F64) -> JointTrajectory:
    if not np.any(f > 1.0):
        return base
    out = base.stretched(f)
    meta = {**out.meta, "stretch": np.round(f, 4).tolist()}
    return JointTrajectory(out.t, out.q, out.gripper_width, out.joint_names, meta)


def fit_to_robot(
    trajectory: JointTrajectory,
    check: Callable[[JointTrajectory], None],
    time_scale: float = 1.0,
    max_stretch: float = 4.0,
    max_checks: int = 50,
) -> Retiming:
    """`trajectory` `time_scale` times slower, then stretched where `check` refuses a velocity,
    acceleration or jerk, until `check` passes; see the module docstring.

    `check` raises `TrajectoryLimitError` (or another error, passed on) and times its
    violations on the trajectory's clock, as every robot's `check` does.
    """
    if not max_stretch >= 1.0:
        raise ValueError(f"fit_to_robot: max_stretch must be >= 1, got {max_stretch}")
    base = trajectory.retimed(time_scale) if time_scale != 1.0 else trajectory
    f = np.ones(max(0, len(base) - 1))
    last: TrajectoryLimitError | None = None
    for checks in range(1, max_checks + 1):
        current = _stretched(base, f)
        try:
            check(current)
        except TrajectoryLimitError as e:
            last = e
            if len(f) == 0 or any(v.kind not in RETIMABLE for v in e.violations):
                raise
            ratio = np.ones_like(f)
            for v in e.violations:
                need = (abs(v.value) / abs(v.limit)) ** RETIMABLE[v.kind] * MARGIN
                w = _window(current.t, min(v.time, v.worst_time), max(v.time, v.worst_time))
                ratio[w] = np.maximum(ratio[w], need)
            grown = np.minimum(f * ratio, max_stretch)
            if not np.any(grown > f * (1.0 + 1e-9)):
                raise  # every interval it needs slower is slowed down max_stretch already
            f = grown
            continue
        return Retiming(current, time_scale, f, checks)
    assert last is not None
    raise last
