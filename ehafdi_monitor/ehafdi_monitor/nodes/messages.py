"""Conversions between the ehafdi_msgs messages and the pure core's values, for the monitor."""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time

from ehafdi_monitor.core.cascade.cascade import TOPOLOGIES
from ehafdi_monitor.core.diagnosis.diagnoser import VERDICTS, WINDOW_KINDS, OperationalTraces, WindowTraces
from ehafdi_monitor.core.health.monitoring import Assessment, WindowInput
from ehafdi_monitor.core.health.status import utc_text
from ehafdi_monitor.core.windows.features import FEATURE_NAMES
from ehafdi_msgs.msg import FaultHealth, FaultPrognosis, Health, Prognosis, StepFeatures, ThresholdTime

VERDICT_CODES = {name: getattr(Health, f"VERDICT_{name.upper()}") for name in VERDICTS}
KIND_CODES = {name: getattr(StepFeatures, f"WINDOW_{name.upper()}") for name in WINDOW_KINDS}


def stamp_s(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def window_input(msg: StepFeatures) -> WindowInput:
    start, end = stamp_s(msg.window_start), stamp_s(msg.window_end)
    if msg.window_kind == StepFeatures.WINDOW_OPERATIONAL:
        empty = WindowTraces(np.zeros(0), np.zeros(0), 0, float(msg.sample_period_s), 0.0, 0.0)
        operational = OperationalTraces(np.asarray(msg.command_m, dtype=float), np.asarray(msg.jack_m, dtype=float),
                                        np.asarray(msg.spool_m, dtype=float), float(msg.sample_period_s))
        return WindowInput(int(msg.window_index), bool(msg.valid), msg.invalid_reason,
                           np.full(len(FEATURE_NAMES), np.nan), empty, start, end, "operational",
                           operational if msg.valid else None)
    if msg.window_kind != StepFeatures.WINDOW_STEP:
        raise ValueError(f"window kind {msg.window_kind} is none of StepFeatures.WINDOW_*")
    traces = WindowTraces(np.asarray(msg.jack_m, dtype=float), np.asarray(msg.spool_m, dtype=float),
                          int(msg.pre_step_samples), float(msg.sample_period_s), float(msg.step_from_m),
                          float(msg.step_amplitude_m), np.asarray(msg.jack_repaired, dtype=np.int64),
                          np.asarray(msg.spool_repaired, dtype=np.int64))
    raw = np.array([getattr(msg, name) for name in FEATURE_NAMES], dtype=float)
    return WindowInput(int(msg.window_index), bool(msg.valid), msg.invalid_reason, raw, traces, start, end)


def _fault(fault, named: bool, confirmed_level: int = 0, withheld: str = "", bound_pct: float = math.nan) -> FaultHealth:
    if fault is None:          # not estimated, or withheld by an operational window
        return FaultHealth(level=FaultHealth.LEVEL_UNKNOWN, confirmed_level=confirmed_level, magnitude_pct=math.nan,
                           sigma_pct=math.nan,
                           ci95_low_pct=math.nan, ci95_high_pct=math.nan, level_probability=[math.nan] * 4,
                           paper_level=FaultHealth.LEVEL_UNKNOWN, paper_magnitude_pct=math.nan,
                           withheld_reason=withheld, bound_sigma_pct=float(bound_pct))
    # a level between two (not probable enough before commissioning) is not named either
    return FaultHealth(level=fault.level if named and fault.named else FaultHealth.LEVEL_UNKNOWN,
                       confirmed_level=confirmed_level, magnitude_pct=fault.magnitude_pct, sigma_pct=fault.sigma_pct,
                       ci95_low_pct=fault.ci95_low_pct, ci95_high_pct=fault.ci95_high_pct,
                       level_probability=list(fault.level_probabilities),
                       paper_level=fault.paper_level if fault.paper_level >= 0 else FaultHealth.LEVEL_UNKNOWN,
                       paper_magnitude_pct=fault.paper_magnitude_pct, bound_sigma_pct=float(bound_pct))


def time_message(seconds: float) -> Time:
    """A builtin_interfaces/Time of ROS-clock seconds; zero for NaN (none)."""
    if not math.isfinite(seconds) or seconds < 0.0:
        return Time()
    sec = int(seconds)
    return Time(sec=sec, nanosec=min(int(round((seconds - sec) * 1e9)), 999_999_999))


def health_message(a: Assessment, model_id: str, msg: StepFeatures) -> Health:
    """The Health message of one assessed window (msg: the StepFeatures it came from)."""
    d = a.diagnosis
    unit = a.unit
    unit_fields = {} if unit is None else dict(
        unit_serial=unit.serial, commissioned=unit.commissioned, commissioned_since=time_message(unit.since_s),
        commissioning_windows_done=unit.windows_done, commissioning_windows_needed=unit.windows_needed)
    confirmed = a.confirmed
    bounds = d.bound_sigma_pct
    return Health(**unit_fields, window_kind=KIND_CODES[d.window_kind], verdict=VERDICT_CODES[d.verdict],
                  reason=d.reason,
                  clogging=_fault(d.clogging, d.named, confirmed.get("clogging", 0), d.withheld.get("clogging", ""),
                                  bounds.get("clogging", math.nan)),
                  gain_loss=_fault(d.gain_loss, d.named, confirmed.get("gain_loss", 0), d.withheld.get("gain_loss", ""),
                                   bounds.get("gain_loss", math.nan)),
                  flow_gain_loss_estimated=d.flow_gain_loss is not None,
                  flow_gain_loss=_fault(d.flow_gain_loss, d.named, confirmed.get("flow_gain_loss", 0)), topology=TOPOLOGIES.index(d.topology),
                  consistent=d.consistent, residual=float(d.residual), residual_threshold=float(d.residual_threshold),
                  jack_noise_m=float(d.jack_noise_m), spool_noise_m=float(d.spool_noise_m),
                  supply_pressure_pa=float(d.supply_pressure_pa),
                  window_age_s=float(a.window_age_s), current=a.current, model_id=model_id,
                  window_index=msg.window_index, window_start=msg.window_start, window_end=msg.window_end)


def _threshold(prediction, now_h: float, clock) -> ThresholdTime:
    """now_h and the prediction in operating hours; clock: the unit's OperatingClock for the dates."""
    def ahead(t_h):
        return math.nan if t_h is None else float(t_h) - now_h

    def date(t_h):
        return "" if t_h is None else utc_text(clock.clock_at(t_h))

    return ThresholdTime(threshold_pct=prediction.threshold_pct, predicted=prediction.predicted,
                         reached=prediction.reached, remaining_h=ahead(prediction.time_h),
                         remaining_low_h=ahead(prediction.low_h), remaining_high_h=ahead(prediction.high_h),
                         date_utc=date(prediction.time_h), low_date_utc=date(prediction.low_h),
                         reason=prediction.reason)


def prognosis_message(prognosis, tracker, model_id: str, advice: dict | None = None) -> Prognosis:
    """The Prognosis message of one actuator's prognosis (core.prognosis.Prognosis), with the
    advice of core.health.advice per fault."""
    faults = {}
    clock = tracker.clock
    for name, f in prognosis.faults.items():
        a = (advice or {}).get(name)
        faults[name] = FaultPrognosis(
            advice=a.text if a is not None else "", advice_within_h=a.within_h if a is not None else math.nan,
            damage_pct=f.damage_pct, damage_sigma_pct=f.damage_sigma_pct, rate_pct_per_h=f.rate_pct_per_h,
            rate_sigma_pct_per_h=f.rate_sigma_pct_per_h, model=f.model, model_probability=f.model_probability,
            diagnoses_used=f.diagnoses_used, outliers=f.outliers, segment=f.segment,
            segment_age_h=prognosis.t_h - f.segment_start_h,
            thresholds=[_threshold(p, prognosis.t_h, clock) for p in f.thresholds],
            end_of_life=_threshold(f.end_of_life, prognosis.t_h, clock))
    return Prognosis(operating_h=clock.total_h, utilisation=clock.utilisation(), end_of_life_pct=tracker.config.end_of_life_pct, clogging=faults["clogging"],
                     gain_loss=faults["gain_loss"], diagnoses_stored=tracker.stored(),
                     history=tracker.history_text(), model_id=model_id)
