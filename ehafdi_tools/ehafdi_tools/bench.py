"""ehafdi-bench: the performance figures of docs/architecture.md §5, measured in one run, as JSON."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np
from tqdm import tqdm

from ehafdi_common.cli import ArgumentParser, non_negative_int, positive_float, positive_int
from ehafdi_common.ros_domains import LOCALHOST, benchmark_domain, isolated_environment
from ehafdi_monitor.core.cascade.cascade import FAULTS, level_from_pct
from ehafdi_physics import model
from ehafdi_physics.faults import faulted_gains
from ehafdi_physics.parameters import EhaParameters
from ehafdi_physics.step_test import STEP_M, WINDOW_S, simulate_step_tests
from ehafdi_sim.core.actuator import Actuator

SECTIONS = ("simulation", "diagnosis", "feature_node", "ros", "evidence", "in_flight")
# The fleet run (--fleet N): faults (clogging, gain loss in %) given in turn to the actuators, each
# well inside its level, so every diagnosis can be checked; the noise of the paper's Table III.
FLEET_CASES = ((0.0, 0.0), (7.0, 0.0), (0.0, 12.0), (17.0, 0.0), (2.0, 7.0), (12.0, 17.0))
FLEET_NOISE_M = (10e-6, 1e-6)
FLEET_ROLES = ("simulator", "feature", "monitor", "summary")
FLEET_BLOCK_S = 0.1       # the sensor blocks of config/fleet.yaml
EVIDENCE_TARGET_PCT = 0.2  # of a core per actuator, at one alarm a minute
LATENCY_TARGET_MS = 20.0
# Diagnoses in each actuator's history before a fleet run: the prognoser's full window (400) and
# then some, as after hours of service, so the run measures its steady state, not its first minute.
PRELOADED_DIAGNOSES = 480
# The share of a core (and of the machine) a real-time fleet may plan to use: the rest is headroom,
# so a window rarely waits for a core, and room for the system.
PLANNED_UTILISATION = 0.8


def _best_of(repeats: int, run) -> float:
    """Shortest wall time of several runs: the least disturbed by the rest of the machine."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


PLANT_OPTIONS_ON = {"valve_law": "orifice", "bulk_modulus_mpa": 1200.0, "stribeck": True}


def bench_simulation(batch_size: int = 2000, real_time_s: float = 2.0) -> dict:
    params = EhaParameters()
    simulate_step_tests(0.0, 0.0)   # compile (or load the cache) outside the timing

    # One actuator in 10 ms blocks, as the simulator node runs it.
    actuator = Actuator()
    block = np.full(100, STEP_M)
    blocks = int(real_time_s / 0.01)
    elapsed = _best_of(3, lambda: [actuator.advance(block) for _ in range(blocks)])
    real_time_factor = real_time_s / elapsed
    # The same with every plant option of docs/model.md §11 on (the general jack's Newton step).
    plant = Actuator()
    plant.set_changes(**PLANT_OPTIONS_ON)
    plant.advance(block)
    elapsed = _best_of(3, lambda: [plant.advance(block) for _ in range(blocks)])
    plant_real_time_factor = real_time_s / elapsed

    rng = np.random.default_rng(0)
    clogging, gain_loss = rng.uniform(0, 0.25, batch_size), rng.uniform(0, 0.25, batch_size)
    elapsed = _best_of(2, lambda: simulate_step_tests(clogging, gain_loss, noise_jack_m=1e-5,
                                                       noise_spool_m=1e-6, seed=np.arange(batch_size)))
    responses_per_s = batch_size / elapsed

    # Baseline: the same kernel source run by CPython on numpy scalars, one step at a time.
    baseline_samples = 200   # 20 ms of one response; cost per step is flat, so it extrapolates
    state = model.initial_state(1)
    gains = [np.atleast_1d(g).astype(float) for g in faulted_gains(params, 0.0, 0.0)]
    outputs = [np.empty((1, baseline_samples)) for _ in range(3)]
    command = np.full((1, baseline_samples), STEP_M)
    empty = np.zeros((1, 0))
    constants, steps = model.kernel_setup(params, 10_000.0)
    elapsed = _best_of(1, lambda: model.interpreted_kernel()(state, *gains, constants, command,
                                                           empty, empty, steps, *outputs, model.ANALOG,
                                                           np.ones(1), np.zeros(1), np.empty((1, baseline_samples)),
                                                           np.empty((1, baseline_samples))))
    baseline_step_s = elapsed / (baseline_samples * steps)
    steps_per_response = int(round(WINDOW_S * 10_000.0)) * steps
    baseline_responses_per_s = 1.0 / (baseline_step_s * steps_per_response)
    return {
        "one_actuator_real_time_factor": round(real_time_factor, 1),
        "one_actuator_target_real_time_factor": 50,
        "one_actuator_plant_options_on_real_time_factor": round(plant_real_time_factor, 1),
        "one_actuator_plant_options_on_target_real_time_factor": 20,
        "plant_options_on_vs_off": round(plant_real_time_factor / real_time_factor, 3),
        "batch_step_responses_per_s": round(responses_per_s, 1),
        "batch_target_step_responses_per_s": 500,
        "batch_size": batch_size,
        "baseline_interpreted_step_responses_per_s": round(baseline_responses_per_s, 3),
        "batch_speedup_vs_baseline": round(responses_per_s / baseline_responses_per_s, 0),
        "one_actuator_speedup_vs_baseline": round(real_time_factor * baseline_responses_per_s * WINDOW_S, 0),
    }


def bench_diagnosis(windows: int = 100) -> dict:
    """One diagnosis as the nodes run it, on fresh noisy windows: the features of the window, then
    the cascade and the refinement. The paper's cascade alone is the baseline of the same run."""
    from ehafdi_monitor.core.diagnosis.diagnoser import Diagnoser, WindowTraces
    from ehafdi_monitor.core.windows.windowing import features_of_window
    from ehafdi_tools.offline import simulated_windows

    diagnoser = Diagnoser.from_file()
    rng = np.random.default_rng(2)
    faults = rng.uniform(0, 0.25, (2, windows))
    times = {"features": [], "cascade": [], "diagnosis": []}
    for _, window in simulated_windows(faults[0], faults[1], noise_jack_m=10e-6, noise_spool_m=1e-6,
                                       seed=np.arange(windows)):
        t0 = time.perf_counter()
        raw = features_of_window(window)
        t1 = time.perf_counter()
        diagnoser.paper_verdict(raw)
        t2 = time.perf_counter()
        diagnoser.diagnose(raw, WindowTraces.of_window(window))
        t3 = time.perf_counter()
        times["features"].append(t1 - t0)
        times["cascade"].append(t2 - t1)
        times["diagnosis"].append(t3 - t2 + t1 - t0)
    ms = {k: np.array(v) * 1e3 for k, v in times.items()}
    return {"windows": windows,
            "features_ms_median": round(float(np.median(ms["features"])), 3),
            "paper_cascade_ms_median": round(float(np.median(ms["cascade"])), 3),
            "diagnosis_ms_median": round(float(np.median(ms["diagnosis"])), 3),
            "diagnosis_ms_p99": round(float(np.percentile(ms["diagnosis"], 99)), 3),
            "diagnosis_vs_paper_cascade": round(float(np.median(ms["diagnosis"])
                                                      / np.median(ms["features"] + ms["cascade"])), 2),
            "diagnosis_target_ms_median": 2.0, "diagnosis_target_ms_p99": 100.0}


def bench_feature_node(stream_s: float = 10.0, rate_hz: float = 10_000.0, block_s: float = 0.01,
                       step_test_period_s: float = 0.25, model_file: str = "", domain_id: int | None = None,
                       repeats: int = 3) -> dict:
    """CPU of the feature node's callback path (alignment, windows with repair, features, message
    construction and publishing) for one actuator's stream: the simulated healthy actuator with the
    paper's sensor noise, in blocks serialised as the simulator publishes them, fed through the
    raw subscription's callback. Also the share of its
    stages, from the same blocks through an aligner alone and an aligner with a windower.
    Figures: the best of repeats runs, as % of one core at real time. Excludes the executor and
    DDS (see the figures of a real-time process for those)."""
    domain_id = benchmark_domain(2) if domain_id is None else domain_id
    import rclpy
    from rclpy.context import Context

    from ehafdi_common.contract import SENSOR_TOPICS
    from ehafdi_common.sample_block_wire import parse_sample_block, serialized_sample_block
    from ehafdi_monitor.core.windows.alignment import StreamAligner
    from ehafdi_monitor.core.windows.windowing import StepWindower, feed_windower
    from ehafdi_monitor.nodes.feature_node import FeatureNode
    from ehafdi_sim.core.actuator import Actuator
    from ehafdi_sim.core.schedule import StepTestSchedule

    n = int(round(stream_s * rate_hz))
    block_n = max(1, int(round(block_s * rate_hz)))
    command = StepTestSchedule(period_s=step_test_period_s, first_step_s=0.05).commands(0, n, rate_hz)
    jack, spool = Actuator(sensor_rate_hz=rate_hz, noise_jack_m=10e-6, noise_spool_m=1e-6, seed=1).advance(command)
    messages = [(topic, serialized_sample_block(int(round(k / rate_hz * 1e9)), k, 1.0 / rate_hz,
                                                values[k:k + block_n]))
                for k in range(0, n - block_n + 1, block_n)
                for topic, values in zip(SENSOR_TOPICS, (command, jack, spool))]

    def fields(topic, data):
        return (topic, *parse_sample_block(data))

    def best(run) -> float:
        times = []
        for _ in range(repeats):
            start = time.thread_time()
            run()
            times.append(time.thread_time() - start)
        return min(times)

    def aligner_only():
        aligner = StreamAligner(SENSOR_TOPICS)
        for topic, data in messages:
            aligner.push(*fields(topic, data))

    def aligner_and_windower():
        aligner, windower = StreamAligner(SENSOR_TOPICS), StepWindower()
        for topic, data in messages:
            events = aligner.push(*fields(topic, data))
            if events:
                feed_windower(events, windower)

    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        overrides = [rclpy.parameter.Parameter("model_file", value=model_file)] if model_file else []
        nodes = []

        def node_path():
            node = FeatureNode(context=context, namespace=f"bench{len(nodes)}", parameter_overrides=overrides)
            nodes.append(node)
            start = time.thread_time()
            for topic, data in messages:
                node.on_serialized_block(topic, data)
            return time.thread_time() - start

        node_path()                               # warm-up: imports, caches, the model file
        node_s = min(node_path() for _ in range(repeats))
        windows, valid = nodes[-1].windows_published, nodes[-1].windows_valid
        for node in nodes:
            node.destroy_node()
    finally:
        context.try_shutdown()
    aligner_s, windower_s = best(aligner_only), best(aligner_and_windower)
    pct = lambda seconds: round(100.0 * seconds / stream_s, 3)   # noqa: E731
    return {"stream_s": stream_s, "rate_hz": rate_hz, "block_samples": block_n, "blocks": len(messages),
            "windows": windows, "windows_valid": valid,
            "callback_us_per_block": round(1e6 * node_s / len(messages), 2),
            "cpu_pct_of_one_core": pct(node_s),
            "alignment_pct": pct(aligner_s),
            "windowing_and_repair_pct": pct(windower_s - aligner_s),
            "features_messages_and_node_pct": pct(node_s - windower_s)}


def bench_in_flight(seconds: float = 20.0, preset: str = "active", block_s: float = FLEET_BLOCK_S,
                    domain_id: int | None = None) -> dict:
    """CPU per actuator of the in-flight diagnosis at one operational window a second: the feature
    node's callback path on a stream of ordinary operation (in the fleet's blocks) with operational
    windows cut (1 s), the
    StepFeatures message read back (as the monitor's raw subscription does), and the monitor's
    diagnosis of each window against a commissioned unit whose baseline a first flight refined.
    The baseline, in the same process: the feature node's path on the same stream without
    operational windows. Excludes the executor and DDS."""
    domain_id = benchmark_domain(3) if domain_id is None else domain_id
    import rclpy
    from rclpy.context import Context
    from rclpy.serialization import deserialize_message, serialize_message

    from ehafdi_common.contract import SENSOR_TOPICS
    from ehafdi_common.sample_block_wire import serialized_sample_block
    from ehafdi_monitor.core.diagnosis.diagnoser import Diagnoser
    from ehafdi_monitor.nodes.feature_node import FeatureNode
    from ehafdi_monitor.nodes.messages import window_input
    from ehafdi_msgs.msg import StepFeatures
    from ehafdi_sim.core.simulator import ActuatorStream, SimulatorConfig
    from ehafdi_tools.evaluation import in_flight
    from ehafdi_tools.evaluation.cases import commission_units
    from ehafdi_tools.evaluation.population import draw_population

    diagnoser = Diagnoser.from_file()
    cases = draw_population(1, 5)
    changes = {c: float(cases[c][0]) for c in cases if c.endswith("_factor")}
    (unit,) = commission_units(cases, diagnoser, 20)
    monitor = in_flight._monitor(diagnoser, unit)
    in_flight.diagnosed(monitor, in_flight.fly(changes, "gentle", in_flight.BASELINE_FLIGHT_S, 6))
    monitor.learn_from_operation = False
    truth = (float(cases["clogging_pct"][0]), float(cases["gain_loss_pct"][0]))
    values = {"clogging_pct": truth[0], "gain_loss_pct": truth[1], "seed": 7, "step_test_period_s": 0.0,
              **in_flight.PAPER_NOISE, **changes}
    band, rms_mm = in_flight.COMMAND_PRESETS[preset]
    values.update(command_profile="random", command_band_hz=list(band), command_rms_mm=rms_mm)
    config = SimulatorConfig.from_values(values)
    rate = float(config["sensor_rate_hz"])
    block = ActuatorStream(config).next_block(int(round(seconds * rate)))
    block_n = int(round(block_s * rate))
    messages = [(topic, serialized_sample_block(int(round(k / rate * 1e9)), k, 1.0 / rate, values_m[k:k + block_n]))
                for k in range(0, block.command_m.size - block_n + 1, block_n)
                for topic, values_m in zip(SENSOR_TOPICS, (block.command_m, block.jack_m, block.spool_m))]
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    published = []
    try:
        def node_path(operational_s: float) -> float:
            node = FeatureNode(context=context, namespace=f"flight{len(published)}", parameter_overrides=[
                rclpy.parameter.Parameter("operational_window_s", value=operational_s)])
            node.features_publisher.publish = lambda msg: published.append(serialize_message(msg))
            start = time.thread_time()
            for topic, data in messages:
                node.on_serialized_block(topic, data)
            elapsed = time.thread_time() - start
            node.destroy_node()
            return elapsed

        node_path(1.0)                                          # warm-up
        published.clear()
        with_windows = min(node_path(1.0) for _ in range(2))
        operational = [data for data in published[:len(published) // 2]]
        steps_only = min(node_path(0.0) for _ in range(2))
    finally:
        context.try_shutdown()
    read_s, diagnose_s, told = 0.0, 0.0, {"clogging": 0, "gain_loss": 0}
    for data in operational:
        start = time.thread_time()
        window = window_input(deserialize_message(data, StepFeatures))
        middle = time.thread_time()
        assessment = monitor.receive(window, window.window_end_s, window.window_end_s, track=False)
        diagnose_s += time.thread_time() - middle
        read_s += middle - start
        if assessment is not None:
            for fault, f in assessment.diagnosis.faults.items():
                told[fault] += f is not None
    pct = lambda s_: round(100.0 * s_ / seconds, 3)   # noqa: E731
    windows = len(operational)
    total = with_windows + read_s + diagnose_s
    return {"preset": preset, "stream_s": seconds, "block_s": block_s, "operational_windows": windows,
            "windows_telling": told, "feature_node_pct": pct(with_windows),
            "feature_node_step_windows_only_pct": pct(steps_only),
            "features_message_read_pct": pct(read_s), "diagnosis_pct": pct(diagnose_s),
            "diagnosis_ms_per_window": round(1e3 * diagnose_s / max(windows, 1), 2),
            "feature_and_monitor_pct_of_one_core": pct(total), "target_pct": 3.0,
            "vs_step_windows_only_feature_node": round(total / steps_only, 2) if steps_only else None}


def bench_ros(seconds: float = 20.0, domain_id: int | None = None) -> dict:
    """The three nodes at the default 10 kHz, real time, over Fast DDS in this process.

    Latency: StepFeatures stamp (window complete) to Health stamp (published) of the same window,
    and to its arrival at a subscriber. CPU: this process's CPU time over the wall time.
    """
    domain_id = benchmark_domain(1) if domain_id is None else domain_id
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from ehafdi_bringup.stack import build_stack
    from ehafdi_common.contract import FEATURES, FEATURES_QOS, HEALTH, HEALTH_QOS
    from ehafdi_msgs.msg import Health, StepFeatures

    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    window_closed, published, received = {}, {}, {}
    history = tempfile.TemporaryDirectory(prefix="ehafdi-bench-")   # not the user's ~/.ros history
    try:
        nodes = build_stack(context=context, console=False,
                            parameters={"simulator_node": {"step_test_period_s": 0.25},
                                        "monitor_node": {"history_dir": history.name}})
        listener = Node("bench_listener", context=context, namespace="eha")
        stamp = lambda t: t.sec + t.nanosec * 1e-9  # noqa: E731
        listener.create_subscription(StepFeatures, FEATURES,
                                     lambda m: window_closed.setdefault(m.window_index, stamp(m.header.stamp)),
                                     FEATURES_QOS)

        def on_health(m):
            published[m.window_index] = stamp(m.header.stamp)
            received[m.window_index] = time.time()

        listener.create_subscription(Health, HEALTH, on_health, HEALTH_QOS)
        executor = SingleThreadedExecutor(context=context)
        for node in [*nodes, listener]:
            executor.add_node(node)
        cpu0, wall0 = time.process_time(), time.monotonic()
        while time.monotonic() - wall0 < seconds:
            executor.spin_once(timeout_sec=0.05)
        cpu = (time.process_time() - cpu0) / (time.monotonic() - wall0)
        for node in [*nodes, listener]:
            node.destroy_node()
    finally:
        context.try_shutdown()
        history.cleanup()
    common = sorted(set(window_closed) & set(published) & set(received))
    to_published = np.array([published[k] - window_closed[k] for k in common]) * 1e3
    to_received = np.array([received[k] - window_closed[k] for k in common]) * 1e3
    return {"windows": len(common), "seconds": seconds,
            "window_to_health_published_ms_p50": round(float(np.median(to_published)), 2),
            "window_to_health_published_ms_p99": round(float(np.percentile(to_published, 99)), 2),
            "window_to_health_received_ms_p50": round(float(np.median(to_received)), 2),
            "window_to_health_received_ms_p99": round(float(np.percentile(to_received, 99)), 2),
            "latency_target_ms_p99": 20.0,
            "cpu_three_nodes_pct_of_one_core": round(cpu * 100, 1)}


# ---- the fleet: N actuators, one process per role, real time over Fast DDS ------------------

def fleet_document(actuators: int, block_s: float, step_test_period_s: float = 0.5,
                   monitor: dict | None = None) -> dict:
    """The fleet file of a bench run: numbered actuators with the faults of FLEET_CASES in turn."""
    width = max(2, len(str(actuators)))
    cases = [FLEET_CASES[k % len(FLEET_CASES)] for k in range(actuators)]
    return {"defaults": {"simulator_node": {"noise_jack_sigma_m": FLEET_NOISE_M[0],
                                            "noise_spool_sigma_m": FLEET_NOISE_M[1],
                                            "block_period_s": block_s, "step_test_period_s": step_test_period_s},
                         **({"monitor_node": monitor} if monitor else {})},
            "stagger_step_tests": True,
            "actuators": {f"eha_{k + 1:0{width}d}": {"simulator_node": {"clogging_pct": c, "gain_loss_pct": g}}
                          for k, (c, g) in enumerate(cases)}}


def _case_sigmas(cases) -> tuple[dict, str]:
    """(clogging, gain loss) % -> the sigmas % a diagnosis of that case states, from one window
    each; and the model's id."""
    from ehafdi_monitor.core.diagnosis.diagnoser import Diagnoser, WindowTraces
    from ehafdi_monitor.core.windows.windowing import features_of_window
    from ehafdi_tools.offline import simulated_windows

    diagnoser = Diagnoser.from_file()
    clogging, gain_loss = (np.array([c[k] for c in cases]) / 100.0 for k in (0, 1))
    sigmas = {}
    for case, (_, window) in zip(cases, simulated_windows(clogging, gain_loss, noise_jack_m=FLEET_NOISE_M[0],
                                                          noise_spool_m=FLEET_NOISE_M[1], seed=np.arange(len(cases)))):
        diagnosis = diagnoser.diagnose(features_of_window(window), WindowTraces.of_window(window))
        sigmas[case] = (diagnosis.clogging.sigma_pct, diagnosis.gain_loss.sigma_pct)
    return sigmas, diagnoser.model_id


def preload_histories(document: dict, directory: str, rows: int = PRELOADED_DIAGNOSES, seed: int = 0) -> None:
    """Give each actuator of a fleet document a history of `rows` diagnoses of its own faults, one
    per step-test period up to now, as its monitor would have stored them."""
    from ehafdi_monitor.core.prognosis.history import FaultRecord, HistoryRow, HistoryStore

    cases = {name: (a["simulator_node"]["clogging_pct"], a["simulator_node"]["gain_loss_pct"])
             for name, a in document["actuators"].items()}
    sigmas, model_id = _case_sigmas(sorted(set(cases.values())))
    period_s = document["defaults"]["simulator_node"]["step_test_period_s"]
    rng = np.random.default_rng(seed)
    now = time.time()
    for name, case in cases.items():
        times = now - period_s * np.arange(rows, 0, -1)
        start_h = times[0] / 3600.0
        magnitudes = {f: np.maximum(case[k] + sigmas[case][k] * rng.standard_normal(rows), 0.0)
                      for k, f in enumerate(FAULTS)}
        store = HistoryStore.for_actuator(name, directory)
        try:
            for i, t in enumerate(times):
                store.append(HistoryRow(
                    wall_time_s=float(t), sim_time_s=float(t), window_index=i, model_id=model_id,
                    verdict="diagnosed",
                    faults={f: FaultRecord(float(magnitudes[f][i]), float(sigmas[case][k]),
                                           level_from_pct(float(magnitudes[f][i])), "diagnosed", "accepted", start_h)
                            for k, f in enumerate(FAULTS)}))
        finally:
            store.close()


class SensorReplay:
    """The sensor blocks of a fleet document's actuators, simulated before the run and published
    in real time from a thread of the bench: the monitoring computer's input without the
    simulators' work on its cores (the electronics on a computer of their own). Each actuator's first
    loop_s or so of step tests is published over and over, the sample index running on: a whole
    number of up-and-down pairs and the rest after the last, so that it ends at rest where it
    began."""

    def __init__(self, document: dict, loop_s: float = 10.0, rate_hz: float = 10_000.0):
        from ehafdi_bringup.fleet_file import step_test_offsets
        from ehafdi_common.contract import SENSOR_TOPICS
        from ehafdi_physics.faults import FaultState
        from ehafdi_sim.core.schedule import StepTestSchedule

        defaults = document["defaults"]["simulator_node"]
        period_s = float(defaults["step_test_period_s"])
        self.rate_hz, self.topics = rate_hz, SENSOR_TOPICS
        self.block_n = int(round(float(defaults["block_period_s"]) * rate_hz))
        pairs = max(1, int(round(loop_s / (2 * period_s))))
        self.signals = {}
        names = list(document["actuators"])
        for k, (name, offset) in enumerate(zip(names, step_test_offsets(len(names), period_s))):
            faults = document["actuators"][name]["simulator_node"]
            # from the start to 0.1 s before the first step after the pairs, in whole blocks
            loop_n = -(-int(round((offset + 2 * pairs * period_s) * rate_hz)) // self.block_n) * self.block_n
            command = StepTestSchedule(period_s=period_s, first_step_s=0.1 + offset).commands(0, loop_n, rate_hz)
            actuator = Actuator(faults=FaultState(faults["clogging_pct"] / 100.0, faults["gain_loss_pct"] / 100.0),
                                sensor_rate_hz=rate_hz, noise_jack_m=defaults["noise_jack_sigma_m"],
                                noise_spool_m=defaults["noise_spool_sigma_m"], seed=k)
            self.signals[name] = (command, *actuator.advance(command))
        self._stop = None

    def start(self, node) -> None:
        import threading

        from ehafdi_common.contract import SENSOR_QOS
        from ehafdi_common.sample_block_wire import serialized_sample_block
        from ehafdi_msgs.msg import SampleBlock

        publishers = {(name, topic): node.create_publisher(SampleBlock, f"/{name}/{topic}", SENSOR_QOS)
                      for name in self.signals for topic in self.topics}
        self._stop = threading.Event()

        def run():
            start, epoch_ns, block = time.monotonic(), time.time_ns(), 0
            while not self._stop.is_set():
                first = block * self.block_n
                self._stop.wait(max(0.0, start + (first + self.block_n) / self.rate_hz - time.monotonic()))
                stamp_ns = epoch_ns + int(round(first / self.rate_hz * 1e9))
                for name, signals in self.signals.items():
                    at = first % signals[0].size
                    for topic, values in zip(self.topics, signals):
                        publishers[(name, topic)].publish(serialized_sample_block(
                            stamp_ns, first, 1.0 / self.rate_hz, values[at:at + self.block_n]))
                block += 1
        self._thread = threading.Thread(target=run, name="sensor-replay", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        if self._stop is not None:
            self._stop.set()
            self._thread.join(timeout=2.0)


def _process_cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process so far, from /proc (its threads included)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _stop(procs: dict) -> None:
    """SIGINT to every process still running, as Ctrl-C would; killed if one does not exit in 20 s."""
    for proc in procs.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    for proc in procs.values():
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _percentile(values, q: float) -> float | None:
    return round(float(np.percentile(values, q)), 2) if len(values) else None


def _fleet_run(document: dict, groups: tuple[str, ...], seconds: float, executor: str, domain_id: int,
               start_timeout_s: float, replay: SensorReplay | None = None) -> dict:
    """One real-time run of the fleet of document, one process per group of roles (e.g.
    "feature,monitor"), and a listener here; with replay, the sensor blocks come from it instead
    of simulator processes. Raw figures; bench_fleet makes the report."""
    import rclpy
    import yaml
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message

    from ehafdi_common.contract import FEATURES, FEATURES_QOS, HEALTH, HEALTH_QOS
    from ehafdi_monitor.core.prognosis.history import default_history_dir
    from ehafdi_msgs.msg import Health, StepFeatures

    names = list(document["actuators"])
    expected = {name: tuple(level_from_pct(v) for v in (a["simulator_node"]["clogging_pct"],
                                                      a["simulator_node"]["gain_loss_pct"]))
                for name, a in document["actuators"].items()}
    folder = tempfile.mkdtemp(prefix="ehafdi-bench-fleet-")
    fleet_file = os.path.join(folder, "fleet.yaml")
    with open(fleet_file, "w") as f:
        yaml.safe_dump(document, f)
    env = dict(isolated_environment(domain_id), ROS_HOME=folder)   # the histories go with the folder
    preload_histories(document, default_history_dir(env))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    procs = {}
    closed, published, invalid, wrong, simulator_values = {}, {}, {}, [], {}
    window_end, received = {}, {}     # the monitor's receipt: window end + the age it found
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        for group in groups:
            procs[group] = subprocess.Popen(
                [sys.executable, "-m", "ehafdi_bringup.stack", "--fleet", fleet_file, "--roles", group,
                 "--executor", executor, "--quiet"], env=env, stdout=subprocess.DEVNULL,
                stderr=open(os.path.join(folder, f"{group}.log"), "w"))
        listener = Node("bench_fleet_listener", context=context)
        stamp = lambda t: t.sec + t.nanosec * 1e-9  # noqa: E731

        def read_features(name, m):
            closed[(name, m.window_index)] = stamp(m.header.stamp)
            window_end[(name, m.window_index)] = stamp(m.window_end)
            if not m.valid:
                invalid[(name, m.window_index)] = m.invalid_reason

        def on_health(name, m):
            if not m.current:
                return        # the last one republished as gone stale
            published[(name, m.window_index)] = stamp(m.header.stamp)
            received[(name, m.window_index)] = stamp(m.window_end) + m.window_age_s
            if (m.clogging.level, m.gain_loss.level) != expected[name]:
                wrong.append((name, m.window_index, m.clogging.level, m.gain_loss.level))

        def on_diagnostics(m):
            for status in m.status:
                if status.name == f"{status.hardware_id}: simulator":
                    simulator_values[status.hardware_id] = {kv.key: kv.value for kv in status.values}

        # The features (35 kB a window) are kept as bytes and read after the run, so that the
        # bench does not convert them on the cores it measures.
        features_bytes = []
        for name in names:
            listener.create_subscription(StepFeatures, f"/{name}/{FEATURES}",
                                         lambda data, n=name: features_bytes.append((n, data)), FEATURES_QOS, raw=True)
            listener.create_subscription(Health, f"/{name}/{HEALTH}", lambda m, n=name: on_health(n, m), HEALTH_QOS)
        listener.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics,
                                     QoSProfile(depth=4 * len(names) + 10, reliability=ReliabilityPolicy.RELIABLE))
        spinner = SingleThreadedExecutor(context=context)
        spinner.add_node(listener)
        if replay is not None:
            replay.start(listener)

        def spin_for(duration_s, until=lambda: False):
            end = time.monotonic() + duration_s
            while time.monotonic() < end and not until():
                spinner.spin_once(timeout_sec=0.05)
                for group, proc in procs.items():
                    if proc.poll() is not None:
                        raise RuntimeError(f"the {group} process exited ({proc.returncode}); see its log in {folder}")

        def diagnosed_twice():
            counts = {}
            for name, _ in published:
                counts[name] = counts.get(name, 0) + 1
            return [n for n in names if counts.get(n, 0) < 2]

        # every actuator diagnosed twice before the clock starts: start-up is not the steady state
        started = time.monotonic()
        spin_for(start_timeout_s, lambda: not diagnosed_twice())
        if diagnosed_twice():
            raise RuntimeError(f"after {start_timeout_s:.0f} s no diagnoses yet from "
                               f"{', '.join(diagnosed_twice()[:5])}; logs in {folder}")
        start_s = time.monotonic() - started
        spin_for(1.0)
        before = {n: dict(v) for n, v in simulator_values.items()}
        cpu0 = {group: _process_cpu_s(p.pid) for group, p in procs.items()}
        own0 = time.process_time()
        ros0, wall0 = time.time(), time.monotonic()
        factors = []
        while time.monotonic() - wall0 < seconds:
            simulator_values.clear()
            spin_for(min(1.0, seconds - (time.monotonic() - wall0)))
            factors += [float(v["real_time_factor_achieved"]) for v in simulator_values.values()
                        if v.get("real_time_factor_achieved")]
        wall = time.monotonic() - wall0
        cpu = {group: (_process_cpu_s(p.pid) - cpu0[group]) / wall for group, p in procs.items()}
        own = (time.process_time() - own0) / wall
        ros1 = time.time()
        spin_for(2.0)      # the health of the last windows, and every simulator's last status
        after = {n: dict(v) for n, v in simulator_values.items()}
    finally:
        if replay is not None:
            replay.stop()
        _stop(procs)
        context.try_shutdown()
    shutil.rmtree(folder, ignore_errors=True)
    for name, data in features_bytes:
        read_features(name, deserialize_message(data, StepFeatures))

    windows = [k for k, t in closed.items() if ros0 <= t <= ros1]
    diagnosed = [k for k in windows if k in published]
    refused = [k for k in windows if k not in published]
    reasons = {}
    for k in refused:
        reason = invalid.get(k, "valid window, no current health (refused by the monitor, or late)")
        reasons[reason] = reasons.get(reason, 0) + 1

    def grew(key):
        return sum(float(after.get(n, {}).get(key) or 0) - float(before.get(n, {}).get(key) or 0) for n in names)

    min_factor = min(factors) if factors else None
    timed = [k for k in diagnosed if k in received]
    return {"wall_s": wall, "start_s": start_s, "cpu": cpu, "listener_cpu": own,
            "latency_ms": np.array([published[k] - closed[k] for k in diagnosed]) * 1e3,
            "to_monitor_ms": np.array([received[k] - closed[k] for k in timed]) * 1e3,
            "in_monitor_ms": np.array([published[k] - received[k] for k in timed]) * 1e3,
            "windows": len(windows), "diagnosed": len(diagnosed), "refused": len(refused), "reasons": reasons,
            "wrong": len(wrong), "min_factor": min_factor, "stalls": grew("stalls"), "slowed_s": grew("slowed_s"),
            "real_time": bool(min_factor is not None and min_factor >= 0.95 and grew("stalls") == 0
                              and grew("slowed_s") < 0.1)}


def _one_process_per_node_run(seconds: float, domain_id: int, start_timeout_s: float) -> dict:
    """CPU of one actuator as `ros2 run` starts it: the three executables, a process each, with
    their defaults (10 ms blocks), on the executor of ehafdi_common.node_runner."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from ehafdi_common.contract import HEALTH, HEALTH_QOS
    from ehafdi_msgs.msg import Health

    folder = tempfile.mkdtemp(prefix="ehafdi-bench-nodes-")
    env = dict(isolated_environment(domain_id), ROS_HOME=folder)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    common = ["--ros-args", "-r", "__ns:=/eha"]
    simulator = ["-p", f"noise_jack_sigma_m:={FLEET_NOISE_M[0]}", "-p", f"noise_spool_sigma_m:={FLEET_NOISE_M[1]}",
                 "-p", "clogging_pct:=7.0"]
    commands = {"simulator": [_executable("ehafdi_sim", "simulator_node"), *common, *simulator],
                "feature": [_executable("ehafdi_monitor", "feature_node"), *common],
                "monitor": [_executable("ehafdi_monitor", "monitor_node"), *common]}
    procs, health = {}, []
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        for role, command in commands.items():
            procs[role] = subprocess.Popen([sys.executable, *command], env=env, stdout=subprocess.DEVNULL,
                                           stderr=subprocess.DEVNULL)
        listener = Node("bench_nodes_listener", context=context, namespace="eha")
        listener.create_subscription(Health, HEALTH, health.append, HEALTH_QOS)
        spinner = SingleThreadedExecutor(context=context)
        spinner.add_node(listener)
        deadline = time.monotonic() + start_timeout_s
        while len(health) < 2 and time.monotonic() < deadline:
            spinner.spin_once(timeout_sec=0.1)
        if len(health) < 2:
            raise RuntimeError("one actuator, a process per node: no diagnosis within the start timeout")
        cpu0 = {role: _process_cpu_s(p.pid) for role, p in procs.items()}
        wall0 = time.monotonic()
        while time.monotonic() - wall0 < seconds:
            spinner.spin_once(timeout_sec=0.1)
        wall = time.monotonic() - wall0
        cpu = {role: round(100 * (_process_cpu_s(p.pid) - cpu0[role]) / wall, 3) for role, p in procs.items()}
        listener.destroy_node()
    finally:
        _stop(procs)
        context.try_shutdown()
        shutil.rmtree(folder, ignore_errors=True)
    return cpu


# ---- evidence: what keeping the raw data behind every alarm costs one actuator ---------------

def _threads_cpu_ns(pid: int) -> int:
    """CPU nanoseconds of every thread of a process so far (schedstat: finer than /proc/stat's ticks)."""
    total = 0
    for task in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{task}/schedstat") as f:
                total += int(f.read().split()[0])
        except (FileNotFoundError, ProcessLookupError):
            pass                     # a thread that ended: its time is in no other count, and small
    return total


def _per_diagnosis_evidence_us(repeats: int = 2000) -> float:
    """CPU of what the evidence adds to one diagnosis in the monitor: the health and prognosis
    serialised and kept, and the features message's bytes kept (rclpy's conversion, as the node)."""
    from rclpy.serialization import serialize_message

    from ehafdi_monitor.core.health.evidence import EvidenceRing
    from ehafdi_msgs.msg import Health, Prognosis

    health, prognosis = Health(), Prognosis()
    health.reason = health.unit_serial = health.model_id = "x" * 40
    for fault in (health.clogging, health.gain_loss):
        fault.magnitude_pct, fault.sigma_pct = 7.0, 0.1
    features = bytes(2400)               # a features message of a 0.25 s window's samples
    ring = EvidenceRing(12.0, {"/eha/health", "/eha/prognosis"})
    start = time.process_time()
    for k in range(repeats):
        t_ns = k * 500_000_000
        ring.add("/eha/step_features", t_ns, features)
        ring.add("/eha/health", t_ns, serialize_message(health))
        ring.add("/eha/prognosis", t_ns, serialize_message(prognosis))
    return (time.process_time() - start) / repeats * 1e6


def bench_evidence(seconds: float = 20.0, cycles: int = 3, block_s: float = FLEET_BLOCK_S,
                   files: int = 5, domain_id: int | None = None, start_timeout_s: float = 120.0) -> dict:
    """The evidence's CPU for one actuator, by its parts, each measured where it runs:

    * the sensor blocks kept: the feature node (its executable, a process of its own, with the
      simulator's blocks of the fleet's length coming) with `evidence_keep_s` at its default, less
      the same with 0, in alternating phases of `seconds` (the mean over `cycles` pairs);
    * a file at one alarm a minute: the feature node's CPU to answer ~/evidence_blocks for the
      default span (12 s), over its rate without calls; this process's to receive and unpack the
      reply, as the monitor does; and the writer's thread to write the file (write_mcap);
    * each diagnosis's messages serialised and kept, at the rate of the fleet's step tests.
    """
    domain_id = benchmark_domain(3) if domain_id is None else domain_id
    import rclpy
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from ehafdi_common.contract import SENSOR_TOPICS
    from ehafdi_monitor.core.health.evidence import unpack_blocks
    from ehafdi_msgs.srv import EvidenceBlocks

    folder = tempfile.mkdtemp(prefix="ehafdi-bench-evidence-")
    env = dict(isolated_environment(domain_id), ROS_HOME=folder)
    common = ["--ros-args", "-r", "__ns:=/eha"]
    simulator = ["-p", f"noise_jack_sigma_m:={FLEET_NOISE_M[0]}", "-p", f"noise_spool_sigma_m:={FLEET_NOISE_M[1]}",
                 "-p", f"block_period_s:={block_s}", "-p", "step_test_period_s:=0.5", "-p", "clogging_pct:=7.0"]
    procs = {}
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        for role, (package, name, extra) in {"simulator": ("ehafdi_sim", "simulator_node", simulator),
                                             "feature": ("ehafdi_monitor", "feature_node", [])}.items():
            procs[role] = subprocess.Popen([sys.executable, _executable(package, name), *common, *extra], env=env,
                                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        node = Node("bench_evidence", context=context)
        set_parameters = node.create_client(SetParameters, "/eha/feature_node/set_parameters")
        blocks = node.create_client(EvidenceBlocks, "/eha/feature_node/evidence_blocks")
        spinner = SingleThreadedExecutor(context=context)
        spinner.add_node(node)

        def spin_for(duration_s: float) -> None:
            end = time.monotonic() + duration_s
            while time.monotonic() < end:
                spinner.spin_once(timeout_sec=0.05)

        def call(client, request):
            for _ in range(2):          # once more if a request went before its reply path was matched
                future = client.call_async(request)
                spinner.spin_until_future_complete(future, timeout_sec=5.0)
                if future.result() is not None:
                    return future.result()
                client.remove_pending_request(future)
            raise RuntimeError(f"evidence bench: {client.srv_name} did not answer")

        def keep(keep_s: float) -> None:
            value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=keep_s)
            request = SetParameters.Request(parameters=[Parameter(name="evidence_keep_s", value=value)])
            if not call(set_parameters, request).results[0].successful:
                raise RuntimeError(f"evidence bench: evidence_keep_s:={keep_s} refused")

        deadline = time.monotonic() + start_timeout_s
        while not (set_parameters.service_is_ready() and blocks.service_is_ready()) and time.monotonic() < deadline:
            spinner.spin_once(timeout_sec=0.1)
        if not blocks.service_is_ready():
            raise RuntimeError("evidence bench: the feature node did not come up within the start timeout")
        pid = procs["feature"].pid

        def feature_cpu_share(duration_s: float) -> float:
            cpu0, wall0 = _threads_cpu_ns(pid), time.monotonic()
            spin_for(duration_s)
            return (_threads_cpu_ns(pid) - cpu0) * 1e-9 / (time.monotonic() - wall0)

        default_keep = 45.0
        shares = {True: [], False: []}
        for _ in range(cycles):
            for on in (False, True):
                keep(default_keep if on else 0.0)
                spin_for(2.0)
                shares[on].append(feature_cpu_share(seconds))
        spin_for(12.0)                  # the default span kept again
        span_ns = int(12.0 * 1e9)
        cpu0, wall0, own, answered, replies = _threads_cpu_ns(pid), time.monotonic(), 0.0, 0, []
        for _ in range(files):
            now_ns = node.get_clock().now().nanoseconds
            start = time.process_time()
            reply = call(blocks, EvidenceBlocks.Request(from_ns=now_ns - span_ns, to_ns=now_ns))
            replies.append(unpack_blocks(reply.streams, reply.stamps_ns, reply.sizes, reply.data, SENSOR_TOPICS))
            own += time.process_time() - start
            answered += len(reply.sizes)
            spin_for(1.0)
        wall = time.monotonic() - wall0
        answer_s = max((_threads_cpu_ns(pid) - cpu0) * 1e-9 - np.mean(shares[True]) * wall, 0.0) / files
        node.destroy_node()
    finally:
        _stop(procs)
        context.try_shutdown()
        shutil.rmtree(folder, ignore_errors=True)
    write_s = _evidence_write_cpu_s(replies[-1])
    per_file_s = answer_s + own / files + write_s
    kept = 100 * (np.array(shares[True]) - np.array(shares[False]))
    add_us = _block_kept_us(replies[-1])
    blocks_per_s = len(SENSOR_TOPICS) / block_s
    per_diagnosis_us = _per_diagnosis_evidence_us()
    diagnoses_per_s = 1.0 / 0.5
    # the phases' difference is below their noise: the part is the larger of it and the direct count
    blocks_pct = max(float(np.mean(kept)), 100 * add_us * 1e-6 * blocks_per_s)
    parts = {"sensor_blocks_kept": blocks_pct, "files_at_one_a_minute": 100 * per_file_s / 60.0,
             "diagnoses_kept": 100 * per_diagnosis_us * 1e-6 * diagnoses_per_s}
    return {"block_s": block_s, "phase_s": seconds, "cycles": cycles,
            "feature_node_pct_keep_off": [round(100 * v, 3) for v in shares[False]],
            "feature_node_pct_keep_on": [round(100 * v, 3) for v in shares[True]],
            "sensor_blocks_kept_pct_per_cycle": [round(float(v), 3) for v in kept],
            "block_kept_us": round(add_us, 2), "blocks_per_s": blocks_per_s,
            "blocks_per_file": answered // files,
            "file_ms": {"feature_node_answer": round(answer_s * 1e3, 2), "monitor_reply": round(own / files * 1e3, 2),
                        "writer": round(write_s * 1e3, 2)},
            "per_diagnosis_us": round(per_diagnosis_us, 1),
            **{f"{name}_pct": round(value, 4) for name, value in parts.items()},
            "evidence_pct_of_a_core_per_actuator": round(sum(parts.values()), 3),
            "evidence_target_pct": EVIDENCE_TARGET_PCT}


def _block_kept_us(blocks: dict, repeats: int = 20) -> float:
    """CPU per block of what the feature node adds to each for the evidence (the ring's append and
    its trimming), on real blocks at their own stamps."""
    from ehafdi_monitor.core.health.evidence import EvidenceRing

    kept = sorted(((k.t_ns, topic, k.data) for topic, ks in blocks.items() for k in ks), key=lambda m: m[0])
    span_ns = kept[-1][0] - kept[0][0] + 1
    ring = EvidenceRing(5.0)
    start = time.process_time()
    for r in range(repeats):
        for t_ns, topic, data in kept:
            ring.add(topic, t_ns + r * span_ns, data)
    return (time.process_time() - start) / (repeats * len(kept)) * 1e6


def _evidence_write_cpu_s(blocks: dict) -> float:
    """The writer's CPU for one file of these sensor blocks (and a features, health and prognosis
    message per step test over their span), written to a temporary folder."""
    from ehafdi_monitor.core.health.evidence import (
        EvidenceConfig,
        EvidenceJob,
        EvidenceSpan,
        Kept,
        full_definition,
        write_mcap,
    )
    from ehafdi_monitor.nodes.monitor_node import installed_msg_text

    stamps = [k.t_ns for kept in blocks.values() for k in kept]
    start_ns, end_ns = min(stamps), max(stamps)
    topics = {f"/eha/{name}": kept for name, kept in blocks.items()}
    windows = range(start_ns, end_ns, 500_000_000)
    topics.update({"/eha/features": [Kept(t, bytes(2400)) for t in windows]})
    types = {topic: "ehafdi_msgs/msg/SampleBlock" for topic in topics}
    types["/eha/features"] = "ehafdi_msgs/msg/StepFeatures"
    schemas = {name: full_definition(name, installed_msg_text) for name in set(types.values())}
    with tempfile.TemporaryDirectory(prefix="ehafdi-bench-evidence-") as folder:
        job = EvidenceJob(os.path.join(folder, "bench.mcap"), EvidenceSpan(start_ns, end_ns), topics, {}, {},
                          EvidenceConfig(True, folder, 10.0, 2.0, 10, 100.0), "bench_")
        start = time.thread_time()
        write_mcap(job.path, job, schemas, types)
        return time.thread_time() - start


def _executable(package: str, name: str) -> str:
    """An installed node executable of the workspace (lib/<package>/<name>)."""
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        path = os.path.join(prefix, "lib", package, name)
        if os.path.exists(path):
            return path
    raise RuntimeError(f"{package}/{name} is not installed: source scripts/env.sh")


def _latency(run: dict) -> dict:
    """Window complete to health published; and its two parts: to the monitor's callback (the
    features message, and the wait for the executor), and in it (diagnosis, history, prognosis)."""
    latency = run["latency_ms"]
    return {"p50": _percentile(latency, 50), "p99": _percentile(latency, 99),
            "max": round(float(latency.max()), 2) if latency.size else None, "windows": int(latency.size),
            **{f"{part}_p{q}": _percentile(run[f"{part}_ms"], q) for part in ("to_monitor", "in_monitor")
               for q in (50, 99)}}


def ratios_to_one_process_per_node(per_actuator: dict, per_node: dict) -> dict:
    """The fleet's CPU per actuator over that of one actuator as `ros2 run` starts it, both from
    the same run: what hosting a fleet saves, read apart from the speed of the hour (this shared
    machine's moves by up to 2x)."""
    alone = per_node["feature"] + per_node["monitor"]
    return {"simulator": round(per_actuator["simulator"] / per_node["simulator"], 3),
            "feature_and_monitor": round(per_actuator["feature_and_monitor"] / alone, 3),
            "feature_and_monitor_own_computer": round(per_actuator["feature_and_monitor_own_computer"] / alone, 3)}


def _holds(run: dict) -> bool:
    """A real-time fleet: the simulators kept time, every diagnosis right, window-to-health p99 on target."""
    p99 = _percentile(run["latency_ms"], 99)
    return bool(run["real_time"] and not run["wrong"] and p99 is not None and p99 < LATENCY_TARGET_MS)


def bench_fleet(actuators: int, seconds: float = 30.0, block_s: float = FLEET_BLOCK_S, executor: str = "events",
                domain_id: int | None = None, start_timeout_s: float = 180.0, monitor: dict | None = None,
                search_runs: int = 3, search_seconds: float = 15.0, progress=None) -> dict:
    """N actuators in real time over Fast DDS:

    - one actuator as `ros2 run` starts it, a process per node, for comparison;
    - by role: one process per role (the simulators, the feature nodes, the monitor nodes, the
      fleet summary), each on one executor: the CPU of each role, per actuator;
    - deployed: the simulators (the actuator electronics) in one process, the feature and monitor
      nodes and the summary (the monitoring computer) in another: the monitoring of one actuator
      as deployed, and the latency;
    - the monitoring on its own computer: the same monitoring process, its sensor blocks replayed
      by the bench from a simulation made before the run (SensorReplay), so that no simulator
      shares its cores, as the remote electronics do not;
    - the largest real-time fleet: deployed runs of search_runs other sizes, bisecting between the
      sizes that held and the CPU bound (PLANNED_UTILISATION of the machine, and of each
      single-threaded process), the largest that held.

    CPU: each process's CPU time over the measured wall time, from /proc (every thread), per
    actuator. Latency: StepFeatures stamp (window complete) to Health stamp (published), every
    window of every actuator closed in the measured time. Refused: invalid windows, and valid
    ones that got no current health. Every health is checked against the injected faults. Real
    time: the simulators' achieved factor (at least 0.95) and stalls, from their /diagnostics.
    progress(label) is called as each run starts (the search may stop before search_runs)."""
    domain_id = benchmark_domain(0) if domain_id is None else domain_id
    progress = progress or (lambda label: None)
    document = fleet_document(actuators, block_s, monitor=monitor)
    progress("one actuator, a process per node")
    per_node = _one_process_per_node_run(min(seconds, 20.0), domain_id, start_timeout_s)
    progress(f"{actuators} actuators, a process per role")
    by_role = _fleet_run(document, FLEET_ROLES, seconds, executor, domain_id, start_timeout_s)
    progress(f"{actuators} actuators, deployed on two processes")
    deployed = _fleet_run(document, ("simulator", "feature,monitor,summary"), seconds, executor, domain_id,
                          start_timeout_s)
    progress(f"{actuators} actuators, the monitoring on its own computer (sensor blocks replayed)")
    alone = _fleet_run(document, ("feature,monitor,summary",), seconds, executor, domain_id, start_timeout_s,
                       replay=SensorReplay(document))
    per = {role: round(100 * by_role["cpu"][role] / actuators, 3) for role in ("simulator", "feature", "monitor")}
    monitoring = 100 * deployed["cpu"]["feature,monitor,summary"] / actuators
    simulator = 100 * deployed["cpu"]["simulator"] / actuators
    cores = os.cpu_count() or 1
    # the machine's cores; and each process alone, which runs its Python on one core at a time
    budget = {"machine": 100 * cores * PLANNED_UTILISATION / (simulator + monitoring),
              "monitoring process": 100 * PLANNED_UTILISATION / monitoring,
              "simulator process": 100 * PLANNED_UTILISATION / simulator}
    limit = min(budget, key=budget.get)
    bound = max(1, int(budget[limit]))
    tried = {actuators: deployed}
    held, failed = (actuators, bound + 1) if _holds(deployed) else (0, actuators)
    for _ in range(search_runs):
        if failed - held <= 1:
            break
        n = (held + failed) // 2 if held else max(1, failed // 2)
        progress(f"search: {n} actuators deployed")
        run = _fleet_run(fleet_document(n, block_s, monitor=monitor), ("simulator", "feature,monitor,summary"),
                         search_seconds, executor, domain_id, start_timeout_s)
        tried[n] = run
        held, failed = (n, failed) if _holds(run) else (held, n)
    per_actuator = {**per, "feature_and_monitor": round(per["feature"] + per["monitor"], 3),
                    "feature_and_monitor_one_process": round(monitoring, 3),
                    "feature_and_monitor_own_computer": round(100 * alone["cpu"]["feature,monitor,summary"] / actuators,
                                                              3),
                    "simulator_deployed": round(simulator, 3)}
    return {
        "actuators": actuators, "seconds": round(deployed["wall_s"], 1), "block_s": block_s, "executor": executor,
        "cpu_pct_per_actuator": per_actuator,
        "cpu_pct_target_per_actuator": {"simulator": 5.0, "feature_and_monitor": 3.0},
        "cpu_pct_one_actuator_one_process_per_node": {**per_node, "block_s": 0.01},
        "cpu_ratio_to_one_process_per_node": ratios_to_one_process_per_node(per_actuator, per_node),
        "cpu_pct_process": {"by_role": {g: round(100 * c, 1) for g, c in by_role["cpu"].items()},
                            "deployed": {g: round(100 * c, 1) for g, c in deployed["cpu"].items()},
                            "bench_listener": round(100 * max(by_role["listener_cpu"], deployed["listener_cpu"]), 1)},
        "latency_ms": _latency(deployed),
        "latency_ms_by_role": _latency(by_role),
        "latency_ms_own_computer": _latency(alone),
        "latency_target_ms_p99": LATENCY_TARGET_MS,
        "windows_diagnosed": deployed["diagnosed"] + by_role["diagnosed"] + alone["diagnosed"],
        "windows_refused": deployed["refused"] + by_role["refused"] + alone["refused"],
        "refusal_reasons": {k: sum(run["reasons"].get(k, 0) for run in (deployed, by_role, alone))
                            for k in {**deployed["reasons"], **by_role["reasons"], **alone["reasons"]}},
        "diagnoses_with_wrong_levels": deployed["wrong"] + by_role["wrong"] + alone["wrong"],
        "real_time": {"kept": bool(deployed["real_time"] and by_role["real_time"]),
                      "achieved_factor_min": min(f for f in (deployed["min_factor"], by_role["min_factor"], 9.9)
                                                 if f is not None),
                      "stalls": deployed["stalls"] + by_role["stalls"],
                      "slowed_s": round(deployed["slowed_s"] + by_role["slowed_s"], 3)},
        "start_s": round(max(by_role["start_s"], deployed["start_s"]), 1),
        "max_realtime_actuators": held,
        "max_realtime_cpu_bound": bound,
        "max_realtime_cpu_bound_by": f"{PLANNED_UTILISATION:.0%} of the {limit}",
        "max_realtime_runs": [{"actuators": n, "held": _holds(run), "real_time": run["real_time"],
                               "p99_ms": _percentile(run["latency_ms"], 99), "wrong": run["wrong"],
                               "cpu_pct_per_actuator": round(100 * sum(run["cpu"].values()) / n, 3)}
                              for n, run in sorted(tried.items())],
    }


def main(argv=None) -> int:
    parser = ArgumentParser(prog="ehafdi-bench", description=__doc__)
    parser.add_argument("--batch-size", type=positive_int, default=2000)
    parser.add_argument("--ros-seconds", type=positive_float, default=20.0, help="length of the ROS latency run")
    parser.add_argument("--evidence-seconds", type=positive_float, default=20.0,
                        help="length of each evidence-off and evidence-on phase of the evidence run")
    parser.add_argument("--only", choices=SECTIONS, action="append", help="run only these sections (default: all)")
    parser.add_argument("--fleet", metavar="N", type=positive_int,
                        help="only the fleet run: N actuators, one process per role, real time")
    parser.add_argument("--fleet-seconds", type=positive_float, default=30.0, help="measured length of the fleet run")
    parser.add_argument("--fleet-block-s", type=positive_float, default=FLEET_BLOCK_S,
                        help=f"sensor block length of the fleet run (default {FLEET_BLOCK_S:g} s, as config/fleet.yaml)")
    parser.add_argument("--fleet-executor", choices=("events", "single"), default="events")
    parser.add_argument("--fleet-search-runs", type=non_negative_int, default=3,
                        help="deployed runs of other sizes to find the largest real-time fleet (0: none)")
    args = parser.parse_args(argv)
    os.environ.update(LOCALHOST)      # the benchmark's participants discover only this machine's
    if args.fleet is not None:
        with tqdm(total=4 + args.fleet_search_runs, desc="ehafdi-bench --fleet", unit="run", file=sys.stderr) as bar:
            runs = []

            def started(label):
                bar.update(1 if runs else 0)       # the run before this one is done
                runs.append(label)
                bar.set_postfix_str(label)
            report = {"fleet": bench_fleet(args.fleet, args.fleet_seconds, args.fleet_block_s, args.fleet_executor,
                                           search_runs=args.fleet_search_runs, progress=started)}
            bar.total = len(runs)                  # the search may have needed fewer runs
            bar.update(1)
        return _write(report)
    benches = {"simulation": lambda: bench_simulation(args.batch_size), "diagnosis": bench_diagnosis,
               "feature_node": bench_feature_node, "ros": lambda: bench_ros(args.ros_seconds),
               "evidence": lambda: bench_evidence(args.evidence_seconds), "in_flight": bench_in_flight}
    chosen = [name for name in SECTIONS if name in (args.only or SECTIONS)]
    report = {}
    for name in tqdm(chosen, desc="ehafdi-bench", unit="section", file=sys.stderr):
        report[name] = benches[name]()
    return _write(report)


def _write(report: dict) -> int:
    json.dump(report, sys.stdout, indent=2)
    print()
    print(f"ehafdi-bench: the {', '.join(report)} figures written to stdout as JSON", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
