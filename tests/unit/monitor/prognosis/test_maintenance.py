"""Maintenance actions: the requests refused, the trends each restarts, kept over a restart; a
new model file starts new trends too; and the monitor's handling of a replaced unit or servovalve."""
import re

import pytest
from test_tracker import diagnosis

from ehafdi_common.contract import UNIT_SERIAL_PATTERN
from ehafdi_monitor.core.health.monitoring import ActuatorMonitor
from ehafdi_monitor.core.prognosis.maintenance import ACTIONS, SERIAL_PATTERN, faults_reset_by, maintenance
from ehafdi_monitor.core.prognosis.tracker import HealthTracker
from helpers.models import stub_diagnoser


def test_every_action_detail_names_the_faults_it_restarts():
    for code, action in enumerate(ACTIONS):
        m = maintenance(code, "note: with a colon", "SN-2" if action == "unit_replaced" else "", "SN-1")
        assert m.action == action and faults_reset_by(m.detail()) == m.faults_reset
    assert maintenance(0).faults_reset == ("clogging",) and maintenance(1).faults_reset == ("gain_loss",)
    assert maintenance(2).faults_reset == ("clogging", "gain_loss") and maintenance(2).recommission
    assert maintenance(4).faults_reset == () and faults_reset_by("commissioned by service") == ()
    assert maintenance(3, "", "SN-2", "SN-1").detail() == "unit replaced by SN-2"


@pytest.mark.parametrize("code, note, serial, why", [
    (5, "", "", "action 5: one of 0 filter_replaced"), (-1, "", "", "action -1"), (True, "", "", "action True"),
    (3, "", "", "needs the new unit's serial"), (3, "", "SN-1", "the unit on the actuator now"),
    (3, "", "bad serial!", "needs the new unit's serial"), (0, "", "SN-2", "for unit_replaced only"),
    (4, "x" * 1001, "", "at most 1000")])
def test_a_request_that_makes_no_action_is_refused_with_its_reason(code, note, serial, why):
    with pytest.raises(ValueError, match=re.escape(why)):
        maintenance(code, note, serial, "SN-1")


def test_the_new_serial_is_checked_as_the_unit_serial_parameter_is():
    assert UNIT_SERIAL_PATTERN == f"(|{SERIAL_PATTERN})"


def grown(tracker, hours, start=0):
    for k, t in enumerate(hours):
        p = tracker.record(diagnosis(1.0 + 0.5 * t, 2.0 + 0.1 * t), t * 3600.0, start + k, model_id="m1")
    return p


def tracker_of(tmp_path):
    return HealthTracker.for_actuator("eha", tmp_path, unit_serial="SN-1")


def after_a_restart(tracker, tmp_path, hour):
    """The tracker closed and opened again on its store, then one diagnosis at that hour: its prognosis."""
    tracker.close()
    again = tracker_of(tmp_path)
    try:
        return grown(again, [hour], start=hour)
    finally:
        again.close()


def test_a_replaced_filter_restarts_the_clogging_trend_only_and_a_restart_keeps_it_so(tmp_path):
    tracker = tracker_of(tmp_path)
    before = grown(tracker, range(10))
    assert before["clogging"].diagnoses_used == 10
    tracker.new_segments(maintenance(0).faults_reset, "maintenance", maintenance(0, "filter P/N 77").detail(),
                         9.5 * 3600.0)
    after = grown(tracker, [10, 11, 12], start=10)
    assert after["clogging"].diagnoses_used == 3 and after["clogging"].segment == before["clogging"].segment + 1
    assert after["clogging"].segment_start_h == pytest.approx(10.0)   # the next diagnosis's operating time
    assert after["gain_loss"].diagnoses_used == 13 and after["gain_loss"].segment == before["gain_loss"].segment
    events = [(e.kind, e.detail) for e in tracker.store.events("SN-1")]
    assert ("maintenance", "filter replaced: filter P/N 77") in events
    p = after_a_restart(tracker, tmp_path, 13)
    assert (p["clogging"].diagnoses_used, p["gain_loss"].diagnoses_used) == (4, 14)


def test_a_restart_right_after_the_maintenance_does_not_resume_the_old_trend(tmp_path):
    tracker = tracker_of(tmp_path)
    grown(tracker, range(10))
    tracker.new_segments(("gain_loss",), "maintenance", maintenance(1).detail(), 9.5 * 3600.0)
    p = after_a_restart(tracker, tmp_path, 10)
    assert (p["clogging"].diagnoses_used, p["gain_loss"].diagnoses_used) == (11, 1)


def test_diagnoses_of_another_model_file_start_new_trends(tmp_path):
    tracker = HealthTracker.for_actuator("eha", tmp_path, unit_serial="SN-1")
    grown(tracker, range(10))
    p = tracker.record(diagnosis(6.0, 3.0), 10 * 3600.0, 10, model_id="m2")
    assert p["clogging"].diagnoses_used == 1 and p["gain_loss"].diagnoses_used == 1
    assert ("model_changed", "m1 to m2") in [(e.kind, e.detail) for e in tracker.store.events("SN-1")]
    tracker.close()
    again = HealthTracker.for_actuator("eha", tmp_path, unit_serial="SN-1")
    assert again.resumed == 1 and again.model_id == "m2"
    again.close()


def monitor(tmp_path, serial="SN-1"):
    tracker = HealthTracker.for_actuator("eha", tmp_path, unit_serial=serial)
    return ActuatorMonitor(stub_diagnoser(levels=(1, 0), nn7=(6.0, 0.0)), tracker, unit_serial=serial)


def test_a_replaced_unit_is_a_new_unit_to_commission_and_a_servovalve_is_commissioned_again(tmp_path):
    m = monitor(tmp_path)
    assert m.unit.commissioning            # a serial never seen
    line = m.record_maintenance(3, "after bird strike", "SN-9", now_ros_s=3600.0)
    assert "unit replaced by SN-9: after bird strike recorded for unit SN-1" in line
    assert m.unit.serial == "SN-9" and m.tracker.unit_serial == "SN-9" and m.unit.commissioning
    assert [e.kind for e in m.tracker.store.events("SN-1")][-2:] == ["maintenance", "commissioning_cancelled"]
    line = m.record_maintenance(2, "", "", now_ros_s=7200.0)
    assert "new trend for clogging and gain loss" in line and "commissioning of unit SN-9" in line
    with pytest.raises(ValueError):
        m.record_maintenance(3, "", "SN-9")
    kinds = [e.kind for e in m.tracker.store.events("SN-9")]
    assert kinds.count("maintenance") == 1          # the refused request recorded nothing
    m.tracker.close()


def test_each_change_of_advice_is_an_event_the_export_shows(tmp_path):
    """A clogging growing 0.5 %/h: the advice turns from no action to a replacement within a time
    once the trend shows growth, and that change, not every forecast, is stored as an event."""
    import numpy as np

    from ehafdi_monitor.core.health.monitoring import Assessment, WindowInput
    from ehafdi_monitor.tools.history import main as history_main

    m = monitor(tmp_path)
    for k in range(12):
        window = WindowInput(k, True, "", np.zeros(1), None, k * 3600.0, k * 3600.0 + 1.0)
        m.last = Assessment(diagnosis(2.0 + 0.5 * k, 0.0), window, 0.0, True, confirmed={"clogging": 1})
        m.track(m.last)
    advice = [e.detail for e in m.tracker.store.events("SN-1") if e.kind == "advice"]
    assert len(advice) == 1 and advice[0].startswith("clogging: replace the first-stage filter within ")
    assert "operating hours, by 1970-01-0" in advice[0]
    m.tracker.close()
    out = tmp_path / "events.csv"
    assert history_main(["--actuator", "eha", "--dir", str(tmp_path), "--events", "--out", str(out)]) == 0
    assert "clogging: replace the first-stage filter within" in out.read_text()
