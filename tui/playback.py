"""Where is a recording played at real speed, and which frame does "frame 630" or "7.0 s"
name? No widgets: the Demonstration and Replay screens ask these with the recording's ``t_s``
(frame_count,), seconds, and play it with :class:`PlaybackTimer`'s play/pause/tick."""

from __future__ import annotations

import re
import time
from collections.abc import Callable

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


class PlaybackTimer:
    """Play/pause at real speed for a pane or screen with a ``frame``: ``action_play`` starts
    a timer that redraws at most REDRAW_HZ a second, ``tick`` shows the frame of now and
    pauses at the last. The host gives ``playback_t_s()`` (the shown recording's ``t_s``, None:
    nothing to play), ``show_frame(frame)`` and ``show_playing()`` (redraws the ▶ mark)."""

    REDRAW_HZ = 30.0  # playback redraws at most this often; frames follow the timestamps

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.clock: Callable[[], float] = time.monotonic  # wall-clock seconds (tests set it)
        self.playback: Playback | None = None
        self._timer = None

    @property
    def playing(self) -> bool:
        return self.playback is not None

    def action_play(self) -> None:
        if self.playing:
            self.pause()
            return
        t_s = self.playback_t_s()
        if t_s is None:
            return
        if self.frame >= len(t_s) - 1:
            self.show_frame(0)  # from the end, play starts again
        self.playback = Playback(t_s, self.frame, self.clock())
        self._timer = self.set_interval(1.0 / self.REDRAW_HZ, self.tick)
        self.show_playing()

    def restart_playback(self) -> None:
        """After a seek: playback, if on, goes on from the frame shown."""
        if self.playback is not None:
            self.playback = Playback(self.playback.t_s, self.frame, self.clock())

    def pause(self, redraw: bool = True) -> None:
        if self._timer is not None:
            self._timer.stop()
            self._timer = None
        if self.playback is not None:
            self.playback = None
            if redraw:
                self.show_playing()

    def tick(self) -> None:
        """Show the frame of now; pause at the end of the recording."""
        if self.playback is None:
            return
        now = self.clock()
        frame = self.playback.frame(now)
        if frame != self.frame:
            self.show_frame(frame)
        if self.playback.done(now):
            self.pause()
