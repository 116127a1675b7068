"""The unit's operating time: the clock its damage trends run on, and the calendar it maps to.

An actuator ages while its hydraulics are pressurised and it moves, not while it is parked. The
monitor sees that as its step-test windows coming: each window adds the time since the one
before, up to max_gap_s. A longer gap is a unit parked (or switched off), and ages it only
max_gap_s. The operating time is anchored at the first window's clock time, so a unit in
continuous service has operating time equal to its clock time, and only parked gaps shrink it.

The calendar date of an operating time ahead comes from the recent utilisation: operating hours
over clock hours across the last utilisation_span_h of clock time.

Pure: no rclpy.
"""

from __future__ import annotations

import math
from collections import deque

DEFAULT_MAX_GAP_S = 14400.0        # a gap between windows longer than this (4 h) is a unit parked
DEFAULT_UTILISATION_SPAN_H = 168.0  # the recent past the utilisation is taken over (a week)
_MARKS = 100                        # (clock, operating) marks kept over the span
_MIN_UTILISATION = 1e-3             # a unit that barely runs still gets a (far) date


class OperatingClock:
    """Operating hours from window times (seconds of the ROS clock), in order."""

    def __init__(self, max_gap_s: float = DEFAULT_MAX_GAP_S,
                 utilisation_span_h: float = DEFAULT_UTILISATION_SPAN_H):
        if not max_gap_s > 0 or not utilisation_span_h > 0:
            raise ValueError("OperatingClock: max_gap_s and utilisation_span_h must be > 0")
        self.max_gap_s = float(max_gap_s)
        self.utilisation_span_h = float(utilisation_span_h)
        self.reset()

    def reset(self) -> None:
        self.operating_h = math.nan         # operating time at the last window (anchored, see module)
        self.clock_h = math.nan             # clock time of the last window
        self.total_h = 0.0                  # operating hours counted since the first window
        self._marks: deque = deque()

    def restore(self, operating_h: float, window_time_s: float) -> None:
        """Go on from a stored window: its operating time and its clock time [s]."""
        self.reset()
        if math.isfinite(operating_h) and math.isfinite(window_time_s):
            self.operating_h, self.clock_h = float(operating_h), float(window_time_s) / 3600.0
            self._marks.append((self.clock_h, self.operating_h))

    def advance(self, window_time_s: float) -> float:
        """The operating time at a window starting at window_time_s [h]. A clock that went back
        (a restarted simulation) anchors the operating time again at the new clock time."""
        clock_h = float(window_time_s) / 3600.0
        if not math.isfinite(clock_h):
            return self.operating_h
        gap_h = clock_h - self.clock_h
        if math.isnan(self.clock_h) or gap_h < 0:
            self.operating_h, self._marks = clock_h, deque()
        else:
            step = min(gap_h, self.max_gap_s / 3600.0)
            self.operating_h += step
            self.total_h += step
        self.clock_h = clock_h
        spacing = self.utilisation_span_h / _MARKS
        if not self._marks or clock_h - self._marks[-1][0] >= spacing:
            self._marks.append((clock_h, self.operating_h))
        while len(self._marks) > 2 and clock_h - self._marks[1][0] >= self.utilisation_span_h:
            self._marks.popleft()        # the oldest kept is the last one at or before the span's start
        return self.operating_h

    def utilisation(self) -> float:
        """Operating hours per clock hour over the recent span; 1 until the clock has moved."""
        if not self._marks:
            return 1.0
        clock0, operating0 = self._marks[0]
        span = self.clock_h - clock0
        if not span > 0:
            return 1.0
        return min(max((self.operating_h - operating0) / span, _MIN_UTILISATION), 1.0)

    def clock_at(self, operating_h: float) -> float:
        """The clock time [h] at which the unit reaches operating_h, at the recent utilisation
        (NaN for NaN)."""
        if operating_h is None or not math.isfinite(operating_h) or math.isnan(self.clock_h):
            return math.nan
        return self.clock_h + (operating_h - self.operating_h) / self.utilisation()


__all__ = ["DEFAULT_MAX_GAP_S", "DEFAULT_UTILISATION_SPAN_H", "OperatingClock"]
