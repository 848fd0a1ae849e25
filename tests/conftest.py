"""Shared fixtures: the Warp devices the kernel tests run on.

Kernel tests take the ``device`` fixture and so run on ``cpu`` always and on ``cuda:0`` when
Warp finds a CUDA device; those parameters carry the ``gpu`` marker, and any test marked
``gpu`` is skipped on a machine without CUDA.
"""

from __future__ import annotations

import pytest
import warp as wp

wp.config.quiet = True  # Warp's init banner and module-load lines would clutter test output
wp.init()

CUDA_AVAILABLE = wp.is_cuda_available()

_DEVICE_PARAMS = [pytest.param("cpu", id="cpu")]
if CUDA_AVAILABLE:
    _DEVICE_PARAMS.append(pytest.param("cuda:0", id="cuda", marks=pytest.mark.gpu))


@pytest.fixture(scope="session", params=_DEVICE_PARAMS)
def device(request: pytest.FixtureRequest) -> str:
    """A Warp device name; session-scoped so hypothesis tests may use it."""
    return request.param


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if CUDA_AVAILABLE:
        return
    skip_gpu = pytest.mark.skip(reason="needs a CUDA device (warp.is_cuda_available() is False)")
    for item in items:
        if "gpu" in item.keywords:
            item.add_marker(skip_gpu)


@pytest.fixture(autouse=True)
def _notifications_stay(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> None:
    """A TUI test reads the app's notifications after slow work (learning, a batch); on a
    loaded machine that can take longer than a toast's five seconds, and an expired toast
    would read as one never sent. In TUI tests they stay for an hour unless timed."""
    if request.node.get_closest_marker("tui") is None:
        return
    from textual.app import App

    monkeypatch.setattr(App, "NOTIFICATION_TIMEOUT", 3600.0)


@pytest.fixture(scope="session")
def session():
    """The shipped scenario and demos, learned once for every TUI test (pyperplan plans)."""
    from batchlfd.tui.session import load_session

    return load_session(planner="pyperplan")
