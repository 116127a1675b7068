"""Novelty test: does the window fit the unit's fault model at the diagnosed magnitudes?

The first-stage fit replays the record through the unit's model with both damages at their
estimates. After the current leaves saturation the loop's own gain, its type (analog or digital),
the main stage's flow gain and the jack transducer's lag shape what follows; before
commissioning they are known only within their priors, so the late fit estimates them from the
late spool and the jack (a linear step about the prior, from one replay per unknown), and the
test judges what remains. Under the model, that is the sensors' white noise (and, where the jack
record is not the reading the loop closed on, the spool's answer to that difference); anything
the model does not contain (a worn main stage, leakage, a load, a sensor that lies) leaves
structure. Each residual is measured as its mean square over the variance it has in the model:

  spool_fit    the fitted samples (rest after burn-in, current-saturated phase)
  spool_late   the spool after the saturated phase, to the horizon
  jack         the jack from the rest to the horizon (its offset free)

In the model each ratio is 1 within a few per cent. The statistic is the largest ratio; above
the threshold (stored in the model file) the verdict is 'unknown', never a named fault level. So
is a unit whose fitted parameters lie far outside what the monitor knows of it (its tolerance
before commissioning, its baseline after): more than Z_OUTSIDE of their prior sigmas.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ehafdi_monitor.core.diagnosis.fit import Refinement
from ehafdi_monitor.core.diagnosis.replay import LAG_FLOOR_S, replay_variants, sensor_lag
from ehafdi_monitor.core.diagnosis.unit import UnitModel, bandwidth_hz
from ehafdi_physics.parameters import PHYSICAL_CHANGES, changed_parameters

DEFAULT_THRESHOLD = 2.0   # until a model file carries its calibrated threshold
Z_OUTSIDE = 5.0           # a unit parameter this many of its prior sigmas off: not this fault model
# The late unknowns, their finite-difference steps, and the prior sigma below which each is fixed.
LATE = ("amplifier_gain", "flow_gain", "intra_sample", "jack_lag_s")
LATE_STEPS = {"amplifier_gain": 1e-3, "flow_gain": 1e-3, "intra_sample": 0.05, "jack_lag_s": 5e-6}
# A commissioned baseline knows these to within a few hundredths of their tolerance: fixed there,
# each would cost one more replay of the whole horizon for nothing the test can see.
LATE_ACTIVE = {"amplifier_gain": 1e-3, "flow_gain": 1e-3, "intra_sample": 0.05, "jack_lag_s": 1e-5}
NAMES = {"feedback_wire": "feedback-wire stiffness", "spool_lag_s": "spool transducer lag",
         "amplifier_gain": "servo-amplifier gain", "flow_gain": "main-stage flow gain",
         "intra_sample": "loop sampling", "jack_lag_s": "jack transducer lag"}


def _normal_inverse(a: np.ndarray) -> np.ndarray:
    """(A'A)^-1 from A's singular values: positive semi-definite however ill-conditioned A is
    (the pseudo-inverse of A'A itself can round to negative variances)."""
    _, s, vt = np.linalg.svd(a, full_matrices=False)
    kept = s > s.max() * 1e-10 if s.size else s
    return (vt[kept].T / s[kept] ** 2) @ vt[kept]


@dataclass(frozen=True)
class LateFit:
    """The late unknowns fitted about their prior, and what the spool and jack then leave."""

    spool_late_residual_m: np.ndarray
    jack_residual_m: np.ndarray
    estimates: dict        # name -> (estimate, sigma, prior mean, prior sigma)
    covariance: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))


LATE_ITERATIONS = 4      # Gauss-Newton steps at most; one is enough within the tolerances
LATE_RESTEP = 10.0       # a step this many finite-difference steps long is linearised again


def _late_replays(h: dict, points: list, mean: dict, period: float) -> tuple[np.ndarray, np.ndarray]:
    """The horizon replayed at points of the late unknowns, in one kernel call: (jack reading,
    spool reading) rows, one per point."""
    variants, lags = [], []
    for point in points:
        physics, intra = h["physics"], min(max(point.get("intra_sample", mean["intra_sample"]), 0.0), 1.0)
        factors = {change: math.exp(point[name] - mean[name]) for name, change in
                   (("amplifier_gain", "amplifier_gain_factor"), ("flow_gain", "flow_gain_factor")) if name in point}
        if factors:     # a diverging iterate (a window far from the model) is held within each change's range
            physics = changed_parameters(physics, **{k: min(max(v, PHYSICAL_CHANGES[k].low), PHYSICAL_CHANGES[k].high)
                                                     for k, v in factors.items()})
        lag = point.get("jack_lag_s", mean["jack_lag_s"])
        variants.append((dataclasses.replace(physics, jack_sensor_bandwidth_hz=bandwidth_hz(lag)), intra))
        lags.append(lag)
    jack, spool = replay_variants(variants, h["gains"], h["command"], h["feedback"], h["n_pre"], h["state"],
                                  h["rate_hz"])
    if h["spool_lag_s"] <= LAG_FLOOR_S:    # none or a lead, which the kernel's low-pass is not
        spool = sensor_lag(spool, h["spool_lag_s"], period)
    return np.stack([sensor_lag(row, lag, period) for row, lag in zip(jack, lags)]), spool


def late_fit(fit: Refinement, unit: UnitModel | None, jack_sigma_m: float, free: tuple = ()) -> LateFit:
    """The late unknowns fitted about their prior (those in `free` without it) on the spool after
    the saturated phase and the jack, Gauss-Newton from the prior mean (one step unless a step is
    long); the jack's offset is free."""
    h = fit.horizon
    if not h:
        return LateFit(fit.spool_late_residual_m, fit.jack_residual_m, {})
    n_pre, burn_in, k_end, n = h["n_pre"], h["burn_in"], h["k_end"], h["n_horizon"]
    period = 1.0 / h["rate_hz"]
    mean = {name: (unit.value(name) if unit is not None else (1.0 if name == "intra_sample" else 0.0)) for name in LATE}
    sigma = {name: (unit.sigma(name) if unit is not None else 0.0) for name in LATE}
    active = [name for name in LATE if sigma[name] > LATE_ACTIVE[name] or name in free]
    late = slice(n_pre + k_end, n)
    extra = 0.0 if h["spool_extra_variance"] is None else h["spool_extra_variance"][n_pre + k_end:]
    if h.get("reading_error_m", 0.0) > 0.0:
        # the spool's answer to a reading error is correlated over answer_samples samples: weighed as
        # white at its own variance, it would be worth that many times what it says of the loop's
        # gains, and the loop's gain fitted to it (an error in its input) would read low
        extra = extra * h["answer_samples"]
    spool_var = fit.plateau_sigma_m ** 2 + extra
    spool_sd = np.sqrt(np.broadcast_to(spool_var, (n - n_pre - k_end,)))
    jack_extra = h.get("jack_extra_variance")      # the model jack's random walk on a reading error
    if jack_extra is not None:
        # a random walk is correlated over the rest of the window: weighed as white at its own
        # variance it would count each sample's share of it again, and bend the loop's gains to it
        jack_extra = jack_extra * (n - burn_in)
    jack_sd = np.sqrt(jack_sigma_m ** 2 + (0.0 if jack_extra is None else jack_extra[burn_in:n]))
    jack_sd = np.broadcast_to(jack_sd, (n - burn_in,))
    measured = np.concatenate([h["spool"][late] / spool_sd, h["jack_seen"][burn_in:n] / jack_sd])
    rows = np.isfinite(measured)
    n_spool = n - n_pre - k_end
    offset = np.concatenate([np.zeros(n_spool), 1.0 / jack_sd])

    def predicted(jack, spool):
        return np.concatenate([spool[late] / spool_sd, jack[burn_in:] / jack_sd])

    point = {name: mean[name] for name in active}
    base = predicted(sensor_lag(h["model_jack"], mean["jack_lag_s"], period), h["model_spool"])
    keep = [k for k, name in enumerate(active) if name not in free]
    prior = np.zeros((len(keep), len(active) + 1))
    for row, k in enumerate(keep):
        prior[row, k] = 1.0 / sigma[active[k]]
    delta = np.zeros(len(active) + 1)
    covariance = np.zeros((len(active) + 1,) * 2)
    relinearised = False
    for iteration in range(LATE_ITERATIONS if active else 1):
        moves, steps = [], []
        for name in active:
            step = LATE_STEPS[name]
            moved = dict(point)
            if name == "intra_sample" and point[name] + step > 1.0:   # a share within [0, 1]: step down
                step = -step
            moved[name] = point[name] + step
            moves.append(moved)
            steps.append(step)
        # the point itself too when linearised again about a new one: one kernel call per iteration
        jacks, spools = _late_replays(h, ([point] if relinearised else []) + moves, mean, period) if active \
            else ((), ())
        replays = [predicted(j, s) for j, s in zip(jacks, spools)]
        if relinearised:
            base = replays.pop(0)
        columns = [(replayed - base) / step for replayed, step in zip(replays, steps)]
        design = np.column_stack(columns + [offset])
        # prior rows: (point + d - mean) / sigma = 0 for each unknown that has a prior
        target = np.array([(mean[active[k]] - point[active[k]]) / sigma[active[k]] for k in keep])
        a = np.vstack([design[rows], prior])
        b = np.concatenate([(measured - base)[rows], target])
        delta, *_ = np.linalg.lstsq(a, b, rcond=None)
        covariance = _normal_inverse(a)
        long_step = any(abs(delta[k]) > LATE_RESTEP * LATE_STEPS[name] for k, name in enumerate(active))
        for k, name in enumerate(active):
            point[name] += float(delta[k])
        if not long_step or iteration == LATE_ITERATIONS - 1:
            break
        relinearised = True     # about the new point, whose replay comes with the next columns
        delta = np.zeros(len(active) + 1)
    corrected = measured - base - design @ delta
    estimates = {name: (point[name], float(math.sqrt(covariance[k, k])), mean[name], sigma[name])
                 for k, name in enumerate(active)}
    spool_late = corrected[:n_spool] * spool_sd
    jack_residual = corrected[n_spool:] * jack_sd
    return LateFit(spool_late, jack_residual, estimates, covariance[:len(active), :len(active)])


@dataclass(frozen=True)
class NoveltyTest:
    ratios: dict          # component -> mean square residual / noise variance
    statistic: float      # the largest ratio
    threshold: float
    jack_noise_m: float
    spool_noise_m: float
    outside: dict = field(default_factory=dict)    # unit parameter -> its distance from its prior, in sigmas
    late: LateFit | None = None

    @property
    def novel(self) -> bool:
        return not self.statistic <= self.threshold or bool(self.outside)   # NaN counts as novel

    @property
    def worst(self) -> str:
        return max(self.ratios, key=self.ratios.get)

    def reason(self) -> str:
        if not self.statistic <= self.threshold:
            return (f"residual {self.statistic:.3g} (of the {self.worst.replace('_', ' ')}) above the threshold "
                    f"{self.threshold:.3g}: the window does not fit the fault model")
        name, z = max(self.outside.items(), key=lambda item: abs(item[1]))
        return (f"the unit's {NAMES.get(name, name)} reads {z:+.1f} sigma from what the monitor knows of it: "
                f"outside the fault model")


def _ratio(residual, variance) -> float | None:
    held = np.isfinite(residual)
    if not held.any():
        return None
    kept = residual[held]
    if np.ndim(variance) == 0:
        return float(kept @ kept) / kept.size / float(variance)
    return float(np.mean(kept ** 2 / np.asarray(variance)[held]))


def novelty_test(fit: Refinement, jack_sigma_m: float, threshold: float = DEFAULT_THRESHOLD,
                 unit: UnitModel | None = None, free: tuple = ()) -> NoveltyTest:
    spool_sigma = fit.plateau_sigma_m
    late = late_fit(fit, unit, jack_sigma_m, free)
    ratios = {}
    fit_variance = spool_sigma ** 2 if fit.spool_fit_extra_variance is None else \
        spool_sigma ** 2 + fit.spool_fit_extra_variance
    late_variance = spool_sigma ** 2 if fit.spool_late_extra_variance is None else \
        spool_sigma ** 2 + fit.spool_late_extra_variance
    jack_variance = jack_sigma_m ** 2 if fit.jack_extra_variance is None else \
        jack_sigma_m ** 2 + fit.jack_extra_variance
    for name, residual, variance in (("spool_fit", fit.spool_fit_residual_m, fit_variance),
                                     ("spool_late", late.spool_late_residual_m, late_variance),
                                     ("jack", late.jack_residual_m, jack_variance)):
        value = _ratio(residual, variance)
        if value is not None:
            ratios[name] = value
    statistic = max(ratios.values()) if ratios else float("nan")
    outside = {}
    for name, (estimate, _, prior_mean, prior_sigma) in {**fit.nuisance, **late.estimates}.items():
        if name in free or not prior_sigma > 0.0:
            continue
        z = (estimate - prior_mean) / prior_sigma
        if abs(z) > Z_OUTSIDE:
            outside[name] = float(z)
    return NoveltyTest(ratios, statistic, float(threshold), jack_sigma_m, spool_sigma, outside, late)
