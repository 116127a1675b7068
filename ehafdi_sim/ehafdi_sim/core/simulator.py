"""One simulated actuator as a stream of sample blocks, and its settings: the simulator node's core.

Pure (no rclpy): the node declares SETTINGS as its parameters, builds a SimulatorConfig from them,
hands accepted changes to ActuatorStream.configure and publishes what next_block returns. The
stream joins the physics (Actuator), the step tests (StepTestSchedule), fault growth
(GrowingFault) and the acquisition chain (Acquisition), each a core of its own.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping, NamedTuple

import numpy as np

from ehafdi_common.parameter_table import ParameterSpec
from ehafdi_physics.faults import FaultState
from ehafdi_physics.parameters import ABSOLUTE_CHANGES, PHYSICAL_CHANGES, EhaParameters, ParameterError, check_change
from ehafdi_physics.step_test import SENSOR_RATE_HZ, STEP_M, WINDOW_S
from ehafdi_physics.tolerances import compose_changes
from ehafdi_sim.core.acquisition import (
    SAMPLE_CLOCK_ERROR,
    SENSOR_SETTINGS,
    SENSORS,
    Acquisition,
    PhysicsSamples,
    SensorSettings,
    check_setting,
)
from ehafdi_sim.core.actuator import Actuator
from ehafdi_sim.core.command_profiles import COMMAND_PRESETS, COMMAND_PROFILES, CommandProfile, check_band
from ehafdi_sim.core.degradation import (
    DEFAULT_SHAPE_PER_H,
    FAULTS,
    MAX_DAMAGE_PCT,
    PROFILE_ALIASES,
    PROFILES,
    STOCHASTIC_PROFILES,
    GrowingFault,
    StochasticGrowth,
    profile_name,
)
from ehafdi_sim.core.pacing import effective_block_s
from ehafdi_sim.core.schedule import StepTestSchedule
from ehafdi_sim.core.unit import ROOT_SERIAL, check_serial, unit_factors

REST_S = 0.05                               # quiet time after a window before the next step
MIN_STEP_TEST_PERIOD_S = WINDOW_S + REST_S  # shorter periods would cut every response window
MAX_BLOCK_SAMPLES = 2 ** 16    # the bound of SampleBlock.values_m (ehafdi_msgs)
MAX_REAL_TIME_FACTOR = 10.0   # measured: the one-process stack takes 10x, not 20x (docs/disturbances.md §5)
UNIT_SETTINGS = {"unit_seed", "tolerance_file"}     # what the unit's drawn factors depend on


def _change_description(name: str, description: str) -> str:
    """A physical change's meaning, and how it joins the unit's own factors (compose_changes)."""
    if name in ABSOLUTE_CHANGES:
        return f"{description}; the unit's tolerances leave it as set"
    return f"{description}; on top of the unit (unit_seed): the factor applied is the unit's drawn one times this"


def _settings() -> dict:
    table = {
        "clogging_pct": ParameterSpec(0.0, 0.0, MAX_DAMAGE_PCT, "%", "first-stage filter clogging K_clog, damage in "
                                "percent now; grows from here at clogging_rate_pct_per_h"),
        "gain_loss_pct": ParameterSpec(0.0, 0.0, MAX_DAMAGE_PCT, "%", "torque-motor gain loss K_GM, damage in percent "
                                 "now; grows from here at gain_loss_rate_pct_per_h"),
        "clogging_rate_pct_per_h": ParameterSpec(0.0, 0.0, 3600.0, "%/h", "growth of clogging per simulated hour (the "
                                           "initial rate under the exponential profile)"),
        "gain_loss_rate_pct_per_h": ParameterSpec(0.0, 0.0, 3600.0, "%/h", "growth of gain loss per simulated hour"),
        "degradation_profile": ParameterSpec("linear", description="fault growth: linear, exponential (accelerating: "
                                       "the rate grows e-fold every degradation_time_constant_h), gamma (a gamma "
                                       "process of that mean rate: wear as many small random events, never "
                                       "negative) or wiener (the same mean and variance, Gaussian steps)",
                                       choices=PROFILES + tuple(PROFILE_ALIASES)),
        "degradation_time_constant_h": ParameterSpec(1.0, 1e-3, 1e4, "h", "time constant of the exponential profile"),
        "degradation_shape_per_h": ParameterSpec(DEFAULT_SHAPE_PER_H, 1e-3, 1e7, "1/h", "gamma shape per simulated "
                                                 "hour of the gamma and wiener profiles: the variance of the damage "
                                                 "grows by rate^2 / shape per hour (small: rough growth, large: "
                                                 "nearly linear); the path is drawn from seed"),
    }
    for name, spec in PHYSICAL_CHANGES.items():
        if spec.choices:        # a plant option by name (docs/model.md §11)
            table[name] = ParameterSpec(spec.choices[0], description=_change_description(name, spec.description),
                                        choices=spec.choices)
        elif spec.switch:
            table[name] = ParameterSpec(False, description=_change_description(name, spec.description))
        else:
            table[name] = ParameterSpec(spec.nominal, spec.low, spec.high, spec.unit,
                                        _change_description(name, spec.description))
    table.update({
        "unit_serial": ParameterSpec("", description=f"the unit's serial (up to 64 letters, digits and _.:/-, a letter "
                                     f"or digit first), on /diagnostics and in the log; \"\" is the node's "
                                     f"namespace without its slash (\"{ROOT_SERIAL}\" at the root)", read_only=True),
        "unit_seed": ParameterSpec(0, 0, 2 ** 63 - 1, "", "the unit as built: 0 the nominal actuator, any other value "
                                   "draws its factors from tolerance_file with this seed (the same unit each time)",
                                   read_only=True),
        "tolerance_file": ParameterSpec("", description="the manufacturing tolerances units are drawn from (YAML); "
                                        "\"\" is ehafdi_physics' config/unit_tolerances.yaml", read_only=True),
    })
    table["noise_jack_sigma_m"] = ParameterSpec(0.0, 0.0, 1e-3, "m", "jack position transducer white noise sigma; it "
                                          "also enters the servo loop")
    table["noise_spool_sigma_m"] = ParameterSpec(0.0, 0.0, 1e-4, "m", "spool position transducer white noise sigma")
    table.update({
        "monitor_jack_channel": ParameterSpec(False, description="the monitor's jack reading is a channel of its own on "
                                              "the jack transducer (its own noise and converter), not the reading the "
                                              "loop closes on; jack_adc_bits is then the loop's converter only"),
        "noise_monitor_jack_sigma_m": ParameterSpec(0.0, 0.0, 1e-3, "m", "white noise sigma of the monitor's own jack "
                                                    "channel, independent of the loop's (with monitor_jack_channel)"),
        "monitor_jack_adc_bits": ParameterSpec(0, 0, 24, "bit", "ADC resolution of the monitor's own jack channel over "
                                               "the jack's full scale, 0 = ideal (with monitor_jack_channel)"),
    })
    for sensor in SENSORS:
        for name, spec in SENSOR_SETTINGS.items():
            table[f"{sensor}_{name}"] = ParameterSpec(spec.default, spec.low, spec.high, spec.unit,
                                                f"{sensor} acquisition: {spec.description}")
    table["sample_clock_error"] = ParameterSpec(SAMPLE_CLOCK_ERROR.default, SAMPLE_CLOCK_ERROR.low, SAMPLE_CLOCK_ERROR.high,
                                          "", "acquisition clock error e (fraction): " + SAMPLE_CLOCK_ERROR.description)
    table.update({
        "sensor_rate_hz": ParameterSpec(SENSOR_RATE_HZ, 1_000.0, 200_000.0, "Hz", "sensor sample rate; the physics "
                                  "splits each period into the fewest equal time steps of at most 10 us"),
        "block_period_s": ParameterSpec(0.01, 0.005, 0.5, "s", "samples per published block, in seconds; longer when "
                                  "the real-time factor would exceed 200 blocks per second"),
        "step_test_period_s": ParameterSpec(0.5, 0.0, 3600.0, "s", f"time between step commands, 0 disables; otherwise "
                                      f"at least {MIN_STEP_TEST_PERIOD_S:g} s (a response window plus rest)"),
        "step_amplitude_m": ParameterSpec(STEP_M, -0.05, 0.05, "m", f"step test amplitude, signed; the monitor's model "
                                    f"knows {STEP_M:g} m steps only and refuses others"),
        "command_profile": ParameterSpec("steps", description="the command flown besides the step tests, about the "
                                         "trim position: steps (none), random (band-limited, command_band_hz at "
                                         "command_rms_mm), doublets (+-command_rms_mm, each half 1/(2 f_high), one "
                                         "every 1/f_low) or sweep (logarithmic, f_low to f_high and back); seeded",
                                         choices=COMMAND_PROFILES),
        "command_band_hz": ParameterSpec([*COMMAND_PRESETS["gentle"][0]], 1e-3, 1e3, "Hz", "[f_low, f_high] of the command "
                                         "profile; the gentle preset is [0.2, 3.0] (a pilot's or autopilot's small "
                                         "corrections), the active one [0.2, 10.0] (gust-load and structural-mode "
                                         "control laws)"),
        "command_rms_mm": ParameterSpec(COMMAND_PRESETS["gentle"][1], 0.0, 20.0, "mm", "RMS of the random and sweep profiles, "
                                        "the doublets' amplitude; 2 mm in both presets"),
        "real_time_factor": ParameterSpec(1.0, 0.1, MAX_REAL_TIME_FACTOR, "", "simulated seconds per wall second; the "
                                    "achieved factor is on /diagnostics"),
        "publish_clock": ParameterSpec(False, description="publish the simulated time on /clock, for nodes running with "
                                 "use_sim_time"),
        "state_period_s": ParameterSpec(0.1, 0.0, 1.0, "s", "one actuator_state message per this much simulated time "
                                  "(0 = none); longer at high real-time factors"),
        "supply_pressure_period_s": ParameterSpec(0.25, 0.0, 10.0, "s", "one supply_pressure reading per this much "
                                            "wall time, and at once when the pressure changes (0 = none); the "
                                            "monitor takes a reading up to its supply_pressure_timeout_s old"),
        "seed": ParameterSpec(0, 0, 2 ** 63 - 1, "", "random seed of the sensor noise and disturbances, read at start-up",
                        read_only=True),
    })
    return table


SETTINGS = _settings()


def check_value(name: str, value):
    """The value of one setting, of its type and in its range, or a ParameterError naming it."""
    spec = SETTINGS.get(name)
    if spec is None:
        raise ParameterError(f"unknown simulator setting {name!r}")
    if spec.choices:
        if value not in spec.choices:
            raise ParameterError(f"{name} must be one of {', '.join(spec.choices)}, got {value!r}")
        return value
    if isinstance(spec.default, bool):
        return check_setting(name, value, spec)
    if isinstance(spec.default, str):
        if not isinstance(value, str):
            raise ParameterError(f"{name} must be a string, got {value!r}")
        return check_serial(value, name) if name == "unit_serial" and value else value
    if isinstance(spec.default, int) or name == "seed":
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            if not (isinstance(value, float) and math.isfinite(value) and value == int(value)):
                raise ParameterError(f"{name} must be a whole number, got {value!r}")
        value = int(value)
        if not spec.low <= value <= spec.high:
            raise ParameterError(f"{name} must be in [{spec.low}, {spec.high}], got {value!r}")
        return value
    if isinstance(spec.default, list):
        try:
            return spec.check(name, value)
        except ValueError as error:     # ParameterValueError: the simulator's own kind
            raise ParameterError(str(error)) from None
    if name in PHYSICAL_CHANGES:
        number = check_change(name, value)
        change = PHYSICAL_CHANGES[name]
        if change.choices:      # kept as the user writes it, the type its parameter declares
            return change.choices[int(number)]
        return bool(number) if change.switch else number
    return check_setting(name, value, spec)


@dataclass(frozen=True)
class SimulatorConfig:
    """Every simulator setting, validated as a whole (the rules that join several settings too),
    and the unit's factors drawn from its tolerance table (unit_seed, tolerance_file)."""

    values: Mapping = field(default_factory=lambda: MappingProxyType({n: s.default for n, s in SETTINGS.items()}))
    unit: Mapping = field(default_factory=lambda: MappingProxyType({}))

    @classmethod
    def from_values(cls, values: Mapping) -> "SimulatorConfig":
        return cls().updated(values)

    def updated(self, updates: Mapping) -> "SimulatorConfig":
        """This configuration with updates, or a ParameterError with the reason."""
        values = dict(self.values)
        for name, value in updates.items():
            values[name] = check_value(name, value)
        period = values["step_test_period_s"]
        if 0 < period < MIN_STEP_TEST_PERIOD_S - 1e-12:
            raise ParameterError(f"step_test_period_s must be 0 (no step tests) or at least "
                                 f"{MIN_STEP_TEST_PERIOD_S:g} s, a {WINDOW_S:g} s response window plus "
                                 f"{REST_S:g} s rest, got {period!r}")
        check_band(values["command_band_hz"], values["sensor_rate_hz"])
        block_s = effective_block_s(values["block_period_s"], values["real_time_factor"])
        if block_s * values["sensor_rate_hz"] > MAX_BLOCK_SAMPLES + 0.5:
            raise ParameterError(f"{block_s:g} s blocks at {values['sensor_rate_hz']:g} Hz hold "
                                 f"{block_s * values['sensor_rate_hz']:.0f} samples, more than the {MAX_BLOCK_SAMPLES} "
                                 f"a SampleBlock carries: shorten block_period_s or lower sensor_rate_hz")
        unit = self.unit
        if any(values[name] != self.values[name] for name in UNIT_SETTINGS):
            unit = MappingProxyType(unit_factors(values["unit_seed"], values["tolerance_file"]))
        compose_changes(unit, {name: values[name] for name in PHYSICAL_CHANGES})   # refuses a factor out of range
        return SimulatorConfig(MappingProxyType(values), unit)

    def __getitem__(self, name: str):
        return self.values[name]

    def changed(self, other: "SimulatorConfig") -> set:
        return {name for name in self.values if self.values[name] != other.values[name]}

    @property
    def physical_changes(self) -> dict:
        """The changes the actuator runs with: the explicit ones on top of the unit's factors."""
        return compose_changes(self.unit, {name: self.values[name] for name in PHYSICAL_CHANGES})

    def sensor(self, sensor: str) -> SensorSettings:
        """The sensor's settings as set; the jack's adc_bits is the loop's converter (a digital loop)."""
        return SensorSettings(**{name: self.values[f"{sensor}_{name}"] for name in SENSOR_SETTINGS})

    def recorded(self, sensor: str) -> SensorSettings:
        """The acquisition channel the monitor records: the sensor's settings, the converter of the
        monitor's own jack channel when it has one."""
        settings = self.sensor(sensor)
        if sensor == "jack" and self.values["monitor_jack_channel"]:
            return dataclasses.replace(settings, adc_bits=self.values["monitor_jack_adc_bits"])
        return settings

    def unit_serial(self, namespace_name: str = "") -> str:
        """The serial as set, else the actuator's name (its namespace without the slash), else ROOT_SERIAL."""
        return self.values["unit_serial"] or namespace_name or ROOT_SERIAL

    def unit_text(self) -> str:
        """The unit in a few words: nominal, or its seed and drawn factors."""
        if not self.unit:
            return "nominal"
        factors = ", ".join(f"{name}={value:.4f}" for name, value in self.unit.items())
        return f"seed {self.values['unit_seed']}: {factors}"

    def growing_fault(self, fault: str, t_h: float, start_pct: float | None = None):
        """The fault's growth from t_h: a GrowingFault, or a StochasticGrowth whose path is drawn from
        the seed, the fault and the time it starts (the same settings give the same path)."""
        start = self.values[f"{fault}_pct"] if start_pct is None else start_pct
        profile = profile_name(self.values["degradation_profile"])
        rate = self.values[f"{fault}_rate_pct_per_h"]
        if profile in STOCHASTIC_PROFILES:
            return StochasticGrowth(start, t_h, rate, profile, self.values["degradation_shape_per_h"],
                                    seed=[self.values["seed"], FAULTS.index(fault), int(round(t_h * 3.6e6))])
        return GrowingFault(start_pct=start, start_h=t_h, rate_pct_per_h=rate, profile=profile,
                            time_constant_h=self.values["degradation_time_constant_h"])

    def warnings(self) -> list[str]:
        """Accepted settings a user should hear about where they are set."""
        out = []
        if self.values["step_amplitude_m"] != STEP_M:
            out.append(f"step_amplitude_m = {self.values['step_amplitude_m']:g} m: the monitor's model knows "
                       f"{STEP_M:g} m steps only and will refuse these windows")
        return out

    def active_disturbances(self) -> dict:
        """Every setting away from its default that changes the actuator or what is published."""
        quiet = {"sensor_rate_hz", "block_period_s", "step_test_period_s", "real_time_factor", "publish_clock",
                 "state_period_s", "supply_pressure_period_s", "seed", "degradation_profile",
                 "degradation_time_constant_h", "degradation_shape_per_h", "unit_serial", "unit_seed",
                 "tolerance_file"}
        return {name: value for name, value in self.values.items()
                if name not in quiet and value != SETTINGS[name].default}


class StreamBlock(NamedTuple):
    """One published block: the three streams plus what the model knows about them."""

    first_index: int
    period_s: float
    command_m: np.ndarray
    jack_m: np.ndarray
    spool_m: np.ndarray
    jack_true_m: np.ndarray
    spool_true_m: np.ndarray
    damage_pct: dict          # fault -> damage at the start of the block


class ActuatorStream:
    """The simulated actuator block by block. Changes take effect from the next block."""

    def __init__(self, config: SimulatorConfig, nominal: EhaParameters | None = None):
        self.config = config
        self.rate_hz = float(config["sensor_rate_hz"])
        self.sample_index = 0          # published samples so far (the declared time line)
        self.physics_index = 0         # samples the actuator has run (differ under a clock error)
        self.refused_commands = 0
        damage = {fault: config[f"{fault}_pct"] for fault in FAULTS}
        self.actuator = Actuator(nominal, self._faults(damage), sensor_rate_hz=self.rate_hz,
                                 noise_jack_m=config["noise_jack_sigma_m"], noise_spool_m=config["noise_spool_sigma_m"],
                                 seed=config["seed"], changes=config.physical_changes)
        self.actuator.set_monitor_jack(config["monitor_jack_channel"], config["noise_monitor_jack_sigma_m"])
        self.schedule = StepTestSchedule(period_s=config["step_test_period_s"], amplitude_m=config["step_amplitude_m"])
        self.profile = self._profile(config, 0)
        self.growth = {fault: config.growing_fault(fault, 0.0) for fault in FAULTS}
        self.acquisition = self._acquisition(config)
        self.actuator.set_jack_adc(config.sensor("jack").adc_bits)
        self._pending_rate = None

    def _profile(self, config: SimulatorConfig, start_index: int) -> CommandProfile:
        return CommandProfile(config["command_profile"], config["command_band_hz"], config["command_rms_mm"] * 1e-3,
                              self.rate_hz, config["seed"], start_index)

    @staticmethod
    def _faults(damage_pct: Mapping) -> FaultState:
        return FaultState(damage_pct["clogging"] / 100.0, damage_pct["gain_loss"] / 100.0)

    def _acquisition(self, config: SimulatorConfig) -> Acquisition:
        return Acquisition(self.actuator.nominal, 1.0 / self.rate_hz, config.recorded("jack"), config.recorded("spool"),
                           clock_error=config["sample_clock_error"], seed=config["seed"])

    @property
    def sim_time_s(self) -> float:
        """Simulated time on the published (declared) time line."""
        return self.sample_index / self.rate_hz

    @property
    def physics_time_s(self) -> float:
        return self.physics_index / self.rate_hz

    def damage_pct(self, t_s: float | None = None) -> dict:
        t_h = (self.sim_time_s if t_s is None else t_s) / 3600.0
        return {fault: growth.at(t_h) for fault, growth in self.growth.items()}

    def configure(self, config: SimulatorConfig) -> None:
        """Apply an accepted configuration from the next block on."""
        changed = config.changed(self.config)
        self.config = config
        t_h = self.sim_time_s / 3600.0
        for fault in FAULTS:
            if f"{fault}_pct" in changed:               # set now: a new segment from the value set
                self.growth[fault] = config.growing_fault(fault, t_h)
            elif changed & {f"{fault}_rate_pct_per_h", "degradation_profile", "degradation_time_constant_h",
                            "degradation_shape_per_h"}:
                self.growth[fault] = config.growing_fault(fault, t_h, start_pct=self.growth[fault].at(t_h))
        self.actuator.set_faults(self._faults(self.damage_pct()))
        if changed & {"noise_jack_sigma_m", "noise_spool_sigma_m"}:
            self.actuator.set_noise(config["noise_jack_sigma_m"], config["noise_spool_sigma_m"])
        if changed & {"monitor_jack_channel", "noise_monitor_jack_sigma_m"}:
            self.actuator.set_monitor_jack(config["monitor_jack_channel"], config["noise_monitor_jack_sigma_m"])
        if changed & (set(PHYSICAL_CHANGES) | UNIT_SETTINGS):
            self.actuator.set_changes(**config.physical_changes)
        if changed & ({f"{s}_{n}" for s in SENSORS for n in SENSOR_SETTINGS} | {"sample_clock_error",
                                                                                "monitor_jack_channel",
                                                                                "monitor_jack_adc_bits"}):
            self.acquisition.configure(config.recorded("jack"), config.recorded("spool"), config["sample_clock_error"])
            self.actuator.set_jack_adc(config.sensor("jack").adc_bits)
        if "step_test_period_s" in changed:             # the next test one block from now
            self.schedule.period_s = config["step_test_period_s"]
            self.schedule.first_step_s = self.physics_time_s + config["block_period_s"]
        if "step_amplitude_m" in changed:
            self.schedule.amplitude_m = config["step_amplitude_m"]
        if "sensor_rate_hz" in changed:
            self._pending_rate = config["sensor_rate_hz"]
        elif changed & {"command_profile", "command_band_hz", "command_rms_mm"}:
            self.profile = self._profile(config, self.physics_index)

    def hold(self, position_m: float) -> bool:
        """Follow a position command; False (and counted) when it is outside the stroke."""
        limit = self.actuator.params.jack_max_m
        if not (math.isfinite(position_m) and abs(position_m) <= limit):
            self.refused_commands += 1
            return False
        self.schedule.hold(position_m)
        return True

    def _switch_rate(self) -> None:
        """A new sensor rate starts on a block boundary, at the same simulated time."""
        rate, self._pending_rate = self._pending_rate, None
        sim_s, physics_s = self.sim_time_s, self.physics_time_s
        self.actuator.set_sensor_rate(rate)
        self.rate_hz = float(rate)
        self.sample_index = int(round(sim_s * rate))
        self.physics_index = int(round(physics_s * rate))
        self.acquisition = self._acquisition(self.config)
        self.profile = self._profile(self.config, self.physics_index)

    def next_block(self, n: int) -> StreamBlock:
        """The next n published samples of every stream."""
        if self._pending_rate is not None:
            self._switch_rate()
        damage = self.damage_pct()
        if any(g.grows() for g in self.growth.values()):
            self.actuator.set_faults(self._faults(damage))
        m = self.acquisition.physics_samples_needed(n)
        command = self.schedule.commands(self.physics_index, m, self.rate_hz) + self.profile.commands(
            self.physics_index, m)
        signals = self.actuator.advance_signals(command)
        self.physics_index += m
        out = self.acquisition.acquire(PhysicsSamples(command, signals.jack_true_m, signals.spool_true_m,
                                                      signals.jack_noise_m, signals.spool_noise_m), n)
        block = StreamBlock(self.sample_index, 1.0 / self.rate_hz, out.command_m, out.jack_m, out.spool_m,
                            out.jack_true_m, out.spool_true_m, damage)
        self.sample_index += n
        return block

    def skip(self, n: int) -> None:
        """Skip n published samples (after a stall): the actuator holds, time moves on."""
        self.physics_index += self.acquisition.jump(n)
        self.sample_index += n


@dataclass(frozen=True)
class SimulatorStatus:
    """What the node publishes on /diagnostics: level (DiagnosticStatus byte), message, values."""

    level: int
    message: str
    values: dict


OK, WARN, ERROR = 0, 1, 2
RECENT_S = 10.0          # refusals and stalls keep the status at WARN this long


def simulator_status(*, now_s: float, requested_factor: float, achieved_factor: float | None, lag_s: float,
                     block_s: float, stalls: int, skipped_s: float, slowed_s: float, last_stall_s: float | None,
                     refused_commands: int, refused_changes: int, accepted_changes: int,
                     last_refusal_s: float | None, config: SimulatorConfig, damage_pct: Mapping,
                     sim_time_s: float, running: bool, failure: str = "", unit_serial: str = "") -> SimulatorStatus:
    """The simulator's health: ERROR when it has stopped on an error; WARN when it runs slower than
    asked, stalled or refused input in the last RECENT_S, or its step amplitude is one the monitor
    cannot diagnose; OK otherwise. unit_serial: the serial the node resolved (config.unit_serial)."""
    problems = []
    if failure:
        problems.append(f"stopped: {failure}")
    elif not running:
        problems.append("not started: the node is not being spun")
    elif achieved_factor is not None and achieved_factor < 0.9 * requested_factor:
        problems.append(f"running at {achieved_factor:.2f}x of {requested_factor:g}x asked")
    if last_stall_s is not None and now_s - last_stall_s < RECENT_S:
        problems.append(f"stalled: {skipped_s:.2f} s of samples skipped in {stalls} stall(s)")
    if last_refusal_s is not None and now_s - last_refusal_s < RECENT_S:
        problems.append(f"refused {refused_changes} parameter change(s) and {refused_commands} command(s)")
    problems += config.warnings()
    active = config.active_disturbances()
    if problems:
        level, message = (ERROR if failure else WARN), "; ".join(problems)
    else:
        factor = f"{achieved_factor:.2f}x" if achieved_factor is not None else f"{requested_factor:g}x asked"
        message = f"running at {factor}" + (f", injecting {', '.join(sorted(active))}" if active else "")
        level = OK
    values = {"unit_serial": unit_serial or config.unit_serial(), "unit": config.unit_text(),
              "real_time_factor_requested": f"{requested_factor:g}",
              "real_time_factor_achieved": "" if achieved_factor is None else f"{achieved_factor:.3f}",
              "lag_s": f"{lag_s:.4f}", "block_s": f"{block_s:g}", "sim_time_s": f"{sim_time_s:.3f}",
              "stalls": stalls, "skipped_s": f"{skipped_s:.3f}", "slowed_s": f"{slowed_s:.3f}",
              "refused_commands": refused_commands, "refused_parameter_changes": refused_changes,
              "accepted_parameter_changes": accepted_changes,
              **{f"{fault}_pct_now": f"{pct:.4f}" for fault, pct in damage_pct.items()},
              "disturbances": ", ".join(f"{k}={v}" for k, v in sorted(active.items())) or "none"}
    return SimulatorStatus(level, message, values)
