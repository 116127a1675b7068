"""Step tests of the EHA: batches of fault cases simulated at once, and one actuator in real time."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Mapping

import numpy as np

from ehafdi_physics import model
from ehafdi_physics.faults import faulted_gains
from ehafdi_physics.parameters import (
    PHYSICAL_CHANGES,
    EhaParameters,
    ParameterError,
    changed_parameters,
    check_change,
    full_scale_m,
)

STEP_M = 0.01            # the paper's test input: a 0.01 m step of commanded jack position
WINDOW_S = 0.2           # response window after the step (docs/model.md §4, T_sim)
SENSOR_RATE_HZ = 10_000.0
# The plant of the evaluations (ehafdi-eval --cases, ehafdi-simulate --record), integrated four
# times finer than the monitor's model (within 0.005 um of the continuous solution), so that the
# monitor never diagnoses its own discretisation.
PLANT_TIME_STEP_S = 2.5e-6


@dataclass(frozen=True)
class StepResponses:
    """Sampled step responses of n cases; t = 0 is the step instant."""

    t_s: np.ndarray              # (n_samples,)
    command_m: np.ndarray        # (n_cases, n_samples)
    jack_m: np.ndarray           # measured jack position, with sensor noise
    spool_m: np.ndarray          # measured spool position, with sensor noise
    jack_true_m: np.ndarray      # noise-free states, for physics checks
    spool_true_m: np.ndarray
    spool_speed_m_s: np.ndarray  # dX_S/dt of the model state at each sample instant
    jack_noise_m: np.ndarray | None = None    # the white transducer noise (also in the loop)
    spool_noise_m: np.ndarray | None = None


def per_case(name, value, n_cases):
    array = np.broadcast_to(np.asarray(value, dtype=float), (n_cases,))
    if not np.all(np.isfinite(array)) or np.any(array < 0):
        raise ParameterError(f"{name} must be finite and >= 0, got {value!r}")
    return array


def sensor_noise(seed, n_samples: int, jack_sigma_m: float, spool_sigma_m: float, current_sigma_a: float = 0.0):
    """White Gaussian sensor noise of one case, drawn per sensor sample from its own seed."""
    rng = np.random.default_rng(seed)
    return (jack_sigma_m * rng.standard_normal(n_samples), spool_sigma_m * rng.standard_normal(n_samples),
            current_sigma_a * rng.standard_normal(n_samples))


def case_parameters(params: EhaParameters, changes: Mapping | None, n_cases: int):
    """The distinct parameter sets of n cases and the index of each case's set.

    changes: {name of PHYSICAL_CHANGES: scalar or one value per case}. Each distinct combination
    is built once by changed_parameters, so a CSV of mixed cases costs a few parameter sets.
    """
    if not changes:
        return [params], np.zeros(n_cases, dtype=np.int64)
    names = sorted(changes)
    columns = []
    for name in names:
        value = changes[name]
        spec = PHYSICAL_CHANGES.get(name)
        if spec is not None and (spec.choices or spec.switch):     # by name, or true/false: as numbers
            value = np.vectorize(lambda v, name=name: check_change(name, v), otypes=[float])(
                np.asarray(value, dtype=object))
        try:
            column = np.broadcast_to(np.asarray(value, dtype=float), (n_cases,))
        except ValueError:
            raise ParameterError(f"{name}: one value, or one per case ({n_cases}), expected") from None
        columns.append(column)
    table = np.column_stack(columns)
    bad = ~np.isfinite(table)
    if np.any(bad):
        row, col = np.argwhere(bad)[0]
        check_change(names[col], table[row, col])     # raises, naming the change
    distinct, which = np.unique(table, axis=0, return_inverse=True)
    sets = [changed_parameters(params, **dict(zip(names, row))) for row in distinct]
    return sets, which.reshape(n_cases)


def simulate_step_tests(clogging, gain_loss, *, params: EhaParameters | None = None, step_m: float = STEP_M,
                        duration_s: float = WINDOW_S, sensor_rate_hz: float = SENSOR_RATE_HZ,
                        noise_jack_m=0.0, noise_spool_m=0.0, noise_current_a=0.0, seed=0,
                        start_m: float = 0.0, rest_s: float = 0.0,
                        clogging_law: str = "physical", changes: Mapping | None = None,
                        jack_adc_bits=0, separate_jack_channel=False, noise_monitor_jack_m=None) -> StepResponses:
    """Simulate one step test per case (arrays of fault fractions), from rest at start_m.

    rest_s of samples at rest precede the step (negative t_s), as a streaming record has them.
    jack_adc_bits (scalar or per case; 0 = none): the jack transducer is read through an ADC of
    that many bits over its full scale, and then the loop is digital: the controller samples that
    reading once per sample and holds it (docs/disturbances.md), and jack_m is that reading.
    The transducers' low-pass filters are those of params (jack_sensor_bandwidth_hz and
    spool_sensor_bandwidth_hz, or the changes of the same names); the loop closes on the filtered
    jack reading. separate_jack_channel (scalar or per case): jack_m is a channel of its own on
    the same filtered transducer, with white noise of noise_monitor_jack_m (default the loop's
    noise_jack_m) independent of the noise the loop read.

    Noise sigmas and seeds may be scalars or one value per case; each case draws its noise from
    its own seed, so a case gives the same response whatever batch it is simulated in.
    changes: physical changes of PHYSICAL_CHANGES applied to params, scalars or one value per
    case, e.g. {"leakage_factor": [1, 100], "load_n": 5000.0}.
    """
    params = params or EhaParameters()
    clogging = np.atleast_1d(np.asarray(clogging, dtype=float))
    gain_loss = np.atleast_1d(np.asarray(gain_loss, dtype=float))
    clogging, gain_loss = np.broadcast_arrays(clogging, gain_loss)
    for name, value in (changes or {}).items():     # a change given per case also sets the cases
        try:
            shape = np.broadcast_shapes(clogging.shape, np.shape(value))
        except ValueError:
            raise ParameterError(f"{name}: one value, or one per case ({clogging.size}), expected") from None
        clogging, gain_loss = np.broadcast_to(clogging, shape), np.broadcast_to(gain_loss, shape)
    clogging, gain_loss = clogging.ravel(), gain_loss.ravel()
    n_cases = clogging.size
    sets, which = case_parameters(params, changes, n_cases)
    constants = None
    if len(sets) == 1:
        params = sets[0]
        gains = faulted_gains(params, clogging, gain_loss, clogging_law)
    else:
        gains = tuple(np.empty(n_cases) for _ in range(4))
        for k, case_params in enumerate(sets):
            mine = which == k
            for column, values in zip(gains, faulted_gains(case_params, clogging[mine], gain_loss[mine],
                                                           clogging_law)):
                column[mine] = values
        constants = model.kernel_setup(sets, sensor_rate_hz)[0][which]
        params = sets[0]     # the time step, which every set shares
    if not np.isfinite(step_m) or not np.isfinite(start_m):
        raise ParameterError("step_m and start_m must be finite")
    if not np.isfinite(duration_s) or duration_s <= 0:
        raise ParameterError(f"duration_s must be positive, got {duration_s!r}")
    if not np.isfinite(rest_s) or rest_s < 0:
        raise ParameterError(f"rest_s must be >= 0, got {rest_s!r}")
    n_rest = int(round(rest_s * sensor_rate_hz))
    n_samples = n_rest + int(round(duration_s * sensor_rate_hz)) + 1
    sigma_j = per_case("noise_jack_m", noise_jack_m, n_cases)
    sigma_s = per_case("noise_spool_m", noise_spool_m, n_cases)
    sigma_i = per_case("noise_current_a", noise_current_a, n_cases)
    seeds = np.broadcast_to(np.asarray(seed), (n_cases,))

    jack_noise = np.zeros((n_cases, n_samples))
    spool_noise = np.zeros((n_cases, n_samples))
    current_noise = np.zeros((n_cases, n_samples)) if np.any(sigma_i > 0) else None
    for i in np.flatnonzero((sigma_j > 0) | (sigma_s > 0) | (sigma_i > 0)):
        noise = sensor_noise(int(seeds[i]), n_samples, sigma_j[i], sigma_s[i], sigma_i[i])
        jack_noise[i], spool_noise[i] = noise[0], noise[1]
        if current_noise is not None:
            current_noise[i] = noise[2]

    command = np.full((n_cases, n_samples), start_m + step_m)
    command[:, :n_rest] = start_m
    state = model.initial_state(n_cases, start_m)
    bits = np.broadcast_to(np.asarray(jack_adc_bits), (n_cases,)).astype(np.int64)
    digital = bits > 0
    jack, spool, spool_speed, loop_reading, spool_reading = (np.empty((n_cases, n_samples)) for _ in range(5))
    step = np.where(digital, 2.0 * full_scale_m(params, "jack") / 2.0 ** bits, 0.0)
    for group in (digital, ~digital):      # the kernel runs one loop type per call
        if not group.any():
            continue
        rows = np.flatnonzero(group) if not group.all() else slice(None)
        sub = state[rows]
        out = model.advance(sub, params, tuple(np.broadcast_to(g, (n_cases,))[rows] for g in gains),
                            command[rows], sensor_rate_hz, jack_noise[rows],
                            None if current_noise is None else current_noise[rows],
                            constants=None if constants is None else constants[rows],
                            sampled_feedback=bool(digital[rows][0]), feedback_lsb_m=step[rows],
                            return_feedback=True, return_spool_reading=True)
        jack[rows], spool[rows], spool_speed[rows], loop_reading[rows], spool_reading[rows] = out
        state[rows] = sub
    # The monitor records the loop's own reading, or a channel of its own on the same transducer:
    # its noise is then independent of the loop's (and the reading that closed the loop unknown).
    separate = np.broadcast_to(np.asarray(separate_jack_channel, dtype=bool), (n_cases,))
    measured_jack = loop_reading
    if separate.any():
        sigma_m = per_case("noise_monitor_jack_m", sigma_j if noise_monitor_jack_m is None else noise_monitor_jack_m,
                           n_cases)
        measured_jack = loop_reading.copy()
        for i in np.flatnonzero(separate):
            own = np.random.default_rng([int(seeds[i]), 1]).standard_normal(n_samples)
            measured_jack[i] = loop_reading[i] - jack_noise[i] + sigma_m[i] * own
    return StepResponses(t_s=(np.arange(n_samples) - n_rest) / sensor_rate_hz, command_m=command,
                         jack_m=measured_jack, spool_m=spool_reading + spool_noise, jack_true_m=jack,
                         spool_true_m=spool, spool_speed_m_s=spool_speed,
                         # what the acquisition adds to the true positions: the readings' deviations
                         jack_noise_m=measured_jack - jack, spool_noise_m=spool_reading + spool_noise - spool)


def with_time_step(params: EhaParameters, time_step_s: float) -> EhaParameters:
    """The same actuator integrated with another largest step (convergence checks)."""
    return replace(params, time_step_s=time_step_s)
