"""Prognosis of each fault from its diagnoses: damage now, growth rate, time to each threshold.

Pure (no rclpy): the monitor node and the offline tools feed the same objects. Method
(docs/prognostics.md):

- Degradation models, written about the reference time t0 (now), tau = t - t0:
  linear       damage(tau) = d + r * tau
  exponential  damage(tau) = d + r * (exp(k tau) - 1) / k,  k > 0
  d is the damage now, r the growth rate now. For a fixed k both are linear in (d, r), so the
  posterior is exact on a grid over k and over the extra scatter: Gaussian in (d, r) per cell.
- Noise of diagnosis i: its own sigma_i plus an unmodelled scatter s_x (one per segment),
  variance sigma_i^2 + s_x^2; s_x is marginalised on a grid relative to the median sigma.
- Model choice by Bayesian evidence: flat prior on (d, r), k * span uniform on (0, K], even
  prior odds; the Occam factor of k keeps short or straight histories linear, and the
  exponential model needs min_exponential_diagnoses; its probability is also taken without
  the diagnosis that favours it most, and the lower value kept, so one window cannot switch
  the model. The reported model is the more probable one; the predictions average both by
  their probability (model_averaging, the default: pure selection made the intervals of early
  accelerating lives far too narrow).
- Outliers: each new diagnosis is tested against the posterior predictive (its own sigma,
  the scatter and the parameter uncertainty); beyond outlier_z it is held as suspect, never
  fitted. Points already fitted are re-checked leave-one-out.
- Segments: shift_confirm consecutive suspects on the same side that lie on one line within
  their noise are a real level change (below: maintenance); a new segment starts from them.
  4 x shift_confirm consecutive suspects start one in any case, so the prognoser never stays
  blind.
- Cost: the grid is refit once the diagnoses since the last fit reach refit_fraction of those
  fitted; each one in between is taken into the last fit exactly (a Kalman step per cell, the
  cell weighted by its predictive density), and a fit moves exactly to any reference time.
- Time to threshold: posterior samples of (d, r, k) give crossing times; reported as median
  and 5-95 % interval only when the rate is significantly positive and the crossing lies
  within the horizon, else "not predicted" with the reason.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Iterable, Mapping, Sequence

import numba
import numpy as np

FAULTS = ("clogging", "gain_loss")
LINEAR, EXPONENTIAL, NO_MODEL = "linear", "exponential", "none"
DIAGNOSED = "diagnosed"                       # the only verdict whose magnitude is used

# what update() did with a diagnosis
ACCEPTED = "accepted"                          # fitted
SUSPECT = "suspect"                            # held: far from the prediction, not fitted
NEW_SEGMENT = "new_segment"                    # confirmed a level change; a new segment began
IGNORED = "ignored"                            # not a usable diagnosis (verdict, NaN, repeated time)
OUTCOMES = (ACCEPTED, SUSPECT, NEW_SEGMENT, IGNORED)

# why a segment began
SEGMENT_START, SEGMENT_MAINTENANCE, SEGMENT_INCREASE, SEGMENT_CLOCK = (
    "start", "maintenance", "step_increase", "time_went_back")

# the diagnoses' variance about the damage over their own sigma^2: 1/64 ... 1024 (their scatter
# from an eighth to 32 times the sigma they state)
_NOISE_GRID = 4.0 ** np.arange(-3, 6)
# diffusion over the segment's mean rate: 0 and 4^-7 ... 1 x the largest event size
_PROCESS_GRID = np.concatenate([[0.0], 4.0 ** np.arange(-7, 1)])
_ALIVE_LOG = 25.0               # noise cells more than e^25 below the best one are not fitted
_SCREEN_CELLS = 6               # growth cells of the coarse grid that screens the noise cells
_HOLD_BACK = 0.02               # exponential probability an update between fits may hold back
_DIFFUSION_PRIOR_POWER = 0.5    # the diffusion prior's weights: sqrt(q) to this power (_process_log_prior)
_GROWTH_CELLS = 24
_SCREEN_Z = 3.5              # fitted points beyond this (robust scale) get a leave-one-out test


@dataclass(frozen=True)
class PrognosisConfig:
    """Settings of the prognoser; the defaults are the ones evaluated in docs/prognostics.md."""
    thresholds_pct: tuple = (10.0, 15.0)       # levels 2 and 3 start here
    end_of_life_pct: float = 15.0
    outlier_z: float = 5.0                     # predictive |z| beyond which a diagnosis is suspect
    shift_confirm: int = 3                     # consecutive agreeing suspects that make a segment
    window: int = 400                          # most recent diagnoses kept per segment
    min_diagnoses: int = 4                     # fewer: no prediction
    min_exponential_diagnoses: int = 8         # fewer: the exponential model is not considered
    linear_prior: float = 0.5                  # prior probability of the linear model
    max_growth_over_span: float = 6.0          # prior: k * data span uniform on (0, this]
    max_extrapolation: float = 5.0             # no crossing predicted further ahead than this x span
    horizon_h: float | None = None             # and none further ahead than this (None: no limit)
    significance: float = 0.05                 # rate must be > 0 with probability 1 - this
    samples: int = 2000                        # posterior samples for the crossing times
    model_averaging: bool = True               # predict from both models by their probability
    min_sigma_pct: float = 1e-3                # floor on a diagnosis's sigma
    refit_fraction: float = 0.05               # regrid (refit) once the diagnoses accepted since the
                                               # last fit reach this fraction of those fitted (0: every one)
    seed: int = 0
    random_growth: bool = True                 # the damage grows at random about its trend (diffusion)
    wear_events: float = 30.0                  # a life is at least this many wear events: the largest
                                               # event is end_of_life_pct / wear_events
    damage_floor_pct: float = 1.0              # nothing is predicted unless the damage exceeds this
                                               # with probability 1 - significance (a fault counts
                                               # from 1 % in the cascade's NN1)

    def __post_init__(self):
        problems = []
        if not self.thresholds_pct or not all(math.isfinite(float(h)) for h in self.thresholds_pct):
            problems.append("thresholds_pct must be finite numbers")
        if not math.isfinite(self.end_of_life_pct):
            problems.append("end_of_life_pct must be finite")
        if not self.outlier_z > 0:
            problems.append("outlier_z must be > 0")
        if self.shift_confirm < 1 or self.window < 2 or self.min_diagnoses < 2:
            problems.append("shift_confirm >= 1, window >= 2 and min_diagnoses >= 2")
        if not 0.0 < self.linear_prior < 1.0:
            problems.append("linear_prior must lie in (0, 1)")
        if not 0.0 < self.significance < 0.5:
            problems.append("significance must lie in (0, 0.5)")
        if self.max_growth_over_span <= 0 or self.max_extrapolation <= 0 or self.samples < 100:
            problems.append("max_growth_over_span > 0, max_extrapolation > 0, samples >= 100")
        if self.horizon_h is not None and not self.horizon_h > 0:
            problems.append("horizon_h must be > 0 or None")
        if not 0.0 <= self.refit_fraction < 1.0:
            problems.append("refit_fraction must lie in [0, 1)")
        if not self.wear_events >= 1:
            problems.append("wear_events must be >= 1")
        if not (math.isfinite(self.damage_floor_pct) and self.damage_floor_pct >= 0):
            problems.append("damage_floor_pct must be finite and >= 0")
        if problems:
            raise ValueError("PrognosisConfig: " + "; ".join(problems))

    @property
    def all_thresholds_pct(self) -> tuple:
        """The thresholds and the end of life, sorted, without repeats."""
        return tuple(sorted({float(h) for h in self.thresholds_pct} | {float(self.end_of_life_pct)}))


# ---- value objects -------------------------------------------------------------------------

@dataclass(frozen=True)
class ThresholdPrediction:
    """When the damage reaches threshold_pct: median time and 5-95 % interval (absolute hours),
    or all three None with the reason it is not predicted."""
    threshold_pct: float
    time_h: float | None
    low_h: float | None
    high_h: float | None
    reached: bool                              # the damage now is at or above the threshold
    reason: str = ""                           # empty when predicted

    @property
    def predicted(self) -> bool:
        return self.time_h is not None

    def remaining_h(self, now_h: float) -> float | None:
        """Median time from now_h to the crossing (negative once past), None if not predicted."""
        return None if self.time_h is None else self.time_h - now_h


@dataclass(frozen=True)
class FaultPrognosis:
    """One fault's state at t_h: damage and rate with standard uncertainties, the model, and a
    prediction per threshold. NaN where not estimable (too few diagnoses)."""
    fault: str
    t_h: float
    damage_pct: float
    damage_sigma_pct: float
    rate_pct_per_h: float
    rate_sigma_pct_per_h: float
    model: str                                 # 'linear' | 'exponential' | 'none'
    model_probability: float                   # posterior probability of that model
    growth_per_h: float                        # k of the exponential model (0 for linear)
    noise_scale: float                         # the diagnoses' scatter about the damage over their sigma
    diagnoses_used: int                        # fitted in the current segment
    outliers: int                              # diagnoses rejected in the current segment
    segment: int                               # segments begun so far (0 = the first)
    segment_start_h: float
    segment_reason: str
    thresholds: tuple = field(default_factory=tuple)   # ThresholdPrediction, sorted by threshold
    end_of_life_pct: float = 15.0
    damage_low_pct: float = math.nan           # the damage's lower 95 % bound (its 5 % quantile)
    diffusion_pct2_per_h: float = math.nan     # randomness of the growth: variance of the damage per hour

    @property
    def end_of_life(self) -> ThresholdPrediction:
        return self.threshold(self.end_of_life_pct)

    def threshold(self, threshold_pct: float) -> ThresholdPrediction:
        for prediction in self.thresholds:
            if abs(prediction.threshold_pct - threshold_pct) < 1e-9:
                return prediction
        raise KeyError(f"no prediction for the threshold {threshold_pct:g} %")


@dataclass(frozen=True)
class Prognosis:
    """All faults of one actuator at t_h."""
    t_h: float
    faults: Mapping[str, FaultPrognosis]

    def __getitem__(self, fault: str) -> FaultPrognosis:
        return self.faults[fault]


# ---- the posterior of one segment ------------------------------------------------------------

@dataclass(frozen=True)
class _Posterior:
    """The grid posterior of one segment about t_ref. Rows: the growth k (row 0 linear); columns:
    the noise cells, each a noise factor f (a diagnosis of sigma s scatters about the damage with
    variance f s^2) and a diffusion q (the variance per hour of the damage's own random growth at
    t_ref, growing as the rate does: q e^(k tau)). In each cell,
    (d, r) is Gaussian: d the damage at t_ref (the process, not the curve), r the rate then."""
    t_ref: float
    span: float
    growth: np.ndarray                         # k per grid row (row 0: linear)
    noise: np.ndarray                          # f per grid column
    weight: np.ndarray                         # posterior probability per cell (rows x cols)
    d_hat: np.ndarray
    r_hat: np.ndarray
    cov: np.ndarray                            # (rows, cols, 2, 2)
    p_linear: float
    t_first: float = math.nan                  # the first diagnosis fitted
    process: np.ndarray | None = None          # q per cell (rows x cols) at t_ref; None: all 0
    held_back: float = 0.0                     # exponential probability the last with_diagnosis held back

    @property
    def model(self) -> str:
        return LINEAR if self.p_linear >= 0.5 else EXPONENTIAL

    @property
    def diffusion(self) -> np.ndarray:
        return np.zeros(self.weight.shape) if self.process is None else self.process

    def cells(self, averaging: bool) -> np.ndarray:
        """Cell weights used for prediction: the chosen model's, or both models'."""
        w = self.weight.copy()
        if not averaging:
            if self.model == LINEAR:
                w[1:] = 0.0
            else:
                w[0] = 0.0
        return w / w.sum()

    def moments(self, averaging: bool):
        """Mean and standard deviation of damage and rate now (mixture over the cells)."""
        w = self.cells(averaging)
        out = []
        for mean, var in ((self.d_hat, self.cov[..., 0, 0]), (self.r_hat, self.cov[..., 1, 1])):
            m = float((w * mean).sum())
            v = float((w * (var + mean ** 2)).sum()) - m * m
            out += [m, math.sqrt(max(v, 0.0))]
        return out

    def predictive(self, t_h: float, s: float) -> tuple:
        """Mean and variance of a diagnosis at t_h (sigma s) under this posterior, both models by
        their probability: the cells' mixture, with each cell's noise and, ahead of t_ref, the
        random growth until t_h."""
        p = self.at(t_h)
        w = self.weight
        spread = p.cov[..., 0, 0] + self.noise[None, :] * (s * s)
        mean = float((w * p.d_hat).sum())
        return mean, float((w * (spread + p.d_hat ** 2)).sum()) - mean * mean

    def at(self, t_ref: float) -> "_Posterior":
        """The same posterior about another reference time. Each cell's mean path is fixed by
        (d, r, k), so the damage and rate at t_ref are linear in those at self.t_ref:
        d' = d + r (exp(k dt) - 1) / k, r' = r exp(k dt); ahead (dt > 0) the damage also takes the
        random growth of the interval, variance q (exp(k dt) - 1) / k, and q grows to q exp(k dt).
        The cell weights stay."""
        dt = float(t_ref) - self.t_ref
        if dt == 0.0:
            return self
        phi = _basis_samples(self.growth, dt)[:, None]                      # (rows, 1)
        grow = np.exp(np.clip(self.growth * dt, -700.0, 700.0))[:, None]
        # A C A' with A = [[1, phi], [0, grow]], element by element
        c = self.cov
        top = (c[..., 0, 0] + phi * c[..., 1, 0], c[..., 0, 1] + phi * c[..., 1, 1])    # row 0 of A C
        cov = np.empty(c.shape)
        cov[..., 0, 0] = top[0] + top[1] * phi
        cov[..., 0, 1] = top[1] * grow
        cov[..., 1, 0] = grow * c[..., 1, 0] + grow * c[..., 1, 1] * phi
        cov[..., 1, 1] = grow * c[..., 1, 1] * grow
        process = self.process
        if process is not None and dt > 0:
            cov[..., 0, 0] += process * phi
            process = process * grow
        return _Posterior(t_ref=float(t_ref), span=self.span, growth=self.growth, noise=self.noise,
                          weight=self.weight, d_hat=self.d_hat + phi * self.r_hat, r_hat=grow * self.r_hat,
                          cov=cov, p_linear=self.p_linear, t_first=self.t_first, process=process)

    def with_diagnosis(self, t_h: float, y: float, s: float) -> "_Posterior":
        """The posterior after one more diagnosis (later than t_ref), on this fit's grid: the
        posterior is moved to t_h (the random growth of the interval with it), then in each cell
        the Gaussian of (d, r) takes the diagnosis of d as a Kalman update does, and the cell's
        weight is multiplied by the diagnosis's predictive density there. Exact given the grid;
        the grid itself (k over the span, the noise cells over the data's scale) is renewed at the
        next fit."""
        p = self.at(max(float(t_h), self.t_ref))
        c = p.cov
        ch0, ch1 = c[..., 0, 0], c[..., 1, 0]                    # C h, h = (1, 0)
        variance = ch0 + self.noise[None, :] * (s * s)
        error = y - p.d_hat
        g0, g1 = ch0 / variance, ch1 / variance
        cov = c.copy()
        cov[..., 0, 0] -= g0 * ch0
        cov[..., 0, 1] -= g0 * c[..., 0, 1]
        cov[..., 1, 0] -= g1 * ch0
        cov[..., 1, 1] -= g1 * c[..., 0, 1]
        with np.errstate(divide="ignore"):
            log_weight = np.log(self.weight) - 0.5 * (error * error / variance + np.log(variance))
        weight = np.exp(log_weight - log_weight.max())
        weight /= weight.sum()
        # One diagnosis must not switch the model (fit_segment's single-point rule): until the
        # next fit, the exponential model keeps at most the probability it had without this one.
        p_exp_before = 1.0 - self.p_linear
        held_back = 0.0
        if 0.0 < p_exp_before < 1.0 and weight[1:].sum() > p_exp_before:
            held_back = float(weight[1:].sum()) - p_exp_before
            for rows, mass in ((slice(0, 1), 1.0 - p_exp_before), (slice(1, None), p_exp_before)):
                shape = np.exp(log_weight[rows] - log_weight[rows].max())   # both models had mass
                weight[rows] = mass * shape / shape.sum()
        return _Posterior(t_ref=p.t_ref, span=max(self.span, float(t_h) - self.t_first), growth=self.growth,
                          noise=self.noise, weight=weight, d_hat=p.d_hat + g0 * error,
                          r_hat=p.r_hat + g1 * error, cov=cov, p_linear=float(weight[0].sum()),
                          t_first=self.t_first, process=p.process, held_back=held_back)

    def sample(self, n: int, rng: np.random.Generator, averaging: bool):
        """(d, r, k, f, q) samples: a cell by its weight, then (d, r) from its Gaussian."""
        return self.sample_with(draws(n, rng), averaging)

    def sample_with(self, random, averaging: bool):
        """sample() from given random numbers (from draws()): the same numbers give samples that
        move smoothly with the posterior."""
        u, z1, z2 = random[:3]
        n = u.size
        cdf = np.cumsum(self.cells(averaging).ravel())
        # sorted uniforms: the samples in each cell are the uniforms below its cdf
        counts = np.diff(np.searchsorted(u, cdf * (1.0 / cdf[-1]), side="right"), prepend=0)
        counts[-1] += n - counts.sum()                 # rounding of the last cdf value
        idx = np.repeat(np.arange(cdf.size), counts)
        columns = self.weight.shape[1]
        d, r = _cell_samples(idx, z1, z2, self.d_hat.ravel(), self.r_hat.ravel(), self.cov.reshape(-1, 2, 2))
        return d, r, self.growth[idx // columns], self.noise[idx % columns], self.diffusion.ravel()[idx]


def draws(n: int, rng: np.random.Generator) -> tuple:
    """The random numbers of n posterior samples: sorted uniforms (the cell), two normals (d, r),
    and a normal and a uniform for the random growth's first passage."""
    return np.sort(rng.random(n)), rng.standard_normal(n), rng.standard_normal(n), rng.standard_normal(n), rng.random(n)


def _basis(k: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """(exp(k tau) - 1) / k per (k, tau), tau itself where k = 0."""
    k = np.asarray(k, dtype=float)
    kt = np.clip(np.multiply.outer(k, tau), -700.0, 700.0)
    safe_k = np.where(k == 0.0, 1.0, k)
    with np.errstate(over="ignore", invalid="ignore"):
        phi = np.expm1(kt) / np.expand_dims(safe_k, -1)
    return np.where(np.expand_dims(k, -1) == 0.0, np.broadcast_to(tau, phi.shape), phi)


def _grid_fit(tau, yc, s2, growth, log_prior_growth, noise, process, active=None):
    """Per (k, noise) cell: generalised least squares of (d, r) with the damage's random growth
    in the covariance, the log posterior and the covariance of (d, r). The noise cells are the
    noise factors (outer) times the diffusion values (inner); q = 0 is weighted least squares.
    active: the noise cells to fit (None: all); the others get no probability."""
    phi = _basis(growth, tau)                                  # (K, n)
    columns = noise.size * process.size
    on = np.ones(columns, dtype=np.bool_) if active is None else active
    sums = _process_sums(yc, s2, phi, noise, process, _rate_shape(growth, tau), on)      # (7, K, X, Q)
    sy, shy0, shy1, sh00, sh01, sh11, logdet = (a.reshape(growth.size, -1) for a in sums)
    det = np.maximum(sh00 * sh11 - sh01 ** 2, 1e-300)
    d_hat = (sh11 * shy0 - sh01 * shy1) / det
    r_hat = (sh00 * shy1 - sh01 * shy0) / det
    chi2 = np.maximum(sy - d_hat * shy0 - r_hat * shy1, 0.0)
    log_evidence = -0.5 * chi2 - 0.5 * logdet - 0.5 * np.log(det)
    log_prior_noise = np.tile(_process_log_prior(process), noise.size) - math.log(noise.size)
    log_post = log_evidence + log_prior_growth[:, None] + log_prior_noise[None, :]
    cov = np.empty(det.shape + (2, 2))
    cov[..., 0, 0], cov[..., 1, 1] = sh11 / det, sh00 / det
    cov[..., 0, 1] = cov[..., 1, 0] = -sh01 / det
    log_post[:, ~on] = -np.inf
    return log_post, d_hat, r_hat, cov


@numba.njit(cache=True)
def _process_sums(y, s2, phi, noise, process, shape, active):
    """The sufficient sums of the generalised least squares of y = d + r phi + W + e, per cell
    (k row, noise factor, diffusion): W the random growth pinned at the reference (W = 0 there), of
    variance q (-phi) at a diagnosis before it (independent increments in the operational time
    phi), e the diagnosis noise, variance noise s2. q is the diffusion value times the row's
    shape (the rate at the reference over its mean over the diagnoses). A Kalman filter on W runs from the reference back
    to the oldest diagnosis over y and both columns of the design (1, phi) at once (the augmented
    filter of de Jong 1991): the sums of their innovations' products over the innovation variance,
    and the log determinant of the covariance. Needs tau <= 0 in time order. Inactive cells
    (active, per noise cell) are left at zero."""
    rows, n = phi.shape
    out = np.zeros((7, rows, noise.size, process.size))
    for a in range(rows):
        for b in range(noise.size):
            for c in range(process.size):
                if not active[b * process.size + c]:
                    continue
                q = process[c] * shape[a]
                var, my, m1, m2, u_prev = 0.0, 0.0, 0.0, 0.0, 0.0
                sy = shy0 = shy1 = sh00 = sh01 = sh11 = logdet = 0.0
                product = 1.0                      # of the innovation variances, taken to the log in chunks
                for i in range(n - 1, -1, -1):
                    u = -phi[a, i]
                    if u > u_prev:
                        var += q * (u - u_prev)
                        u_prev = u
                    e2 = s2[i] * noise[b]
                    f = var + e2
                    inv = 1.0 / f
                    vy, v1, v2 = y[i] - my, 1.0 - m1, phi[a, i] - m2
                    sy += vy * vy * inv
                    shy0 += v1 * vy * inv
                    shy1 += v2 * vy * inv
                    sh00 += v1 * v1 * inv
                    sh01 += v1 * v2 * inv
                    sh11 += v2 * v2 * inv
                    product *= f
                    if product > 1e150 or product < 1e-150:
                        logdet += math.log(product)
                        product = 1.0
                    gain = var * inv
                    my += gain * vy
                    m1 += gain * v1
                    m2 += gain * v2
                    var = var * e2 * inv
                logdet += math.log(product)
                out[0, a, b, c], out[1, a, b, c], out[2, a, b, c] = sy, shy0, shy1
                out[3, a, b, c], out[4, a, b, c], out[5, a, b, c], out[6, a, b, c] = sh00, sh01, sh11, logdet
    return out


def _process_log_prior(process: np.ndarray) -> np.ndarray:
    """Prior of the diffusion values: weights in proportion to q^(1/4) on the geometric grid (q = 0
    weighted as the first value), half-way in log between a prior uniform in log q and one uniform
    in sqrt(q). Uniform in log q pulls the diffusion to zero where the diagnoses cannot tell it from
    their noise (Gelman 2006), and with it the end-of-life intervals of a rough growth; uniform in
    sqrt(q) pushes it up to the grid's top there, widening the intervals of smooth growth and
    letting a window just under the gate move the damage now."""
    if process.size == 1:
        return np.zeros(1)
    sd = np.sqrt(process)
    weight = np.where(process > 0, sd ** _DIFFUSION_PRIOR_POWER, sd[1] ** _DIFFUSION_PRIOR_POWER)
    return np.log(weight / weight.sum())


def _process_grid(t: np.ndarray, y: np.ndarray, s: np.ndarray, config: PrognosisConfig) -> np.ndarray:
    """The diffusion values of the grid (the variance per hour of the damage's random growth,
    averaged over the diagnoses). Wear is many small events: a gamma process of mean rate r and
    event size b has the variance rate b r. The largest event is a wear_events-th of the end of
    life (a life of fewer events is a shock, which a segment handles), r the segment's mean rate
    (its straight-line slope); no growth, no randomness (q = 0 only)."""
    if not config.random_growth:
        return np.zeros(1)
    w = 1.0 / (s * s)
    tm = float((w * t).sum() / w.sum())
    slope = float((w * (t - tm) * y).sum() / (w * (t - tm) ** 2).sum())
    cap = config.end_of_life_pct / config.wear_events * max(slope, 0.0)
    return cap * _PROCESS_GRID if cap > 0 else np.zeros(1)


def _rate_shape(growth: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Per growth row: the rate at the reference over its mean over the diagnoses (1 for the
    linear row), so that a diffusion value is the mean over the diagnoses in every row."""
    lo, hi = float(tau.min()), float(tau.max())
    out = np.ones(growth.size)
    k = growth[growth > 0]
    if k.size and hi > lo:
        out[growth > 0] = k * (hi - lo) / (np.exp(np.clip(k * hi, -700, 700)) - np.exp(np.clip(k * lo, -700, 700)))
    return out


def fit_segment(t_h, damage_pct, sigma_pct, t_ref: float, config: PrognosisConfig,
                robust_model: bool = True) -> _Posterior:
    """The grid posterior of one segment's diagnoses (at least two distinct times, in time order,
    none after t_ref).

    The growth grid is refined around the posterior mass until it spans enough cells, so a
    sharp posterior in k is not collapsed onto one cell (which would make intervals too narrow).
    Only the noise cells that a coarse grid (linear and _SCREEN_CELLS growth cells) leaves alive
    (within e^25 of the best) are fitted.
    """
    t = np.asarray(t_h, dtype=float)
    y = np.asarray(damage_pct, dtype=float)
    s = np.maximum(np.asarray(sigma_pct, dtype=float), config.min_sigma_pct)
    n = t.size
    span = float(t.max() - t.min()) if n else 0.0
    if n < 2 or span <= 0.0:
        raise ValueError("fit_segment needs at least two diagnoses at different times")
    tau = t - t_ref
    noise = _NOISE_GRID
    process = _process_grid(t, y, s, config)
    y0 = float(np.median(y))                                   # centred: chi2 without cancellation
    yc = y - y0
    s2 = s * s
    u_max = config.max_growth_over_span
    lo, hi, cells = 0.0, u_max, (_GROWTH_CELLS if n >= config.min_exponential_diagnoses else 0)
    active = None
    if process.size > 1:
        # the noise cells that can carry mass, from the linear model and a coarse growth grid
        u = u_max * (np.arange(_SCREEN_CELLS if cells else 0) + 0.5) / _SCREEN_CELLS
        screen, *_ = _grid_fit(tau, yc, s2, np.concatenate([[0.0], u / span]), np.zeros(u.size + 1), noise, process)
        best = screen.max(0)
        active = best >= best.max() - _ALIVE_LOG
    for _ in range(4):
        width = (hi - lo) / max(cells, 1)
        u = lo + width * (np.arange(cells) + 0.5)
        growth = np.concatenate([[0.0], u / span])
        log_prior = np.full(growth.shape, math.log(config.linear_prior))
        # prior density of u uniform on (0, u_max]: each cell carries width / u_max
        log_prior[1:] = math.log(1.0 - config.linear_prior) + math.log(width / u_max)
        log_post, d_hat, r_hat, cov = _grid_fit(tau, yc, s2, growth, log_prior, noise, process, active)
        if cells == 0:
            break
        exp_mass = np.exp(log_post[1:] - log_post[1:].max()).sum(1)
        alive = np.flatnonzero(exp_mass > 1e-9 * exp_mass.max())
        if alive.size >= 12:
            break
        lo, hi = max(0.0, u[alive[0]] - width), min(u_max, u[alive[-1]] + width)
        cells = 32
    weight = np.exp(log_post - log_post.max())
    weight /= weight.sum()
    columns = np.repeat(noise, process.size)                   # each column's noise factor, and its diffusion
    diffusion = np.tile(process, noise.size)[None, :] * _rate_shape(growth, tau)[:, None]
    if robust_model and cells and n > config.min_exponential_diagnoses and weight[1:].sum() > 1e-3:
        def p_linear_without(keep):          # on this fit's grid
            lp, *_ = _grid_fit(tau[keep], yc[keep], s2[keep], growth, log_prior, noise, process, active)
            w = np.exp(lp - lp.max())
            return float(w[0].sum() / w.sum())
        weight = _single_point_proof(weight, log_post, t, y, s, tau, growth, columns, d_hat + y0, r_hat,
                                     p_linear_without)
    kept = np.flatnonzero(weight.max(0) > 0.0)                 # the noise cells with mass: less to move
    return _Posterior(t_ref=float(t_ref), span=span, growth=growth, noise=columns[kept], weight=weight[:, kept],
                      d_hat=d_hat[:, kept] + y0, r_hat=r_hat[:, kept], cov=cov[:, kept],
                      p_linear=float(weight[0].sum()), t_first=float(t.min()),
                      process=diffusion[:, kept] if config.random_growth else None)


def _single_point_proof(weight, log_post, t, y, s, tau, growth, noise, d_hat, r_hat, p_linear_without):
    """The exponential model's probability once the diagnosis that most favours it is left out,
    if lower: one window (a last point has the most leverage on curvature) must not switch
    the model. The (d, r) posteriors per cell keep every diagnosis."""
    i_lin = int(np.argmax(weight[0]))
    i_exp, j_exp = np.unravel_index(np.argmax(weight[1:]), weight[1:].shape)
    i_exp += 1
    r_lin = y - d_hat[0, i_lin] - r_hat[0, i_lin] * tau
    r_exp = y - d_hat[i_exp, j_exp] - r_hat[i_exp, j_exp] * _basis(growth[i_exp:i_exp + 1], tau)[0]
    gain = r_lin ** 2 / (s ** 2 * noise[i_lin]) - r_exp ** 2 / (s ** 2 * noise[j_exp])
    keep = np.arange(t.size) != int(np.argmax(gain))
    if np.ptp(t[keep]) <= 0:
        return weight
    p_exp = float(weight[1:].sum())
    p_exp_without = 1.0 - p_linear_without(keep)
    if p_exp_without >= p_exp:
        return weight
    # each model's cells keep their shape (from log_post: a model's weights may underflow to 0)
    out = np.empty_like(weight)
    for rows, mass in ((slice(0, 1), 1.0 - p_exp_without), (slice(1, None), p_exp_without)):
        shape = np.exp(log_post[rows] - log_post[rows].max())
        out[rows] = mass * shape / shape.sum()
    return out / out.sum()


def crossing_times(threshold_pct: float, d, r, k, q=None, random=None) -> np.ndarray:
    """Time from t_ref at which each sampled trajectory reaches threshold_pct: +inf if it never
    does (rate <= 0), -inf if it lies below the threshold at every past time. With a diffusion q
    (variance per hour of the damage's random growth, growing as the rate does) the time is the
    first passage of the random growth: in the operational time w = (exp(k tau) - 1) / k the
    damage is d + r w plus a Brownian motion of variance q w, whose first passage to a gap g is
    inverse Gaussian of mean g / r and shape g^2 / q; random: (normal, uniform) per sample for
    drawing it (Michael, Schucany and Haas 1976). Without q, the mean path's crossing."""
    d, r, k = (np.ascontiguousarray(a, dtype=float).ravel() for a in (d, r, k))
    if q is None:
        q, z, u = np.zeros(d.size), np.zeros(d.size), np.zeros(d.size)
    else:
        q = np.ascontiguousarray(q, dtype=float).ravel()
        z, u = (np.ascontiguousarray(a, dtype=float).ravel() for a in random)
    return _crossing_times(float(threshold_pct), d, r, k, q, z, u).reshape(np.shape(d))


# Compiled: the forecast of every fault runs these on its 2,000 samples at each diagnosis, where
# numpy's masks and temporaries cost several times the arithmetic.

@numba.njit(cache=True)
def _crossing_times(threshold, d, r, k, q, z, u):
    out = np.full(d.size, np.inf)
    for i in range(d.size):
        if r[i] > 0.0:
            gap = threshold - d[i]
            w = gap / r[i]
            if gap > 0.0 and q[i] > 0.0:
                shape = gap * gap / q[i]
                y = z[i] * z[i]
                w = w + (w * w * y - w * math.sqrt(4.0 * w * shape * y + w * w * y * y)) / (2.0 * shape)
                w = max(w, 1e-300)
                if u[i] > (gap / r[i]) / (gap / r[i] + w):
                    w = (gap / r[i]) ** 2 / w
            if k[i] == 0.0:
                out[i] = w
            elif k[i] > 0.0:
                arg = 1.0 + k[i] * w
                out[i] = math.log(arg) / k[i] if arg > 0.0 else -np.inf
    return out


def warm_up() -> None:
    """Load the compiled forecast helpers now, not at a monitor's first prognosis (a few tenths
    of a second from numba's cache)."""
    one = np.ones(1)
    _crossing_times(2.0, one, one, one, one, one, one)
    _process_sums(one, one, -np.ones((1, 1)), one, one, one, np.ones(1, dtype=np.bool_))
    _cell_samples(np.zeros(1, dtype=np.int64), one, one, one, one, np.ones((1, 2, 2)))


@numba.njit(cache=True)
def _cell_samples(idx, z1, z2, d_hat, r_hat, cov):
    """(d, r) of each sample from its cell's Gaussian: mean plus the Cholesky factor times (z1, z2)."""
    d, r = np.empty(idx.size), np.empty(idx.size)
    for i in range(idx.size):
        c = cov[idx[i]]
        l11 = math.sqrt(max(c[0, 0], 0.0))
        l21 = c[0, 1] / l11 if l11 > 0.0 else 0.0
        l22 = math.sqrt(max(c[1, 1] - l21 * l21, 0.0))
        d[i] = d_hat[idx[i]] + l11 * z1[i]
        r[i] = r_hat[idx[i]] + l21 * z1[i] + l22 * z2[i]
    return d, r


# ---- one fault -----------------------------------------------------------------------------

class FaultPrognoser:
    """The prognosis of one fault, fed one diagnosis at a time (update) or in batch (extend).

    Memory is bounded: the last `window` fitted diagnoses of the current segment plus at most
    `window` suspects.
    """

    def __init__(self, fault: str = FAULTS[0], config: PrognosisConfig | None = None):
        self.fault = fault
        self.config = config or PrognosisConfig()
        self.segment = -1
        self.updates = 0
        self.ignored = 0
        self.fits = 0                          # grid fits made (refits), for the cost
        self.last_t_h: float | None = None
        self._start_segment(math.nan, SEGMENT_START)

    # -- state ---------------------------------------------------------------------------

    def _start_segment(self, t_h: float, reason: str) -> None:
        self.segment += 1
        self.segment_start_h = t_h
        self.segment_reason = reason
        self._t: deque = deque(maxlen=self.config.window)
        self._y: deque = deque(maxlen=self.config.window)
        self._s: deque = deque(maxlen=self.config.window)
        self._suspects: deque = deque(maxlen=self.config.window)
        self.outliers = 0
        self._posterior: _Posterior | None = None
        self._since_fit = 0                    # diagnoses accepted since the last fit
        self._fit_seed: list = []
        self._fit_draws = None                 # the forecast's random numbers, per fit
        self._forecast: _Forecast | None = None

    def reset(self, t_h: float = math.nan, reason: str = SEGMENT_START) -> None:
        """Forget the current segment (for example after a known repair)."""
        self._start_segment(t_h, reason)

    @property
    def diagnoses_used(self) -> int:
        return len(self._t)

    def _seed(self, salt: int) -> list:
        # from the window's content, so a replay from the history gives the same answers
        def micro(t):
            return int(round(abs(t) * 1e6)) % 2 ** 32 if math.isfinite(t) else 0
        last = self._t[-1] if self._t else math.nan
        return [self.config.seed, salt, len(self._t), micro(last), micro(self.segment_start_h)]

    def _refit(self) -> None:
        t = np.fromiter(self._t, float)
        self._posterior = None
        self._forecast = None
        self._since_fit = 0
        self._fit_seed = self._seed(3)
        self._fit_draws = None
        self.fits += 1
        if t.size >= 2 and t.max() > t.min():
            self._posterior = fit_segment(t, np.fromiter(self._y, float), np.fromiter(self._s, float),
                                          t_ref=float(t[-1]), config=self.config)

    def _predictive_z(self, t_h: float, y: float, s: float, posterior: _Posterior | None = None) -> float:
        """How far a diagnosis lies from the posterior's prediction, in predictive sigmas."""
        mean, variance = (posterior or self._posterior).predictive(t_h, s)
        return (y - mean) / math.sqrt(max(variance, 1e-300))

    # -- input ---------------------------------------------------------------------------

    def update(self, t_h: float, magnitude_pct: float, sigma_pct: float,
               verdict: str = DIAGNOSED) -> str:
        """Take one diagnosis; returns what was done with it (one of OUTCOMES)."""
        if (verdict != DIAGNOSED or t_h is None or magnitude_pct is None or sigma_pct is None
                or not all(math.isfinite(float(v)) for v in (t_h, magnitude_pct, sigma_pct))
                or sigma_pct < 0):
            self.ignored += 1
            return IGNORED
        t_h, y = float(t_h), float(magnitude_pct)
        s = max(float(sigma_pct), self.config.min_sigma_pct)
        if self.last_t_h is not None and t_h <= self.last_t_h:
            if t_h == self.last_t_h:
                self.ignored += 1
                return IGNORED
            self._start_segment(t_h, SEGMENT_CLOCK)   # a restarted clock: the old fit is meaningless
        self.last_t_h = t_h
        self.updates += 1
        if math.isnan(self.segment_start_h):
            self.segment_start_h = t_h
        if self._posterior is None or len(self._t) < 3:
            return self._accept(t_h, y, s)
        z = self._predictive_z(t_h, y, s)
        if abs(z) <= self.config.outlier_z:
            self.outliers += len(self._suspects)      # the suspects were isolated: outliers
            self._suspects.clear()
            return self._accept(t_h, y, s)
        self._suspects.append((t_h, y, s, z))
        if self._shift_confirmed():
            return NEW_SEGMENT
        return SUSPECT

    def extend(self, t_h: Iterable[float], magnitude_pct: Iterable[float], sigma_pct: Iterable[float],
               verdicts: Iterable[str] | None = None) -> list:
        """Batch input: update() over the diagnoses in order; returns the outcomes."""
        t_h, magnitude_pct, sigma_pct = list(t_h), list(magnitude_pct), list(sigma_pct)
        verdicts = [DIAGNOSED] * len(t_h) if verdicts is None else list(verdicts)
        if not len(t_h) == len(magnitude_pct) == len(sigma_pct) == len(verdicts):
            raise ValueError("extend: the sequences differ in length")
        return [self.update(*row) for row in zip(t_h, magnitude_pct, sigma_pct, verdicts)]

    def _accept(self, t_h: float, y: float, s: float) -> str:
        self._t.append(t_h)
        self._y.append(y)
        self._s.append(s)
        self._since_fit += 1
        # A few new diagnoses among hundreds barely move the grid the fit chose: until they are
        # a fraction of those fitted, each is taken into the last fit's grid exactly
        # (_Posterior.with_diagnosis).
        # A diagnosis that would raise the exponential model's probability is refitted at once:
        # between fits the single-point rule holds it back, and a growth turning exponential
        # would be followed late.
        updated = None
        if self._posterior is not None and self._since_fit < self.config.refit_fraction * len(self._t):
            updated = self._posterior.with_diagnosis(t_h, y, s)
        if updated is None or updated.held_back > _HOLD_BACK:
            self._refit()
            self._recheck()
        else:
            self._posterior = updated
        return ACCEPTED

    def _recheck(self) -> None:
        """Leave-one-out test of the worst fitted point (catches outliers fitted before the
        gate had enough data); at most two removals per update. The points are screened against
        a smooth curve (a weighted quadratic: cheap, and it bends as an accelerating growth does),
        and the worst is tested against a smooth trend, the model without random growth, whose
        scatter takes up the wander of a rough growth: the random growth could explain a lone wild
        point at either end of the history (the first ones, which the gate never saw, most of
        all)."""
        smooth = replace(self.config, random_growth=False)
        for _ in range(2):
            if self._posterior is None or len(self._t) < 5:
                return
            t, y, s = (np.fromiter(q, float) for q in (self._t, self._y, self._s))
            tc = t - t.mean()
            resid = y - np.polyval(np.polyfit(tc, y, 2, w=1.0 / s), tc)
            mad = 1.4826 * float(np.median(np.abs(resid - np.median(resid))))
            extra2 = max(mad ** 2 - float(np.median(s)) ** 2, 0.0)
            z = np.abs(resid) / np.sqrt(s ** 2 + extra2)
            worst = int(np.argmax(z))
            if z[worst] <= _SCREEN_Z:
                return
            keep = np.arange(t.size) != worst
            if np.ptp(t[keep]) <= 0:
                return
            loo = fit_segment(t[keep], y[keep], s[keep], t_ref=float(t[-1]), config=smooth)
            z_loo = self._predictive_z(t[worst], y[worst], s[worst], loo)
            if abs(z_loo) <= self.config.outlier_z:
                return
            for q in (self._t, self._y, self._s):
                del q[worst]
            self.outliers += 1
            self._refit()

    def _shift_confirmed(self) -> bool:
        n = self.config.shift_confirm
        if len(self._suspects) < n:
            return False
        last = list(self._suspects)[-n:]
        stuck = len(self._suspects) >= 4 * n      # never stay blind: a long run of suspects is a change
        if not stuck and (len({z > 0 for *_, z in last}) != 1 or not _agree(last, self._posterior)):
            return False
        self.outliers += len(self._suspects) - n
        above = sum(z > 0 for *_, z in last) * 2 > n
        self._start_segment(last[0][0], SEGMENT_INCREASE if above else SEGMENT_MAINTENANCE)
        for t_h, y, s, _ in last:
            self._t.append(t_h)
            self._y.append(y)
            self._s.append(s)
        self._refit()
        return True

    # -- output --------------------------------------------------------------------------

    def prognosis(self, now_h: float | None = None) -> FaultPrognosis:
        """The state now (default: the last fitted diagnosis) and the time to each threshold."""
        cfg = self.config
        n = len(self._t)
        last = self._t[-1] if n else (self.last_t_h if self.last_t_h is not None else math.nan)
        now = float(last if now_h is None else now_h)
        p = self._posterior
        base = dict(fault=self.fault, t_h=now, diagnoses_used=n, outliers=self.outliers,
                    segment=self.segment, segment_start_h=self.segment_start_h,
                    segment_reason=self.segment_reason, end_of_life_pct=cfg.end_of_life_pct)
        if p is None:
            damage = self._y[-1] if n else math.nan
            sigma = self._s[-1] if n else math.nan
            reason = "no diagnoses yet" if n == 0 else "too few diagnoses for a trend"
            thresholds = tuple(ThresholdPrediction(h, None, None, None, bool(damage >= h), reason)
                               for h in cfg.all_thresholds_pct)
            return FaultPrognosis(damage_pct=float(damage), damage_sigma_pct=float(sigma),
                                  rate_pct_per_h=math.nan, rate_sigma_pct_per_h=math.nan, model=NO_MODEL,
                                  model_probability=math.nan, growth_per_h=math.nan,
                                  noise_scale=math.nan, thresholds=thresholds, **base)
        moved = p.at(now)
        damage, damage_sigma, rate, rate_sigma = moved.moments(cfg.model_averaging)
        w = p.cells(cfg.model_averaging)
        forecast = self._forecast_of(p)
        thresholds = tuple(self._threshold(h, forecast, now, damage, n) for h in cfg.all_thresholds_pct)
        model = p.model
        return FaultPrognosis(
            damage_pct=damage, damage_sigma_pct=damage_sigma, rate_pct_per_h=rate,
            rate_sigma_pct_per_h=rate_sigma, model=model,
            model_probability=p.p_linear if model == LINEAR else 1.0 - p.p_linear,
            growth_per_h=float((w.sum(1) * p.growth).sum()),
            noise_scale=float((w.sum(0) * np.sqrt(p.noise)).sum()), thresholds=thresholds,
            damage_low_pct=forecast.damage_low + (damage - forecast.damage_mean),
            diffusion_pct2_per_h=float((w * moved.diffusion).sum()), **base)

    def _forecast_of(self, p: _Posterior) -> "_Forecast":
        """The crossing quantiles of the posterior p, from random numbers drawn once per fit."""
        if self._forecast is None or self._forecast.posterior is not p:
            cfg = self.config
            if self._fit_draws is None:   # drawn once per fit, seeded as it was fitted
                self._fit_draws = draws(cfg.samples, np.random.default_rng(self._fit_seed))
            d, r, k, _, q = p.sample_with(self._fit_draws, cfg.model_averaging)
            crossings = {}
            for h in cfg.all_thresholds_pct:
                tau = np.sort(crossing_times(h, d, r, k, q, self._fit_draws[3:]))
                crossings[h] = tuple(float(tau[min(int(q * tau.size), tau.size - 1)]) for q in (0.05, 0.5, 0.95))
            self._forecast = _Forecast(p, float(np.mean(r > 0)), crossings, float(np.mean(d > cfg.damage_floor_pct)),
                                       float(np.quantile(d, 0.05)), float(np.mean(d)))
        return self._forecast

    def _threshold(self, h, forecast: "_Forecast", now, damage, n) -> ThresholdPrediction:
        cfg = self.config
        p = forecast.posterior
        reached = bool(damage >= h)

        def nothing(reason):
            return ThresholdPrediction(h, None, None, None, reached, reason)

        if n < cfg.min_diagnoses:
            return nothing(f"too few diagnoses ({n} < {cfg.min_diagnoses})")
        if forecast.p_damage < 1.0 - cfg.significance:
            return nothing(f"no significant damage (P(damage > {cfg.damage_floor_pct:g} %) = {forecast.p_damage:.2f})")
        if forecast.p_growth < 1.0 - cfg.significance:
            return nothing(f"no significant growth (P(rate > 0) = {forecast.p_growth:.2f})")
        q05, q50, q95 = forecast.crossings[h]
        if not (math.isfinite(q05) and math.isfinite(q95)):
            return nothing("crossing not bounded within the model")
        limit = cfg.max_extrapolation * p.span
        if cfg.horizon_h is not None:
            limit = min(limit, cfg.horizon_h)
        lead = p.t_ref + q50 - now
        if lead > limit:
            return nothing(f"beyond the horizon ({lead:.3g} h ahead > {limit:.3g} h)")
        t0 = p.t_ref
        return ThresholdPrediction(h, float(t0 + q50), float(t0 + q05), float(t0 + q95), reached)


@dataclass(frozen=True)
class _Forecast:
    posterior: _Posterior
    p_growth: float                            # P(rate > 0)
    crossings: dict                            # threshold -> (q05, q50, q95) h after posterior.t_ref
    p_damage: float = 1.0                      # P(damage > the floor)
    damage_low: float = math.nan               # 5 % quantile of the damage samples
    damage_mean: float = math.nan


def _agree(suspects, posterior: _Posterior | None) -> bool:
    """Do the suspects lie on one straight line, within their noise and the damage's random growth
    between them (the new level may already be growing)? Random wild windows almost never do."""
    t, y, s = (np.array([row[i] for row in suspects], float) for i in range(3))
    f, walk = 1.0, 0.0
    if posterior is not None:
        w = posterior.weight
        f, walk = float((w * posterior.noise[None, :]).sum()), float((w * posterior.diffusion).sum()) * np.ptp(t) / 2
    w = 1.0 / (f * s ** 2 + walk)
    if t.size < 3 or np.ptp(t) <= 0:
        return True
    a = np.column_stack([np.ones_like(t), t - t.mean()]) * np.sqrt(w)[:, None]
    coef, *_ = np.linalg.lstsq(a, y * np.sqrt(w), rcond=None)
    chi2 = float(np.sum((y * np.sqrt(w) - a @ coef) ** 2))
    return chi2 <= 25.0 * (t.size - 2)


def _basis_samples(k: np.ndarray, dt: float) -> np.ndarray:
    """(exp(k dt) - 1) / k for each k (samples, or a grid's growth rates), dt where k = 0:
    _basis at one time."""
    k = np.asarray(k, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        phi = np.expm1(np.clip(k * dt, -700.0, 700.0)) / np.where(k == 0, 1.0, k)
    return np.where(k == 0, dt, phi)


# ---- all faults of one actuator ----------------------------------------------------------------

class Prognoser:
    """One FaultPrognoser per fault of an actuator."""

    def __init__(self, config: PrognosisConfig | None = None, faults: Sequence[str] = FAULTS):
        self.config = config or PrognosisConfig()
        self.faults = {f: FaultPrognoser(f, self.config) for f in faults}

    def __getitem__(self, fault: str) -> FaultPrognoser:
        return self.faults[fault]

    def update(self, t_h: float, diagnoses: Mapping[str, Sequence]) -> dict:
        """diagnoses: {fault: (magnitude_pct, sigma_pct[, verdict])}; returns {fault: outcome}."""
        return {fault: self.faults[fault].update(t_h, *values) for fault, values in diagnoses.items()
                if fault in self.faults}

    def prognosis(self, now_h: float | None = None) -> Prognosis:
        per_fault = {f: fp.prognosis(now_h) for f, fp in self.faults.items()}
        times = [p.t_h for p in per_fault.values() if math.isfinite(p.t_h)]
        return Prognosis(t_h=float(now_h) if now_h is not None else (max(times) if times else math.nan),
                         faults=per_fault)


def prognose(t_h, magnitude_pct, sigma_pct, config: PrognosisConfig | None = None,
             fault: str = FAULTS[0], now_h: float | None = None) -> FaultPrognosis:
    """Batch: the prognosis after a whole sequence of one fault's diagnoses."""
    prognoser = FaultPrognoser(fault, config)
    prognoser.extend(t_h, magnitude_pct, sigma_pct)
    return prognoser.prognosis(now_h)


__all__ = ["FAULTS", "LINEAR", "EXPONENTIAL", "NO_MODEL", "DIAGNOSED", "ACCEPTED", "SUSPECT", "NEW_SEGMENT",
           "IGNORED", "OUTCOMES", "SEGMENT_START", "SEGMENT_MAINTENANCE", "SEGMENT_INCREASE", "SEGMENT_CLOCK",
           "PrognosisConfig", "ThresholdPrediction", "FaultPrognosis", "Prognosis", "FaultPrognoser",
           "Prognoser", "fit_segment", "crossing_times", "prognose"]
