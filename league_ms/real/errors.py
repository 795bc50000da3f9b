"""Typed failures of the real-robot loop: each names what was wrong and where.

Everything derives from `RealError`, so a caller that only wants "the real loop refused" catches
one type. Perception failures keep their own types (`league_ms.perception.PerceptionError`):
a wrong image size or an unreadable folder is reported as what it is, not re-wrapped.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from league_ms.real.trajectory import LimitViolation


class RealError(Exception):
    """Base class of the real-robot loop's errors."""


class BindingError(RealError):
    """A perceived object or drawer cannot be matched to anything in the simulator env."""


class SyncError(RealError):
    """The perception estimate cannot be synchronised into the simulator."""


class MissingTaskObjectError(SyncError):
    """Task objects have no estimate; the sync refuses to guess their poses.

    `reasons` maps each missing object or drawer to perception's explanation (occluded tag,
    blurred, rejected id, too few consistent frames, ...).
    """

    def __init__(self, reasons: Mapping[str, str]) -> None:
        self.reasons = dict(reasons)
        lines = "; ".join(f"{name}: {why}" for name, why in sorted(self.reasons.items()))
        super().__init__(f"sync refused: {len(self.reasons)} task object(s) not estimated: {lines}")


class SyncResidualError(SyncError):
    """After settling, synced objects moved away from their estimates by more than allowed
    (interpenetrating or floating estimates); `report` holds the full `SyncReport`."""

    def __init__(self, message: str, report: object) -> None:
        self.report = report
        super().__init__(message)


class TrajectoryFormatError(RealError, ValueError):
    """A joint trajectory is malformed (shapes, non-finite values, time not increasing) or a
    trajectory file cannot be read."""


class TrajectoryLimitError(RealError):
    """A trajectory violates joint, velocity, acceleration or workspace limits; nothing was sent.

    `violations` lists every violated limit with the joint (or TCP axis) and the time.
    """

    def __init__(self, violations: Sequence[LimitViolation], where: str = "trajectory") -> None:
        self.violations = tuple(violations)
        lines = "\n  ".join(v.message for v in self.violations)
        super().__init__(
            f"{where}: {len(self.violations)} limit violation(s), refusing to execute:\n  {lines}"
        )


class RobotError(RealError):
    """The robot refused or failed a command (start pose mismatch, controller error, ...)."""


class MissingDependencyError(RealError, ImportError):
    """An optional dependency of the `real` extra (e.g. pylibfranka) is not installed."""
