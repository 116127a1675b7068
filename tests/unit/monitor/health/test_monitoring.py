"""The monitor's decisions without ROS: current or late windows, the stale republication, its own
errors, and a clock that never started."""
import numpy as np

from ehafdi_monitor.core.diagnosis.diagnoser import WindowTraces
from ehafdi_monitor.core.health.monitoring import ActuatorMonitor, WindowInput
from ehafdi_monitor.core.health.status import OK, STALE, WARN
from ehafdi_monitor.core.prognosis.tracker import HealthTracker
from ehafdi_monitor.core.windows.windowing import features_of_window
from ehafdi_tools.offline import simulated_windows
from helpers.models import stub_diagnoser

WALL = 1.8e9     # a ROS clock reading


def windows(n=3):
    out = []
    for i, w in simulated_windows(np.full(n, 0.12), 0.0):
        out.append(WindowInput(i, True, "", features_of_window(w), WindowTraces.of_window(w),
                               WALL + 10.0 * i, WALL + 10.0 * i + 0.2))
    return out


def monitor():
    return ActuatorMonitor(stub_diagnoser(levels=(2, 0), nn7=(12.0, 0.0)), HealthTracker(), stale_timeout_s=3.0,
                           started_s=0.0)


def test_a_fresh_window_is_current_and_the_status_follows_its_confirmed_level():
    m = monitor()
    for k, w in enumerate(windows(3)):
        now = 100.0 + k
        a = m.receive(w, now_ros_s=w.window_end_s + 0.05, now_steady_s=now)
        assert a.current and abs(a.window_age_s - 0.05) < 1e-6 and a.diagnosis.clogging.level == 2
        assert a.prognosis["clogging"].diagnoses_used == k + 1
        report = m.health_report(now + 0.5)
        assert report.values["clogging_level"] == 2
        if k < 2:      # 3 of 5 windows confirm a level
            assert report.level == OK and report.values["clogging_confirmed_level"] == 0
            assert "clogging level 2 in this window, not yet confirmed (3 of 5 windows confirm)" in report.message
        else:
            assert report.level == WARN and report.message.startswith("clogging level 2")
            assert report.values["clogging_confirmed_level"] == 2 and "not yet confirmed" not in report.message
    assert m.health_report(106.0).level == STALE


def test_a_late_window_is_diagnosed_but_not_current_and_never_fresh():
    m = monitor()
    w = windows(1)[0]
    a = m.receive(w, now_ros_s=w.window_end_s + 4.6, now_steady_s=100.0)     # a 4.6 s stall upstream
    assert a is not None and not a.current and m.counters.windows_late == 1
    report = m.health_report(100.1)
    assert report.level == STALE and "windows arrive late (4.6 s old)" in report.message


def test_windows_ahead_of_the_clock_are_not_current_and_the_status_says_which_clock_is_off():
    m = monitor()
    w = windows(1)[0]
    a = m.receive(w, now_ros_s=w.window_end_s - 3.8, now_steady_s=100.0)     # a simulator at 4x, wall clock here
    assert a is not None and not a.current
    report = m.health_report(100.1)
    assert report.level == STALE and "stamped 3.8 s ahead" in report.message and "use_sim_time" in report.message
    ahead_within_skew = m.receive(windows(2)[1], now_ros_s=windows(2)[1].window_end_s - 0.2, now_steady_s=100.2)
    assert ahead_within_skew.current                       # another computer's clock, a little ahead


def test_the_stale_health_is_republished_once_as_not_current():
    m = monitor()
    w = windows(1)[0]
    m.receive(w, now_ros_s=w.window_end_s + 0.1, now_steady_s=100.0)
    assert m.health_to_republish(101.0) is None                   # still fresh
    stale = m.health_to_republish(104.0)
    assert stale is not None and not stale.current and stale.diagnosis is m.last.diagnosis
    assert m.health_to_republish(105.0) is None                   # once
    later = windows(2)[1]
    m.receive(later, now_ros_s=later.window_end_s + 0.1, now_steady_s=106.0)
    assert m.health_to_republish(110.0) is not None               # stale again after a fresh one


def test_errors_of_the_monitor_itself_raise_its_status_for_a_while():
    healthy = ActuatorMonitor(stub_diagnoser(nn1=0), HealthTracker(), started_s=0.0)
    healthy.receive(windows(1)[0]._replace(raw_features=np.full(7, np.nan)), WALL + 1, 100.0)   # refused: counted
    assert healthy.counters.windows_invalid == 1
    healthy.callback_error("window 7: ValueError: boom")
    report = healthy.health_report(101.0)
    assert report.level == STALE and "1 errors of the monitor itself" in report.message and "boom" in report.message
    assert "errors of the monitor" not in healthy.health_report(120.0).message


def test_without_a_running_clock_the_health_is_stale_and_says_why():
    m = monitor()
    w = windows(1)[0]
    a = m.receive(w, now_ros_s=0.0, now_steady_s=100.0)            # use_sim_time, no /clock yet
    assert not a.current and np.isnan(a.window_age_s)
    report = m.health_report(100.1, clock_running=False)
    assert report.level == STALE and "no clock" in report.message
    assert OK != report.level


def test_the_supply_pressure_reading_reaches_the_diagnosis_while_it_is_recent():
    m = monitor()
    m.supply_pressure_timeout_s = 1.0
    assert "not a pressure" in m.pressure_reading(float("nan"), 100.0)
    assert "not a pressure" in m.pressure_reading(-3.0, 100.0)
    assert m.counters.supply_pressure_refused == 2 and m.measured_supply_pressure(100.0) is None
    assert m.pressure_reading(21.0e6, 100.0) == ""
    w = windows(1)[0]
    a = m.receive(w, now_ros_s=w.window_end_s + 0.05, now_steady_s=100.5)
    assert a.diagnosis.supply_pressure_pa == 21.0e6
    assert m.health_report(100.6).values["supply_pressure"] == "measured 21.000 MPa"
    later = windows(2)[1]                                  # the transducer went quiet 2 s ago
    b = m.receive(later, now_ros_s=later.window_end_s + 0.05, now_steady_s=102.0)
    assert np.isnan(b.diagnosis.supply_pressure_pa)
    assert m.health_report(102.0).values["supply_pressure"].startswith("not measured")
