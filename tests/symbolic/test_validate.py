"""The plan validator replays plans on their own: it accepts good plans and says what is wrong
with bad ones (step, line, the false precondition, the unmet goal)."""

from __future__ import annotations

from pathlib import Path

import pytest

from league_ms.symbolic.pddl import read_domain, read_problem
from league_ms.symbolic.search import plan_task
from league_ms.symbolic.validate import (
    PlanFormatError,
    read_plan,
    read_plan_file,
    steps_of,
    validate_plan,
    write_plan,
)

SUITE = Path(__file__).resolve().parent / "ipc"


def load(domain: str, task: str):
    d = read_domain(SUITE / domain / "domain.pddl")
    return d, read_problem(SUITE / domain / f"{task}.pddl", d)


GOOD = """\
; zeno task01
(fly a c2 c1)
(BOARD p1 a c1)
(fly a c1 c3)
(debark p1 a c3)
"""


def test_a_good_plan_in_either_format_is_valid(tmp_path: Path) -> None:
    d, p = load("zeno", "task01")
    assert validate_plan(d, p, read_plan(GOOD)).valid
    printed = "1. fly(a, c2, c1)\n2. board(p1, a, c1)\nfly(a, c1, c3)\ndebark(p1, a, c3)\n"
    assert validate_plan(d, p, read_plan(printed)).valid
    plan = plan_task(p.task, list(d.operators.values())).plan
    path = tmp_path / "plan.txt"
    path.write_text(write_plan(plan))
    steps = read_plan_file(path)
    assert [str(s) for s in steps] == [
        f"({op.name} {' '.join(o.name for o in op.objects)})" for op in plan
    ]
    assert validate_plan(d, p, steps) == validate_plan(d, p, steps_of(plan))
    assert validate_plan(d, p, steps).valid and validate_plan(d, p, steps).length == 4


BAD = {
    "false precondition": (
        "(board p1 a c1)\n",
        1,
        "step 1 (board p1 a c1) (line 1): precondition(s) at(a, c1) false",
    ),
    "unknown action": ("(teleport p1 c3)\n", 1, "unknown action"),
    "wrong arity": ("(fly a c2)\n", 1, "fly takes 3 object(s), got 2"),
    "unknown object": ("(fly a c2 c9)\n", 1, "unknown object 'c9'"),
    "wrong type": ("(fly p1 c1 c2)\n", 1, "p1 cannot bind ?a - plane"),
    "inequality": ("(fly a c2 c2)\n", 1, "violates its (in)equality constraints"),
    "goal": ("(fly a c2 c1)\n(board p1 a c1)\n", None, "goal atom(s) at(p1, c3) false at the end"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_plan_is_refused_with_the_reason(case: str) -> None:
    d, p = load("zeno", "task01")
    text, step, message = BAD[case]
    result = validate_plan(d, p, read_plan(text))
    assert not result.valid
    assert result.failed_step == step
    assert message in result.error, result.error


def test_negative_preconditions_and_goals_are_checked() -> None:
    d, p = load("switches", "task01")
    turn_on_locked = validate_plan(d, p, read_plan("(turn-on s1)"))
    assert "negative precondition(s) locked(s1) true" in turn_on_locked.error
    lock_on = validate_plan(d, p, read_plan("(lock s3)"))
    assert "negative precondition(s) on(s3) true" in lock_on.error
    plan = "(unlock s1)\n(turn-on s1)\n(turn-off s3)\n(lock s3)\n"
    result = validate_plan(d, p, read_plan(plan))
    assert not result.valid and "goal atom(s) on(s2) true at the end" in result.error
    assert validate_plan(d, p, read_plan(plan + "(turn-off s2)\n")).valid


def test_delete_then_add() -> None:
    # link(t1, t1) adds what it needs; a step whose add and delete name one atom keeps it true.
    d, p = load("links", "task01")
    assert validate_plan(d, p, read_plan("(link t1 t1)")).valid


def test_a_line_that_is_no_step_names_file_and_line() -> None:
    with pytest.raises(PlanFormatError, match=r"^plan.txt:2: not a plan step: 'fly a c2 c1'"):
        read_plan("(fly a c2 c1)\nfly a c2 c1\n", "plan.txt")
    assert read_plan("; cost = 4 (unit cost)\n\n") == []
