"""The status decisions the nodes publish on /diagnostics: OK, WARN, ERROR or STALE, with key-values.

Pure: the nodes pass their counters, their last result and the time in; nothing here reads a
clock, so every decision is testable with made-up times.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Mapping

# The levels of diagnostic_msgs/DiagnosticStatus, as integers.
OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}
# An end of life is warned of only on evidence of growth: the damage's lower 95 % bound above this
# floor (the paper's presence threshold, below which NN1 calls a fault absent) and the rate's
# lower 95 % bound above zero. A trend fitted to noise about zero predicts a time, not a fault.
GROWTH_FLOOR_PCT = 1.0
Z95 = 1.96


@dataclass(frozen=True)
class StatusReport:
    level: int
    message: str
    values: dict = field(default_factory=dict)

    @property
    def level_name(self) -> str:
        return LEVEL_NAMES[self.level]


class RecentCounts:
    """Increments of event counters within the last memory_s seconds (input problems stay visible
    for a while after they stop)."""

    def __init__(self, memory_s: float, now_s: float, counts: Mapping[str, int]):
        self.memory_s = float(memory_s)
        self._history = deque([(now_s, dict(counts))])

    def update(self, now_s: float, counts: Mapping[str, int]) -> dict:
        """Record the counters now; return {name: increase} for those that grew within memory_s."""
        history = self._history
        history.append((now_s, dict(counts)))
        while len(history) > 1 and history[1][0] <= now_s - self.memory_s:
            history.popleft()
        base = history[0][1]
        return {k: v - base.get(k, 0) for k, v in counts.items() if v != base.get(k, 0)}


def sensor_input_status(*, now_s: float, started_s: float, last_block_s: float | None,
                        input_timeout_s: float, recent_problems: Mapping[str, int],
                        memory_s: float, values: Mapping, output_problem: str = "") -> StatusReport:
    """The feature node's input: STALE without samples, WARN after recent problems, else OK.
    output_problem: what is wrong with what the node publishes (e.g. normalised features that
    cannot be computed); it keeps the status at WARN at least, with the reason."""
    since = None if last_block_s is None else now_s - last_block_s
    if since is None:
        level, message = STALE, f"no sensor samples received yet ({now_s - started_s:.1f} s since start)"
    elif since > input_timeout_s:
        level, message = STALE, f"no sensor samples for {since:.1f} s (timeout {input_timeout_s:g} s)"
    elif recent_problems:
        level = WARN
        message = (f"input problems in the last {memory_s:g} s: "
                   + ", ".join(f"{k} +{v}" for k, v in recent_problems.items()))
    else:
        level, message = OK, "sensor input OK"
    if output_problem:
        if level == OK:
            level, message = WARN, output_problem
        else:
            message += f"; {output_problem}"
    return StatusReport(level, message, dict(values))


def fault_level_status(worst_level: int) -> int:
    """OK with every fault at level 0, WARN at levels 1-2, ERROR at level 3."""
    return OK if worst_level == 0 else ERROR if worst_level >= 3 else WARN


def health_status(*, now_s: float, started_s: float, last_diagnosis_s: float | None,
                  last_features_s: float | None, stale_timeout_s: float, windows_invalid: int,
                  windows_outside_envelope: int, faults: Mapping[str, tuple[int, float]] | None,
                  consistent: bool, values: Mapping, verdict: str = "diagnosed", reason: str = "") -> StatusReport:
    """The actuator's health from its last diagnosis, or STALE when there is none recent enough.

    faults: {label: (level, magnitude %)} of the last diagnosis. A verdict 'unknown' (the window
    does not fit the fault model) is WARN and names no fault level.
    """
    since = None if last_diagnosis_s is None else now_s - last_diagnosis_s
    if since is None or since > stale_timeout_s or faults is None:
        if since is None:
            message = f"no valid diagnosis yet ({now_s - started_s:.1f} s since start)"
        else:
            message = f"no valid diagnosis for {since:.1f} s (timeout {stale_timeout_s:g} s)"
        if last_features_s is None:
            message += "; no features received"
        elif windows_invalid or windows_outside_envelope:
            message += f"; {windows_invalid} invalid, {windows_outside_envelope} outside envelope"
        return StatusReport(STALE, message, dict(values))
    if verdict == "unknown":
        return StatusReport(WARN, f"outside the fault model: {reason}" if reason else "outside the fault model",
                            dict(values))
    level = fault_level_status(max(lvl for lvl, _ in faults.values()))
    named = [f"{label} level {lvl} ({pct:.1f} %)" for label, (lvl, pct) in faults.items() if lvl > 0]
    message = ", ".join(named) if named else "healthy"
    if verdict == "outside_envelope":
        level = max(level, WARN)
        message += f"; outside the modelled envelope: {reason}"
    if not consistent:
        message += " (the paper's cascade names other levels)"
    return StatusReport(level, message, dict(values))


def duration_text(hours: float) -> str:
    """A span of time as a maintainer reads it: '40 s', '12 min', '5.2 h', '3.1 days'."""
    seconds = max(float(hours), 0.0) * 3600.0
    for unit, size in (("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= 2 * size:
            return f"{seconds / size:.3g} {unit}"
    return f"{seconds:.3g} s"


def operating_text(hours: float) -> str:
    """A span of operating time as a maintainer reads it: '112 operating hours', '12 operating minutes'."""
    hours = max(float(hours), 0.0)
    if hours >= 2:
        return f"{hours:.3g} operating hours"
    if hours * 60.0 >= 2:
        return f"{hours * 60.0:.3g} operating minutes"
    return f"{hours * 3600.0:.3g} operating seconds"


def utc_text(t_h: float) -> str:
    """A time given in hours of the ROS clock (since the Unix epoch) as ISO 8601 UTC, to the minute."""
    try:
        return datetime.fromtimestamp(float(t_h) * 3600.0, tz=timezone.utc).strftime("%Y-%m-%dT%H:%MZ")
    except (OverflowError, OSError, ValueError):
        return "a date out of range"


def shows_growth(fault) -> bool:
    """Whether a fault's trend (a core.prognosis FaultPrognosis) is evidence of a growing fault:
    its damage significantly above GROWTH_FLOOR_PCT and its rate significantly above zero."""
    damage_low = fault.damage_pct - Z95 * fault.damage_sigma_pct
    rate_low = fault.rate_pct_per_h - Z95 * fault.rate_sigma_pct_per_h
    return bool(damage_low > GROWTH_FLOOR_PCT and rate_low > 0.0)


def prognosis_status(*, prognosis, now_h: float, warn_horizon_h: float, history: str, store_error: str,
                     values: Mapping, calendar=None) -> StatusReport:
    """WARN when some fault may reach its end of life within warn_horizon_h operating hours (the
    5 % bound of the predicted time) and its trend shows growth (shows_growth), ERROR when the
    history store fails (the prognosis then runs from memory).

    prognosis: a core.prognosis.Prognosis, or None before the first diagnosis; its times and now_h
    are operating hours. calendar: operating hours to hours of the clock (a core.prognosis
    OperatingClock's clock_at); None: the same.
    """
    calendar = calendar or float
    if store_error:
        return StatusReport(ERROR, f"history store unusable, prognosis from memory: {store_error}", dict(values))
    if prognosis is None:
        return StatusReport(OK, f"no diagnosis yet; history {history}", dict(values))
    soon = []
    for name, fault in prognosis.faults.items():
        eol = fault.end_of_life
        label = name.replace("_", " ")
        if eol.reached:
            soon.append(f"{label} has reached its end of life ({eol.threshold_pct:g} %)")
        elif eol.predicted and eol.low_h - now_h <= warn_horizon_h and shows_growth(fault):
            soon.append(f"{label} may reach {eol.threshold_pct:g} % within {operating_text(eol.low_h - now_h)}, "
                        f"by {utc_text(calendar(eol.low_h))} (median {operating_text(eol.time_h - now_h)})")
    if soon:
        return StatusReport(WARN, "; ".join(soon), dict(values))
    return StatusReport(OK, f"no end of life within {warn_horizon_h:g} h", dict(values))
