"""Commissioning through ROS: by the ~/commission service, its progress on /diagnostics and in Health,
the faults read as changes since the baseline, the baseline resumed after a restart, and a new
serial on the same actuator uncommissioned."""
import numpy as np
import pytest

from helpers.models import usable_model_path
from helpers.monitor import Harness, features_message
from helpers.ros import spin_until, status_values

WINDOWS = 5                      # commissioning windows of these tests (the default is 20)
UNIT_SEED = 77                   # one unit drawn from the shipped tolerance table
PAPER_NOISE = dict(noise_jack_m=10e-6, noise_spool_m=1e-6)


@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    return usable_model_path(tmp_path_factory.mktemp("model"))


@pytest.fixture(scope="module")
def unit_windows():
    """(raw features, window) of one unit within tolerance: WINDOWS + 3 healthy step tests, then
    three with clogging 8 % and gain loss 4 % since."""
    from ehafdi_monitor.core.windows.windowing import features_of_window
    from ehafdi_physics.tolerances import ToleranceTable
    from ehafdi_tools.offline import simulated_windows

    changes = ToleranceTable.load().draw(UNIT_SEED)
    n_healthy, n_faulted = WINDOWS + 3, 3
    n = n_healthy + n_faulted
    clogging = np.r_[np.zeros(n_healthy), np.full(n_faulted, 0.08)]
    gain_loss = np.r_[np.zeros(n_healthy), np.full(n_faulted, 0.04)]
    out = simulated_windows(clogging, gain_loss, seed=np.arange(n) + 5000,
                            changes={k: np.full(n, v) for k, v in changes.items()}, **PAPER_NOISE)
    items = [(features_of_window(w), w) for _, w in out]
    return items[:n_healthy], items[n_healthy:]


def feed(harness, items, first_index):
    """Send windows one at a time and return the Health of each."""
    got = []
    for k, item in enumerate(items):
        index = first_index + k
        harness.send(features_message(item, index))
        assert spin_until(harness.executor, lambda: harness.health and harness.health[-1].window_index == index)
        got.append(harness.health[-1])
    return got


def commission(harness):
    """Call ~/commission and return its response."""
    from std_srvs.srv import Trigger
    client = harness.tester.create_client(Trigger, "/eha/monitor_node/commission")
    assert spin_until(harness.executor, client.service_is_ready)
    future = client.call_async(Trigger.Request())
    assert spin_until(harness.executor, future.done)
    return future.result()


def unit_status(harness):
    harness.diagnostics.clear()
    assert spin_until(harness.executor, lambda: harness.last_status() is not None, timeout_s=5.0)
    return harness.last_status()


def test_commission_by_service_then_faults_since_the_baseline_and_a_restart_resumes_it(
        ros_context, model_path, unit_windows, tmp_path):
    healthy, faulted = unit_windows
    h = Harness(ros_context, model_path, history_dir=str(tmp_path), unit_serial="SN-77", auto_commission=False,
                commission_windows=WINDOWS)
    try:
        first = feed(h, healthy[:1], 0)[0]
        assert first.unit_serial == "SN-77" and not first.commissioned
        assert (first.commissioning_windows_done, first.commissioning_windows_needed) == (0, 0)
        assert first.commissioned_since.sec == 0
        assert "not commissioned" in status_values(unit_status(h))["unit"]

        response = commission(h)
        assert response.success and "commissioning of unit SN-77 started" in response.message
        during = feed(h, healthy[1:1 + WINDOWS], 1)
        assert [m.commissioning_windows_done for m in during] == [1, 2, 3, 4, 5]
        assert [m.commissioning_windows_needed for m in during] == [WINDOWS] * 5
        assert not any(m.commissioned or m.commissioned_since.sec for m in during)   # each against the prior
        status = unit_status(h)
        assert status_values(status)["unit"].startswith("commissioned since 20") and "commissioning" not in status.message

        after = feed(h, healthy[1 + WINDOWS:], 10) + feed(h, faulted, 20)
        assert all(m.commissioned and m.verdict == m.VERDICT_DIAGNOSED for m in after)
        assert after[0].commissioned_since.sec > 0 and after[0].commissioning_windows_needed == 0
        for m in after[-len(faulted):]:      # the change since commissioning, within its own interval
            assert m.clogging.ci95_low_pct <= 8.0 <= m.clogging.ci95_high_pct or abs(m.clogging.magnitude_pct - 8) < 0.2
            assert abs(m.gain_loss.magnitude_pct - 4.0) < 0.1 and (m.clogging.level, m.gain_loss.level) == (1, 0)
        since = after[0].commissioned_since
    finally:
        h.close()

    restarted = Harness(ros_context, model_path, history_dir=str(tmp_path), unit_serial="SN-77",
                        commission_windows=WINDOWS)
    try:
        again = feed(restarted, faulted[:1], 30)[0]
        assert again.commissioned and again.commissioned_since == since       # the stored baseline, not a new one
        assert (again.clogging.level, again.gain_loss.level) == (1, 0)
    finally:
        restarted.close()

    other = Harness(ros_context, model_path, history_dir=str(tmp_path), unit_serial="SN-78",
                    commission_windows=WINDOWS)
    try:
        new_unit = feed(other, healthy[:1], 40)[0]
        assert new_unit.unit_serial == "SN-78" and not new_unit.commissioned
        assert (new_unit.commissioning_windows_done, new_unit.commissioning_windows_needed) == (1, WINDOWS)
        assert "commissioning 1/5" in unit_status(other).message
    finally:
        other.close()


def test_a_new_serial_set_at_run_time_is_a_new_unit(ros_context, model_path, unit_windows, tmp_path):
    from rclpy.parameter import Parameter
    healthy, _ = unit_windows
    h = Harness(ros_context, model_path, history_dir=str(tmp_path), unit_serial="SN-1",
                commission_windows=WINDOWS)
    try:
        feed(h, healthy[:WINDOWS], 0)
        assert feed(h, healthy[WINDOWS:WINDOWS + 1], WINDOWS)[0].commissioned
        assert h.monitor.set_parameters([Parameter("unit_serial", value="SN-2")])[0].successful
        replaced = feed(h, healthy[:1], 50)[0]
        assert replaced.unit_serial == "SN-2" and not replaced.commissioned and replaced.commissioning_windows_done == 1
        refused = h.monitor.set_parameters([Parameter("unit_serial", value="bad serial\n")])[0]
        assert not refused.successful and "unit_serial must match" in refused.reason
        assert h.monitor.set_parameters([Parameter("unit_serial", value="SN-1")])[0].successful
        back = feed(h, healthy[:1], 60)[0]
        assert back.unit_serial == "SN-1" and back.commissioned                # its baseline is kept by serial
    finally:
        h.close()


def record_maintenance(harness, action, note="", new_unit_serial=""):
    """Call ~/record_maintenance and return its response."""
    from ehafdi_msgs.srv import RecordMaintenance
    client = harness.tester.create_client(RecordMaintenance, "/eha/monitor_node/record_maintenance")
    assert spin_until(harness.executor, client.service_is_ready)
    future = client.call_async(RecordMaintenance.Request(action=action, note=note, new_unit_serial=new_unit_serial))
    assert spin_until(harness.executor, future.done)
    return future.result()


def test_maintenance_by_service_starts_a_new_trend_and_a_replaced_unit_is_a_new_one(
        ros_context, model_path, unit_windows, tmp_path):
    from ehafdi_common.contract import PROGNOSIS_QOS
    from ehafdi_monitor.core.prognosis.history import HistoryStore
    from ehafdi_msgs.msg import Prognosis
    from ehafdi_msgs.srv import RecordMaintenance

    healthy, _ = unit_windows
    h = Harness(ros_context, model_path, history_dir=str(tmp_path), unit_serial="SN-5", auto_commission=False,
                prognosis_period_s=0.0)
    prognoses = []
    h.tester.create_subscription(Prognosis, "prognosis", prognoses.append, PROGNOSIS_QOS)
    try:
        feed(h, healthy[:3], 0)
        assert spin_until(h.executor, lambda: prognoses and prognoses[-1].clogging.diagnoses_used == 3)
        before = prognoses[-1]
        assert before.clogging.advice == "no action for clogging" and before.gain_loss.advice == "no action for gain loss"
        assert before.clogging.advice_within_h != before.clogging.advice_within_h      # NaN: no deadline
        assert status_values(h.monitor.prognosis_status())["clogging_advice"] == "no action for clogging"
        done = record_maintenance(h, RecordMaintenance.Request.FILTER_REPLACED, "filter P/N 77")
        assert done.success and "filter replaced: filter P/N 77 recorded for unit SN-5" in done.message
        assert "new trend for clogging" in done.message
        feed(h, healthy[3:4], 3)
        assert spin_until(h.executor, lambda: prognoses[-1].clogging.diagnoses_used == 1)
        assert prognoses[-1].clogging.segment == before.clogging.segment + 1
        assert prognoses[-1].gain_loss.diagnoses_used == 4 and prognoses[-1].gain_loss.segment == before.gain_loss.segment

        refused = record_maintenance(h, 9)
        assert not refused.success and "action 9" in refused.message
        refused = record_maintenance(h, RecordMaintenance.Request.UNIT_REPLACED)
        assert not refused.success and "needs the new unit's serial" in refused.message

        replaced = record_maintenance(h, RecordMaintenance.Request.UNIT_REPLACED, "", "SN-6")
        assert replaced.success and "unit SN-6" in replaced.message
        new_unit = feed(h, healthy[:1], 10)[0]
        assert new_unit.unit_serial == "SN-6" and not new_unit.commissioned
        assert h.monitor.monitor.counters.callback_errors == 0
    finally:
        h.close()
    with HistoryStore.for_actuator("eha", str(tmp_path), readonly=True) as store:
        details = [e.detail for e in store.events("SN-5") if e.kind == "maintenance"]
    assert details == ["filter replaced: filter P/N 77", "unit replaced by SN-6"]
