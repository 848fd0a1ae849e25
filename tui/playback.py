"""Where is a recording played at real speed, and which frame does "frame 630" or "7.0 s"
name? No widgets: the Demonstration screen asks these with the recording's ``t_s``
(frame_count,), seconds."""

from __future__ import annotations

import re

import numpy as np

_FRAME = re.compile(r"^(?:frame|f|#)?\s*(\d+)$")
_TIME = re.compile(r"^(?:t\s*=?\s*)?(\d+(?:\.\d*)?|\.\d+)\s*(s|sec|secs|seconds?)?$")


def frame_at(t_s: np.ndarray, time_s: float) -> int:
    """The last frame recorded at or before ``time_s`` (the first frame before it starts)."""
    return max(0, int(np.searchsorted(t_s, time_s, side="right")) - 1)


def parse_position(text: str, t_s: np.ndarray) -> int:
    """The frame a user names: ``630``, ``frame 630``, ``f630`` are frames; ``7.0 s``, ``7s``,
    ``t=7``, ``7.5`` (a decimal point) are times from the start of the recording. Raises
    ValueError, in words, for anything else or a place outside the recording."""
    s = text.strip().lower()
    last = len(t_s) - 1
    m = _FRAME.match(s)
    if m and "." not in s:
        frame = int(m.group(1))
        if frame > last:
            raise ValueError(f"frame {frame}: the recording has frames 0-{last}")
        return frame
    m = _TIME.match(s)
    if m and (m.group(2) or "." in s or s.startswith("t")):
        time_s = float(m.group(1))
        start, end = float(t_s[0]), float(t_s[-1])
        if time_s > end - start + 1e-9:
            raise ValueError(f"{time_s:g} s: the recording lasts {end - start:.2f} s")
        return frame_at(t_s, start + time_s)
    raise ValueError(f"{text.strip()!r}: say a frame (630, frame 630) or a time (7.0 s)")


class Playback:
    """Real-speed playback from ``frame``, started at wall-clock ``now_s``: the frame to show
    at a later wall-clock time follows the recording's timestamps, whatever the redraw rate."""

    def __init__(self, t_s: np.ndarray, frame: int, now_s: float) -> None:
        self.t_s = t_s
        self.start_t_s = float(t_s[frame])
        self.start_now_s = now_s

    def frame(self, now_s: float) -> int:
        return frame_at(self.t_s, self.start_t_s + (now_s - self.start_now_s))

    def done(self, now_s: float) -> bool:
        return self.frame(now_s) >= len(self.t_s) - 1
