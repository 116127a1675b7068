"""The monitor's evidence through ROS: an alarm writes an MCAP file of the raw data around it
(close alarms in one), whose path goes out on /diagnostics, and which diagnoses back through
ehafdi-eval --recording to what the node published; ~/save_evidence writes one on demand; the
folder keeps its bounds, oldest first; a folder that cannot be written is a WARN and the node
goes on; evidence can be switched off. The monitor never subscribes to the sensor blocks: a file
gets them from the feature node's ~/evidence_blocks, and says so when no feature node answers."""
import numpy as np
import pytest

from helpers.models import usable_model_path
from helpers.monitor import Harness, features_message
from helpers.recordings import decoded_messages, metadata, read_rows
from helpers.ros import spin_until, stamp_ns, status_values


@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    return usable_model_path(tmp_path_factory.mktemp("model"))


@pytest.fixture(scope="module")
def windows():
    """(raw features, window) of a healthy actuator and of one with 12 % clogging, noise-free."""
    from ehafdi_monitor.core.windows.windowing import features_of_window
    from ehafdi_tools.offline import simulated_windows
    return [(features_of_window(w), w) for _, w in simulated_windows(np.array([0.0, 0.12]), np.array([0.0, 0.0]))]


def call(node, executor, name):
    from std_srvs.srv import Trigger
    client = node.create_client(Trigger, name)
    assert spin_until(executor, client.service_is_ready)
    future = client.call_async(Trigger.Request())
    assert spin_until(executor, future.done)
    return future.result()


def evidence_files(folder):
    return sorted(folder.glob("*.mcap")) if folder.exists() else []


def test_an_alarm_writes_its_evidence_and_it_diagnoses_back_to_what_was_published(
        ros_context, model_path, tmp_path, serial_kernel):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from ehafdi_bringup.stack import build_stack
    from ehafdi_common.contract import HEALTH, HEALTH_QOS
    from ehafdi_msgs.msg import Health
    from ehafdi_tools.evaluation import evaluate as evaluation

    folder = tmp_path / "history" / "evidence" / "eha"
    nodes = build_stack(context=ros_context, console=False, parameters={
        "simulator_node": {"noise_jack_sigma_m": 10e-6, "noise_spool_sigma_m": 1e-6, "seed": 5},
        "feature_node": {"model_file": model_path},
        "monitor_node": {"model_file": model_path, "history_dir": str(tmp_path / "history"),
                         "auto_commission": False, "evidence_pre_s": 3, "evidence_post_s": 1.0}})
    simulator, monitor = nodes[0], nodes[2]
    listener = Node("evidence_listener", namespace="eha", context=ros_context)
    health, statuses = [], []
    listener.create_subscription(Health, HEALTH, health.append, HEALTH_QOS)
    listener.create_subscription(DiagnosticArray, "/diagnostics",
                                 lambda m: statuses.extend(s for s in m.status if s.name == "eha: EHA health"), 10)
    executor = SingleThreadedExecutor(context=ros_context)
    for node in [*nodes, listener]:
        executor.add_node(node)
    try:
        assert spin_until(executor, lambda: len(health) >= 9, timeout_s=60)      # 4.5 s of healthy windows
        assert {h.clogging.level for h in health} == {0} and not evidence_files(folder)
        simulator.set_parameters([Parameter("clogging_pct", value=12.0)])
        assert spin_until(executor, lambda: health[-1].clogging.level == 2, timeout_s=5)
        simulator.set_parameters([Parameter("gain_loss_pct", value=7.0)])      # the next window: within post_s
        # the alarms are the confirmed rises: 3 of 5 windows, one window apart
        assert spin_until(executor, lambda: health[-1].clogging.confirmed_level == 2, timeout_s=5)
        first_alarm_ns = stamp_ns(health[-1].header.stamp)
        assert spin_until(executor, lambda: health[-1].gain_loss.confirmed_level == 1, timeout_s=5)
        last_alarm_ns = stamp_ns(health[-1].header.stamp)
        assert last_alarm_ns - first_alarm_ns < 1e9
        assert spin_until(executor, lambda: evidence_files(folder) and statuses and
                          status_values(statuses[-1]).get("evidence_last_file") == str(evidence_files(folder)[0]),
                          timeout_s=10)
        (path,) = evidence_files(folder)                                      # both alarms in one file
        values = status_values(statuses[-1])
        assert values["evidence_written"] == "1" and values["evidence_files"] == "1"
        assert values["evidence_dir"] == str(folder) and statuses[-1].level != b"\x00"   # the level 2 is WARN

        response = call(listener, executor, "/eha/monitor_node/save_evidence")
        assert response.success and response.message.startswith(str(folder)) and "on-demand" in response.message
        assert spin_until(executor, lambda: len(evidence_files(folder)) == 2, timeout_s=10)
    finally:
        executor.shutdown()
        for node in [*nodes, listener]:
            node.destroy_node()

    md = metadata(path)["ehafdi_evidence"]
    assert md["sensor_blocks"] == "complete"                            # from the feature node's ring
    assert "clogging level 0 to 2" in md["reason"] and "gain_loss level 0 to 1" in md["reason"]
    assert (md["namespace"], md["unit_serial"], md["model_id"], md["commissioned"]) == \
        ("eha", "eha", monitor.model_id, "false")
    messages = decoded_messages(path)                                   # every message decodes
    topics = {topic for topic, _, _ in messages}
    assert {"/eha/commanded_position", "/eha/jack_position", "/eha/spool_position", "/eha/features", "/eha/health",
            "/eha/supply_pressure", "/diagnostics"} <= topics
    blocks = [stamp_ns(m.header.stamp) for topic, _, m in messages if topic == "/eha/jack_position"]
    assert min(blocks) >= first_alarm_ns - 3.05e9 and min(blocks) <= first_alarm_ns - 2.9e9
    assert max(blocks) <= last_alarm_ns + 1.05e9 and max(blocks) >= last_alarm_ns + 0.8e9
    assert all(m.hardware_id == "eha" for topic, _, a in messages if topic == "/diagnostics" for m in a.status)

    out = tmp_path / "round_trip.csv"
    assert evaluation.main(["--recording", str(path), "--out", str(out)]) == 0
    rows = {int(round(float(r["t_s"]) * 1e6)): r for r in read_rows(out)}
    published = [m for topic, _, m in messages if topic == "/eha/health"]
    matched = 0
    for h in published:
        start_us = int(round(stamp_ns(h.window_start) / 1e3))
        # t_s is written to the microsecond: the same instant may round to the next one
        row = next((rows[k] for k in (start_us, start_us - 1, start_us + 1) if k in rows), None)
        if row is None or row["invalid_reason"]:
            continue
        matched += 1
        assert row["verdict"] == "diagnosed" and h.verdict == 0          # VERDICT_DIAGNOSED
        assert (int(row["clogging_level"]), int(row["gain_loss_level"])) == (h.clogging.level, h.gain_loss.level)
        for name in ("clogging", "gain_loss"):
            got = float(row[f"{name}_est_pct"])
            assert got == pytest.approx(getattr(h, name).magnitude_pct, rel=1e-5, abs=1e-5), name
            assert float(row[f"{name}_sigma_pct"]) == pytest.approx(getattr(h, name).sigma_pct, rel=1e-5)
        assert float(row["residual"]) == pytest.approx(h.residual, rel=1e-5)
    assert matched >= 6 and matched >= len(published) - 2          # all but the windows cut by the file's ends


def test_the_folder_keeps_its_bounds_and_a_folder_that_cannot_be_written_is_a_warn(
        ros_context, model_path, windows, tmp_path):
    from helpers.paths import read_only_folder

    folder = tmp_path / "evidence"
    # every window alarms here (confirmation 1 of 1): the alarms are single windows far apart
    h = Harness(ros_context, model_path, history_dir=str(tmp_path), auto_commission=False, evidence_dir=str(folder),
                evidence_pre_s=0.5, evidence_post_s=0.2, evidence_max_files=2, confirmation_windows=1,
                confirmation_votes=1)
    healthy, clogged = windows
    index = 0
    try:
        for alarm in range(4):                                        # four rises of the level, far apart
            for item in (healthy, clogged):
                h.send(features_message(item, index))
                assert spin_until(h.executor, lambda: h.health and h.health[-1].window_index == index)
                index += 1
            assert spin_until(h.executor, lambda: h.monitor._writer.snapshot().written == alarm + 1, timeout_s=5)
        files = evidence_files(folder)
        assert len(files) == 2 and h.monitor._writer.snapshot().removed == 2
        assert all("clogging-level-0-to-2" in f.name for f in files)
        h.diagnostics.clear()
        assert spin_until(h.executor, lambda: h.last_status() is not None, timeout_s=5)
        values = status_values(h.last_status())
        assert values["evidence_files"] == "2" and values["evidence_last_file"] in {str(f) for f in files}

    finally:
        h.close()
    with read_only_folder(tmp_path / "read_only") as locked:
        h = Harness(ros_context, model_path, history_dir=str(tmp_path), auto_commission=False,
                    evidence_dir=str(locked), evidence_pre_s=0.5, evidence_post_s=0.2, confirmation_windows=1,
                    confirmation_votes=1)
        try:
            h.diagnostics.clear()
            assert spin_until(h.executor, lambda: (s := h.last_status()) is not None
                              and "evidence not written" in s.message and "not writable" in s.message, timeout_s=5)
            for index, item in enumerate((healthy, clogged, healthy)):
                h.send(features_message(item, index))
                assert spin_until(h.executor, lambda: h.health and h.health[-1].window_index == index)
            assert spin_until(h.executor, lambda: h.monitor._writer.snapshot().failed >= 1, timeout_s=5)
            h.diagnostics.clear()
            assert spin_until(h.executor, lambda: (s := h.last_status()) is not None
                              and "evidence not written" in s.message, timeout_s=5)
            assert h.last_status().level[0] >= 1                    # WARN at least, never a crash
            h.send(features_message(clogged, 3))                    # the node goes on
            assert spin_until(h.executor, lambda: h.health[-1].window_index == 3)
            assert not list(locked.iterdir())
        finally:
            h.close()


def test_evidence_switched_off_and_on_and_a_file_without_a_feature_node_says_so(ros_context, model_path, tmp_path):
    from rclpy.parameter import Parameter

    h = Harness(ros_context, model_path, history_dir=str(tmp_path), evidence_dir=str(tmp_path / "evidence"))
    try:
        assert spin_until(h.executor, lambda: h.tester.count_subscribers("/eha/features") == 1)   # discovered
        assert h.tester.count_subscribers("/eha/jack_position") == 0     # the blocks come from the feature node
        assert h.monitor.set_parameters([Parameter("evidence", value=False)])[0].successful
        response = call(h.tester, h.executor, "/eha/monitor_node/save_evidence")
        assert not response.success and "evidence is off" in response.message
        assert h.monitor.set_parameters([Parameter("evidence", value=True)])[0].successful
        response = call(h.tester, h.executor, "/eha/monitor_node/save_evidence")
        assert response.success
        assert h.monitor._writer.wait() and h.monitor._writer.snapshot().written == 1
        (path,) = evidence_files(tmp_path / "evidence")
        assert metadata(path)["ehafdi_evidence"]["sensor_blocks"].startswith("no feature node answers on "
                                                                            "/eha/feature_node/evidence_blocks")
        refused = h.monitor.set_parameters([Parameter("evidence_pre_s", value=600.0)])[0]
        assert not refused.successful and "evidence_pre_s" in refused.reason
        assert h.monitor.set_parameters([Parameter("evidence_post_s", value=5.0)])[0].successful
        assert h.monitor.evidence.post_s == 5.0 and h.monitor._recorder.post_ns == 5_000_000_000
        assert h.monitor._ring.keep_ns == int((10.0 + 5.0 + 1.0) * 1e9)
    finally:
        h.close()


def test_the_file_collected_when_the_stack_stops_still_gets_its_blocks(ros_context, model_path, tmp_path,
                                                                       serial_kernel):
    """Before the nodes go, the monitor asks the feature node for the blocks of the file it was
    still collecting, on the stack's executor."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from ehafdi_bringup.stack import build_stack
    from ehafdi_common.contract import HEALTH, HEALTH_QOS
    from ehafdi_msgs.msg import Health

    folder = tmp_path / "history" / "evidence" / "eha"
    nodes = build_stack(context=ros_context, console=False, parameters={
        "simulator_node": {"noise_jack_sigma_m": 10e-6, "noise_spool_sigma_m": 1e-6, "seed": 6},
        "feature_node": {"model_file": model_path},
        "monitor_node": {"model_file": model_path, "history_dir": str(tmp_path / "history"),
                         "auto_commission": False, "evidence_pre_s": 2, "evidence_post_s": 30.0,
                         "confirmation_windows": 1, "confirmation_votes": 1}})
    simulator, monitor = nodes[0], nodes[2]
    listener = Node("stopping_listener", namespace="eha", context=ros_context)
    health = []
    listener.create_subscription(Health, HEALTH, health.append, HEALTH_QOS)
    executor = SingleThreadedExecutor(context=ros_context)
    for node in [*nodes, listener]:
        executor.add_node(node)
    try:
        assert spin_until(executor, lambda: len(health) >= 4, timeout_s=60)
        simulator.set_parameters([Parameter("clogging_pct", value=12.0)])
        assert spin_until(executor, lambda: monitor._recorder.pending is not None, timeout_s=10)
        assert not evidence_files(folder)                        # still collecting: 30 s after the alarm
    finally:
        monitor.finish_evidence(executor)                        # as ehafdi-stack stops
        for node in [*nodes, listener]:
            node.destroy_node()
        executor.shutdown()
    (path,) = evidence_files(folder)
    assert metadata(path)["ehafdi_evidence"]["sensor_blocks"] == "complete"
    assert any(topic == "/eha/jack_position" for topic, _, _ in decoded_messages(path))


def test_a_file_being_collected_when_a_signal_stops_the_node_is_written_without_its_blocks(
        ros_context, model_path, tmp_path, windows):
    """Ctrl-C shuts the context down before the nodes are destroyed: the monitor's destroy_node
    still writes the file it was collecting, says why it has no blocks, and raises nothing."""
    h = Harness(ros_context, model_path, history_dir=str(tmp_path), evidence_dir=str(tmp_path / "evidence"),
                auto_commission=False, evidence_post_s=30.0, confirmation_windows=1, confirmation_votes=1)
    for k, item in enumerate(windows):          # healthy, then 12 % clogging: an alarm, its file collecting
        h.send(features_message(item, k))
        assert spin_until(h.executor, lambda: len(h.health) == k + 1)
    assert h.monitor._recorder.pending is not None and not evidence_files(tmp_path / "evidence")
    h.executor.shutdown()
    ros_context.shutdown()                      # what rclpy's SIGINT handler does
    h.monitor.destroy_node()
    (path,) = evidence_files(tmp_path / "evidence")
    assert "stopping" in metadata(path)["ehafdi_evidence"]["sensor_blocks"]
