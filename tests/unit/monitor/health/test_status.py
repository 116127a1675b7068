"""The status decisions of the nodes, with made-up counters and times (no clock, no ROS)."""
from ehafdi_monitor.core.health.status import ERROR, OK, STALE, WARN, RecentCounts, health_status, sensor_input_status


def _health(**overrides):
    arguments = dict(now_s=100.0, started_s=0.0, last_diagnosis_s=99.0, last_features_s=99.0,
                     stale_timeout_s=3.0, windows_invalid=0, windows_outside_envelope=0,
                     faults={"clogging": (0, 1.0), "gain loss": (0, 0.5)}, consistent=True, values={"k": 1})
    arguments.update(overrides)
    return health_status(**arguments)


def test_health_levels_follow_the_worst_fault():
    assert _health().level == OK and _health().message == "healthy"
    warn = _health(faults={"clogging": (2, 12.0), "gain loss": (1, 6.0)})
    assert warn.level == WARN and warn.message == "clogging level 2 (12.0 %), gain loss level 1 (6.0 %)"
    assert _health(faults={"clogging": (0, 0.0), "gain loss": (3, 21.0)}).level == ERROR
    assert "names other levels" in _health(consistent=False).message
    assert _health().values == {"k": 1}


def test_health_is_stale_before_the_first_and_after_the_timeout():
    never = _health(last_diagnosis_s=None, last_features_s=None, faults=None)
    assert never.level == STALE and "no valid diagnosis yet (100.0 s" in never.message
    assert "no features received" in never.message
    late = _health(last_diagnosis_s=96.5, windows_invalid=4)
    assert late.level == STALE and "for 3.5 s (timeout 3 s)" in late.message and "4 invalid" in late.message
    assert _health(last_diagnosis_s=97.5).level == OK


def test_sensor_input_stale_warn_ok():
    base = dict(now_s=10.0, started_s=0.0, input_timeout_s=1.0, memory_s=5.0, values={})
    assert sensor_input_status(last_block_s=None, recent_problems={}, **base).level == STALE
    assert sensor_input_status(last_block_s=8.5, recent_problems={}, **base).level == STALE
    warn = sensor_input_status(last_block_s=9.9, recent_problems={"gaps": 2}, **base)
    assert warn.level == WARN and "gaps +2" in warn.message
    assert sensor_input_status(last_block_s=9.9, recent_problems={}, **base).level == OK


def test_recent_counts_forget_problems_after_the_memory():
    recent = RecentCounts(5.0, 0.0, {"gaps": 0, "nan": 0})
    assert recent.update(1.0, {"gaps": 0, "nan": 0}) == {}
    assert recent.update(2.0, {"gaps": 3, "nan": 0}) == {"gaps": 3}
    assert recent.update(6.5, {"gaps": 3, "nan": 1}) == {"gaps": 3, "nan": 1}
    assert recent.update(8.0, {"gaps": 3, "nan": 1}) == {"nan": 1}
    assert recent.update(12.0, {"gaps": 3, "nan": 1}) == {}


def test_prognosis_status_warns_inside_the_horizon_and_errs_without_a_store():
    from types import SimpleNamespace

    from ehafdi_monitor.core.health.status import prognosis_status

    def fault(time_h, low_h, reached=False):
        eol = SimpleNamespace(threshold_pct=15.0, reached=reached, predicted=time_h is not None,
                              time_h=time_h, low_h=low_h)
        # a fault that is there and grows (test_an_end_of_life_is_warned_of_only_on_evidence_of_growth)
        return SimpleNamespace(end_of_life=eol, damage_pct=10.0, damage_sigma_pct=0.06, rate_pct_per_h=0.2,
                               rate_sigma_pct_per_h=0.01)

    p = SimpleNamespace(faults={"clogging": fault(130.0, 112.0), "gain_loss": fault(None, None)})
    common = dict(now_h=100.0, history="h.sqlite", store_error="", values={"k": 2})
    assert prognosis_status(prognosis=p, warn_horizon_h=10.0, **common).level == OK
    warn = prognosis_status(prognosis=p, warn_horizon_h=24.0, **common)
    # operating hours from now, and the date in UTC (without a calendar the times are the clock's
    # hours: 112 h is 1970-01-05 16:00)
    assert warn.level == WARN and ("clogging may reach 15 % within 12 operating hours, by 1970-01-05T16:00Z "
                                   "(median 30 operating hours)") in warn.message
    # a unit in use half the time: 12 operating hours are 24 hours of the calendar
    half = prognosis_status(prognosis=p, warn_horizon_h=24.0, calendar=lambda t_h: 100.0 + (t_h - 100.0) / 0.5,
                            **common)
    assert "within 12 operating hours, by 1970-01-06T04:00Z" in half.message
    reached = SimpleNamespace(faults={"clogging": fault(None, None, reached=True)})
    assert "has reached its end of life" in prognosis_status(prognosis=reached, warn_horizon_h=1.0, **common).message
    assert prognosis_status(prognosis=None, warn_horizon_h=1.0, **common).level == OK
    broken = prognosis_status(prognosis=p, warn_horizon_h=1.0, **{**common, "store_error": "locked"})
    assert broken.level == ERROR and "locked" in broken.message and broken.values == {"k": 2}


def test_durations_read_in_the_unit_a_maintainer_uses():
    from ehafdi_monitor.core.health.status import duration_text, operating_text, utc_text

    assert [duration_text(h) for h in (0.000554, 0.2, 5.2, 75.0, -1.0)] == ["1.99 s", "12 min", "5.2 h",
                                                                           "3.12 days", "0 s"]
    assert [operating_text(h) for h in (0.000554, 0.2, 112.0)] == ["1.99 operating seconds", "12 operating minutes",
                                                                   "112 operating hours"]
    assert utc_text(499453.3) == "2026-12-23T13:18Z" and utc_text(1e300) == "a date out of range"


def _prognosis(damage_pct, damage_sigma_pct, rate_pct_per_h, rate_sigma_pct_per_h, low_h=0.06):
    """One fault's trend whose end of life is predicted low_h from now (5 % bound)."""
    from types import SimpleNamespace

    eol = SimpleNamespace(reached=False, predicted=True, low_h=10.0 + low_h, time_h=10.5, threshold_pct=15.0)
    fault = SimpleNamespace(damage_pct=damage_pct, damage_sigma_pct=damage_sigma_pct, rate_pct_per_h=rate_pct_per_h,
                            rate_sigma_pct_per_h=rate_sigma_pct_per_h, end_of_life=eol)
    return SimpleNamespace(t_h=10.0, faults={"gain_loss": fault})


def test_an_end_of_life_is_warned_of_only_on_evidence_of_growth():
    from ehafdi_monitor.core.health.status import prognosis_status

    def level(p):
        return prognosis_status(prognosis=p, now_h=10.0, warn_horizon_h=24.0, history="x", store_error="",
                                values={}).level

    # a healthy actuator's estimate after its noise went from none to the paper's: 0.002 +- 0.0008 %
    assert level(_prognosis(0.002, 0.0008, 5.0, 1.0)) == OK
    # significant damage that does not grow significantly: no warning either
    assert level(_prognosis(8.0, 0.06, 0.05, 0.05)) == OK
    # a fault that is there and grows: warned of
    assert level(_prognosis(8.0, 0.06, 0.5, 0.05)) == WARN
