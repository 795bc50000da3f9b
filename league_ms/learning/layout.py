"""The observation layout of a skill: named, sized segments of the flat observation vector.

A policy trained on EXTRACT(x, op) = [robot state | features of op's parameter objects] only
makes sense on a target whose observation has the same segments in the same order. The layout is
recorded in the skill library's manifest and compared on load, so a transfer to a task whose
EXTRACT differs (another robot state, a feature more or less) fails loudly instead of feeding a
policy the wrong numbers.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

_SEGMENT_NAME = re.compile(r"^[A-Za-z?][A-Za-z0-9_\-?./\[\]]*$")


class LayoutError(ValueError):
    """An observation layout was built from invalid segments or an unreadable description."""


@dataclass(frozen=True)
class ObsSegment:
    """One named block of the observation vector, e.g. `robot.tcp_pose` of size 7."""

    name: str
    size: int

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _SEGMENT_NAME.match(self.name):
            raise LayoutError(f"observation segment name {self.name!r} is not valid")
        if not isinstance(self.size, int) or isinstance(self.size, bool) or self.size <= 0:
            raise LayoutError(f"observation segment {self.name!r}: size {self.size!r} must be > 0")

    def __str__(self) -> str:
        return f"{self.name}[{self.size}]"


@dataclass(frozen=True)
class ObservationLayout:
    """Ordered segments of a flat observation; `dim` is the policy's input size."""

    segments: tuple[ObsSegment, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "segments", tuple(self.segments))
        if not self.segments:
            raise LayoutError("an observation layout needs at least one segment")
        names = [s.name for s in self.segments]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise LayoutError(f"observation layout has duplicate segment(s) {duplicates}")

    @classmethod
    def of(cls, segments: Iterable[tuple[str, int]]) -> ObservationLayout:
        """`ObservationLayout.of([("robot.qpos", 9), ("?object.pose", 7)])`."""
        return cls(tuple(ObsSegment(name, size) for name, size in segments))

    @property
    def dim(self) -> int:
        return sum(s.size for s in self.segments)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.segments)

    def slices(self) -> dict[str, slice]:
        """Where each segment lives in the flat vector."""
        out: dict[str, slice] = {}
        start = 0
        for s in self.segments:
            out[s.name] = slice(start, start + s.size)
            start += s.size
        return out

    def mismatch(
        self, other: ObservationLayout, labels: tuple[str, str] = ("here", "in the other layout")
    ) -> str | None:
        """None when equal, else a sentence naming the first segment where the two differ.

        `labels` say where each layout comes from, e.g. ("in the library", "in the target").
        """
        mine, theirs = labels
        for i, (a, b) in enumerate(zip(self.segments, other.segments, strict=False)):
            if a != b:
                return f"segment {i} is {a} {mine} but {b} {theirs}"
        n_mine, n_theirs = len(self.segments), len(other.segments)
        if n_mine != n_theirs:
            longer, label = (self.segments, mine) if n_mine > n_theirs else (other.segments, theirs)
            extra = ", ".join(map(str, longer[min(n_mine, n_theirs) :]))
            return f"extra segment(s) {extra} {label}"
        return None

    def to_json(self) -> list[dict[str, Any]]:
        return [{"name": s.name, "size": s.size} for s in self.segments]

    @classmethod
    def from_json(cls, data: Sequence[Any]) -> ObservationLayout:
        try:
            return cls(tuple(ObsSegment(str(d["name"]), int(d["size"])) for d in data))
        except (KeyError, TypeError, ValueError) as e:
            raise LayoutError(f"unreadable observation layout {data!r} ({e})") from e

    def __str__(self) -> str:
        return " | ".join(map(str, self.segments))
