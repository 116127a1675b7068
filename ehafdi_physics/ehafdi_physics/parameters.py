"""Physical parameter set and fault state of the EHA model (docs/model.md §3-§4), with validation,
and the physical changes beyond the two modelled faults (docs/disturbances.md §1)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass

import numpy as np


class ParameterError(ValueError):
    """A model parameter or fault value outside its physical range."""


VALVE_LAWS = ("linear", "orifice")      # the second stage's flow law (docs/model.md §2.5, §11.1)
STRIBECK_VELOCITY_M_S = 5.0e-3          # v_S of the Stribeck curve when it is switched on (§11.3)
# The plant options (docs/model.md §11) and the fields only they read. With every option off the
# kernel runs the reduced model of §2, and these fields enter no fingerprint: a model trained
# before they existed stays valid.
PLANT_OPTION_FIELDS = {"valve_law": (), "bulk_modulus_pa": ("chamber_volume_m3", "line_volume_m3"),
                       "stribeck": ("stribeck_velocity_m_s",)}


@dataclass(frozen=True)
class EhaParameters:
    """Nominal EHA data, SI units (docs/model.md §4). Frozen so a simulation cannot change under a user."""

    supply_pressure_pa: float = 21.0e6          # P_S
    return_pressure_pa: float = 0.5e6           # P_R
    amplifier_gain_a_per_m: float = 30.0        # GSA, proportional servo-amplifier
    max_current_a: float = 8.0e-3               # Cor_max, servo-amplifier saturation
    torque_motor_gain_nm_per_a: float = 6.25    # GM0
    flapper_inertia: float = 1.0e-5             # J_F [N·m/(m/s²)]
    flapper_stiffness_nm_per_m: float = 300.0   # K_F, net of the magnetic negative spring
    flapper_damping_nms_per_m: float = 0.052    # C_F
    feedback_wire_gain_nm_per_m: float = 50.0   # K_FB
    feedback_arm_ratio: float = 2.5             # k_r = (r+b)/r
    flapper_max_m: float = 30.5e-6              # X_FM, nozzle-flapper gap
    pilot_flow_gain_m2_per_s: float = 0.087     # GQ1_0 [m³/s per m]
    spool_area_m2: float = 1.35e-5              # A_S
    spool_damping_ns_per_m: float = 0.25        # C_S
    spool_flow_force_n_per_m: float = 0.0       # K_ff
    spool_max_m: float = 1.25e-3                # X_SM
    valve_flow_gain_m2_per_s: float = 0.20      # GQ2 [m³/s per m]
    valve_pressure_gain_pa_per_m: float = 7.0e11  # GP2
    leakage_m3_per_s_pa: float = 1.0e-13        # C_L, piston seals
    jack_area_m2: float = 1.0e-3                # A_J
    jack_mass_kg: float = 100.0                 # M, equivalent moving mass
    jack_viscous_ns_per_m: float = 2.0e3        # C_J
    static_friction_n: float = 600.0            # F_SJ
    dynamic_friction_n: float = 400.0           # F_DJ
    jack_max_m: float = 0.06                    # X_JM, mechanical end of travel
    load_force_n: float = 0.0                   # F_R0, positive opposes positive jack motion
    load_stiffness_n_per_m: float = 0.0         # K_R, aerodynamic spring
    jack_sensor_bandwidth_hz: float = 0.0       # 2nd-order low-pass of the jack demodulator (§2.7); 0: none
    spool_sensor_bandwidth_hz: float = 0.0      # the same of the spool transducer; 0: none
    time_step_s: float = 10.0e-6                # the largest step of the fixed-step scheme (§6.2)
    # Plant options (docs/model.md §11), each off by default: the reduced model of §2 and [P17].
    valve_law: str = "linear"                   # "orifice": turbulent flow through each metering edge
    bulk_modulus_pa: float = 0.0                # beta of the oil in chambers and lines; 0: incompressible
    chamber_volume_m3: float = 2.5e-6           # V_c, oil in each jack chamber (equivalent, constant)
    line_volume_m3: float = 0.5e-6              # V_l, oil in each line between valve and chamber
    stribeck: bool = False                      # the Stribeck curve between breakaway and Coulomb friction
    stribeck_velocity_m_s: float = STRIBECK_VELOCITY_M_S   # v_S

    def __post_init__(self) -> None:
        if self.valve_law not in VALVE_LAWS:
            raise ParameterError(f"valve_law must be one of {', '.join(VALVE_LAWS)}, got {self.valve_law!r}")
        if not isinstance(self.stribeck, bool):
            raise ParameterError(f"stribeck must be true or false, got {self.stribeck!r}")
        # one pass over the values (the diagnosis builds a parameter set for every replay)
        values = self.__dict__
        for name in _PARAMETER_NAMES:
            value = values[name]
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ParameterError(f"{name} must be a finite number, got {value!r}")
            if name in _SIGNED:
                continue
            if value < 0 or (value == 0 and name not in _MAY_BE_ZERO):
                raise ParameterError(f"{name} must be {'>= 0' if name in _MAY_BE_ZERO else '> 0'}, got {value!r}")
        if self.return_pressure_pa >= self.supply_pressure_pa:
            raise ParameterError("return_pressure_pa must be below supply_pressure_pa")
        if self.dynamic_friction_n > self.static_friction_n:
            raise ParameterError("dynamic_friction_n must not exceed static_friction_n (F_DJ <= F_SJ)")
        if self.spool_damping_ns_per_m == 0 and self.spool_flow_force_n_per_m == 0:
            raise ParameterError("spool_damping_ns_per_m must be > 0 when there is no flow-force stiffness")

    @property
    def plant_options(self) -> dict:
        """The plant options that are on (docs/model.md §11): {} for the reduced model."""
        on = {"valve_law": self.valve_law != "linear", "bulk_modulus_pa": self.bulk_modulus_pa > 0.0,
              "stribeck": self.stribeck}
        return {name: getattr(self, name) for name, value in on.items() if value}

    # Derived quantities (docs/model.md §2.3-§2.5, §11).
    @property
    def pressure_drop_pa(self) -> float:
        """ΔP = P_S − P_R, the largest load pressure the valve can deliver."""
        return self.supply_pressure_pa - self.return_pressure_pa

    @property
    def effective_flapper_stiffness(self) -> float:
        """K_FE = K_F + k_r·K_FB."""
        return self.flapper_stiffness_nm_per_m + self.feedback_arm_ratio * self.feedback_wire_gain_nm_per_m

    @property
    def pilot_pressure_gain_pa_per_m(self) -> float:
        """GP1_0 = (P_S − P_R)/X_FM (Merritt: Kp = Ps/x_f0)."""
        return self.pressure_drop_pa / self.flapper_max_m

    @property
    def spool_saturation_m(self) -> float:
        """X_S,sat = GM0·Cor_max/K_FB, the spool plateau of a current-saturated step."""
        return self.torque_motor_gain_nm_per_a * self.max_current_a / self.feedback_wire_gain_nm_per_m

    @property
    def spool_speed_max_m_s(self) -> float:
        """V_S,max = GQ1_0·X_FM/A_S, the spool speed with the flapper on a nozzle."""
        return self.pilot_flow_gain_m2_per_s * self.flapper_max_m / self.spool_area_m2

    @property
    def valve_leakage_m3_per_s_pa(self) -> float:
        """K_l = GQ2/GP2: the laminar null leakage of each metering edge of §11.1, which gives the
        critically centred valve the linear law's pressure gain at null."""
        return self.valve_flow_gain_m2_per_s / self.valve_pressure_gain_pa_per_m

    @property
    def orifice_coefficient(self) -> float:
        """K_o = Cd·w·sqrt(2/rho) = GQ2·sqrt(2/dP) [m²/s per m per sqrt(Pa)]: the orifice law's flow
        per metre of opening and root pascal, set so that its no-load flow gain is GQ2 (§11.1)."""
        return self.valve_flow_gain_m2_per_s * math.sqrt(2.0 / self.pressure_drop_pa)

    @property
    def chamber_oil_volume_m3(self) -> float:
        """V = V_c + V_l: the oil compressed in each chamber and its line (§11.2)."""
        return self.chamber_volume_m3 + self.line_volume_m3

    @property
    def hydraulic_natural_frequency_hz(self) -> float:
        """sqrt(4·beta·A_J²/(V_t·M))/(2 pi), V_t = 2V both sides (Merritt §5.2); 0 when incompressible."""
        if self.bulk_modulus_pa <= 0.0:
            return 0.0
        total = 2.0 * self.chamber_oil_volume_m3
        return math.sqrt(4.0 * self.bulk_modulus_pa * self.jack_area_m2 ** 2 / (total * self.jack_mass_kg)) / (
            2.0 * math.pi)

    def fingerprint(self) -> str:
        """Short hash of every value: a trained model is only valid for the parameters it was trained on.
        A plant option that is off, and the fields only it reads, are left out (PLANT_OPTION_FIELDS)."""
        values = dataclasses.asdict(self)
        on = self.plant_options
        for option, fields in PLANT_OPTION_FIELDS.items():
            if option not in on:
                for name in (option, *fields):
                    values.pop(name)
        payload = json.dumps(values, sort_keys=True).encode()
        return hashlib.sha256(payload).hexdigest()[:16]


_PARAMETER_NAMES = tuple(f.name for f in dataclasses.fields(EhaParameters) if f.name not in ("valve_law", "stribeck"))
_MAY_BE_ZERO = frozenset({"spool_flow_force_n_per_m", "leakage_m3_per_s_pa", "jack_viscous_ns_per_m",
                          "static_friction_n", "dynamic_friction_n", "load_stiffness_n_per_m",
                          "jack_sensor_bandwidth_hz", "spool_sensor_bandwidth_hz",
                          "return_pressure_pa", "flapper_damping_nms_per_m", "bulk_modulus_pa",
                          "line_volume_m3"})
_SIGNED = frozenset({"load_force_n"})


@dataclass(frozen=True)
class ChangeSpec:
    """One physical change: its "no change" value, its allowed range, unit and meaning. A change
    with choices is one of them by name, carried as its index (a number, like every change); a
    switch is on or off, carried as 1 or 0."""

    nominal: float
    low: float
    high: float
    unit: str
    description: str
    choices: tuple = ()
    switch: bool = False


# The world beyond the two modelled faults (docs/disturbances.md §1). The names are a contract: simulator_node
# parameters, ehafdi-simulate options and the optional columns of `ehafdi-eval --cases`.
PHYSICAL_CHANGES = {
    "leakage_factor": ChangeSpec(1.0, 0.0, 1e4, "x C_L", "internal leakage across the piston seals, factor on C_L"),
    "friction_factor": ChangeSpec(1.0, 0.0, 30.0, "x F_SJ, F_DJ", "jack dry friction, factor on the static and "
                                                                  "dynamic levels"),
    "flow_gain_factor": ChangeSpec(1.0, 0.05, 2.0, "x GQ2", "second-stage flow gain (main-stage silting or wear), "
                                                             "factor on GQ2"),
    "feedback_wire_factor": ChangeSpec(1.0, 0.2, 2.0, "x K_FB", "feedback-wire stiffness, factor on K_FB"),
    "amplifier_gain_factor": ChangeSpec(1.0, 0.1, 3.0, "x GSA", "servo-amplifier gain, factor on GSA"),
    "supply_pressure_mpa": ChangeSpec(21.0, 2.0, 35.0, "MPa", "supply pressure P_S (absolute); the valve gains "
                                                              "follow the pressure drop"),
    "load_n": ChangeSpec(0.0, -20e3, 20e3, "N", "aerodynamic load F_R0 (absolute); positive opposes positive jack "
                                               "motion"),
    "jack_sensor_bandwidth_hz": ChangeSpec(0.0, 0.0, 1e5, "Hz", "jack transducer bandwidth (absolute): a "
                                           "second-order Butterworth low-pass of its demodulator, inside the "
                                           "loop; 0: none"),
    "spool_sensor_bandwidth_hz": ChangeSpec(0.0, 0.0, 1e5, "Hz", "spool transducer bandwidth (absolute), the "
                                            "same low-pass; 0: none"),
    # the plant options of docs/model.md §11: a plant of higher fidelity than the reduced model
    "valve_law": ChangeSpec(0.0, 0.0, 1.0, "", "second-stage flow law (absolute): linear, the linearised valve of "
                            "the reduced model, or orifice, turbulent flow through each metering edge",
                            choices=VALVE_LAWS),
    "bulk_modulus_mpa": ChangeSpec(0.0, 0.0, 1e4, "MPa", "effective bulk modulus of the oil in the jack chambers "
                                   "and lines (absolute); 0: incompressible, typical 800-1500 with entrained air"),
    "stribeck": ChangeSpec(0.0, 0.0, 1.0, "", "Stribeck friction (absolute): the friction falls from breakaway "
                           "to Coulomb over the Stribeck velocity, instead of the four-case model's jump",
                           switch=True),
}
ABSOLUTE_CHANGES = {"supply_pressure_mpa", "load_n", "jack_sensor_bandwidth_hz", "spool_sensor_bandwidth_hz",
                    "valve_law", "bulk_modulus_mpa", "stribeck"}
PLANT_OPTIONS = ("valve_law", "bulk_modulus_mpa", "stribeck")     # the changes of docs/model.md §11


def check_change(name: str, value) -> float:
    """The value of one physical change as a float, or a ParameterError that names it. A change
    with choices takes a choice's name or its index; a switch true/false, on/off or 1/0."""
    spec = PHYSICAL_CHANGES.get(name)
    if spec is None:
        raise ParameterError(f"unknown physical change {name!r}; expected one of {', '.join(PHYSICAL_CHANGES)}")
    if isinstance(value, str):
        text = value.strip().lower()
        if spec.choices and text in spec.choices:
            return float(spec.choices.index(text))
        if spec.switch and text in ("true", "false", "on", "off"):
            return 1.0 if text in ("true", "on") else 0.0
    if isinstance(value, (bool, np.bool_)) and spec.switch:
        return float(value)
    if spec.choices or spec.switch:
        try:
            number = float(value)
        except (TypeError, ValueError):
            number = float("nan")
        if number not in (0.0, 1.0):
            what = " or ".join(spec.choices) if spec.choices else "true or false (1 or 0)"
            raise ParameterError(f"{name} must be {what}, got {value!r}")
        return number
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(value) and spec.low <= value <= spec.high):
        raise ParameterError(f"{name} must be in [{spec.low:g}, {spec.high:g}] ({spec.unit}), got {value!r}")
    return value


def changed_parameters(nominal: EhaParameters | None = None, **changes) -> EhaParameters:
    """The actuator `nominal` with the physical changes of PHYSICAL_CHANGES applied (None = no change).

    Factors multiply the nominal value; supply_pressure_mpa, load_n and the sensor bandwidths are
    absolute. A new supply pressure rescales the valve gains the way their sources do
    (docs/model.md §2.4-§2.5, §4): flow gains with the square root of the pressure drop (orifice
    flow), the pressure gain GP2 with the drop itself (GP1 and P_FM0 are derived from it already).
    Without changes, nominal is returned.
    """
    nominal = nominal or EhaParameters()
    values = {name: check_change(name, value) for name, value in changes.items() if value is not None}
    current = {"supply_pressure_mpa": nominal.supply_pressure_pa / 1e6, "load_n": nominal.load_force_n,
               "jack_sensor_bandwidth_hz": nominal.jack_sensor_bandwidth_hz,
               "spool_sensor_bandwidth_hz": nominal.spool_sensor_bandwidth_hz,
               "valve_law": float(VALVE_LAWS.index(nominal.valve_law)), "bulk_modulus_mpa": nominal.bulk_modulus_pa / 1e6,
               "stribeck": float(nominal.stribeck)}
    values = {name: value for name, value in values.items() if value != current.get(name, 1.0)}
    if not values:
        return nominal
    p = nominal
    fields = {}
    if "leakage_factor" in values:
        fields["leakage_m3_per_s_pa"] = p.leakage_m3_per_s_pa * values["leakage_factor"]
    if "friction_factor" in values:
        fields["static_friction_n"] = p.static_friction_n * values["friction_factor"]
        fields["dynamic_friction_n"] = p.dynamic_friction_n * values["friction_factor"]
    if "feedback_wire_factor" in values:
        fields["feedback_wire_gain_nm_per_m"] = p.feedback_wire_gain_nm_per_m * values["feedback_wire_factor"]
    if "amplifier_gain_factor" in values:
        fields["amplifier_gain_a_per_m"] = p.amplifier_gain_a_per_m * values["amplifier_gain_factor"]
    flow_gain = p.valve_flow_gain_m2_per_s * values.get("flow_gain_factor", 1.0)
    if "supply_pressure_mpa" in values:
        supply_pa = values["supply_pressure_mpa"] * 1e6
        if supply_pa <= p.return_pressure_pa:
            raise ParameterError(f"supply_pressure_mpa must exceed the return pressure "
                                 f"{p.return_pressure_pa / 1e6:g} MPa, got {values['supply_pressure_mpa']!r}")
        ratio = (supply_pa - p.return_pressure_pa) / p.pressure_drop_pa
        fields["supply_pressure_pa"] = supply_pa
        fields["pilot_flow_gain_m2_per_s"] = p.pilot_flow_gain_m2_per_s * math.sqrt(ratio)
        fields["valve_pressure_gain_pa_per_m"] = p.valve_pressure_gain_pa_per_m * ratio
        flow_gain *= math.sqrt(ratio)
    if "flow_gain_factor" in values or "supply_pressure_mpa" in values:
        fields["valve_flow_gain_m2_per_s"] = flow_gain
    if "load_n" in values:
        fields["load_force_n"] = values["load_n"]
    for name in ("jack_sensor_bandwidth_hz", "spool_sensor_bandwidth_hz"):
        if name in values:
            fields[name] = values[name]
    if "valve_law" in values:
        fields["valve_law"] = VALVE_LAWS[int(values["valve_law"])]
    if "bulk_modulus_mpa" in values:
        fields["bulk_modulus_pa"] = values["bulk_modulus_mpa"] * 1e6
    if "stribeck" in values:
        fields["stribeck"] = bool(values["stribeck"])
    return dataclasses.replace(p, **fields)


def change_text(name: str, value) -> str:
    """A change's value as a user writes it: a choice by name, a switch as 0/1, a number as %g."""
    spec = PHYSICAL_CHANGES[name]
    number = check_change(name, value)
    return spec.choices[int(number)] if spec.choices else f"{number:.6g}"


def full_scale_m(params: EhaParameters, sensor: str) -> float:
    """The ADC full scale of a sensor, +-this: the jack stroke X_JM, the spool stroke X_SM."""
    return {"jack": params.jack_max_m, "spool": params.spool_max_m}[sensor]
