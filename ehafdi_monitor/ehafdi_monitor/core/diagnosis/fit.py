"""The first-stage fit: the EHA model of the unit fitted to a window's spool, for both damages.

The seven features keep only part of what the spool record says about the first stage. This fit
uses all of it, within the part of the record the model predicts exactly:

* the rest before the step, where the spool wobbles under the jack reading fed back through the
  controller. Replaying the jack record through the model (model.replay) reproduces the wobble
  and, above all, the flapper and spool state at the step instant, which otherwise blurs the
  ramp timing;
* the current-saturated phase after the step: the spool ramp at V_S,max (clogging), the bend
  where the flapper leaves its nozzle, the approach and the plateau GM*Cor_max/K_FB (gain loss).

It stops before the current leaves saturation, where errors in the jack reading would begin to
steer the spool. The plateau is flat and known in closed form, so the model is integrated only
over the dynamic part. Gauss-Newton with a finite-difference Jacobian, seeded by NN7; the
Jacobian is kept while the steps shrink.

The model is the unit's (core.diagnosis.unit): its own feedback wire and spool transducer lag are
unknowns of the fit too, each with the prior the monitor has of it (the tolerance table before
commissioning, the baseline after), and so are the unit's damage at commissioning, which the
published damage is counted from. The covariance is the window's own noise carried through the
estimator, with those priors: honest before commissioning, and carrying the baseline's own
uncertainty after.

Where the jack record is not exactly the reading that closed the loop (a monitor channel of its
own, a converter of its own), the replayed wobble is wrong by the response to the difference. The
fit measures that difference from the rest (the reading error, sigma_r), weighs the rest by it,
and frees the step-instant state within what such an error can move it.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field

import numba
import numpy as np

from ehafdi_monitor.core.diagnosis.noise import LOST_SAMPLE_VARIANCE, RESOLUTION_FLOOR_M, sigma_from_differences
from ehafdi_monitor.core.diagnosis.replay import (
    LAG_FLOOR_S,
    SENSITIVITY_STEP_M,
    jack_answer_variance,
    lost_feedback_sensitivity,
    plateau_m,
    reading_error_variance,
    replay_setup,
    rest_response,
    saturated_samples,
    sensor_lag,
    servovalve_time_constant_s,
)
from ehafdi_monitor.core.diagnosis.unit import INDEX, UnitModel, bandwidth_hz
from ehafdi_physics import model
from ehafdi_physics.faults import fault_laws
from ehafdi_physics.parameters import EhaParameters, changed_parameters

MIN_HELD_FRACTION = 0.8   # of the spool samples to fit; with fewer, the window is not diagnosed
# The data-moving unknowns of the fit, after the damages; their finite-difference steps.
NUISANCE = ("feedback_wire", "spool_lag_s")
NUISANCE_STEPS = {"feedback_wire": 2e-4, "spool_lag_s": 5e-6}
ACTIVE_SIGMA = {"feedback_wire": 1e-5, "spool_lag_s": 2e-7}   # priors tighter than this are fixed
STATE_STEP = (1e-7, 1e-7)          # m, of the spool and flapper at the step instant
READING_ERROR_RATIO = 1.5          # rest residual over spool noise (variances) that says the loop read another value


class RefinementError(ValueError):
    """The window cannot be fitted; str(error) is the reason."""


@dataclass(frozen=True)
class RefinementConfig:
    pre_step_s: float = 0.015            # rest before the step replayed through the model
    burn_in_s: float = 0.008             # the model starts at rest and forgets that start within
                                         # this time (six servovalve time constants of 1.3 ms)
    min_pre_step_s: float = 0.010        # with less rest the step-instant state is not known
    desaturation_margin_m: float = 60e-6  # stop this far (jack error) before the current leaves
                                          # saturation: 6 sigma of the paper's jack noise
    settle_time_constants: float = 12.0  # integrate the model this many servovalve time constants
                                         # after the step; beyond, the plateau is exact to 1e-5
    min_plateau_samples: int = 20
    horizon_s: float = 0.12              # after the step, the fitted model is compared with the
                                         # whole record this long (the novelty test)
    max_iterations: int = 8
    # the refit with a reading error weighed in frees the step-instant state, and its steps halve
    # as they cycle about the current's saturation: it can take three times as many (up to 28 seen)
    reading_error_iterations: int = 32
    tolerance: float = 1e-5              # damage fraction: stop when a step is below this; the
                                         # estimate is then within 1e-5 pp of the converged one
    sigma_tolerance: float = 0.05        # or when it is below this share of each damage's sigma
    rejacobian_step: float = 1e-3        # a step this large means the seed was far: new Jacobian
    difference_step: float = 2e-4        # finite-difference step of the damage fractions
    clogging_law: str = "physical"


@dataclass(frozen=True)
class Refinement:
    """The first-stage fit of one window."""

    clogging: float                  # damage since commissioning (since new before it), fractions
    gain_loss: float
    covariance: np.ndarray           # (2, 2) of the two, the baseline's own uncertainty included
    residual_sigma_m: float          # RMS of the spool residual of the fit
    plateau_sigma_m: float           # spool noise from differences on the plateau (independent)
    samples: int                     # spool samples fitted
    iterations: int
    # The fitted model replayed over the horizon, against the record (measured minus model):
    spool_fit_residual_m: np.ndarray     # the fitted samples: the rest after burn-in, the saturated phase
    spool_late_residual_m: np.ndarray    # after the saturated phase, to the horizon
    jack_residual_m: np.ndarray          # rest after burn-in to the horizon, offset at rest removed
    # NaN in a residual: a lost sample, not compared. Per residual sample, the variance the spool
    # gains from jack readings the replay could not know (lost samples filled in, or the reading
    # error sigma_r), in m^2; None: none.
    spool_fit_extra_variance: np.ndarray | None = None
    spool_late_extra_variance: np.ndarray | None = None
    jack_extra_variance: np.ndarray | None = None    # of jack_residual_m: the model jack's random walk
    total_damage: tuple = (0.0, 0.0)     # the fault laws' fractions the model ran at
    nuisance: dict = field(default_factory=dict)   # name -> (estimate, sigma, prior mean, prior sigma)
    reading_error_m: float = 0.0         # sigma_r: the jack record against the reading the loop closed on
    reading_excess_m2: float = math.nan  # the rest's wobble beyond the spool noise, as sigma_r^2 (may be < 0)
    settled: bool = True                 # false: the fit with the reading error did not converge, the
                                         # first one stands (its magnitudes are not to be named)
    # The unit's first-stage unknowns as fitted, the damages total (the fault laws' fractions):
    # names, estimates and their covariance (what commissioning combines over windows).
    unit_names: tuple = ()
    unit_estimate: np.ndarray = field(default_factory=lambda: np.zeros(0))
    unit_covariance: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    # What the window's samples alone say of those unknowns, linearised where it was fitted: their
    # information (the unit's priors taken out, the window's own unknowns marginalised) and that
    # information times the samples' own estimate. Windows fitted about one point add up exactly.
    unit_information: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    unit_weighted: np.ndarray = field(default_factory=lambda: np.zeros(0))
    horizon: dict = field(default_factory=dict, compare=False)   # the replay, for the late fit

    @property
    def sigma(self) -> np.ndarray:
        return np.sqrt(np.diag(self.covariance))


@numba.njit(cache=True)
def _gauss_newton_step(jacobian, residual):
    """The least-squares step (J'J)^-1 J'r over the rows with a finite residual (a lost sample
    carries no information), and that (J'J)^-1: a few columns, and the covariance needs it."""
    rows = np.flatnonzero(np.isfinite(residual))
    fitted = np.ascontiguousarray(jacobian[rows])
    inverse = np.linalg.inv(fitted.T @ fitted)
    return inverse @ (fitted.T @ np.ascontiguousarray(residual[rows])), inverse


def _seed(seed) -> np.ndarray:
    """NN7 reads damage against the nominal design: the total damage the fit starts from."""
    return np.clip(np.asarray(seed, dtype=float), -0.5, 0.95)


def refine(jack_m, spool_m, pre_step_samples: int, *, step_from_m: float, step_m: float,
           sample_period_s: float, seed, params: EhaParameters | None = None, unit: UnitModel | None = None,
           config: RefinementConfig = RefinementConfig(), jack_observed_m=None,
           jack_sigma_m: float | None = None) -> Refinement:
    """Fit both damages (since commissioning) and the unit's first-stage unknowns to one window.

    jack_m, spool_m: measured samples, the pre_step_samples of rest first, then the window from
    the step instant. seed: (clogging, gain_loss) fractions to start from (NN7's estimate, total).
    params: the nominal physics (at the measured supply pressure); unit: the monitor's knowledge
    of the unit (None: the nominal actuator exactly, every unknown fixed).
    Lost samples: a NaN in spool_m is left out of the fit. jack_m drives the replayed loop and
    must be finite; jack_observed_m is the same record with NaN where jack_m was filled in
    (default jack_m). What the loop really read at a lost rest sample sets the spool's state at
    the step instant, so each is an unknown of the fit, with the prior of the jack noise
    jack_sigma_m (default: estimated from the rest).
    Raises RefinementError when the window does not allow the fit.
    """
    nominal = params or EhaParameters()
    unit_physics = unit.physics(nominal) if unit is not None else nominal
    intra = float(np.clip(unit.value("intra_sample"), 0.0, 1.0)) if unit is not None else 1.0
    jack = np.asarray(jack_m, dtype=float)
    spool = np.asarray(spool_m, dtype=float)
    jack_seen = jack if jack_observed_m is None else np.asarray(jack_observed_m, dtype=float)
    if jack.shape != spool.shape or jack.ndim != 1 or jack_seen.shape != jack.shape:
        raise RefinementError("jack and spool records differ in length")
    rate_hz = 1.0 / float(sample_period_s)
    n_pre = min(int(pre_step_samples), int(round(config.pre_step_s * rate_hz)))
    if n_pre < int(round(config.min_pre_step_s * rate_hz)):
        raise RefinementError(f"{pre_step_samples} samples of rest before the step; the fit needs "
                              f"{config.min_pre_step_s * 1e3:g} ms")
    burn_in = min(int(round(config.burn_in_s * rate_hz)), n_pre - 1)
    offset = int(pre_step_samples) - n_pre              # first sample replayed
    jack, spool, jack_seen = jack[offset:], spool[offset:], jack_seen[offset:]
    k_end = saturated_samples(jack, step_from_m, step_m, unit_physics, config.desaturation_margin_m, first=n_pre)
    held = np.isfinite(spool[burn_in:n_pre + k_end])
    if held.size == 0 or held.mean() < MIN_HELD_FRACTION:
        raise RefinementError(f"{held.size - held.sum()} of the {held.size} spool samples to fit are lost")
    sign = np.sign(step_m)
    law = config.clogging_law
    lost_rest = np.flatnonzero(~np.isfinite(jack_seen[:n_pre]))
    if jack_sigma_m is None:
        jack_sigma_m, _ = sigma_from_differences(jack_seen[:n_pre])
    if not np.isfinite(jack_sigma_m):
        jack_sigma_m = RESOLUTION_FLOOR_M

    # The unknowns: [damage K, G (total), the active nuisance, the step-instant state, the lost
    # rest readings]. A nuisance with a prior tighter than ACTIVE_SIGMA is held at its mean.
    prior_mean = {name: (unit.value(name) if unit is not None else 0.0) for name in NUISANCE}
    prior_sigma = {name: (unit.sigma(name) if unit is not None else 0.0) for name in NUISANCE}
    active = [name for name in NUISANCE if prior_sigma[name] > ACTIVE_SIGMA[name]]
    column = {name: 2 + k for k, name in enumerate(active)}
    n_nuisance = len(active)

    def split(clogging: float):
        """Where the model is integrated and where the plateau is exact, for this much clogging
        (a slower spool settles later), with a margin for the iterate to move."""
        tau = servovalve_time_constant_s(unit_physics, min(clogging + 0.05, 0.95), law)
        n_dyn = int(np.ceil(config.settle_time_constants * tau * rate_hz))
        if k_end - n_dyn < config.min_plateau_samples:
            raise RefinementError(f"current saturated for {k_end} samples only: no spool plateau to fit")
        n_sim = n_pre + n_dyn
        if not np.all(np.isfinite(jack[:n_sim])):
            raise RefinementError("non-finite sample in the fitted part of the window")
        command = np.full(n_sim, step_from_m + step_m)
        command[:n_pre] = step_from_m
        return n_sim, command, spool[burn_in:n_sim], spool[n_sim:n_pre + k_end]

    layout = _Layout(n_pre, n_nuisance, lost_rest)

    def physics_of(theta) -> EhaParameters:
        """The unit's physics at this iterate: its feedback wire, and its spool transducer's
        low-pass integrated by the kernel (exact, where a filter of the samples is not)."""
        wire = float(theta[column["feedback_wire"]] - prior_mean["feedback_wire"]) if "feedback_wire" in column else 0.0
        return unit_at(unit_physics, wire, max(lag_of(theta), 0.0))

    def lag_of(theta) -> float:
        return float(theta[column["spool_lag_s"]] if "spool_lag_s" in column else prior_mean["spool_lag_s"])

    def simulate(thetas: np.ndarray, command: np.ndarray, state_free: bool) -> tuple:
        """Model jack, spool reading and true spool over the command's samples, and the
        plateau, per row."""
        m, n = len(thetas), command.size
        jacks, spools, trues, tops = np.empty((m, n)), np.empty((m, n)), np.empty((m, n)), np.empty(m)
        groups: dict = {}
        for r in range(m):      # rows of one physics share a lockstep kernel call
            groups.setdefault(physics_of(thetas[r]), []).append(r)
        for physics, rows in groups.items():
            rows = np.array(rows)
            gains = fault_laws(physics, thetas[rows, 0], thetas[rows, 1], law)
            constants, steps = replay_setup(physics, rate_hz)
            fed = layout.feedback(jack[:n], thetas[rows])
            cmd = np.ascontiguousarray(np.broadcast_to(command, (rows.size, n)))
            state = model.initial_state(rows.size, float(jack[0]))
            if state_free:      # the step-instant state moved by the reading error
                j1, s1, r1 = model.replay(state, gains, constants, np.ascontiguousarray(cmd[:, :n_pre]), steps,
                                          np.ascontiguousarray(fed[:, :n_pre]), intra, readings=True)
                state[:, model.SPOOL] += thetas[rows, layout.state]
                state[:, model.FLAPPER] += thetas[rows, layout.state + 1]
                j2, s2, r2 = model.replay(state, gains, constants, np.ascontiguousarray(cmd[:, n_pre:]), steps,
                                          np.ascontiguousarray(fed[:, n_pre:]), intra, readings=True)
                jacks[rows], trues[rows], spools[rows] = np.hstack([j1, j2]), np.hstack([s1, s2]), np.hstack([r1, r2])
            else:
                jacks[rows], trues[rows], spools[rows] = model.replay(state, gains, constants, cmd, steps, fed, intra,
                                                                      readings=True)
            tops[rows] = sign * plateau_m(physics, gains)
        for r in range(m):
            if lag_of(thetas[r]) <= LAG_FLOOR_S:   # none, or a lead: the first-order continuation
                spools[r] = sensor_lag(trues[r], lag_of(thetas[r]), sample_period_s)
        return jacks, spools, trues, tops

    def lag_column(true_spool, theta) -> np.ndarray:
        """d reading / d lag: the sampled filter's difference, whose own error cancels in it."""
        lag, step = lag_of(theta), NUISANCE_STEPS["spool_lag_s"]
        return (sensor_lag(true_spool, lag + step, sample_period_s) - sensor_lag(true_spool, lag, sample_period_s)) / step

    # After the fit, the model is compared with the record over the horizon (the novelty test).
    n_horizon = min(jack.size, n_pre + max(k_end, int(round(config.horizon_s * rate_hz))))
    if not np.all(np.isfinite(jack[:n_horizon])):
        n_horizon = n_pre + k_end       # a lost sample later on: compare only the fitted part
    horizon_command = np.full(n_horizon, step_from_m + step_m)
    horizon_command[:n_pre] = step_from_m

    theta = np.zeros(2 + n_nuisance + 2 + lost_rest.size)
    theta[:2] = _seed(seed)
    for name in active:
        theta[column[name]] = prior_mean[name]
    steps = np.concatenate([[config.difference_step] * 2, [NUISANCE_STEPS[n] for n in active], STATE_STEP,
                            np.full(lost_rest.size, SENSITIVITY_STEP_M)])
    lag_k = column.get("spool_lag_s")
    answer = rest_response(unit_physics, rate_hz, intra)
    energy = float(np.sum(answer ** 2))
    # the rest's answer to a white reading error is a low-pass of it, correlated over ~(sum h)^2 / sum h^2
    # samples: weighed as white, its variance at zero frequency, (sum h)^2 sigma_r^2, says what it is worth
    low_frequency = float(np.sum(answer)) ** 2

    def gauss_newton(theta, state_free: bool, reading_error: float, max_iterations: int):
        """The fit from theta; (theta, (J'J)^-1, (theta, model jack, reading) over the horizon,
        iterations, plateau noise)."""
        jacobian = weights = prior_rows = prior_target = replayed = None
        previous, damping, last_delta = math.inf, 1.0, np.zeros(theta.size)
        for iteration in range(1, max_iterations + 1):
            if jacobian is None:
                n_sim, command, dynamic, plateau = split(float(theta[0]))
                free = [k for k in range(theta.size) if (state_free or not layout.is_state(k)) and k != lag_k]
                rows = np.vstack([theta] + [theta + np.eye(theta.size)[k] * steps[k] for k in free])
                _, s, true_spool, top = simulate(rows, command, state_free)
                plateau_sigma, _ = sigma_from_differences(plateau)
                n_dynamic = dynamic.size
                jacobian = np.zeros((n_dynamic + plateau.size + theta.size, theta.size))
                jacobian[:n_dynamic, free] = ((s[1:] - s[0])[:, burn_in:] / steps[free][:, None]).T
                jacobian[n_dynamic:n_dynamic + plateau.size, free] = (top[1:] - top[0]) / steps[free]
                if lag_k is not None:
                    jacobian[:n_dynamic, lag_k] = lag_column(true_spool[0], theta)[burn_in:]
                # Priors, in the spool residual's units: a row (theta_k - mean_k) / sigma_k per unknown.
                prior_rows, prior_target = _priors(theta.size, active, column, prior_mean, prior_sigma, layout,
                                                   jack_sigma_m, reading_error, unit_physics, rate_hz, intra)
                jacobian[n_dynamic + plateau.size:] = plateau_sigma * prior_rows
                weights = np.ones(n_dynamic + plateau.size + theta.size)
                if reading_error > 0.0:     # the rest wobbles by the reading error's answer too
                    weights[:n_pre - burn_in] = plateau_sigma / math.sqrt(plateau_sigma ** 2
                                                                          + reading_error ** 2 * low_frequency)
                    # and the answer to the rest's last readings dies away after the step
                    heard = np.zeros(n_sim)
                    heard[:n_pre] = 1.0
                    tail = reading_error_variance(answer, heard)[n_pre:n_sim]
                    weights[n_pre - burn_in:n_dynamic] = plateau_sigma / np.sqrt(plateau_sigma ** 2
                                                                                 + reading_error ** 2 * tail)
                jacobian *= weights[:, None]
                s, top = s[0, burn_in:], top[0]
                replayed = None
            else:
                # over the whole horizon: the iterate that converges is within the tolerance of
                # the fit, so its replay serves the novelty test without one more integration
                model_jack, model_spool, _, top = (a[0] for a in simulate(theta[None], horizon_command, state_free))
                replayed = theta.copy(), model_jack, model_spool
                s = model_spool[burn_in:n_sim]
            prior_residual = plateau_sigma * (prior_target - prior_rows @ theta)
            residual = np.concatenate([dynamic - s, plateau - top, prior_residual]) * weights
            delta, inverse_normal = _gauss_newton_step(jacobian, residual)
            own = plateau_sigma * np.sqrt(np.maximum(np.diag(inverse_normal)[:2 + n_nuisance], 0.0))
            # the step in each unknown's own sigmas: with a reading error weighed in, the feedback
            # wire and the spool lag cycle as the damages do, and are judged the same way
            judged = slice(0, 2 + n_nuisance) if state_free else slice(0, 2)
            size = np.abs(delta[judged]) / np.maximum(own[judged], 1e-300) if state_free else np.abs(delta[:2])
            # a step that turns back on the last one without shrinking cycles about a kink of the
            # objective (the current's saturation): halve the steps from then on
            raw = float(np.max(size))
            turned, slow = float(delta[judged] @ last_delta[judged]) < 0.0, raw > 0.5 * previous
            if turned and slow:
                damping *= 0.5
            elif not turned:
                damping = min(1.0, 2.0 * damping)    # on course again: the full step
            delta = delta * damping
            last_delta = delta
            theta = theta + delta
            theta[0], theta[1] = min(max(theta[0], -0.9), 0.95), min(max(theta[1], -0.9), 0.95)
            largest = max(abs(delta[0]), abs(delta[1]))      # of the damage fractions
            moved = max([abs(delta[column[n]]) / NUISANCE_STEPS[n] * config.difference_step for n in active] + [0.0])
            # converged: the step below the tolerance, or below a hundredth of the damages' own
            # sigma (a noisy window's optimum is not worth finding to 1e-5 pp)
            close = np.all(np.abs(delta[:2]) < np.maximum(config.tolerance, config.sigma_tolerance * own[:2]))
            if close and (moved < config.tolerance or (state_free and damping * raw < config.sigma_tolerance)):
                break
            # far from the optimum, or closing in slowly: the Jacobian where theta is now
            if iteration >= 2 and (largest > config.rejacobian_step or (slow and not turned)):
                jacobian = None
            previous = raw
        else:
            raise RefinementError(f"the fit did not converge in {max_iterations} iterations")
        if replayed is None:          # converged on the iteration that made the Jacobian
            replayed = (theta, *(a[0] for a in simulate(theta[None], horizon_command, state_free)[:2]))
        return theta, inverse_normal, replayed, iteration, plateau_sigma

    # First with the step-instant state the replay gives; then, if the rest says the loop read
    # another value than the record (the residual there well above the spool's noise), again
    # with that reading error weighed in and the state free within what it can move it.
    state_free, reading_error, settled = False, 0.0, True
    theta, inverse_normal, replayed, iteration, plateau_sigma = gauss_newton(theta, False, 0.0, config.max_iterations)
    rest = (spool[:n_horizon] - replayed[2])[burn_in:n_pre]
    rest = rest[np.isfinite(rest)]
    # a reading error makes the rest wobble about the model; an offset (a spool sensor's bias)
    # is no wobble, and is left to the novelty test
    excess = (float(np.var(rest)) if rest.size else 0.0) - plateau_sigma ** 2
    # one rest's wobble is a noisy measure of sigma_r; a baseline that pooled its windows' knows it better
    learned = unit.reading_error_m if unit is not None and unit.commissioned else 0.0
    if learned > 0.0 or (rest.size and excess > (READING_ERROR_RATIO - 1.0) * plateau_sigma ** 2):
        reading_error = learned if learned > 0.0 else math.sqrt(excess / energy)
        try:
            theta, inverse_normal, replayed, more, plateau_sigma = gauss_newton(theta, True, reading_error,
                                                                              config.reading_error_iterations)
            state_free, iteration = True, iteration + more
        except RefinementError:
            settled = False   # the first fit stands, the reading error's answer counted in its variance below
    # The converged model over the horizon: residuals of the fit, and of what came after.
    theta_replayed, model_jack, model_spool = replayed
    replay = layout.feedback(jack[:n_horizon], theta_replayed[None])[0]
    spool_residual = spool[:n_horizon] - model_spool
    fitted = spool_residual[burn_in:n_pre + k_end]
    held_fit = fitted[np.isfinite(fitted)]
    n_unknown = 2 + n_nuisance + lost_rest.size
    residual_sigma = max(float(np.sqrt(held_fit @ held_fit / max(held_fit.size - n_unknown, 1))),
                         RESOLUTION_FLOOR_M)
    covariance_all = residual_sigma ** 2 * inverse_normal
    # The spool's extra variance from readings the replay cannot know: lost ones filled in, and
    # the reading error at every sample where the current does not saturate.
    final_physics = physics_of(theta_replayed)
    gains = fault_laws(final_physics, theta_replayed[0], theta_replayed[1], law)
    lost_later = ~np.isfinite(jack_seen[:n_horizon])
    lost_later[:n_pre] = False                    # the rest's lost readings are fitted
    sensitivity = lost_feedback_sensitivity(final_physics, gains, horizon_command, replay, lost_later, rate_hz,
                                            intra, lag_of(theta_replayed))
    extra = None if sensitivity is None else LOST_SAMPLE_VARIANCE * jack_sigma_m ** 2 * sensitivity
    if reading_error > 0.0:
        open_inputs = np.ones(n_horizon)
        open_inputs[n_pre:n_pre + k_end] = 0.0    # while the current saturates the reading is not heard
        by_error = reading_error ** 2 * reading_error_variance(rest_response(unit_physics, rate_hz, intra),
                                                                open_inputs)
        extra = by_error if extra is None else extra + by_error
        jack_extra = jack_answer_variance(final_physics, gains, horizon_command, replay, n_pre,
                                          _state_offsets(theta_replayed, layout, state_free), intra, rate_hz,
                                          reading_error)
    else:
        jack_extra = None
    jack_residual = jack_seen[burn_in:n_horizon] - model_jack[burn_in:]
    rest = jack_residual[:n_pre - burn_in]
    jack_residual = jack_residual - np.mean(rest[np.isfinite(rest)])
    information, weighted = _samples_information(theta[:2 + n_nuisance], inverse_normal[:2 + n_nuisance,
                                                                                    :2 + n_nuisance],
                                                 active, column, prior_mean, prior_sigma, plateau_sigma,
                                                 residual_sigma)
    clogging, gain_loss, covariance, nuisance = _since_commissioning(theta, covariance_all[:2 + n_nuisance,
                                                                                                   :2 + n_nuisance],
                                                                     active, column, prior_mean, prior_sigma, unit)
    horizon = {"n_pre": n_pre, "burn_in": burn_in, "k_end": k_end, "n_horizon": n_horizon, "rate_hz": rate_hz,
               "command": horizon_command, "feedback": replay, "jack": jack[:n_horizon],
               "jack_seen": jack_seen[:n_horizon], "spool": spool[:n_horizon], "model_spool": model_spool,
               "model_jack": model_jack, "physics": final_physics, "gains": gains, "intra_sample": intra,
               "spool_lag_s": lag_of(theta_replayed), "state_free": state_free, "theta": theta_replayed,
               "jack_sigma_m": jack_sigma_m, "spool_extra_variance": extra, "jack_extra_variance": jack_extra,
               "reading_error_m": reading_error, "answer_samples": low_frequency / energy,
               "state": _state_offsets(theta_replayed, layout, state_free)}
    return Refinement(clogging=clogging, gain_loss=gain_loss, covariance=covariance,
                      residual_sigma_m=residual_sigma, plateau_sigma_m=plateau_sigma,
                      samples=int(held_fit.size), iterations=iteration, spool_fit_residual_m=fitted,
                      spool_late_residual_m=spool_residual[n_pre + k_end:], jack_residual_m=jack_residual,
                      spool_fit_extra_variance=None if extra is None else extra[burn_in:n_pre + k_end],
                      spool_late_extra_variance=None if extra is None else extra[n_pre + k_end:],
                      total_damage=(float(theta[0]), float(theta[1])), nuisance=nuisance,
                      jack_extra_variance=None if jack_extra is None else jack_extra[burn_in:],
                      reading_error_m=reading_error, reading_excess_m2=excess / energy if rest.size else math.nan,
                      settled=settled, unit_names=("clogging", "gain_loss", *active),
                      unit_estimate=theta[:2 + n_nuisance].copy(),
                      unit_covariance=covariance_all[:2 + n_nuisance, :2 + n_nuisance].copy(),
                      unit_information=information, unit_weighted=weighted, horizon=horizon)


@functools.lru_cache(maxsize=256)
def unit_at(physics: EhaParameters, wire_log_factor: float, spool_lag_s: float) -> EhaParameters:
    """The physics with the feedback wire off by a factor e^wire_log_factor and the spool
    transducer's Butterworth low-pass of that group delay (2 zeta / omega; 0: none)."""
    # the low-pass set directly: a lag of a microsecond is a bandwidth beyond any transducer's,
    # which the model takes as continuously as a larger one (model.lag_update is exact for any)
    return dataclasses.replace(changed_parameters(physics, feedback_wire_factor=min(max(math.exp(wire_log_factor),
                                                                                        0.2), 2.0)),
                               spool_sensor_bandwidth_hz=bandwidth_hz(spool_lag_s))


@dataclass(frozen=True)
class _Layout:
    """Where each unknown sits in the parameter vector: damages, nuisance, state, lost readings."""

    n_pre: int
    n_nuisance: int
    lost_rest: np.ndarray

    @property
    def state(self) -> int:
        return 2 + self.n_nuisance

    def is_state(self, k: int) -> bool:
        return self.state <= k < self.state + 2

    def feedback(self, record: np.ndarray, thetas: np.ndarray) -> np.ndarray:
        """The replayed loop input of each parameter row: the record, its lost rest samples moved."""
        fed = np.repeat(record[None], len(thetas), axis=0)
        if self.lost_rest.size:
            fed[:, self.lost_rest] += thetas[:, self.state + 2:]
        return fed


def _priors(size, active, column, mean, sigma, layout, jack_sigma, reading_error, physics, rate_hz, intra):
    """Prior rows P and targets t, in units of one spool noise: (P theta - t) is each unknown's
    distance from its prior mean in sigmas. Damages have none (flat)."""
    rows, target = np.zeros((size, size)), np.zeros(size)
    for name in active:
        k = column[name]
        rows[k, k] = 1.0 / sigma[name]
        target[k] = mean[name] / sigma[name]
    state_sigma = _state_sigma(reading_error, physics, rate_hz, intra)
    for j in range(2):
        rows[layout.state + j, layout.state + j] = 1.0 / state_sigma[j]
    for j in range(layout.lost_rest.size):
        k = layout.state + 2 + j
        rows[k, k] = 1.0 / (math.sqrt(LOST_SAMPLE_VARIANCE) * jack_sigma)
    return rows, target


def _state_sigma(reading_error: float, physics: EhaParameters, rate_hz: float, intra: float) -> tuple:
    """How far a reading error of sigma_r moves the spool and flapper at the step instant: the
    spool's own wobble, and the flapper's that drives its speed (massless spool, V_S = g_S X_F)."""
    if reading_error <= 0.0:
        return (1e-9, 1e-9)       # pinned: the replay knows the state
    h = rest_response(physics, rate_hz, intra)
    speed = np.diff(h) * rate_hz
    spool_gain = physics.pilot_flow_gain_m2_per_s / physics.spool_area_m2
    return (reading_error * math.sqrt(float(h @ h)), reading_error * math.sqrt(float(speed @ speed)) / spool_gain)


def _state_offsets(theta, layout: _Layout, state_free: bool) -> tuple:
    return (float(theta[layout.state]), float(theta[layout.state + 1])) if state_free else (0.0, 0.0)


def _samples_information(theta, inverse_normal, active, column, prior_mean, prior_sigma, plateau_sigma,
                         residual_sigma) -> tuple[np.ndarray, np.ndarray]:
    """The samples' information about the unit unknowns theta (damages, active nuisance) and that
    times their own estimate, from the fit's normal matrix at its optimum: its marginal over them
    less the prior rows the fit gave them (in the fit's units: spool sigma over prior sigma,
    squared); the optimum is where the samples' pull balances the priors'."""
    prior = np.zeros((theta.size, theta.size))
    mean = np.zeros(theta.size)
    for name in active:
        k = column[name]
        prior[k, k] = (plateau_sigma / prior_sigma[name]) ** 2
        mean[k] = prior_mean[name]
    marginal = np.linalg.inv(inverse_normal)
    information = (0.5 * (marginal + marginal.T) - prior) / residual_sigma ** 2
    return information, information @ theta + prior @ (theta - mean) / residual_sigma ** 2


_CONDITIONALS: dict = {}


def _conditional(unit: UnitModel, active: tuple):
    """The baseline's (K0, G0) covariance, their covariance with the fitted nuisance, and the
    regression gain on it: once per baseline (the windows of a unit share it)."""
    key = (id(unit.covariance), active)
    if key not in _CONDITIONALS:
        if len(_CONDITIONALS) > 64:
            _CONDITIONALS.clear()
        base = [INDEX["clogging"], INDEX["gain_loss"]]
        fitted = [INDEX[name] for name in active]
        sigma_bb = unit.covariance[np.ix_(base, base)]
        s_bn = unit.covariance[np.ix_(base, fitted)]
        gain = s_bn @ np.linalg.pinv(unit.covariance[np.ix_(fitted, fitted)]) if fitted else np.zeros((2, 0))
        _CONDITIONALS[key] = (unit.covariance, sigma_bb, s_bn, gain)   # the array kept: its id stays its own
    return _CONDITIONALS[key][1:]


def _since_commissioning(theta, covariance, active, column, prior_mean, prior_sigma, unit):
    """The damages since commissioning, 1 - (1 - total) / (1 - at commissioning), with their
    covariance: the window's (the fitted nuisance included) and the baseline's, whose damage at
    commissioning correlates with its nuisance (a stiffer wire reads as less gain loss)."""
    nuisance = {name: (float(theta[column[name]]), float(math.sqrt(covariance[column[name], column[name]])),
                       prior_mean[name], prior_sigma[name]) for name in active}
    if unit is None or not unit.commissioned:
        return float(theta[0]), float(theta[1]), covariance[:2, :2].copy(), nuisance
    base = [INDEX["clogging"], INDEX["gain_loss"]]
    sigma_bb, s_bn, gain = _conditional(unit, tuple(active))
    if active:
        # (K0, G0) given the fitted nuisance: B = S_bn S_nn^-1, the conditional and its spread
        n_hat = np.array([theta[column[name]] for name in active]) - np.array([prior_mean[n] for n in active])
        base_mean = unit.mean[base] + gain @ n_hat
        c_nn = covariance[2:2 + len(active), 2:2 + len(active)]
        base_cov = sigma_bb - gain @ s_bn.T + gain @ c_nn @ gain.T
        cross = gain @ covariance[2:2 + len(active), :2]      # (K0, G0) with (K, G) total
    else:
        base_mean, base_cov, cross = unit.mean[base], sigma_bb, np.zeros((2, 2))
    k0, g0 = base_mean
    total = np.array(theta[:2])
    since = 1.0 - (1.0 - total) / (1.0 - base_mean)
    d_total = np.diag(1.0 / (1.0 - base_mean))
    d_base = np.diag(-(1.0 - total) / (1.0 - base_mean) ** 2)
    joint = np.block([[covariance[:2, :2], cross.T], [cross, base_cov]])
    jac = np.hstack([d_total, d_base])
    return float(since[0]), float(since[1]), jac @ joint @ jac.T, nuisance
