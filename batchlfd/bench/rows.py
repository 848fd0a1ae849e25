"""The rows of a benchmark as they finish: each printed at once (a JSON line on stderr) and
kept, with the latest progress row, for what an interrupted run still writes."""

from __future__ import annotations

import json
import sys


class Rows(list):
    """The rows a benchmark has finished, and its latest progress row: what a run that is
    interrupted (Ctrl-C, or the SIGTERM of `timeout`) still writes (`kept()`)."""

    def __init__(self) -> None:
        super().__init__()
        self.progress: dict | None = None

    def kept(self) -> list[dict]:
        """The finished rows, then the latest progress row if it came after them."""
        return [*self, self.progress] if self.progress is not None else list(self)


def _emit(row: dict, rows: Rows | None = None) -> dict:
    """Print `row` (a JSON line on stderr) and keep it in `rows`: a finished row is
    appended, a progress row replaces the previous one."""
    print(json.dumps(row), file=sys.stderr, flush=True)
    if rows is not None:
        if row["part"] == "progress":
            rows.progress = row
        else:
            rows.append(row)
            rows.progress = None
    return row
