"""Per-skill attempt counts: where the plans stop, as `league-ms eval` prints them."""

from __future__ import annotations

from league_ms.league.evaluation import attempt_counts, format_attempts, skill_proficiency
from league_ms.league.execution import SkillAttempt


class _Op:
    """A ground operator stand-in: the counts key on str(ground_op) only."""

    def __init__(self, text: str) -> None:
        self.text = text

    def __str__(self) -> str:
        return self.text


def _attempt(op: str, success: bool, env_idx: int = 0) -> SkillAttempt:
    return SkillAttempt(op.split("(")[0], _Op(op), env_idx, success, 10, 1.0 if success else 0.4)


def test_counts_are_per_ground_operator_in_order_of_first_attempt() -> None:
    attempts = [
        _attempt("Pull(cabinet0)", True, 0),
        _attempt("Push(cabinet1)", False, 0),
        _attempt("Pull(cabinet0)", True, 1),
        _attempt("Push(cabinet1)", True, 1),
        _attempt("Push(cabinet0)", True, 1),
    ]
    counts = attempt_counts(attempts)
    assert list(counts) == ["Pull(cabinet0)", "Push(cabinet1)", "Push(cabinet0)"]
    assert counts["Pull(cabinet0)"] == [2, 2]
    assert counts["Push(cabinet1)"] == [1, 2]
    assert format_attempts(attempts) == "Pull(cabinet0) 2/2, Push(cabinet1) 1/2, Push(cabinet0) 1/1"
    # proficiency pools the lifted skill, the counts keep the instances apart
    assert skill_proficiency(attempts)["Push"] == (0.4 + 1.0 + 1.0) / 3


def test_no_attempts_print_nothing() -> None:
    assert attempt_counts([]) == {}
    assert format_attempts([]) == ""
