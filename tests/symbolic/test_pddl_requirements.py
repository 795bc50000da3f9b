"""PDDL beyond STRIPS: what is read (equality, negative literals, constants, either types) and
what is refused, each in one line that names file:line:column and the construct."""

from __future__ import annotations

import pytest

from league_ms.symbolic.pddl import (
    PDDLError,
    parse_domain,
    parse_problem,
    write_domain,
    write_problem,
)
from league_ms.symbolic.structs import EitherType

DOMAIN = """\
(define (domain d)
  (:requirements :strips :typing :equality :negative-preconditions)
  (:types a b)
  (:constants k - a)
  (:predicates (p ?x - a) (q ?x - (either a b) ?y - b))
  (:action act
    :parameters (?x - a ?y - (either a b) ?z - b)
    :precondition (and (p ?x) (not (p k)) (q ?y ?z) (not (= ?x ?y)) (= ?x k))
    :effect (and (p k) (not (q ?x ?z)))))
"""

PROBLEM = """\
(define (problem pr)
  (:domain d)
  (:objects a1 - a b1 - b)
  (:init (p a1) (q b1 b1))
  (:goal (and (p k) (not (p a1)) (q k b1))))
"""


def test_equality_negation_constants_and_either_are_read() -> None:
    d = parse_domain(DOMAIN)
    act = d.operators["act"]
    x, y, _ = act.parameters
    k = d.constants["k"]
    assert isinstance(y.type, EitherType) and [t.name for t in y.type.members] == ["a", "b"]
    assert {a.terms for a in act.negative_preconditions} == {(k,)}
    assert act.inequalities == {(x, y)} and act.equalities == {(x, k)}
    assert {a.terms for a in act.add_effects} == {(k,)}
    assert d.requirements == (":strips", ":typing", ":equality", ":negative-preconditions")
    p = parse_problem(PROBLEM, d)
    assert {str(a) for a in p.goal} == {"p(k)", "q(k, b1)"}
    assert {str(a) for a in p.negative_goal} == {"p(a1)"}
    assert {str(a) for a in p.task.negative_goal} == {"p(a1)"}


def test_round_trip_keeps_the_new_constructs() -> None:
    d = parse_domain(DOMAIN)
    text = write_domain(d)
    assert "(not (= ?x ?y))" in text and "(= ?x k)" in text and "(not (p k))" in text
    assert "?y - (either a b)" in text and ":negative-preconditions" in text
    assert parse_domain(text) == d
    p = parse_problem(PROBLEM, d)
    ptext = write_problem(p)
    assert "(not (p a1))" in ptext
    assert parse_problem(ptext, d) == p


def _domain(requirements: str, pre: str = "(p ?x)", eff: str = "(p ?x)", extra: str = "") -> str:
    return (
        f"(define (domain d)\n  (:requirements {requirements})\n  (:types a)\n{extra}"
        "  (:predicates (p ?x - a) (r))\n"
        f"  (:action act :parameters (?x - a)\n    :precondition {pre}\n    :effect {eff}))\n"
    )


REFUSED = {
    "adl": (_domain(":strips :adl"), 2, ":adl"),
    "conditional effects": (_domain(":conditional-effects"), 2, "':conditional-effects'"),
    "action costs": (_domain(":strips :action-costs"), 2, "':action-costs'"),
    "disjunction": (_domain(":strips", pre="(or (p ?x) (r))"), 6, "'or' is not supported"),
    "implication": (_domain(":strips", pre="(imply (p ?x) (r))"), 6, "'imply' is not supported"),
    "exists": (_domain(":strips", pre="(exists (?y - a) (p ?y))"), 6, "'exists'"),
    "forall effect": (_domain(":strips", eff="(forall (?y - a) (p ?y))"), 7, "'forall'"),
    "conditional effect": (_domain(":strips", eff="(when (r) (p ?x))"), 7, "'when'"),
    "numeric effect": (
        _domain(":strips", eff="(and (p ?x) (increase (total-cost) 1))"),
        7,
        "numeric effect 'increase'",
    ),
    "functions": (_domain(":strips", extra="  (:functions (total-cost))\n"), 4, ":functions"),
    "derived": (_domain(":strips", extra="  (:derived (r) (p k))\n"), 4, ":derived"),
    "equality effect": (
        _domain(":strips :equality", eff="(= ?x ?x)"),
        7,
        "(= ...) is no effect",
    ),
    "undeclared negation": (
        _domain(":strips :typing", pre="(and (not (p ?x)))"),
        6,
        "need the :negative-preconditions requirement",
    ),
    "undeclared equality": (
        _domain(":strips :typing", pre="(and (p ?x) (not (= ?x ?x)))"),
        6,
        "need the :equality requirement",
    ),
    "either in types": (
        "(define (domain d) (:requirements :typing)\n  (:types a b c - (either a b)))",
        2,
        "(either ...) is not supported in a type list",
    ),
    "unknown constant": (_domain(":strips", pre="(p kk)"), 6, "'kk' is neither a variable"),
}


@pytest.mark.parametrize("case", list(REFUSED))
def test_unsupported_pddl_is_refused_in_one_line_naming_the_place(case: str) -> None:
    text, line, message = REFUSED[case]
    with pytest.raises(PDDLError) as err:
        parse_domain(text, file="dom.pddl")
    e = err.value
    assert message in e.message, e.message
    assert (e.file, e.line) == ("dom.pddl", line), str(e)
    assert "\n" not in str(e) and str(e).startswith(f"dom.pddl:{line}:")


PROBLEM_REFUSED = {
    "negative goal without the requirement": (
        "(:goal (and (r) (not (p o1))))",
        "need the :negative-preconditions requirement",
    ),
    "negative init": ("(:init (not (r)))", "negative literals (not ...) are not supported here"),
    "equality goal": ("(:goal (= o1 o1))", "equality (= ...) is not supported here"),
    "disjunctive goal": ("(:goal (or (r) (p o1)))", "'or' is not supported"),
    "either object": ("(:objects o2 - (either a))", "(either ...) is not supported in a object"),
}


@pytest.mark.parametrize("case", list(PROBLEM_REFUSED))
def test_unsupported_problem_constructs_are_refused(case: str) -> None:
    section, message = PROBLEM_REFUSED[case]
    d = parse_domain(_domain(":strips :typing"))
    sections = {"objects": "(:objects o1 - a)", "init": "(:init (r))", "goal": "(:goal (r))"}
    key = section[2:].split()[0].rstrip(")")
    sections[key] = section
    text = f"(define (problem q) (:domain d)\n  {sections['objects']}\n  {sections['init']}\n"
    text += f"  {sections['goal']})"
    with pytest.raises(PDDLError) as err:
        parse_problem(text, d, file="prob.pddl")
    assert message in err.value.message, err.value.message
    assert str(err.value).startswith("prob.pddl:") and "\n" not in str(err.value)


def test_a_problem_may_repeat_supported_requirements_but_not_others() -> None:
    d = parse_domain(_domain(":strips :typing"))
    text = "(define (problem q) (:domain d) (:requirements {}) (:init (r)) (:goal (r)))"
    assert (
        parse_problem(text.format(":strips :typing"), d).goal
        == parse_problem(text.format(":strips"), d).init
    )
    with pytest.raises(PDDLError, match="unsupported requirement ':fluents'"):
        parse_problem(text.format(":fluents"), d)
