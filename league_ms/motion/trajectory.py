"""Time parameterisation of a joint-space polyline under per-joint velocity/acceleration limits.

Each segment of the planned polyline is traversed with a synchronised trapezoidal (or triangular)
speed profile that starts and ends at rest. Stopping at every waypoint is slower than a blended
spline, but the executed joint path then *is* the polyline that the collision checker verified: a
smoothing spline would cut corners through space nobody checked. Simplified approach paths have
only a handful of waypoints, so the cost is a few tenths of a second per approach.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

PANDA_VELOCITY_LIMITS = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
"""rad/s, from the Panda URDF shipped with ManiSkill (Franka datasheet values)."""
PANDA_ACCELERATION_LIMITS = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
"""rad/s^2, Franka Emika datasheet (the URDF has none)."""


class TrajectoryError(ValueError):
    """A path or limit given to the time parameterisation is malformed."""


@dataclass(frozen=True)
class TrajectoryConfig:
    """Limits and sampling of the executed approach trajectory."""

    velocity_scale: float = 0.5
    """Fraction of the Panda joint velocity limits to use; < 1 keeps PD tracking lag small."""
    acceleration_scale: float = 0.5
    """Fraction of the Panda joint acceleration limits to use."""
    dt: float = 0.05
    """Sampling period in seconds: one joint-position target per control step (20 Hz)."""

    def __post_init__(self) -> None:
        if not 0 < self.velocity_scale <= 1 or not 0 < self.acceleration_scale <= 1:
            raise TrajectoryError(
                f"velocity_scale={self.velocity_scale} and acceleration_scale="
                f"{self.acceleration_scale} must lie in (0, 1]"
            )
        if self.dt <= 0:
            raise TrajectoryError(f"dt={self.dt} must be positive")


@dataclass(frozen=True)
class Trajectory:
    """A rest-to-rest piecewise trapezoidal trajectory through `waypoints`."""

    waypoints: np.ndarray
    """[n, dof] joint waypoints."""
    segment_durations: np.ndarray
    """[n - 1] seconds per segment."""
    segment_peak_speeds: np.ndarray
    """[n - 1] peak path speed (1/s) of the normalised segment parameter s in [0, 1]."""
    segment_accelerations: np.ndarray
    """[n - 1] path acceleration (1/s^2) of s."""
    dt: float
    """Sampling period of `samples`."""

    @property
    def duration(self) -> float:
        return float(self.segment_durations.sum())

    def position(self, t: float) -> np.ndarray:
        """Joint positions at time `t` (clamped to [0, duration])."""
        t = float(np.clip(t, 0.0, self.duration))
        starts = np.concatenate([[0.0], np.cumsum(self.segment_durations)])
        i = int(np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.waypoints) - 2))
        s = _trapezoid_s(
            t - starts[i],
            self.segment_durations[i],
            self.segment_peak_speeds[i],
            self.segment_accelerations[i],
        )
        return self.waypoints[i] + s * (self.waypoints[i + 1] - self.waypoints[i])

    @property
    def samples(self) -> np.ndarray:
        """[k, dof] targets at t = dt, 2 dt, ..., ending exactly at the last waypoint."""
        n = max(1, int(np.ceil(self.duration / self.dt - 1e-9)))
        times = np.minimum(np.arange(1, n + 1) * self.dt, self.duration)
        return np.stack([self.position(t) for t in times])


def _trapezoid_s(t: float, duration: float, v: float, a: float) -> float:
    """Normalised position s(t) in [0, 1] of a rest-to-rest trapezoid with peak speed v, accel a."""
    if duration <= 0:
        return 1.0
    t_acc = v / a
    if t <= t_acc:
        s = 0.5 * a * t * t
    elif t >= duration - t_acc:
        rem = duration - t
        s = 1.0 - 0.5 * a * rem * rem
    else:
        s = 0.5 * a * t_acc * t_acc + v * (t - t_acc)
    return float(np.clip(s, 0.0, 1.0))


def time_parameterize(
    waypoints: np.ndarray,
    config: TrajectoryConfig | None = None,
    velocity_limits: np.ndarray = PANDA_VELOCITY_LIMITS,
    acceleration_limits: np.ndarray = PANDA_ACCELERATION_LIMITS,
) -> Trajectory:
    """Time-parameterise a polyline so that every joint respects the scaled limits.

    Per segment the normalised parameter s in [0, 1] gets the fastest rest-to-rest profile whose
    joint velocities |dq_j| * s' and accelerations |dq_j| * s'' stay within the limits.
    """
    config = config or TrajectoryConfig()
    q = np.asarray(waypoints, dtype=float)
    if q.ndim != 2 or len(q) < 1 or q.shape[1] != len(velocity_limits):
        raise TrajectoryError(
            f"waypoints must be [n >= 1, {len(velocity_limits)}], got shape {q.shape}"
        )
    keep = [0]  # drop repeated waypoints: zero-length segments have no speed profile
    for i in range(1, len(q)):
        if np.abs(q[i] - q[keep[-1]]).max() >= 1e-12:
            keep.append(i)
    q = q[keep]
    if len(q) == 1:
        q = np.concatenate([q, q])
    vmax = np.asarray(velocity_limits) * config.velocity_scale
    amax = np.asarray(acceleration_limits) * config.acceleration_scale
    durations, speeds, accels = [], [], []
    for a_q, b_q in itertools.pairwise(q):
        delta = np.abs(b_q - a_q)
        if delta.max() < 1e-12:  # only a single repeated waypoint remains
            durations.append(0.0)
            speeds.append(1.0)
            accels.append(1.0)
            continue
        moving = delta > 1e-12
        v = float(np.min(vmax[moving] / delta[moving]))
        acc = float(np.min(amax[moving] / delta[moving]))
        if v * v / acc < 1.0:  # trapezoid: accelerate, cruise, decelerate
            duration = 1.0 / v + v / acc
        else:  # triangle: never reaches the speed limit
            v = float(np.sqrt(acc))
            duration = 2.0 / v
        durations.append(duration)
        speeds.append(v)
        accels.append(acc)
    return Trajectory(
        waypoints=q,
        segment_durations=np.array(durations),
        segment_peak_speeds=np.array(speeds),
        segment_accelerations=np.array(accels),
        dt=config.dt,
    )
