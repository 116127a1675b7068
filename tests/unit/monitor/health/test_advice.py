"""Advice per fault: inspect an unknown window, replace a part now at level 3, by the 5 % quantile
of the end of life on a growing trend, and nothing on a healthy one."""
import math

import pytest

from ehafdi_monitor.core.diagnosis.diagnoser import Diagnosis
from ehafdi_monitor.core.diagnosis.levels import FaultEstimate
from ehafdi_monitor.core.health.advice import INSPECT, NONE, REPLACE_BY, REPLACE_NOW, advise
from ehafdi_monitor.core.prognosis.tracker import HealthTracker
from ehafdi_monitor.core.prognosis.trend import PrognosisConfig

T0_H = 500_000.0      # hours of the ROS clock (2027)


def prognosis_of(clogging_pct_at, hours):
    tracker = HealthTracker(PrognosisConfig(end_of_life_pct=15.0))
    p = None
    for k, t in enumerate(hours):
        faults = [FaultEstimate.from_estimate(pct, sigma, 0, pct)
                  for pct, sigma in ((clogging_pct_at(t), 0.06), (0.5, 0.005))]
        p = tracker.record(Diagnosis("diagnosed", "", *faults), (T0_H + t) * 3600.0, k)
    return p


def test_a_growing_clogging_is_advised_a_filter_by_the_5_percent_quantile_of_its_end_of_life():
    p = prognosis_of(lambda t: 1.0 + 0.5 * t, range(12))
    advice = advise(p, p.t_h, {"clogging": 2, "gain_loss": 0})
    eol = p["clogging"].end_of_life
    a = advice["clogging"]
    assert a.action == REPLACE_BY and a.within_h == pytest.approx(eol.low_h - p.t_h)
    assert a.text.startswith("replace the first-stage filter within ") and ", by 20" in a.text
    assert advice["gain_loss"].action == NONE and math.isnan(advice["gain_loss"].within_h)
    assert advice["gain_loss"].text == "no action for gain loss"


def test_a_confirmed_last_level_is_advised_now_and_an_unknown_window_an_inspection():
    p = prognosis_of(lambda t: 16.0, range(5))
    now = advise(p, p.t_h, {"clogging": 3, "gain_loss": 0})["clogging"]
    assert now.action == REPLACE_NOW and now.within_h == 0.0
    assert now.text.startswith("replace the first-stage filter now: clogging is at its last level (16.0 %)")
    unknown = advise(p, p.t_h, {"clogging": 3}, "unknown", "residual 9 above the threshold 2")
    assert {a.action for a in unknown.values()} == {INSPECT}
    assert unknown["gain_loss"].text.endswith("does not fit the fault model: residual 9 above the threshold 2")


def test_before_any_prognosis_and_on_a_flat_trend_no_action():
    assert {a.action for a in advise(None, math.nan, {}).values()} == {NONE}
    p = prognosis_of(lambda t: 2.0, range(12))
    assert {a.action for a in advise(p, p.t_h, {"clogging": 0, "gain_loss": 0}).values()} == {NONE}
