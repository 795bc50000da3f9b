"""Grounding: all type-consistent bindings of lifted operators (and predicates) to objects.

Deterministic: objects are taken in sorted-name order and operators in the order given, so the
same inputs always give the same list of ground operators (and hence the same plans).
"""

from __future__ import annotations

import itertools
from collections.abc import Collection, Iterable, Iterator, Sequence

from league_ms.symbolic.structs import GroundOperator, LiftedOperator, Object, Type


def bindings(types: Sequence[Type], objects: Collection[Object]) -> Iterator[tuple[Object, ...]]:
    """Every tuple of objects whose i-th object is an instance of types[i] (subtypes respected).

    Objects may repeat within a tuple (PDDL semantics); callers that need distinct objects filter.
    """
    ordered = sorted(objects)
    candidates = [[o for o in ordered if o.is_instance(t)] for t in types]
    return itertools.product(*candidates)


def ground(
    objects: Collection[Object], operators: Iterable[LiftedOperator]
) -> list[GroundOperator]:
    """All ground operators <op, delta> with type-consistent, pairwise-distinct bindings.

    Distinct objects per binding: a skill such as Place(?a, ?b) is never meant to act on one
    object twice, and leaving such operators out keeps the search space honest.
    """
    out: list[GroundOperator] = []
    for op in operators:
        for objs in bindings(op.types, objects):
            if len(set(objs)) == len(objs):
                out.append(GroundOperator(op, objs))
    return out
