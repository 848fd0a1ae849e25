"""Values read from files and arguments, as the error messages about them need them."""

from __future__ import annotations

import math


def finite(v) -> bool:
    """Whether a JSON/TOML number is finite (an integer too large for a float is not)."""
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def shown(v, limit: int = 60) -> str:
    """``repr(v)`` cut to ``limit`` characters, for one-line messages about any input."""
    text = repr(v)
    return text if len(text) <= limit else text[: limit - 3] + "..."
