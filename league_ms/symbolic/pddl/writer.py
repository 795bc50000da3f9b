"""PDDL writers: a `Domain` or `Problem` back to PDDL text that the parsers read to an equal value.

The output is deterministic (atoms sorted, declarations in dict order, requirements in a fixed
order), so a written file diffs cleanly and `parse_domain(write_domain(d)) == d` and
`parse_problem(write_problem(p), domain) == p` hold for every parsed value.
"""

from __future__ import annotations

from collections.abc import Sequence

from league_ms.symbolic.pddl.domain import Domain
from league_ms.symbolic.pddl.problem import Problem
from league_ms.symbolic.pddl.requirements import ROOT_TYPE, SUPPORTED_REQUIREMENTS
from league_ms.symbolic.structs import EitherType, GroundAtom, LiftedAtom, LiftedOperator, Predicate


def _lifted_key(atom: LiftedAtom) -> tuple[str, tuple[str, ...]]:
    return atom.predicate.name, tuple(t.name for t in atom.terms)


def _lifted_str(atom: LiftedAtom) -> str:
    return "(" + " ".join([atom.predicate.name, *(t.name for t in atom.terms)]) + ")"


def _equation_strs(op: LiftedOperator) -> list[str]:
    eqs = sorted(f"(= {x.name} {y.name})" for x, y in op.equalities)
    return eqs + sorted(f"(not (= {x.name} {y.name}))" for x, y in op.inequalities)


def _requirements(domain: Domain) -> list[str]:
    """`:strips :typing` plus what the operators use or the domain declared, in a fixed order."""
    used = {":strips", ":typing", *domain.requirements}
    ops = domain.operators.values()
    if any(op.equalities or op.inequalities for op in ops):
        used.add(":equality")
    if any(op.negative_preconditions for op in ops):
        used.add(":negative-preconditions")
    return [r for r in SUPPORTED_REQUIREMENTS if r in used]


def _ground_str(atom: GroundAtom) -> str:
    return "(" + " ".join([atom.predicate.name, *(o.name for o in atom.objects)]) + ")"


def _typed_runs(pairs: Sequence[tuple[str, str]]) -> list[str]:
    """Group consecutive (name, type) pairs of one type: ['a b - t', 'c - u']."""
    lines: list[str] = []
    i = 0
    while i < len(pairs):
        j = i
        while j < len(pairs) and pairs[j][1] == pairs[i][1]:
            j += 1
        lines.append(" ".join(n for n, _ in pairs[i:j]) + f" - {pairs[i][1]}")
        i = j
    return lines


def _typed_section(keyword: str, pairs: Sequence[tuple[str, str]]) -> list[str]:
    """`(:types ...)`, `(:constants ...)` or `(:objects ...)`, one run of one type a line."""
    return [f"  ({keyword}", *(f"    {line}" for line in _typed_runs(pairs)), "  )"]


def _predicate_args(pred: Predicate) -> str:
    """Predicates keep only argument types, so variable names are derived from the type names."""
    counts = {t.name: sum(u.name == t.name for u in pred.types) for t in pred.types}
    seen: dict[str, int] = {}
    parts = []
    for t in pred.types:
        base = (
            "_".join(m.name for m in t.members).lower()
            if isinstance(t, EitherType)
            else t.name.lower()
        )
        if counts[t.name] > 1:
            seen[t.name] = seen.get(t.name, 0) + 1
            base = f"{base}{seen[t.name]}"
        parts.append(f"?{base} - {t.name}")
    return " ".join(parts)


def _action(op: LiftedOperator) -> list[str]:
    params = " ".join(f"{v.name} - {v.type.name}" for v in op.parameters)
    pre_parts = [_lifted_str(a) for a in sorted(op.preconditions, key=_lifted_key)]
    pre_parts += [
        f"(not {_lifted_str(a)})" for a in sorted(op.negative_preconditions, key=_lifted_key)
    ]
    pre = " ".join(pre_parts + _equation_strs(op))
    eff = [_lifted_str(a) for a in sorted(op.add_effects, key=_lifted_key)]
    eff += [f"(not {_lifted_str(a)})" for a in sorted(op.delete_effects, key=_lifted_key)]
    return [
        f"  (:action {op.name}",
        f"    :parameters ({params})",
        f"    :precondition (and{' ' + pre if pre else ''})",
        f"    :effect (and{' ' + ' '.join(eff) if eff else ''})",
        "  )",
    ]


def write_domain(domain: Domain) -> str:
    """Domain as PDDL text; `parse_domain(write_domain(d)) == d`."""
    out = [
        f"(define (domain {domain.name})",
        f"  (:requirements {' '.join(_requirements(domain))})",
    ]
    types = [
        (t.name, t.parent.name if t.parent is not None else ROOT_TYPE)
        for t in domain.types.values()
        if t.name != ROOT_TYPE
    ]
    if types:
        out += _typed_section(":types", types)
    if domain.constants:
        out += _typed_section(
            ":constants", [(o.name, o.type.name) for o in domain.constants.values()]
        )
    out.append("  (:predicates")
    for p in domain.predicates.values():
        args = _predicate_args(p)
        out.append(f"    ({p.name}{' ' + args if args else ''})")
    out.append("  )")
    for op in domain.operators.values():
        out += _action(op)
    out.append(")")
    return "\n".join(out) + "\n"


def write_problem(problem: Problem) -> str:
    """Problem as PDDL text; `parse_problem(write_problem(p), domain) == p`."""
    out = [f"(define (problem {problem.name})", f"  (:domain {problem.domain_name})"]
    if problem.objects:
        out += _typed_section(":objects", [(o.name, o.type.name) for o in problem.objects.values()])
    out.append("  (:init")
    out += [f"    {_ground_str(a)}" for a in sorted(problem.init)]
    out.append("  )")
    out.append("  (:goal (and")
    out += [f"    {_ground_str(a)}" for a in sorted(problem.goal)]
    out += [f"    (not {_ground_str(a)})" for a in sorted(problem.negative_goal)]
    out.append("  ))")
    out.append(")")
    return "\n".join(out) + "\n"
