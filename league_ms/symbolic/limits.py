"""How planning ends without a plan: `PlanningFailure` (there is none) and `PlanningTimeout` (a
node, time or memory limit was hit first), and the `Limits` both grounding and search check.

The time limit covers grounding and search together; the memory limit is on the process's
resident set size, read from /proc where there is one (the peak RSS elsewhere).
"""

from __future__ import annotations

import os
import time

_UNITS = {"node limit": " expansions", "time limit": " s", "memory limit": " MB"}


class PlanningFailure(Exception):
    """The task has no plan; `reason` says why (unreachable goal atom, exhausted search, ...)."""

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(reason)


class PlanningTimeout(Exception):
    """Grounding or search hit a node, time or memory limit before finding a plan or proving
    there is none; `stage` says which ('grounding' or 'search')."""

    def __init__(
        self,
        limit: str,
        value: float,
        expanded: int,
        generated: int,
        elapsed_s: float,
        stage: str = "search",
    ) -> None:
        self.limit = limit
        """'node limit', 'time limit' or 'memory limit'."""
        self.value = value
        self.expanded = expanded
        self.generated = generated
        self.elapsed_s = elapsed_s
        self.stage = stage
        unit = _UNITS.get(limit, "")
        if stage == "grounding":
            message = (
                f"{limit} of {value:g}{unit} reached while grounding ({generated} ground "
                f"operators so far), {elapsed_s:.3f} s"
            )
        else:
            message = (
                f"{limit} of {value:g}{unit} reached after {expanded} expansions, {generated} "
                f"generated states, {elapsed_s:.3f} s"
            )
        super().__init__(message)


def rss_mb() -> float:
    """Resident memory of this process in MB (peak resident memory where /proc is missing)."""
    try:
        with open("/proc/self/statm", "rb") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


class Limits:
    """Node, time and memory limits, measured from `start` (a `time.perf_counter()` value).

    `check` is cheap enough to call once per expansion: the clock is read every call, the
    memory every `MEMORY_EVERY` calls.
    """

    MEMORY_EVERY = 1024

    def __init__(
        self,
        node_limit: int | None = None,
        time_limit: float | None = None,
        memory_limit: float | None = None,
        start: float | None = None,
    ) -> None:
        for name, value in (
            ("node_limit", node_limit),
            ("time_limit", time_limit),
            ("memory_limit", memory_limit),
        ):
            if value is not None and value < 0:
                raise ValueError(f"{name} must be >= 0, got {value}")
        self.node_limit = node_limit
        self.time_limit = time_limit
        self.memory_limit = memory_limit
        self.start = time.perf_counter() if start is None else start
        self._calls = 0

    def elapsed(self) -> float:
        return time.perf_counter() - self.start

    def check(self, expanded: int, generated: int, stage: str = "search") -> None:
        """Raise PlanningTimeout when a limit is reached (the node limit only in search)."""
        if stage == "search" and self.node_limit is not None and expanded >= self.node_limit:
            raise PlanningTimeout(
                "node limit", self.node_limit, expanded, generated, self.elapsed(), stage
            )
        if self.time_limit is not None:
            elapsed = self.elapsed()
            if elapsed > self.time_limit:
                raise PlanningTimeout(
                    "time limit", self.time_limit, expanded, generated, elapsed, stage
                )
        if self.memory_limit is not None:
            self._calls += 1
            if self._calls % self.MEMORY_EVERY == 1 and rss_mb() > self.memory_limit:
                raise PlanningTimeout(
                    "memory limit", self.memory_limit, expanded, generated, self.elapsed(), stage
                )
