"""Monitor node: health from features, latched state, diagnostics levels, the prognosis and its history,
refusal of a bad model."""
import re
import time

import numpy as np
import pytest

from helpers.models import usable_model_path
from helpers.monitor import Harness, features_message
from helpers.ros import TIMEOUT_S, spin_until, status_values

# (clogging %, gain loss %) -> (clogging level, gain-loss level): Tables I and II of the paper
CASES = [((0, 0), (0, 0)), ((12, 0), (2, 0)), ((0, 21), (0, 3)), ((4, 2), (0, 0)),
         ((7, 14), (1, 2)), ((17, 7), (3, 1))]


@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    return usable_model_path(tmp_path_factory.mktemp("model"))


@pytest.fixture(scope="module")
def table_windows():
    """(raw features, window) of the CASES from the offline pipeline (the same path as ehafdi-eval)."""
    from ehafdi_monitor.core.windows.windowing import features_of_window
    from ehafdi_tools.offline import simulated_windows
    faults = np.array([case for case, _ in CASES], dtype=float) / 100
    return [(features_of_window(w), w) for _, w in simulated_windows(faults[:, 0], faults[:, 1])]


def invalid_message(index, reason):
    from ehafdi_msgs.msg import StepFeatures
    return StepFeatures(window_index=index, step_amplitude_m=0.01, direction=1, valid=False, invalid_reason=reason)


@pytest.fixture
def harness(ros_context, model_path):
    """A monitor whose /diagnostics follows every window (confirmation 1 of 1): these tests check
    how a diagnosis is published; the confirmation has its own test below."""
    h = Harness(ros_context, model_path, confirmation_windows=1, confirmation_votes=1)
    yield h
    h.close()


def test_a_level_is_alarmed_once_confirmed_and_health_gives_both(ros_context, model_path, table_windows):
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.parameter import Parameter

    h = Harness(ros_context, model_path)      # the default: 3 of 5 windows confirm
    try:
        levels = []
        for index in range(3):                # clogging 17 %, gain loss 7 %: levels 3 and 1
            h.send(features_message(table_windows[5], index))
            assert spin_until(h.executor, lambda: h.health and h.health[-1].window_index == index
                              and (st := h.last_status()) and status_values(st).get("window_index") == str(index))
            health, status = h.health[-1], h.last_status()
            assert (health.clogging.level, health.gain_loss.level) == (3, 1)
            levels.append((health.clogging.confirmed_level, health.gain_loss.confirmed_level, status.level))
            assert status_values(status)["clogging_confirmed_level"] == str(levels[-1][0])
        assert levels == [(0, 0, DiagnosticStatus.OK), (0, 0, DiagnosticStatus.OK), (3, 1, DiagnosticStatus.ERROR)]
        assert "not yet confirmed" not in h.last_status().message
        refused = h.monitor.set_parameters([Parameter("confirmation_votes", value=6)])[0]
        assert not refused.successful and "confirmation_votes <= confirmation_windows" in refused.reason
        assert h.monitor.set_parameters([Parameter("confirmation_windows", value=9),
                                         Parameter("confirmation_votes", value=6)])[0].successful
        assert (h.monitor.monitor.confirmation.windows, h.monitor.monitor.confirmation.votes) == (9, 6)
    finally:
        h.close()


def test_health_levels_and_diagnostics_for_table_cases(harness, table_windows, model_path):
    from diagnostic_msgs.msg import DiagnosticStatus

    from ehafdi_monitor.core.cascade.cascade import TOPOLOGIES
    from ehafdi_monitor.core.diagnosis.diagnoser import Diagnoser, WindowTraces

    diagnoser = Diagnoser.from_file(model_path)
    for index, ((case, (clogging_level, gain_loss_level)), item) in enumerate(zip(CASES, table_windows)):
        harness.send(features_message(item, index))
        assert spin_until(harness.executor, lambda: harness.health and harness.health[-1].window_index == index
                          and (s := harness.last_status()) and status_values(s).get("window_index") == str(index))
        health = harness.health[-1]
        assert health.verdict == health.VERDICT_DIAGNOSED and health.reason == ""
        assert (health.clogging.level, health.gain_loss.level) == (clogging_level, gain_loss_level), case
        assert health.clogging.magnitude_pct == pytest.approx(case[0], abs=0.05), case
        assert health.gain_loss.magnitude_pct == pytest.approx(case[1], abs=0.05), case
        # through ROS exactly as offline
        d = diagnoser.diagnose(item[0], WindowTraces.of_window(item[1]))
        for got, want in ((health.clogging, d.clogging), (health.gain_loss, d.gain_loss)):
            assert got.magnitude_pct == pytest.approx(want.magnitude_pct, abs=1e-9)
            assert got.sigma_pct == pytest.approx(want.sigma_pct, rel=1e-9)
            assert (got.ci95_low_pct, got.ci95_high_pct) == pytest.approx((want.ci95_low_pct, want.ci95_high_pct))
            assert list(got.level_probability) == pytest.approx(list(want.level_probabilities))
            assert got.paper_level == want.paper_level
            assert got.ci95_low_pct <= got.magnitude_pct <= got.ci95_high_pct
        assert TOPOLOGIES[health.topology] == d.topology and health.consistent == d.consistent
        assert (TOPOLOGIES[health.topology] == "combined") == (min(case) > 0), case
        assert health.model_id == diagnoser.model_id
        assert health.current and 0.0 < health.window_age_s < 2.0
        assert health.window_end.sec * 10**9 + health.window_end.nanosec - (
            health.window_start.sec * 10**9 + health.window_start.nanosec) == 200_000_000

        status = harness.last_status()
        worst = max(clogging_level, gain_loss_level)
        expected = (DiagnosticStatus.OK if worst == 0 else
                    DiagnosticStatus.ERROR if worst == 3 else DiagnosticStatus.WARN)
        assert status.level == expected, (case, status.message)
        assert status.hardware_id == "eha"
        values = status_values(status)
        assert values["clogging_level"] == str(clogging_level)
        assert values["gain_loss_level"] == str(gain_loss_level)
        assert float(values["clogging_magnitude_pct"]) == pytest.approx(health.clogging.magnitude_pct, abs=1e-3)
        assert float(values["clogging_sigma_pct"]) == pytest.approx(health.clogging.sigma_pct, rel=1e-3)
        assert len(values["gain_loss_level_probability"].split()) == 4
        assert values["verdict"] == "diagnosed"
        assert values["topology"] == TOPOLOGIES[health.topology]
        assert values["model_id"] == diagnoser.model_id
        assert values["windows_diagnosed"] == str(index + 1)
        assert float(values["diagnose_ms"]) > 0.0          # its speed is measured by ehafdi-bench


def test_invalid_and_out_of_envelope_windows_never_change_the_health(harness, table_windows):
    from diagnostic_msgs.msg import DiagnosticStatus

    harness.send(features_message(table_windows[1], 0))      # clogging 12 %: level 2
    assert spin_until(harness.executor, lambda: harness.health)
    before = harness.health[-1]
    nan = np.full(7, np.nan)
    harness.send(invalid_message(1, "jack never reaches 50 % of the step"))
    harness.send(features_message(table_windows[2], 2, step_m=0.02))              # outside the envelope
    harness.send(features_message(table_windows[2], 3, step_m=-0.005))
    harness.send(features_message((nan, table_windows[2][1]), 4, valid=True))      # valid but NaN: invalid
    assert spin_until(harness.executor, lambda: harness.monitor.monitor.counters.windows_received == 5)
    spin_until(harness.executor, lambda: False, timeout_s=0.2)
    assert harness.health == [before]
    assert harness.monitor.monitor.last.window.window_index == 0
    assert (harness.monitor.monitor.counters.windows_invalid, harness.monitor.monitor.counters.windows_outside_envelope) == (2, 2)
    status = harness.monitor.status()
    values = status_values(status)
    assert status.level == DiagnosticStatus.WARN       # still the clogging level 2 of window 0
    assert values["window_index"] == "0"
    assert values["windows_invalid"] == "2" and values["windows_outside_envelope"] == "2"
    assert values["last_invalid_reason"] == "window 4: features missing or not finite"
    assert "step of -0.005 m" in values["last_outside_envelope"]
    assert harness.monitor.monitor.counters.callback_errors == 0


def test_a_late_subscriber_gets_the_last_health(harness, table_windows, ros_domain_id):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from ehafdi_common.contract import HEALTH_QOS
    from ehafdi_msgs.msg import Health

    for index in (0, 1, 2):
        harness.send(features_message(table_windows[index], index))
    assert spin_until(harness.executor, lambda: harness.monitor.monitor.counters.windows_diagnosed == 3)

    late_context = Context()
    rclpy.init(context=late_context, domain_id=ros_domain_id)
    late_executor = SingleThreadedExecutor(context=late_context)
    late_node = Node("late_health_listener", namespace="eha", context=late_context)
    late_executor.add_node(late_node)
    try:
        received = []
        late_node.create_subscription(Health, "health", received.append, HEALTH_QOS)
        deadline = time.monotonic() + TIMEOUT_S
        while not received and time.monotonic() < deadline:
            harness.executor.spin_once(timeout_sec=0.02)
            late_executor.spin_once(timeout_sec=0.02)
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            late_executor.spin_once(timeout_sec=0.02)
        assert [m.window_index for m in received] == [2]
        assert received[0].gain_loss.level == 3
    finally:
        late_executor.shutdown()
        late_node.destroy_node()
        late_context.try_shutdown()


def test_diagnostics_are_stale_before_the_first_and_after_the_last_diagnosis(ros_context, model_path,
                                                                             table_windows):
    from diagnostic_msgs.msg import DiagnosticStatus

    h = Harness(ros_context, model_path, stale_timeout_s=1.5)   # /diagnostics comes at 1 Hz
    try:
        assert spin_until(h.executor, lambda: h.last_status() is not None)   # the 1 Hz timer
        first = h.last_status()
        assert first.level == DiagnosticStatus.STALE
        assert "no valid diagnosis yet" in first.message and "no features received" in first.message
        assert status_values(first)["seconds_since_diagnosis"] == "never"

        h.send(features_message(table_windows[0], 0))
        assert spin_until(h.executor, lambda: h.last_status().level == DiagnosticStatus.OK)
        # a unit this monitor never saw: commissioning begins on its first windows
        assert h.last_status().message.split("; ") == ["healthy", "unit eha commissioning 1/20"]
        # nothing more arrives: STALE again at the next 1 Hz status, the last health kept as values
        assert spin_until(h.executor, lambda: h.last_status().level == DiagnosticStatus.STALE, timeout_s=4.0)
        stale = h.last_status()
        assert "no valid diagnosis for" in stale.message
        assert status_values(stale)["clogging_level"] == "0"
        # invalid windows do not refresh it
        h.send(invalid_message(1, "gap in the sample stream"))
        assert spin_until(h.executor, lambda: h.monitor.monitor.counters.windows_invalid == 1)
        assert h.monitor.status().level == DiagnosticStatus.STALE
        assert status_values(h.monitor.status())["last_invalid_reason"] == "gap in the sample stream"
    finally:
        h.close()


def test_a_missing_model_file_is_refused(ros_context, tmp_path):
    from rclpy.parameter import Parameter

    from ehafdi_monitor.core.cascade.model_file import ModelFileError
    from ehafdi_monitor.nodes.monitor_node import MonitorNode

    missing = tmp_path / "nowhere.pt"
    with pytest.raises(ModelFileError, match="does not exist"):
        MonitorNode(context=ros_context, parameter_overrides=[Parameter("model_file", value=str(missing))])


def test_a_model_for_other_simulator_parameters_is_refused(ros_context, tmp_path, model_path):
    from rclpy.parameter import Parameter

    from ehafdi_monitor.core.cascade.model_file import ModelFileError, load_model, save_model
    from ehafdi_monitor.nodes.monitor_node import MonitorNode

    cascade, metadata = load_model(model_path)
    wrong = tmp_path / "other_fingerprint.pt"
    save_model(wrong, cascade, {**metadata, "simulator_fingerprint": "0123456789abcdef"})
    with pytest.raises(ModelFileError, match="fingerprint"):
        MonitorNode(context=ros_context, parameter_overrides=[Parameter("model_file", value=str(wrong))])


def test_main_exits_non_zero_without_a_model(ros_domain_id, tmp_path):
    import signal

    from ehafdi_monitor.nodes.monitor_node import main

    interrupt = signal.getsignal(signal.SIGINT)
    try:
        assert main(["--ros-args", "-p", f"model_file:={tmp_path / 'missing.pt'}"]) == 1
    finally:
        # main() ends as a node does: its clean-up ignores further Ctrl-C, here in the pytest process.
        # Every process a later test starts would inherit SIGINT ignored, and one signalled while it
        # still imports would not stop (test_simulator_node's signal tests under load, tests/cli's)
        signal.signal(signal.SIGINT, interrupt)


def test_prognosis_is_latched_and_resumes_after_a_restart(ros_context, model_path, tmp_path):
    """Growing clogging, one step test an hour: the prognosis predicts the end of life; a new
    monitor on the same history resumes it."""
    from diagnostic_msgs.msg import DiagnosticStatus

    from ehafdi_common.contract import PROGNOSIS_QOS
    from ehafdi_monitor.core.windows.windowing import features_of_window
    from ehafdi_msgs.msg import Prognosis
    from ehafdi_tools.offline import simulated_windows

    clogging = 0.02 + 0.005 * np.arange(8)            # 0.5 % per hour
    windows = [(features_of_window(w), w) for _, w in simulated_windows(clogging, 0.0)]

    def feed(harness, items, first_hour):
        for k, item in enumerate(items):
            msg = features_message(item, first_hour + k)
            msg.window_start.sec = (first_hour + k) * 3600
            harness.send(msg)
        assert spin_until(harness.executor, lambda: harness.monitor.monitor.counters.windows_diagnosed == len(items))

    h = Harness(ros_context, model_path, history_dir=str(tmp_path), eol_warn_horizon_h=1.0)
    try:
        prognoses = []
        h.tester.create_subscription(Prognosis, "prognosis", prognoses.append, PROGNOSIS_QOS)
        assert spin_until(h.executor, lambda: h.monitor.prognosis_publisher.get_subscription_count() > 0)
        feed(h, windows[:6], 0)
        # a state topic of depth 1: the latest prognosis is what counts
        # operating hours counted from the first window, an hour apart
        assert spin_until(h.executor, lambda: prognoses and prognoses[-1].operating_h == pytest.approx(5.0, abs=1e-3))
        last = prognoses[-1]
        assert last.clogging.diagnoses_used == 6 and last.utilisation == pytest.approx(1.0)
        assert last.clogging.rate_pct_per_h == pytest.approx(0.5, abs=0.05)
        eol = last.clogging.end_of_life
        assert eol.predicted and eol.remaining_h == pytest.approx(21.0, abs=1.5)   # 2 % + 0.5 %/h hits 15 % at 26 h
        assert eol.remaining_low_h < eol.remaining_h < eol.remaining_high_h
        # in use all the time: the date is the clock's, 26 h after the epoch the windows started at
        assert eol.date_utc.startswith("1970-01-02T0") and eol.low_date_utc <= eol.date_utc
        assert last.clogging.segment_age_h == pytest.approx(5.0, abs=1e-3)
        # the advice: replace the filter by the 5 % bound of the end of life, in operating hours and as a date
        assert last.clogging.advice.startswith("replace the first-stage filter within ")
        assert eol.low_date_utc in last.clogging.advice
        assert last.clogging.advice_within_h == pytest.approx(eol.remaining_low_h)
        assert not last.gain_loss.end_of_life.predicted and last.gain_loss.end_of_life.reason
        assert last.diagnoses_stored == 6 and last.history.endswith("eha.sqlite")
        assert h.monitor.prognosis_status().level == DiagnosticStatus.OK     # 21 h away, horizon 1 h
    finally:
        h.close()
    restarted = Harness(ros_context, model_path, history_dir=str(tmp_path), eol_warn_horizon_h=48.0)
    try:
        assert restarted.monitor.tracker.resumed == 6
        feed(restarted, windows[6:7], 6)
        assert restarted.monitor.monitor.last.prognosis["clogging"].diagnoses_used == 7
        status = restarted.monitor.prognosis_status()
        assert status.level == DiagnosticStatus.WARN
        # the end of life in hours from now and as a UTC date (window time 0 is 1970-01-01T00:00Z)
        values = {kv.key: kv.value for kv in status.values}
        assert re.fullmatch(r"1970-01-02T0\d:\d\dZ \(earliest 1970-01-0\dT\d\d:\d\dZ\)", values["clogging_eol_utc"]), values
        assert re.search(r"clogging may reach 15 % within [\d.]+ operating hours, by 1970-01-0\dT", status.message), status.message
    finally:
        restarted.close()


def test_a_step_tolerance_the_nets_never_saw_is_refused(harness):
    from rclpy.parameter import Parameter
    result = harness.monitor.set_parameters([Parameter("step_tolerance", value=1.0)])[0]
    assert not result.successful and "step_tolerance" in result.reason
    assert harness.monitor.diagnoser.step_tolerance == pytest.approx(0.01)
    assert harness.monitor.set_parameters([Parameter("step_tolerance", value=0.02)])[0].successful
    assert harness.monitor.diagnoser.step_tolerance == pytest.approx(0.02)


def test_the_prognosis_comes_once_a_period_and_every_diagnosis_with_period_zero(ros_context, model_path, table_windows,
                                                                                tmp_path):
    """Step tests 0.5 s apart: a health per window, a prognosis every prognosis_period_s (5 s by
    default) of window time; set to 0, one per diagnosis. (A commissioning would begin the trend
    anew, and forecast at once: the unit is not commissioned here.)"""
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from ehafdi_msgs.msg import Prognosis

    h = Harness(ros_context, model_path, history_dir=str(tmp_path), auto_commission=False)
    try:
        prognoses = []
        h.tester.create_subscription(Prognosis, "prognosis", prognoses.append,
                                     QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        assert spin_until(h.executor, lambda: h.monitor.prognosis_publisher.get_subscription_count() > 0)

        def feed(first, count):
            for k in range(first, first + count):
                msg = features_message(table_windows[0], k)
                msg.window_start.sec, msg.window_start.nanosec = 1000 + k // 2, (k % 2) * 500_000_000
                h.send(msg)
            assert spin_until(h.executor, lambda: h.monitor.monitor.counters.windows_diagnosed == first + count)
            spin_until(h.executor, lambda: False, timeout_s=0.5)

        feed(0, 24)                                  # window times 1000.0 ... 1011.5 s
        assert [round(p.operating_h * 3600.0, 3) for p in prognoses] == [0.0, 5.0, 10.0]   # of the windows
        assert h.monitor.tracker.prognoser["clogging"].diagnoses_used == 24      # all in the trend
        assert h.monitor.monitor.last.prognosis["clogging"].diagnoses_used == 21  # the forecast at 1010 s
        assert h.monitor.set_parameters([Parameter("prognosis_period_s", value=0.0)])[0].successful
        feed(24, 4)
        assert len(prognoses) == 3 + 4
        assert not h.monitor.set_parameters([Parameter("prognosis_period_s", value=-1.0)])[0].successful
    finally:
        h.close()
