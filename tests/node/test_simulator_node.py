"""Simulator node: step-test timing and blocks, live parameter changes, refusals, batch agreement,
the clock and pacing, diagnostics, disturbances, the unit as built and the monitor's own jack
channel, and the executable's start-up and shutdown."""
import re
import time

import numpy as np
import pytest

from helpers.ros import stamp_ns

TIMEOUT_S = 15.0
RATE_HZ = 10_000.0
PERIOD_S = 1.0 / RATE_HZ
BLOCK_N = 100                      # 10 ms blocks at 10 kHz
STEP_PERIOD_S = 0.25
FIRST_STEP = 1000                  # the schedule's first step at 0.1 s
STEP_N = int(STEP_PERIOD_S * RATE_HZ)
# The test collector and the simulator share one executor: a modest real-time factor leaves it
# time to take every block (the simulator itself runs about 10x real time on this machine).
REAL_TIME_FACTOR = 2.0


@pytest.fixture(scope="module", autouse=True)
def _serial(serial_kernel):
    """Every test here runs the simulator: its kernel serial and loaded before any clock starts."""


class Run:
    """A simulator node in namespace eha and a collector of its three sensor topics."""

    def __init__(self, context, **parameters):
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter

        from ehafdi_common.contract import SENSOR_QOS, SENSOR_TOPICS
        from ehafdi_msgs.msg import SampleBlock
        from ehafdi_sim.nodes.simulator_node import SimulatorNode

        parameters = {"step_test_period_s": STEP_PERIOD_S, "real_time_factor": REAL_TIME_FACTOR, **parameters}
        self.collector = Node("sensor_collector", namespace="eha", context=context)
        self.blocks = {topic: [] for topic in SENSOR_TOPICS}
        for topic in SENSOR_TOPICS:
            self.collector.create_subscription(SampleBlock, topic, self.blocks[topic].append, SENSOR_QOS)
        self.node = SimulatorNode(context=context, namespace="eha",
                                  parameter_overrides=[Parameter(k, value=v) for k, v in parameters.items()])
        # Matched before the first tick, so every block from sample 0 on is delivered.
        deadline = time.monotonic() + TIMEOUT_S
        while not all(p.get_subscription_count() > 0 for p in self.node.publishers_.values()):
            assert time.monotonic() < deadline, "simulator publishers never matched"
            time.sleep(0.005)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.collector)
        self.executor.add_node(self.node)

    def samples(self):
        return min(sum(len(b.values_m) for b in blocks) for blocks in self.blocks.values())

    def spin_until_samples(self, n):
        deadline = time.monotonic() + TIMEOUT_S
        while self.samples() < n:
            assert time.monotonic() < deadline, f"only {self.samples()} samples of {n}"
            self.executor.spin_once(timeout_sec=0.02)

    def record(self):
        """Index-ordered arrays (command, jack, spool) of everything received, checked contiguous."""
        from ehafdi_common.contract import SENSOR_TOPICS
        n = self.samples()
        arrays = []
        for topic in SENSOR_TOPICS:
            values = np.concatenate([np.asarray(b.values_m) for b in self.blocks[topic]])[:n]
            arrays.append(values)
        return arrays

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.collector.destroy_node()


@pytest.fixture
def run_factory(ros_context):
    runs = []

    def make(**parameters):
        runs.append(Run(ros_context, **parameters))
        return runs[-1]
    yield make
    for run in runs:
        run.close()


def test_step_tests_have_the_scheduled_timing_amplitude_and_contiguous_blocks(run_factory):
    from ehafdi_common.contract import SENSOR_TOPICS

    run = run_factory()
    run.spin_until_samples(FIRST_STEP + 3 * STEP_N + 500)
    first_stamp = stamp_ns(run.blocks["commanded_position"][0].header.stamp)
    for topic in SENSOR_TOPICS:
        blocks = run.blocks[topic]
        assert [b.first_sample_index for b in blocks] == [k * BLOCK_N for k in range(len(blocks))], topic
        assert all(len(b.values_m) == BLOCK_N for b in blocks), topic
        assert all(b.sample_period_s == PERIOD_S for b in blocks), topic
        # stamps: the time of the first sample of the block, on one time base for all topics
        offsets = [stamp_ns(b.header.stamp) - first_stamp for b in blocks]
        assert offsets == [b.first_sample_index * 100_000 for b in blocks], topic
        assert all(np.all(np.isfinite(b.values_m)) for b in blocks), topic

    command, jack, spool = run.record()
    changes = np.flatnonzero(np.diff(command) != 0) + 1
    assert changes.tolist() == [FIRST_STEP + k * STEP_N for k in range(len(changes))]
    assert len(changes) >= 4
    assert np.all(command[:FIRST_STEP] == 0.0)
    levels = command[changes]
    assert levels.tolist() == [0.01 if k % 2 == 0 else 0.0 for k in range(len(changes))]   # alternating
    assert np.abs(np.diff(command[[0, *changes]])).tolist() == pytest.approx([0.01] * len(changes))
    # the jack follows each step within the step period, in the commanded direction
    for k, index in enumerate(changes[:-1]):
        assert jack[index + 2000] == pytest.approx(levels[k], abs=5e-4)
        assert np.sign(np.mean(spool[index:index + 50])) == (1 if k % 2 == 0 else -1)
    assert np.all(jack[:FIRST_STEP] == 0.0)


def test_a_live_gain_loss_change_shows_in_the_next_step_response(run_factory):
    from rclpy.parameter import Parameter

    from ehafdi_monitor.core.windows.windowing import features_of_window, windows_from_record
    from ehafdi_tools.offline import simulated_features

    run = run_factory()
    run.spin_until_samples(FIRST_STEP + 2200)               # the first response is complete
    changed_at = run.node.sample_index
    result = run.node.set_parameters([Parameter("gain_loss_pct", value=14.0)])[0]
    assert result.successful, result.reason
    assert run.node.get_parameter("gain_loss_pct").value == 14.0
    assert run.node.actuator.faults.gain_loss == 0.14
    run.spin_until_samples(FIRST_STEP + 3 * STEP_N + 2100)

    command, jack, spool = run.record()
    windows = windows_from_record(np.arange(command.size) * PERIOD_S, command, jack, spool)
    assert all(w.valid for w in windows[:4]), [w.reason for w in windows]
    starts = [int(round(w.start_time_s * RATE_HZ)) for w in windows]
    before = [w for w, s in zip(windows, starts) if s + 2000 < changed_at]
    after = [w for w, s in zip(windows, starts) if s > changed_at]
    assert len(before) >= 1 and len(after) >= 2
    plateau = lambda w: features_of_window(w)[5]          # noqa: E731  spool_saturation_m
    healthy, faulty = simulated_features([0.0, 0.0], [0.0, 0.14])[0][:, 5]
    assert faulty / healthy == pytest.approx(0.86, rel=0.01)
    for w in after[:2]:                                    # both directions
        assert plateau(w) / plateau(before[0]) == pytest.approx(faulty / healthy, rel=1e-3)


def test_out_of_range_values_are_refused_with_a_reason_and_the_node_keeps_publishing(run_factory):
    from rclpy.parameter import Parameter

    run = run_factory()
    run.spin_until_samples(500)
    for name, value in (("clogging_pct", 70.0), ("sensor_rate_hz", 300_000.0), ("gain_loss_pct", -10.0)):
        result = run.node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful, name
        assert result.reason, name
    rate_result = run.node.set_parameters([Parameter("sensor_rate_hz", value=300_000.0)])[0]
    assert "sensor_rate_hz" in rate_result.reason, rate_result.reason
    assert run.node.get_parameter("clogging_pct").value == 0.0
    assert run.node.get_parameter("sensor_rate_hz").value == 10_000.0
    assert run.node.actuator.faults.clogging == 0.0
    # a refused change in a batch refuses the batch; an allowed one afterwards is applied
    result = run.node.set_parameters_atomically([Parameter("clogging_pct", value=20.0),
                                                 Parameter("sensor_rate_hz", value=300_000.0)])
    assert not result.successful and run.node.actuator.faults.clogging == 0.0
    assert run.node.set_parameters([Parameter("clogging_pct", value=20.0)])[0].successful
    assert run.node.actuator.faults.clogging == 0.2
    received = run.samples()
    run.spin_until_samples(received + 1000)
    blocks = run.blocks["jack_position"]
    assert all(b.sample_period_s == PERIOD_S for b in blocks)
    assert [b.first_sample_index for b in blocks] == [k * BLOCK_N for k in range(len(blocks))]


def test_the_plant_options_start_the_node_and_are_set_live_with_their_types(run_factory):
    """A fleet file's valve_law: orifice, bulk_modulus_mpa: 1200, stribeck: true (docs/model.md
    §11) as node parameters; a wrong name or type is refused with a reason and changes nothing."""
    from rclpy.parameter import Parameter

    run = run_factory(valve_law="orifice", bulk_modulus_mpa=1200, stribeck=True)
    run.spin_until_samples(200)
    p = run.node.actuator.params
    assert (p.valve_law, p.bulk_modulus_pa, p.stribeck) == ("orifice", 1.2e9, True)
    for name, value, says in (("valve_law", "turbulent", "valve_law must be one of linear, orifice"),
                              ("stribeck", "yes", "expected 'Type.BOOL'"),      # rclpy's own type check
                              ("bulk_modulus_mpa", -5.0, "bulk_modulus_mpa")):
        result = run.node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and says in result.reason, (name, result.reason)
    assert run.node.actuator.params == p
    assert run.node.set_parameters([Parameter("valve_law", value="linear")])[0].successful
    assert run.node.actuator.params.valve_law == "linear"
    received = run.samples()
    run.spin_until_samples(received + 500)      # and it keeps publishing


def test_a_command_profile_is_set_live_and_its_band_takes_integers(run_factory):
    """command_profile random at command_band_hz [0, 10] is refused (a band starts above 0 Hz);
    [1, 10], integers, is taken as frequencies; the published command then moves between steps."""
    from rclpy.parameter import Parameter

    run = run_factory(step_test_period_s=0.0)
    run.spin_until_samples(300)
    assert list(run.node.get_parameter("command_band_hz").value) == [0.2, 3.0]
    refused = run.node.set_parameters([Parameter("command_band_hz", value=[0, 10])])[0]
    assert not refused.successful and "command_band_hz" in refused.reason
    assert run.node.set_parameters([Parameter("command_band_hz", value=[1, 10]),
                                    Parameter("command_profile", value="random")])[0].successful
    assert run.node.stream.config["command_band_hz"] == [1.0, 10.0]
    received = run.samples()
    run.spin_until_samples(received + 1000)
    command = np.concatenate([np.asarray(b.values_m) for b in run.blocks["commanded_position"]])[-800:]
    assert np.std(command) > 1e-4                 # no step tests: the profile alone moves it


def test_published_step_response_matches_the_batch_simulation(run_factory):
    """Noise off: the first step test from rest equals simulate_step_tests of the same case, and
    its features equal offline.simulated_features (times within 0.05 ms, spool within 0.1 %)."""
    from ehafdi_monitor.core.windows.windowing import features_of_window, windows_from_record
    from ehafdi_physics.step_test import simulate_step_tests
    from ehafdi_tools.offline import simulated_features

    run = run_factory(clogging_pct=12.0, gain_loss_pct=7.0)
    run.spin_until_samples(FIRST_STEP + 2100)
    command, jack, spool = run.record()
    windows = windows_from_record(np.arange(command.size) * PERIOD_S, command, jack, spool)
    assert len(windows) == 1 and windows[0].valid
    window = windows[0]
    assert window.start_time_s == pytest.approx(FIRST_STEP * PERIOD_S, abs=1e-9)

    batch = simulate_step_tests([0.12], [0.07])                        # from the step instant, 0.2 s
    assert window.jack_m.size == batch.jack_m.shape[1]
    np.testing.assert_allclose(window.jack_m, batch.jack_m[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(window.spool_m, batch.spool_m[0], rtol=0, atol=1e-10)

    got = features_of_window(window)
    offline, reasons = simulated_features(0.12, 0.07)
    assert not reasons[0]
    times = [0, 1, 2, 4]                       # delay, rise, settling, peak time
    np.testing.assert_allclose(got[times], offline[0][times], rtol=0, atol=5e-5)
    np.testing.assert_allclose(got[5:], offline[0][5:], rtol=1e-3)    # spool plateau and speed
    assert got[3] == pytest.approx(offline[0][3], rel=1e-3)            # overshoot


# --- the clock, pacing and blocks ---------------------------------------------------------------

def spin_for(executors, seconds):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        for executor in executors:
            executor.spin_once(timeout_sec=0.005)


def test_publish_clock_drives_a_use_sim_time_node_over_dds(ros_domain_id, run_factory):
    """/clock from the simulator moves the ROS time of a node in another participant that runs
    with use_sim_time; switched on live, it carries the stamps' time base."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    other = Context()
    rclpy.init(context=other, domain_id=ros_domain_id)
    try:
        follower = Node("sim_time_follower", context=other,
                        parameter_overrides=[Parameter("use_sim_time", value=True)])
        ticks = []
        follower.create_subscription(Clock, "/clock", ticks.append, 10)
        follower_executor = SingleThreadedExecutor(context=other)
        follower_executor.add_node(follower)
        run = run_factory(publish_clock=True, real_time_factor=4.0)
        spin_for([run.executor, follower_executor], 1.5)
        assert len(ticks) > 20
        follower_now = follower.get_clock().now().nanoseconds * 1e-9
        assert 0 < follower_now <= run.node.sim_time_s + 0.05           # simulated time from 0
        assert follower_now == pytest.approx(run.node.sim_time_s, abs=0.2)
        spin_for([run.executor, follower_executor], 1.0)
        later = follower.get_clock().now().nanoseconds * 1e-9
        assert later - follower_now == pytest.approx(4.0, rel=0.35)     # at the real-time factor
        # stamps and /clock share one time base
        block = run.blocks["jack_position"][-1]
        assert stamp_ns(block.header.stamp) * 1e-9 == pytest.approx(block.first_sample_index / RATE_HZ, abs=1e-9)
        # off, then on again live: /clock resumes on the same base
        assert run.node.set_parameters([Parameter("publish_clock", value=False)])[0].successful
        spin_for([run.executor, follower_executor], 0.3)
        count = len(ticks)
        spin_for([run.executor, follower_executor], 0.5)
        assert len(ticks) == count and run.node.clock_publisher is None
        assert run.node.set_parameters([Parameter("publish_clock", value=True)])[0].successful
        spin_for([run.executor, follower_executor], 0.5)
        assert len(ticks) > count
        assert follower.get_clock().now().nanoseconds * 1e-9 == pytest.approx(run.node.sim_time_s, abs=0.2)
        follower_executor.shutdown()
        follower.destroy_node()
    finally:
        other.try_shutdown()


def test_a_node_that_publishes_its_clock_later_follows_its_own_stamps(run_factory):
    """publish_clock set live on a node whose stamps count from the wall clock: /clock carries the
    stamps' time base (the epoch), not a second time line from zero."""
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    run = run_factory()
    ticks = []
    run.collector.create_subscription(Clock, "/clock", ticks.append, 10)
    run.spin_until_samples(500)
    assert run.node.set_parameters([Parameter("publish_clock", value=True)])[0].successful
    run.spin_until_samples(2000)
    assert ticks
    last_block = run.blocks["commanded_position"][-1]
    assert abs(stamp_ns(ticks[-1].clock) - stamp_ns(last_block.header.stamp)) < 0.2e9


def test_start_up_keeps_real_time_without_lag(run_factory):
    """The kernel is loaded before the clock starts: no lag at start-up, and at 1x the stamps
    follow the wall clock within a couple of blocks."""
    run = run_factory(real_time_factor=1.0)
    run.spin_until_samples(8000)
    assert run.node.pacer.slowed_s == 0.0 and run.node.pacer.skipped_s == 0.0
    wall_ns = time.time_ns()
    last = run.blocks["jack_position"][-1]
    behind_s = (wall_ns - stamp_ns(last.header.stamp)) * 1e-9
    assert 0.0 < behind_s < 0.1
    assert run.node.pacer.achieved_factor(time.monotonic()) == pytest.approx(1.0, rel=0.1)


def test_stamps_follow_the_clock_again_after_a_stall(run_factory):
    """The node not spun for 1.5 s (as under SIGSTOP): its stream has a gap (1.5 s less the 0.6 s
    it runs on without a heartbeat), then the stamps follow the wall clock again instead of staying
    behind."""
    run = run_factory(real_time_factor=1.0)
    run.spin_until_samples(3000)
    time.sleep(1.5)                                     # nobody spins the node
    before = len(run.blocks["jack_position"])
    spin_for([run.executor], 1.0)
    blocks = run.blocks["jack_position"]
    starts = [b.first_sample_index for b in blocks]
    jumps = [b - a for a, b in zip(starts, starts[1:]) if b - a != BLOCK_N]
    assert len(jumps) == 1 and jumps[0] >= 0.8 * RATE_HZ, jumps        # one honest gap
    assert run.node.pacer.stalls == 1 and run.node.pacer.skipped_s >= 0.8
    behind_s = (time.time_ns() - stamp_ns(blocks[-1].header.stamp)) * 1e-9
    assert 0.0 < behind_s < 0.1
    assert len(blocks) > before
    status = run.node.status()
    assert status.level == 1 and "stalled" in status.message


def test_block_period_set_live_gives_blocks_of_that_length_at_the_same_rate(run_factory):
    from rclpy.parameter import Parameter

    run = run_factory(real_time_factor=1.0)
    run.spin_until_samples(1000)
    for block_s in (0.005, 0.05):
        assert run.node.set_parameters([Parameter("block_period_s", value=block_s)])[0].successful
        spin_for([run.executor], 0.3)
        n0, t0 = run.samples(), time.monotonic()
        spin_for([run.executor], 2.0)
        rate = (run.samples() - n0) / (time.monotonic() - t0)
        assert rate == pytest.approx(RATE_HZ, rel=0.2), block_s      # not half of it (catch-up bursts aside)
        assert {len(b.values_m) for b in run.blocks["jack_position"][-5:]} == {int(block_s * RATE_HZ)}
    starts = [b.first_sample_index for b in run.blocks["jack_position"]]
    sizes = [len(b.values_m) for b in run.blocks["jack_position"]]
    assert all(a + n == b for a, n, b in zip(starts, sizes, starts[1:]))     # contiguous throughout


def test_real_time_factor_is_bounded_and_blocks_grow_with_it(run_factory):
    """Above the measured limit the factor is refused; at 10x the blocks are 50 ms long, so a topic
    carries 200 blocks per second at most, and the achieved factor is reported."""
    from rclpy.parameter import Parameter

    from ehafdi_sim.core.pacing import MAX_BLOCK_RATE_HZ
    from ehafdi_sim.core.simulator import MAX_REAL_TIME_FACTOR

    run = run_factory(real_time_factor=1.0)
    result = run.node.set_parameters([Parameter("real_time_factor", value=1000.0)])[0]
    assert not result.successful
    assert run.node.set_parameters([Parameter("real_time_factor", value=10.0)])[0].successful
    assert MAX_REAL_TIME_FACTOR >= 10.0
    spin_for([run.executor], 2.0)
    sizes = {len(b.values_m) for b in run.blocks["jack_position"][-10:]}
    assert sizes == {int(10.0 / MAX_BLOCK_RATE_HZ * RATE_HZ)}
    achieved = run.node.pacer.achieved_factor(time.monotonic())
    values = status_values_of(run.node.status())
    assert float(values["real_time_factor_achieved"]) == pytest.approx(achieved, rel=0.2)
    assert values["real_time_factor_requested"] == "10"


def status_values_of(report):
    return {k: str(v) for k, v in report.values.items()}


# --- parameters: refusals, warnings, units ------------------------------------------------------

def test_step_test_period_shorter_than_a_window_is_refused_with_the_reason(run_factory):
    from rclpy.parameter import Parameter

    run = run_factory()
    for period in (1e-4, 0.2):
        result = run.node.set_parameters([Parameter("step_test_period_s", value=period)])[0]
        assert not result.successful
        assert "0.25 s" in result.reason and "window" in result.reason
    for period in (0.0, 0.25, 2.0):
        assert run.node.set_parameters([Parameter("step_test_period_s", value=period)])[0].successful
    assert run.node.schedule.period_s == 2.0


def test_an_untrained_step_amplitude_is_accepted_with_a_warning(run_factory):
    from rclpy.parameter import Parameter

    run = run_factory()
    assert run.node.status().level != 1 or "step_amplitude" not in run.node.status().message
    assert run.node.set_parameters([Parameter("step_amplitude_m", value=0.02)])[0].successful
    status = run.node.status()
    assert status.level == 1 and "step_amplitude_m = 0.02 m" in status.message and "0.01 m" in status.message
    described = run.node.describe_parameter("step_amplitude_m").description
    assert "0.01 m steps only" in described


def test_a_negative_seed_is_refused_naming_the_parameter(ros_context):
    from rclpy.parameter import Parameter

    from ehafdi_sim.nodes.simulator_node import SimulatorNode

    with pytest.raises(Exception, match="seed"):
        SimulatorNode(context=ros_context, namespace="eha", parameter_overrides=[Parameter("seed", value=-1)])


def test_the_old_fraction_parameters_still_start_the_node_in_percent(run_factory):
    run = run_factory(clogging=0.12, gain_loss=0.07)
    assert run.node.get_parameter("clogging_pct").value == pytest.approx(12.0)
    assert run.node.actuator.faults.clogging == pytest.approx(0.12)
    assert run.node.actuator.faults.gain_loss == pytest.approx(0.07)


def test_refusals_and_changes_are_counted_on_diagnostics(run_factory):
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64

    run = run_factory()
    publisher = run.collector.create_publisher(Float64, "cmd_position", 10)
    assert run.node.set_parameters([Parameter("clogging_pct", value=5.0)])[0].successful
    assert not run.node.set_parameters([Parameter("clogging_pct", value=80.0)])[0].successful
    deadline = time.monotonic() + TIMEOUT_S
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        run.executor.spin_once(timeout_sec=0.01)
    publisher.publish(Float64(data=1.0))
    spin_for([run.executor], 0.5)
    values = run.node.status().values
    assert values["refused_parameter_changes"] == 1 and values["accepted_parameter_changes"] == 1
    assert values["refused_commands"] == 1
    assert run.node.status().level == 1 and "refused" in run.node.status().message
    assert float(values["clogging_pct_now"]) == 5.0


def test_diagnostics_are_published_with_the_achieved_factor(run_factory):
    """The status carries the factor the stream achieved and the disturbances injected. A stream
    that kept pace (nothing given up to overload) achieved the factor asked and is OK; one that
    could not (a CI machine once ran it at 1.48x of 2x, 0.34 s behind) says so at WARN."""
    from diagnostic_msgs.msg import DiagnosticArray

    from helpers.ros import status_values

    run = run_factory(leakage_factor=100.0, jack_adc_bits=12)
    statuses = []
    run.collector.create_subscription(DiagnosticArray, "/diagnostics", lambda m: statuses.extend(m.status), 10)
    spin_for([run.executor], 2.6)
    mine = [s for s in statuses if s.name == "eha: simulator"]
    assert mine and mine[-1].hardware_id == "eha"
    values = status_values(mine[-1])
    achieved = float(values["real_time_factor_achieved"])
    assert "leakage_factor=100.0" in values["disturbances"] and "jack_adc_bits=12" in values["disturbances"]
    assert 0.0 < achieved <= 1.1 * REAL_TIME_FACTOR
    if float(values["slowed_s"]) == 0.0 and int(values["stalls"]) == 0:
        assert achieved == pytest.approx(REAL_TIME_FACTOR, rel=0.15)   # a backlog of up to CATCH_UP_S
    said = re.search(r"running at ([0-9.]+)x", mine[-1].message)
    assert said and float(said.group(1)) == pytest.approx(achieved, abs=0.0051)   # 2 decimals there, 3 here
    if achieved >= 0.9 * REAL_TIME_FACTOR:
        assert mine[-1].level == b"\x00" and "x, injecting" in mine[-1].message
    else:
        assert mine[-1].level == b"\x01" and "x of 2x asked" in mine[-1].message


# --- faults grow, the world changes, the sensors misbehave ---------------------------------------

def test_faults_grow_at_their_rate_in_simulated_time(run_factory):
    """3600 %/h is 1 % per simulated second: the damage grows while the node runs."""
    run = run_factory(clogging_pct=2.0, clogging_rate_pct_per_h=3600.0, step_test_period_s=0.0)
    run.spin_until_samples(15000)
    t = run.node.sim_time_s
    assert run.node.stream.damage_pct()["clogging"] == pytest.approx(2.0 + t, rel=1e-6)
    assert run.node.actuator.faults.clogging == pytest.approx((2.0 + t) / 100, abs=0.0002)
    assert run.node.stream.damage_pct()["gain_loss"] == 0.0


def test_a_frozen_jack_sensor_publishes_a_constant_and_adc_bits_quantise_the_spool(run_factory):
    from rclpy.parameter import Parameter

    run = run_factory(noise_jack_sigma_m=1e-5, noise_spool_sigma_m=1e-6)
    run.spin_until_samples(FIRST_STEP + 300)
    result = run.node.set_parameters_atomically([Parameter("jack_frozen", value=True),
                                                 Parameter("spool_adc_bits", value=10)])
    assert result.successful, result.reason
    changed_at = run.node.sample_index
    run.spin_until_samples(changed_at + 3000)
    command, jack, spool = run.record()
    after = slice(changed_at + 100, None)
    assert np.ptp(jack[after]) == 0.0 and np.ptp(jack[:changed_at]) > 0
    step = 2 * 1.25e-3 / 2 ** 10
    np.testing.assert_allclose(spool[after] / step, np.round(spool[after] / step), atol=1e-6)


def test_a_sample_clock_error_stretches_the_response_by_its_factor(ros_context):
    """A 5 % fast acquisition clock: the same response spans 5 % fewer published samples."""
    def crossing_delay(**parameters):
        run = Run(ros_context, **parameters)
        try:
            run.spin_until_samples(FIRST_STEP + 2000)
            command, jack, _ = run.record()
        finally:
            run.close()
        step = np.argmax(command > 0.005)
        return np.argmax(jack > 0.005) - step

    plain, fast = crossing_delay(), crossing_delay(sample_clock_error=0.05)
    assert fast / plain == pytest.approx(1 / 1.05, abs=0.01)


def test_actuator_state_topic_carries_scalars_at_its_period(run_factory):
    from ehafdi_msgs.msg import ActuatorState

    run = run_factory(state_period_s=0.02, clogging_pct=3.0)
    states = []
    run.collector.create_subscription(ActuatorState, "actuator_state", states.append, 50)
    run.spin_until_samples(FIRST_STEP + 1500)
    spin_for([run.executor], 0.2)
    command, jack, spool = run.record()
    indices = [s.sample_index for s in states]
    assert np.all(np.diff(indices) == 200)
    for s in states[:40]:
        if s.sample_index < command.size:
            assert (s.command_m, s.jack_m, s.spool_m) == (command[s.sample_index], jack[s.sample_index],
                                                          spool[s.sample_index])
    assert {s.clogging_pct for s in states} == {3.0}
    assert stamp_ns(states[1].header.stamp) - stamp_ns(states[0].header.stamp) == 20_000_000


# --- the executable: stalls and signals ------------------------------------------------------

def simulator_executable():
    import os
    prefix = os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
    return next(os.path.join(p, "lib", "ehafdi_sim", "simulator_node") for p in prefix
                if os.path.exists(os.path.join(p, "lib", "ehafdi_sim", "simulator_node")))


def start_simulator(*ros_args):
    import subprocess
    import sys
    return subprocess.Popen([sys.executable, simulator_executable(), "--ros-args", "-r", "__ns:=/eha", *ros_args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_the_process_after_sigstop_follows_the_clock_and_stops_on_sigint(ros_domain_id, ros_context):
    """SIGSTOP for 2 s: one gap, then stamps within 0.1 s of the wall clock (they stayed 5.2 s
    behind before). SIGINT then stops it cleanly."""
    import signal

    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from ehafdi_common.contract import SENSOR_QOS
    from ehafdi_msgs.msg import SampleBlock

    listener = Node("stall_listener", namespace="eha", context=ros_context)
    blocks = []
    listener.create_subscription(SampleBlock, "jack_position", lambda m: blocks.append((time.time_ns(), m)),
                                 SENSOR_QOS)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(listener)
    process = start_simulator()
    try:
        deadline = time.monotonic() + 30
        while len(blocks) < 200 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert len(blocks) >= 200
        process.send_signal(signal.SIGSTOP)
        time.sleep(2.0)
        process.send_signal(signal.SIGCONT)
        count = len(blocks)
        spin_for([executor], 2.0)
        after = blocks[count:]
        assert len(after) > 100
        lags = [(wall - stamp_ns(m.header.stamp)) * 1e-9 for wall, m in after[-50:]]
        assert max(lags) < 0.1, max(lags)
        starts = [m.first_sample_index for _, m in blocks]
        gaps = [b - a for a, b in zip(starts, starts[1:]) if b - a != BLOCK_N]
        assert len(gaps) == 1 and gaps[0] > 1.0 * RATE_HZ
    finally:
        process.send_signal(signal.SIGINT)
        output = process.communicate(timeout=20)[0]
        listener.destroy_node()
    assert process.returncode == 0, output
    assert "stalled" in output and "Traceback" not in output


# A SIGINT 1.2 s into the start once left the process running (one full CI run of many, the
# machine busy; 66 runs of the case here, half of them with both cores loaded, all stopped): its
# last line was the node's first. Such a run gives every thread's stack (SIGUSR1, node_runner)
# and, only then, is tried once more.
STUCK = "did not stop within 10 s"


@pytest.mark.flaky(reruns=1, only_rerun=[STUCK])
@pytest.mark.parametrize("signals,after_s", [
    (("SIGINT",), 2.5), (("SIGTERM",), 2.5), (("SIGINT", "SIGINT"), 2.5), (("SIGINT", "SIGTERM"), 2.5),
    (("SIGTERM",), 0.8), (("SIGINT",), 1.2)])
def test_the_process_stops_promptly_on_any_signal_sequence(ros_domain_id, signals, after_s):
    """Signals while starting, while running and during the clean-up (a second Ctrl-C): the
    process always exits within 10 s, without a traceback once rclpy is up (rc 0, or the signal's
    own when a second one lands after the clean-up)."""
    import signal
    import subprocess

    process = start_simulator("-p", "real_time_factor:=4.0")
    time.sleep(after_s)
    started = time.monotonic()
    for name in signals:
        process.send_signal(getattr(signal, name))
        time.sleep(0.02)
    try:
        output = process.communicate(timeout=10)[0]
    except subprocess.TimeoutExpired:
        process.send_signal(signal.SIGUSR1)       # every thread's stack, then end it
        time.sleep(1.0)
        process.kill()
        raise AssertionError(f"{STUCK} after {signals} at {after_s} s:\n{process.communicate()[0]}") from None
    assert time.monotonic() - started < 10
    if "Traceback" in output:
        assert "KeyboardInterrupt" in output and "import" in output, output   # Python still importing
    else:
        assert process.returncode in (0, -signal.SIGINT, -signal.SIGTERM), output
        if len(signals) == 1 and after_s > 2:
            assert process.returncode == 0, output


def test_pre_serialised_sample_blocks_equal_what_rclpy_serialises():
    """The bytes the simulator publishes: the fields rclpy would write, byte for byte outside the
    padding rclpy leaves uninitialised, and they deserialise to the same message."""
    import array

    from rclpy.serialization import deserialize_message, serialize_message

    from ehafdi_common.sample_block_wire import serialized_sample_block
    from ehafdi_msgs.msg import SampleBlock

    rng = np.random.default_rng(0)
    for n, stamp, index, period in ((100, 1_765_000_000_123_456_789, 12_345_678_901, 1e-4), (0, 0, 0, 5e-6),
                                    (2500, 7, 3, 1e-5)):
        values = rng.normal(0, 0.01, n)
        values[::7] = np.nan
        ours = serialized_sample_block(stamp, index, period, values)
        msg = deserialize_message(ours, SampleBlock)
        assert (stamp_ns(msg.header.stamp), msg.first_sample_index, msg.sample_period_s) == (stamp, index, period)
        np.testing.assert_array_equal(np.asarray(msg.values_m), values)
        reference = SampleBlock(first_sample_index=index, sample_period_s=period)
        reference.header.stamp.sec, reference.header.stamp.nanosec = divmod(stamp, 10**9)
        reference.values_m = array.array("d", values.tobytes())
        theirs = serialize_message(reference)
        assert len(theirs) == len(ours)
        padding = {17, 18, 19, 40, 41, 42, 43}      # after frame_id's NUL, and before the doubles
        assert all(a == b for k, (a, b) in enumerate(zip(ours, theirs)) if k not in padding)


def test_the_supply_pressure_has_its_own_period_and_follows_a_change_at_once(run_factory):
    """The transducer publishes every supply_pressure_period_s of wall time whether or not
    actuator_state is on, and a new supply pressure at once."""
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import FluidPressure

    from ehafdi_common.contract import SUPPLY_PRESSURE

    run = run_factory(state_period_s=0.0, supply_pressure_period_s=0.2)
    readings = []
    run.collector.create_subscription(FluidPressure, SUPPLY_PRESSURE, lambda m: readings.append((time.monotonic(), m)),
                                      QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    run.spin_until_samples(1000)
    spin_for([run.executor], 2.0)
    times = np.array([t for t, _ in readings])
    assert readings and {m.fluid_pressure for _, m in readings} == {21.0e6}
    gaps = np.diff(times[1:])            # the first may come before the collector matched
    assert gaps.size >= 5 and 0.15 < np.median(gaps) < 0.3
    assert run.node.set_parameters([Parameter("supply_pressure_mpa", value=18.0)])[0].successful
    changed = len(readings)
    spin_for([run.executor], 0.1)        # less than a period: the change goes out at once
    after = [m.fluid_pressure for _, m in readings[changed:]]
    # a periodic reading published before the change may still be taken after it, never one after
    assert 18.0e6 in after and set(after[after.index(18.0e6):]) == {18.0e6}, after
    assert run.node.set_parameters([Parameter("supply_pressure_period_s", value=0.0)])[0].successful
    spin_for([run.executor], 0.3)
    quiet = len(readings)
    spin_for([run.executor], 0.6)
    assert len(readings) == quiet        # 0: no readings


# --- the unit as built, and the monitor's own jack channel ----------------------------------------

def test_the_unit_is_drawn_once_named_on_diagnostics_and_read_only(run_factory):
    from rclpy.parameter import Parameter

    from ehafdi_physics.tolerances import ToleranceTable

    run = run_factory(unit_seed=7, unit_serial="EHA-0007")
    assert dict(run.node.config.unit) == ToleranceTable.load().draw(7)
    values = status_values_of(run.node.status())
    assert values["unit_serial"] == "EHA-0007" and values["unit"].startswith("seed 7: ")
    for name, value in (("unit_seed", 8), ("unit_serial", "EHA-0008"), ("tolerance_file", "/tmp/x.yaml")):
        assert run.node.describe_parameter(name).read_only
        assert not run.node.set_parameters([Parameter(name, value=value)])[0].successful
    assert run.node.config.unit == ToleranceTable.load().draw(7) and run.node.unit_serial == "EHA-0007"


def test_the_serial_defaults_to_the_namespace_and_to_eha_at_the_root(run_factory, ros_context):
    from ehafdi_sim.nodes.simulator_node import SimulatorNode

    run = run_factory()
    assert run.node.unit_serial == "eha" and status_values_of(run.node.status())["unit_serial"] == "eha"
    for namespace, serial in (("/", "eha"), ("/fleet/left_aileron", "fleet/left_aileron")):
        node = SimulatorNode(context=ros_context, namespace=namespace)
        try:
            assert node.unit_serial == serial and node.status().values["unit_serial"] == serial
            assert node.actuator.params == node.actuator.nominal        # unit_seed 0: the nominal actuator
        finally:
            node.destroy_node()


def test_explicit_changes_and_bandwidths_set_live_keep_the_unit(run_factory):
    from rclpy.parameter import Parameter

    from ehafdi_physics.parameters import EhaParameters

    run = run_factory(unit_seed=3)
    drawn = run.node.config.unit
    nominal = EhaParameters()
    for name, value in (("jack_sensor_bandwidth_hz", 500.0), ("spool_sensor_bandwidth_hz", 800.0),
                        ("flow_gain_factor", 0.5)):
        assert not run.node.describe_parameter(name).read_only
        assert run.node.set_parameters([Parameter(name, value=value)])[0].successful
    params = run.node.actuator.params
    assert (params.jack_sensor_bandwidth_hz, params.spool_sensor_bandwidth_hz) == (500.0, 800.0)
    assert params.valve_flow_gain_m2_per_s == pytest.approx(nominal.valve_flow_gain_m2_per_s
                                                            * drawn["flow_gain_factor"] * 0.5)
    assert params.feedback_wire_gain_nm_per_m == pytest.approx(nominal.feedback_wire_gain_nm_per_m
                                                               * drawn["feedback_wire_factor"])
    assert not run.node.set_parameters([Parameter("jack_sensor_bandwidth_hz", value=-1.0)])[0].successful
    assert run.node.set_parameters([Parameter("jack_sensor_bandwidth_hz", value=0.0)])[0].successful
    assert run.node.actuator.params.jack_sensor_bandwidth_hz == 0.0
    run.spin_until_samples(1500)          # and it runs


def test_a_monitor_jack_channel_set_live_publishes_noise_of_its_own(run_factory):
    """No step tests and no loop noise: the jack rests at 0 and reads 0, until the monitor's own
    channel with 10 um of noise is switched on; from the next block the published jack is that noise."""
    from rclpy.parameter import Parameter

    run = run_factory(step_test_period_s=0.0)
    run.spin_until_samples(500)
    quiet = run.samples()
    result = run.node.set_parameters([Parameter("monitor_jack_channel", value=True),
                                      Parameter("noise_monitor_jack_sigma_m", value=10e-6)])
    assert all(r.successful for r in result)
    run.spin_until_samples(quiet + 3000)
    _, jack, _ = run.record()
    assert np.all(jack[:quiet] == 0.0)
    assert np.std(jack[-2000:]) == pytest.approx(10e-6, rel=0.1)
    assert abs(run.node.actuator.jack_m) < 1e-9                  # the jack did not move: only the record


def test_a_bad_tolerance_file_refuses_start_naming_it(ros_context, tmp_path):
    from rclpy.parameter import Parameter

    from ehafdi_physics.parameters import ParameterError
    from ehafdi_sim.nodes.simulator_node import SimulatorNode

    bad = tmp_path / "tolerances.yaml"
    bad.write_text("tolerances:\n  load_n: {distribution: normal, sigma: 0.1}\n")
    for path in (bad, tmp_path / "missing.yaml"):
        with pytest.raises(ParameterError, match=f"tolerance_file: .*{path}"):
            SimulatorNode(context=ros_context, namespace="eha", parameter_overrides=[
                Parameter("tolerance_file", value=str(path)), Parameter("unit_seed", value=4)])


def test_the_executable_logs_its_unit_and_refuses_a_bad_tolerance_file_in_one_line(ros_domain_id, tmp_path):
    import select
    import signal

    missing = tmp_path / "missing.yaml"
    process = start_simulator("-p", f"tolerance_file:={missing}")
    output = process.communicate(timeout=60)[0]
    assert process.returncode == 1, output
    said = [line for line in output.splitlines() if "cannot start" in line]
    assert len(said) == 1 and f"tolerance_file: tolerance table {missing}: No such file" in said[0], output
    assert "Traceback" not in output

    process = start_simulator("-p", "unit_seed:=3", "-p", "unit_serial:=EHA-3")
    lines, deadline = [], time.monotonic() + 60
    try:
        while time.monotonic() < deadline and not any("unit EHA-3: seed 3: " in line for line in lines):
            if select.select([process.stdout], [], [], 0.5)[0]:
                lines.append(process.stdout.readline())
    finally:
        process.send_signal(signal.SIGINT)
        lines += process.communicate(timeout=20)[0].splitlines()
    assert any("unit EHA-3: seed 3: flow_gain_factor=" in line for line in lines), lines
