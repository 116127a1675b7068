"""The installed node executables (what `ros2 run` and `ros2 launch` start) as processes over real
Fast DDS, without the ROS command line, so these run everywhere: start-up with the monitor late,
/diagnostics once a second, stopping on every signal at any moment, no orphans when the parent
dies, and rclpy's parameter services on the EventsExecutor of ehafdi_common/node_runner.py.
"""
import csv
import random
import re
import signal
import subprocess
import sys
import time

import pytest
from cli.cli_support import MATCHED, READY, executable, live_pids_of_session, log_stamp, wait_until

from ehafdi_common.contract import FEATURES_QOS

ONE = ("eha",)
TWO = ("left_aileron", "right_aileron")
# Fast DDS 2.14 can deadlock while it deletes a participant (ehafdi_common.node_runner): the
# node's clean-up watchdog then ends it with status 1 and every thread's stack. Seen in about one
# full test run of three on this 2-core machine, never when these tests run alone; such a run, and
# only such a run (its watchdog's "Timeout (0:00:05)!"), is tried once more.
FAST_DDS_EXIT_DEADLOCK = pytest.mark.flaky(reruns=1, only_rerun=[r"Timeout \(0:00:0\d\)!"])
STOP_S = 5.0      # ros2 launch escalates to SIGTERM if a node has not stopped 5 s after SIGINT


def node_set(commands, namespace, names=("simulator_node", "feature_node", "monitor_node")):
    return {name: commands.node(name, "-r", f"__ns:=/{namespace}") for name in names}


def statuses_seen(listener, namespace):
    names = {name for _, name in listener.statuses}
    return {f"{namespace}: simulator", f"{namespace}/feature_node: sensor input", f"{namespace}: EHA health"} <= names


def diagnosed_windows(namespace, ros_home, out):
    """(wall time of the diagnosis, window index) of every diagnosis the monitor stored, read with
    ehafdi-history: the monitor's own record, complete even for the diagnoses published before a
    subscriber of the test had matched the monitor's new health writer."""
    subprocess.run(["ehafdi-history", "--actuator", namespace, "--dir", str(ros_home / "ehafdi"), "--out", str(out)],
                   check=True, timeout=60, capture_output=True)
    with open(out) as rows:
        return [(float(row["wall_time_s"]), int(row["window_index"])) for row in csv.DictReader(rows)]


@pytest.mark.parametrize("namespaces", [ONE, TWO], ids=["one_actuator", "two_actuators"])
def test_windows_published_before_the_monitor_is_ready_are_diagnosed(commands, listener_factory, namespaces,
                                                                     tmp_path, monkeypatch):
    """The monitor starts only once the feature node has published windows; every one of them that
    the feature node still keeps for a late reader (its last FEATURES_QOS.depth) is diagnosed, in the
    order they were published, and none after a window published later. How long after the monitor
    was ready the first diagnosis came is printed, not asserted (0.00-0.7 s seen; the longest in the
    image on a loaded CI machine). Ready is its start-up line logged (model loaded, subscription
    made), its features reader matched to the feature node's writer (its own "matched" line) and
    discovered by this test over DDS, which on this loaded 2-core machine took 0.01-2.5 s after the
    start-up line."""
    monkeypatch.setenv("ROS_HOME", str(tmp_path))      # a history of this test's own
    listener = listener_factory(namespaces)
    for ns in namespaces:
        node_set(commands, ns, ("simulator_node", "feature_node"))
    valid = lambda ns: [m.window_index for _, m in listener.features[ns] if m.valid]  # noqa: E731
    assert listener.spin_until(lambda: all(len(valid(ns)) >= 4 for ns in namespaces), 120), \
        "\n".join(c.tail() for c in commands.commands)
    monitors = {ns: commands.node("monitor_node", "-r", f"__ns:=/{ns}") for ns in namespaces}
    announced = {}      # when this test's participant first saw the monitor's features reader

    def up():
        for ns in namespaces:
            if ns not in announced and listener.node.count_subscribers(f"/{ns}/features") >= 2:
                announced[ns] = time.time()
        return len(announced) == len(namespaces) and all(re.search(READY, m.output()) and re.search(MATCHED, m.output())
                                                         for m in monitors.values())
    assert listener.spin_until(up, 120), "\n".join(m.tail() for m in monitors.values())
    logged = {ns: log_stamp(re.search(READY, m.output())) for ns, m in monitors.items()}
    matched = {ns: log_stamp(re.search(MATCHED, m.output())) for ns, m in monitors.items()}
    ready = {ns: max(logged[ns], matched[ns], announced[ns]) for ns in namespaces}
    # the feature node keeps its last FEATURES_QOS.depth windows for a late reader; any before those
    # are gone by design (a first start that compiles numba's kernels took 20 s, see build_workspace.sh)
    before = {ns: [m for t, m in listener.features[ns] if t < ready[ns]] for ns in namespaces}
    early = {ns: [m.window_index for m in before[ns][-FEATURES_QOS.depth:] if m.valid] for ns in namespaces}
    # then until a window published after the monitor was up has been diagnosed
    later = {ns: max(valid(ns)) + 1 for ns in namespaces}
    assert listener.spin_until(lambda: all(any(m.window_index >= later[ns] for _, m in listener.health[ns])
                                           for ns in namespaces), 30)
    for monitor in monitors.values():
        monitor.ctrl_c()
    for monitor in monitors.values():
        assert monitor.wait(STOP_S + 5) == 0, monitor.tail()
    for ns in namespaces:
        stored = diagnosed_windows(ns, tmp_path, tmp_path / f"{ns}.csv")
        assert len(early[ns]) >= 4
        lost = sorted(set(early[ns]) - {w for _, w in stored})
        assert not lost, f"{ns}: windows {lost} published before the monitor was ready were not diagnosed"
        first = min(t for t, _ in stored) - ready[ns]
        print(f"{ns}: {len(early[ns])} windows published before the monitor was ready "
              f"({max(0, len(before[ns]) - FEATURES_QOS.depth)} more aged out), all diagnosed; the first "
              f"{first:.3f} s after it was ready ({min(t for t, _ in stored) - logged[ns]:.3f} s after its start-up "
              f"line; matched {matched[ns] - logged[ns]:+.3f} s and discovered {announced[ns] - logged[ns]:+.3f} s "
              f"from that line)")
        order = [w for _, w in sorted(stored)]
        assert order == sorted(order), f"{ns}: windows diagnosed out of their order: {order}"
        assert order[0] <= early[ns][0], f"{ns}: the first window diagnosed, {order[0]}, came after {early[ns][0]}"


def test_diagnostics_come_once_a_second_from_every_node(commands, listener_factory):
    listener = listener_factory(ONE)
    node_set(commands, "eha")
    assert listener.spin_until(lambda: statuses_seen(listener, "eha"), 120), \
        "\n".join(c.tail() for c in commands.commands)
    listener.spin_for(2.0)          # past the start-up
    since = time.time()
    listener.spin_for(6.5)
    arrivals = {}
    for t, name in listener.statuses:
        if t >= since:
            arrivals.setdefault(name, []).append(t)
    assert {"eha: simulator", "eha/feature_node: sensor input", "eha: EHA health"} <= set(arrivals)
    for name, times in arrivals.items():
        gaps = [b - a for a, b in zip(times, times[1:])]
        assert 5 <= len(gaps) <= 7 and all(0.8 < g < 1.2 for g in gaps), f"{name}: {[round(g, 3) for g in gaps]}"


# which node gets which signal, rotated so that each node meets each: the terminal's Ctrl-C,
# SIGTERM, and Ctrl-C under ros2 launch (the terminal's and the launch's own, 50 ms apart)
SIGNALS = {"ctrl_c": (signal.SIGINT,), "sigterm": (signal.SIGTERM,), "ctrl_c_twice": (signal.SIGINT, signal.SIGINT)}
ROTATIONS = [dict(zip(("simulator_node", "feature_node", "monitor_node"), kinds))
             for kinds in (("ctrl_c", "sigterm", "ctrl_c_twice"), ("sigterm", "ctrl_c_twice", "ctrl_c"),
                           ("ctrl_c_twice", "ctrl_c", "sigterm"))]


@FAST_DDS_EXIT_DEADLOCK
@pytest.mark.parametrize("rotation", ROTATIONS, ids=["-".join(r.values()) for r in ROTATIONS])
def test_running_nodes_stop_cleanly_on_every_signal(commands, listener_factory, rotation):
    listener = listener_factory(ONE)
    nodes = node_set(commands, "eha")
    assert listener.spin_until(lambda: statuses_seen(listener, "eha"), 120), \
        "\n".join(c.tail() for c in commands.commands)
    sent = time.monotonic()
    for name, kind in rotation.items():
        for k, sig in enumerate(SIGNALS[kind]):
            if k:
                time.sleep(0.05)
            nodes[name].popen.send_signal(sig)
    for name, kind in rotation.items():
        code = nodes[name].wait(STOP_S + 5)
        assert code == 0, f"{name} after {kind}: exit code {code}\n{nodes[name].tail()}"
    assert time.monotonic() - sent < STOP_S + 1


@FAST_DDS_EXIT_DEADLOCK
@pytest.mark.parametrize("seed", [1, 2])
def test_a_signal_during_start_up_stops_the_node(commands, seed):
    """At any moment of the start-up (imports, model, DDS): the node ends, and never hangs. A
    signal before rclpy is up ends Python the usual way (KeyboardInterrupt, -2; SIGTERM, -15)."""
    rng = random.Random(seed)
    sig = (signal.SIGINT, signal.SIGTERM)[seed % 2]
    nodes = {name: commands.node(name, "-r", "__ns:=/eha") for name in ("simulator_node", "feature_node", "monitor_node")}
    delays = {name: rng.uniform(0.2, 6.0) for name in nodes}
    start = time.monotonic()
    for name, delay in sorted(delays.items(), key=lambda item: item[1]):
        time.sleep(max(0.0, start + delay - time.monotonic()))
        nodes[name].popen.send_signal(sig)
    for name, node in nodes.items():
        code = node.wait(STOP_S + 5)
        assert code in (0, -sig), f"{name}, {sig.name} {delays[name]:.2f} s after its start: {code}\n{node.tail()}"


PARENT = ("import subprocess, sys; child = subprocess.Popen(sys.argv[1:]); print(child.pid, flush=True); "
          "child.wait()")


@pytest.mark.parametrize("when", ["running", "starting"])
def test_a_node_stops_when_the_process_that_started_it_dies(commands, listener_factory, when):
    """As ros2 launch or ros2 run killed by SIGTERM or SIGKILL: the node must not run on as an orphan."""
    listener = listener_factory(ONE)
    parent = commands.start([sys.executable, "-c", PARENT, sys.executable, executable("feature_node"),
                             "--ros-args", "-r", "__ns:=/eha"])
    child = int(parent.wait_for(r"^(\d+)$", 30).group(1))
    if when == "running":
        assert listener.spin_until(lambda: any("feature_node" in name for _, name in listener.statuses), 90), \
            parent.tail()
    else:
        time.sleep(0.5)     # importing torch
    parent.popen.kill()
    parent.wait(5)
    assert wait_until(lambda: child not in live_pids_of_session(parent.pid), 20), \
        f"the feature node ({when}) runs on after its parent died\n{parent.tail()}"


def test_parameter_services_answer_on_the_events_executor(commands, listener_factory):
    """ros2 param set's requests on the node's EventsExecutor: set, refused with the reason, and a
    ParameterValue of unknown type refused while the node lives on."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    listener = listener_factory(ONE)
    simulator = commands.node("simulator_node", "-r", "__ns:=/eha")
    setter = listener.node.create_client(SetParameters, "/eha/simulator_node/set_parameters")
    getter = listener.node.create_client(GetParameters, "/eha/simulator_node/get_parameters")
    assert listener.spin_until(lambda: setter.service_is_ready() and getter.service_is_ready(), 90), simulator.tail()

    def call(client, request):
        # The first reply can be lost: service_is_ready() says the request reaches the node, not yet that
        # the node's reply writer has matched this client's reader, and Fast DDS then drops the reply
        # ("failed to send response (timeout)"; 2 of 8 runs in the image). The request goes again, as a
        # user runs `ros2 param set` again; these requests give the same answer twice.
        for _ in range(3):
            future = client.call_async(request)
            if listener.spin_until(future.done, 5):
                return future.result()
            client.remove_pending_request(future)
        raise AssertionError(f"no reply to 3 requests within 5 s each\n{simulator.tail()}")

    def set_one(name, value: ParameterValue):
        return call(setter, SetParameters.Request(parameters=[Parameter(name=name, value=value)])).results[0]

    double = lambda x: ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=x)  # noqa: E731
    assert set_one("clogging_pct", double(12.0)).successful
    got = call(getter, GetParameters.Request(names=["clogging_pct"])).values[0]
    assert got.double_value == 12.0
    refused = set_one("clogging_pct", double(80.0))
    assert not refused.successful and refused.reason
    unknown = set_one("clogging_pct", ParameterValue(type=99))
    assert not unknown.successful and "unknown value type" in unknown.reason
    assert simulator.popen.poll() is None, simulator.tail()
    assert set_one("gain_loss_pct", double(7.0)).successful
