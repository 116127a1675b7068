"""ehafdi-stack: simulator, feature and monitor nodes on one executor, with the live health state.

For machines without the ROS command line. Accepts --ros-args (remaps, parameters); the nodes
run under the namespace `eha` unless remapped. --demo commissions a unit new to the monitor, flies
it healthy (its operational baseline), injects growing faults on step tests, then flies it worn
(the in-flight diagnosis, from the commands alone), and stops at the end.

A fleet: --fleet FILE (per-actuator parameters, ehafdi_bringup/config/fleet.yaml) or --actuators N
runs the nodes of every actuator, in its own namespace, for the roles given by --roles (simulator,
feature, monitor, summary; all by default), on one executor (ehafdi_bringup/fleet.py). The fleet's view is
on /diagnostics (one status per actuator) and /fleet_health.
"""

from __future__ import annotations

import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from ehafdi_bringup.fleet import EXECUTORS, ROLES, check_roles, run_fleet
from ehafdi_bringup.fleet_file import FleetError, load_fleet_file, numbered_fleet
from ehafdi_bringup.flight import flight_parameters
from ehafdi_common.cli import ArgumentParser, fail, positive_float, positive_int
from ehafdi_common.contract import DIAGNOSTICS, HEALTH, HEALTH_QOS
from ehafdi_monitor.core.diagnosis.diagnoser import VERDICTS
from ehafdi_monitor.nodes.feature_node import FeatureNode
from ehafdi_monitor.nodes.monitor_node import MonitorNode
from ehafdi_msgs.msg import FaultHealth, Health, StepFeatures
from ehafdi_sim.nodes.simulator_node import SimulatorNode

NAMESPACE = "eha"
LEVEL_NAMES = {DiagnosticStatus.OK: "OK", DiagnosticStatus.WARN: "WARN", DiagnosticStatus.ERROR: "ERROR",
               DiagnosticStatus.STALE: "STALE"}
# (clogging, gain loss) in percent, and other simulator parameters, each held for
# DEMO_TESTS_PER_STAGE step tests; the last stage is a worn seal the fault model does not know.
DEMO_STAGES = ((0.0, 0.0, {}), (4.0, 0.0, {}), (8.0, 0.0, {}), (12.0, 0.0, {}), (17.0, 0.0, {}), (17.0, 7.0, {}),
               (17.0, 14.0, {}), (17.0, 21.0, {}), (0.0, 21.0, {}), (0.0, 7.0, {"leakage_factor": 1000.0}))
DEMO_TESTS_PER_STAGE = 3
# In flight, no step test: after commissioning the unit flies the active preset healthy (its first
# operational windows refine its baseline), and after the step stages it flies both presets worn.
DEMO_BASELINE_FLIGHT_S = 22.0
DEMO_WORN_FLIGHT = (("active", 6.0, 12.0, 8.0), ("gentle", 6.0, 12.0, 8.0))   # preset, s, clogging, gain loss
DEMO_NOISE_M = (10e-6, 1e-6)   # the paper's robustness test (Table III)
# The demo's actuator is a unit as built, drawn from the tolerance table, and new to the monitor
# at every run (its serial says when it was installed): it is commissioned on its first healthy
# step tests, and its faults are then counted from that baseline. The history keeps every run's.
DEMO_UNIT_SEED = 7


VERDICT_NAMES = {getattr(Health, f"VERDICT_{name.upper()}"): name for name in VERDICTS}


class HealthConsole(Node):
    """Prints each health message as one line a person can read.

    In the stack it reads the injected faults from the simulator and the status from the monitor
    directly, so each line shows the status that this very diagnosis produced.
    """

    def __init__(self, simulator: SimulatorNode | None = None, monitor: MonitorNode | None = None, **node_kwargs):
        super().__init__("health_console", **node_kwargs)
        self.simulator, self.monitor = simulator, monitor
        self.status = "STALE"
        self.diagnoses = 0         # counted, not kept: the console runs for as long as the stack
        self._last_window = -1
        self.create_subscription(Health, HEALTH, self._on_health, HEALTH_QOS)
        self.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_diagnostics, 10)
        print(f"{'sim t':>7} {'window':<6} | {'injected':^13} | {'clogging':^20} | {'gain loss':^20} | "
              f"{'verdict':<10} {'status':<5} unit", flush=True)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.hardware_id == self.get_namespace().strip("/") and "health" in status.name:
                self.status = LEVEL_NAMES.get(status.level, str(status.level))

    def _on_health(self, msg: Health) -> None:
        # the last health republished because no current one came in time is no new diagnosis
        again = not msg.current and msg.window_index == self._last_window
        self._last_window = msg.window_index
        if not again:
            self.diagnoses += 1
        injected = ""
        if self.simulator is not None:
            faults = self.simulator.actuator.faults
            injected = f"{faults.clogging * 100:4.1f} % {faults.gain_loss * 100:4.1f} %"
        window_s = msg.window_start.sec + msg.window_start.nanosec * 1e-9
        if self.simulator is not None:
            window_s -= self.simulator.epoch_ns * 1e-9
        if self.monitor is not None:
            self.status = LEVEL_NAMES.get(self.monitor.status().level, "?")
        verdict = VERDICT_NAMES.get(msg.verdict, str(msg.verdict))
        kind = "flight" if msg.window_kind == StepFeatures.WINDOW_OPERATIONAL else "step"
        print(f"{window_s:7.2f} {kind:<6} | {injected:^13} | {_fault_text(msg.clogging)} | {_fault_text(msg.gain_loss)} | "
              f"{verdict:<10} {self.status:<5} {_unit_text(msg)}"
              + (f"  ({msg.reason.split(':')[0]})" if msg.reason else "")
              + ("  (republished: no current diagnosis)" if again else ""), flush=True)


def _unit_text(msg: Health) -> str:
    """The unit's state after this window: commissioning k/N, commissioned, or not."""
    if msg.commissioning_windows_needed:
        return f"commissioning {msg.commissioning_windows_done}/{msg.commissioning_windows_needed}"
    return "commissioned" if msg.commissioned else "not commissioned"


def _fault_text(fault) -> str:
    """'L2  12.04 ± 0.060 %': the published level, the magnitude and its standard uncertainty."""
    if fault.withheld_reason:
        return f"{'-   withheld':<20}"
    if fault.level == FaultHealth.LEVEL_UNKNOWN:
        return f"{'L?  not named':<20}"
    return f"L{fault.level} {fault.magnitude_pct:6.2f} ± {fault.sigma_pct:5.3f} %"


class DemoScript:
    """Runs the demo's phases on the simulator: step tests (a number of them at set faults) and
    flights (a preset for a time, step tests off), each phase's parameters set as it begins."""

    def __init__(self, simulator: SimulatorNode, stages=DEMO_STAGES, tests_per_stage=DEMO_TESTS_PER_STAGE,
                 healthy_tests: int = 0, baseline_flight_s: float = DEMO_BASELINE_FLIGHT_S,
                 worn_flight=DEMO_WORN_FLIGHT):
        self.simulator = simulator
        undo = {name: 1.0 for stage in stages for name in stage[2]}
        steps = {**flight_parameters("steps")["simulator_node"], "step_test_period_s": simulator.schedule.period_s}
        self.phases = [("tests", healthy_tests, {"clogging_pct": 0.0, "gain_loss_pct": 0.0})] if healthy_tests else []
        if baseline_flight_s > 0:
            self.phases += [("flight", baseline_flight_s, flight_parameters("active", step_tests=False)["simulator_node"]),
                            ("hold", 0.5, {**steps, "step_test_period_s": 0.0})]
        for k, (clogging, gain_loss, others) in enumerate(stages):
            first = {**steps} if k == 0 else {}
            self.phases.append(("tests", tests_per_stage, {**first, "clogging_pct": clogging, "gain_loss_pct": gain_loss,
                                                           **undo, **others}))
        for preset, seconds, clogging, gain_loss in worn_flight:
            self.phases.append(("flight", seconds, {**flight_parameters(preset, step_tests=False)["simulator_node"],
                                                    "clogging_pct": clogging, "gain_loss_pct": gain_loss, **undo}))
        self.phase = -1
        self.done = False
        self._began_s, self._tests0 = 0.0, 0
        simulator.create_timer(0.02, self._tick)

    def _tests_started(self) -> int:
        """Step tests started by 0.1 s from now: a phase of them ends 0.1 s before the step after
        its last, when that one's window (0.2 s) has closed and before the next one's rest."""
        schedule = self.simulator.schedule
        if schedule.period_s <= 0:
            return 0
        return int((self.simulator.sim_time_s + 0.1 - schedule.first_step_s) // schedule.period_s) + 1

    def _tick(self) -> None:
        if self.done:
            return
        if self.phase >= 0:
            kind, length, _ = self.phases[self.phase]
            finished = (self._tests_started() - self._tests0 >= length if kind == "tests"
                        else self.simulator.sim_time_s - self._began_s >= length)
            if not finished:
                return
        self.phase += 1
        if self.phase >= len(self.phases):
            self.done = True
            return
        kind, length, values = self.phases[self.phase]
        self._began_s = self.simulator.sim_time_s
        self.simulator.set_parameters_atomically([Parameter(name, value=value) for name, value in values.items()])
        self._tests0 = self._tests_started()      # the phase's first test is the one about to start
        if kind == "flight":
            print(f"demo: in flight, {values.get('command_band_hz')} Hz at {values.get('command_rms_mm')} mm RMS, "
                  f"no step test, for {length:g} s", flush=True)
        elif kind == "tests" and "step_test_period_s" in values and self.phase:
            print("demo: on the ground again, step tests", flush=True)


def build_stack(context=None, namespace: str = NAMESPACE, cli_args=None, console: bool = True,
                parameters: dict | None = None):
    """The three nodes (and the console) in one namespace; --ros-args remaps still apply.

    parameters: {node name: {parameter: value}} overrides, e.g. {"simulator_node": {"clogging_pct": 10.0}}.
    """
    kwargs = {"context": context, "namespace": namespace, "cli_args": cli_args}

    def overrides(name):
        return {"parameter_overrides": [Parameter(k, value=v) for k, v in (parameters or {}).get(name, {}).items()]}

    simulator = SimulatorNode(**kwargs, **overrides("simulator_node"))
    monitor = MonitorNode(**kwargs, **overrides("monitor_node"))
    nodes = [simulator, FeatureNode(**kwargs, **overrides("feature_node")), monitor]
    if console:
        nodes.append(HealthConsole(simulator, monitor, **kwargs))
    return nodes


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ros_args = rclpy.utilities.remove_ros_args(["ehafdi-stack", *argv])[1:]
    parser = ArgumentParser(prog="ehafdi-stack", description=__doc__)
    parser.add_argument("--demo", action="store_true", help="inject growing faults, show the health, then stop")
    parser.add_argument("--quiet", action="store_true", help="do not print the health state")
    fleet = parser.add_argument_group("fleet", "N actuators, each in its own namespace (ehafdi_bringup/fleet.py)")
    fleet.add_argument("--fleet", metavar="FILE.yaml", help="the fleet's actuators and their parameters")
    fleet.add_argument("--actuators", metavar="N", type=positive_int, help="N healthy actuators eha_01 ... (no --fleet)")
    fleet.add_argument("--roles", default=",".join(ROLES),
                       help=f"the nodes this process hosts, comma-separated: {', '.join(ROLES)} (default: all)")
    fleet.add_argument("--executor", choices=EXECUTORS, default="events", help="default: events")
    fleet.add_argument("--duration", metavar="S", type=positive_float, help="stop after S seconds")
    fleet.add_argument("--dds-profile", default="fleet", metavar="fleet|none|FILE.xml",
                       help="Fast DDS profile: fleet (default: writers heartbeat every 50 ms, for lossy links), "
                            "none (Fast DDS defaults) or a file; FASTRTPS_DEFAULT_PROFILES_FILE, if set, wins")
    args = parser.parse_args(ros_args)
    if args.fleet or args.actuators is not None:
        return _fleet_main(parser, args, argv)
    rclpy.init(args=["ehafdi-stack", *argv])
    serial = time.strftime("EHA-DEMO-%Y%m%dT%H%M%S", time.gmtime()) if args.demo else ""
    try:
        nodes = build_stack(console=not args.quiet or args.demo, parameters=_demo_parameters(serial) if serial else None)
    except Exception as error:  # noqa: BLE001 - a missing model file etc.: say it, exit non-zero
        print(f"ehafdi-stack: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    executor = SingleThreadedExecutor()
    for node in nodes:
        executor.add_node(node)
    demo = None
    if serial:
        commission = nodes[2].monitor.commission_windows
        demo = DemoScript(nodes[0], healthy_tests=commission)
        print(f"demo: unit {serial} (drawn from the tolerance table, unit_seed {DEMO_UNIT_SEED}), new to "
              f"the monitor: commissioned on its first {commission} step tests, flown healthy for "
              f"{DEMO_BASELINE_FLIGHT_S:g} s (its first operational windows refine the baseline), then "
              f"{len(DEMO_STAGES)} fault stages of {DEMO_TESTS_PER_STAGE} step tests each, counted from its baseline "
              f"(a 0.01 m step every {nodes[0].schedule.period_s:g} s), then flown worn, "
              + ", ".join(f"{p} for {t:g} s" for p, t, _, _ in DEMO_WORN_FLIGHT) +
              f" (diagnosed from the commands alone); sensor noise jack {DEMO_NOISE_M[0] * 1e6:g} um, spool "
              f"{DEMO_NOISE_M[1] * 1e6:g} um", flush=True)
    try:
        while rclpy.ok() and not (demo and demo.done):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if demo:
            print(f"demo finished: {nodes[3].diagnoses} diagnoses", flush=True)
        if rclpy.ok():
            nodes[2].finish_evidence(executor)   # its last file, with the feature node's blocks
        for node in nodes:
            try:
                node.destroy_node()
            except Exception as error:  # noqa: BLE001 - the others are destroyed all the same
                print(f"ehafdi-stack: clean-up of {type(node).__name__}: {type(error).__name__}: {error}",
                      file=sys.stderr)
        rclpy.try_shutdown()
    return 0


def _demo_parameters(serial: str) -> dict:
    return {"simulator_node": {"unit_seed": DEMO_UNIT_SEED, "unit_serial": serial,
                               "noise_jack_sigma_m": DEMO_NOISE_M[0], "noise_spool_sigma_m": DEMO_NOISE_M[1]},
            "feature_node": flight_parameters("active")["feature_node"],      # operational windows cut
            "monitor_node": {"unit_serial": serial}}


def _fleet_main(parser, args, argv) -> int:
    if args.demo:
        parser.error("--demo runs one actuator; not with --fleet or --actuators")
    if args.fleet and args.actuators is not None:
        parser.error("--fleet FILE or --actuators N, not both")
    try:
        spec = load_fleet_file(args.fleet) if args.fleet else numbered_fleet(args.actuators)
        roles = check_roles(args.roles)
    except FleetError as error:     # a YAML error spans lines: one line, as every refusal
        return fail("ehafdi-stack", " ".join(str(error).split()))
    return run_fleet(spec, roles, args.executor, quiet=args.quiet, duration_s=args.duration,
                     ros_argv=["ehafdi-stack", *argv], dds_profile=args.dds_profile)


if __name__ == "__main__":
    sys.exit(main())
