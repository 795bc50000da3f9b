"""The PDDL subset the reader accepts, and the checks that refuse everything else.

Supported requirements: `:strips`, `:typing`, `:equality` and `:negative-preconditions`; any
other requirement, section or connective is refused in one `PDDLError` line that names it. That
covers `:types` with `- parent` (the root `object` is implicit) and `(either t1 t2)` for
parameters and predicate arguments, `:constants` (also inside action bodies and goals),
`:predicates`, `:action` with `:parameters`, `:precondition` (an `and` of literals, one literal,
or `()`; a literal is an atom, `(not atom)`, `(= t1 t2)` or `(not (= t1 t2))`) and `:effect`
(atoms and `(not atom)`); problems with `:objects`, `:init` and `:goal` (an `and` of atoms, and
of negated atoms with `:negative-preconditions`). Negative literals need
`:negative-preconditions` and `=` needs `:equality` declared. This module holds the pieces both
the domain and the problem parser apply: the requirement names, the literal form and the
refusal of connectives outside STRIPS.
"""

from __future__ import annotations

from league_ms.symbolic.pddl.sexpr import Node, Reader, SList, Token, is_word
from league_ms.symbolic.structs import ROOT_TYPE_NAME

ROOT_TYPE = ROOT_TYPE_NAME
"""The implicit root of every PDDL type hierarchy. Types declared without a parent (or with
`- object`) get no parent at all, so they equal hand-built top-level types such as `Type("peg")`;
`Type.is_subtype_of` treats the parentless `object` as everyone's supertype."""

SUPPORTED_REQUIREMENTS = (":strips", ":typing", ":equality", ":negative-preconditions")


def check_requirement(reader: Reader, node: Node) -> str:
    """The lower-case name of a supported requirement token; PDDLError for anything else."""
    if not isinstance(node, Token) or node.lower not in SUPPORTED_REQUIREMENTS:
        raise reader.error(
            node,
            f"unsupported requirement {getattr(node, 'text', '(...)')!r} "
            f"(supported: {', '.join(SUPPORTED_REQUIREMENTS)})",
        )
    return node.lower


def literal(reader: Reader, node: Node, where: str) -> tuple[SList, Token | None]:
    """An atom, `(= t1 t2)` or its negation -> (the inner list, the `not` token or None)."""
    if not isinstance(node, SList) or not node.items:
        raise reader.error(node, f"{where}: expected an atom such as (HandEmpty)")
    head = node.items[0]
    if isinstance(head, Token) and head.lower == "not":
        if len(node.items) != 2 or not isinstance(node.items[1], SList):
            raise reader.error(node, f"{where}: expected (not (ATOM ...))")
        inner = node.items[1]
        if not inner.items or is_word(inner.items[0], "not"):
            raise reader.error(inner, f"{where}: expected an atom inside (not ...)")
        reject_connective(reader, inner, where)
        return inner, head
    reject_connective(reader, node, where)
    return node, None


def reject_connective(reader: Reader, node: SList, where: str) -> None:
    """PDDLError naming a connective, numeric effect or comparison heading `node`."""
    head = node.items[0]
    if isinstance(head, Token):
        word = head.lower
        if word in ("or", "imply", "forall", "exists", "when", "and"):
            raise reader.error(
                head,
                f"{where}: '{head.text}' is not supported here (STRIPS with negative literals "
                "and equality only)",
            )
        if word in ("increase", "decrease", "assign", "scale-up", "scale-down"):
            raise reader.error(head, f"{where}: numeric effect '{head.text}' is not supported")
        if word in ("<", ">", "<=", ">="):
            raise reader.error(head, f"{where}: numeric comparison '{head.text}' is not supported")
