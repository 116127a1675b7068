"""The node set over real Fast DDS: diagnosis through parameters, latching, namespaces, STALE, bad input,
separate processes. Each test runs on its own ROS_DOMAIN_ID with a private Context."""

import functools
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from helpers import ros
from helpers.ros import stamp_s

TIMEOUT_S = 30.0
spin_until = functools.partial(ros.spin_until, timeout_s=TIMEOUT_S, period_s=0.05)
# real time: the monitor runs on the wall clock, which a faster simulator would run ahead of
FAST = {"real_time_factor": 1.0, "block_period_s": 0.02, "step_test_period_s": 0.3}


class Listener:
    """Collects health and diagnostics of one namespace."""

    def __init__(self, context, namespace="eha", name="listener"):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node

        from ehafdi_common.contract import HEALTH_QOS
        from ehafdi_msgs.msg import Health, StepFeatures

        self.node = Node(name, context=context, namespace=namespace)
        self.health, self.features, self.statuses = [], [], []
        self.node.create_subscription(Health, "health", self.health.append, HEALTH_QOS)
        self.node.create_subscription(StepFeatures, "features", self.features.append, 50)
        self.node.create_subscription(
            DiagnosticArray, "/diagnostics",
            lambda m: self.statuses.extend(s for s in m.status if s.hardware_id == namespace and "health" in s.name),
            50)


@pytest.fixture
def stack(ros_context):
    """Simulator, feature and monitor nodes plus a listener on one executor."""
    from rclpy.executors import SingleThreadedExecutor

    from ehafdi_bringup.stack import build_stack

    executor = SingleThreadedExecutor(context=ros_context)
    made = []

    def make(namespace="eha", simulator=None, monitor=None):
        nodes = build_stack(context=ros_context, namespace=namespace, console=False,
                            parameters={"simulator_node": {**FAST, **(simulator or {})},
                                        "monitor_node": monitor or {}})
        listener = Listener(ros_context, namespace)
        for node in [*nodes, listener.node]:
            executor.add_node(node)
        made.extend([*nodes, listener.node])
        return nodes, listener

    yield executor, make
    executor.shutdown()
    for node in made:
        node.destroy_node()


def set_faults(simulator, clogging, gain_loss):
    from rclpy.parameter import Parameter

    result = simulator.set_parameters_atomically([Parameter("clogging_pct", value=clogging * 100),
                                                  Parameter("gain_loss_pct", value=gain_loss * 100)])
    assert result.successful, result.reason
    return simulator.sim_time_s


@pytest.mark.parametrize("faults,levels", [
    ((0.12, 0.0), (2, 0)), ((0.0, 0.21), (0, 3)), ((0.07, 0.14), (1, 2)), ((0.17, 0.07), (3, 1))])
def test_faults_set_through_parameters_show_in_health(stack, faults, levels):
    executor, make = stack
    (simulator, _, _), listener = make()
    changed_at = set_faults(simulator, *faults)
    epoch = simulator.epoch_ns * 1e-9
    # the first window that started after the change carries the new faults
    fresh = lambda: [h for h in listener.health if stamp_s(h.window_start) - epoch > changed_at]  # noqa: E731
    assert spin_until(executor, lambda: len(fresh()) >= 2)
    for health in fresh()[:2]:
        assert (health.clogging.level, health.gain_loss.level) == levels
        assert abs(health.clogging.magnitude_pct - faults[0] * 100) < 0.05
        assert abs(health.gain_loss.magnitude_pct - faults[1] * 100) < 0.05
        assert health.consistent
    worst = max(levels)
    want = {0: "OK", 1: "WARN", 2: "WARN", 3: "ERROR"}[worst]
    from diagnostic_msgs.msg import DiagnosticStatus
    assert spin_until(executor, lambda: listener.statuses and listener.statuses[-1].level ==
                      getattr(DiagnosticStatus, want), timeout_s=5)


def test_a_supply_pressure_drop_is_measured_not_mistaken_for_clogging(stack):
    """To the servovalve 18 MPa instead of 21 is clogging of about 14 %; the simulator's pressure
    transducer on supply_pressure lets the monitor fit the actuator at the pressure it has."""
    from rclpy.parameter import Parameter

    from ehafdi_msgs.msg import Health

    executor, make = stack
    (simulator, _, _), listener = make()
    result = simulator.set_parameters_atomically([Parameter("supply_pressure_mpa", value=18.0),
                                                  Parameter("clogging_pct", value=7.0)])
    assert result.successful, result.reason
    changed_at, epoch = simulator.sim_time_s, simulator.epoch_ns * 1e-9
    fresh = lambda: [h for h in listener.health if stamp_s(h.window_start) - epoch > changed_at + 0.2]  # noqa: E731
    assert spin_until(executor, lambda: len(fresh()) >= 2)
    for health in fresh()[:2]:
        assert health.verdict == Health.VERDICT_DIAGNOSED, health.reason
        assert health.supply_pressure_pa == 18e6
        assert health.clogging.level == 1 and abs(health.clogging.magnitude_pct - 7.0) < 0.3


def test_late_subscriber_gets_the_last_health(stack, ros_context):
    executor, make = stack
    (simulator, _, _), listener = make(simulator={"clogging_pct": 7.0})
    assert spin_until(executor, lambda: len(listener.health) >= 1)
    simulator.set_parameters_atomically([])   # keep running; a latecomer arrives now
    late = Listener(ros_context, "eha", name="late_listener")
    executor.add_node(late.node)
    assert spin_until(executor, lambda: len(late.health) >= 1, timeout_s=5)
    assert late.health[0].clogging.level == 1
    late.node.destroy_node()


def test_two_namespaces_do_not_mix(stack):
    executor, make = stack
    _, left = make("left_aileron", simulator={"clogging_pct": 12.0})
    _, right = make("right_aileron", simulator={"gain_loss_pct": 21.0})
    assert spin_until(executor, lambda: len(left.health) >= 2 and len(right.health) >= 2)
    assert {(h.clogging.level, h.gain_loss.level) for h in left.health} == {(2, 0)}
    assert {(h.clogging.level, h.gain_loss.level) for h in right.health} == {(0, 3)}


def test_health_goes_stale_when_the_simulator_stops(stack):
    from diagnostic_msgs.msg import DiagnosticStatus

    executor, make = stack
    (simulator, _, _), listener = make(monitor={"stale_timeout_s": 1.0})
    assert spin_until(executor, lambda: listener.health and listener.statuses
                      and listener.statuses[-1].level == DiagnosticStatus.OK)
    executor.remove_node(simulator)   # the sensor stream stops
    stopped = time.monotonic()
    assert spin_until(executor, lambda: listener.statuses[-1].level == DiagnosticStatus.STALE, timeout_s=6)
    assert time.monotonic() - stopped < 4.0


def test_bad_sensor_input_gives_invalid_windows_not_alarms(ros_context):
    """NaN, a gap, reordered blocks and a step inside a window: invalid windows, counters, no alarm."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from ehafdi_common.contract import SENSOR_QOS, SENSOR_TOPICS
    from ehafdi_monitor.nodes.feature_node import FeatureNode
    from ehafdi_monitor.nodes.monitor_node import MonitorNode
    from ehafdi_msgs.msg import SampleBlock
    from ehafdi_sim.core.actuator import Actuator
    from ehafdi_sim.core.schedule import StepTestSchedule

    executor = SingleThreadedExecutor(context=ros_context)
    feature, monitor = FeatureNode(context=ros_context, namespace="eha"), MonitorNode(context=ros_context, namespace="eha")
    source = Node("bad_source", context=ros_context, namespace="eha")
    publishers = [source.create_publisher(SampleBlock, t, SENSOR_QOS) for t in SENSOR_TOPICS]
    listener = Listener(ros_context)
    for node in (feature, monitor, source, listener.node):
        executor.add_node(node)
    spin_until(executor, lambda: all(p.get_subscription_count() for p in publishers), timeout_s=5)

    # a continuous healthy stream of five step tests (0.3 s apart), in 10 ms blocks; then damage it
    actuator, schedule = Actuator(), StepTestSchedule(period_s=0.3, first_step_s=0.05)
    command = schedule.commands(0, 16000, 1e4)
    jack, spool = actuator.advance(command)
    signals = np.stack([command, jack, spool])
    signals[1, 500 + 700:500 + 710] = np.nan        # test 1: 1 ms of jack samples lost: too long to bridge
    signals[0, 3500 + 800:3500 + 810] += 0.004      # test 2: the command moves while the window is open
    blocks = list(range(160))
    blocks.remove(6500 // 100 + 10)                 # test 3: one block lost (a gap)
    k = 9500 // 100 + 5
    blocks[k], blocks[k + 1] = blocks[k + 1], blocks[k]   # test 4: two blocks swapped, recovered by index
    for b in blocks:                                # test 5 (from 1.25 s) is clean
        for pub, values in zip(publishers, signals[:, 100 * b:100 * b + 100]):
            msg = SampleBlock(first_sample_index=100 * b, sample_period_s=1e-4, values_m=values.tolist())
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(b * 10**7, 10**9)
            pub.publish(msg)
        executor.spin_once(timeout_sec=0.005)
    spin_until(executor, lambda: len(listener.features) >= 5, timeout_s=10)
    spin_until(executor, lambda: False, timeout_s=0.5)
    reasons = [f.invalid_reason for f in listener.features if not f.valid]
    assert any("consecutive samples lost" in r for r in reasons)
    assert any("gap" in r for r in reasons)
    assert any("cut short" in r for r in reasons)
    assert sum(f.valid for f in listener.features) == 2      # the reordered and the clean test
    assert listener.health and all(h.clogging.level == 0 and h.gain_loss.level == 0 for h in listener.health)
    for node in (feature, monitor, source, listener.node):
        node.destroy_node()


def test_nodes_run_as_separate_processes(ros_domain_id, ros_context):
    """The installed executables (what `ros2 run` starts) diagnose together over DDS."""
    from rclpy.executors import SingleThreadedExecutor

    prefix = os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
    lib = lambda pkg, exe: next(os.path.join(p, "lib", pkg, exe) for p in prefix  # noqa: E731
                                if os.path.exists(os.path.join(p, "lib", pkg, exe)))
    common = ["--ros-args", "-r", "__ns:=/eha"]
    sim_args = ["-p", "real_time_factor:=2.0", "-p", "gain_loss_pct:=14.0", "-p", "step_test_period_s:=0.3"]
    procs = [subprocess.Popen([sys.executable, lib("ehafdi_sim", "simulator_node"), *common, *sim_args]),
             subprocess.Popen([sys.executable, lib("ehafdi_monitor", "feature_node"), *common]),
             subprocess.Popen([sys.executable, lib("ehafdi_monitor", "monitor_node"), *common])]
    listener = Listener(ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(listener.node)
    try:
        assert spin_until(executor, lambda: len(listener.health) >= 2, timeout_s=40)
        assert all((h.clogging.level, h.gain_loss.level) == (0, 2) for h in listener.health)
    finally:
        # One at a time, upstream first: peers leaving while a participant is deleted can deadlock
        # Fast DDS 2.14 (docs/disturbances.md), which the watchdog ends with status 1. A stop
        # together is tested by the fleet and the launches.
        codes = []
        for p in procs:
            p.send_signal(signal.SIGINT)
            codes.append(p.wait(timeout=10))
        listener.node.destroy_node()
    assert codes == [0, 0, 0]


def test_monitor_process_refuses_a_missing_model(ros_domain_id, tmp_path):
    prefix = os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
    exe = next(os.path.join(p, "lib", "ehafdi_monitor", "monitor_node") for p in prefix
               if os.path.exists(os.path.join(p, "lib", "ehafdi_monitor", "monitor_node")))
    done = subprocess.run([sys.executable, exe, "--ros-args", "-p", f"model_file:={tmp_path / 'no.pt'}"],
                          capture_output=True, text=True, timeout=30)
    assert done.returncode != 0
    assert "does not exist" in done.stderr + done.stdout
