"""The plant options of docs/model.md §11 against their closed forms: the orifice law's
flow-pressure characteristic, the hydraulic natural frequency, the Stribeck curve, a blocked
chamber's pressure rise, continuity with the reduced model, and convergence in the time step."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from ehafdi_physics import model
from ehafdi_physics.faults import faulted_gains
from ehafdi_physics.parameters import EhaParameters, ParameterError, changed_parameters
from ehafdi_physics.step_test import simulate_step_tests, with_time_step

NOMINAL = EhaParameters()
FULL = dict(valve_law="orifice", bulk_modulus_pa=1.2e9, stribeck=True)


def derived(params: EhaParameters, general: bool = False):
    """The kernel's derived constants of one parameter set (the tuple its helpers read)."""
    row, _ = model.kernel_setup(params, 1.0 / params.time_step_s, general=general)
    return model._derived(row[0])


def test_every_option_is_off_by_default_and_leaves_the_fingerprint():
    assert NOMINAL.plant_options == {}
    on = dataclasses.replace(NOMINAL, **FULL)
    assert set(on.plant_options) == {"valve_law", "bulk_modulus_pa", "stribeck"}
    assert on.fingerprint() != NOMINAL.fingerprint()
    # a field only an option reads changes nothing while the option is off
    assert dataclasses.replace(NOMINAL, chamber_volume_m3=9e-6).fingerprint() == NOMINAL.fingerprint()


@pytest.mark.parametrize("bad", [dict(valve_law="laminar"), dict(stribeck=1), dict(bulk_modulus_pa=-1.0),
                                 dict(chamber_volume_m3=0.0)])
def test_bad_options_are_refused(bad):
    with pytest.raises(ParameterError):
        dataclasses.replace(NOMINAL, **bad)


def test_options_as_physical_changes():
    p = changed_parameters(NOMINAL, valve_law="orifice", bulk_modulus_mpa=1200, stribeck="on")
    assert (p.valve_law, p.bulk_modulus_pa, p.stribeck) == ("orifice", 1.2e9, True)
    with pytest.raises(ParameterError, match="valve_law"):
        changed_parameters(NOMINAL, valve_law="turbulent")


@pytest.mark.parametrize("load_pa", [-8e6, -2e6, 0.0, 3e6, 10e6])
@pytest.mark.parametrize("opening", [0.2, 1.0])
def test_the_orifice_flow_against_its_closed_form(load_pa, opening):
    """Merritt's critically centred four-way valve: Q_L = K_o·x·sqrt((ΔP − P_L)/2) for x > 0 (K_o
    set so that the no-load flow gain is GQ2), plus the edges' laminar null leakage K_l·P_L."""
    p = dataclasses.replace(NOMINAL, valve_law="orifice")
    c = derived(p)
    x = opening * p.spool_max_m
    f1, _, f2, _ = model._chamber_flows(x, load_pa / 2, -load_pa / 2, c)
    closed = p.orifice_coefficient * x * math.sqrt((p.pressure_drop_pa - load_pa) / 2) \
        - p.valve_leakage_m3_per_s_pa * load_pa
    assert f1 == pytest.approx(closed, rel=1e-4)
    assert f2 == pytest.approx(-f1, rel=1e-12)        # what enters one chamber leaves the other
    # less flow against a load, more with an assisting one
    if load_pa:
        assert (f1 < p.valve_flow_gain_m2_per_s * x) == (load_pa > 0)


def test_the_orifice_flow_derivative_is_the_flow_s_own():
    p = dataclasses.replace(NOMINAL, valve_law="orifice")
    c = derived(p)
    x, q, h = 0.5 * p.spool_max_m, 1.5e6, 1.0
    f, dfdq, _, _ = model._chamber_flows(x, q, -q, c)
    assert dfdq == pytest.approx((model._chamber_flows(x, q + h, -q, c)[0] - model._chamber_flows(x, q - h, -q, c)[0])
                                 / (2 * h), rel=1e-6)
    assert dfdq < 0.0     # a higher chamber pressure takes less flow: the valve damps


def test_no_load_flow_gain_is_the_linear_law_s():
    """Continuity as the load goes to zero: at P_L = 0 the orifice law gives Q = GQ2·x."""
    p = dataclasses.replace(NOMINAL, valve_law="orifice")
    for x in (1e-5, 1e-4, p.spool_max_m):
        assert model._chamber_flows(x, 0.0, 0.0, derived(p))[0] == pytest.approx(p.valve_flow_gain_m2_per_s * x,
                                                                                  rel=1e-6)


def test_the_stribeck_curve():
    """F = sign(v)·(F_C + (F_S − F_C)·exp(−(v/v_S)²)): breakaway at rest, Coulomb well above v_S."""
    p = dataclasses.replace(NOMINAL, stribeck=True)
    c = derived(p)
    v_s = p.stribeck_velocity_m_s
    for v in (1e-6, 0.5 * v_s, v_s, 2 * v_s, 10 * v_s):
        expected = p.dynamic_friction_n + (p.static_friction_n - p.dynamic_friction_n) * math.exp(-(v / v_s) ** 2)
        assert model._sliding_friction(v, 1.0, c)[0] == pytest.approx(expected, rel=1e-12)
        assert model._sliding_friction(v, -1.0, c)[0] == pytest.approx(-expected, rel=1e-12)
    assert model._sliding_friction(1e-9, 1.0, c)[0] == pytest.approx(p.static_friction_n, rel=1e-9)
    assert model._sliding_friction(10 * v_s, 1.0, c)[0] == pytest.approx(p.dynamic_friction_n, rel=1e-9)
    # off: the four-case model's Coulomb level at any speed
    assert model._sliding_friction(1e-9, 1.0, derived(NOMINAL, general=True))[0] == p.dynamic_friction_n


def held_step(params: EhaParameters, seconds: float, rate_hz: float = 100_000.0, load_n: float = 0.0):
    """A 0.01 m step from rest, state logged per sample: (jack, spool, chamber 1, chamber 2)."""
    params = dataclasses.replace(params, load_force_n=load_n)
    n = int(round(seconds * rate_hz))
    state = model.initial_state(1)
    gains = tuple(np.atleast_1d(g) for g in faulted_gains(params, np.zeros(1), np.zeros(1)))
    rows = []
    command = np.full((1, 1), 0.01)
    for _ in range(n):      # each at the start of its sample, as advance() records the positions
        q1, q2 = state[0, model.CHAMBER_1], state[0, model.CHAMBER_2]
        jack, spool, _ = model.advance(state, params, gains, command, rate_hz)
        rows.append((jack[0, 0], spool[0, 0], q1, q2))
    return np.array(rows).T


def test_a_blocked_chamber_s_pressure_rises_as_its_capacitance_says():
    """The jack held by its friction: V/β·dp/dt = Q into each chamber, so the pressure rises at
    β·Q/V, then settles where the orifice's flow equals the leakage."""
    p = dataclasses.replace(NOMINAL, valve_law="orifice", bulk_modulus_pa=1.2e9, static_friction_n=1e6,
                            dynamic_friction_n=1e6)
    rate = 100_000.0
    jack, spool, q1, q2 = held_step(p, 0.05, rate)
    assert np.all(jack == 0.0)
    # the rise over each sample against β/V·∫Q dt, the trapezoidal rule on the states at its two ends
    c = derived(dataclasses.replace(p, time_step_s=1.0 / rate))
    flows = np.array([model._chamber_flows(x, a, b, c)[0] for x, a, b in zip(spool, q1, q2)])
    leak = p.leakage_m3_per_s_pa * (q1 - q2)
    rate_pa_s = p.bulk_modulus_pa / p.chamber_oil_volume_m3 * (flows - leak)
    early = slice(5, 200)             # while the pressure is well inside its range
    trapezoid = 0.5 * (rate_pa_s[:-1] + rate_pa_s[1:]) / rate
    assert np.diff(q1)[early] == pytest.approx(trapezoid[early], rel=0.01)
    # settled: K_o·x·sqrt(ΔP/2 − q) = 2K_l·q + C_L·2q, the chambers symmetric
    x = spool[-1]
    half = p.pressure_drop_pa / 2

    def balance(q):
        return p.orifice_coefficient * x * math.sqrt(half - q) - 2 * (p.valve_leakage_m3_per_s_pa
                                                                      + p.leakage_m3_per_s_pa) * q
    assert q1[-1] == pytest.approx(brentq(balance, 0.0, half), rel=2e-3)
    assert q2[-1] == pytest.approx(-q1[-1], rel=1e-6)


def test_the_hydraulic_natural_frequency():
    """The oil columns are a spring 4βA²/V_t on the jack mass: ω_h = sqrt(4βA²/(V_t·M)) (Merritt
    §5.2). Without friction and with little valve damping, the jack's speed rings at ω_h."""
    p = dataclasses.replace(NOMINAL, bulk_modulus_pa=1.2e9, static_friction_n=0.0, dynamic_friction_n=0.0,
                            jack_viscous_ns_per_m=0.0, leakage_m3_per_s_pa=0.0,
                            valve_pressure_gain_pa_per_m=NOMINAL.valve_pressure_gain_pa_per_m * 1e3)
    rate = 200_000.0
    jack, *_ = held_step(p, 0.02, rate)
    speed = np.gradient(jack) * rate
    ring = speed[int(0.004 * rate):int(0.014 * rate)]
    ring = ring - np.polyval(np.polyfit(np.arange(ring.size), ring, 3), np.arange(ring.size))
    rising = np.flatnonzero((ring[:-1] < 0) & (ring[1:] >= 0))
    measured_hz = rate * (rising.size - 1) / (rising[-1] - rising[0])
    assert p.hydraulic_natural_frequency_hz == pytest.approx(450.2, abs=0.1)     # the nominal oil, 3 cm³ a side
    assert measured_hz == pytest.approx(p.hydraulic_natural_frequency_hz, rel=0.02)


def test_stiff_oil_joins_the_reduced_model():
    """As β grows the compressible plant converges on the incompressible one (§11.4)."""
    reduced = simulate_step_tests([0.1], [0.1]).jack_m[0]
    gaps = [np.max(np.abs(simulate_step_tests([0.1], [0.1], params=dataclasses.replace(NOMINAL, bulk_modulus_pa=b))
                          .jack_m[0] - reduced)) for b in (1e9, 1e10, 1e11)]
    assert gaps[0] > gaps[1] > gaps[2]
    assert gaps[2] < 0.1 * gaps[0] and gaps[2] < 1e-6


def test_the_general_jack_with_every_option_off_is_the_reduced_model():
    """The general jack's Newton step, with the linear law and incompressible oil, integrates the
    reduced model's equations: the same response within a tenth of a micrometre."""
    n = 2001
    state, general = model.initial_state(1), model.initial_state(1)
    gains = tuple(np.atleast_1d(g) for g in faulted_gains(NOMINAL, np.full(1, 0.1), np.full(1, 0.1)))
    command = np.full((1, n), 0.01)
    rows, _ = model.kernel_setup(NOMINAL, 10_000.0, general=True)
    reduced = model.advance(state, NOMINAL, gains, command, 10_000.0)[0]
    newton = model.advance(general, NOMINAL, gains, command, 10_000.0, constants=rows)[0]
    assert np.max(np.abs(newton - reduced)) < 1e-7


@pytest.mark.parametrize("load_n", [-5000.0, 0.0, 5000.0])
def test_the_full_plant_converges_when_the_time_step_halves(load_n):
    """Orifice law, β 1.2 GPa and Stribeck friction: halving the step moves the jack by far less
    than its sensor noise (10 µm) and the spool by far less than its own (1 µm)."""
    p = dataclasses.replace(NOMINAL, **FULL, load_force_n=load_n)
    a = simulate_step_tests([0.1], [0.1], params=p)
    b = simulate_step_tests([0.1], [0.1], params=with_time_step(p, p.time_step_s / 2))
    assert np.max(np.abs(a.jack_m - b.jack_m)) < 0.2e-6
    assert np.max(np.abs(a.spool_m - b.spool_m)) < 0.2e-6
    assert abs(a.jack_m[0, -1] - 0.01) < 5e-6 + abs(load_n) * 1e-9     # it reaches the command


def test_a_load_slows_the_orifice_valve_s_jack_and_an_assisting_one_speeds_it():
    p = dataclasses.replace(NOMINAL, **FULL)
    speeds = {}
    for load in (-5000.0, 0.0, 5000.0):
        r = simulate_step_tests([0.0], [0.0], params=p, changes={"load_n": load})
        speeds[load] = np.max(np.diff(r.jack_true_m[0]))
    assert speeds[-5000.0] > speeds[0.0] > speeds[5000.0]
