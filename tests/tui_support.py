"""What the TUI tests share: running an async Pilot test, and reading a Static's text."""

from __future__ import annotations

import asyncio
import functools

from textual.widgets import Static


def sync(test):
    """Run an async Pilot test with asyncio (the project has no pytest async plugin)."""

    @functools.wraps(test)
    def run(*args, **kwargs):
        return asyncio.run(test(*args, **kwargs))

    return run


def static_text(node, selector: str) -> str:
    """The rendered text of the Static `selector` under `node` (an app or a screen)."""
    return str(node.query_one(selector, Static).render())
