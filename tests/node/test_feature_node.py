"""Feature node: hand-made sample blocks in, StepFeatures out, as offline; bad input never crashes it."""
import math
import time

import numpy as np
import pytest

from helpers.features import FeatureHarness as Harness
from helpers.models import usable_model_path
from helpers.ros import TIMEOUT_S, spin_until, stamp_ns
from helpers.streams import BLOCK_N, EPOCH_NS, PERIOD_S, RATE_HZ, sample_block, sample_blocks, step_test_stream


@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    return usable_model_path(tmp_path_factory.mktemp("model"))



@pytest.fixture(scope="module")
def nominal(model_path):
    from ehafdi_monitor.core.cascade.model_file import load_model
    return np.asarray(load_model(model_path)[1]["nominal_features"])


@pytest.fixture
def harness(ros_context, model_path):
    h = Harness(ros_context, model_file=model_path)
    yield h
    h.close()


def test_features_of_one_step_test_equal_the_offline_pipeline(harness, nominal):
    """Blocks cut from simulate_step_tests (as offline.simulated_features simulates them) give the
    same features through the node as offline, case by case."""
    from ehafdi_monitor.core.windows.features import FEATURE_NAMES
    from ehafdi_monitor.core.windows.windowing import REST_S, WINDOW_S
    from ehafdi_physics.step_test import simulate_step_tests
    from ehafdi_tools.offline import simulated_features, simulated_windows

    cases = [(0.0, 0.0), (0.12, 0.0), (0.07, 0.14)]
    offline, reasons = simulated_features([c for c, _ in cases], [g for _, g in cases])
    assert not any(reasons)
    rest_n = int(round(REST_S * RATE_HZ))
    first = 0
    for k, (clogging, gain_loss) in enumerate(cases):
        r = simulate_step_tests([clogging], [gain_loss], rest_s=REST_S, duration_s=WINDOW_S)
        # cases one after another on one stream: the node resumes after the jump in sample index
        harness.send(sample_blocks(r.command_m[0], r.jack_m[0], r.spool_m[0], first_index=first))
        msg = harness.wait_for_features(k + 1)[k]
        assert msg.valid and msg.invalid_reason == ""
        raw = np.array([getattr(msg, name) for name in FEATURE_NAMES])
        np.testing.assert_allclose(raw, offline[k], rtol=1e-9, atol=0)
        np.testing.assert_allclose(np.asarray(msg.normalised), offline[k] / nominal, rtol=1e-9)
        assert (msg.step_from_m, msg.step_amplitude_m, msg.direction) == (0.0, pytest.approx(0.01), 1)
        # the window's samples, pre-step rest first, as the offline window has them
        _, window = next(simulated_windows(clogging, gain_loss))
        assert msg.sample_period_s == PERIOD_S and msg.pre_step_samples == window.pre_step_samples == 200
        np.testing.assert_array_equal(msg.jack_m, np.concatenate((window.pre_step_jack_m, window.jack_m)))
        np.testing.assert_array_equal(msg.spool_m, np.concatenate((window.pre_step_spool_m, window.spool_m)))
        assert (msg.samples_filled, msg.spikes_replaced, len(msg.jack_repaired)) == (0, 0, 0)
        step_ns = EPOCH_NS + int(round((first + rest_n) * PERIOD_S * 1e9))
        assert stamp_ns(msg.window_start) == step_ns
        assert stamp_ns(msg.window_end) == step_ns + int(WINDOW_S * 1e9)
        first += 10 * r.t_s.size        # the next case starts after a jump in sample index (a gap)
    # the window count is the windower's; nothing was lost inside a response
    assert [m.window_index for m in harness.features] == [0, 1, 2]
    assert harness.node.aligner.counters.nan_samples == 0


def _actuator_stream(steps, n_samples):
    """Command (levels changing at the given sample indices) and the simulated jack and spool."""
    from ehafdi_physics.parameters import EhaParameters
    from ehafdi_sim.core.actuator import Actuator

    command = np.zeros(n_samples)
    for index, level in steps:
        command[index:] = level
    actuator = Actuator(EhaParameters())
    jack, spool = actuator.advance(command)
    return command, jack, spool


def test_nan_duplicates_reordering_gaps_and_early_steps_give_invalid_windows_never_a_crash(harness):
    from diagnostic_msgs.msg import DiagnosticStatus

    from ehafdi_monitor.core.windows.features import FEATURE_NAMES
    from ehafdi_monitor.core.windows.windowing import features_of_window, windows_from_record

    steps = [(500, 0.01), (3000, 0.0), (5500, 0.01), (8000, 0.0), (9000, 0.01), (13000, 0.0)]
    command, jack, spool = _actuator_stream(steps, 15500)
    clean = windows_from_record(np.arange(command.size) * PERIOD_S, command, jack, spool)
    assert [w.valid for w in clean] == [True, True, True, False, False, True]

    jack_bad, spool_bad = jack.copy(), spool.copy()
    jack_bad[500 + 300:500 + 310] = np.nan                # window 0: 10 samples lost in a row
    jack_bad[3000 + 1500] = np.nan                        # window 1: one lost jack sample (filled)
    spool_bad[3000 + 900] += 2e-4                         # ... and a spool spike (replaced)
    messages = sample_blocks(command, jack_bad, spool_bad)
    by_index = lambda topic, index: next(i for i, (t, m) in enumerate(messages)    # noqa: E731
                                         if t == topic and m.first_sample_index == index)
    # window 1 (3000-5000): duplicated blocks and a block of the spool moved three blocks later
    for index in (3500, 3600, 4000):
        i = by_index("jack_position", index)
        messages.insert(i + 1, messages[i])
    i = by_index("spool_position", 4200)
    messages.insert(i + 9, messages.pop(i))
    # window 2 (5500-7500): one jack block never arrives
    messages.pop(by_index("jack_position", 6000))
    # windows 3 and 4: the step at 9000 falls inside the window opened at 8000 (in the stream itself)
    # window 5 (13000-15000): jack blocks split in two, an empty and a malformed block in between
    i = by_index("jack_position", 13500)
    topic, whole = messages.pop(i)
    halves = sample_blocks(command[13500:13600], jack[13500:13600], spool[13500:13600],
                           first_index=13500, block_n=50)
    messages[i:i] = [m for m in halves if m[0] == "jack_position"]
    empty = sample_blocks(command[:1], jack[:1], spool[:1], first_index=14000)[0]
    empty[1].values_m = []
    zero_period = sample_blocks(command[:100], jack[:100], spool[:100], first_index=14000)[1]
    zero_period[1].sample_period_s = 0.0
    messages[i + 2:i + 2] = [empty, zero_period]

    harness.send(messages)
    got = harness.wait_for_features(6)
    assert [m.window_index for m in got] == [0, 1, 2, 3, 4, 5]
    expected = [(False, "jack: 10 consecutive samples lost at 30.00 ms"), (True, ""), (False, "gap"), (False, "cut short"),
                (False, "step started before the previous response window closed"), (True, "")]
    for msg, (valid, reason) in zip(got, expected):
        assert msg.valid == valid, (msg.window_index, msg.invalid_reason)
        assert reason in msg.invalid_reason, (msg.window_index, msg.invalid_reason)
        assert stamp_ns(msg.window_start) == EPOCH_NS + steps[msg.window_index][0] * 100_000
        assert msg.direction == (1 if steps[msg.window_index][1] > 0 else -1)
        raw = np.array([getattr(msg, name) for name in FEATURE_NAMES])
        if valid:
            repaired = msg.window_index == 1
            np.testing.assert_allclose(raw, features_of_window(clean[msg.window_index]), rtol=2e-3 if repaired else 1e-9)
            assert (msg.samples_filled, msg.spikes_replaced) == ((1, 1) if repaired else (0, 0))
            if repaired:
                assert list(msg.jack_repaired) == [msg.pre_step_samples + 1500]
                assert list(msg.spool_repaired) == [msg.pre_step_samples + 900]
                assert np.all(np.isfinite(msg.jack_m)) and msg.spool_m[msg.pre_step_samples + 900] < 5e-4
        else:
            assert np.all(np.isnan(raw)) and np.all(np.isnan(np.asarray(msg.normalised)))
            assert len(msg.jack_m) == len(msg.spool_m) == msg.pre_step_samples == 0
    # the cut-short window ends at the second step
    assert stamp_ns(got[3].window_end) == pytest.approx(EPOCH_NS + 8999 * 100_000, abs=1)

    c = harness.node.aligner.counters
    assert c.nan_samples == 11 and c.duplicates == 3 and c.out_of_order >= 1
    assert c.gaps == 1 and c.samples_lost == BLOCK_N
    assert c.malformed == 2 and c.length_mismatches >= 1
    assert harness.node.callback_errors == 0
    status = harness.node.status()
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == DiagnosticStatus.WARN, status.message
    assert "gaps +1" in status.message and "duplicates +3" in status.message
    assert status.name == "eha/feature_node: sensor input" and status.hardware_id == "eha"
    assert values["gaps"] == "1" and values["nan_samples"] == "11" and values["windows_invalid"] == "4"
    assert values["windows_valid"] == "2" and values["windows_repaired"] == "1" and values["windows_unrepairable"] == "1"
    assert values["samples_filled"] == "1" and values["spikes_replaced"] == "1" and values["blocks_refused"] == "2"
    assert "spikes_replaced +1" in status.message and "nan_samples +11" in status.message
    assert values["last_invalid_reason"] == got[4].invalid_reason
    # and it keeps working: the next clean step test gives a valid window
    more = _actuator_stream([(500, 0.01)], 2600)
    harness.send(sample_blocks(*more, first_index=20000))
    assert harness.wait_for_features(7)[6].valid


def test_without_a_model_raw_features_are_published_and_normalised_is_nan(ros_context, tmp_path):
    from diagnostic_msgs.msg import DiagnosticStatus

    from ehafdi_monitor.core.windows.windowing import REST_S, WINDOW_S
    from ehafdi_physics.step_test import simulate_step_tests
    from ehafdi_tools.offline import simulated_features

    h = Harness(ros_context, model_file=str(tmp_path / "missing.pt"))
    try:
        assert h.node.nominal is None and h.node.normalisation.startswith("unavailable")
        r = simulate_step_tests([0.0], [0.0], rest_s=REST_S, duration_s=WINDOW_S)
        h.send(sample_blocks(r.command_m[0], r.jack_m[0], r.spool_m[0]))
        msg = h.wait_for_features(1)[0]
        assert msg.valid
        assert msg.delay_time_s == pytest.approx(simulated_features(0.0, 0.0)[0][0, 0], rel=1e-9)
        assert all(math.isnan(v) for v in msg.normalised)
        status = h.node.status()       # it used to say OK
        assert status.level == DiagnosticStatus.WARN
        assert status.message.startswith("normalised features are NaN: model unavailable") and "missing.pt" in status.message
    finally:
        h.close()


def test_diagnostics_stale_until_input_then_ok_then_stale_when_it_stops(ros_context, model_path):
    from diagnostic_msgs.msg import DiagnosticStatus

    h = Harness(ros_context, model_file=model_path, input_timeout_s=0.3)
    try:
        assert spin_until(h.executor, lambda: h.diagnostics)        # the 1 Hz timer
        first = h.diagnostics[-1]
        assert first.name == "eha/feature_node: sensor input" and first.hardware_id == "eha"
        assert first.level == DiagnosticStatus.STALE and "no sensor samples received yet" in first.message
        h.send(sample_blocks(*_actuator_stream([], 1000)))
        assert spin_until(h.executor, lambda: h.node.aligner.counters.samples_aligned == 1000)
        assert h.node.status().level == DiagnosticStatus.OK
        time.sleep(0.4)
        status = h.node.status()
        assert status.level == DiagnosticStatus.STALE and "no sensor samples for" in status.message
    finally:
        h.close()


def test_simulator_to_feature_node_matches_the_batch_simulation(ros_context, model_path, serial_kernel):
    """The simulator node's step tests through the feature node: the first (from rest) equals the
    offline features; the next ones alternate direction."""
    from rclpy.parameter import Parameter

    from ehafdi_monitor.core.windows.features import FEATURE_NAMES
    from ehafdi_sim.nodes.simulator_node import SimulatorNode
    from ehafdi_tools.offline import simulated_features

    offline, _ = simulated_features(0.12, 0.07)      # also loads the compiled kernel before the clock runs
    h = Harness(ros_context, model_file=model_path)
    # One executor runs all three nodes, as ehafdi-stack does: the simulator must leave it time to
    # deliver the samples, so a modest real-time factor.
    simulator = SimulatorNode(context=ros_context, namespace="eha", parameter_overrides=[
        Parameter("clogging", value=0.12), Parameter("gain_loss", value=0.07),
        Parameter("step_test_period_s", value=0.25), Parameter("real_time_factor", value=2.0)])
    try:
        # discovery before the first tick: the simulator publishes from sample 0 once spun
        deadline = time.monotonic() + TIMEOUT_S
        while time.monotonic() < deadline and not all(
                p.get_subscription_count() > 0 for p in simulator.publishers_.values()):
            time.sleep(0.01)
        h.executor.add_node(simulator)
        got = h.wait_for_features(3)[:3]
        assert all(m.valid for m in got), [m.invalid_reason for m in got]
        assert [m.direction for m in got] == [1, -1, 1]
        raw = np.array([getattr(got[0], name) for name in FEATURE_NAMES])
        np.testing.assert_allclose(raw[[0, 1, 2, 4]], offline[0][[0, 1, 2, 4]], atol=5e-5)   # times
        np.testing.assert_allclose(raw[5:], offline[0][5:], rtol=1e-3)                       # spool
        assert raw[3] == pytest.approx(offline[0][3], rel=1e-3)
        starts = [stamp_ns(m.window_start) for m in got]
        assert np.abs(np.diff(starts) - 250_000_000).max() <= 1
        assert h.node.aligner.counters.problems() == 0
    finally:
        h.executor.remove_node(simulator)
        simulator.destroy_node()
        h.close()


def feed(node, messages):
    """Through the subscription callback itself, as the executor would call it."""
    for topic, msg in messages:
        node.on_block(topic, msg)


@pytest.fixture
def node(ros_context, model_path):
    from ehafdi_monitor.nodes.feature_node import FeatureNode

    n = FeatureNode(context=ros_context, namespace="eha", parameter_overrides=[])
    published = []
    n._publish, publish = (lambda w: (published.append(w), publish(w))), n._publish
    n.windows = published
    yield n
    n.destroy_node()


def test_unreadable_block_bytes_are_refused_and_the_stream_goes_on(node):
    """The raw subscription's callback: bytes that are no SampleBlock are counted as malformed,
    with the reason, and the serialised blocks around them give their windows."""
    from rclpy.serialization import serialize_message

    messages = sample_blocks(*step_test_stream(5_500))     # step tests at 0.05 and 0.30 s
    for k, (topic, msg) in enumerate(messages):
        if k == 40:
            node.on_serialized_block("jack_position", b"\x00\x01\x00\x00 not a block")
            node.on_serialized_block("spool_position", serialize_message(msg)[:-16])   # cut short
        node.on_serialized_block(topic, serialize_message(msg))
    c = node.aligner.counters
    assert c.malformed == 2 and c.blocks_received == len(messages) + 2
    assert [w.valid for w in node.windows] == [True, True], [w.reason for w in node.windows]
    assert node.callback_errors == 0
    last = {kv.key: kv.value for kv in node.status().values}["last_refusal"]
    assert last.startswith("spool_position block:") and "samples announced" in last


def test_one_block_at_another_period_no_longer_locks_the_node_out(node):
    """One jack block at 2e-4 s, then a healthy stream, once gave no valid
    window for good (period_mismatches grew with every block)."""
    stream = step_test_stream(10_500)                          # step tests at 0.05, 0.30, ..., 1.05 s
    messages = sample_blocks(*stream)
    k = next(i for i, (t, m) in enumerate(messages) if t == "jack_position" and m.first_sample_index == 200)
    messages.insert(k, ("jack_position", sample_block(200, stream[1][200:300], period_s=2e-4)))
    feed(node, messages)
    c = node.aligner.counters
    assert c.period_mismatches == 1 and c.period_changes == 0 and c.gaps == 0
    assert [w.valid for w in node.windows] == [True] * 4, [w.reason for w in node.windows]
    status = node.status()
    assert "period_mismatches +1" in status.message
    assert {kv.key: kv.value for kv in status.values}["last_refusal"] == \
        "jack_position block 200 at 0.0002 s: not confirmed by the other streams"


def test_a_rate_change_10_20_10_khz_is_followed(node):
    """A legitimate rate change; the node resets once and windows at each rate."""
    messages = []
    for rate, t0 in ((10_000.0, 0.0), (20_000.0, 0.5), (10_000.0, 1.0)):
        stream = step_test_stream(int(0.5 * rate), test_period_s=1.0, rate_hz=rate)   # one test per rate
        first = int(round(t0 * rate))
        messages += sample_blocks(*stream, first_index=first, block_n=int(0.01 * rate), period_s=1.0 / rate)
    feed(node, messages)
    c = node.aligner.counters
    assert c.period_changes == 2 and c.period_mismatches == 0
    assert [(w.valid, w.sample_period_s) for w in node.windows] == [(True, 1e-4), (True, 5e-5), (True, 1e-4)], \
        [w.reason for w in node.windows]
    assert [w.pre_step_samples for w in node.windows] == [200, 400, 200]


def test_memory_stays_bounded_in_samples_through_the_callback(node):
    """Memory: 70 blocks of 1e6 samples raised the node by 513 MiB, one of 1e7 per stream
    by 239 MiB for good, while the status said OK. Now they are refused and counted; the largest
    blocks allowed, with one stream silent, stay within the aligner's bound; and the node still
    windows a healthy stream afterwards."""
    import array
    import tracemalloc

    from diagnostic_msgs.msg import DiagnosticStatus

    from ehafdi_monitor.core.windows.alignment import MAX_BLOCK_SAMPLES, MAX_BUFFERED_SAMPLES

    feed(node, sample_blocks(*step_test_stream(3000)))          # a first window, buffers warm
    assert len(node.windows) == 1
    huge = sample_block(0, np.zeros(1))
    huge.values_m = array.array("d", bytes(8 * 10**6))
    giant = sample_block(0, np.zeros(1))
    giant.values_m = array.array("d", bytes(8 * 10**7))
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for k in range(70):
            huge.first_sample_index = 10**7 + k * 10**6
            node.on_block("jack_position", huge)
        for topic in ("commanded_position", "jack_position", "spool_position"):
            giant.first_sample_index = 10**9
            node.on_block(topic, giant)
        refused = tracemalloc.get_traced_memory()[0] - before
        for k in range(60):       # the largest blocks allowed, the spool silent, at two sample periods
            for topic, period in (("commanded_position", PERIOD_S), ("jack_position", PERIOD_S), ("commanded_position", 2e-4)):
                index = 3000 + k * MAX_BLOCK_SAMPLES
                node.on_block(topic, sample_block(index, np.zeros(MAX_BLOCK_SAMPLES), period_s=period,
                                                  stamp_ns=EPOCH_NS + index * 100_000))
        held = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    print(f"retained after refused blocks: {refused / 2**20:.2f} MiB; after the largest allowed: {held / 2**20:.2f} MiB")
    c = node.aligner.counters
    assert c.oversized_blocks == 73 and c.overflows > 0
    assert refused < 2**20                                       # nothing of 1.3 GB of refused samples kept
    assert node.aligner.buffered_samples <= MAX_BUFFERED_SAMPLES + MAX_BLOCK_SAMPLES
    assert held < 8 * (MAX_BUFFERED_SAMPLES + MAX_BLOCK_SAMPLES) + 2**20
    status = node.status()
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == DiagnosticStatus.WARN and "oversized_blocks +73" in status.message and "overflows +" in status.message
    assert values["last_refusal"] and int(values["blocks_refused"]) >= 73
    # a healthy stream after it: one gap, then windows as before
    feed(node, sample_blocks(*step_test_stream(3000), first_index=10**8))
    assert len(node.windows) == 2 and node.windows[-1].valid, (node.aligner.counters, node.aligner.last_refusal)


def test_stamps_that_disagree_between_jack_and_spool_are_refused(node):
    """The jack and spool stamps of the same samples are compared (they once were not)."""
    messages = sample_blocks(*step_test_stream(3000))
    k = next(i for i, (t, m) in enumerate(messages) if t == "spool_position" and m.first_sample_index == 1000)
    messages[k][1].header.stamp.nanosec += 3_000_000                     # 3 ms off the jack's
    feed(node, messages)
    c = node.aligner.counters
    assert c.stamp_mismatches == 1 and c.gaps == 1
    assert [w.valid for w in node.windows] == [False] and "gap" in node.windows[0].reason
    assert "stamp_mismatches +1" in node.status().message


def test_pre_step_is_a_read_only_parameter(node):
    from rclpy.parameter import Parameter

    assert node.get_parameter("pre_step_s").value == 0.02 and node.windower.pre_step_capacity == 200
    assert not node.set_parameters([Parameter("pre_step_s", value=0.05)])[0].successful
    assert node.set_parameters([Parameter("input_timeout_s", value=2.0)])[0].successful
    assert node.input_timeout_s == 2.0


def test_sensor_input_status_names_an_unusable_output():
    from ehafdi_monitor.core.health.status import OK, STALE, WARN, sensor_input_status

    base = dict(now_s=10.0, started_s=0.0, input_timeout_s=1.0, memory_s=5.0, values={})
    assert sensor_input_status(last_block_s=9.9, recent_problems={}, **base).level == OK
    warn = sensor_input_status(last_block_s=9.9, recent_problems={}, output_problem="normalised features are NaN", **base)
    assert warn.level == WARN and warn.message == "normalised features are NaN"
    both = sensor_input_status(last_block_s=9.9, recent_problems={"gaps": 1}, output_problem="no model", **base)
    assert both.level == WARN and both.message.endswith("gaps +1; no model")
    stale = sensor_input_status(last_block_s=None, recent_problems={}, output_problem="no model", **base)
    assert stale.level == STALE and stale.message.endswith("; no model")
