"""Human output of `batchlfd bench rollouts|planner|learn`: each section of the result as a
rich table (the JSON output carries the same values unformatted)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from rich import box
from rich.console import Console
from rich.table import Table


def compact_table(title: str, **options) -> Table:
    """The bench tables' style: a rule under the header, one space between columns, no
    outer border, so they fit an 80-column terminal."""
    return Table(title=title, box=box.SIMPLE_HEAD, padding=0, show_edge=False, **options)


def number_text(value: float) -> str:
    """Three significant digits below 100; whole numbers, thousands separated, from 100 up
    (999.7 is "1,000", not "1e+03")."""
    if abs(value) >= 100:
        return f"{value:,.0f}"
    return f"{value:.3g}"


def cell_text(value) -> str:
    if isinstance(value, bool) or value is None:
        return str(value)
    if isinstance(value, int):
        return f"{value:,}"
    if isinstance(value, float):
        return number_text(value)
    if isinstance(value, Mapping):
        return ", ".join(f"{k}={cell_text(v)}" for k, v in value.items()) or "-"
    if isinstance(value, Sequence) and not isinstance(value, str):
        return ", ".join(cell_text(v) for v in value) or "-"
    return str(value)


def section_table(title: str, rows: Sequence[Mapping], width: int = 80) -> Table:
    """A table of `rows` (dicts): one column per field where that fits in `width`
    characters, else one line per field and one column per row."""
    fields = list(dict.fromkeys(key for row in rows for key in row))
    cells = [[cell_text(row.get(field, "")) for field in fields] for row in rows]
    table = compact_table(title, title_justify="left")
    wide = sum(max(len(f), *(len(c[i]) for c in cells)) for i, f in enumerate(fields))
    if wide + len(fields) - 1 <= width:
        for field in fields:
            numeric = all(isinstance(row.get(field), (int, float)) for row in rows)
            table.add_column(field, justify="right" if numeric else "left")
        for row_cells in cells:
            table.add_row(*row_cells)
        return table
    table.add_column("field")
    for i in range(len(rows)):
        name = f"row {i + 1}" if len(rows) > 1 else "value"
        table.add_column(name, justify="right", overflow="fold")
    for i, field in enumerate(fields):
        table.add_row(field, *(c[i] for c in cells))
    return table


def print_result(result: Mapping, console: Console | None = None) -> None:
    """`result` = {"machine": text, section: list of dicts or one dict, ...}."""
    console = console or Console()
    console.print(f"machine: {result['machine']}", highlight=False)
    for key, value in result.items():
        if key == "machine":
            continue
        if not isinstance(value, (Mapping, list, tuple)):
            console.print(f"{key}: {cell_text(value)}", highlight=False)
            continue
        rows = [value] if isinstance(value, Mapping) else list(value)
        if rows:
            console.print(section_table(key, rows, console.width))
        else:
            console.print(f"{key}: no rows", highlight=False)
