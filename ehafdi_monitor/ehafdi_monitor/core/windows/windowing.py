"""Step detection and step windows, offline and streaming: one implementation for nodes and tools.

A window opens at a step of the commanded position (the first sample holding the new command is
the step instant, t = 0) and closes window_s later. It also carries the pre_step_s of samples
before the step instant (the actuator at rest, for noise estimates and model fits), fewer if the
stream started, had a gap or the command changed within that time. Lost samples and spikes are
repaired where that is sound (core.repair). A window is invalid, with a reason, if the command
changes again while it is open (it is then emitted at once, cut short), if its samples cannot be
repaired, if the jack reaches an end stop, if the sample stream has a gap, or if the command sample
just before the step was lost (the step instant is then not known).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ehafdi_monitor.core.windows.features import N_FEATURES, FeatureConfig, InvalidWindowError, extract_features
from ehafdi_monitor.core.windows.repair import NO_REPAIR, RepairConfig, RepairReport, repair_signals
from ehafdi_physics.parameters import EhaParameters

WINDOW_S = 0.2                 # response window after a step (docs/model.md §4, T_sim)
SAMPLE_PERIOD_S = 1e-4         # 10 kHz sensor rate
PRE_STEP_S = 0.02              # rest before the step instant that a window carries
MIN_STEP_M = 1e-3              # smaller command changes are not step tests (the test step is 10 mm)
CHANGE_TOLERANCE_M = 1e-9      # any command change larger than this disturbs an open window
REST_S = PRE_STEP_S + 2e-3     # rest offline records keep before a step: the full pre-step buffer,
                               # plus earlier samples that show the windower the command change
                               # (one would do; 2 ms covers any rate from 500 Hz)
MAX_MESSAGE_SAMPLES = 2 ** 16  # of one signal in one StepFeatures message: the bound of its arrays
END_STOP_MARGIN_M = 1e-3       # a window is invalid once the jack comes this close to its end stop
MAX_WINDOW_SAMPLES = 2 ** 20   # pre-step and window samples of one signal the windower may hold
PERIOD_RTOL = 1e-9             # sample periods this close are the same rate
NAN_FEATURES = np.full(N_FEATURES, np.nan)
NAN_FEATURES.setflags(write=False)


def window_samples(window_s: float, pre_step_s: float, sample_period_s: float) -> tuple[int, int]:
    """Samples of a window (from the step instant, both ends included) and of its pre-step rest."""
    return int(round(window_s / sample_period_s)) + 1, int(round(pre_step_s / sample_period_s))


def _empty() -> np.ndarray:
    return np.zeros(0)


class Step(NamedTuple):
    index: int       # first sample holding the new command
    time_s: float
    from_m: float
    to_m: float


@dataclass(frozen=True, eq=False)
class Window:
    """The samples of one step response, t_s measured from the step instant."""

    index: int                 # counts windows opened by one windower
    start_time_s: float        # the step instant
    step_from_m: float         # commanded position before the step
    step_m: float              # signed commanded change
    t_s: np.ndarray
    jack_m: np.ndarray
    spool_m: np.ndarray
    valid: bool
    reason: str = ""           # why the window is invalid; empty when valid
    sample_period_s: float = SAMPLE_PERIOD_S
    pre_step_jack_m: np.ndarray = field(default_factory=_empty)    # the rest before the step instant,
    pre_step_spool_m: np.ndarray = field(default_factory=_empty)   # oldest first
    repair: RepairReport = NO_REPAIR   # lost samples and spikes replaced (indices: pre-step first)

    @property
    def pre_step_samples(self) -> int:
        return int(self.pre_step_jack_m.size)

    @property
    def end_time_s(self) -> float:
        return self.start_time_s + (float(self.t_s[-1]) if self.t_s.size else 0.0)

    @property
    def direction(self) -> int:
        return 1 if self.step_m > 0 else -1


def _command_changes(command_m: np.ndarray, previous_m: float | None):
    """Positions, previous values and changes of the finite command samples that differ from the
    finite sample before them (non-finite samples carry no command)."""
    positions = np.flatnonzero(np.isfinite(command_m))
    values = command_m[positions]
    before = np.concatenate(([np.nan if previous_m is None else previous_m], values[:-1]))
    delta = values - before
    changed = np.abs(delta) > CHANGE_TOLERANCE_M   # False where before is NaN
    return positions[changed], before[changed], delta[changed], (values[-1] if values.size else previous_m)


def detect_steps(t_s, command_m, *, min_step_m: float = MIN_STEP_M, initial_m: float | None = None) -> list[Step]:
    """Steps of at least min_step_m in a sampled command. initial_m is the command before the
    first sample, if known (a record that starts at the step instant)."""
    t_s = np.asarray(t_s, dtype=float)
    command_m = np.asarray(command_m, dtype=float)
    positions, before, delta, _ = _command_changes(command_m, initial_m)
    big = np.abs(delta) >= min_step_m
    return [Step(int(p), float(t_s[p]), float(b), float(b + d))
            for p, b, d in zip(positions[big], before[big], delta[big])]


class StepWindower:
    """Streaming step windows from aligned blocks of command, jack and spool samples.

    Memory is bounded: only the open window (window_s * rate + 1 samples) and the last pre_step_s
    of samples are buffered, per signal, preallocated for the sample rate.
    """

    def __init__(self, window_s: float = WINDOW_S, sample_period_s: float = SAMPLE_PERIOD_S,
                 min_step_m: float = MIN_STEP_M, max_position_m: float | None = None,
                 initial_command_m: float | None = None, invalidate_after_cut: bool = True,
                 gap_tolerance: float = 0.5, pre_step_s: float = PRE_STEP_S,
                 repair: RepairConfig | None = RepairConfig(), max_window_samples: int = MAX_WINDOW_SAMPLES):
        """invalidate_after_cut: a window opened while the previous one was still open starts from
        a moving actuator, so its features do not describe a step from rest; mark it invalid.
        gap_tolerance: a block starting more than this fraction of a period off is a gap.
        repair: how lost samples and spikes are repaired; None: any non-finite sample invalidates.
        max_window_samples: a sample period whose window and pre-step need more samples than this
        is refused (ValueError), before anything changes."""
        if not (window_s > 0 and sample_period_s > 0 and min_step_m > 0):
            raise ValueError("window_s, sample_period_s and min_step_m must be positive")
        if not (math.isfinite(pre_step_s) and pre_step_s >= 0):
            raise ValueError("pre_step_s must be finite and >= 0")
        self.window_s = float(window_s)
        self.pre_step_s = float(pre_step_s)
        self.min_step_m = float(min_step_m)
        self.max_position_m = max_position_m
        self.invalidate_after_cut = invalidate_after_cut
        self.gap_tolerance = float(gap_tolerance)
        self.repair = repair
        self.max_window_samples = int(max_window_samples)
        self._last_command = initial_command_m
        self._last_command_known = True       # the last command sample pushed was finite
        self._anchor_t: float | None = None   # time of the first sample since start or the last gap;
        self._samples_since_anchor = 0        # step times count from it, so block sizes do not matter
        self._windows_opened = 0
        self._open = False
        self._reason = ""
        self._set_period(float(sample_period_s))

    def check_period(self, sample_period_s: float) -> None:
        """ValueError if the windower cannot take this sample period (its buffers would be too large)."""
        if not (math.isfinite(sample_period_s) and sample_period_s > 0):
            raise ValueError(f"sample period must be positive and finite, got {sample_period_s!r}")
        needed = (self.window_s + self.pre_step_s) / sample_period_s      # a float: 5e-324 s is inf, no overflow
        if not needed < self.max_window_samples:
            raise ValueError(f"sample period {sample_period_s:g} s needs {needed:.3g} samples per window "
                             f"(at most {self.max_window_samples})")

    def _set_period(self, sample_period_s: float) -> None:
        self.check_period(sample_period_s)
        self.sample_period_s = sample_period_s
        self._capacity, self._pre_n = window_samples(self.window_s, self.pre_step_s, sample_period_s)
        self._jack = np.empty(self._capacity)
        self._spool = np.empty(self._capacity)
        self._count = 0
        self._rest_jack = np.empty(self._pre_n)     # ring buffers of the latest samples
        self._rest_spool = np.empty(self._pre_n)
        self._rest_pos = 0                          # next write position
        self._rest_len = 0                          # samples since the last gap or command change

    @property
    def buffer_samples(self) -> int:
        """Samples held by the preallocated buffers (constant for a given rate)."""
        return self._jack.size + self._spool.size + self._rest_jack.size + self._rest_spool.size

    @property
    def pre_step_capacity(self) -> int:
        """Pre-step samples a window carries when the stream has been quiet long enough."""
        return self._pre_n

    @property
    def is_open(self) -> bool:
        return self._open

    def push(self, t0_s: float, command_m, jack_m, spool_m, sample_period_s: float | None = None) -> list[Window]:
        """Add a block of aligned samples (first sample at t0_s, uniform period); return the
        windows completed or cut short by it, in order."""
        command_m, jack_m, spool_m = _samples(command_m), _samples(jack_m), _samples(spool_m)
        n = command_m.size
        if jack_m.size != n or spool_m.size != n:
            raise ValueError(f"block lengths differ: command {n}, jack {jack_m.size}, spool {spool_m.size}")
        out: list[Window] = []
        if sample_period_s is not None and not _same_period(sample_period_s, self.sample_period_s):
            self.check_period(float(sample_period_s))     # refuse before anything changes
            out += self.mark_gap(f"sample period changed to {sample_period_s:g} s")
            self._set_period(float(sample_period_s))
        if n == 0:
            return out
        period = self.sample_period_s
        if self._anchor_t is not None:
            expected = self._anchor_t + self._samples_since_anchor * period
            if abs(t0_s - expected) > self.gap_tolerance * period:
                out += self.mark_gap(f"gap in sample times: expected {expected:.6f} s, got {t0_s:.6f} s")
        if self._anchor_t is None:
            self._anchor_t, self._samples_since_anchor = float(t0_s), 0
        first = self._samples_since_anchor

        last = self._last_command
        last_change = None      # the block's last command change, where changes were passed over
        if last is not None and command_m[0] == last and (command_m == last).all():
            changes = ()        # the usual block: the command holds
        else:
            positions, before, delta, self._last_command = _command_changes(command_m, last)
            changes, last_change = self._events(positions, before, delta)
        cursor = 0
        previous = None                # the last command change before the one at hand, in this block
        for p, b, d, q in changes:
            self._take(out, jack_m, spool_m, cursor, p)
            if q is not None:          # changes passed over since: the rest counts from the last of them
                self._rest_len = min(self._rest_len, p - q)
            cut = self._open
            time_s = self._anchor_t + (first + p) * period
            if cut:
                out.append(self._emit(self._reason or f"cut short by a command change at {time_s:.6f} s"))
            if abs(d) >= self.min_step_m:
                instant_known = math.isfinite(command_m[p - 1]) if p > 0 else self._last_command_known
                self._start(time_s, b, d)
                if cut and self.invalidate_after_cut:
                    self._reason = "step started before the previous response window closed"
                elif not instant_known:
                    self._reason = "command sample lost just before the step: the step instant is not known"
            self._rest_len = 0      # the actuator moves after any command change: no rest before it
            cursor = p
            previous = p
        self._take(out, jack_m, spool_m, cursor, n)
        if last_change is not None and last_change != previous:
            self._rest_len = min(self._rest_len, n - last_change)
        self._last_command_known = math.isfinite(command_m[-1])
        self._samples_since_anchor += n
        return out

    def _events(self, positions, before, delta) -> tuple[list, int | None]:
        """The command changes that do something, (position, before, change, the change before
        it or None), and the block's last change: every step, and the first change while a
        window may be open (the block's first, and the first after each step), which cuts it.
        The others, a flown command's every sample, only end the rest, which the last of them
        before each event (and the block's last) tells: one Python step per event, not per sample."""
        if positions.size == 0:
            return [], None
        big = np.abs(delta) >= self.min_step_m
        keep = big.copy()
        keep[0] = True
        keep[1:] |= big[:-1]
        index = np.flatnonzero(keep)
        prior = [int(positions[k - 1]) if k > 0 and not keep[k - 1] else None for k in index.tolist()]
        events = list(zip(positions[index].tolist(), before[index].tolist(), delta[index].tolist(), prior))
        return events, int(positions[-1])

    def mark_gap(self, reason: str = "gap in the sample stream") -> list[Window]:
        """The stream lost samples: emit the open window as invalid and forget the history."""
        out = [self._emit(self._reason or reason)] if self._open else []
        self._last_command = None   # a change across the gap has an unknown instant: no window
        self._anchor_t = None
        self._rest_len = 0
        return out

    def flush(self, reason: str = "stream ended before the window closed") -> list[Window]:
        """Emit the open window, if any, as invalid (end of a record or shutdown)."""
        return [self._emit(self._reason or reason)] if self._open else []

    def _start(self, time_s: float, from_m: float, step_m: float) -> None:
        self._open = True
        self._count = 0
        self._reason = ""
        pre_jack, pre_spool = self._rest()
        self._meta = (self._windows_opened, time_s, from_m, step_m, pre_jack, pre_spool)
        self._windows_opened += 1

    def _take(self, out, jack_m, spool_m, a: int, b: int) -> None:
        """Samples a..b-1 of the block: into the open window (closed when full), and the rest ring."""
        if b <= a:
            return
        if self._open:
            count = self._count
            k = min(b - a, self._capacity - count)
            self._jack[count:count + k] = jack_m[a:a + k]
            self._spool[count:count + k] = spool_m[a:a + k]
            self._count = count + k
            if self._count == self._capacity:
                out.append(self._emit(self._reason))
        self._remember(jack_m, spool_m, a, b)

    def _remember(self, jack_m, spool_m, a: int, b: int) -> None:
        """Keep the latest pre-step samples in the ring buffers."""
        size = self._pre_n
        if size == 0:
            return
        m = b - a
        if m >= size:
            self._rest_jack[:] = jack_m[b - size:b]
            self._rest_spool[:] = spool_m[b - size:b]
            self._rest_pos = 0
        else:
            pos = self._rest_pos
            k = min(m, size - pos)
            self._rest_jack[pos:pos + k] = jack_m[a:a + k]
            self._rest_spool[pos:pos + k] = spool_m[a:a + k]
            if k < m:
                self._rest_jack[:m - k] = jack_m[a + k:b]
                self._rest_spool[:m - k] = spool_m[a + k:b]
            self._rest_pos = (pos + m) % size
        self._rest_len = min(size, self._rest_len + m)

    def _rest(self) -> tuple[np.ndarray, np.ndarray]:
        """The samples since the last gap or command change, at most pre_step_s of them, oldest first."""
        if self._rest_len == 0:
            return _empty(), _empty()
        order = (self._rest_pos - self._rest_len + np.arange(self._rest_len)) % self._pre_n
        return self._rest_jack[order], self._rest_spool[order]

    def _emit(self, reason: str) -> Window:
        index, time_s, from_m, step_m, pre_jack, pre_spool = self._meta
        n = self._count
        self._open = False
        jack, spool = self._jack[:n].copy(), self._spool[:n].copy()
        repair = NO_REPAIR
        if not reason:
            if self.repair is not None:
                repaired = repair_signals(pre_jack, jack, pre_spool, spool, step_from_m=from_m, step_m=step_m,
                                          sample_period_s=self.sample_period_s, config=self.repair)
                reason = repaired.refused
                if reason:
                    repair = RepairReport(refused=reason)
                else:
                    pre_jack, jack, pre_spool, spool, repair = repaired[:5]
            elif not (np.isfinite(jack).all() and np.isfinite(spool).all()):
                reason = "non-finite sample in the window"
        if not reason and self.max_position_m is not None and n and np.max(np.abs(jack)) >= self.max_position_m:
            reason = f"jack reached its end stop (|position| >= {self.max_position_m:g} m)"
        return Window(index=index, start_time_s=time_s, step_from_m=from_m, step_m=step_m,
                      t_s=np.arange(n) * self.sample_period_s, jack_m=jack, spool_m=spool,
                      valid=not reason, reason=reason, sample_period_s=self.sample_period_s,
                      pre_step_jack_m=pre_jack, pre_step_spool_m=pre_spool, repair=repair)


def _samples(values) -> np.ndarray:
    """A block's samples as a 1-D float64 array (no copy when it already is one)."""
    if type(values) is np.ndarray and values.dtype == np.float64 and values.ndim == 1:
        return values
    return np.asarray(values, dtype=float).ravel()


def _same_period(a: float, b: float) -> bool:
    return abs(a - b) <= PERIOD_RTOL * max(abs(a), abs(b))


def windows_from_record(t_s, command_m, jack_m, spool_m, *, initial_command_m: float | None = None,
                        window_s: float = WINDOW_S, min_step_m: float = MIN_STEP_M,
                        max_position_m: float | None = None, pre_step_s: float = PRE_STEP_S,
                        repair: RepairConfig | None = RepairConfig()) -> list[Window]:
    """The windows of a recorded (or simulated) response, cut (and repaired) exactly as the
    streaming windower does. initial_command_m: the command before the first sample, for records
    that start at the step instant. A window still open at the end is not returned. A record
    simulated with rest_s=REST_S gives windows with the full pre-step rest, as the stream does."""
    t_s = np.asarray(t_s, dtype=float)
    if t_s.size < 2:
        raise ValueError("a record needs at least two samples")
    period = float((t_s[-1] - t_s[0]) / (t_s.size - 1))
    if not period > 0 or np.max(np.abs(np.diff(t_s) - period)) > 1e-3 * period:
        raise ValueError("record sample times are not uniform")
    windower = StepWindower(window_s=window_s, sample_period_s=period, min_step_m=min_step_m,
                            max_position_m=max_position_m, initial_command_m=initial_command_m,
                            pre_step_s=pre_step_s, repair=repair)
    return windower.push(float(t_s[0]), command_m, jack_m, spool_m)


def node_windower(window_s: float = WINDOW_S, pre_step_s: float = PRE_STEP_S, min_step_m: float = MIN_STEP_M,
                  end_stop_margin_m: float = END_STOP_MARGIN_M) -> StepWindower:
    """The windower of the feature node, with its parameters: the node and the offline tools that
    read recordings cut the same windows."""
    return StepWindower(window_s=window_s, min_step_m=min_step_m, pre_step_s=pre_step_s,
                        max_position_m=EhaParameters().jack_max_m - end_stop_margin_m)


def window_features(window: Window) -> tuple[np.ndarray, str]:
    """The raw features of a window as the feature node publishes them, and '' ; or NaN features
    and why the window is invalid (its own reason, a feature that cannot be defined, an estimator
    that failed, or more samples than a StepFeatures message carries)."""
    try:
        raw = features_of_window(window)
    except InvalidWindowError as error:
        return NAN_FEATURES, str(error) or "invalid window"
    except Exception as error:  # noqa: BLE001 - a window the estimators choke on is invalid, not fatal
        return NAN_FEATURES, f"feature extraction failed: {type(error).__name__}: {error}"
    samples = window.pre_step_samples + window.jack_m.size
    if samples > MAX_MESSAGE_SAMPLES:
        return NAN_FEATURES, f"{samples} samples per signal: more than the {MAX_MESSAGE_SAMPLES} a StepFeatures message carries"
    return raw, ""


def features_of_window(window: Window, config: FeatureConfig = FeatureConfig()) -> np.ndarray:
    """Raw features of a window (FEATURE_NAMES order); InvalidWindowError if the window is invalid
    or a feature cannot be defined."""
    if not window.valid:
        raise InvalidWindowError(window.reason)
    return extract_features(window.t_s, window.jack_m, window.spool_m, start_m=window.step_from_m,
                            step_m=window.step_m, config=config)
