"""Plain-language text for literals and states, shared by the CLI and the TUI."""

from __future__ import annotations

from batchlfd.symbols import plain_text


def literal_text(lit: tuple[str, tuple[str, ...], bool]) -> str:
    pred, args, value = lit
    atom = f"{pred}({', '.join(args)})"
    return atom if value else f"not {atom}"


def literal_words(lit: tuple[str, tuple[str, ...], bool]) -> str:
    pred, args, value = lit
    return plain_text((pred, tuple(a.lstrip("?") for a in args)), value)
