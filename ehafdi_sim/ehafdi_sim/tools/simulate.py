"""ehafdi-simulate: one 0.01 m step test of a (possibly faulty, changed, badly sensed) actuator, or a
run-to-failure trajectory of step tests, written to CSV.

  ehafdi-simulate --clogging-pct 7 --gain-loss-pct 14 [changes] [disturbances] --out RUN.csv
      RUN: t_s,command_m,jack_m,spool_m at 10 kHz from the step instant to 0.2 s after it, as the
      monitor would receive them (NaN where a sample is lost).
  ehafdi-simulate --trajectory OUT.csv [--profile linear|exponential|gamma|wiener] [--clogging-rate-pct-per-h R]
                  [--gain-loss-rate-pct-per-h R] [--maintenance-at-h T] ...
      OUT: t_h,clogging_pct,gain_loss_pct,noise_jack_um,noise_spool_um,seed, one row per step test
      (the input of ehafdi-eval --trajectory). Without rates, a random trajectory from --seed.
  ehafdi-simulate --record REC.csv [--tests N] [--set NAME=VALUE ...] [any option above]
      REC: a recording of the simulator node's run of N step tests (its schedule: a step every
      --step-test-period-s, alternating up and down, the first at 0.1 s), every sample at the sensor
      rate: t_s,command_m,jack_m,spool_m,supply_pressure_pa (an empty field where a sample is lost;
      a pressure reading every supply_pressure_period_s). The input of ehafdi-eval --recording.
      --set takes any of the simulator node's parameters (docs/parameters.md), e.g. unit_seed=7.
      With --step-test-period-s 0 --seconds S --set command_profile=random, a record of ordinary
      operation: S seconds of the command profile alone (--set command_band_hz=0.2,10).

Every physical change, disturbance and growth law is described in docs/disturbances.md.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from ehafdi_common.cli import ArgumentParser, in_range, positive_float, whole_number
from ehafdi_physics.parameters import PHYSICAL_CHANGES, EhaParameters, ParameterError, check_change
from ehafdi_physics.step_test import PLANT_TIME_STEP_S, SENSOR_RATE_HZ, STEP_M, WINDOW_S, with_time_step
from ehafdi_sim.core.acquisition import SAMPLE_CLOCK_ERROR, SENSOR_SETTINGS, SENSORS, SensorSettings, check_setting
from ehafdi_sim.core.degradation import (
    DEFAULT_SHAPE_PER_H,
    FAULTS,
    PROFILE_ALIASES,
    PROFILES,
    Maintenance,
    random_trajectories,
    trajectory,
)
from ehafdi_sim.core.published import simulate_published_step_tests
from ehafdi_sim.core.schedule import StepTestSchedule
from ehafdi_sim.core.simulator import MIN_STEP_TEST_PERIOD_S, SETTINGS, ActuatorStream, SimulatorConfig

UM = 1e-6
RECORD_COLUMNS = ("t_s", "command_m", "jack_m", "spool_m", "supply_pressure_pa")
RECORD_BLOCK_S = 0.1          # the stream is simulated and written this much at a time


def _cli_name(setting: str) -> tuple[str, float]:
    """The option name of a sensor setting and its scale to SI: lengths in micrometres."""
    if setting.endswith("_m_per_s"):
        return setting[:-len("_m_per_s")] + "_um_per_s", UM
    if setting.endswith("_m"):
        return setting[:-2] + "_um", UM
    return setting, 1.0


def _switch(text: str) -> bool:
    """on/off (or true/false) as a bool."""
    value = text.strip().lower()
    if value not in ("on", "off", "true", "false"):
        raise argparse.ArgumentTypeError(f"on or off expected, got {text!r}")
    return value in ("on", "true")


def _escape(text: str) -> str:
    return text.replace("%", "%%")


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="ehafdi-simulate", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--out", help="one step test: CSV t_s,command_m,jack_m,spool_m")
    what.add_argument("--trajectory", metavar="OUT", help="a run-to-failure trajectory: CSV of its step tests")
    what.add_argument("--record", metavar="REC", help="a recording of a run of step tests as the simulator node runs "
                      "them: CSV t_s,command_m,jack_m,spool_m,supply_pressure_pa at the sensor rate")
    damage = in_range(0.0, 100.0, high_open=True, unit="%")
    parser.add_argument("--clogging-pct", type=damage, default=0.0,
                        help="first-stage filter clogging [%%] (the start of a trajectory)")
    parser.add_argument("--gain-loss-pct", type=damage, default=0.0, help="torque-motor gain loss [%%]")
    noise = in_range(0.0, 1000.0, unit="um")
    parser.add_argument("--noise-jack-um", type=noise, default=None,
                        help="jack sensor white noise sigma [um] (default 0; 10 for a trajectory)")
    parser.add_argument("--noise-spool-um", type=noise, default=None,
                        help="spool sensor white noise sigma [um] (default 0; 1 for a trajectory)")
    parser.add_argument("--seed", type=whole_number(0, 2 ** 63 - 1), default=0, help="random seed")

    physical = parser.add_argument_group("the world beyond the two faults (factors on the nominal values)")
    for name, spec in PHYSICAL_CHANGES.items():
        if spec.choices:        # a plant option by name (docs/model.md §11)
            physical.add_argument("--" + name.replace("_", "-"), choices=spec.choices, default=None,
                                  help=_escape(f"{spec.description}, default {spec.choices[0]}"))
            continue
        if spec.switch:         # a plant option on or off: a bool, as its simulator setting is
            physical.add_argument("--" + name.replace("_", "-"), type=_switch, metavar="{on,off}", default=None,
                                  help=_escape(f"{spec.description}, default off"))
            continue
        physical.add_argument("--" + name.replace("_", "-"), type=in_range(spec.low, spec.high, unit=spec.unit),
                              default=None, help=_escape(f"{spec.description} [{spec.unit}], default {spec.nominal:g}"))

    acquisition = parser.add_argument_group("sensor and acquisition disturbances (what the monitor sees)")
    acquisition.add_argument("--adc-bits", type=whole_number(0, 24), default=None,
                             help="ADC bits of both sensors over their strokes, 0 = ideal")
    acquisition.add_argument("--dropout-pct", type=in_range(0.0, 50.0, unit="%"), default=None,
                             help="lost samples of both sensors [%%], published as NaN")
    acquisition.add_argument("--sample-clock-error", type=in_range(SAMPLE_CLOCK_ERROR.low, SAMPLE_CLOCK_ERROR.high),
                             default=0.0, help=SAMPLE_CLOCK_ERROR.description + " (a fraction)")
    for sensor in SENSORS:
        for name, spec in SENSOR_SETTINGS.items():
            option, scale = _cli_name(name)
            flag = f"--{sensor}-{option}".replace("_", "-")
            dest = f"{sensor}__{name}"
            if isinstance(spec.default, bool):
                acquisition.add_argument(flag, dest=dest, action="store_true", help=_escape(f"{sensor}: {spec.description}"))
            elif isinstance(spec.default, int):
                acquisition.add_argument(flag, dest=dest, type=whole_number(int(spec.low), int(spec.high)),
                                         default=None, metavar="BITS", help=_escape(f"{sensor}: {spec.description}"))
            else:
                unit = "um" if scale == UM else spec.unit
                acquisition.add_argument(flag, dest=dest, type=in_range(spec.low / scale, spec.high / scale, unit=unit),
                                         default=None, metavar={"%": "PCT", "1/s": "PER_S", "um": "UM"}.get(unit, unit.upper()), help=_escape(f"{sensor}: {spec.description} [{unit}]"))

    record = parser.add_argument_group("recording (with --record)")
    record.add_argument("--tests", type=whole_number(1, 1_000_000), default=20, help="step tests recorded")
    record.add_argument("--step-test-period-s", type=in_range(0.0, 3600.0, unit="s"), default=0.5,
                        help=f"time between step commands; 0: none (then give --seconds), else at least "
                             f"{MIN_STEP_TEST_PERIOD_S:g}")
    record.add_argument("--seconds", type=positive_float, default=None,
                        help="length of the recording (default: its step tests', the first at 0.1 s); with "
                             "--set command_profile=random (or doublets, sweep) a record of ordinary operation")
    record.add_argument("--time-step-us", type=in_range(0.1, 10.0, unit="us"), default=PLANT_TIME_STEP_S * 1e6,
                        help="largest integration step of the plant (default: that of ehafdi-eval --cases, four "
                             "times finer than the monitor's model; the simulator node runs at 10)")
    record.add_argument("--set", dest="settings", metavar="NAME=VALUE", action="append", default=[],
                        help="any parameter of the simulator node (docs/parameters.md), e.g. unit_seed=7 or "
                             "monitor_jack_channel=true; repeatable; applied after the options above")

    growth = parser.add_argument_group("trajectory (with --trajectory; the rates and profile also with --record)")
    growth.add_argument("--profile", choices=PROFILES + tuple(PROFILE_ALIASES), default="linear",
                        help="damage growth: linear, exponential (accelerating) with --time-constant-h, or gamma or "
                             "wiener (random, of that mean rate) with --shape-per-h")
    rate = in_range(0.0, 100.0, unit="%/h")
    growth.add_argument("--clogging-rate-pct-per-h", type=rate, default=None, help="clogging growth [%%/h]")
    growth.add_argument("--gain-loss-rate-pct-per-h", type=rate, default=None, help="gain-loss growth [%%/h]")
    growth.add_argument("--time-constant-h", type=in_range(1e-3, 1e5, unit="h"), default=50.0,
                        help="the exponential profile's rate grows e-fold every this many hours")
    growth.add_argument("--shape-per-h", type=in_range(1e-3, 1e4, unit="1/h"), default=DEFAULT_SHAPE_PER_H,
                        help="gamma shape per hour of the gamma and wiener profiles: the damage's variance grows "
                             "by rate^2 / shape per hour (small: rough)")
    growth.add_argument("--interval-h", type=in_range(1e-3, 1e4, unit="h"), default=1.0,
                        help="mean time between step tests [h] (jittered by 30 %%, with occasional gaps)")
    growth.add_argument("--gap-probability", type=in_range(0.0, 1.0), default=0.05,
                        help="chance that an interval is a gap of 3-12 intervals")
    growth.add_argument("--horizon-h", type=in_range(0.0, 1e6, unit="h"), default=None,
                        help="length of the trajectory (default: until the first fault passes --eol-pct)")
    growth.add_argument("--eol-pct", type=in_range(0.1, 50.0, unit="%"), default=15.0, help="end-of-life damage [%%]")
    growth.add_argument("--maintenance-at-h", type=in_range(0.0, 1e6, unit="h"), action="append", default=[],
                        help="a maintenance at this time drops --maintenance-fault to --maintenance-to-pct (repeatable)")
    growth.add_argument("--maintenance-fault", choices=FAULTS, default="clogging")
    growth.add_argument("--maintenance-to-pct", type=damage, default=0.0)
    return parser


def sensor_settings(args) -> dict:
    """{sensor: SensorSettings} from the options (micrometres to metres)."""
    out = {}
    for sensor in SENSORS:
        values = {}
        for name, spec in SENSOR_SETTINGS.items():
            value = getattr(args, f"{sensor}__{name}")
            if value is None or value is False:
                continue
            scale = _cli_name(name)[1]
            values[name] = check_setting(name, value * scale if scale != 1.0 else value, spec)
        if args.adc_bits is not None and "adc_bits" not in values:
            values["adc_bits"] = args.adc_bits
        if args.dropout_pct is not None and "dropout_pct" not in values:
            values["dropout_pct"] = args.dropout_pct
        out[sensor] = SensorSettings(**values)
    return out


def write_step_test(args) -> str:
    changes = {name: check_change(name, getattr(args, name)) for name in PHYSICAL_CHANGES
               if getattr(args, name) is not None}
    settings = sensor_settings(args)
    r = simulate_published_step_tests(args.clogging_pct / 100.0, args.gain_loss_pct / 100.0, step_m=STEP_M,
                                      duration_s=WINDOW_S, sensor_rate_hz=SENSOR_RATE_HZ,
                                      noise_jack_m=(args.noise_jack_um or 0.0) * UM,
                                      noise_spool_m=(args.noise_spool_um or 0.0) * UM, seed=args.seed,
                                      changes=changes or None, jack=settings["jack"], spool=settings["spool"],
                                      sample_clock_error=args.sample_clock_error)
    table = np.column_stack([r.t_s, r.command_m[0], r.jack_m[0], r.spool_m[0]])
    with open(args.out, "w") as f:
        np.savetxt(f, table, delimiter=",", header="t_s,command_m,jack_m,spool_m", comments="",
                   fmt=("%.4f", "%.6g", "%.9e", "%.9e"))
    return f"wrote one step test ({len(table)} samples) to {args.out}"


def write_trajectory(args) -> str:
    rates = {fault: getattr(args, f"{fault}_rate_pct_per_h") for fault in FAULTS}
    noise = (10.0 if args.noise_jack_um is None else args.noise_jack_um,
             1.0 if args.noise_spool_um is None else args.noise_spool_um)
    if all(r is None for r in rates.values()):
        if args.maintenance_at_h or args.horizon_h is not None:
            raise ParameterError("a random trajectory takes no --maintenance-at-h or --horizon-h; give a rate")
        traj = random_trajectories(1, args.seed, eol_pct=args.eol_pct, interval_h=args.interval_h, noise_um=noise)[0]
    else:
        traj = trajectory(profile=args.profile, rates_pct_per_h={f: r or 0.0 for f, r in rates.items()},
                          starts_pct={"clogging": args.clogging_pct, "gain_loss": args.gain_loss_pct},
                          time_constant_h=args.time_constant_h, shape_per_h=args.shape_per_h,
                          interval_h=args.interval_h, horizon_h=args.horizon_h,
                          eol_pct=args.eol_pct, gap_probability=args.gap_probability, noise_um=noise, seed=args.seed,
                          maintenance=[Maintenance(t, args.maintenance_fault, args.maintenance_to_pct)
                                       for t in args.maintenance_at_h])
    traj.write_csv(args.trajectory)
    eol = min(traj.eol_h(f) for f in FAULTS)
    return (f"wrote a trajectory ({traj.profile}) of {len(traj)} step tests over {traj.t_h[-1]:.1f} h (end of life "
            f"{eol:.1f} h at {traj.eol_pct:g} %) to {args.trajectory}")


def _setting(text: str) -> tuple[str, object]:
    """NAME=VALUE of --set, VALUE as the setting's type (checked by SimulatorConfig)."""
    name, sep, value = text.partition("=")
    name = name.strip()
    if not sep or name not in SETTINGS:
        raise ParameterError(f"--set {text!r}: give NAME=VALUE with NAME a simulator parameter "
                             f"({', '.join(sorted(SETTINGS)[:6])}, ...: docs/parameters.md)")
    kind = type(SETTINGS[name].default)
    value = value.strip()
    try:
        if kind is bool:
            if value.lower() not in ("true", "false", "1", "0"):
                raise ValueError(value)
            return name, value.lower() in ("true", "1")
        if kind is int:
            return name, int(value)
        if kind is float:
            return name, float(value)
        if kind is list:        # numbers, comma-separated: command_band_hz=0.2,10
            return name, [float(v) for v in value.strip("[]").split(",")]
    except ValueError:
        raise ParameterError(f"--set {name}: {value!r} is not a {kind.__name__}") from None
    return name, value


def record_config(args) -> SimulatorConfig:
    """The simulator node's configuration of the options: the same settings, checked as the node checks them."""
    values = {"clogging_pct": args.clogging_pct, "gain_loss_pct": args.gain_loss_pct,
              "noise_jack_sigma_m": (args.noise_jack_um or 0.0) * UM,
              "noise_spool_sigma_m": (args.noise_spool_um or 0.0) * UM, "seed": args.seed,
              "sample_clock_error": args.sample_clock_error, "step_test_period_s": args.step_test_period_s,
              "degradation_profile": args.profile, "degradation_time_constant_h": args.time_constant_h}
    for fault in FAULTS:
        rate = getattr(args, f"{fault}_rate_pct_per_h")
        if rate is not None:
            values[f"{fault}_rate_pct_per_h"] = rate
    values.update({name: getattr(args, name) for name in PHYSICAL_CHANGES if getattr(args, name) is not None})
    for sensor, settings in sensor_settings(args).items():
        values.update({f"{sensor}_{name}": getattr(settings, name) for name in SENSOR_SETTINGS})
    values.update(_setting(text) for text in args.settings)
    config = SimulatorConfig.from_values(values)
    if config["step_test_period_s"] <= 0 and args.seconds is None:
        raise ParameterError("--record without step tests (step_test_period_s 0) needs --seconds")
    return config


def _column(values: np.ndarray, fmt: str) -> list[str]:
    """A column's fields: empty where a sample is lost (NaN)."""
    return ["" if v != v else fmt % v for v in values.tolist()]


def write_recording(args, progress: bool = True) -> str:
    """--record: the simulator node's stream (ActuatorStream), block by block, to CSV."""
    from tqdm import tqdm

    config = record_config(args)
    stream = ActuatorStream(config, nominal=with_time_step(EhaParameters(), args.time_step_us * 1e-6))
    rate = float(config["sensor_rate_hz"])
    first_step_s = stream.schedule.first_step_s
    seconds = args.seconds if args.seconds is not None else first_step_s + args.tests * config["step_test_period_s"]
    total = int(round(seconds * rate))
    block = max(1, int(round(RECORD_BLOCK_S * rate)))
    decimals = max(4, math.ceil(math.log10(rate)) + 1)
    reading_every = int(round(config["supply_pressure_period_s"] * rate))
    pressure_pa = config["supply_pressure_mpa"] * 1e6          # as the node publishes it on supply_pressure
    # the bar counts recorded seconds (a sample count scaled by 1/rate shows float noise in its total)
    with open(args.record, "w") as f, tqdm(total=round(total / rate, 6), desc="recording", unit="s",
                                          bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s [{elapsed}<{remaining}]",
                                          file=sys.stderr, disable=not progress) as bar:
        f.write(",".join(RECORD_COLUMNS) + "\n")
        done = 0
        while done < total:
            n = min(block, total - done)
            b = stream.next_block(n)
            index = np.arange(b.first_index, b.first_index + n)
            pressure = np.full(n, np.nan)
            if reading_every > 0:
                pressure[index % reading_every == 0] = pressure_pa
            columns = (_column(index / rate, f"%.{decimals}f"), _column(b.command_m, "%.9g"),
                       _column(b.jack_m, "%.9e"), _column(b.spool_m, "%.9e"), _column(pressure, "%.9g"))
            f.write("".join(",".join(fields) + "\n" for fields in zip(*columns)))
            done += n
            bar.update(min(n / rate, bar.total - bar.n))
    period = config["step_test_period_s"]
    tests = StepTestSchedule(period_s=period, first_step_s=first_step_s).step_indices(0, total, rate).size
    flown = "" if config["command_profile"] == "steps" else (
        f", command {config['command_profile']} {config['command_band_hz'][0]:g}-{config['command_band_hz'][1]:g} Hz "
        f"at {config['command_rms_mm']:g} mm")
    return (f"wrote a recording of {tests} step tests{flown} ({total} samples at {rate:g} Hz, {total / rate:.1f} s; "
            f"unit {config.unit_text()}) to {args.record}")


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)        # a bad argument: one line naming it, exit 2
    except SystemExit as stop:
        return int(stop.code or 0)
    out = args.out or args.trajectory or args.record
    option = "--out" if args.out else "--trajectory" if args.trajectory else "--record"
    try:
        with open(out, "a"):
            pass
    except OSError as error:
        return _fail(parser, f"argument {option}: cannot write {out}: {error.strerror}")
    try:
        done = (write_trajectory(args) if args.trajectory else write_recording(args) if args.record
                else write_step_test(args))
    except ParameterError as error:
        return _fail(parser, str(error))
    print(f"{parser.prog}: {done}", file=sys.stderr)
    return 0


def _fail(parser, message: str) -> int:
    print(f"{parser.prog}: error: {message}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
