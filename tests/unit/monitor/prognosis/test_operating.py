"""The operating clock: a parked unit does not age, and the calendar follows the recent utilisation."""
import math

import pytest
from test_tracker import diagnosis

from ehafdi_monitor.core.prognosis.operating import OperatingClock
from ehafdi_monitor.core.prognosis.tracker import HealthTracker

HOUR, DAY = 3600.0, 86400.0


def test_windows_in_service_count_in_full_and_a_parked_week_counts_one_gap():
    clock = OperatingClock(max_gap_s=600.0)
    assert clock.advance(1000.0) == pytest.approx(1000.0 / HOUR)         # anchored at the first window's clock
    for k in range(1, 61):                                                # an hour of windows a minute apart
        clock.advance(1000.0 + 60.0 * k)
    assert clock.total_h == pytest.approx(1.0)
    clock.advance(1000.0 + 3600.0 + 7 * DAY)                              # parked for a week
    assert clock.total_h == pytest.approx(1.0 + 600.0 / HOUR)
    assert clock.operating_h == pytest.approx(1000.0 / HOUR + clock.total_h)


def test_the_calendar_date_follows_the_recent_utilisation():
    clock = OperatingClock(max_gap_s=600.0, utilisation_span_h=48.0)
    t = 0.0
    for day in range(4):                                  # 6 h a day in use, windows every 5 min
        for k in range(72):
            clock.advance(t + 300.0 * k)
        t += DAY
    assert clock.utilisation() == pytest.approx(0.25, abs=0.02)
    # 12 operating hours ahead are about 48 hours of the calendar
    assert clock.clock_at(clock.operating_h + 12.0) - clock.clock_h == pytest.approx(48.0, rel=0.1)
    assert math.isnan(clock.clock_at(None)) and math.isnan(OperatingClock().clock_at(1.0))


def test_a_clock_that_went_back_anchors_again():
    clock = OperatingClock()
    clock.advance(50 * HOUR)
    clock.advance(50 * HOUR + 60.0)
    assert clock.advance(10.0) == pytest.approx(10.0 / HOUR)     # a restarted simulation
    with pytest.raises(ValueError):
        OperatingClock(max_gap_s=0.0)


def test_a_parked_week_does_not_age_the_trend_and_the_history_keeps_the_operating_time(tmp_path):
    """A clogging that grows 0.5 %/h of operation: the unit works 20 h, is parked a week, works 20 h
    more. The trend's rate is the operating rate, not a seventh of it, and the operating time goes
    on over a restart from the stored rows."""
    tracker = HealthTracker.for_actuator("eha", tmp_path, unit_serial="SN-1", operating_gap_s=1800.0)
    operating, index = 0.0, 0
    for block_start in (0.0, 20 * HOUR + 7 * DAY):
        for k in range(40):                                  # a window every half hour
            tracker.record(diagnosis(1.0 + 0.5 * operating, 2.0), block_start + k * 1800.0, index)
            operating += 0.5
            index += 1
    p = tracker.prognoser.prognosis()["clogging"]
    assert p.rate_pct_per_h == pytest.approx(0.5, rel=0.05)
    assert tracker.clock.total_h == pytest.approx(19.5 + 0.5 + 19.5)   # the parked week: one gap of 0.5 h
    last_operating = tracker.clock.operating_h
    tracker.close()
    again = HealthTracker.for_actuator("eha", tmp_path, unit_serial="SN-1", operating_gap_s=1800.0)
    try:
        assert again.clock.operating_h == pytest.approx(last_operating)
        resumed = again.prognoser.prognosis()["clogging"]
        assert resumed.rate_pct_per_h == pytest.approx(p.rate_pct_per_h, rel=1e-6)
        assert [r.operating_h for r in again.store.rows()][-1] == pytest.approx(last_operating)
    finally:
        again.close()
