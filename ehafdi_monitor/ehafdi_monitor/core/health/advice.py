"""Advice (the advisory layer of ISO 13374): per fault, what a maintainer should do, and by when.

  inspect      the last window does not fit the fault model (verdict unknown): look at the
               actuator, since the monitor cannot name the fault
  replace now  the fault's confirmed level is 3, or its trend has reached the end of life
  replace by   the trend shows growth (core.health.status.shows_growth) and predicts the end of
               life: the latest time is the 5 % quantile of the time to it
  none         otherwise

The part replaced is the one the fault lives in: the first-stage filter for clogging, the
torque motor (or the servovalve it is part of) for gain loss. Pure: no rclpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ehafdi_monitor.core.health.status import operating_text, shows_growth, utc_text

REPLACE = {"clogging": "replace the first-stage filter", "gain_loss": "replace the torque motor or the servovalve"}
INSPECT, REPLACE_NOW, REPLACE_BY, NONE = "inspect", "replace_now", "replace_by", "none"


@dataclass(frozen=True)
class Advice:
    action: str                  # INSPECT, REPLACE_NOW, REPLACE_BY or NONE
    within_h: float              # the latest time to act, operating hours from now (0: now; NaN: no deadline)
    text: str                    # in a maintainer's words


def advise(prognosis, now_h: float, confirmed: dict, verdict: str = "diagnosed", reason: str = "",
           calendar=None) -> dict:
    """{fault: Advice} from a core.prognosis.Prognosis (None before any), the faults' confirmed
    levels (core.health.confirmation) and the last window's verdict and reason. Times in
    operating hours; calendar maps them to hours of the clock (None: the same)."""
    calendar = calendar or float
    out = {}
    for name, replace in REPLACE.items():
        label = name.replace("_", " ")
        fault = prognosis.faults.get(name) if prognosis is not None else None
        eol = fault.end_of_life if fault is not None else None
        if verdict == "unknown":
            why = f": {reason}" if reason else ""
            out[name] = Advice(INSPECT, 0.0, f"inspect the actuator: its last window does not fit the fault model{why}")
        elif confirmed.get(name, 0) >= 3 or (eol is not None and eol.reached):
            at = f" ({fault.damage_pct:.1f} %)" if fault is not None and math.isfinite(fault.damage_pct) else ""
            out[name] = Advice(REPLACE_NOW, 0.0, f"{replace} now: {label} is at its last level{at}")
        elif eol is not None and eol.predicted and shows_growth(fault):
            within = max(eol.low_h - now_h, 0.0)
            out[name] = Advice(REPLACE_BY, within, f"{replace} within {operating_text(within)}, by "
                                                   f"{utc_text(calendar(eol.low_h))} (5 % risk of {label} reaching "
                                                   f"{eol.threshold_pct:g} % before)")
        else:
            out[name] = Advice(NONE, math.nan, f"no action for {label}")
    return out
