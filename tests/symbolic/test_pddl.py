"""PDDL I/O: exact round trips (bundled and generated files) and positioned errors."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from league_ms.symbolic import (
    GroundAtom,
    LiftedAtom,
    LiftedOperator,
    Object,
    Predicate,
    Type,
    Variable,
)
from league_ms.symbolic.pddl import (
    Domain,
    PDDLError,
    Problem,
    parse_domain,
    parse_problem,
    read_domain,
    read_problem,
    write_domain,
    write_problem,
)

EXAMPLE = Path(__file__).resolve().parents[2] / "examples/pddl/stow_hammer"

DOMAIN = """\
(define (domain stow_hammer)
  (:requirements :strips :typing)
  (:types tool - object hammer - tool cabinet)
  (:predicates
    (HandEmpty)
    (Holding ?h - hammer)
    (OnTable ?h - hammer)
    (InCabinet ?h - hammer ?c - cabinet)
    (Open ?c - cabinet))
  (:action Pick
    :parameters (?h - hammer)
    :precondition (and (HandEmpty) (OnTable ?h))
    :effect (and (Holding ?h) (not (HandEmpty)) (not (OnTable ?h))))
  (:action Place
    :parameters (?h - hammer ?c - cabinet)
    :precondition (and (Holding ?h) (Open ?c))
    :effect (and (HandEmpty) (InCabinet ?h ?c) (not (Holding ?h)))))
"""

PROBLEM = """\
(define (problem p)
  (:domain stow_hammer)
  (:objects h0 h1 - hammer c0 - cabinet)
  (:init (HandEmpty) (OnTable h0) (OnTable h1) (Open c0))
  (:goal (and (InCabinet h0 c0))))
"""


def test_bundled_files_round_trip_exactly():
    domain = read_domain(EXAMPLE / "domain.pddl")
    problem = read_problem(EXAMPLE / "problem.pddl", domain)
    assert list(domain.operators) == ["Pick", "Place", "Pull", "Push"]
    assert list(domain.types) == ["object", "hammer", "cabinet"]
    text = write_domain(domain)
    assert parse_domain(text) == domain
    assert write_domain(parse_domain(text)) == text  # deterministic output
    ptext = write_problem(problem)
    assert parse_problem(ptext, domain) == problem
    assert write_problem(parse_problem(ptext, domain)) == ptext
    assert len(problem.init) == 6 and len(problem.goal) == 4


def test_action_maps_to_par_pre_eff_plus_eff_minus():
    domain = parse_domain(DOMAIN)
    hammer = domain.types["hammer"]
    assert hammer.parent == domain.types["tool"] and domain.types["tool"].parent is None
    pick = domain.operators["Pick"]
    h = Variable("?h", hammer)
    p = domain.predicates
    assert pick.parameters == (h,)
    assert pick.preconditions == {LiftedAtom(p["HandEmpty"], ()), LiftedAtom(p["OnTable"], (h,))}
    assert pick.add_effects == {LiftedAtom(p["Holding"], (h,))}
    assert pick.delete_effects == {LiftedAtom(p["HandEmpty"], ()), LiftedAtom(p["OnTable"], (h,))}


def test_problem_objects_init_goal_and_task():
    domain = parse_domain(DOMAIN)
    problem = parse_problem(PROBLEM, domain)
    h0 = Object("h0", domain.types["hammer"])
    c0 = Object("c0", domain.types["cabinet"])
    assert list(problem.objects) == ["h0", "h1", "c0"]
    assert problem.goal == {GroundAtom(domain.predicates["InCabinet"], (h0, c0))}
    assert GroundAtom(domain.predicates["OnTable"], (h0,)) in problem.init
    task = problem.task
    assert task.objects == frozenset(problem.objects.values())
    assert task.init == problem.init and task.goal == problem.goal


def test_keywords_and_names_are_case_insensitive_and_keep_declared_spelling():
    text = """
    (DEFINE (DOMAIN Mixed) ; a comment (with parens)
      (:REQUIREMENTS :STRIPS)
      (:PREDICATES (HandEmpty) (Ready ?X))
      (:ACTION Go :PARAMETERS (?x) :PRECONDITION (ready ?X) :EFFECT (AND (handempty))))
    """
    domain = parse_domain(text)
    go = domain.operators["Go"]
    assert [a.predicate.name for a in go.preconditions] == ["Ready"]
    assert [a.predicate.name for a in go.add_effects] == ["HandEmpty"]
    assert go.parameters[0].name == "?x" and go.parameters[0].type.name == "object"
    # Untyped arguments have the root type, which accepts every object.
    prob = parse_problem(
        "(define (problem q) (:domain mixed) (:objects a) (:init (READY A)) (:goal (handempty)))",
        domain,
    )
    assert [str(a) for a in prob.init] == ["Ready(a)"]


def test_empty_precondition_forms_and_constants():
    text = """(define (domain k) (:requirements :strips :typing) (:types box)
      (:constants lid - box)
      (:predicates (Done) (Closed ?b - box))
      (:action a :parameters () :precondition () :effect (Done))
      (:action b :parameters (?b - box) :precondition (and) :effect (and (Closed ?b))))"""
    domain = parse_domain(text)
    assert domain.operators["a"].preconditions == frozenset()
    assert domain.operators["b"].preconditions == frozenset()
    assert list(domain.constants) == ["lid"]
    assert parse_domain(write_domain(domain)) == domain
    problem = parse_problem(
        "(define (problem q) (:domain k) (:objects b1 - box) (:init) (:goal (Closed lid)))", domain
    )
    assert {o.name for o in problem.task.objects} == {"b1", "lid"}
    assert parse_problem(write_problem(problem), domain) == problem


# ------------------------------------------------------------------------------------------
# Generated domains and problems


NAMES = [f"t{i}" for i in range(4)]


@st.composite
def domains_and_problems(draw: st.DrawFn) -> tuple[Domain, Problem]:
    """Random typed domains (type trees, predicates, operators) with a problem over them."""
    types: dict[str, Type] = {"object": Type("object")}
    for name in NAMES[: draw(st.integers(0, 4))]:
        parent_name = draw(st.sampled_from(list(types)))
        parent = None if parent_name == "object" else types[parent_name]
        types[name] = Type(name, parent)
    type_list = list(types.values())
    predicates: dict[str, Predicate] = {}
    for i in range(draw(st.integers(1, 5))):
        arg_types = draw(st.lists(st.sampled_from(type_list), max_size=3))
        predicates[f"P{i}"] = Predicate(f"P{i}", tuple(arg_types))
    operators: dict[str, LiftedOperator] = {}
    for i in range(draw(st.integers(0, 3))):
        params = tuple(
            Variable(f"?v{j}", t)
            for j, t in enumerate(draw(st.lists(st.sampled_from(type_list), max_size=3)))
        )
        atoms = []
        for pred in predicates.values():
            choices = [[v for v in params if v.type.is_subtype_of(t)] for t in pred.types]
            if all(choices):
                args = tuple(draw(st.sampled_from(c)) for c in choices)
                atoms.append(LiftedAtom(pred, args))
        parts = [draw(st.sets(st.sampled_from(atoms))) if atoms else set() for _ in range(3)]
        operators[f"op{i}"] = LiftedOperator(f"op{i}", params, *parts)
    objects = {
        f"o{i}": Object(f"o{i}", draw(st.sampled_from(type_list)))
        for i in range(draw(st.integers(0, 4)))
    }
    ground = []
    for pred in predicates.values():
        choices = [[o for o in objects.values() if o.is_instance(t)] for t in pred.types]
        if all(choices):
            ground.append(GroundAtom(pred, tuple(draw(st.sampled_from(c)) for c in choices)))
    init = draw(st.frozensets(st.sampled_from(ground))) if ground else frozenset()
    goal = draw(st.frozensets(st.sampled_from(ground))) if ground else frozenset()
    domain = Domain("gen", types, predicates, operators)
    return domain, Problem("gp", "gen", objects, init, goal)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(domains_and_problems())
def test_generated_domains_and_problems_round_trip(pair: tuple[Domain, Problem]):
    domain, problem = pair
    text = write_domain(domain)
    assert parse_domain(text) == domain, text
    assert write_domain(parse_domain(text)) == text
    ptext = write_problem(problem)
    assert parse_problem(ptext, domain) == problem, ptext


# ------------------------------------------------------------------------------------------
# Errors: the position of the offending token, marked by '@' in the texts below


def _mark(text: str) -> tuple[str, int, int]:
    """Remove the '@' marker; return the text and the 1-based line and column it marked."""
    i = text.index("@")
    line = text.count("\n", 0, i) + 1
    column = i - (text.rfind("\n", 0, i) + 1) + 1
    return text[:i] + text[i + 1 :], line, column


def _domain_with(old: str, new: str) -> str:
    assert old in DOMAIN, old
    return DOMAIN.replace(old, new, 1)


DOMAIN_ERRORS = {
    "unbalanced close": (DOMAIN + "@)", "unbalanced ')'"),
    "unbalanced open": (_domain_with("(:action Place", "@(:action Place (")[:-2], "missing ')'"),
    "unknown type in parameters": (
        _domain_with("(?h - hammer ?c", "(?h - @hamer ?c"),
        "unknown type 'hamer'",
    ),
    "unknown type in predicates": (
        _domain_with("(Open ?c - cabinet)", "(Open ?c - @cabnet)"),
        "unknown type 'cabnet'",
    ),
    "unknown parent type": (_domain_with("hammer - tool", "hammer - @tol"), "unknown type 'tol'"),
    "cyclic types": (
        _domain_with("tool - object hammer - tool", "tool - hammer hammer - @tool"),
        "cyclic type hierarchy: tool - hammer - tool",
    ),
    "unknown predicate": (
        _domain_with("(and (HandEmpty) (OnTable ?h))", "(and (HandEmpty) (@OnTabel ?h))"),
        "unknown predicate 'OnTabel'",
    ),
    "wrong arity": (
        _domain_with("(InCabinet ?h ?c) (not", "(@InCabinet ?h) (not"),
        "wrong arity: predicate InCabinet takes 2 argument(s), got 1",
    ),
    "undefined variable": (
        _domain_with("(Open ?c))\n    :effect", "(Open @?d))\n    :effect"),
        "undefined variable ?d in action Place",
    ),
    "wrong variable type": (
        _domain_with("(Holding ?h) (Open ?c))", "(Holding ?h) (Open @?h))"),
        "wrong type: ?h has type hammer, predicate Open expects cabinet",
    ),
    "negative precondition": (
        _domain_with("(and (HandEmpty) (OnTable ?h))", "(and (@not (HandEmpty)) (OnTable ?h))"),
        "negative preconditions",
    ),
    "unsupported requirement": (
        _domain_with(":strips :typing", ":strips @:adl"),
        "unsupported requirement ':adl'",
    ),
    "duplicate predicate": (
        _domain_with("(Open ?c - cabinet))", "(Open ?c - cabinet) (@open))"),
        "predicate 'open' is declared twice",
    ),
    "disjunction": (
        _domain_with("(and (HandEmpty) (OnTable ?h))", "(@or (HandEmpty) (OnTable ?h))"),
        "'or' is not supported",
    ),
    "unsupported section": (
        _domain_with("  (:predicates", "  (@:functions) (:predicates"),
        ":functions",
    ),
    "wrong header": ("(define @(problem x))", "expected (domain NAME)"),
    "empty input": ("@", "empty input"),
}


@pytest.mark.parametrize("case", list(DOMAIN_ERRORS))
def test_malformed_domain_reports_file_line_column(case: str):
    marked, message = DOMAIN_ERRORS[case]
    text, line, column = _mark(marked)
    with pytest.raises(PDDLError) as err:
        parse_domain(text, file="domain.pddl")
    e = err.value
    assert message in e.message
    assert (e.file, e.line, e.column) == ("domain.pddl", line, column), str(e)
    assert str(e) == f"domain.pddl:{line}:{column}: {e.message}"


def _problem_with(old: str, new: str) -> str:
    assert old in PROBLEM, old
    return PROBLEM.replace(old, new, 1)


PROBLEM_ERRORS = {
    "unknown object": (
        _problem_with("(OnTable h1)", "(OnTable @h2)"),
        "unknown object 'h2'",
    ),
    "wrong object type": (
        _problem_with("(Open c0)", "(Open @h0)"),
        "wrong type: object h0 has type hammer, predicate Open expects cabinet",
    ),
    "domain name mismatch": (
        _problem_with("(:domain stow_hammer)", "(:domain @stow_hamer)"),
        "domain name mismatch",
    ),
    "unknown type": (_problem_with("c0 - cabinet", "c0 - @cabnet"), "unknown type 'cabnet'"),
    "unknown predicate in goal": (
        _problem_with("(InCabinet h0 c0)", "(@Stowed h0 c0)"),
        "unknown predicate 'Stowed'",
    ),
    "wrong arity in init": (_problem_with("(HandEmpty)", "(@HandEmpty h0)"), "wrong arity"),
    "negative goal": (
        _problem_with("(and (InCabinet h0 c0))", "(and (@not (OnTable h0)))"),
        "negative literals",
    ),
    "duplicate object": (_problem_with("h0 h1 - hammer", "h0 @h0 - hammer"), "declared twice"),
}


@pytest.mark.parametrize("case", list(PROBLEM_ERRORS))
def test_malformed_problem_reports_file_line_column(case: str):
    marked, message = PROBLEM_ERRORS[case]
    text, line, column = _mark(marked)
    with pytest.raises(PDDLError) as err:
        parse_problem(text, parse_domain(DOMAIN), file="problem.pddl")
    e = err.value
    assert message in e.message
    assert (e.file, e.line, e.column) == ("problem.pddl", line, column), str(e)


def test_read_domain_names_the_path_in_errors(tmp_path: Path):
    path = tmp_path / "broken.pddl"
    path.write_text(_domain_with("(?h - hammer ?c", "(?h - hamer ?c"))
    with pytest.raises(PDDLError) as err:
        read_domain(path)
    assert err.value.file == str(path)
    assert str(err.value).startswith(f"{path}:15:")
    assert isinstance(err.value, ValueError)
