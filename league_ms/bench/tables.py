"""Benchmark tables: one row dict per measurement, shown with rich and written as Markdown."""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from pathlib import Path

from rich.console import Console
from rich.table import Table


def format_cell(value: object, digits: int = 2) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def markdown_table(rows: Sequence[dict], columns: Mapping[str, str], digits: int = 2) -> str:
    """`columns` maps row keys to headers, in column order."""
    lines = ["| " + " | ".join(columns.values()) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(format_cell(r[c], digits) for c in columns) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def report_table(
    rows: Sequence[dict],
    columns: Mapping[str, str],
    title: str,
    left: Collection[str] = (),
    min_width: int = 112,
    digits: int = 2,
    out: str | Path | None = None,
) -> None:
    """Print the rows as a rich table (columns in `left` left-aligned) and, with `out`, write them
    as Markdown there."""
    table = Table(title=title)
    for key, header in columns.items():
        table.add_column(header, justify="left" if key in left else "right")
    for r in rows:
        table.add_row(*(format_cell(r[c], digits) for c in columns))
    # Wide enough for all columns even where stdout is not a terminal (rich then assumes 80).
    console = Console()
    console.width = max(console.width, min_width)
    console.print(table)
    if out is not None:
        path = Path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(markdown_table(rows, columns, digits))
