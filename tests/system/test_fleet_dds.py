"""A fleet of actuators over real Fast DDS: one process (or one executor) per role for N actuators,
one /diagnostics status per actuator, and the fleet summary on /fleet_health. Each test runs on
its own ROS_DOMAIN_ID with a private Context."""

import functools
import os
import subprocess
import sys
import time

import pytest
import yaml

from helpers import ros
from helpers.processes import interrupt_all
from helpers.ros import stamp_s

spin_until = functools.partial(ros.spin_until, timeout_s=40.0, period_s=0.05)
# real time: the monitors here run on the wall clock, which a faster simulator would run ahead of
FAST = {"real_time_factor": 1.0, "block_period_s": 0.02, "step_test_period_s": 0.3}
# actuator: (clogging %, gain loss %) and the health status level they must give
FAULTS = {"left_aileron": ((0.0, 0.0), "OK"), "rudder": ((12.0, 0.0), "WARN"), "spoiler": ((0.0, 21.0), "ERROR")}


def fleet_document(history_dir, simulator=None, monitor=None, faults=FAULTS):
    return {"defaults": {"simulator_node": {**FAST, **(simulator or {})},
                         "monitor_node": {"history_dir": str(history_dir), **(monitor or {})}},
            "actuators": {name: {"simulator_node": {"clogging_pct": c, "gain_loss_pct": g}}
                          for name, ((c, g), _) in faults.items()}}


class FleetListener:
    """Every "<actuator>: EHA health" status on /diagnostics, and /fleet_health."""

    def __init__(self, context, name="fleet_listener"):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node

        from ehafdi_common.contract import FLEET_HEALTH, FLEET_HEALTH_QOS
        from ehafdi_msgs.msg import FleetHealth

        self.node = Node(name, context=context)
        self.statuses, self.summaries = {}, []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 100)
        self.node.create_subscription(FleetHealth, FLEET_HEALTH, self.summaries.append, FLEET_HEALTH_QOS)

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if status.name.endswith(": EHA health"):
                self.statuses.setdefault(status.name, []).append(status)

    def level(self, actuator):
        from diagnostic_msgs.msg import DiagnosticStatus
        names = {DiagnosticStatus.OK: "OK", DiagnosticStatus.WARN: "WARN", DiagnosticStatus.ERROR: "ERROR",
                 DiagnosticStatus.STALE: "STALE"}
        seen = self.statuses.get(f"{actuator}: EHA health")
        return names[seen[-1].level] if seen else None

    def last(self):
        return self.summaries[-1] if self.summaries else None


def _counts(summary):
    return (summary.ok, summary.warn, summary.error, summary.stale)


@pytest.fixture
def fleet_executor(ros_context):
    """An EventsExecutor, as ehafdi-stack --fleet uses, and the nodes to destroy after the test."""
    from ehafdi_bringup.fleet import make_executor

    executor = make_executor("events", ros_context)
    made = []
    yield executor, made
    for node in made:
        node.destroy_node()
    executor.shutdown()


def test_one_executor_for_every_role_gives_each_actuator_its_status_and_a_summary(ros_context, fleet_executor,
                                                                                   tmp_path):
    from ehafdi_bringup.fleet import build_fleet
    from ehafdi_bringup.fleet_file import parse_fleet
    from ehafdi_msgs.msg import FleetHealth

    executor, made = fleet_executor
    fleet = build_fleet(parse_fleet(fleet_document(tmp_path)), context=ros_context)
    listener = FleetListener(ros_context)
    made.extend([*fleet.nodes, listener.node])
    executor.add_node(listener.node)
    fleet.add_all(executor)
    want = {name: level for name, (_, level) in FAULTS.items()}
    assert spin_until(executor, lambda: all(listener.level(n) == level for n, level in want.items())
                      and listener.last() is not None and _counts(listener.last()) == (1, 1, 1, 0))
    # one health status per actuator, named after it, hardware_id = its namespace
    assert set(listener.statuses) == {f"{n}: EHA health" for n in FAULTS}
    assert all(s.hardware_id == name.split(":")[0] for name, seen in listener.statuses.items() for s in seen)
    summary = listener.last()
    assert (summary.actuators, summary.worst_actuator, summary.worst_status) == (3, "spoiler", FleetHealth.ERROR)
    assert list(summary.names) == ["spoiler", "rudder", "left_aileron"] and list(summary.statuses) == [2, 1, 0]
    assert "gain loss level 3" in summary.worst_message and abs(summary.damage_pct[0] - 21.0) < 0.5
    # latched: a reader that joins now gets the last summary at once
    late = FleetListener(ros_context, "late_fleet_listener")
    made.append(late.node)
    executor.add_node(late.node)
    assert spin_until(executor, lambda: late.last() is not None, timeout_s=3.0)
    assert late.last().actuators == 3


def test_an_actuator_whose_stream_stops_turns_stale_in_the_summary(ros_context, fleet_executor, tmp_path):
    from ehafdi_bringup.fleet import build_fleet
    from ehafdi_bringup.fleet_file import parse_fleet
    from ehafdi_msgs.msg import FleetHealth

    executor, made = fleet_executor
    fleet = build_fleet(parse_fleet(fleet_document(tmp_path, monitor={"stale_timeout_s": 1.0})), context=ros_context)
    listener = FleetListener(ros_context)
    made.extend([*fleet.nodes, listener.node])
    executor.add_node(listener.node)
    fleet.add_all(executor)
    assert spin_until(executor, lambda: listener.last() is not None and _counts(listener.last()) == (1, 1, 1, 0))
    spoiler = next(n for n in fleet.nodes if n.get_namespace() == "/spoiler" and n.get_name() == "simulator_node")
    executor.remove_node(spoiler)          # its sensor stream stops
    stopped = time.monotonic()
    assert spin_until(executor, lambda: _counts(listener.last()) == (1, 1, 0, 1), timeout_s=8.0)
    assert time.monotonic() - stopped < 1.0 + 2 * 1.0 + 1.0     # timeout, two status periods, slack
    summary = listener.last()
    # STALE ranks above WARN: the actuator that stopped is still the worst
    assert (summary.worst_actuator, summary.worst_status) == ("spoiler", FleetHealth.STALE)


def test_a_fleet_process_publishes_all_its_statuses_in_one_message_a_period(ros_context, fleet_executor, tmp_path):
    """Three actuators' simulator, feature and monitor nodes on one executor: one DiagnosticArray
    a period carries every node's statuses (3 + 3 + 2 x 3), not one message per node; the
    monitor's other periodic work goes on with it: a health gone stale is published again, not
    current."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node

    from ehafdi_bringup.fleet import build_fleet
    from ehafdi_bringup.fleet_file import parse_fleet
    from ehafdi_common.contract import HEALTH, HEALTH_QOS
    from ehafdi_msgs.msg import Health

    executor, made = fleet_executor
    fleet = build_fleet(parse_fleet(fleet_document(tmp_path, monitor={"stale_timeout_s": 1.0})),
                        roles=("simulator", "feature", "monitor"), context=ros_context)
    listener = Node("diagnostics_listener", context=ros_context)
    arrays, health = [], []
    listener.create_subscription(DiagnosticArray, "/diagnostics", lambda m: arrays.append((time.monotonic(), m)), 100)
    listener.create_subscription(Health, f"/spoiler/{HEALTH}", health.append, HEALTH_QOS)
    made.extend([*fleet.nodes, listener])
    executor.add_node(listener)
    fleet.add_all(executor)
    names = {f"{a}{what}" for a in FAULTS
             for what in (": simulator", "/feature_node: sensor input", ": EHA health", ": EHA prognosis")}
    assert spin_until(executor, lambda: sum(1 for _, m in arrays if {s.name for s in m.status} == names) >= 3)
    first = next(k for k, (_, m) in enumerate(arrays) if {s.name for s in m.status} == names)
    later = arrays[first:]
    assert all(len(m.status) == len(names) == 12 for _, m in later)
    gaps = [b - a for (a, _), (b, _) in zip(later, later[1:])]
    assert all(0.7 < gap < 1.3 for gap in gaps), gaps            # one message a period, not one per node
    assert spin_until(executor, lambda: any(h.current for h in health))
    spoiler = next(n for n in fleet.nodes if n.get_namespace() == "/spoiler" and n.get_name() == "simulator_node")
    executor.remove_node(spoiler)          # its sensor stream stops
    assert spin_until(executor, lambda: not health[-1].current, timeout_s=5.0)


def _stack(*arguments, env=None):
    return subprocess.Popen([sys.executable, "-m", "ehafdi_bringup.stack", *arguments], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_ehafdi_stack_fleet_as_two_computers_spreads_the_step_tests(ros_domain_id, ros_context, tmp_path):
    """The actuator electronics and the monitoring computer as two processes (fleet.launch.py's
    layout): the summary is right, each actuator's windows come a share of the period apart, a
    Ctrl-C stops both cleanly."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from ehafdi_msgs.msg import Health

    fleet_file = tmp_path / "fleet.yaml"
    fleet_file.write_text(yaml.safe_dump(fleet_document(tmp_path, simulator={"real_time_factor": 1.0,
                                                                               "block_period_s": 0.05,
                                                                               "step_test_period_s": 0.5})))
    procs = [_stack("--fleet", str(fleet_file), "--roles", "simulator"),
             _stack("--fleet", str(fleet_file), "--roles", "feature,monitor,summary", "--quiet")]
    listener = FleetListener(ros_context)
    health = {name: [] for name in FAULTS}
    reader = Node("health_reader", context=ros_context)
    from ehafdi_common.contract import HEALTH_QOS
    for name in FAULTS:
        reader.create_subscription(Health, f"/{name}/health", health[name].append, HEALTH_QOS)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(listener.node)
    executor.add_node(reader)
    try:
        assert spin_until(executor, lambda: listener.last() is not None and _counts(listener.last()) == (1, 1, 1, 0)
                          and all(len(h) >= 3 for h in health.values()), timeout_s=90.0), \
            [p.stdout.read() if p.poll() is not None else "running" for p in procs]
        # the step instants of the three actuators, folded into one 0.5 s period: a third apart
        phases = sorted(stamp_s(h[-1].window_start) % 0.5 for h in health.values())
        gaps = [b - a for a, b in zip(phases, phases[1:])] + [phases[0] + 0.5 - phases[-1]]
        assert min(gaps) > 0.5 / 3 / 2, phases
        codes = interrupt_all(procs)
    finally:
        interrupt_all(procs)
        reader.destroy_node()
        listener.node.destroy_node()
    assert codes == [0, 0]
    output = procs[0].stdout.read()
    assert "3 actuators, roles simulator, events executor" in output and "Traceback" not in output


@pytest.mark.parametrize("document,code,words", [
    ({"actuators": {"a-b": {}}}, 2, "ROS name token"),
    ({"actuators": {"a": {"simulator_node": {"clogging": 12.0}}}}, 1, "simulator_node has no parameter 'clogging'"),
])
def test_a_bad_fleet_file_stops_ehafdi_stack_with_the_reason(ros_domain_id, tmp_path, document, code, words):
    fleet_file = tmp_path / "fleet.yaml"
    fleet_file.write_text(yaml.safe_dump(document))
    proc = _stack("--fleet", str(fleet_file), "--roles", "simulator,monitor")
    output, _ = proc.communicate(timeout=60)
    assert proc.returncode == code and words in output, output


def test_parameter_values_are_checked_against_the_node_tables():
    from ehafdi_bringup.fleet import typed_overrides
    from ehafdi_bringup.fleet_file import FleetError
    from ehafdi_monitor.nodes import monitor_node

    table = monitor_node.PARAMETERS
    [p] = typed_overrides("a", "monitor_node", {"stale_timeout_s": 2}, table)   # a whole number for a float
    assert p.value == 2.0 and isinstance(p.value, float)
    with pytest.raises(FleetError, match="a.monitor_node.stale_timeout_s: expected a float"):
        typed_overrides("a", "monitor_node", {"stale_timeout_s": "3"}, table)
    with pytest.raises(FleetError, match="monitor_node has no parameter 'stale_timeout'"):
        typed_overrides("a", "monitor_node", {"stale_timeout": 3.0}, table)


def test_the_fleet_launch_file_starts_the_two_computers():
    """Where launch is installed (the ros:jazzy container), the launch file's processes; natively
    the launch system is not on PyPI (tests/unit/test_packaging.py checks the file statically)."""
    pytest.importorskip("launch_ros")
    import importlib.util

    from launch import LaunchContext

    from helpers.paths import REPO
    path = REPO / "ehafdi_bringup" / "launch" / "fleet.launch.py"
    spec = importlib.util.spec_from_file_location("fleet_launch", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    context = LaunchContext()
    for entity in description.entities[:-1]:
        entity.visit(context)
    processes = module.fleet_processes(context)
    assert len(processes) == 2
    context.launch_configurations["layout"] = "one_process"
    assert len(module.fleet_processes(context)) == 1
    assert os.path.basename(context.launch_configurations["fleet_file"]) == "fleet.yaml"
