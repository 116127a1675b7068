"""The fit of an operational window: the unit's model flying the window's own command, the loop
closed on the recorded jack, fitted to the recorded spool for both damages.

Nothing in the fit needs a step. The replay reproduces the spool's answer to the command and to
the jack the loop read; clogging slows the pilot stage (its phase at the command's higher
frequencies), gain loss scales the torque motor (the spool's amplitude while the current does not
saturate, which it shares with the servo-amplifier gain and the feedback wire).

The unit's other unknowns (feedback wire, amplifier gain, the transducers' lags) are held at what
the monitor knows of them, and their uncertainty is carried into the damages' covariance through
the model's sensitivity to each (one replay each): before commissioning that is the tolerance
table, after it the baseline. The window's own part of the covariance is a heteroskedasticity-
and autocorrelation-consistent (Newey-West) estimate from the residual, so that a jack record
that is not the loop's own reading, whose answer the spool carries correlated over a few
milliseconds, widens the interval instead of biasing it.

The Gauss-Newton iterations and the sensitivities run on the information's coarser grid; the
last step is taken from a replay on the model's own grid, so the estimate and the residual are
the model's, and only the direction and size of the steps come from the coarse grid.

Each fit also keeps its evidence about the unit: the normal equations of the residual at the
baseline over the damages and the held unknowns. After commissioning, the first healthy
operational windows add it to the baseline (core.diagnosis.commissioning), which then knows the
combinations of its unknowns that operational windows see.

The jack is the novelty test's second witness: the replayed jack integrates the model's flow, and
what it leaves against the record, beyond an offset and a main-stage flow-gain change, is not this
model.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.fft import irfft, next_fast_len, rfft

from ehafdi_monitor.core.diagnosis.fit import RefinementError, unit_at
from ehafdi_monitor.core.diagnosis.information import on_sensitivity_grid
from ehafdi_monitor.core.diagnosis.noise import RESOLUTION_FLOOR_M
from ehafdi_monitor.core.diagnosis.replay import LAG_FLOOR_S, RESPONSE_S, replay_setup, sensor_lag
from ehafdi_monitor.core.diagnosis.unit import INDEX, UnitModel, bandwidth_hz
from ehafdi_physics import model
from ehafdi_physics.faults import fault_laws
from ehafdi_physics.parameters import EhaParameters, changed_parameters

BURN_IN_S = 0.008            # the replay starts at rest; the pilot stage forgets that within this
MAX_ITERATIONS = 5
DIFFERENCE_STEP = 2e-4       # of each damage fraction
REJACOBIAN_STEP = 2e-3       # a step this large: the Jacobian again where the iterate is now
TOLERANCE = 1e-5             # damage fraction: the fit has converged below this step
SIGMA_TOLERANCE = 0.25       # or below this share of the damage's own sigma: the coarse grid's residual has
                             # kinks a few thousandths of a point wide, and the model's own grid takes the last step
LINEAR_SIGMAS = 3.0          # or within this many sigmas of where a fresh Jacobian was taken: the model
                             # is linear over it (the Jacobian moves by a thousandth), no replay to check
# The unit's unknowns held at what the monitor knows of them, and their finite-difference steps.
# The jack transducer's lag is not among them: it moves the replayed spool by a thousandth of a
# micrometre.
HELD = ("feedback_wire", "amplifier_gain", "spool_lag_s", "intra_sample")
HELD_STEPS = {"feedback_wire": 2e-4, "amplifier_gain": 2e-4, "spool_lag_s": 5e-6, "intra_sample": 0.01}


@dataclass(frozen=True)
class OperationalFit:
    """The fit of one operational window."""

    clogging: float                # damage since commissioning (since new before it), fractions
    gain_loss: float
    covariance: np.ndarray         # (2, 2): the window's, the unit's held unknowns and baseline included
    data_covariance: np.ndarray    # (2, 2): the window's own part, as damage since commissioning
    evidence: tuple                # (names, A'A, A'r) over the damages and held unknowns, A the model's
                                   # sensitivities and r the residual at the unit's mean, per noise variance
    total_damage: tuple            # the fault laws' fractions the model ran at
    spool_residual_m: np.ndarray   # recorded spool minus the fitted model, after the burn-in
    jack_residual_m: np.ndarray    # recorded jack minus the model's, its offset removed
    flow_gain_change: float        # the main-stage flow gain's relative change the jack reads (+: more)
    flow_gain_sigma: float
    jack_flow_residual_m: np.ndarray   # the jack residual with that change fitted too
    iterations: int
    samples: int
    # () -> the (spool, jack) residuals with the held unknowns also fitted, within what the monitor
    # knows of them (a unit within its tolerances is this model, and leaves noise); one more replay
    held_fitted: Callable | None = field(default=None, compare=False)

    @property
    def sigma(self) -> np.ndarray:
        return np.sqrt(np.diag(self.covariance))


def held_physics(unit_physics: EhaParameters, deviations: dict, spool_lag_s: float, jack_lag_s: float) -> EhaParameters:
    """The unit's physics with its held unknowns moved: ln factors on the feedback wire and the
    amplifier gain, and the transducers' lags."""
    physics = unit_at(unit_physics, deviations.get("feedback_wire", 0.0), max(spool_lag_s, 0.0))
    if deviations.get("amplifier_gain", 0.0):
        physics = changed_parameters(physics, amplifier_gain_factor=math.exp(deviations["amplifier_gain"]))
    return dataclasses.replace(physics, jack_sensor_bandwidth_hz=bandwidth_hz(jack_lag_s))


def _replay(physics: EhaParameters, thetas: np.ndarray, command, feedback, intra: float, rate_hz: float,
            spool_lag_s: float, law: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(model jack, spool reading, spool) rows, one per damage row of thetas, in one kernel call."""
    m = len(thetas)
    constants, steps = replay_setup(physics, rate_hz)
    gains = fault_laws(physics, thetas[:, 0], thetas[:, 1], law)
    cmd = np.ascontiguousarray(np.broadcast_to(command, (m, command.size)))
    fed = np.ascontiguousarray(np.broadcast_to(feedback, (m, feedback.size)))
    jack, true_spool, reading = model.replay(model.initial_state(m, float(feedback[0])), gains, constants, cmd,
                                             steps, fed, intra, readings=True)
    if spool_lag_s <= LAG_FLOOR_S:      # none, or a lead: the first-order continuation
        reading = sensor_lag(true_spool, spool_lag_s, 1.0 / rate_hz)
    return jack, reading, true_spool


def newey_west(jacobian: np.ndarray, residual: np.ndarray, lags: int) -> np.ndarray:
    """(J'J)^-1 S (J'J)^-1, S the Bartlett-weighted sum of the scores' autocovariances up to `lags`
    (their cross-correlations by FFT: a window holds 10^4 samples)."""
    inverse = np.linalg.inv(jacobian.T @ jacobian)
    scores = jacobian * residual[:, None]
    n, p = scores.shape
    size = next_fast_len(n + lags + 1, real=True)     # padded past the lags kept: no wrap-around reaches them
    spectra = rfft(scores, size, axis=0)
    weights = 1.0 - np.arange(1, lags + 1) / (lags + 1.0)
    s = scores.T @ scores
    for a in range(p):
        for b in range(p):
            correlation = irfft(np.conj(spectra[:, a]) * spectra[:, b], size)[1:lags + 1]   # sum_k s_a[k] s_b[k+l]
            s[a, b] += weights @ correlation
            s[b, a] += weights @ correlation            # and its transpose: Gamma_l + Gamma_l'
    return inverse @ s @ inverse * n / max(n - p, 1)


def fit_operational(command_m, jack_m, spool_m, sample_period_s: float, *, params: EhaParameters, unit: UnitModel,
                    seed_total=(0.0, 0.0), spool_sigma_m: float, jack_sigma_m: float,
                    law: str = "physical", jack_threshold: float = math.inf) -> OperationalFit:
    """Fit both damages (since commissioning) to one operational window of finite samples.
    seed_total: the fault laws' fractions to start from (what the monitor last knew of the unit).
    jack_threshold: a jack residual (over its noise variance) above it, with the flow-gain change
    taken as a scale of the travel, has that change fitted again on the replayed jack itself.
    Raises RefinementError when the window does not allow the fit."""
    command, jack, spool = (np.ascontiguousarray(np.asarray(v, dtype=float)) for v in (command_m, jack_m, spool_m))
    if not (command.shape == jack.shape == spool.shape and command.ndim == 1):
        raise RefinementError("command, jack and spool records differ in length")
    if not (np.all(np.isfinite(command)) and np.all(np.isfinite(jack)) and np.all(np.isfinite(spool))):
        raise RefinementError("a sample of the window is lost: the replayed loop needs every reading")
    rate_hz = 1.0 / float(sample_period_s)
    burn_in = int(round(BURN_IN_S * rate_hz))
    if command.size < burn_in + 50:
        raise RefinementError(f"{command.size} samples: the fit needs {burn_in + 50}")
    unit_physics = unit.physics(params)
    # the loop's share of the jack's motion within a sample, as the baseline has it: not clipped to
    # [0, 1] above, where the baseline's other unknowns were learned along with it
    intra = float(np.clip(unit.value("intra_sample"), 0.0, 1.5))
    spool_lag, jack_lag = unit.value("spool_lag_s"), unit.value("jack_lag_s")
    physics = held_physics(unit_physics, {}, spool_lag, jack_lag)
    coarse = on_sensitivity_grid(physics)
    period = 1.0 / rate_hz
    measured = spool[burn_in:]
    theta = np.clip(np.asarray(seed_total, dtype=float), -0.5, 0.9)
    jacobian, inverse, base, iteration, step, damping = None, None, None, 0, None, 1.0
    sigma_floor = max(spool_sigma_m, RESOLUTION_FLOOR_M)
    for iteration in range(1, MAX_ITERATIONS + 1):
        fresh = jacobian is None
        if fresh:
            rows = np.vstack([theta, theta + [DIFFERENCE_STEP, 0.0], theta + [0.0, DIFFERENCE_STEP]])
            _, reading, _ = _replay(coarse, rows, command, jack, intra, rate_hz, spool_lag, law)
            base = reading[0, burn_in:]
            jacobian = ((reading[1:, burn_in:] - base) / DIFFERENCE_STEP).T
            inverse = np.linalg.inv(jacobian.T @ jacobian)
        else:
            _, reading, _ = _replay(coarse, theta[None], command, jack, intra, rate_hz, spool_lag, law)
            base = reading[0, burn_in:]
        residual = measured - base
        delta = inverse @ (jacobian.T @ residual)
        sigma = sigma_floor * np.sqrt(np.diag(inverse))
        # a step that turns back on the last one without shrinking cycles across a kink of the
        # coarse grid's residual: halve the steps from then on
        if step is not None and float(delta @ step) < 0.0 and np.max(np.abs(delta)) > 0.5 * np.max(np.abs(step)):
            damping *= 0.5
        theta_new = np.clip(theta + damping * delta, -0.9, 0.95)   # a damage below the unit's own reads negative: unbiased
        step = theta_new - theta
        theta = theta_new
        if np.all(np.abs(step) < np.maximum(TOLERANCE, (LINEAR_SIGMAS if fresh else SIGMA_TOLERANCE) * sigma)):
            break
        if np.max(np.abs(step)) > REJACOBIAN_STEP:
            jacobian = None
    else:
        raise RefinementError(f"the operational fit did not converge in {MAX_ITERATIONS} iterations")
    # the coarse grid's last step is within the tolerance: its model there is the replay plus that
    # linear move. One step more from the model's own grid, where the estimate is to be.
    coarse_at = base + jacobian @ step
    model_jack, reading, true_spool = _replay(physics, theta[None], command, jack, intra, rate_hz, spool_lag, law)
    residual = measured - reading[0, burn_in:]
    final = inverse @ (jacobian.T @ residual)
    theta_fine = np.clip(theta + final, -0.9, 0.95)
    spool_residual = residual - jacobian @ (theta_fine - theta)
    iteration += 1
    data_covariance = newey_west(jacobian, spool_residual, int(round(RESPONSE_S * rate_hz)))
    white = sigma_floor ** 2 * inverse
    if np.trace(data_covariance) < np.trace(white):
        data_covariance = white           # never tighter than the spool's own white noise allows
    # what each held unknown would move the estimate by, per unit of its deviation
    # every held unknown's column, however well the unit knows it: the evidence a healthy window
    # gives the baseline's refinement is over all of them (the step baseline is its prior)
    held = list(HELD)
    columns, moved_jacks = [], []
    for name in held:
        h = HELD_STEPS[name]
        if name == "spool_lag_s":       # a transducer's lag on the spool, out of the loop: no replay
            lagged = sensor_lag(true_spool[0], max(spool_lag + h, 0.0), period)
            columns.append((lagged - sensor_lag(true_spool[0], spool_lag, period))[burn_in:] / h)
            moved_jacks.append(None)        # nor does it move the jack
            continue
        moved = on_sensitivity_grid(held_physics(
            unit_physics, {name: h} if name in ("feedback_wire", "amplifier_gain") else {}, spool_lag, jack_lag))
        share = intra + (h if name == "intra_sample" else 0.0)
        moved_jack, moved_reading, _ = _replay(moved, theta[None], command, jack, share, rate_hz, spool_lag, law)
        columns.append((moved_reading[0, burn_in:] - coarse_at) / h)
        moved_jacks.append(sensor_lag(moved_jack[0], jack_lag, period)[burn_in:])
    # the jack's differences need its replay where the moved ones are: the friction's stick and slip
    # make it too rough in the damages for a linear move (it can be 0.4 um off, 2 mm per unit moved)
    coarse_jack = functools.partial(_lagged_jack, coarse, theta, command, jack, intra, rate_hz, spool_lag, law,
                                    jack_lag, burn_in)
    theta = theta_fine
    covariance_total, cross = data_covariance.copy(), np.zeros((2, 2))
    base_index = [INDEX["clogging"], INDEX["gain_loss"]]
    if held:
        held_index = [INDEX[name] for name in held]
        sensitivity = inverse @ (jacobian.T @ np.column_stack(columns))      # d estimate / d held unknown
        covariance_total += sensitivity @ unit.covariance[np.ix_(held_index, held_index)] @ sensitivity.T
        # the estimate's error is +S dn, the baseline's -(its truth's offset), which correlates with dn
        cross = -sensitivity @ unit.covariance[np.ix_(held_index, base_index)]
    since, covariance = _since_commissioning(theta, covariance_total, cross, unit)
    scale = 1.0 / (1.0 - unit.mean[[INDEX["clogging"], INDEX["gain_loss"]]])
    data_covariance = data_covariance * np.outer(scale, scale)
    # the evidence at the unit's mean (no damage since commissioning), per the residual's variance
    design = np.column_stack([jacobian, *columns]) if columns else jacobian
    at_mean = spool_residual + jacobian @ (theta - unit.total_damage(0.0, 0.0))
    variance = max(float(np.mean(spool_residual ** 2)), sigma_floor ** 2)
    evidence = (("clogging", "gain_loss", *held), design.T @ design / variance, design.T @ at_mean / variance)
    jack_residual, flow, flow_sigma, jack_flow = _jack_witness(jack, model_jack[0], burn_in, jack_lag, sample_period_s,
                                                               jack_sigma_m)
    if float(np.mean(jack_flow ** 2)) > jack_threshold * max(jack_sigma_m, RESOLUTION_FLOOR_M) ** 2:
        flow, flow_sigma, jack_flow = _refit_flow_gain(physics, theta, command, jack, intra, rate_hz, spool_lag, law,
                                                       burn_in, jack_lag, flow, jack_sigma_m)
    held_fitted = functools.partial(_novelty_residuals, coarse_jack, moved_jacks, [HELD_STEPS[n] for n in held],
                                    np.column_stack(columns), unit.covariance[np.ix_(held_index, held_index)],
                                    spool_residual, jack_flow, jack[burn_in:] - jack_residual, sigma_floor)
    return OperationalFit(float(since[0]), float(since[1]), covariance, data_covariance, evidence,
                          (float(theta[0]), float(theta[1])), spool_residual, jack_residual, flow, flow_sigma,
                          jack_flow, iteration, int(measured.size), held_fitted)


def _lagged_jack(physics, theta, command, feedback, intra, rate_hz, spool_lag, law, jack_lag, burn_in) -> np.ndarray:
    """The replayed jack at these damages, as its transducer reads it, after the burn-in."""
    model_jack, _, _ = _replay(physics, theta[None], command, feedback, intra, rate_hz, spool_lag, law)
    return sensor_lag(model_jack[0], jack_lag, 1.0 / rate_hz)[burn_in:]


def _novelty_residuals(coarse_jack, moved_jacks, steps, spool_columns, prior_covariance, spool_residual, jack_flow,
                       modelled_jack, spool_sigma_m: float):
    """The spool and jack residuals with the held unknowns fitted too, about the unit's mean and
    weighed by what the monitor knows of them (their prior covariance), the damages where the fit
    put them; the jack then moved by the same deviations, its offset and flow-gain change taken out
    again. The spool residual is already free of the damages' own directions, so a deviation the
    spool reads as gain loss (the ridge of the feedback wire and the amplifier gain) is not moved
    along: refitted together, the two would cancel on the spool and leave the jack to a long
    linear extrapolation. Deviations are fitted as d = L z, L L' the prior covariance, so that an
    unknown the baseline knows exactly stays where it is."""
    values, vectors = np.linalg.eigh(0.5 * (prior_covariance + prior_covariance.T))
    root = vectors * np.sqrt(np.clip(values, 0.0, None))
    design = spool_columns @ root
    normal = design.T @ design + spool_sigma_m ** 2 * np.eye(root.shape[1])     # z ~ N(0, I)
    z = np.linalg.solve(normal, design.T @ spool_residual)
    base = coarse_jack()
    jack_columns = np.column_stack([np.zeros(base.size) if m is None else (m - base) / h
                                    for m, h in zip(moved_jacks, steps)])
    moved = jack_columns @ (root @ z)
    travel = modelled_jack - modelled_jack.mean()
    moved = moved - moved.mean()
    energy = float(travel @ travel)
    if energy > 0.0:
        moved = moved - travel * float(travel @ moved) / energy
    return spool_residual - design @ z, jack_flow - moved


def _since_commissioning(total: np.ndarray, covariance: np.ndarray, cross: np.ndarray, unit: UnitModel):
    """The damages since commissioning, 1 - (1 - total) / (1 - at commissioning), and their
    covariance with the baseline's (K0, G0), whose error correlates with the held unknowns'."""
    base_index = [INDEX["clogging"], INDEX["gain_loss"]]
    base = unit.mean[base_index]
    base_cov = unit.covariance[np.ix_(base_index, base_index)]
    since = 1.0 - (1.0 - total) / (1.0 - base)
    jac = np.hstack([np.diag(1.0 / (1.0 - base)), np.diag(-(1.0 - total) / (1.0 - base) ** 2)])
    joint = np.block([[covariance, cross], [cross.T, base_cov]])
    return since, jac @ joint @ jac.T


FLOW_STEP = 1e-3              # of the main-stage flow-gain factor, in its refit on the jack


def _refit_flow_gain(physics, theta, command, jack, intra, rate_hz, spool_lag, law, burn_in, jack_lag, change,
                     jack_sigma_m, passes: int = 2):
    """The main-stage flow-gain change fitted on the replayed jack (its offset free), Gauss-Newton
    from the travel-scale estimate: (change, its sigma, what is left). The flow gain acts on the
    jack only, so the spool fit stands."""
    period = 1.0 / rate_hz
    observed = jack[burn_in:]

    def jack_at(factor):
        moved = changed_parameters(physics, flow_gain_factor=min(max(factor, 0.2), 2.0))
        model_jack, _, _ = _replay(moved, theta[None], command, jack, intra, rate_hz, spool_lag, law)
        return sensor_lag(model_jack[0], jack_lag, period)[burn_in:]

    factor = 1.0 + change
    sigma = math.inf
    for _ in range(passes):
        base, stepped = jack_at(factor), jack_at(factor + FLOW_STEP)
        column = (stepped - base) / FLOW_STEP
        design = np.column_stack([np.ones(column.size), column])
        delta, *_ = np.linalg.lstsq(design, observed - base, rcond=None)
        factor += float(delta[1])
        left = observed - base - design @ delta
        sigma = math.sqrt(max(float(newey_west(column[:, None] - column.mean(), left,
                                               int(round(RESPONSE_S * rate_hz)))[0, 0]),
                              max(jack_sigma_m, RESOLUTION_FLOOR_M) ** 2 / float(np.var(column) * column.size)))
    return factor - 1.0, sigma, left


def _jack_witness(jack, model_jack, burn_in: int, jack_lag_s: float, period_s: float, jack_sigma_m: float):
    """The jack record against the replay's (its offset free), and the main-stage flow-gain change
    that best explains the rest: (residual, change, its sigma, residual with the change)."""
    observed = jack[burn_in:]
    modelled = sensor_lag(model_jack, jack_lag_s, period_s)[burn_in:]
    residual = observed - modelled
    offset_free = residual - residual.mean()
    moved = modelled - modelled.mean()          # the jack's travel: what a flow-gain change scales
    energy = float(moved @ moved)
    if energy <= 0.0:
        return offset_free, 0.0, math.inf, offset_free
    change = float(moved @ offset_free) / energy
    with_flow = offset_free - change * moved
    # the jack integrates what the model's flow misses: its residual is correlated, so is the change's sigma
    sigma = math.sqrt(max(float(newey_west(moved[:, None], with_flow, int(round(RESPONSE_S / period_s)))[0, 0]),
                          max(jack_sigma_m, RESOLUTION_FLOOR_M) ** 2 / energy))
    return offset_free, change, sigma, with_flow
