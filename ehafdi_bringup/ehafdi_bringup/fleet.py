"""A fleet of actuators in one process per role, and the fleet summary node.

`ehafdi-stack --fleet FILE` / `--actuators N` runs here. One process hosts the nodes of N
actuators for the roles it is given (simulator: the actuator electronics; feature and monitor:
the monitoring computer; summary: the fleet view), all on one executor: a process and its
executor cost more than one actuator's work (docs/results.md), so N actuators share them.
The decisions are in ehafdi_monitor/core/health/fleet.py; this module builds nodes, spins and publishes.
"""

from __future__ import annotations

import gc
import math
import os
import signal
import sys
import tempfile
import threading
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from ehafdi_bringup.fleet_file import NODES, FleetError, FleetSpec, step_test_offsets
from ehafdi_common.diagnostics import share_diagnostics
from ehafdi_common.node_runner import CLEAN_UP_TIMEOUT_S, clean_up_done, end_if_clean_up_hangs
from ehafdi_monitor.core.health.fleet import LEVEL_NAMES, FleetSummary
from ehafdi_monitor.nodes.fleet_summary_node import FleetSummaryNode, levels_of

ROLES = ("simulator", "feature", "monitor", "summary")
ROLE_NODES = {"simulator": "simulator_node", "feature": "feature_node", "monitor": "monitor_node"}
EXECUTORS = ("events", "single")
CLEAN_UP_PER_NODE_S = 0.2      # more time for a fleet's stop, per node, before it counts as hung

# Fast DDS writers send a heartbeat every 3 s by default, and a reader asks again for a lost sample
# only on a heartbeat; a reliable stream is delivered in order, so every later block waits too.
# Over a link that loses 5 % of its frames the sensor streams then fell further and further behind
# and every health went STALE (tests/network); with 50 ms a loss costs about a round trip.
FASTDDS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="ehafdi_fleet_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
"""
DDS_PROFILE_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"
OK_CHECK_S = 0.2          # how often the spin loop looks for a shutdown of the context


def _node_classes():
    # imported here: a summary-only process needs neither torch nor the compiled physics
    from ehafdi_monitor.nodes import feature_node, monitor_node
    from ehafdi_sim.nodes import simulator_node
    return {"simulator_node": (simulator_node.SimulatorNode, simulator_node.PARAMETERS),
            "feature_node": (feature_node.FeatureNode, feature_node.PARAMETERS),
            "monitor_node": (monitor_node.MonitorNode, monitor_node.PARAMETERS)}


def typed_overrides(actuator: str, node: str, values: dict, table: dict) -> list[Parameter]:
    """Parameter overrides checked against the node's table: a name it does not declare would be
    ignored silently by rclpy, and 12 for a float parameter refused at declaration."""
    out = []
    for name, value in values.items():
        if name not in table:
            raise FleetError(f"{actuator}.{node}: {node} has no parameter {name!r}")
        default = table[name].default
        if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not type(default):
            raise FleetError(f"{actuator}.{node}.{name}: expected a {type(default).__name__}, got {value!r}")
        out.append(Parameter(name, value=value))
    return out


def check_roles(text: str) -> tuple[str, ...]:
    roles = tuple(r.strip() for r in text.split(",") if r.strip())
    unknown = [r for r in roles if r not in ROLES]
    if unknown or not roles:
        raise FleetError(f"roles {text!r}: each one of {', '.join(ROLES)}")
    return roles


class Fleet:
    """The nodes of a fleet process, and when each may start (seconds after the executor starts).

    A simulator starts streaming once an executor spins it. Started one after the other, a share
    of the step-test period apart, the actuators run their tests, and cut their sample blocks, at
    different moments: the monitoring process then meets one window at a time, where tests started
    together would queue there and the last window of N would wait N diagnoses."""

    def __init__(self, nodes: list[Node], start_after_s: dict | None = None):
        self.nodes = nodes
        self.start_after_s = start_after_s or {}
        self._pending = sorted(((self.start_after_s.get(n, 0.0), k) for k, n in enumerate(nodes)), reverse=True)

    def add_due(self, executor, elapsed_s: float) -> float | None:
        """Add every node due by elapsed_s to the executor; the time the next one is due, or None."""
        while self._pending and self._pending[-1][0] <= elapsed_s:
            executor.add_node(self.nodes[self._pending.pop()[1]])
        return self._pending[-1][0] if self._pending else None

    def add_all(self, executor) -> None:
        self.add_due(executor, float("inf"))

    def destroy(self) -> None:
        for node in self.nodes:
            try:
                node.destroy_node()
            except Exception as error:  # noqa: BLE001 - go on destroying the others
                print(f"ehafdi-stack: clean-up: {type(error).__name__}: {error}", file=sys.stderr)


def build_fleet(spec: FleetSpec, roles=ROLES, context=None, on_summary=None) -> Fleet:
    """The nodes of every actuator of the fleet for these roles, a <roles>_diagnostics node that
    publishes all their statuses in one DiagnosticArray a period, and the summary node; the
    simulators' start times spread over their step-test period if spec.stagger_step_tests."""
    classes = _node_classes() if set(roles) & set(ROLE_NODES) else {}
    nodes, start_after_s = [], {}
    try:
        for role in ROLES:
            if role not in roles or role == "summary":
                continue
            node_name = ROLE_NODES[role]
            cls, table = classes[node_name]
            for actuator in spec.actuators:
                overrides = typed_overrides(actuator.name, node_name, actuator.of(node_name), table)
                nodes.append(cls(context=context, namespace=actuator.name, parameter_overrides=overrides))
            if role == "simulator" and spec.stagger_step_tests:
                simulators = nodes[-len(spec.actuators):]
                for k, (simulator, actuator) in enumerate(zip(simulators, spec.actuators)):
                    values = {name: spec.default for name, spec in table.items()} | actuator.of(node_name)
                    period_wall_s = values["step_test_period_s"] / values["real_time_factor"]
                    start_after_s[simulator] = step_test_offsets(len(simulators), period_wall_s)[k]
        members = list(nodes)
        if members:     # every actuator node's statuses in one message a period (share_diagnostics)
            role_names = "_".join(r for r in ROLES if r in roles and r in ROLE_NODES)
            host = Node(f"{role_names}_diagnostics", context=context)
            nodes.append(host)
            share_diagnostics(host, members)
        if "summary" in roles:
            nodes.append(FleetSummaryNode(spec.names, on_summary=on_summary, context=context))
    except Exception:
        Fleet(nodes).destroy()
        raise
    return Fleet(nodes, start_after_s)


def make_executor(kind: str, context=None):
    """The EventsExecutor (rclpy.experimental) by default: it waits in C++ and calls Python only for
    a ready callback, where the SingleThreadedExecutor rebuilds its wait set in Python each time."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    raise FleetError(f"executor {kind!r}: one of {', '.join(EXECUTORS)}")


class FleetConsole:
    """Prints the fleet summary when a level changes, and every interval_s otherwise."""

    def __init__(self, interval_s: float = 10.0, out=sys.stdout):
        self.interval_s, self.out = interval_s, out
        self._last_key, self._last_s = None, -math.inf

    def __call__(self, summary: FleetSummary) -> None:
        key = levels_of(summary)
        now = time.monotonic()
        if key != self._last_key or now - self._last_s >= self.interval_s:
            self._last_key, self._last_s = key, now
            print(f"fleet {summary.text()}", file=self.out, flush=True)
            for view in summary.actuators:
                if view.level != 0:
                    print(f"  {view.name:>16}  {LEVEL_NAMES[view.level]:5}  {view.message}", file=self.out,
                          flush=True)


def use_dds_profile(choice: str) -> str | None:
    """Point Fast DDS at its profile before rclpy starts it: "fleet" the one above (written to a
    temporary file, returned so it can be removed), "none" Fast DDS's defaults, else a file. A
    profile the environment already names is kept."""
    if os.environ.get(DDS_PROFILE_VARIABLE) or choice == "none":
        return None
    if choice != "fleet":
        os.environ[DDS_PROFILE_VARIABLE] = choice
        return None
    handle, path = tempfile.mkstemp(prefix="ehafdi-fastdds-", suffix=".xml")
    with os.fdopen(handle, "w") as f:
        f.write(FASTDDS_PROFILE)
    os.environ[DDS_PROFILE_VARIABLE] = path
    return path


def run_fleet(spec: FleetSpec, roles, executor_kind: str = "events", quiet: bool = False,
              duration_s: float | None = None, ros_argv=None, dds_profile: str = "fleet") -> int:
    """main() of `ehafdi-stack --fleet/--actuators`: build, spin until Ctrl-C, SIGTERM or duration_s, clean up.

    The signals only set a flag. rclpy's own handler raises KeyboardInterrupt wherever Python runs,
    and under the EventsExecutor that may be inside a callback called from C++ (a parameter
    service's, say): there it does not unwind, the process aborts (std::terminate) and leaves DDS
    half torn down."""
    stop = threading.Event()
    written = use_dds_profile(dds_profile)
    try:
        return _run(spec, roles, executor_kind, quiet, duration_s, ros_argv, stop)
    finally:
        if written:
            os.unlink(written)


def _run(spec, roles, executor_kind, quiet, duration_s, ros_argv, stop) -> int:
    rclpy.init(args=ros_argv, signal_handler_options=SignalHandlerOptions.NO)
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    fleet = None
    try:
        console = None if quiet else FleetConsole()
        fleet = build_fleet(spec, roles, on_summary=console)
        executor = make_executor(executor_kind)
    except Exception as error:  # noqa: BLE001 - a bad parameter, a missing model: say it, exit non-zero
        print(f"ehafdi-stack: {error}", file=sys.stderr)
        if fleet is not None:
            fleet.destroy()
        rclpy.try_shutdown()
        return 1
    print(f"ehafdi-stack: {len(spec.actuators)} actuators, roles {','.join(roles)}, {executor_kind} executor, "
          f"{len(fleet.nodes)} nodes", flush=True)
    # Everything built so far (torch, the models, the nodes) lives as long as the process: out of
    # the collector's sight, its full collections need not walk it again and again.
    gc.collect()
    gc.freeze()
    started = time.monotonic()
    deadline = math.inf if duration_s is None else started + duration_s
    try:
        next_due = fleet.add_due(executor, 0.0)
        ok_checked = -math.inf
        while not stop.is_set():
            now = time.monotonic()
            if now >= deadline:
                break
            # spin_once runs one callback: the context's lock, taken per callback, cost 4 % of a
            # feature process, so the shutdown is looked for every OK_CHECK_S instead
            if now - ok_checked >= OK_CHECK_S:
                if not rclpy.ok():
                    break
                ok_checked = now
            timeout = OK_CHECK_S if next_due is None else min(OK_CHECK_S, max(0.0, started + next_due - now))
            executor.spin_once(timeout_sec=timeout)
            if next_due is not None:
                next_due = fleet.add_due(executor, time.monotonic() - started)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        end_if_clean_up_hangs(CLEAN_UP_TIMEOUT_S + CLEAN_UP_PER_NODE_S * len(fleet.nodes))
        fleet.destroy()
        rclpy.try_shutdown()
        clean_up_done()
    return 0


__all__ = ["EXECUTORS", "NODES", "ROLES", "Fleet", "FleetConsole", "FleetSummaryNode", "build_fleet", "check_roles",
           "make_executor", "run_fleet", "typed_overrides"]
