"""The shared benchmark table: cells, Markdown layout and the written file."""

from __future__ import annotations

from league_ms.bench.tables import format_cell, markdown_table, report_table

COLUMNS = {"task": "task", "ms": "median ms", "n": "plans"}


def test_cells_and_markdown(tmp_path) -> None:
    assert format_cell(None) == "-" and format_cell(1.234, 1) == "1.2" and format_cell(3) == "3"
    rows = [{"task": "A", "ms": 1.5, "n": 10}, {"task": "B", "ms": None, "n": 0}]
    text = markdown_table(rows, COLUMNS)
    assert text.splitlines() == [
        "| task | median ms | plans |",
        "|---|---|---|",
        "| A | 1.50 | 10 |",
        "| B | - | 0 |",
    ]
    out = tmp_path / "sub" / "t.md"
    report_table(rows, COLUMNS, "title", left=("task",), out=out)
    assert out.read_text() == text
