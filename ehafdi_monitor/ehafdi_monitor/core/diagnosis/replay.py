"""A window replayed through the EHA model on its measured jack: which samples the model predicts,
the kernel's set-up, the transducers' lag on the model's output, and the spool's answer to an
error in the jack reading that the loop closed on."""

from __future__ import annotations

import functools

import numba
import numpy as np

from ehafdi_monitor.core.diagnosis.unit import bandwidth_hz
from ehafdi_physics import model
from ehafdi_physics.faults import fault_laws
from ehafdi_physics.parameters import EhaParameters

SENSITIVITY_STEP_M = 1e-6    # a jack reading this much off: small against the noise, large against rounding
LAG_FLOOR_S = 1e-7           # a transducer lag below this is none (0.1 us: 1/1000 of a sample)
RESPONSE_S = 0.012           # the spool's answer to one jack reading has died away after this (9 time constants)


def plateau_m(params: EhaParameters, gains) -> np.ndarray:
    """Spool position with the current saturated and the flapper re-centred (massless spool:
    the flow-force stiffness K_ff moves the flapper off centre by K_ff*X_S/(GP1*A_S))."""
    gm, _, gp1, _ = gains
    stiffness = params.feedback_wire_gain_nm_per_m + (params.effective_flapper_stiffness
                                                      * params.spool_flow_force_n_per_m
                                                      / (gp1 * params.spool_area_m2))
    return gm * params.max_current_a / stiffness


def servovalve_time_constant_s(params: EhaParameters, clogging: float, law: str) -> float:
    """A_S*K_FE/(GQ1*K_FB): the spool's approach to its plateau."""
    gq1 = fault_laws(params, clogging, 0.0, law)[1]
    return float(params.spool_area_m2 * params.effective_flapper_stiffness
                 / (gq1 * params.feedback_wire_gain_nm_per_m))


def saturated_samples(jack_m, step_from_m: float, step_m: float, params: EhaParameters,
                      margin_m: float, first: int = 0) -> int:
    """Number of samples from `first` on while the controller's current is surely saturated: the
    jack error exceeds Cor_max/GSA plus the margin (judged on a 5-sample mean, so one noisy
    sample does not end it early)."""
    jack = np.asarray(jack_m[first:], dtype=float)
    if jack.size < 5:
        return 0
    mean = np.convolve(jack, np.ones(5) / 5, mode="valid")
    error = (step_from_m + step_m - mean) * np.sign(step_m)
    limit = params.max_current_a / params.amplifier_gain_a_per_m + margin_m
    below = np.flatnonzero(error < limit)
    return int(below[0]) if below.size else int(mean.size)


@functools.lru_cache(maxsize=64)
def replay_setup(params: EhaParameters, rate_hz: float):
    """The kernel's row of constants and its steps per sample, for these physics at this rate."""
    return model.kernel_setup(params, rate_hz)


# ---- the transducers' lag on the model's samples --------------------------------------------

@numba.njit(cache=True)
def _lagged(x, c):
    out = np.empty_like(x)
    y, rate = x[0], 0.0          # the reading settled on the first sample
    out[0] = y
    for k in range(1, x.size):
        u0, u1 = x[k - 1], x[k]
        y, rate = (c[0] * y + c[1] * rate + c[4] * u0 + c[6] * u1,
                   c[2] * y + c[3] * rate + c[5] * u0 + c[7] * u1)
        out[k] = y
    return out


def sensor_lag(x, lag_s: float, period_s: float) -> np.ndarray:
    """The samples x (a row, or rows) as a transducer with that group delay reads them, its
    input taken as linear between samples (model.lag_update); lag_s 0: unchanged. The reading
    starts settled on the first sample (the record starts at rest).

    Below LAG_FLOOR_S, and for a negative lag_s, the first-order continuation through zero,
    x - lag_s dx/dt, which the low-pass joins smoothly: an estimator of a lag near none then stays
    unbiased instead of piling up on the bound."""
    x = np.asarray(x, dtype=float)
    if not lag_s > LAG_FLOOR_S:
        return x - lag_s * np.gradient(x, period_s, axis=-1) if lag_s != 0.0 else x
    c = np.array(model.lag_update(bandwidth_hz(round(float(lag_s), 12)), float(period_s)))
    if x.ndim == 1:
        return _lagged(np.ascontiguousarray(x), c)
    return np.stack([_lagged(np.ascontiguousarray(row), c) for row in x])


# ---- the spool's answer to the jack reading ----------------------------------------------------

@functools.lru_cache(maxsize=32)
def rest_response(params: EhaParameters, rate_hz: float, intra_sample: float = 1.0) -> np.ndarray:
    """h[k]: the spool's answer, k samples later, to a jack reading 1 m off at rest (dimensionless),
    for a healthy unit of these physics; the first stage is linear there, so the answer to any
    small reading error e is the convolution of e with h."""
    return _rest_answers(params, rate_hz, intra_sample)[0]


@functools.lru_cache(maxsize=32)
def _rest_answers(params: EhaParameters, rate_hz: float, intra_sample: float) -> tuple:
    n = int(round(RESPONSE_S * rate_hz))
    constants, steps = replay_setup(params, rate_hz)
    record = np.zeros((2, n))
    record[1, 0] = SENSITIVITY_STEP_M
    gains = tuple(np.full(2, g) for g in fault_laws(params, 0.0, 0.0))
    jack, spool = model.replay(model.initial_state(2, 0.0), gains, constants, np.zeros((2, n)), steps, record,
                               intra_sample)
    return (spool[1] - spool[0]) / SENSITIVITY_STEP_M, (jack[1] - jack[0]) / SENSITIVITY_STEP_M


ANSWER_ROWS = 16            # replays of a window on readings drawn about its record
ANSWER_SEED = 20171226      # the same draws for every window: a window's answer is reproducible


def jack_answer_variance(physics: EhaParameters, gains, command, feedback, n_pre: int, state_offsets,
                         intra_sample: float, rate_hz: float, reading_error_m: float) -> np.ndarray:
    """Per sample, the variance of the replayed jack over loop readings that differ from the
    record by white noise of reading_error_m. The replay does not close on its own jack, so the
    jack integrates its answer to each reading once it moves (at rest the friction holds it):
    a random walk along the window, which a replay of drawn readings measures as it is."""
    rng = np.random.default_rng(ANSWER_SEED)
    feedback = np.asarray(feedback, dtype=float)
    rows = feedback[None] + reading_error_m * rng.standard_normal((ANSWER_ROWS, feedback.size))
    jack, _ = replay_rows(physics, gains, command, np.vstack([feedback[None], rows]), n_pre, state_offsets,
                          intra_sample, rate_hz)
    return np.mean((jack[1:] - jack[0]) ** 2, axis=0)


def reading_error_variance(response: np.ndarray, open_inputs: np.ndarray) -> np.ndarray:
    """Per sample, sum over the earlier samples k whose reading steers the spool (open_inputs[k]:
    the current not saturated) of h[i - k]^2: the spool variance per unit of reading-error variance."""
    energy = np.convolve(np.asarray(open_inputs, dtype=float), response ** 2)[:open_inputs.size]
    return energy


def lost_feedback_sensitivity(params: EhaParameters, gains, command, jack_replay, lost, rate_hz: float,
                              intra_sample: float, lag_s: float = 0.0) -> np.ndarray | None:
    """Per spool reading, the sum over the lost jack samples k of (d reading / d jack_k)^2, or
    None when no jack sample was lost. The real loop read the jack with its noise; the replay fills
    a lost sample in, and the spool answers the difference through the servovalve (not while the
    current saturates). One perturbed replay per lost sample and the unperturbed one, in one batch."""
    lost = np.flatnonzero(lost)
    if lost.size == 0:
        return None
    feedback = np.repeat(np.asarray(jack_replay, dtype=float)[None], lost.size + 1, axis=0)
    feedback[np.arange(1, lost.size + 1), lost] += SENSITIVITY_STEP_M
    m, n = feedback.shape
    constants, steps = replay_setup(params, rate_hz)
    _, spool = model.replay(model.initial_state(m, float(jack_replay[0])),
                            tuple(np.full(m, float(np.ravel(g)[0])) for g in gains), constants,
                            np.ascontiguousarray(np.broadcast_to(command, (m, n))), steps, feedback, intra_sample)
    answers = sensor_lag(spool[1:] - spool[0], lag_s, 1.0 / rate_hz) / SENSITIVITY_STEP_M
    return np.sum(answers ** 2, axis=0)


def replay_rows(physics: EhaParameters, gains, command, feedback, n_pre: int, state_offsets, intra_sample: float,
                rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Replays of a window from rest, one per row of feedback (rows, n), in one kernel call: (jack,
    spool reading) rows. The loop closes on the row, the step-instant state is moved by
    state_offsets (spool, flapper), and the reading is the spool through the physics' transducer
    low-pass."""
    constants, steps = replay_setup(physics, rate_hz)
    return _replay(constants, steps, gains, command, np.ascontiguousarray(feedback, dtype=float), n_pre,
                   state_offsets, intra_sample)


def replay_variants(variants, gains, command, feedback, n_pre: int, state_offsets,
                    rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """replay_rows of one feedback record under several (physics, intra_sample) variants, in one
    kernel call with a row of constants each: (jack, spool reading) rows, one per variant. The
    variants must share their time step (a late fit's finite differences do)."""
    setups = [replay_setup(physics, rate_hz) for physics, _ in variants]
    steps = setups[0][1]
    if any(s != steps for _, s in setups):
        raise ValueError("the variants of a replay must share their time step")
    constants = np.vstack([c for c, _ in setups])
    feedback = np.ascontiguousarray(np.broadcast_to(np.asarray(feedback, dtype=float),
                                                    (len(variants), np.size(feedback))))
    return _replay(constants, steps, gains, command, feedback, n_pre, state_offsets,
                   np.array([share for _, share in variants], dtype=float))


def _replay(constants, steps, gains, command, feedback, n_pre: int, state_offsets, intra_sample):
    """One window replayed from rest on rows of feedback with these kernel constants (one row or one per row)."""
    m = feedback.shape[0]
    gains = tuple(np.broadcast_to(np.atleast_1d(np.asarray(g, dtype=float)), (m,)).copy() for g in gains)
    command = np.ascontiguousarray(np.broadcast_to(np.asarray(command, dtype=float), feedback.shape))
    state = model.initial_state(m, float(feedback[0, 0]))
    if not any(state_offsets):
        jack, _, reading = model.replay(state, gains, constants, command, steps, feedback, intra_sample,
                                        readings=True)
        return jack, reading
    j1, _, r1 = model.replay(state, gains, constants, np.ascontiguousarray(command[:, :n_pre]), steps,
                             np.ascontiguousarray(feedback[:, :n_pre]), intra_sample, readings=True)
    state[:, model.SPOOL] += state_offsets[0]
    state[:, model.FLAPPER] += state_offsets[1]
    j2, _, r2 = model.replay(state, gains, constants, np.ascontiguousarray(command[:, n_pre:]), steps,
                             np.ascontiguousarray(feedback[:, n_pre:]), intra_sample, readings=True)
    return np.hstack([j1, j2]), np.hstack([r1, r2])
