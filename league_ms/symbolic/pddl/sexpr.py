"""The PDDL s-expression reader: text to positioned tokens and lists, and `PDDLError`.

This module knows parentheses, words, comments and the shapes every PDDL file shares (the one
`(define (KIND name) ...)` form, keyword sections, names, `?variables`, typed lists), and nothing
of what a domain or problem means. Every token keeps its line and column, so the parsers built on
it raise `PDDLError` at the exact place in the file where something is wrong.
"""

from __future__ import annotations

import bisect
import re
from collections.abc import Iterable, Sequence

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_\-]*$")
_TOKEN = re.compile(r";[^\n]*|[()]|[^\s();]+")
_NEWLINE = re.compile(r"\n")


class PDDLError(ValueError):
    """A PDDL text is malformed or inconsistent; says where (file:line:column) and what."""

    def __init__(self, file: str, line: int, column: int, message: str) -> None:
        self.file = file
        self.line = line
        self.column = column
        self.message = message
        super().__init__(f"{file}:{line}:{column}: {message}")


class Token:
    """A word or parenthesis with its position (plain slots: a file has thousands of them)."""

    __slots__ = ("column", "line", "lower", "text")

    def __init__(self, text: str, line: int, column: int) -> None:
        self.text = text
        self.line = line
        self.column = column
        self.lower = text.lower()

    def __repr__(self) -> str:
        return f"Token({self.text!r}, {self.line}, {self.column})"


class SList:
    """A parenthesised s-expression; `open` is the '(' token (its position names the list)."""

    __slots__ = ("items", "open")

    def __init__(self, open: Token, items: tuple[Node, ...]) -> None:
        self.open = open
        self.items = items

    @property
    def line(self) -> int:
        return self.open.line

    @property
    def column(self) -> int:
        return self.open.column


Node = Token | SList


class Reader:
    """Tokenizes and parses one PDDL text into s-expressions; raises PDDLError with positions."""

    def __init__(self, text: str, file: str) -> None:
        self.text = text
        self.file = file

    def error(self, where: Token | SList | tuple[int, int], message: str) -> PDDLError:
        if isinstance(where, tuple):
            return PDDLError(self.file, where[0], where[1], message)
        return PDDLError(self.file, where.line, where.column, message)

    def tokens(self) -> list[Token]:
        text = self.text
        starts = [0]
        starts += [m.end() for m in _NEWLINE.finditer(text)]
        out: list[Token] = []
        line, next_start = 1, starts[1] if len(starts) > 1 else len(text) + 1
        for m in _TOKEN.finditer(text):
            word = m.group()
            if word[0] == ";":
                continue
            pos = m.start()
            if pos >= next_start:
                line = bisect.bisect_right(starts, pos)
                next_start = starts[line] if line < len(starts) else len(text) + 1
            out.append(Token(word, line, pos - starts[line - 1] + 1))
        return out

    def forms(self) -> list[Node]:
        """Top-level s-expressions; unbalanced parentheses are reported at the culprit token."""
        stack: list[tuple[Token, list[Node]]] = []
        top: list[Node] = []
        for tok in self.tokens():
            if tok.text == "(":
                stack.append((tok, []))
            elif tok.text == ")":
                if not stack:
                    raise self.error(tok, "unbalanced ')': no matching '('")
                open_tok, items = stack.pop()
                node = SList(open_tok, tuple(items))
                (stack[-1][1] if stack else top).append(node)
            else:
                (stack[-1][1] if stack else top).append(tok)
        if stack:
            raise self.error(stack[-1][0], "unbalanced '(': missing ')' before end of file")
        return top

    def define(self, kind: str) -> tuple[SList, Token, list[SList]]:
        """The single `(define (KIND name) sections...)` form: (form, name token, sections)."""
        forms = self.forms()
        if not forms:
            raise self.error((1, 1), f"empty input: expected (define ({kind} NAME) ...)")
        if len(forms) > 1:
            raise self.error(forms[1], "unexpected text after the (define ...) form")
        form = forms[0]
        if not isinstance(form, SList):
            raise self.error(form, f"expected (define ({kind} NAME) ...), got {form.text!r}")
        if not form.items or not is_word(form.items[0], "define"):
            raise self.error(form, f"expected (define ({kind} NAME) ...)")
        if len(form.items) < 2:
            raise self.error(form, f"(define ...) lacks its ({kind} NAME) header")
        header = form.items[1]
        if (
            not isinstance(header, SList)
            or len(header.items) != 2
            or not is_word(header.items[0], kind)
            or not isinstance(header.items[1], Token)
        ):
            raise self.error(header, f"expected ({kind} NAME) after define")
        name = self.name(header.items[1], kind)
        sections: list[SList] = []
        for node in form.items[2:]:
            if (
                not isinstance(node, SList)
                or not node.items
                or not isinstance(node.items[0], Token)
            ):
                raise self.error(node, "expected a section such as (:predicates ...)")
            sections.append(node)
        return form, name, sections

    def name(self, node: Node, what: str) -> Token:
        """A plain identifier token (not a list, not a variable, not a keyword)."""
        if not isinstance(node, Token):
            raise self.error(node, f"expected a {what} name, got a list")
        if not _NAME.match(node.text):
            raise self.error(node, f"invalid {what} name {node.text!r}")
        return node

    def variable(self, node: Node, what: str) -> Token:
        if not isinstance(node, Token):
            raise self.error(node, f"expected a {what} variable, got a list")
        if not node.text.startswith("?") or not _NAME.match(node.text[1:]):
            raise self.error(node, f"invalid {what} variable {node.text!r} (expected ?name)")
        return node

    def typed_list(
        self, items: Sequence[Node], what: str, *, variables: bool, either: bool = False
    ) -> list[tuple[Token, Node | None]]:
        """`a b - t c` -> [(a, t), (b, t), (c, None)]; None means the root type.

        With `either`, a type may be `(either t1 t2 ...)` (returned as its list node).
        """
        out: list[tuple[Token, Node | None]] = []
        pending: list[Token] = []
        i = 0
        while i < len(items):
            node = items[i]
            if isinstance(node, Token) and node.text == "-":
                if not pending:
                    raise self.error(node, f"'-' without a {what} before it")
                if i + 1 >= len(items):
                    raise self.error(node, f"'-' without a type after it in the {what} list")
                type_tok = self.type_after_dash(items[i + 1], what, either)
                out.extend((p, type_tok) for p in pending)
                pending = []
                i += 2
                continue
            tok = self.variable(node, what) if variables else self.name(node, what)
            pending.append(tok)
            i += 1
        out.extend((p, None) for p in pending)
        return out

    def type_after_dash(self, type_node: Node, what: str, either: bool) -> Node:
        """The type of a typed-list run: a type name, or `(either ...)` where `either` allows."""
        if not isinstance(type_node, SList):
            return self.name(type_node, "type")
        head = type_node.items[0] if type_node.items else None
        if not (isinstance(head, Token) and head.lower == "either"):
            raise self.error(type_node, "expected a type name after '-'")
        if not either:
            raise self.error(
                type_node,
                f"(either ...) is not supported in a {what} list (only for "
                "parameters and predicate arguments)",
            )
        if len(type_node.items) < 2:
            raise self.error(type_node, "(either ...) needs at least one type")
        for member in type_node.items[1:]:
            self.name(member, "type")
        return type_node


def is_word(node: Node, word: str) -> bool:
    return isinstance(node, Token) and node.lower == word


def keyword_sections(
    reader: Reader, sections: Iterable[SList], allowed: Sequence[str], repeatable: Sequence[str]
) -> dict[str, list[SList]]:
    """Sections by their lower-case keyword; unknown and (non-repeatable) duplicate ones refused."""
    by_key: dict[str, list[SList]] = {}
    for sec in sections:
        head = sec.items[0]
        assert isinstance(head, Token)
        key = head.lower
        if key not in allowed:
            raise reader.error(
                head, f"unsupported section {head.text!r} (supported: {', '.join(allowed)})"
            )
        if key in by_key and key not in repeatable:
            raise reader.error(head, f"duplicate section {head.text!r}")
        by_key.setdefault(key, []).append(sec)
    return by_key
