"""One line of a recording at a time: a live stream (:mod:`batchlfd.demo.listen`) or a bag's
header topic (:mod:`batchlfd.demo.bag_import`).

Each line is checked by the functions the file loader itself uses
(:func:`batchlfd.demo.recording.parse_header`, :func:`~batchlfd.demo.recording.parse_frame`), so a
line gets exactly the error :func:`~batchlfd.demo.recording.load_demonstration` would give it in
a file, ``LABEL:LINE: FIELD: problem``, with the stream's label and line number.
:func:`demonstration_of` gathers the checked frames into a
:class:`~batchlfd.demo.recording.Demonstration` as the file loader makes it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from batchlfd.demo.recording import (
    Demonstration,
    Header,
    demonstration,
    header_json,
    parse_frame,
    parse_header,
)
from batchlfd.errors import RecordingError

__all__ = ["FrameRow", "Header", "LineChecker", "demonstration_of", "header_of", "read_header"]


@dataclass(frozen=True)
class FrameRow:
    """One checked frame in the side frame: ``hand_pos_m`` (3,), ``cube_pos_m``
    (cube_count, 3), ``cube_quat_xyzw`` (cube_count, 4)."""

    t_s: float
    hand_pos_m: np.ndarray
    closed: bool
    held: int
    cube_pos_m: np.ndarray
    cube_quat_xyzw: np.ndarray


class LineChecker:
    """Checks a recording line by line; ``label`` stands for the file in error messages.

    :meth:`header` takes the header line, :meth:`frame` each frame line after it; both raise
    RecordingError and keep nothing of a bad line. ``template`` is the recording so far with
    its last frame only (None before the first frame): its header fields are the header's.
    """

    def __init__(self, label: str) -> None:
        self.label = label
        self.header_text: str | None = None
        self.parsed: Header | None = None
        self.template: Demonstration | None = None
        self._last_t = -math.inf
        self._index: dict[str, int] = {}

    def close(self) -> None:
        """Nothing to release (kept so that a checker can be used as a context manager)."""

    def __enter__(self) -> LineChecker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def header(self, lineno: int, text: str) -> None:
        self.parsed = parse_header(self.label, lineno, text)
        self._index = self.parsed.index
        self.header_text = text

    def frame(self, lineno: int, text: str) -> FrameRow:
        """Check a frame line after the header and the last good frame."""
        if self.parsed is None:
            raise RecordingError(f"{self.label}:{lineno}: a frame before the header")
        raw = parse_frame(self.parsed, self.label, lineno, text, self._last_t, self._index)
        self._last_t = raw.t_s
        demo = demonstration(self.parsed, [raw], self.label)
        self.template = demo
        return FrameRow(
            t_s=raw.t_s,
            hand_pos_m=demo.hand_pos_m[-1],
            closed=raw.closed,
            held=raw.held,
            cube_pos_m=demo.cube_pos_m[-1],
            cube_quat_xyzw=demo.cube_quat_xyzw[-1],
        )


def read_header(label: str, lineno: int, text: str) -> Header:
    """Check a header line and read its fields."""
    return parse_header(label, lineno, text)


def demonstration_of(template: Demonstration, rows: Sequence[FrameRow], path: str) -> Demonstration:
    """The recording of ``rows`` (side frame), with the header fields of ``template``."""
    return replace(
        template,
        path=path,
        t_s=np.array([r.t_s for r in rows]),
        hand_pos_m=np.array([r.hand_pos_m for r in rows]),
        hand_closed=np.array([r.closed for r in rows], bool),
        held=np.array([r.held for r in rows], np.int32),
        cube_pos_m=np.array([r.cube_pos_m for r in rows]),
        cube_quat_xyzw=np.array([r.cube_quat_xyzw for r in rows]),
    )


def header_of(demo: Demonstration) -> dict[str, Any]:
    """The header line :func:`batchlfd.demo.recording.save_demonstration` writes for ``demo``."""
    return header_json(demo)
