"""One actuator's monitor without ROS: windows in, diagnoses and prognoses out, and its status.

The monitor node hands every StepFeatures message over as a WindowInput, with the time of its
own clock and of the steady clock, and publishes what comes back. Everything that decides is
here: which windows are diagnosed, whether a diagnosis is current (its window not older than
the stale timeout), when the health is stale and must be republished as not current, how the
node's own errors count, and the /diagnostics decisions (core.status).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from ehafdi_monitor.core.diagnosis.commissioning import COMMISSION_WINDOWS
from ehafdi_monitor.core.diagnosis.diagnoser import Diagnoser, Diagnosis, OperationalTraces, WindowTraces
from ehafdi_monitor.core.diagnosis.unit import UnitModel
from ehafdi_monitor.core.health.advice import INSPECT, NONE, advise
from ehafdi_monitor.core.health.confirmation import LevelConfirmation
from ehafdi_monitor.core.health.status import (
    OK,
    STALE,
    WARN,
    RecentCounts,
    StatusReport,
    health_status,
    prognosis_status,
    utc_text,
)
from ehafdi_monitor.core.health.units import AUTOMATIC, SERVICE, CommissioningOutcome, UnitState, utc_now_iso
from ehafdi_monitor.core.prognosis.maintenance import maintenance
from ehafdi_monitor.core.prognosis.tracker import HealthTracker
from ehafdi_monitor.core.windows.features import FEATURE_NAMES

ERROR_MEMORY_S = 10.0     # the monitor's own errors keep its status raised this long


class WindowInput(NamedTuple):
    """One StepFeatures message, as plain values."""

    window_index: int
    valid: bool
    invalid_reason: str
    raw_features: np.ndarray
    traces: WindowTraces
    window_start_s: float          # ROS time of the step instant (operational: of the first sample)
    window_end_s: float
    window_kind: str = "step"      # or "operational": a window of ordinary operation
    operational: OperationalTraces | None = None   # its command and samples

    @classmethod
    def of_operational(cls, window, start_s: float, end_s: float, index: int | None = None) -> "WindowInput":
        """A core.windows.operational.OperationalWindow as the monitor gets it in a StepFeatures message."""
        empty = WindowTraces(np.zeros(0), np.zeros(0), 0, window.sample_period_s, 0.0, 0.0)
        return cls(window.index if index is None else index, window.valid, window.reason,
                   np.full(len(FEATURE_NAMES), np.nan), empty, start_s, end_s, "operational",
                   OperationalTraces.of_window(window) if window.valid else None)

    @classmethod
    def of_window(cls, window, raw_features, invalid_reason: str, start_s: float, end_s: float,
                  index: int | None = None) -> "WindowInput":
        """A windowing.Window and its features (windowing.window_features) as the monitor gets them
        in a StepFeatures message; start_s and end_s on the ROS clock."""
        valid = not invalid_reason
        traces = WindowTraces.of_window(window) if valid else WindowTraces(
            np.zeros(0), np.zeros(0), 0, window.sample_period_s, window.step_from_m, window.step_m)
        return cls(window.index if index is None else index, valid, invalid_reason,
                   np.asarray(raw_features, dtype=float), traces, start_s, end_s)


MAX_SUPPLY_PRESSURE_PA = 1e8     # 1,000 bar: far above any aircraft hydraulic system
CLOCK_SKEW_S = 0.5               # a window may end this far ahead of the monitor's clock (another computer)
MAX_REASON_CHARS = 300           # of a sender's reason kept for /diagnostics


def _cut(text: str) -> str:
    """A reason as /diagnostics shows it: whole when short, else its start and its length."""
    text = str(text)
    return text if len(text) <= MAX_REASON_CHARS else f"{text[:MAX_REASON_CHARS]}... ({len(text)} characters)"


@dataclass(frozen=True)
class Assessment:
    """What one window gave: a diagnosis to publish (None when refused) and its prognosis."""

    diagnosis: Diagnosis | None
    window: WindowInput
    window_age_s: float            # how old the window was when diagnosed (NaN without a clock)
    current: bool                  # young enough to stand for the actuator now
    prognosis: object = None       # core.prognosis.Prognosis: the latest forecast
    diagnose_ms: float = math.nan
    forecast: bool = False         # prognosis was forecast with this window (else it is an earlier one)
    unit: "UnitSnapshot | None" = None   # the unit's state after this window
    confirmed: dict = field(default_factory=dict)   # fault -> its confirmed level after this window


class UnitSnapshot(NamedTuple):
    """What Health says of the unit: which, whether commissioned and since when, and progress."""

    serial: str
    commissioned: bool             # the diagnosis was made against the unit's baseline
    since_s: float                 # ROS time of that baseline's last window; NaN when not commissioned
    windows_done: int              # of the commissioning under way, this window included
    windows_needed: int            # 0 when none was under way


@dataclass
class Counters:
    windows_received: int = 0
    windows_diagnosed: int = 0
    windows_invalid: int = 0
    windows_outside_envelope: int = 0
    windows_late: int = 0          # diagnosed, but older than the stale timeout on arrival
    operational_windows_diagnosed: int = 0
    windows_withheld: int = 0      # operational windows that told too little of either fault
    last_withheld_reason: str = ""
    supply_pressure_readings: int = 0
    supply_pressure_refused: int = 0
    callback_errors: int = 0
    last_invalid_reason: str = ""
    last_outside_envelope: str = ""
    last_error: str = ""

    def values(self) -> dict:
        return dict(self.__dict__)


@dataclass
class ActuatorMonitor:
    diagnoser: Diagnoser
    tracker: HealthTracker
    stale_timeout_s: float = 3.0
    eol_warn_horizon_h: float = 24.0
    started_s: float = 0.0                       # steady clock at start
    counters: Counters = field(default_factory=Counters)
    last: Assessment | None = None               # the last diagnosed window
    last_steady_s: float = math.nan              # steady time it was diagnosed
    last_current_s: float | None = None          # steady time of the last current diagnosis
    last_features_s: float | None = None
    stale_published: bool = False                # the latched health already says 'not current'
    supply_pressure_timeout_s: float = 1.0       # an older reading is not taken as measured
    supply_pressure: tuple | None = None         # (Pa, steady time) of the last reading
    auto_commission: bool = True                 # commission a serial never seen on its first windows
    commission_windows: int = COMMISSION_WINDOWS
    unit_serial: str = ""                        # "" until open_unit
    unit: UnitState | None = None
    unit_line: str = ""                          # what open_unit said at start
    refusal: tuple = ("", "")                    # (verdict, reason) of the last window refused by receive
    confirmation: LevelConfirmation = field(default_factory=LevelConfirmation)   # the levels alarmed on
    advised: dict = field(default_factory=dict)  # {fault: advice action} last stored as an event
    damage_since: tuple = (0.0, 0.0)             # the last magnitudes diagnosed (fractions): where an
                                                 # operational window's information is judged
    last_bounds: dict = field(default_factory=dict)   # the last operational window's bound sigma per fault
    learn_from_operation: bool = True            # healthy operational windows after commissioning refine it
    _errors: RecentCounts | None = None

    def __post_init__(self):
        self._errors = RecentCounts(ERROR_MEMORY_S, self.started_s, {"callback_errors": 0})
        if self.unit is None:
            self.unit_line = self.open_unit(self.unit_serial or self.tracker.unit_serial or "eha")

    # ---- the unit --------------------------------------------------------------------------

    def open_unit(self, serial: str) -> str:
        """Watch the unit of this serial from now on: its baseline from the history if it has
        one; else its tolerance prior, and its commissioning begun when auto_commission is set
        and the history holds no refused commissioning of it. What happened, in a line."""
        if self.unit is not None and self.unit.commissioning:
            self.unit.cancel(f"the actuator's unit is now {serial}")
            self._store_unit_events(math.nan)
        self.tracker.set_unit(serial)
        self.unit_serial = serial
        self.confirmation.reset()
        self.damage_since = (0.0, 0.0)
        self.advised = {}
        record = self.tracker.baseline()
        baseline, problem = None, ""
        if record is not None:
            try:
                baseline = UnitModel.from_dict(record.document)
            except (KeyError, TypeError, ValueError) as error:
                problem = f"its stored baseline is unreadable ({error}); "
        self.unit = UnitState.of(serial, self.diagnoser.tolerance_prior, baseline,
                                 record.sim_time_s if baseline is not None else math.nan, self.commission_windows)
        if baseline is not None:
            return f"unit {serial}: {self.unit.text()}"
        refused = self._refused_before(serial)
        if self.auto_commission and not refused:
            line = f"{problem}{self.unit.start(AUTOMATIC)}"
            self._store_unit_events(math.nan)
            return line
        self.unit.refused = refused
        return f"unit {serial}: {problem}{self.unit.text()}"

    def _refused_before(self, serial: str) -> str:
        """Why the last automatic commissioning of this serial was refused, if it was and nothing
        since commissioned it: a worn unit is not commissioned again at every start."""
        store = self.tracker.store
        if store is None:
            return ""
        try:
            events = store.events(serial)
        except Exception:     # noqa: BLE001 - an unreadable event table only loses this memory
            return ""
        for event in reversed(events):
            if event.kind == "commissioned":
                return ""
            if event.kind == "commissioning_refused":
                return event.detail
        return ""

    def request_commissioning(self, now_ros_s: float = math.nan) -> str:
        """Commission the unit on its next windows (the ~/commission service), whatever its state."""
        self.unit.needed = self.commission_windows
        message = self.unit.start(SERVICE)
        self._store_unit_events(now_ros_s)
        return message

    def record_maintenance(self, action_code: int, note: str = "", new_unit_serial: str = "",
                           now_ros_s: float = math.nan) -> str:
        """A maintenance action on the unit (the ~/record_maintenance service): stored as an
        event, the trends it concerns started anew, and for a servovalve or a unit replaced, the
        unit commissioned again or the new one opened. What was done, in a line; ValueError for a
        request that makes no action (nothing is then recorded)."""
        action = maintenance(action_code, note, new_unit_serial, self.unit.serial)
        now = now_ros_s if math.isfinite(now_ros_s) and now_ros_s > 0 else (
            self.last.window.window_end_s if self.last is not None else math.nan)
        self.tracker.new_segments(action.faults_reset, "maintenance", action.detail(), now)
        self.confirmation.reset(action.faults_reset)
        done = [f"{action.detail()} recorded for unit {self.unit.serial}"]
        if action.faults_reset:
            done.append("new trend for " + " and ".join(f.replace("_", " ") for f in action.faults_reset))
        if action.new_unit_serial:
            done.append(self.open_unit(action.new_unit_serial))
        elif action.recommission:
            done.append(self.request_commissioning(now))
        return "; ".join(done)

    def _store_unit_events(self, window_time_s: float) -> None:
        for kind, detail in self.unit.drain_history():
            self.tracker.event(kind, detail, window_time_s)

    def _commissioning_step(self, diagnosis: Diagnosis, window: WindowInput) -> UnitSnapshot:
        """The window taken by a commissioning under way; what Health says of the unit for it:
        against what this diagnosis was made, and the commissioning's progress with this window."""
        u = self.unit
        since = u.baseline_time_s if diagnosis.commissioned else math.nan
        needed = u.needed if u.commissioning else 0
        if diagnosis.window_kind == "operational":    # step windows commission; operation refines the baseline
            outcome = u.take_operational(diagnosis, utc_now_iso(), window.window_end_s, self.diagnoser.model_id) \
                if self.learn_from_operation else CommissioningOutcome()
            if outcome.baseline is not None:
                self.confirmation.reset()
                self.tracker.save_baseline(outcome.baseline.to_dict(), window.window_end_s,
                                           outcome.baseline.windows, self.diagnoser.model_id)
            self._store_unit_events(window.window_end_s)
            return UnitSnapshot(u.serial, diagnosis.commissioned, since, u.done, needed if u.commissioning else 0)
        outcome = u.take(diagnosis, utc_now_iso(), window.window_end_s, self.diagnoser.model_id)
        if outcome.baseline is not None:
            self.confirmation.reset()      # damage is now counted from the new baseline
            self.damage_since = (0.0, 0.0)
            self.tracker.save_baseline(outcome.baseline.to_dict(), window.window_end_s, outcome.baseline.windows,
                                       self.diagnoser.model_id)
        self._store_unit_events(window.window_end_s)
        done = needed if outcome.baseline is not None else u.done
        return UnitSnapshot(u.serial, diagnosis.commissioned, since, done, needed if done or u.commissioning else 0)

    # ---- windows ---------------------------------------------------------------------------

    def receive(self, window: WindowInput, now_ros_s: float, now_steady_s: float,
                track: bool = True) -> Assessment | None:
        """Diagnose one window. now_ros_s: the node's clock (0 when a simulated clock has not
        started); None back when the window is refused (counted with its reason). track=False
        leaves the history and prognosis to track(), so that a node publishes the health first."""
        c = self.counters
        c.windows_received += 1
        self.last_features_s = now_steady_s
        if not window.valid:
            self._invalid(window.invalid_reason or "invalid window (no reason given)")
            self.refusal = ("invalid", window.invalid_reason or "invalid window (no reason given)")
            return None
        started = time.perf_counter()
        pressure = self.measured_supply_pressure(now_steady_s)
        if window.window_kind == "operational":
            d = self.diagnoser.diagnose_operational(window.operational, pressure, self.unit.unit(), self.damage_since)
        else:
            d = self.diagnoser.diagnose(window.raw_features, window.traces, pressure, self.unit.unit())
        diagnose_ms = (time.perf_counter() - started) * 1e3
        self.last_bounds = d.bound_sigma_pct
        if d.verdict == "withheld":       # no diagnosis at all: the health published stands
            c.windows_withheld += 1
            c.last_withheld_reason = _cut(f"window {window.window_index}: {d.reason}")
            self.refusal = ("withheld", d.reason)
            return None
        if d.verdict == "invalid":
            self._invalid(f"window {window.window_index}: {d.reason}")
            self.refusal = ("invalid", d.reason)
            return None
        if d.verdict == "outside_envelope" and d.clogging is None:
            c.windows_outside_envelope += 1
            c.last_outside_envelope = _cut(f"window {window.window_index}: {d.reason}")
            self.refusal = ("outside_envelope", d.reason)
            return None
        age = now_ros_s - window.window_end_s if now_ros_s > 0 else math.nan
        # NaN (no clock) is never current, nor is a window stamped ahead of the clock by more than skew
        current = bool(-CLOCK_SKEW_S <= age <= self.stale_timeout_s)
        if not current:
            c.windows_late += 1
        c.windows_diagnosed += 1
        if d.window_kind == "operational":
            c.operational_windows_diagnosed += 1
        if d.named:
            self.damage_since = tuple(f.magnitude_pct / 100.0 if f is not None else last
                                      for f, last in zip((d.clogging, d.gain_loss), self.damage_since))
        unit = self._commissioning_step(d, window)
        confirmed = self.confirmation.update(d)
        assessment = Assessment(d, window, age, current, None, diagnose_ms, unit=unit, confirmed=confirmed)
        self.last, self.last_steady_s = assessment, now_steady_s
        if current:
            self.last_current_s = now_steady_s
            self.stale_published = False
        return self.track(assessment) if track else assessment

    def track(self, assessment: Assessment) -> Assessment:
        """Record a diagnosed window in the history and the trend; the assessment with the latest
        prognosis, and whether it is new (the tracker's forecast_period_s)."""
        window = assessment.window
        prognosis = self.tracker.record(assessment.diagnosis, window.window_start_s, window.window_index,
                                        self.diagnoser.model_id)
        tracked = replace(assessment, prognosis=self.tracker.last_prognosis, forecast=prognosis is not None)
        if self.last is assessment:
            self.last = tracked
            if tracked.forecast:
                self._store_advice(window.window_start_s)
        return tracked

    def _store_advice(self, window_time_s: float) -> None:
        """An "advice" event in the history whenever a fault's advised action changes (to replace
        within a time, replace now, or no action), so the export shows what was advised and when.
        An inspection is advised per window, on /diagnostics, and not stored."""
        for fault, advice in self.advice().items():
            if advice.action == INSPECT or self.advised.get(fault, NONE) == advice.action:
                continue
            self.advised[fault] = advice.action
            self.tracker.event("advice", f"{fault}: {advice.text}", window_time_s)

    def pressure_reading(self, pressure_pa: float, now_steady_s: float) -> str:
        """One reading of the supply-pressure transducer [Pa]; '' when taken, else why not."""
        if not (math.isfinite(pressure_pa) and 0.0 < pressure_pa <= MAX_SUPPLY_PRESSURE_PA):
            self.counters.supply_pressure_refused += 1
            return f"supply pressure reading {pressure_pa!r} Pa is not a pressure (0-{MAX_SUPPLY_PRESSURE_PA:g} Pa)"
        self.counters.supply_pressure_readings += 1
        self.supply_pressure = (float(pressure_pa), now_steady_s)
        return ""

    def measured_supply_pressure(self, now_steady_s: float) -> float | None:
        """The last reading if it is recent, else None (the diagnosis then assumes the nominal
        pressure, and says where that makes clogging ambiguous)."""
        if self.supply_pressure is None or now_steady_s - self.supply_pressure[1] > self.supply_pressure_timeout_s:
            return None
        return self.supply_pressure[0]

    def _invalid(self, reason: str) -> None:
        self.counters.windows_invalid += 1
        self.counters.last_invalid_reason = _cut(reason)

    def callback_error(self, message: str) -> None:
        """The node failed to handle something: counted, and the status says so for a while."""
        self.counters.callback_errors += 1
        self.counters.last_error = _cut(message)

    # ---- staleness -------------------------------------------------------------------------

    def stale(self, now_steady_s: float) -> bool:
        return self.last_current_s is None or now_steady_s - self.last_current_s > self.stale_timeout_s

    def health_to_republish(self, now_steady_s: float) -> Assessment | None:
        """The last assessment, marked not current, once, when the health has just gone stale:
        a late subscriber must not take it for the actuator's state now."""
        if self.last is None or self.stale_published or not self.stale(now_steady_s):
            return None
        self.stale_published = True
        age_now = self.last.window_age_s + (now_steady_s - self.last_steady_s)    # its age when published
        return replace(self.last, window_age_s=age_now, current=False, forecast=False)

    # ---- status ----------------------------------------------------------------------------

    def health_report(self, now_steady_s: float, clock_running: bool = True, own_problem: str = "") -> StatusReport:
        """The "EHA health" status. own_problem: something of the monitor's own that does not work
        and stays so until it does (evidence that cannot be written): WARN at least, and said."""
        c = self.counters
        since = None if self.last_current_s is None else now_steady_s - self.last_current_s
        pressure = self.measured_supply_pressure(now_steady_s)
        values = {**c.values(), "model_id": self.diagnoser.model_id,
                  "unit_serial": self.unit.serial, "unit": self.unit.text(),
                  "seconds_since_diagnosis": "never" if since is None else f"{since:.2f}",
                  "supply_pressure": (f"measured {pressure / 1e6:.3f} MPa" if pressure is not None else
                                      f"not measured (nominal {self.diagnoser.params.supply_pressure_pa / 1e6:g} MPa "
                                      f"assumed)")}
        last = self.last
        faults = None
        if last is not None:
            d = last.diagnosis
            confirmed = last.confirmed
            faults = {label: (confirmed.get(name, 0), f.magnitude_pct)
                      for name, label, f in (("clogging", "clogging", d.clogging), ("gain_loss", "gain loss", d.gain_loss),
                                             ("flow_gain_loss", "main-stage flow-gain loss", d.flow_gain_loss))
                      if f is not None}
            values.update({"window_kind": d.window_kind, "verdict": d.verdict, "reason": d.reason, "topology": d.topology,
                           "consistent": d.consistent, "window_index": last.window.window_index,
                           "window_age_s": f"{last.window_age_s:.3f}", "current": last.current,
                           "diagnose_ms": f"{last.diagnose_ms:.3f}",
                           "jack_noise_um": f"{d.jack_noise_m * 1e6:.3f}",
                           "spool_noise_um": f"{d.spool_noise_m * 1e6:.4f}",
                           "residual": f"{d.residual:.3f}", "residual_threshold": f"{d.residual_threshold:.3f}"})
            for name, f in {**d.faults, "flow_gain_loss": d.flow_gain_loss}.items():
                if f is None:
                    values[f"{name}_level"] = (f"withheld: {d.withheld[name]}" if name in d.withheld else
                                               "not estimated (the two-fault model fits)")
                    continue
                values.update({f"{name}_level": f.level if d.named and f.named else "unknown",
                               f"{name}_confirmed_level": last.confirmed.get(name, 0),
                               f"{name}_magnitude_pct": f"{f.magnitude_pct:.3f}",
                               f"{name}_sigma_pct": f"{f.sigma_pct:.4g}",
                               f"{name}_ci95_pct": f"{f.ci95_low_pct:.3f}..{f.ci95_high_pct:.3f}",
                               f"{name}_level_probability": " ".join(f"{p:.3f}" for p in f.level_probabilities),
                               f"{name}_paper_level": f.paper_level})
        report = health_status(now_s=now_steady_s, started_s=self.started_s, last_diagnosis_s=self.last_current_s,
                               last_features_s=self.last_features_s, stale_timeout_s=self.stale_timeout_s,
                               windows_invalid=c.windows_invalid, windows_outside_envelope=c.windows_outside_envelope,
                               faults=faults, consistent=last.diagnosis.consistent if last else True,
                               values=values, verdict=last.diagnosis.verdict if last else "diagnosed",
                               reason=last.diagnosis.reason if last else "")
        pending = self._unconfirmed()
        if pending and report.level != STALE:
            report = StatusReport(report.level, f"{report.message}; {pending}", report.values)
        if self.unit.commissioning or not self.unit.commissioned:
            report = StatusReport(report.level, f"{report.message}; unit {self.unit.serial} {self.unit.text()}",
                                  report.values)
        if not clock_running:
            return StatusReport(STALE, "no clock: use_sim_time is set and nothing is published on /clock",
                                report.values)
        if report.level == STALE and c.windows_late and last is not None and not last.current:
            age = last.window_age_s
            why = (f"windows arrive late ({age:.1f} s old)" if age >= 0 else
                   f"windows are stamped {-age:.1f} s ahead of this node's clock (a simulator faster than "
                   "real time needs use_sim_time:=true here)")
            report = StatusReport(STALE, f"{report.message}; {why}", report.values)
        if own_problem:
            level = report.level if report.level in (STALE, WARN) or report.level > WARN else WARN
            report = StatusReport(level, f"{report.message}; {_cut(own_problem)}", report.values)
        errors = self._errors.update(now_steady_s, {"callback_errors": c.callback_errors})
        if errors:
            level = report.level if report.level in (STALE, WARN) or report.level > WARN else WARN
            report = StatusReport(level, report.message + f"; {errors['callback_errors']} errors of the monitor "
                                  f"itself in the last {ERROR_MEMORY_S:g} s: {c.last_error}", report.values)
        return report

    def _unconfirmed(self) -> str:
        """The last window's named levels above the confirmed ones, in words; '' when none."""
        last = self.last
        if last is None or not last.diagnosis.named:
            return ""
        d, c = last.diagnosis, self.confirmation
        above = [f"{name.replace('_', ' ')} level {f.level}" for name, f in
                 {**d.faults, "flow_gain_loss": d.flow_gain_loss}.items()
                 if f is not None and f.named and f.level > last.confirmed.get(name, 0)]
        if not above:
            return ""
        return f"{', '.join(above)} in this window, not yet confirmed ({c.votes} of {c.windows} windows confirm)"

    def advice(self) -> dict:
        """{fault: core.health.advice.Advice} after the last diagnosed window ({} before one)."""
        last = self.last
        if last is None:
            return {}
        p = last.prognosis
        return advise(p, p.t_h if p is not None else math.nan, last.confirmed, last.diagnosis.verdict,
                      _cut(last.diagnosis.reason), calendar=self.tracker.clock.clock_at)

    def prognosis_report(self) -> StatusReport:
        tracker = self.tracker
        clock = tracker.clock
        values = {"history": tracker.history_text(), "diagnoses_resumed": tracker.resumed,
                  "eol_warn_horizon_h": self.eol_warn_horizon_h,
                  "operating_h": f"{clock.total_h:.4g}", "utilisation": f"{clock.utilisation():.3g}"}
        p = self.last.prognosis if self.last is not None else None
        values.update({f"{name}_advice": a.text for name, a in self.advice().items()})
        if p is not None:
            for name, f in p.faults.items():
                eol = f.end_of_life
                values.update({f"{name}_damage_pct": f"{f.damage_pct:.3f}",
                               f"{name}_rate_pct_per_h": f"{f.rate_pct_per_h:.4g}",
                               f"{name}_model": f.model, f"{name}_diagnoses_used": f.diagnoses_used,
                               f"{name}_eol_h": "not predicted" if not eol.predicted else
                               f"{eol.time_h - p.t_h:.4g} ({eol.low_h - p.t_h:.4g}..{eol.high_h - p.t_h:.4g})",
                               f"{name}_eol_utc": "not predicted" if not eol.predicted else
                               f"{utc_text(clock.clock_at(eol.time_h))} (earliest {utc_text(clock.clock_at(eol.low_h))})"})
        return prognosis_status(prognosis=p, now_h=p.t_h if p is not None else math.nan, calendar=clock.clock_at,
                                warn_horizon_h=self.eol_warn_horizon_h, history=tracker.history_text(),
                                store_error="" if tracker.store_error is None else str(tracker.store_error),
                                values=values)


__all__ = ["ActuatorMonitor", "Assessment", "Counters", "UnitSnapshot", "WindowInput", "OK", "STALE"]
