"""Physical parameter set and fault state of the EHA model (docs/model.md §3-§4), with validation,
and the physical changes beyond the two modelled faults (docs/disturbances.md §1)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass


class ParameterError(ValueError):
    """A model parameter or fault value outside its physical range."""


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

    def __post_init__(self) -> None:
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

    # Derived quantities (docs/model.md §2.3-§2.5).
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

    def fingerprint(self) -> str:
        """Short hash of every value: a trained model is only valid for the parameters it was trained on."""
        payload = json.dumps(dataclasses.asdict(self), sort_keys=True).encode()
        return hashlib.sha256(payload).hexdigest()[:16]


_PARAMETER_NAMES = tuple(f.name for f in dataclasses.fields(EhaParameters))
_MAY_BE_ZERO = frozenset({"spool_flow_force_n_per_m", "leakage_m3_per_s_pa", "jack_viscous_ns_per_m",
                          "static_friction_n", "dynamic_friction_n", "load_stiffness_n_per_m",
                          "jack_sensor_bandwidth_hz", "spool_sensor_bandwidth_hz",
                          "return_pressure_pa", "flapper_damping_nms_per_m"})
_SIGNED = frozenset({"load_force_n"})


@dataclass(frozen=True)
class ChangeSpec:
    """One physical change: its "no change" value, its allowed range, unit and meaning."""

    nominal: float
    low: float
    high: float
    unit: str
    description: str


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
}
ABSOLUTE_CHANGES = {"supply_pressure_mpa", "load_n", "jack_sensor_bandwidth_hz", "spool_sensor_bandwidth_hz"}


def check_change(name: str, value) -> float:
    """The value of one physical change as a float, or a ParameterError that names it."""
    spec = PHYSICAL_CHANGES.get(name)
    if spec is None:
        raise ParameterError(f"unknown physical change {name!r}; expected one of {', '.join(PHYSICAL_CHANGES)}")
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
               "spool_sensor_bandwidth_hz": nominal.spool_sensor_bandwidth_hz}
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
    return dataclasses.replace(p, **fields)


def full_scale_m(params: EhaParameters, sensor: str) -> float:
    """The ADC full scale of a sensor, +-this: the jack stroke X_JM, the spool stroke X_SM."""
    return {"jack": params.jack_max_m, "spool": params.spool_max_m}[sensor]
