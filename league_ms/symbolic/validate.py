"""An independent plan validator: replay a plan on a PDDL problem, step by step.

It shares only the PDDL reader and the structs with the planner: each step is looked up by name
in the domain, its objects by name in the problem, and its binding is checked (arity, types,
(in)equalities) and applied to an explicit set of atoms (positive preconditions present,
negative ones absent, delete-then-add effects), without the grounder, the bitmasks or the
search. So it also checks another planner's plans, read from the usual IPC plan format
(one `(action obj ...)` per line, `;` comments) or from `league-ms plan`'s `Action(obj, ...)`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from league_ms.symbolic.pddl import Domain, Problem
from league_ms.symbolic.structs import GroundAtom, GroundOperator, SymbolicError

_IPC_STEP = re.compile(r"^\(\s*([^\s()]+)((?:\s+[^\s()]+)*)\s*\)$")
_CALL_STEP = re.compile(r"^(?:\d+\.\s*)?([^\s(),]+)\(([^()]*)\)$")


class PlanFormatError(ValueError):
    """A plan file line is not a step; says where (file:line)."""


@dataclass(frozen=True)
class PlanStep:
    """One step as written: an action name and object names, with its line in the plan file."""

    action: str
    args: tuple[str, ...]
    line: int = 0

    def __str__(self) -> str:
        return f"({' '.join([self.action, *self.args])})"


@dataclass(frozen=True)
class Validation:
    """The outcome of replaying a plan: `valid`, else the first problem found."""

    valid: bool
    length: int
    """Steps in the plan."""
    error: str = ""
    """Why the plan is not valid (empty when it is)."""
    failed_step: int | None = None
    """1-based index of the step that could not be applied (None: all applied)."""


def read_plan(text: str, file: str = "<string>") -> list[PlanStep]:
    """Steps of a plan text, in IPC form `(pick a b)` or printed form `Pick(a, b)`."""
    steps = []
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.split(";", 1)[0].strip()
        if not line:
            continue
        m = _IPC_STEP.match(line)
        if m:
            steps.append(PlanStep(m.group(1), tuple(m.group(2).split()), n))
            continue
        m = _CALL_STEP.match(line)
        if m:
            args = tuple(a.strip() for a in m.group(2).split(",") if a.strip())
            steps.append(PlanStep(m.group(1), args, n))
            continue
        raise PlanFormatError(f"{file}:{n}: not a plan step: {raw.strip()!r}")
    return steps


def read_plan_file(path: str | Path) -> list[PlanStep]:
    return read_plan(Path(path).read_text(), file=str(path))


def steps_of(plan: Sequence[GroundOperator]) -> list[PlanStep]:
    """A planner's plan as steps (names only), so it is replayed like any other plan."""
    return [PlanStep(op.name, tuple(o.name for o in op.objects), i) for i, op in enumerate(plan)]


def write_plan(plan: Sequence[GroundOperator]) -> str:
    """The IPC plan format: one `(action obj ...)` per line."""
    return "".join(f"{step}\n" for step in steps_of(plan))


def validate_plan(domain: Domain, problem: Problem, steps: Sequence[PlanStep]) -> Validation:
    """Replay `steps` from the problem's initial state and check the goal at the end."""
    operators = {name.lower(): op for name, op in domain.operators.items()}
    objects = {o.name.lower(): o for o in (*problem.constants.values(), *problem.objects.values())}
    state: set[GroundAtom] = set(problem.init)
    for i, step in enumerate(steps, start=1):
        where = f"step {i} {step}" + (f" (line {step.line})" if step.line else "")
        op = operators.get(step.action.lower())
        if op is None:
            return Validation(False, len(steps), f"{where}: unknown action", i)
        if len(step.args) != len(op.parameters):
            return Validation(
                False,
                len(steps),
                f"{where}: {op.name} takes {len(op.parameters)} object(s), got {len(step.args)}",
                i,
            )
        objs = []
        for name in step.args:
            obj = objects.get(name.lower())
            if obj is None:
                return Validation(False, len(steps), f"{where}: unknown object {name!r}", i)
            objs.append(obj)
        try:
            ground = GroundOperator(op, tuple(objs))
        except SymbolicError as e:
            return Validation(False, len(steps), f"{where}: {e}", i)
        missing = sorted(ground.preconditions - state)
        if missing:
            shown = ", ".join(map(str, missing))
            return Validation(False, len(steps), f"{where}: precondition(s) {shown} false", i)
        present = sorted(ground.negative_preconditions & state)
        if present:
            shown = ", ".join(map(str, present))
            return Validation(
                False, len(steps), f"{where}: negative precondition(s) {shown} true", i
            )
        state -= ground.delete_effects
        state |= ground.add_effects
    unmet = sorted(problem.goal - state)
    wrong = sorted(problem.negative_goal & state)
    if unmet or wrong:
        parts = []
        if unmet:
            parts.append("goal atom(s) " + ", ".join(map(str, unmet)) + " false at the end")
        if wrong:
            parts.append("goal atom(s) " + ", ".join(map(str, wrong)) + " true at the end")
        return Validation(False, len(steps), "; ".join(parts))
    return Validation(True, len(steps))
