"""Read and write PDDL domains and problems as league_ms symbolic structs.

A task's predicates and operators are defined once, in a PDDL file (DESIGN rule 3); this package
turns that file into `Predicate` / `LiftedOperator` / `GroundAtom` values and back. Every syntax
or semantic error raises `PDDLError` naming the file, line and column of the offending token, so a
typo in a domain file is found at load time and not as a puzzling planner failure. Its modules:
`sexpr` (tokens, s-expressions, `PDDLError`), `requirements` (the supported subset), `domain`,
`problem` and `writer`; the names below are the interface the rest of league_ms imports.
"""

from league_ms.symbolic.pddl.domain import Domain, parse_domain, read_domain
from league_ms.symbolic.pddl.problem import Problem, parse_problem, read_problem
from league_ms.symbolic.pddl.requirements import ROOT_TYPE, SUPPORTED_REQUIREMENTS
from league_ms.symbolic.pddl.sexpr import PDDLError
from league_ms.symbolic.pddl.writer import write_domain, write_problem

__all__ = [
    "ROOT_TYPE",
    "SUPPORTED_REQUIREMENTS",
    "Domain",
    "PDDLError",
    "Problem",
    "parse_domain",
    "parse_problem",
    "read_domain",
    "read_problem",
    "write_domain",
    "write_problem",
]
