"""Operational windows, offline and streaming: stretches of ordinary operation, of any command, cut
at a fixed length and overlap for the in-flight diagnosis.

A step test is not ordinary operation: a window holding a command step of MIN_STEP_M or more is
not cut (the step windower has it; skipped_steps counts them). A window is invalid, with a reason, where a sample is lost or the jack
comes near an end stop; a gap in the sample stream or a change of rate starts the cutting afresh.
Memory is bounded: one window of samples per signal, preallocated for the rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ehafdi_monitor.core.windows.windowing import (
    END_STOP_MARGIN_M,
    MAX_MESSAGE_SAMPLES,
    MIN_STEP_M,
    SAMPLE_PERIOD_S,
)
from ehafdi_physics.parameters import EhaParameters

OPERATIONAL_WINDOW_S = 1.0     # long enough for the active preset to tell both faults (docs/diagnosis.md §10)
OPERATIONAL_OVERLAP = 0.0      # share of a window the next one repeats: 0 gives one window per length


@dataclass(frozen=True, eq=False)
class OperationalWindow:
    """The samples of one stretch of operation, the command as the loop was given it."""

    index: int
    start_time_s: float
    sample_period_s: float
    command_m: np.ndarray
    jack_m: np.ndarray
    spool_m: np.ndarray
    valid: bool
    reason: str = ""

    @property
    def end_time_s(self) -> float:
        return self.start_time_s + (self.command_m.size - 1) * self.sample_period_s


def check_operational(window_s: float, overlap: float, sample_period_s: float = SAMPLE_PERIOD_S) -> str:
    """Why these settings cut no operational windows; '' when they do."""
    if not (math.isfinite(window_s) and window_s > 0.0):
        return f"the operational window must be a positive length, got {window_s!r} s"
    if not (math.isfinite(overlap) and 0.0 <= overlap <= 0.9):
        return f"the operational overlap must be within 0-0.9 of a window, got {overlap!r}"
    samples = window_s / sample_period_s + 1
    if samples > MAX_MESSAGE_SAMPLES:
        return (f"an operational window of {window_s:g} s holds {samples:.0f} samples at {1 / sample_period_s:g} Hz:"
                f" more than the {MAX_MESSAGE_SAMPLES} a message carries")
    if samples < 100:
        return f"an operational window of {window_s:g} s holds {samples:.0f} samples: fewer than 100"
    return ""


class OperationalWindower:
    """Streaming operational windows from aligned blocks of command, jack and spool samples."""

    def __init__(self, window_s: float = OPERATIONAL_WINDOW_S, overlap: float = OPERATIONAL_OVERLAP,
                 sample_period_s: float = SAMPLE_PERIOD_S, min_step_m: float = MIN_STEP_M,
                 max_position_m: float | None = None, gap_tolerance: float = 0.5):
        problem = check_operational(window_s, overlap, sample_period_s)
        if problem:
            raise ValueError(problem)
        self.window_s, self.overlap = float(window_s), float(overlap)
        self.min_step_m = float(min_step_m)
        self.max_position_m = max_position_m
        self.gap_tolerance = float(gap_tolerance)
        self._windows = 0
        self.skipped_steps = 0         # windows not cut: they held a step test
        self._set_period(float(sample_period_s))

    def _set_period(self, sample_period_s: float) -> None:
        problem = check_operational(self.window_s, self.overlap, sample_period_s)
        if problem:
            raise ValueError(problem)
        self.sample_period_s = sample_period_s
        self._capacity = int(round(self.window_s / sample_period_s)) + 1
        # windows start every (1 - overlap) window: back to back, two share their boundary sample
        self._hop = max(1, int(round(self.window_s * (1.0 - self.overlap) / sample_period_s)))
        self._buffer = np.empty((3, self._capacity))
        self._restart()

    def _restart(self) -> None:
        self._count = 0                # samples held
        self._t_first: float | None = None   # time of the first sample held
        self._expected: float | None = None  # time of the next sample

    @property
    def buffer_samples(self) -> int:
        return self._buffer.size

    def mark_gap(self, reason: str = "") -> list:
        """The stream lost samples: what is held is no window of ordinary operation (none is
        emitted; the list is empty, as the step windower's can be)."""
        self._restart()
        return []

    def push(self, t0_s: float, command_m, jack_m, spool_m, sample_period_s: float | None = None) -> list:
        """Add a block of aligned samples; return the windows it completes, in order."""
        block = np.vstack([np.asarray(v, dtype=float).ravel() for v in (command_m, jack_m, spool_m)]) \
            if len({np.size(command_m), np.size(jack_m), np.size(spool_m)}) == 1 else None
        if block is None:
            raise ValueError(f"block lengths differ: command {np.size(command_m)}, jack {np.size(jack_m)}, "
                             f"spool {np.size(spool_m)}")
        if sample_period_s is not None and abs(sample_period_s - self.sample_period_s) > 1e-9 * self.sample_period_s:
            self._set_period(float(sample_period_s))
        period = self.sample_period_s
        if self._expected is not None and abs(t0_s - self._expected) > self.gap_tolerance * period:
            self._restart()
        out = []
        n, cursor = block.shape[1], 0
        while cursor < n:
            if self._count == 0:
                self._t_first = float(t0_s) + cursor * period
            k = min(n - cursor, self._capacity - self._count)
            self._buffer[:, self._count:self._count + k] = block[:, cursor:cursor + k]
            self._count += k
            cursor += k
            if self._count == self._capacity:
                window = self._emit()
                if window is not None:
                    out.append(window)
                keep = self._capacity - self._hop
                self._buffer[:, :keep] = self._buffer[:, self._hop:].copy()
                self._count = keep
                self._t_first += self._hop * period
        self._expected = float(t0_s) + n * period
        return out

    def _emit(self) -> OperationalWindow | None:
        command = self._buffer[0]
        jumps = np.abs(np.diff(command))
        if jumps.size and float(np.nanmax(jumps, initial=0.0)) >= self.min_step_m:
            self.skipped_steps += 1
            return None
        command, jack, spool = (row.copy() for row in self._buffer)
        reason = operational_problem(command, jack, spool, self.min_step_m, self.max_position_m)
        window = OperationalWindow(self._windows, float(self._t_first), self.sample_period_s, command, jack, spool,
                                   not reason, reason)
        self._windows += 1
        return window


def operational_problem(command, jack, spool, min_step_m: float = MIN_STEP_M,
                        max_position_m: float | None = None) -> str:
    """Why samples are no window of ordinary operation to diagnose; '' when they are."""
    for name, x in (("command", command), ("jack", jack), ("spool", spool)):
        lost = int(np.count_nonzero(~np.isfinite(x)))
        if lost:
            return f"{lost} {name} samples lost in the window"
    jumps = np.abs(np.diff(command))
    if jumps.size and float(jumps.max()) >= min_step_m:
        return "a step test: it is diagnosed as a step window"
    if max_position_m is not None and float(np.max(np.abs(jack))) >= max_position_m:
        return f"jack reached its end stop (|position| >= {max_position_m:g} m)"
    return ""


def node_operational_windower(window_s: float = OPERATIONAL_WINDOW_S, overlap: float = OPERATIONAL_OVERLAP,
                              min_step_m: float = MIN_STEP_M, end_stop_margin_m: float = END_STOP_MARGIN_M,
                              sample_period_s: float = SAMPLE_PERIOD_S) -> OperationalWindower:
    """The feature node's operational windower: the node and the offline tools cut the same windows."""
    return OperationalWindower(window_s=window_s, overlap=overlap, min_step_m=min_step_m,
                               sample_period_s=sample_period_s,
                               max_position_m=EhaParameters().jack_max_m - end_stop_margin_m)


def operational_windows(t_s, command_m, jack_m, spool_m, *, window_s: float = OPERATIONAL_WINDOW_S,
                        overlap: float = OPERATIONAL_OVERLAP, min_step_m: float = MIN_STEP_M) -> list:
    """The operational windows of a record, cut as the feature node cuts them."""
    t_s = np.asarray(t_s, dtype=float)
    if t_s.size < 2:
        raise ValueError("a record needs at least two samples")
    period = float((t_s[-1] - t_s[0]) / (t_s.size - 1))
    windower = node_operational_windower(window_s, overlap, min_step_m, sample_period_s=period)
    return windower.push(float(t_s[0]), command_m, jack_m, spool_m)
