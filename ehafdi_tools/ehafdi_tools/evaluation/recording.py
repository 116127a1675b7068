"""A recording through the feature and monitor nodes' work: one result row per window, step
windows and windows of ordinary operation (ehafdi-eval --recording).

The recording's samples go through the feature node's windower (windows.alignment.feed_windower,
windows.windowing.window_features) and each window through the monitor's ActuatorMonitor, whose
Diagnoser and unit state (core.health.units) are those of the monitor node: the rows are what the
node set would have published. The unit is diagnosed against its tolerance prior, or against a
baseline: one commissioned on the healthy windows of another recording first (commission_from,
as ~/commission does on the node), or the one an evidence file of the monitor carries.

Operational windows are cut as the feature node cuts them with operational_window_s set (a window
holding a step test is left to the step windows); a fault a window tells too little of has an
empty level and magnitude, and every operational row its faults' bound sigma. An operational
window that tells too little of either fault is a row of verdict 'withheld'.

A window whose rest before the step lies partly before the recording began was not seen so by
the monitor (it had the samples before): it is reported invalid, not diagnosed from a shorter rest.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Iterator, NamedTuple

from tqdm import tqdm

from ehafdi_monitor.core.diagnosis.commissioning import COMMISSION_WINDOWS, OPERATIONAL_PASSES
from ehafdi_monitor.core.diagnosis.diagnoser import Diagnoser
from ehafdi_monitor.core.diagnosis.unit import UnitModel
from ehafdi_monitor.core.health.monitoring import ActuatorMonitor, WindowInput
from ehafdi_monitor.core.health.units import UnitState
from ehafdi_monitor.core.prognosis.tracker import HealthTracker
from ehafdi_monitor.core.windows.alignment import feed_windower
from ehafdi_monitor.core.windows.operational import OPERATIONAL_OVERLAP, OPERATIONAL_WINDOW_S, node_operational_windower
from ehafdi_monitor.core.windows.windowing import node_windower, window_features
from ehafdi_tools.evaluation.cases import (
    CASE_COLUMNS,
    FEATURE_COLUMNS,
    FEATURE_SCALE,
    RESULT_COLUMNS,
    _diagnosis_columns,
    _invalid,
)
from ehafdi_tools.recordings import PressureReading, Recording, RecordingError, evidence_baseline, open_recording

BOUND_COLUMNS = ("clogging_bound_sigma_pct", "gain_loss_bound_sigma_pct")
RECORDING_COLUMNS = ("t_s",) + RESULT_COLUMNS[len(CASE_COLUMNS):] + ("window_kind",) + BOUND_COLUMNS
CUT_BY_START = "the recording begins within the rest before this step: the monitor saw more of it"
ENDED = "the recording ends before this window closed"


class DiagnosedWindow(NamedTuple):
    window: object                 # windowing.Window, or operational.OperationalWindow
    row: dict                      # in RECORDING_COLUMNS
    assessment: object             # core.health.monitoring.Assessment; None when the window was refused
    start_ns: int                  # the step instant on the recording's clock


class RecordingMonitor:
    """An ActuatorMonitor for one unit over recordings: in memory, no prognosis, every window
    current at its own end, a pressure reading holding until the next."""

    def __init__(self, diagnoser: Diagnoser, serial: str = "recording", pressure_pa: float | None = None,
                 operational_window_s: float = OPERATIONAL_WINDOW_S, operational_overlap: float = OPERATIONAL_OVERLAP):
        self.monitor = ActuatorMonitor(diagnoser, HealthTracker(), stale_timeout_s=math.inf,
                                       supply_pressure_timeout_s=math.inf, auto_commission=False,
                                       unit_serial=serial)
        self.operational = (operational_window_s, operational_overlap)   # window_s 0: step windows only
        # a recording diagnosed is not the unit's first operation after commissioning: it refines nothing
        self.monitor.learn_from_operation = False
        self.pressure_pa = pressure_pa       # a reading for recordings that hold none
        self._before = None                  # (the unit before its baseline, baseline time in ns)

    @property
    def unit(self) -> UnitState:
        return self.monitor.unit

    def use_baseline(self, document: dict, since_ns: int | None = None) -> None:
        """Diagnose against this baseline (UnitModel.to_dict), as the monitor did; windows that end
        by since_ns (the ROS time of the baseline's last window) against the unit's tolerances,
        as the monitor did while it was commissioning the unit."""
        unit = self.monitor.unit
        if since_ns is not None:
            self._before = (unit, since_ns)
        self.monitor.unit = UnitState.of(unit.serial, self.monitor.diagnoser.tolerance_prior,
                                         UnitModel.from_dict(document),
                                         math.nan if since_ns is None else since_ns * 1e-9)

    def rows(self, recording: Recording, progress: bool = False, desc: str = "diagnosing") -> Iterator[dict]:
        """One row per step window of the recording, in RECORDING_COLUMNS, as they complete."""
        for diagnosed in self.windows(recording, progress, desc):
            yield diagnosed.row

    def windows(self, recording: Recording, progress: bool = False, desc: str = "diagnosing") -> Iterator:
        """Each window of the recording as it completes: a DiagnosedWindow."""
        windower = node_windower()
        operation = node_operational_windower(*self.operational) if self.operational[0] > 0 else None
        start_s = None
        monitor = self.monitor
        if self.pressure_pa is not None and not recording.has_pressure:
            monitor.pressure_reading(self.pressure_pa, -math.inf)
        bar = tqdm(total=recording.size_bytes or None, desc=desc, unit="B" if recording.kind == "csv" else "msg",
                   unit_scale=recording.kind == "csv", disable=not progress, file=sys.stderr, mininterval=0.5,
                   leave=False)
        try:
            for event in recording.events():
                if isinstance(event, PressureReading):
                    refused = monitor.pressure_reading(event.pressure_pa, event.t_s)
                    if refused:
                        raise RecordingError(f"{recording.path}: {refused}")
                    continue
                if start_s is None and hasattr(event, "t0_s"):
                    start_s = event.t0_s
                for window in feed_windower((event,), windower):
                    yield self._assess(recording, window, start_s, windower.pre_step_capacity)
                if operation is not None:
                    for window in feed_windower((event,), operation):
                        yield self._assess_operational(recording, window)
                bar.update(recording.progress() - bar.n)
            for window in windower.flush(ENDED):
                yield self._assess(recording, window, start_s, windower.pre_step_capacity)
            bar.update(max(0, (recording.size_bytes or recording.progress()) - bar.n))
        finally:
            bar.close()

    def _assess(self, recording: Recording, window, start_s: float | None, rest_samples: int) -> "DiagnosedWindow":
        raw, reason = window_features(window)
        if (not reason and start_s is not None and window.pre_step_samples < rest_samples
                and window.start_time_s - start_s < window.sample_period_s * (rest_samples + 0.5)):
            reason = CUT_BY_START
        t_s = recording.time_ns(window.start_time_s) * 1e-9
        row = {"t_s": t_s, "window_kind": "step", **dict.fromkeys(BOUND_COLUMNS, "")}
        baseline = self.monitor.unit
        if self._before is not None and recording.time_ns(window.end_time_s) <= self._before[1]:
            self.monitor.unit = self._before[0]
        started = time.perf_counter()
        try:
            assessment = self.monitor.receive(WindowInput.of_window(window, raw, reason, window.start_time_s,
                                                                    window.end_time_s),
                                              window.end_time_s, window.end_time_s, track=False)
        finally:
            self.monitor.unit = baseline
        elapsed_ms = (time.perf_counter() - started) * 1e3
        if assessment is None:
            _invalid(row, self.monitor.refusal[1])
            return DiagnosedWindow(window, row, None, recording.time_ns(window.start_time_s))
        row.update(zip(FEATURE_COLUMNS, raw * FEATURE_SCALE))
        row.update(_diagnosis_columns(assessment.diagnosis), diagnose_ms=elapsed_ms)
        return DiagnosedWindow(window, row, assessment, recording.time_ns(window.start_time_s))

    def _assess_operational(self, recording: Recording, window) -> "DiagnosedWindow":
        row = {"t_s": recording.time_ns(window.start_time_s) * 1e-9, "window_kind": "operational"}
        started = time.perf_counter()
        assessment = self.monitor.receive(WindowInput.of_operational(window, window.start_time_s, window.end_time_s),
                                          window.end_time_s, window.end_time_s, track=False)
        elapsed_ms = (time.perf_counter() - started) * 1e3
        start_ns = recording.time_ns(window.start_time_s)
        verdict, reason = self.monitor.refusal
        if assessment is None:
            _invalid(row, reason)
            if verdict == "withheld":
                row.update(verdict="withheld", topology="", diagnose_ms=elapsed_ms,
                           **{f"{f}_bound_sigma_pct": b for f, b in self.monitor.last_bounds.items()})
            return DiagnosedWindow(window, row, None, start_ns)
        d = assessment.diagnosis
        row.update(dict.fromkeys(FEATURE_COLUMNS, ""))
        row.update(_diagnosis_columns(d), diagnose_ms=elapsed_ms,
                   **{f"{f}_bound_sigma_pct": b for f, b in d.bound_sigma_pct.items()})
        return DiagnosedWindow(window, row, assessment, start_ns)

    def commission(self, recording: Recording, windows: int = COMMISSION_WINDOWS, progress: bool = False) -> str:
        """Commission the unit on the healthy windows of a recording, as ~/commission does on the
        node: its first `windows` diagnosable ones. What it gave, in a line; RecordingError when no
        baseline came of it."""
        monitor = self.monitor
        monitor.commission_windows = windows
        monitor.learn_from_operation = True
        monitor.request_commissioning()
        for attempt in range(OPERATIONAL_PASSES + 1):
            # on step windows; then its healthy operational windows, if it has them, refine the baseline,
            # in passes of `windows` each: the recording read again where one pass used it up
            if attempt:
                recording = open_recording(recording.path, recording.namespace or None)
            for _ in self.rows(recording, progress, desc="commissioning"):
                if not monitor.unit.commissioning and (self.operational[0] <= 0 or not monitor.unit.learning_operation):
                    break
            if (not monitor.unit.learning_operation or not monitor.unit.operational or self.operational[0] <= 0
                    or monitor.unit.commissioning):
                break
        monitor.learn_from_operation = False     # the recordings diagnosed next are not its first operation
        unit = monitor.unit
        if unit.commissioned and not unit.commissioning:
            refined = (f", refined by {unit.baseline.operational_windows} operational windows"
                       if unit.baseline.operational_mean is not None else "")
            return f"unit commissioned on {unit.baseline.windows} windows of {recording.path}{refined}"
        why = unit.refused or f"only {unit.done} of the {windows} diagnosable windows it needs"
        raise RecordingError(f"{recording.path}: the unit could not be commissioned on it: {why}")


def recording_monitor(recording: Recording, diagnoser: Diagnoser, *, commission_from: Recording | None = None,
                      commission_windows: int = COMMISSION_WINDOWS, pressure_pa: float | None = None,
                      progress: bool = False, operational_window_s: float = OPERATIONAL_WINDOW_S,
                      operational_overlap: float = OPERATIONAL_OVERLAP) -> tuple[RecordingMonitor, str]:
    """The monitor a recording is diagnosed by, and a line on its unit: commissioned on the
    healthy recording; else with the baseline of an evidence file; else against its tolerances."""
    serial = recording.metadata.get("unit_serial") or "recording"
    rm = RecordingMonitor(diagnoser, serial, pressure_pa, operational_window_s, operational_overlap)
    if commission_from is not None:
        return rm, rm.commission(commission_from, commission_windows, progress)
    baseline = evidence_baseline(recording.metadata)
    if baseline is not None:
        since = recording.metadata.get("baseline_time_ns", "")
        try:
            rm.use_baseline(baseline, int(since) if since.lstrip("-").isdigit() else None)
        except (KeyError, TypeError, ValueError) as error:
            raise RecordingError(f"{recording.path}: its unit baseline is unreadable: {error}") from None
        return rm, f"unit {serial}: the baseline the monitor used, from the file"
    return rm, "unit not commissioned: diagnosed against its tolerances"


__all__ = ["CUT_BY_START", "DiagnosedWindow", "ENDED", "RECORDING_COLUMNS", "RecordingMonitor", "recording_monitor"]
