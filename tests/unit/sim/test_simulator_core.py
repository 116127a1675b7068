"""The simulator node's core without ROS: settings, their joint rules, the block stream, the unit
as built, the monitor's own jack channel and the status decision."""

import numpy as np
import pytest

from ehafdi_physics.parameters import EhaParameters, ParameterError, changed_parameters
from ehafdi_physics.step_test import simulate_step_tests
from ehafdi_physics.tolerances import ToleranceTable
from ehafdi_sim.core.simulator import (
    MIN_STEP_TEST_PERIOD_S,
    SETTINGS,
    ActuatorStream,
    SimulatorConfig,
    simulator_status,
)


def test_every_setting_has_a_description_and_its_default_is_valid():
    config = SimulatorConfig()
    for name, spec in SETTINGS.items():
        assert spec.description, name
        assert config[name] == spec.default
    assert config.active_disturbances() == {} and config.warnings() == []


@pytest.mark.parametrize("updates,match", [
    ({"step_test_period_s": 1e-4}, "at least 0.25 s"), ({"clogging_pct": 51.0}, "clogging_pct"),
    ({"sensor_rate_hz": 300_000.0}, "sensor_rate_hz"), ({"degradation_profile": "cubic"}, "degradation_profile"),
    ({"jack_adc_bits": 2.5}, "jack_adc_bits"), ({"seed": -1}, "seed"), ({"leakage_factor": -1.0}, "leakage_factor"),
    ({"real_time_factor": 1000.0}, "real_time_factor"), ({"spool_stuck": "yes"}, "spool_stuck|stuck"),
])
def test_bad_settings_are_refused_with_a_reason_naming_them(updates, match):
    with pytest.raises(ParameterError, match=match):
        SimulatorConfig().updated(updates)


def test_a_sensor_period_need_not_be_whole_time_steps():
    """30 kHz is no whole number of the largest step; the kernel runs a shorter one (model.md §6.2)."""
    config = SimulatorConfig().updated({"sensor_rate_hz": 30_000.0})
    stream = ActuatorStream(config)
    assert stream.next_block(300).jack_m.size == 300


def test_the_step_test_period_rule_keeps_zero_and_a_window_plus_rest():
    assert MIN_STEP_TEST_PERIOD_S == pytest.approx(0.25)
    for period in (0.0, 0.25, 0.5):
        assert SimulatorConfig().updated({"step_test_period_s": period})["step_test_period_s"] == period


def test_an_untrained_step_amplitude_is_a_warning_not_a_refusal():
    config = SimulatorConfig().updated({"step_amplitude_m": -0.02})
    assert config.warnings() and "0.01 m steps only" in config.warnings()[0]


def test_the_stream_reproduces_the_batch_step_test():
    """Blocks of the stream from rest equal simulate_step_tests, faults in percent."""
    config = SimulatorConfig.from_values({"clogging_pct": 12.0, "gain_loss_pct": 7.0})
    stream = ActuatorStream(config)
    blocks = [stream.next_block(100) for _ in range(32)]
    command = np.concatenate([b.command_m for b in blocks])
    jack = np.concatenate([b.jack_m for b in blocks])
    step = int(np.argmax(command > 0))
    assert step == 1000                                          # first step at 0.1 s
    batch = simulate_step_tests(0.12, 0.07)
    np.testing.assert_array_equal(jack[step:step + 2001], batch.jack_m[0])
    assert [b.first_index for b in blocks] == [100 * k for k in range(32)]


def test_growth_is_rebased_when_a_rate_changes_and_restarts_when_the_damage_is_set():
    stream = ActuatorStream(SimulatorConfig.from_values({"clogging_rate_pct_per_h": 3600.0,
                                                         "step_test_period_s": 0.0}))
    for _ in range(100):
        stream.next_block(100)                                   # 1 s: 1 %
    assert stream.damage_pct()["clogging"] == pytest.approx(1.0)
    stream.configure(stream.config.updated({"clogging_rate_pct_per_h": 1800.0}))
    for _ in range(100):
        stream.next_block(100)
    assert stream.damage_pct()["clogging"] == pytest.approx(1.5)  # continued from 1 %, half as fast
    stream.configure(stream.config.updated({"clogging_pct": 10.0}))
    assert stream.damage_pct()["clogging"] == pytest.approx(10.0)
    assert stream.actuator.faults.clogging == pytest.approx(0.10)


def test_a_skip_moves_the_time_line_and_the_stream_goes_on():
    stream = ActuatorStream(SimulatorConfig.from_values({"sample_clock_error": 0.02}))
    stream.next_block(100)
    stream.skip(10_000)
    block = stream.next_block(100)
    assert block.first_index == 10_100 and block.jack_m.size == 100
    assert stream.physics_index == pytest.approx(10_200 * 1.02, abs=3)


def status(**overrides):
    arguments = dict(now_s=100.0, requested_factor=1.0, achieved_factor=1.0, lag_s=0.0, block_s=0.01, stalls=0,
                     skipped_s=0.0, slowed_s=0.0, last_stall_s=None, refused_commands=0, refused_changes=0,
                     accepted_changes=0, last_refusal_s=None, config=SimulatorConfig(),
                     damage_pct={"clogging": 0.0, "gain_loss": 0.0}, sim_time_s=10.0, running=True)
    return simulator_status(**{**arguments, **overrides})


def test_status_is_ok_when_running_as_asked_and_lists_disturbances():
    report = status()
    assert report.level == 0 and report.message == "running at 1.00x"
    report = status(config=SimulatorConfig().updated({"jack_adc_bits": 12, "load_n": 5000.0}))
    assert report.level == 0 and "injecting jack_adc_bits, load_n" in report.message
    assert report.values["disturbances"] == "jack_adc_bits=12, load_n=5000.0"


@pytest.mark.parametrize("overrides,words", [
    ({"achieved_factor": 0.5}, "running at 0.50x of 1x asked"),
    ({"last_stall_s": 95.0, "stalls": 1, "skipped_s": 5.2}, "stalled: 5.20 s"),
    ({"last_refusal_s": 99.0, "refused_changes": 2}, "refused 2 parameter change"),
    ({"running": False}, "not started"),
    ({"config": SimulatorConfig().updated({"step_amplitude_m": 0.02})}, "step_amplitude_m"),
])
def test_status_warns_with_the_reason(overrides, words):
    report = status(**overrides)
    assert report.level == 1 and words in report.message


def test_status_forgets_old_stalls_and_refusals_and_errors_on_failure():
    assert status(last_stall_s=80.0, last_refusal_s=80.0, stalls=1).level == 0
    report = status(failure="RuntimeError: boom")
    assert report.level == 2 and "stopped: RuntimeError: boom" in report.message


# --- the unit as built: drawn from the tolerance table, explicit changes on top ------------------

def test_unit_seed_0_is_the_nominal_actuator_exactly():
    stream = ActuatorStream(SimulatorConfig())
    assert stream.config.unit == {} and stream.actuator.params == EhaParameters()
    assert all(SETTINGS[name].read_only for name in ("unit_serial", "unit_seed", "tolerance_file"))


def test_a_unit_seed_draws_the_table_s_factors_and_explicit_ones_apply_on_top():
    drawn = ToleranceTable.load().draw(7)
    config = SimulatorConfig.from_values({"unit_seed": 7, "flow_gain_factor": 0.8, "friction_factor": 2.0,
                                          "supply_pressure_mpa": 15.0})
    assert dict(config.unit) == drawn and set(drawn) >= {"flow_gain_factor", "friction_factor", "leakage_factor"}
    params = ActuatorStream(config).actuator.params
    expected = {**drawn, "flow_gain_factor": drawn["flow_gain_factor"] * 0.8,
                "friction_factor": drawn["friction_factor"] * 2.0, "supply_pressure_mpa": 15.0}
    assert params == changed_parameters(EhaParameters(), **expected)
    nominal = EhaParameters()
    assert params.static_friction_n == pytest.approx(nominal.static_friction_n * drawn["friction_factor"] * 2.0)
    assert params.leakage_m3_per_s_pa == pytest.approx(nominal.leakage_m3_per_s_pa * drawn["leakage_factor"])
    assert params.supply_pressure_pa == 15.0e6                # absolute: as set, whatever the unit


def test_a_unit_s_stream_is_the_batch_step_test_of_that_unit():
    """The unit's blocks from rest equal simulate_step_tests with the drawn factors times the explicit ones."""
    drawn = ToleranceTable.load().draw(11)
    stream = ActuatorStream(SimulatorConfig.from_values({"unit_seed": 11, "amplifier_gain_factor": 1.5}))
    jack = np.concatenate([stream.next_block(100).jack_m for _ in range(31)])
    changes = {**drawn, "amplifier_gain_factor": drawn["amplifier_gain_factor"] * 1.5}
    batch = simulate_step_tests(0.0, 0.0, changes=changes)
    np.testing.assert_array_equal(jack[1000:3001], batch.jack_m[0])
    assert np.abs(jack[1000:3001] - simulate_step_tests(0.0, 0.0).jack_m[0]).max() > 1e-5   # not the nominal one


def test_two_unit_seeds_are_two_units_and_one_seed_the_same_unit():
    configs = [SimulatorConfig.from_values({"unit_seed": seed}) for seed in (1, 2, 1)]
    assert configs[0].unit != configs[1].unit and configs[0].unit == configs[2].unit
    jacks = [np.concatenate([ActuatorStream(c).next_block(2000).jack_m]) for c in configs]
    assert np.abs(jacks[0] - jacks[1]).max() > 2e-6
    np.testing.assert_array_equal(jacks[0], jacks[2])


def test_an_explicit_change_set_live_applies_on_top_of_the_unit():
    stream = ActuatorStream(SimulatorConfig.from_values({"unit_seed": 5}))
    drawn = stream.config.unit["friction_factor"]
    stream.configure(stream.config.updated({"friction_factor": 3.0}))
    assert stream.actuator.params.static_friction_n == pytest.approx(EhaParameters().static_friction_n * drawn * 3.0)
    stream.configure(stream.config.updated({"friction_factor": 1.0}))
    assert stream.actuator.params == changed_parameters(EhaParameters(), **ToleranceTable.load().draw(5))


def test_a_tolerance_file_of_one_s_own_draws_from_that_file(tmp_path):
    path = tmp_path / "tolerances.yaml"
    path.write_text("tolerances:\n  flow_gain_factor: {distribution: lognormal, sigma: 0.2}\n")
    config = SimulatorConfig.from_values({"unit_seed": 3, "tolerance_file": str(path)})
    assert dict(config.unit) == ToleranceTable.load(path).draw(3) and set(config.unit) == {"flow_gain_factor"}
    assert config.unit["flow_gain_factor"] != 1.0


@pytest.mark.parametrize("content,words", [
    (None, "No such file"),
    ("tolerances: [a\n", "not YAML"),
    ("tolerances:\n  supply_pressure_mpa: {distribution: normal, sigma: 0.1}\n", "not a factor of the unit"),
    ("tolerances:\n  friction_factor: {distribution: normal, sigma: 3}\n", "sigma must be a number in"),
    ("something: else\n", "expected a mapping"),
])
@pytest.mark.parametrize("seed", [0, 4])
def test_a_bad_tolerance_file_is_refused_naming_it_even_for_the_nominal_unit(tmp_path, content, words, seed):
    path = tmp_path / "tolerances.yaml"
    if content is not None:
        path.write_text(content)
    with pytest.raises(ParameterError, match=f"^tolerance_file: (tolerance table )?{path}: .*{words}") as error:
        SimulatorConfig.from_values({"unit_seed": seed, "tolerance_file": str(path)})
    assert "\n" not in str(error.value)


def test_an_explicit_factor_that_takes_the_unit_out_of_range_is_refused(tmp_path):
    path = tmp_path / "tolerances.yaml"
    path.write_text("tolerances:\n  friction_factor: {distribution: normal, sigma: 0.3}\n")
    table = ToleranceTable.load(path)
    seed = next(s for s in range(1, 100) if table.draw(s)["friction_factor"] > 1.01)
    config = SimulatorConfig.from_values({"unit_seed": seed, "tolerance_file": str(path)})
    with pytest.raises(ParameterError, match="friction_factor 30 on this unit's .* outside"):
        config.updated({"friction_factor": 30.0})
    assert config.updated({"friction_factor": 20.0}).physical_changes["friction_factor"] > 20.0


@pytest.mark.parametrize("serial", [" x", "x\ty", "x y", "x" * 65])
def test_a_bad_unit_serial_is_refused_naming_it(serial):
    with pytest.raises(ParameterError, match="unit_serial"):
        SimulatorConfig().updated({"unit_serial": serial})


def test_the_status_names_the_unit_and_does_not_count_it_a_disturbance():
    config = SimulatorConfig.from_values({"unit_seed": 9, "unit_serial": "EHA-0009"})
    report = status(config=config)
    assert report.level == 0 and report.message == "running at 1.00x"
    assert report.values["unit_serial"] == "EHA-0009" and report.values["disturbances"] == "none"
    assert report.values["unit"].startswith("seed 9: flow_gain_factor=")
    assert status(unit_serial="left_aileron").values["unit_serial"] == "left_aileron"
    assert status().values["unit"] == "nominal" and status().values["unit_serial"] == "eha"
    assert SimulatorConfig().unit_serial("fleet/rudder") == "fleet/rudder" == config.updated(
        {"unit_serial": ""}).unit_serial("fleet/rudder")


# --- the monitor's jack channel apart from the loop's ---------------------------------------------

def run_blocks(n_blocks=40, **values):
    stream = ActuatorStream(SimulatorConfig.from_values({"seed": 5, **values}))
    blocks = [stream.next_block(100) for _ in range(n_blocks)]
    return {name: np.concatenate([getattr(b, name) for b in blocks])
            for name in ("jack_m", "jack_true_m", "spool_m", "spool_true_m")}


def test_a_separate_monitor_channel_has_its_own_noise_and_leaves_the_loop_as_it_was():
    """Loop noise 0, monitor noise 10 um: the published jack is the true one plus 10 um of white
    noise, and the actuator moves exactly as without the channel."""
    without = run_blocks()
    apart = run_blocks(monitor_jack_channel=True, noise_monitor_jack_sigma_m=10e-6)
    np.testing.assert_array_equal(without["jack_m"], without["jack_true_m"])
    np.testing.assert_array_equal(apart["jack_true_m"], without["jack_true_m"])
    np.testing.assert_array_equal(apart["spool_m"], without["spool_m"])
    deviation = apart["jack_m"] - apart["jack_true_m"]
    assert abs(np.std(deviation) - 10e-6) < 0.4e-6 and abs(np.mean(deviation)) < 0.5e-6
    assert abs(np.corrcoef(deviation[:-1], deviation[1:])[0, 1]) < 0.1         # white


def test_with_loop_noise_the_monitor_reads_noise_of_its_own_not_the_loop_s():
    loop = run_blocks(noise_jack_sigma_m=10e-6)
    apart = run_blocks(noise_jack_sigma_m=10e-6, monitor_jack_channel=True, noise_monitor_jack_sigma_m=10e-6)
    quiet = run_blocks(noise_jack_sigma_m=10e-6, monitor_jack_channel=True)
    np.testing.assert_array_equal(apart["jack_true_m"], loop["jack_true_m"])      # the loop closed as before
    np.testing.assert_array_equal(quiet["jack_m"], quiet["jack_true_m"])          # none of the loop's noise
    d_loop, d_apart = loop["jack_m"] - loop["jack_true_m"], apart["jack_m"] - apart["jack_true_m"]
    assert abs(np.std(d_loop) - 10e-6) < 0.4e-6 and abs(np.std(d_apart) - 10e-6) < 0.4e-6
    assert abs(np.corrcoef(d_loop, d_apart)[0, 1]) < 0.1


def test_the_stream_s_monitor_channel_is_simulate_step_tests_separate_channel():
    """The same semantics as the batch: the loop's reading for the motion, a channel of its own
    on the transducer (its own stream of noise, [seed, 1]) for the record."""
    ours = run_blocks(31, noise_jack_sigma_m=10e-6, monitor_jack_channel=True, noise_monitor_jack_sigma_m=4e-6)
    batch = simulate_step_tests(0.0, 0.0, noise_jack_m=10e-6, seed=5, rest_s=0.1, separate_jack_channel=True,
                                noise_monitor_jack_m=4e-6)
    np.testing.assert_array_equal(ours["jack_true_m"][:3001], batch.jack_true_m[0])
    np.testing.assert_allclose(ours["jack_m"][:3001], batch.jack_m[0], rtol=0, atol=1e-15)
    assert np.std(ours["jack_m"][:3001] - ours["jack_true_m"][:3001]) == pytest.approx(4e-6, rel=0.1)


def test_the_monitor_channel_has_its_own_converter_and_the_loop_keeps_its_own():
    step = 2 * EhaParameters().jack_max_m / 2 ** 12
    analog = run_blocks()
    apart = run_blocks(monitor_jack_channel=True, monitor_jack_adc_bits=12)
    np.testing.assert_array_equal(apart["jack_true_m"], analog["jack_true_m"])    # the loop is still analog
    codes = apart["jack_m"] / step
    np.testing.assert_allclose(codes, np.round(codes), atol=1e-9)
    assert np.abs(apart["jack_m"] - apart["jack_true_m"]).max() <= step / 2 + 1e-12
    digital = run_blocks(jack_adc_bits=10)
    loop_only = run_blocks(jack_adc_bits=10, monitor_jack_channel=True)
    np.testing.assert_array_equal(loop_only["jack_true_m"], digital["jack_true_m"])   # the loop's converter
    np.testing.assert_array_equal(loop_only["jack_m"], loop_only["jack_true_m"])      # not the monitor's
    assert not np.array_equal(digital["jack_m"], digital["jack_true_m"])


def test_the_monitor_channel_switched_live_changes_the_record_not_the_motion():
    stream = ActuatorStream(SimulatorConfig.from_values({"seed": 2, "noise_jack_sigma_m": 5e-6}))
    twin = ActuatorStream(SimulatorConfig.from_values({"seed": 2, "noise_jack_sigma_m": 5e-6}))
    for _ in range(5):
        stream.next_block(100), twin.next_block(100)
    stream.configure(stream.config.updated({"monitor_jack_channel": True, "noise_monitor_jack_sigma_m": 20e-6}))
    ours, theirs = stream.next_block(2000), twin.next_block(2000)
    np.testing.assert_array_equal(ours.jack_true_m, theirs.jack_true_m)
    assert abs(np.std(ours.jack_m - ours.jack_true_m) - 20e-6) < 1.5e-6
    stream.configure(stream.config.updated({"monitor_jack_channel": False}))
    ours, theirs = stream.next_block(500), twin.next_block(500)
    np.testing.assert_array_equal(ours.jack_m, theirs.jack_m)                   # the loop's own reading again


@pytest.mark.parametrize("sensor", ["jack", "spool"])
def test_a_transducer_bandwidth_set_live_lags_its_reading_from_the_next_block(sensor):
    """No noise: the reading is the true position until the bandwidth is set, then lags it in
    the next step's motion (a 200 Hz second-order low-pass: about a millisecond)."""
    stream = ActuatorStream(SimulatorConfig())
    before = [stream.next_block(100) for _ in range(30)]               # the step at 0.1 s
    for block in before:
        np.testing.assert_array_equal(getattr(block, f"{sensor}_m"), getattr(block, f"{sensor}_true_m"))
    stream.configure(stream.config.updated({f"{sensor}_sensor_bandwidth_hz": 200.0}))
    assert getattr(stream.actuator.params, f"{sensor}_sensor_bandwidth_hz") == 200.0
    after = [stream.next_block(100) for _ in range(40)]                # the step at 0.6 s
    lag = np.concatenate([getattr(b, f"{sensor}_m") - getattr(b, f"{sensor}_true_m") for b in after])
    scale = {"jack": 1e-4, "spool": 1e-5}[sensor]
    assert np.abs(lag).max() > scale
    stream.configure(stream.config.updated({f"{sensor}_sensor_bandwidth_hz": 0.0}))
    stream.next_block(100)
    block = stream.next_block(100)
    np.testing.assert_array_equal(getattr(block, f"{sensor}_m"), getattr(block, f"{sensor}_true_m"))


def test_a_gamma_profile_grows_at_random_about_its_mean_rate_and_repeats_from_its_seed():
    settings = {"clogging_rate_pct_per_h": 3600.0, "degradation_profile": "gamma",
                "degradation_shape_per_h": 3600.0 * 5, "step_test_period_s": 0.0, "seed": 4}
    paths = []
    for seed in (4, 4, 5):
        stream = ActuatorStream(SimulatorConfig.from_values({**settings, "seed": seed}))
        path = []
        for _ in range(100):
            stream.next_block(100)                               # 1 s in all: a mean of 1 %
            path.append(stream.damage_pct()["clogging"])
        paths.append(np.array(path))
    assert paths[0].tolist() == paths[1].tolist() and paths[0].tolist() != paths[2].tolist()
    assert np.all(np.diff(paths[0]) >= 0)                        # a gamma process never falls
    # shape 5 per second: after 1 s the damage is Gamma(5, 0.2): mean 1 %, sigma 0.45 %
    assert 0.1 < paths[0][-1] < 3.0 and paths[0][-1] != pytest.approx(1.0, abs=1e-3)
    assert stream.actuator.faults.clogging == pytest.approx(paths[2][-2] / 100)   # applied at the block


def test_stochastic_increments_have_the_gamma_mean_and_variance():
    from ehafdi_sim.core.degradation import increments
    rng = np.random.default_rng(0)
    for profile in ("gamma", "wiener"):
        steps = increments(rng, 0.05, 2.0, np.full(200_000, 0.5), profile)
        assert steps.mean() == pytest.approx(0.05 * 0.5, rel=0.01)
        assert steps.var() == pytest.approx(0.05 ** 2 / 2.0 * 0.5, rel=0.02)   # rate^2 / shape per hour
    assert np.all(increments(rng, 0.05, 0.5, np.full(1000, 0.1), "gamma") >= 0)


def test_the_plant_options_are_settings_of_their_own_types_and_the_stream_runs_them():
    """valve_law by name, stribeck a switch, bulk_modulus_mpa a number (an integer will do); the
    stream is then the batch step test of that plant (docs/model.md §11)."""
    options = {"valve_law": "orifice", "bulk_modulus_mpa": 1200, "stribeck": True}
    assert (SETTINGS["valve_law"].default, SETTINGS["stribeck"].default) == ("linear", False)
    config = SimulatorConfig.from_values({"clogging_pct": 12.0, "gain_loss_pct": 7.0, **options})
    assert (config["valve_law"], config["stribeck"], config["bulk_modulus_mpa"]) == ("orifice", True, 1200.0)
    stream = ActuatorStream(config)
    p = stream.actuator.params
    assert (p.valve_law, p.bulk_modulus_pa, p.stribeck) == ("orifice", 1.2e9, True)
    blocks = [stream.next_block(100) for _ in range(32)]
    command = np.concatenate([b.command_m for b in blocks])
    jack = np.concatenate([b.jack_m for b in blocks])
    step = int(np.argmax(command > 0))
    batch = simulate_step_tests(0.12, 0.07, changes=options)
    np.testing.assert_array_equal(jack[step:step + 2001], batch.jack_m[0])
    assert not np.array_equal(batch.jack_m, simulate_step_tests(0.12, 0.07).jack_m)
    for bad in ({"valve_law": "turbulent"}, {"stribeck": 2}, {"bulk_modulus_mpa": -1.0}):
        with pytest.raises(ParameterError, match=next(iter(bad))):
            config.updated(bad)


def test_a_command_profile_is_flown_about_the_trim_besides_the_step_tests():
    """The stream's command is the step schedule plus the profile, about a held cmd_position; a
    profile set live starts where the run is, and steps alone are as before."""
    from ehafdi_sim.core.command_profiles import CommandProfile

    values = {"command_profile": "random", "command_band_hz": [0.2, 10], "seed": 5}
    stream = ActuatorStream(SimulatorConfig.from_values(values))
    assert stream.config["command_band_hz"] == [0.2, 10.0]        # integers taken as frequencies
    first = [stream.next_block(100) for _ in range(20)]
    assert stream.hold(0.004)
    later = [stream.next_block(100) for _ in range(20)]
    command = np.concatenate([b.command_m for b in first + later])
    reference = CommandProfile("random", (0.2, 10.0), 2e-3, 10_000.0, seed=5)
    profile = reference.commands(0, 4000)
    k = np.arange(4000)
    steps = np.where((k >= 1000) & (k < 2000), 0.01, 0.0) + np.where(k >= 2000, 0.004, 0.0)   # held: steps restart there
    np.testing.assert_allclose(command, steps + profile, rtol=0, atol=1e-15)
    # the profile switched off live: the steps alone from the next block
    stream.configure(stream.config.updated({"command_profile": "steps"}))
    assert np.all(stream.next_block(100).command_m == 0.004)
    stream.configure(stream.config.updated({"command_profile": "sweep"}))
    swept = stream.next_block(100).command_m - 0.004
    np.testing.assert_allclose(swept, CommandProfile("sweep", (0.2, 10.0), 2e-3, 10_000.0, 5).commands(4100, 100),
                               rtol=0, atol=1e-15)
    with pytest.raises(ParameterError, match="command_band_hz"):
        stream.config.updated({"command_band_hz": [0.2, 6000.0]})
