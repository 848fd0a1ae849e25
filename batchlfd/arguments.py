"""Command-line argument types: numbers that must be finite and in range, whole numbers of any
length refused briefly. Each raises ``argparse.ArgumentTypeError`` (one line, exit code 2)."""

from __future__ import annotations

import argparse
import math


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {_brief(text)}") from None


def _brief(text: str) -> str:
    return repr(text if len(text) <= 40 else text[:37] + "...")


def positive_float(text: str) -> float:
    v = _number(text)
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"must be positive and finite, got {text}")
    return v


def nonneg_float(text: str) -> float:
    v = _number(text)
    if not (v >= 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"must be non-negative and finite, got {text}")
    return v


def whole(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {_brief(text)}") from None


def positive_int(text: str) -> int:
    v = whole(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {v}")
    return v


def nonneg_int(text: str) -> int:
    v = whole(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be zero or more, got {v}")
    return v
