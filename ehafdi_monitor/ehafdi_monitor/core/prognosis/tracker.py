"""The life of one actuator: every diagnosis into its history store and its prognoser.

The monitor node and `ehafdi-eval --trajectory` both record diagnoses through a HealthTracker:
the prognoser gives the damage trends and times to the thresholds; the store (core.history)
keeps the diagnoses across restarts, and a restarted tracker resumes from it. A store that
fails (corrupt, locked, unwritable) is reported, and the tracker goes on from memory.

The tracker follows one unit (unit_serial) at a time. Its trend is that unit's own: resumed
from the unit's rows only, and only from those after the unit's current baseline when it has
one, since the faults are then counted from that baseline. A new unit (set_unit) or a new
baseline (save_baseline) restarts the trend. The first time a serial appears in the store,
a "unit_seen" event records it.

The trend runs on the unit's operating time (core.prognosis.operating), not the clock: a unit
parked for a week does not age a week. Each row stores the operating time of its window, and a
resumed tracker goes on from the last row's.
Pure: no rclpy.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from ehafdi_monitor.core.diagnosis.diagnoser import Diagnosis
from ehafdi_monitor.core.prognosis.history import (
    EVENT_KINDS,
    BaselineRecord,
    EventRecord,
    FaultRecord,
    HistoryError,
    HistoryRow,
    HistoryStore,
    Retention,
    resume,
)
from ehafdi_monitor.core.prognosis.maintenance import faults_reset_by
from ehafdi_monitor.core.prognosis.operating import DEFAULT_MAX_GAP_S, OperatingClock
from ehafdi_monitor.core.prognosis.trend import (
    DIAGNOSED,
    NEW_SEGMENT,
    SEGMENT_MAINTENANCE,
    Prognoser,
    Prognosis,
    PrognosisConfig,
    warm_up,
)

RESUME_ROWS = 1600   # rows read back at start: the prognoser keeps 400 per segment and fault
REOPEN_EVERY = 10    # a store that could not be opened is tried again after this many diagnoses


def fault_records(diagnosis: Diagnosis, outcomes: dict | None = None, prognoser: Prognoser | None = None) -> dict:
    """The per-fault part of a history row of this diagnosis (named levels only when diagnosed)."""
    records = {}
    verdict = DIAGNOSED if diagnosis.verdict == "diagnosed" else diagnosis.verdict
    for name, fault in diagnosis.faults.items():
        if fault is None:
            continue
        segment = prognoser[name].segment_start_h if prognoser is not None else math.nan
        records[name] = FaultRecord(fault.magnitude_pct, fault.sigma_pct,
                                    fault.level if diagnosis.named else -1, verdict,
                                    (outcomes or {}).get(name, ""), segment)
    return records


class HealthTracker:
    """Diagnoses of one actuator in, prognosis out; the history kept where a store is given.

    Every diagnosis goes into the store and the trend. The prognosis is forecast from the trend
    again for the first diagnosis, when a fault's trend begins a new segment, when the window
    clock goes back, and once forecast_period_s of window time has passed since the last forecast
    (0: after every diagnosis). The damage moves over hours, so a forecast per step test only
    repeats the last one; between forecasts record() returns None and last_prognosis holds it."""

    def __init__(self, config: PrognosisConfig | None = None, store: HistoryStore | None = None,
                 forecast_period_s: float = 0.0, unit_serial: str = "", operating_gap_s: float = DEFAULT_MAX_GAP_S):
        self.prognoser = Prognoser(config)
        self.clock = OperatingClock(operating_gap_s)
        self.store = store
        self.forecast_period_s = forecast_period_s
        self.unit_serial = str(unit_serial)    # the unit diagnosed, "" when not known
        self.last_prognosis: Prognosis | None = None
        self._forecast_window_s = math.nan     # window time of the last forecast
        self.store_error: HistoryError | None = None
        self.resumed = 0
        self._opener = None          # how to open the store again after a failed open
        self._records = 0
        self.model_id = ""           # of the diagnoses in the trend: another one starts new segments

    @classmethod
    def for_actuator(cls, actuator: str, directory: str | None = None, retention: Retention | None = None,
                     config: PrognosisConfig | None = None, forecast_period_s: float = 0.0,
                     unit_serial: str = "", operating_gap_s: float = DEFAULT_MAX_GAP_S) -> HealthTracker:
        """A tracker on the actuator's store, resumed from the unit's rows in it. A store that
        cannot be opened or read leaves the tracker working from memory, with store_error saying
        why; it tries to open it again every REOPEN_EVERY diagnoses."""
        warm_up()
        tracker = cls(config, forecast_period_s=forecast_period_s, unit_serial=unit_serial,
                      operating_gap_s=operating_gap_s)
        tracker._opener = lambda: HistoryStore.for_actuator(actuator or "eha", directory,
                                                            retention=retention or Retention())
        tracker._open(resume_from_store=True)
        return tracker

    def _open(self, resume_from_store: bool) -> None:
        try:
            self.store = self._opener()
            if resume_from_store:
                self._resume()
            self.store_error = None
        except HistoryError as error:
            if self.store is not None:
                self.store.close()
            self.store, self.store_error = None, error
            return
        try:                          # a store that takes no event still takes the diagnoses
            self._note_unit()
        except HistoryError as error:
            self.store_error = error

    def _resume(self) -> None:
        """Replay the current unit's rows into the (fresh) prognoser: those after its current
        baseline when it has one, and for each fault those after its last maintenance, a model
        change, or the start of a segment. Raises HistoryError."""
        baseline = self.store.baseline(self.unit_serial)
        rows = self.store.rows(limit=RESUME_ROWS, unit_serial=self.unit_serial,
                               after_id=None if baseline is None else baseline.after_row_id)
        since_h = {}
        for event in self.store.events(self.unit_serial):
            if not math.isfinite(event.sim_time_s):
                continue
            faults = (faults_reset_by(event.detail) if event.kind == "maintenance" else
                      tuple(self.prognoser.faults) if event.kind == "model_changed" else ())
            for fault in faults:
                since_h[fault] = event.sim_time_s / 3600.0
        replayed = resume(self.prognoser, rows, since_h)
        self.resumed = max(replayed.values(), default=0)
        self.clock.reset()
        if rows:                     # the operating time goes on from the last row's
            self.clock.restore(rows[-1].trend_h, rows[-1].sim_time_s)
        self.model_id = rows[-1].model_id if rows else ""

    def _note_unit(self) -> None:
        """A "unit_seen" event when the store holds nothing of this serial yet ("" is no unit).
        Raises HistoryError."""
        if self.unit_serial and not self.store.knows_unit(self.unit_serial):
            self.store.append_event(self.unit_serial, "unit_seen")

    def new_segments(self, faults, kind: str, detail: str, sim_time_s: float) -> None:
        """Record an event (a maintenance action, a model change) at sim_time_s (ROS clock; NaN:
        the next diagnosis's time) and start these faults' trends anew from then; the next
        diagnosis is forecast. The segments begin at the next diagnosis's operating time."""
        for fault in faults:
            self.prognoser[fault].reset(math.nan, SEGMENT_MAINTENANCE if kind == "maintenance" else kind)
        self._forecast_window_s = math.nan
        self.event(kind, detail, sim_time_s)

    def restart_trend(self) -> None:
        """Forget the trend: a fresh prognoser (same configuration), no prognosis, the forecast
        clock reset. The rows stay in the store."""
        self.prognoser = Prognoser(self.prognoser.config)
        self.last_prognosis = None
        self._forecast_window_s = math.nan
        self.resumed = 0

    def set_unit(self, serial: str) -> bool:
        """Follow the unit of this serial from now on; True when it is another unit than the
        current one. Then the trend restarts and resumes from the store's rows of that unit (after
        its current baseline, if any), and a serial new to the store gets its "unit_seen" event.
        A store failure is kept in store_error, not raised."""
        serial = str(serial)
        if serial == self.unit_serial:
            return False
        self.unit_serial = serial
        self.restart_trend()
        if self.store is not None:
            try:
                self._resume()
                self._note_unit()
                self.store_error = None
            except HistoryError as error:
                self.store_error = error
        return True

    def save_baseline(self, document: dict, sim_time_s: float, windows: int,
                      model_id: str) -> BaselineRecord | None:
        """Store the current unit's new baseline (superseding its previous one) and restart the
        trend: the damage is counted from this baseline now. None when no store keeps it (then
        store_error says why, if a store failed; the caller keeps the baseline in memory)."""
        self.restart_trend()
        if self.store is None:
            return None
        try:
            record = self.store.save_baseline(self.unit_serial, document, sim_time_s, windows, model_id)
        except HistoryError as error:
            self.store_error = error
            return None
        self.store_error = None
        return record

    def baseline(self) -> BaselineRecord | None:
        """The current unit's current baseline in the store; None when it has none, when there is
        no store, or when the store fails (store_error then says why)."""
        if self.store is None:
            return None
        try:
            return self.store.baseline(self.unit_serial)
        except HistoryError as error:
            self.store_error = error
            return None

    def event(self, kind: str, detail: str = "", sim_time_s: float = math.nan) -> EventRecord | None:
        """Record what happened to the current unit (kind: one of core.prognosis.history
        EVENT_KINDS, else ValueError, store or not); None when no store keeps it (store_error then
        says why, if a store failed)."""
        if kind not in EVENT_KINDS:
            raise ValueError(f"event kind {kind!r}: one of {', '.join(EVENT_KINDS)}")
        if self.store is None:
            return None
        try:
            record = self.store.append_event(self.unit_serial, kind, detail, sim_time_s)
        except HistoryError as error:
            self.store_error = error
            return None
        self.store_error = None
        return record

    @property
    def config(self) -> PrognosisConfig:
        return self.prognoser.config

    @property
    def store_path(self) -> str:
        return self.store.path if self.store is not None else ""

    def record(self, diagnosis: Diagnosis, window_time_s: float, window_index: int = 0,
               model_id: str = "", wall_time_s: float | None = None) -> Prognosis | None:
        """Take one diagnosis of a window starting at window_time_s (ROS clock seconds); the new
        prognosis, or None when none is due (see the class). The trend takes it at the window's
        operating time."""
        t_h = self.clock.advance(window_time_s)
        self._records += 1
        if model_id and self.model_id and model_id != self.model_id:   # another model's magnitudes: a new trend
            self.new_segments(tuple(self.prognoser.faults), "model_changed", f"{self.model_id} to {model_id}",
                              window_time_s)
        self.model_id = model_id or self.model_id
        if self.store is None and self._opener is not None and self._records % REOPEN_EVERY == 0:
            self._open(resume_from_store=False)   # memory holds the trend; the store gets what follows
        outcomes = {}
        if any(f is not None for f in diagnosis.faults.values()):
            verdict = DIAGNOSED if diagnosis.verdict == "diagnosed" else diagnosis.verdict
            # each fault weighed by its own sigma: one an operational window withheld (it names no
            # level there) still adds its information to the trend
            updates = {name: (f.magnitude_pct, f.sigma_pct, verdict) for name, f in diagnosis.faults.items()
                       if f is not None}
            updates.update({name: (m, s, verdict) for name, (m, s) in
                            diagnosis.details.get("withheld_estimates", {}).items()})
            outcomes = self.prognoser.update(t_h, updates)
        if self.store is not None:
            row = HistoryRow(wall_time_s=time.time() if wall_time_s is None else wall_time_s,
                             sim_time_s=window_time_s, window_index=int(window_index), model_id=model_id,
                             verdict=diagnosis.verdict, faults=fault_records(diagnosis, outcomes, self.prognoser),
                             unit_serial=self.unit_serial, operating_h=t_h)
            try:
                self.store.append(row)
                self.store_error = None
            except HistoryError as error:
                self.store_error = error
        since_s = window_time_s - self._forecast_window_s      # NaN before the first forecast
        if NEW_SEGMENT not in outcomes.values() and 0.0 <= since_s < self.forecast_period_s:
            return None
        self._forecast_window_s = window_time_s
        self.last_prognosis = self.prognoser.prognosis(now_h=t_h)
        return self.last_prognosis

    def stored(self) -> int:
        """Rows in the store, 0 when it is unavailable."""
        if self.store is None:
            return 0
        try:
            return self.store.stored()
        except HistoryError as error:
            self.store_error = error
            return 0

    def history_text(self) -> str:
        if self.store_error is not None:
            return f"unavailable: {self.store_error}"
        return str(Path(self.store_path)) if self.store is not None else "not kept"

    def close(self) -> None:
        if self.store is not None:
            try:
                self.store.close()
            except HistoryError:
                pass
