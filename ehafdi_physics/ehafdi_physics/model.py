"""Fixed-step integration of the EHA model (docs/model.md §2, §6.2), batched over fault cases.

One compiled kernel serves both uses: thousands of step tests at once for training sets, and one
actuator advanced block by block in real time by the simulator node. Numba is used because the
scheme is a long sequential loop of cheap scalar updates with branches (stops, stick/slip, valve
saturation): per-step numpy overhead would dominate, and a compiled loop parallelises over cases.
"""

from __future__ import annotations

import functools
import math
import types

import numba
import numpy as np

from ehafdi_physics.parameters import EhaParameters, ParameterError

# Columns of the state array: the actuator, then the two transducers' low-pass filters (§2.7), then
# the chamber pressures of the plant options (§11), each as its deviation from (P_S + P_R)/2
# (zero in the reduced model, which has no pressure state).
FLAPPER, FLAPPER_SPEED, SPOOL, JACK, JACK_SPEED, STUCK, JACK_READ, JACK_READ_RATE, SPOOL_READ, SPOOL_READ_RATE, \
    CHAMBER_1, CHAMBER_2 = range(12)
N_STATES = 12
TIME_STEP = 23   # column of dt in the rows of kernel_setup
SENSOR_DAMPING = 2.0 ** -0.5    # the transducers' second-order low-pass is a Butterworth one
ANALOG, REPLAY, SAMPLED = 0, 1, 2   # the controller's jack feedback (see _integrate)
# Flushing the decaying flapper states before they turn subnormal (subnormal arithmetic is ~100x
# slower) costs two tests on the step's dependency chain. A sample whose flapper position and
# speed and spool speed all start above this cannot bring one down to the flush level (1e-200)
# within its steps (the first stage decays by a few per cent per step at most), so it skips them.
FLUSH_WATCH = 1e-100
PLANT = 42      # column of a kernel row that is 1 when the general jack of §11.4 runs (a plant option on)
# The orifice law's laminar transition (§11.1): below this pressure drop an edge's flow turns from
# the square root to linear, so its conductance stays finite where the drop passes zero.
ORIFICE_TRANSITION_PA = 1.0e4
NEWTON_ITERATIONS = 40      # of the general jack's implicit step; it converges in 2 to 4


def initial_state(n_cases: int, jack_m: float = 0.0) -> np.ndarray:
    """Actuator at rest at jack_m, valve centred, jack held by static friction."""
    state = np.zeros((n_cases, N_STATES))
    state[:, JACK] = state[:, JACK_READ] = jack_m
    state[:, STUCK] = 1.0
    return state


@functools.lru_cache(maxsize=512)
def lag_update(bandwidth_hz: float, dt: float) -> tuple:
    """The exact step dt of a transducer's Butterworth low-pass r'' = w^2 (x - r) - 2 zeta w r'
    with its input x moving linearly over the step: [r, r'] <- Phi [r, r'] + g0 x_start + g1 x_end,
    as (Phi00, Phi01, Phi10, Phi11, g0_0, g0_1, g1_0, g1_1). Exact for any bandwidth, so a
    filter far faster than the step stays stable (it then reads the input at once)."""
    if bandwidth_hz <= 0.0:
        return (0.0,) * 8
    from scipy.linalg import expm

    w = 2.0 * np.pi * bandwidth_hz
    big = np.zeros((4, 4))            # [r, r', x, dx/dt]: the input ramps over the step
    big[0, 1], big[1, 0], big[1, 1], big[1, 2], big[2, 3] = 1.0, -w * w, -2.0 * SENSOR_DAMPING * w, w * w, 1.0 / dt
    e = expm(big * dt)
    phi, ramp = e[:2, :2], e[:2, 3]   # ramp multiplies (x_end - x_start)
    start = e[:2, 2] - ramp
    return (phi[0, 0], phi[0, 1], phi[1, 0], phi[1, 1], start[0], start[1], ramp[0], ramp[1])


def _plant_row(p: EhaParameters, general: bool) -> list:
    """The plant options' columns of a kernel row (§11), from PLANT on."""
    on = bool(p.plant_options) or general
    return [1.0 if on else 0.0, 1.0 if p.valve_law == "orifice" else 0.0, p.bulk_modulus_pa,
            p.chamber_oil_volume_m3, p.chamber_oil_volume_m3, p.stribeck_velocity_m_s if p.stribeck else 0.0,
            p.valve_leakage_m3_per_s_pa, p.orifice_coefficient, ORIFICE_TRANSITION_PA, p.supply_pressure_pa,
            p.return_pressure_pa]


def _constants(time_step_s: float, *params: EhaParameters, general: bool = False) -> np.ndarray:
    """One row of kernel constants per parameter set, at the time step the kernel runs.
    general: run the general jack of §11.4 even with every plant option off (its tests)."""
    return np.array([[
        p.amplifier_gain_a_per_m, p.max_current_a, p.flapper_inertia, p.effective_flapper_stiffness,
        p.feedback_wire_gain_nm_per_m, p.flapper_damping_nms_per_m, p.flapper_max_m,
        p.spool_area_m2, p.spool_damping_ns_per_m, p.spool_flow_force_n_per_m, p.spool_max_m,
        p.valve_pressure_gain_pa_per_m, p.valve_flow_gain_m2_per_s, p.leakage_m3_per_s_pa,
        p.pressure_drop_pa, p.jack_area_m2, p.jack_mass_kg, p.jack_viscous_ns_per_m,
        p.static_friction_n, p.dynamic_friction_n, p.jack_max_m, p.load_force_n,
        p.load_stiffness_n_per_m, time_step_s, p.jack_sensor_bandwidth_hz, p.spool_sensor_bandwidth_hz,
        *lag_update(p.jack_sensor_bandwidth_hz, time_step_s), *lag_update(p.spool_sensor_bandwidth_hz, time_step_s),
        *_plant_row(p, general),
    ] for p in params])


def time_grid(params: EhaParameters, sensor_rate_hz: float) -> tuple[int, float]:
    """The integration grid of a sensor rate: the fewest whole steps per sample no longer than
    params.time_step_s (the largest step), and the step dt = period/steps the kernel runs at."""
    if not np.isfinite(sensor_rate_hz) or sensor_rate_hz <= 0:
        raise ParameterError(f"sensor_rate_hz must be positive, got {sensor_rate_hz!r}")
    # the 1e-9 keeps a period that is a whole number of steps, give or take rounding, at that number
    steps = max(1, int(np.ceil(1.0 / (sensor_rate_hz * params.time_step_s) - 1e-9)))
    return steps, 1.0 / (sensor_rate_hz * steps)


def kernel_setup(params, sensor_rate_hz: float, general: bool = False) -> tuple[np.ndarray, int]:
    """The kernel's rows of constants at the sensor rate's time step, and its steps per sample.

    params: one EhaParameters, or a sequence of them (one row each) that share time_step_s.
    general: the general jack of §11.4 even where every plant option is off (for its tests: it
    then integrates the reduced model's equations by Newton's method)."""
    sets = (params,) if isinstance(params, EhaParameters) else tuple(params)
    if any(p.time_step_s != sets[0].time_step_s for p in sets):
        raise ValueError("the parameter sets of one kernel call must share time_step_s")
    steps, dt = time_grid(sets[0], sensor_rate_hz)
    return _constants(dt, *sets, general=general), steps


@numba.njit(cache=True, fastmath=False)
def _sign(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@numba.njit(cache=True, inline="always")
def _end_stop(x, v, limit):
    """An inelastic stop at +-limit: the position held there, a speed into the stop zeroed."""
    if x > limit:
        return limit, min(v, 0.0)
    if x < -limit:
        return -limit, max(v, 0.0)
    return x, v


@numba.njit(cache=True, inline="always")
def _spool_speed(x_f, x_s, pfm_i, spool_gain, spool_stiff, k_ff, c_s, a_s, inv_a_s, x_sm):
    """dX_S/dt of the massless spool (§2.4) in the state (X_F, X_S): the linear pilot stage, or the
    speed the pilot pressure limit allows; zero into a spool stop."""
    v_s = spool_gain * (x_f - spool_stiff * x_s)
    p_f = (k_ff * x_s + c_s * v_s) * inv_a_s
    if abs(p_f) > pfm_i:
        v_s = (_sign(p_f) * pfm_i * a_s - k_ff * x_s) / c_s
    if (x_s >= x_sm and v_s > 0.0) or (x_s <= -x_sm and v_s < 0.0):
        v_s = 0.0
    return v_s


@numba.njit(cache=True, inline="always")
def _flapper_acceleration(x_f, v_f, x_s, fb, x_com, n_i, gm_i, gsa, cor_max, inv_jf, k_fe, k_fb, c_f, x_fm):
    """dV_F/dt (§2.1-§2.3) under the jack feedback fb; zero while a nozzle stop holds the flapper."""
    # the current limit as branches, not min/max: the processor predicts a branch, but a min/max
    # would sit on the step's chain of dependent operations
    cor = gsa * (x_com - fb) + n_i
    if cor > cor_max:
        cor = cor_max
    elif cor < -cor_max:
        cor = -cor_max
    acc = (gm_i * cor - k_fe * x_f - k_fb * x_s - c_f * v_f) * inv_jf
    if (x_f >= x_fm and v_f >= 0.0 and acc > 0.0) or (x_f <= -x_fm and v_f <= 0.0 and acc < 0.0):
        acc = 0.0
    return acc


@numba.njit(cache=True, inline="always")
def _lag(r, r_rate, x_start, x_end, c, at):
    """One exact step of a transducer's low-pass (§2.7, lag_update): its coefficients are
    c[at:at + 8], its input moving linearly over the step from x_start to x_end."""
    return (c[at] * r + c[at + 1] * r_rate + c[at + 4] * x_start + c[at + 6] * x_end,
            c[at + 2] * r + c[at + 3] * r_rate + c[at + 5] * x_start + c[at + 7] * x_end)


@numba.njit(cache=True, inline="always")
def _step(x_f, v_f, x_s, x_j, v_j, stuck, q1, q2, fb, fb_end, x_com, n_i, gm_i, pfm_i, spool_gain, spool_stiff,
          constants, flush):
    """One second-order time step of one actuator (docs/model.md §6.2); returns the new state.
    q1, q2: the chamber pressures of the plant options (§11), unused by the reduced model.
    fb: the controller's jack feedback at the start of the step; fb_end: the one predicted for
    its end (the same for a feedback held over the sample).
    constants: _derived() of its row. flush: zero the decaying states below 1e-200 (FLUSH_WATCH)."""
    (gsa, cor_max, inv_jf, k_fe, k_fb, c_f, dt, half_dt, x_fm, k_ff, c_s, a_s, inv_a_s, x_sm, gp2_den, f_r0,
     k_r, quarter_dt, a_j, dp, f_sj, f_dj, two_h, h_a_j, one_minus_h_c_j, inv_lin, inv_sat, b0, inv_b0,
     x_jm) = constants[:30]
    tiny = 1e-200
    # 1. first stage, Heun: the rates at the start, an Euler predictor held by the stops, the
    # rates there (the jack feedback at the end of the step predicted from the jack speed), and
    # the mean of the two rates
    acc1 = _flapper_acceleration(x_f, v_f, x_s, fb, x_com, n_i, gm_i, gsa, cor_max, inv_jf, k_fe, k_fb, c_f, x_fm)
    vs1 = _spool_speed(x_f, x_s, pfm_i, spool_gain, spool_stiff, k_ff, c_s, a_s, inv_a_s, x_sm)
    xf_p, vf_p = _end_stop(x_f + dt * v_f, v_f + dt * acc1, x_fm)
    xs_p, _ = _end_stop(x_s + dt * vs1, 0.0, x_sm)
    acc2 = _flapper_acceleration(xf_p, vf_p, xs_p, fb_end, x_com, n_i, gm_i, gsa, cor_max, inv_jf,
                                 k_fe, k_fb, c_f, x_fm)
    vs2 = _spool_speed(xf_p, xs_p, pfm_i, spool_gain, spool_stiff, k_ff, c_s, a_s, inv_a_s, x_sm)
    a0_start = gp2_den * x_s
    x_s_start = x_s
    x_reach = x_f + dt * v_f + half_dt * dt * acc1     # where the free flapper would end the step
    if abs(x_reach) > x_fm:
        # it strikes a nozzle within the step (inelastic): its speed jumps to zero there, which the
        # mean of two rates would smear over two steps, first order. It ends the step on the stop,
        # and the spool integrates the flapper's path, reaching the stop at the fraction theta.
        x_stop = x_fm if x_reach > 0.0 else -x_fm
        theta = (x_stop - x_f) / (x_reach - x_f)
        vs_stop = _spool_speed(x_stop, xs_p, pfm_i, spool_gain, spool_stiff, k_ff, c_s, a_s, inv_a_s, x_sm)
        x_s += dt * (0.5 * theta * vs1 + (1.0 - 0.5 * theta) * vs_stop)
        x_f, v_f = x_stop, 0.0
    else:
        x_f += half_dt * (v_f + vf_p)
        v_f += half_dt * (acc1 + acc2)
        if flush:
            if abs(v_f) < tiny:
                v_f = 0.0
            if abs(x_f) < tiny:
                x_f = 0.0
        x_f, v_f = _end_stop(x_f, v_f, x_fm)
        x_s += half_dt * (vs1 + vs2)
    x_s, _ = _end_stop(x_s, 0.0, x_sm)
    if constants[48] > 0.0:       # the row's PLANT column, in _derived's tuple
        # 2'. a plant option on: the general jack of §11.4, its chamber pressures by Newton's method
        x_j, v_j, stuck, q1, q2 = _jack_general(x_s_start, x_s, x_j, v_j, stuck, q1, q2, constants, flush)
        return x_f, v_f, x_s, x_j, v_j, stuck, q1, q2
    # 2. valve block (§2.5) and jack with four-case dry friction (§2.6), friction judged on the new spool
    a0 = gp2_den * x_s
    f_r = f_r0 + k_r * (x_j + quarter_dt * v_j)   # the load's mean over the step, less its v' part
    move = True
    d = 0.0
    if stuck:
        f0 = a_j * min(max(a0, -dp), dp) - f_r    # at rest, f_r is the load at x_j
        if abs(f0) <= f_sj:
            move = False          # case 1: friction balances every other force
        else:
            d = _sign(f0)         # case 2: breakaway
    else:
        d = _sign(v_j)            # case 3: keeps moving
    v_start = v_j
    if move:
        # trapezoidal rule, M (v' - v)/dt = (F(v) + F(v'))/2 - F_F, the valve of the start of the
        # step in F(v) and the new one in F(v'); F(v') is monotone and piecewise linear, so the
        # implicit equation is solved exactly on each branch of the valve
        p_start = a0_start - b0 * v_j
        if p_start > dp:
            p_start = dp
        elif p_start < -dp:
            p_start = -dp
        r = one_minus_h_c_j * v_j + h_a_j * p_start - two_h * (f_r + d * f_dj)
        v = (r + h_a_j * a0) * inv_lin
        v_hi = (r + h_a_j * dp) * inv_sat
        v_lo = (r - h_a_j * dp) * inv_sat
        if v_hi <= (a0 - dp) * inv_b0:
            v = v_hi
        elif v_lo >= (a0 + dp) * inv_b0:
            v = v_lo
        if _sign(v) != d:
            v = 0.0               # case 4: motion must stop; re-check statics next step
        v_j = v
    else:
        v_j = 0.0
    x_j, v_j = _end_stop(x_j + half_dt * (v_start + v_j), v_j, x_jm)
    return x_f, v_f, x_s, x_j, v_j, v_j == 0.0, q1, q2


# ---- the general jack of the plant options (docs/model.md §11.4) --------------------------------
# Its constants, in the tuple of _derived (48 on): PLANT, orifice, c1, c2 (chamber capacitance over
# dt, 0 incompressible), w_start, w_end, 1/v_S^2, 2 K_l, K_o, p_t^2, dP/2, GQ2, C_L, C_J, h = dt/2M,
# 1 + h C_J + h K_R dt/2, the chamber pressure bounds q_lo, q_hi, F_SJ - F_DJ, Stribeck on.

@numba.njit(cache=True, inline="always")
def _edge(k_open, dp, pt2):
    """Flow through one metering edge, K_o x sign(dp) sqrt|dp| with the laminar transition of
    §11.1 (exactly sqrt where |dp| >> p_t), and its derivative in dp; k_open = K_o x >= 0."""
    if k_open <= 0.0:
        return 0.0, 0.0
    s2 = dp * dp + pt2
    root = math.sqrt(math.sqrt(s2))
    return k_open * dp / root, k_open * (0.5 * dp * dp + pt2) / (s2 * root)


@numba.njit(cache=True, inline="always")
def _chamber_flows(x_s, q1, q2, c):
    """The valve's flow into chamber 1 and into chamber 2 at spool opening x_s and chamber
    pressures p_mid + q1, p_mid + q2, each with its derivative in its own pressure (§11.1): the
    metering edges' orifice flows, or the linear law, and the edges' laminar null leakage."""
    two_kl = c[55]
    if c[49] > 0.0:
        k_o, pt2, half_dp = c[56], c[57], c[58]
        k_plus = k_o * x_s if x_s > 0.0 else 0.0
        k_minus = -k_o * x_s if x_s < 0.0 else 0.0
        f_a, d_a = _edge(k_plus, half_dp - q1, pt2)     # supply -> chamber 1
        f_b, d_b = _edge(k_minus, half_dp + q1, pt2)    # chamber 1 -> return
        f_c, d_c = _edge(k_minus, half_dp - q2, pt2)    # supply -> chamber 2
        f_d, d_d = _edge(k_plus, half_dp + q2, pt2)     # chamber 2 -> return
        return f_a - f_b - two_kl * q1, -d_a - d_b - two_kl, f_c - f_d - two_kl * q2, -d_c - d_d - two_kl
    gq2 = c[59]
    return gq2 * x_s - two_kl * q1, -two_kl, -gq2 * x_s - two_kl * q2, -two_kl


@numba.njit(cache=True, inline="always")
def _sliding_friction(u, d, c):
    """The friction opposing a jack sliding at speed u in direction d (§11.3), and its derivative
    in u: Coulomb, plus the Stribeck term that takes it to breakaway as u falls to zero."""
    if c[67] > 0.0:
        e = (c[66] * math.exp(-u * u * c[54]))
        return d * (c[21] + e), -2.0 * d * u * c[54] * e
    return d * c[21], 0.0


@numba.njit(cache=True)
def _jack_solve(moving, v_start, v_fixed, d, q1s, q2s, n1s, n2s, f_r, p_start, ff_start, x_s, q1, q2, c):
    """The implicit step of the general jack (§11.4): the trapezoidal rule on the jack and on each
    chamber's continuity (or the incompressible balance at the end of the step), solved by
    Newton's method for the end velocity (moving) and both chamber pressures; a chamber past its
    bound is held there (an active set). v_fixed: the end velocity when not moving. Returns (v, q1, q2)."""
    a_j = c[18]
    c1, c2, w_s, w_e, c_l, c_j, h, sat, q_lo, q_hi = c[50], c[51], c[52], c[53], c[60], c[61], c[62], c[63], \
        c[64], c[65]
    tol_q = 1e-12 * c[58]
    v = v_start if moving else v_fixed
    held1, held2 = False, False
    bound1, bound2 = 0.0, 0.0
    for _ in range(3):                      # the unconstrained solve, then with the chambers held
        for _ in range(NEWTON_ITERATIONS):
            f1, d1, f2, d2 = _chamber_flows(x_s, q1, q2, c)
            leak = c_l * (q1 - q2)
            r1 = c1 * (q1 - q1s) - w_s * n1s - w_e * (f1 - a_j * v - leak)
            r2 = c2 * (q2 - q2s) - w_s * n2s - w_e * (f2 + a_j * v + leak)
            j11, j12, j1v = c1 - w_e * (d1 - c_l), -w_e * c_l, w_e * a_j
            j21, j22, j2v = -w_e * c_l, c2 - w_e * (d2 - c_l), -w_e * a_j
            if moving:
                ff, dff = _sliding_friction(v, d, c)
                # v (1 + h C_J + h K_R dt/2) - (1 - h C_J) V - h A (P_start + P_end) + 2 h f_r + h (Ff_start + Ff_end)
                rv = (v * sat - (1.0 - h * c_j) * v_start - h * a_j * (p_start + q1 - q2) + 2.0 * h * f_r
                      + h * (ff_start + ff))
                jvv = sat + h * dff
                # eliminate dv = (-rv + h A dq1 - h A dq2) / jvv
                g = h * a_j / jvv
                a11, a12, b1 = j11 + j1v * g, j12 - j1v * g, -r1 + j1v * rv / jvv
                a21, a22, b2 = j21 + j2v * g, j22 - j2v * g, -r2 + j2v * rv / jvv
            else:
                a11, a12, b1 = j11, j12, -r1
                a21, a22, b2 = j21, j22, -r2
            if held1:
                a11, a12, b1 = 1.0, 0.0, bound1 - q1
            if held2:
                a21, a22, b2 = 0.0, 1.0, bound2 - q2
            det = a11 * a22 - a12 * a21
            dq1 = (b1 * a22 - a12 * b2) / det
            dq2 = (a11 * b2 - a21 * b1) / det
            q1 += dq1
            q2 += dq2
            dv = 0.0
            if moving:
                dv = (-rv + h * a_j * (dq1 - dq2)) / jvv
                v += dv
            if abs(dq1) <= tol_q and abs(dq2) <= tol_q and abs(dv) <= 1e-15 + 1e-13 * abs(v):
                break
        again = False
        if not held1 and (q1 > q_hi or q1 < q_lo):
            held1, bound1, again = True, (q_hi if q1 > q_hi else q_lo), True
        if not held2 and (q2 > q_hi or q2 < q_lo):
            held2, bound2, again = True, (q_hi if q2 > q_hi else q_lo), True
        if not again:
            break
    return v, q1, q2


@numba.njit(cache=True)
def _jack_general(x_s_start, x_s, x_j, v_j, stuck, q1, q2, c, flush):
    """One step of the jack with the plant options of §11 (the four-case friction logic of §2.6,
    the valve and chambers of §11.1-§11.2, the friction of §11.3); returns x_j, v_j, stuck, q1, q2."""
    half_dt, a_j, f_sj, x_jm, c_l = c[7], c[18], c[20], c[29], c[60]
    f1, _, f2, _ = _chamber_flows(x_s_start, q1, q2, c)
    leak = c_l * (q1 - q2)
    n1s, n2s = f1 - a_j * v_j - leak, f2 + a_j * v_j + leak       # net inflows at the start
    q1s, q2s = q1, q2
    p_start = q1 - q2
    f_r = c[15] + c[16] * (x_j + c[17] * v_j)     # the load's mean over the step, less its v' part
    if stuck:
        # at rest over the step: the chambers with the jack held, then friction judged on the forces there
        _, q1, q2 = _jack_solve(False, 0.0, 0.0, 0.0, q1s, q2s, n1s, n2s, f_r, p_start, 0.0, x_s, q1, q2, c)
        f0 = a_j * (q1 - q2) - f_r
        if abs(f0) <= f_sj:
            return x_j, 0.0, True, q1, q2          # case 1: friction balances every other force
        d = _sign(f0)                              # case 2: breakaway, from the pressures at rest
        q1, q2 = q1s, q2s
    else:
        d = _sign(v_j)                             # case 3: keeps moving
    ff_start, _ = _sliding_friction(v_j, d, c)
    v, q1, q2 = _jack_solve(True, v_j, 0.0, d, q1s, q2s, n1s, n2s, f_r, p_start, ff_start, x_s, q1, q2, c)
    x_new = x_j + half_dt * (v_j + v)
    into_stop = (x_new > x_jm and v > 0.0) or (x_new < -x_jm and v < 0.0)
    if _sign(v) != d or into_stop:
        # case 4, motion must stop (or an end stop stops it): the chambers again with the jack at rest at the end
        v = 0.0
        _, q1, q2 = _jack_solve(False, v_j, 0.0, d, q1s, q2s, n1s, n2s, f_r, p_start, 0.0, x_s, q1s, q2s, c)
        x_new = x_j + half_dt * v_j
    if flush:
        if abs(q1) < 1e-200:
            q1 = 0.0
        if abs(q2) < 1e-200:
            q2 = 0.0
    x_j, v = _end_stop(x_new, v, x_jm)
    return x_j, v, v == 0.0, q1, q2


@numba.njit(cache=True, inline="always")
def _readings(x_s_start, x_s, x_j_start, x_j, r_j, rj_rate, r_s, rs_rate, constants):
    """The transducers' low-pass filters over one step (§2.7); a bandwidth of 0 is no filter."""
    if constants[30] > 0.0:
        r_j, rj_rate = _lag(r_j, rj_rate, x_j_start, x_j, constants, 32)
    if constants[31] > 0.0:
        r_s, rs_rate = _lag(r_s, rs_rate, x_s_start, x_s, constants, 40)
    return r_j, rj_rate, r_s, rs_rate


@numba.njit(cache=True, inline="always")
def _sample_spool_speed(x_f, x_s, pfm_i, spool_gain, spool_stiff, constants):
    """The spool speed recorded with a sample: dX_S/dt of the state at the sample instant."""
    return _spool_speed(x_f, x_s, pfm_i, spool_gain, spool_stiff, constants[9], constants[10], constants[11],
                        constants[12], constants[13])


@numba.njit(cache=True, inline="always")
def _near_flush(x_f, v_f, v_s):
    """A decaying state may reach the flush level within this sample (see FLUSH_WATCH)."""
    return abs(x_f) < FLUSH_WATCH or abs(v_f) < FLUSH_WATCH or abs(v_s) < FLUSH_WATCH


@numba.njit(cache=True)
def _derived(row):
    """The step's constants from one row of kernel_setup: the reciprocals and products out of the
    step loop, where divisions would sit on its critical path."""
    (gsa, cor_max, j_f, k_fe, k_fb, c_f, x_fm, a_s, c_s, k_ff, x_sm, gp2, gq2, c_l, dp, a_j, mass,
     c_j, f_sj, f_dj, x_jm, f_r0, k_r, dt) = (row[0], row[1], row[2], row[3], row[4], row[5], row[6],
                                              row[7], row[8], row[9], row[10], row[11], row[12], row[13],
                                              row[14], row[15], row[16], row[17], row[18], row[19],
                                              row[20], row[21], row[22], row[23])

    den = 1.0 + gp2 * c_l / gq2
    b0 = (gp2 / gq2) * a_j / den
    h = 0.5 * dt / mass
    # the terms in v' of the trapezoidal jack: damping, the load spring over the step, valve coupling
    sat = 1.0 + h * c_j + h * k_r * 0.5 * dt
    # the plant options (§11.4), from 48 on: the chambers' capacitance over dt (0: incompressible),
    # the weights of the start and end of the step in their continuity equations (trapezoidal,
    # or the end alone for the algebraic incompressible balance), the chamber pressure bounds
    # (the linear law's pressure limit, the orifice law's cavitation at zero absolute pressure)
    beta = row[44]
    c1 = row[45] / (beta * dt) if beta > 0.0 else 0.0
    c2 = row[46] / (beta * dt) if beta > 0.0 else 0.0
    w_start = 0.5 if beta > 0.0 else 0.0
    v_st = row[47]
    half_dp, p_mid = 0.5 * (row[51] - row[52]), 0.5 * (row[51] + row[52])
    orifice = row[43]
    q_lo, q_hi = (-p_mid, 1e300) if orifice > 0.0 else (-half_dp, half_dp)
    inv_vst2 = 1.0 / (v_st * v_st) if v_st > 0.0 else 0.0
    stribeck = 1.0 if v_st > 0.0 else 0.0
    return (gsa, cor_max, 1.0 / j_f, k_fe, k_fb, c_f, dt, 0.5 * dt, x_fm, k_ff, c_s, a_s, 1.0 / a_s, x_sm,
            gp2 / den, f_r0, k_r, 0.25 * dt, a_j, dp, f_sj, f_dj, 2.0 * h, h * a_j, 1.0 - h * c_j,
            1.0 / (sat + h * a_j * b0), 1.0 / sat, b0, 1.0 / b0, x_jm, row[24], row[25],
            row[26], row[27], row[28], row[29], row[30], row[31], row[32], row[33],
            row[34], row[35], row[36], row[37], row[38], row[39], row[40], row[41],
            row[42], orifice, c1, c2, w_start, 1.0 - w_start, inv_vst2,
            2.0 * row[48], row[49], row[50] * row[50], half_dp, gq2, c_l, c_j, h, sat, q_lo, q_hi,
            f_sj - f_dj, stribeck)


@numba.njit(cache=True)
def _spool_terms(row, gq1, gp1):
    """The massless spool's speed gain and flow-force stiffness, V_S = gain (X_F - stiffness X_S),
    for the pilot-stage gains of a case (scalars or one per case)."""
    a_s, c_s, k_ff = row[7], row[8], row[9]
    return gq1 / (a_s + gq1 * c_s / (gp1 * a_s)), k_ff / (gp1 * a_s)


@numba.njit(cache=True)
def _sample_input(i, k, x_j, command, jack_noise, current_noise, feedback_mode, a_fb, lsb):
    """What the controller reads over sample k of case i: (command, jack noise term, held
    feedback, current noise); see _integrate for the feedback modes."""
    x_com = command[i, k]
    n_j = jack_noise[i, k] if jack_noise.shape[1] == command.shape[1] else 0.0
    if feedback_mode == REPLAY:
        n_j -= a_fb * x_j
    held = a_fb * x_j + n_j
    if feedback_mode == SAMPLED and lsb > 0.0:
        held = lsb * np.rint(held / lsb)   # the mid-tread rounding of acquisition.quantise
    n_i = current_noise[i, k] if current_noise.shape[1] == command.shape[1] else 0.0
    return x_com, n_j, held, n_i


@numba.njit(cache=True, parallel=True)
def _integrate(state, gm, gq1, gp1, pfm, c, command, jack_noise, current_noise, steps_per_sample,
               out_jack, out_spool, out_spool_speed, feedback_mode, fb_gain, fb_lsb, out_feedback, out_spool_read):
    """Advance every case over command.shape[1] sensor samples of steps_per_sample steps each.

    c holds the rows of kernel_setup: one per case, or a single row for every case; their time
    step is the sensor period over steps_per_sample.
    Sample k records the state at the start of its interval, and the spool speed dX_S/dt of that
    state; the command and the sensor noise of sample k are held over that interval (the jack
    sensor noise also enters the controller). The jack transducer's reading r_j is the jack
    through its low-pass filter (the jack itself without one), the spool's r_s likewise (§2.7).
    The controller's jack feedback, by feedback_mode:
      ANALOG    fb(t) = a r_j(t) + n_k: the transducer signal, continuous (a = fb_gain per case);
      REPLAY    fb(t) = y_k + a (x_j(t) - x_j(t_k)): jack_noise holds a measured record y, and a
                (fb_gain) is the share of the jack's motion within a sample that the controller
                sees: 1 for an analog loop, 0 for a digital one that holds its reading (a monitor
                replaying the loop on its record);
      SAMPLED   fb_k = q(a r_j(t_k) + n_k), held over the sample: a digital loop on its ADC, with
                the quantisation step q = fb_lsb per case (0: none).
    out_feedback records the feedback at each sample start: what the transducer read; out_spool_read
    the spool transducer's filtered position.
    """
    n_cases, n_samples = command.shape
    per_case = c.shape[0] > 1
    for i in numba.prange(n_cases):
        row = c[i] if per_case else c[0]
        constants = _derived(row)
        dt = constants[6]
        x_f, v_f, x_s, x_j, v_j = state[i, 0], state[i, 1], state[i, 2], state[i, 3], state[i, 4]
        stuck = state[i, 5] > 0.5
        r_j, rj_rate, r_s, rs_rate = state[i, 6], state[i, 7], state[i, 8], state[i, 9]
        q1, q2 = state[i, 10], state[i, 11]
        jack_lag, spool_lag = constants[30] > 0.0, constants[31] > 0.0
        a_fb = fb_gain[i]
        lsb = fb_lsb[i]
        spool_gain, spool_stiff = _spool_terms(row, gq1[i], gp1[i])
        gm_i, pfm_i = gm[i], pfm[i]
        for k in range(n_samples):
            out_jack[i, k] = x_j
            out_spool[i, k] = x_s
            out_spool_read[i, k] = r_s if spool_lag else x_s
            v_s = _sample_spool_speed(x_f, x_s, pfm_i, spool_gain, spool_stiff, constants)
            out_spool_speed[i, k] = v_s
            x_com, n_j, held, n_i = _sample_input(i, k, r_j if jack_lag else x_j, command, jack_noise, current_noise,
                                                  feedback_mode, a_fb, lsb)
            out_feedback[i, k] = held
            flush = _near_flush(x_f, v_f, v_s)
            for _ in range(steps_per_sample):
                if feedback_mode == SAMPLED:
                    fb = fb_end = held
                elif jack_lag:
                    fb = a_fb * r_j + n_j
                    fb_end = fb + a_fb * dt * rj_rate
                else:
                    fb = a_fb * x_j + n_j
                    fb_end = fb + a_fb * dt * v_j
                x_s_start, x_j_start = x_s, x_j
                x_f, v_f, x_s, x_j, v_j, stuck, q1, q2 = _step(x_f, v_f, x_s, x_j, v_j, stuck, q1, q2, fb, fb_end,
                                                               x_com, n_i, gm_i, pfm_i, spool_gain, spool_stiff,
                                                               constants, flush)
                if jack_lag or spool_lag:
                    r_j, rj_rate, r_s, rs_rate = _readings(x_s_start, x_s, x_j_start, x_j, r_j, rj_rate, r_s,
                                                           rs_rate, constants)
        state[i, 0], state[i, 1], state[i, 2], state[i, 3], state[i, 4] = x_f, v_f, x_s, x_j, v_j
        state[i, 5] = 1.0 if stuck else 0.0
        state[i, 6], state[i, 7], state[i, 8], state[i, 9] = (r_j if jack_lag else x_j), rj_rate, \
            (r_s if spool_lag else x_s), rs_rate
        state[i, 10], state[i, 11] = q1, q2


@numba.njit(cache=True)
def _integrate_lockstep(state, gm, gq1, gp1, pfm, c, command, jack_noise, current_noise, steps_per_sample,
                        out_jack, out_spool, out_spool_speed, feedback_mode, fb_gain, fb_lsb, out_feedback,
                        out_spool_read):
    """_integrate for a few cases that share one row of constants, all advanced together step by
    step: each case's step is a long chain of dependent operations, and the processor overlaps
    the chains of independent cases (a finite-difference Jacobian's trajectories). The same
    operations per case as _integrate, so the same results to the bit."""
    n_cases, n_samples = command.shape
    constants = _derived(c[0])
    dt = constants[6]
    jack_lag, spool_lag = constants[30] > 0.0, constants[31] > 0.0
    x_f, v_f, x_s, x_j, v_j = (state[:, 0].copy(), state[:, 1].copy(), state[:, 2].copy(), state[:, 3].copy(),
                               state[:, 4].copy())
    stuck = state[:, 5] > 0.5
    r_j, rj_rate, r_s, rs_rate = state[:, 6].copy(), state[:, 7].copy(), state[:, 8].copy(), state[:, 9].copy()
    q1, q2 = state[:, 10].copy(), state[:, 11].copy()
    v_s = np.zeros(n_cases)
    a_fb = fb_gain.copy()
    spool_gain, spool_stiff = _spool_terms(c[0], gq1, gp1)
    x_com, n_j, held, n_i = np.empty(n_cases), np.empty(n_cases), np.empty(n_cases), np.empty(n_cases)
    for k in range(n_samples):
        for i in range(n_cases):
            out_jack[i, k] = x_j[i]
            out_spool[i, k] = x_s[i]
            out_spool_read[i, k] = r_s[i] if spool_lag else x_s[i]
            v_s[i] = _sample_spool_speed(x_f[i], x_s[i], pfm[i], spool_gain[i], spool_stiff[i], constants)
            out_spool_speed[i, k] = v_s[i]
            x_com[i], n_j[i], held[i], n_i[i] = _sample_input(i, k, r_j[i] if jack_lag else x_j[i], command,
                                                              jack_noise, current_noise, feedback_mode, a_fb[i],
                                                              fb_lsb[i])
            out_feedback[i, k] = held[i]
        flush = False
        for i in range(n_cases):
            flush = flush or _near_flush(x_f[i], v_f[i], v_s[i])
        for _ in range(steps_per_sample):
            for i in range(n_cases):
                if feedback_mode == SAMPLED:
                    fb = fb_end = held[i]
                elif jack_lag:
                    fb = a_fb[i] * r_j[i] + n_j[i]
                    fb_end = fb + a_fb[i] * dt * rj_rate[i]
                else:
                    fb = a_fb[i] * x_j[i] + n_j[i]
                    fb_end = fb + a_fb[i] * dt * v_j[i]
                x_s_start, x_j_start = x_s[i], x_j[i]
                x_f[i], v_f[i], x_s[i], x_j[i], v_j[i], stuck[i], q1[i], q2[i] = _step(
                    x_f[i], v_f[i], x_s[i], x_j[i], v_j[i], stuck[i], q1[i], q2[i], fb, fb_end, x_com[i], n_i[i],
                    gm[i], pfm[i], spool_gain[i], spool_stiff[i], constants, flush)
                if jack_lag or spool_lag:
                    r_j[i], rj_rate[i], r_s[i], rs_rate[i] = _readings(x_s_start, x_s[i], x_j_start, x_j[i], r_j[i],
                                                                       rj_rate[i], r_s[i], rs_rate[i], constants)
    state[:, 0], state[:, 1], state[:, 2], state[:, 3], state[:, 4] = x_f, v_f, x_s, x_j, v_j
    state[:, 5] = np.where(stuck, 1.0, 0.0)
    state[:, 6] = r_j if jack_lag else x_j
    state[:, 7] = rj_rate
    state[:, 8] = r_s if spool_lag else x_s
    state[:, 9] = rs_rate
    state[:, 10], state[:, 11] = q1, q2


# One actuator gains nothing from threads and pays their wake-up on every block, which under load
# cost 20x: the same source compiled without parallel=True (prange then runs as range). It gets
# its own name, else numba's on-disk cache would hand one variant's machine code to the other.
_integrate_serial = numba.njit(cache=True)(types.FunctionType(
    _integrate.py_func.__code__.replace(co_name="_integrate_serial", co_qualname="_integrate_serial"),
    _integrate.py_func.__globals__, "_integrate_serial"))
PARALLEL_FROM_CASES = 8


def interpreted_kernel():
    """_integrate run by CPython, its helpers too: the baseline the benchmark compares with."""
    scope = dict(_integrate.py_func.__globals__)
    for helper in (_step, _end_stop, _flapper_acceleration, _spool_speed, _sample_spool_speed, _near_flush, _derived,
                   _spool_terms, _sample_input, _sign, _lag, _readings, _jack_general, _jack_solve, _chamber_flows,
                   _edge, _sliding_friction):
        scope[helper.py_func.__name__] = helper.py_func
    return types.FunctionType(_integrate.py_func.__code__, scope, "_integrate_interpreted")


def advance(state, params: EhaParameters, gains, command_m, sensor_rate_hz, jack_noise_m=None,
            current_noise_a=None, jack_feedback_m=None, constants=None, sampled_feedback: bool = False,
            feedback_gain=1.0, feedback_lsb_m=0.0, return_feedback: bool = False, return_spool_reading: bool = False):
    """Integrate `state` (n_cases, N_STATES) in place over the command samples (n_cases, n_samples).

    gains is (GM, GQ1, GP1, P_FM) per case from faulted_gains. Returns the noise-free jack and
    spool positions and the spool speed at the start of every sample interval; with
    return_feedback also the jack signal the controller read at each sample start (the transducer,
    after its low-pass filter), and with return_spool_reading the spool transducer's filtered
    position, in that order.
    The kernel runs at the time step of time_grid(params, sensor_rate_hz).
    constants: rows of kernel_setup at this rate, one per case, when the cases differ in their
    physical parameters (they share the time step of params); None uses params for every case.
    jack_feedback_m, instead of jack_noise_m: a measured jack record the controller closes its loop
    on, as the real controller did when the record was made (the model-based monitor's replay);
    feedback_gain is then the share of the jack's motion within a sample that the loop sees (1:
    analog, 0: a digital loop holding its reading; sampled_feedback says 0).
    Without a record, sampled_feedback is a digital loop, which reads its jack transducer once per
    sample through an ADC of step feedback_lsb_m and holds it; feedback_gain scales the transducer
    (a gain error; 0 for a stuck one). Both are per case or scalar.
    """
    if jack_feedback_m is not None:
        if jack_noise_m is not None:
            raise ValueError("give jack_noise_m or jack_feedback_m, not both")
        jack_noise_m = jack_feedback_m
        feedback_lsb_m = 0.0
        if sampled_feedback:
            feedback_gain = 0.0
        mode = REPLAY
    else:
        mode = SAMPLED if sampled_feedback else ANALOG
    command_m = np.ascontiguousarray(command_m, dtype=float)
    n_cases, n_samples = command_m.shape
    empty = np.zeros((n_cases, 0))
    jack_noise = empty if jack_noise_m is None else np.ascontiguousarray(jack_noise_m, dtype=float)
    current_noise = empty if current_noise_a is None else np.ascontiguousarray(current_noise_a, dtype=float)
    gm, gq1, gp1, pfm = (np.ascontiguousarray(np.broadcast_to(g, (n_cases,)), dtype=float) for g in gains)
    jack, spool, spool_speed, feedback, spool_read = (np.empty((n_cases, n_samples)) for _ in range(5))
    steps, dt = time_grid(params, sensor_rate_hz)
    if constants is None:
        constants = _constants(dt, params)
    elif constants.shape[0] not in (1, n_cases) or np.any(constants[:, TIME_STEP] != dt):
        raise ValueError("constants must be one row, or one row per case, of kernel_setup at this sensor rate")
    if n_cases >= PARALLEL_FROM_CASES:
        kernel = _integrate
    elif n_cases > 1 and constants.shape[0] == 1:
        kernel = _integrate_lockstep
    else:
        kernel = _integrate_serial
    fb_gain, fb_lsb = (np.ascontiguousarray(np.broadcast_to(np.asarray(v, dtype=float), (n_cases,)))
                       for v in (feedback_gain, feedback_lsb_m))
    kernel(state, gm, gq1, gp1, pfm, np.ascontiguousarray(constants, dtype=float), command_m, jack_noise,
           current_noise, steps, jack, spool, spool_speed, mode, fb_gain, fb_lsb, feedback, spool_read)
    out = (jack, spool, spool_speed)
    if return_feedback:
        out += (feedback,)
    if return_spool_reading:
        out += (spool_read,)
    return out


_NO_NOISE = np.zeros((1, 0))
_UNIT_GAIN, _NO_STEP = np.ones(1), np.zeros(1)


def integrate_one(state, gains, constants, command, steps, jack_noise=None, adc_step_m: float = 0.0):
    """advance() for one actuator with its gains, and its constants and steps per sample from
    kernel_setup, precomputed: the simulator node's hot path, which pays no validation or set-up
    per block. adc_step_m > 0: a digital loop on an ADC of that step (SAMPLED); returns (jack,
    spool, spool speed, jack reading, spool reading)."""
    n = command.shape[1]
    jack, spool, spool_speed, feedback, spool_read = (np.empty((1, n)) for _ in range(5))
    digital = adc_step_m > 0.0
    _integrate_serial(state, gains[0], gains[1], gains[2], gains[3], constants, command,
                      _NO_NOISE if jack_noise is None else jack_noise, _NO_NOISE, steps, jack, spool,
                      spool_speed, SAMPLED if digital else ANALOG, _UNIT_GAIN,
                      np.full(1, adc_step_m) if digital else _NO_STEP, feedback, spool_read)
    return jack, spool, spool_speed, feedback, spool_read


_warm = False


def warm_up() -> None:
    """Load (or compile) the one-actuator kernel now, not inside the first real-time block."""
    global _warm
    if not _warm:
        p = EhaParameters()
        gains = tuple(np.ones(1) for _ in range(4))
        constants, steps = kernel_setup(p, 1.0 / p.time_step_s)
        integrate_one(initial_state(1), gains, constants, np.zeros((1, 1)), steps)
        integrate_one(initial_state(1), gains, constants, np.zeros((1, 1)), steps, adc_step_m=1e-6)
        _warm = True


def replay(state, gains, constants, command, steps, jack_record, intra_sample=1.0, readings: bool = False):
    """advance() with jack_feedback_m, its set-up precomputed: a monitor replays each window
    through the model several times.

    command and jack_record are (n_cases, n_samples) float arrays, C-contiguous; gains one
    array per gain of n_cases; constants and steps from kernel_setup, one row for every case or
    one per case (sharing the time step; the cases then run one after another, since the
    lockstep kernel's speed rests on one row's constants); intra_sample (per case or
    scalar) the share of the jack's motion within a sample that the loop sees (1 analog, 0 a
    digital loop). Returns (jack, spool) positions, and with readings also the spool
    transducer's reading (its low-pass of the constants)."""
    n_cases, n = command.shape
    jack, spool, spool_speed, feedback, spool_read = (np.empty((n_cases, n)) for _ in range(5))
    share = np.ascontiguousarray(np.broadcast_to(np.asarray(intra_sample, dtype=float), (n_cases,)))
    kernel = (_integrate if n_cases >= PARALLEL_FROM_CASES else
              _integrate_lockstep if n_cases > 1 and constants.shape[0] == 1 else _integrate_serial)
    kernel(state, gains[0], gains[1], gains[2], gains[3], constants, command, jack_record, _NO_NOISE,
           steps, jack, spool, spool_speed, REPLAY, share, np.zeros(n_cases), feedback, spool_read)
    return (jack, spool, spool_read) if readings else (jack, spool)
