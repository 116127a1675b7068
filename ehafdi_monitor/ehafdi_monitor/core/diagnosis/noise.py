"""Sensor noise of one window, estimated from its own samples: where the true signal is flat.

The spool is flat on its plateau (the current is saturated, the spool sits at GM*Cor_max/K_FB),
the jack is nearly still at rest before the step (it wanders by about 1 um per ms, against
10 um of sensor noise). There, successive differences are the sensor noise alone: Var(dx) is
twice the noise variance. Differences beyond a robust bound (spikes) are left out, so one glitch
cannot inflate the estimate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

# Differences beyond this many robust sigmas are glitches, not noise. At 5 sigma a white Gaussian
# loses 6e-7 of its samples, which biases the estimate by far less than its own spread.
OUTLIER_SIGMAS = 5.0
# Below this the sensor is taken as ideal: the estimate then says "no noise" instead of zero,
# which would make every residual infinitely significant. 10 nm is finer than any position
# transducer resolves, and coarser than the model fit's own convergence error (about 3 nm).
RESOLUTION_FLOOR_M = 1e-8
_MAD_TO_SIGMA = 1.4826
# A lost sample filled in on the line between its two neighbours: its white-noise error has
# variance sigma^2 (the noise the loop saw) + sigma^2 / 2 (the mean of the neighbours').
LOST_SAMPLE_VARIANCE = 1.5
JACK_TAIL_S = 0.08        # the jack is at rest this long before a 0.2 s window ends


@dataclass(frozen=True)
class NoiseEstimate:
    jack_sigma_m: float
    spool_sigma_m: float
    jack_samples: int          # differences the estimate rests on
    spool_samples: int


def quantisation_step(d) -> float:
    """The step of an ADC's lattice seen in sample differences d, or 0 when the samples do not
    lie on one (at least 99 % of the nonzero differences a whole number of the smallest)."""
    d = np.asarray(d, dtype=float)
    return float(_lattice_step(np.abs(d[d != 0.0])))


def sigma_from_differences(x) -> tuple[float, int]:
    """White-noise sigma of samples whose true value is (nearly) constant, and the number of
    differences used. NaN samples are skipped. Quantised samples never read below the
    quantisation noise q/sqrt(12): without noise to dither it, a constant reads as one level,
    while its error against a model is still up to half a step."""
    sigma, n = _sigma_from_differences(np.ascontiguousarray(x, dtype=float).ravel())
    return float(sigma), int(n)


# Compiled: each window takes several of these estimates, and on a few hundred samples numpy's
# per-call overhead is most of their cost.

@numba.njit(cache=True)
def _lattice_step(steps):
    if steps.size < 5:
        return 0.0
    q = steps.min()
    off_allowed = 0.01 * steps.size
    off = 0
    for step in steps:
        multiple = step / q
        if abs(multiple - np.rint(multiple)) > 1e-6 * max(multiple, 1.0):
            off += 1
            if off > off_allowed:
                return 0.0
    return q


@numba.njit(cache=True)
def _sigma_from_differences(x):
    d = np.diff(x)
    d = d[np.isfinite(d)]
    if d.size < 2:
        return np.nan, 0
    spread = _MAD_TO_SIGMA * np.median(np.abs(d - np.median(d)))
    kept = d if spread == 0.0 else d[np.abs(d) <= OUTLIER_SIGMAS * spread]
    if kept.size == 0:
        return np.nan, 0
    q = _lattice_step(np.abs(kept[kept != 0.0]))
    variance = max(np.mean(kept * kept) / 2.0, q * q / 12.0)
    return max(np.sqrt(variance), RESOLUTION_FLOOR_M), kept.size


def jack_noise(jack_m, pre_step_samples: int, sample_period_s: float) -> float:
    """The jack sensor noise from its rest before the step and, when the window is long enough,
    at its end, where the jack has settled again."""
    jack = np.asarray(jack_m, dtype=float)
    n_tail = int(round(JACK_TAIL_S / sample_period_s))
    segments = [jack[:pre_step_samples]]
    if jack.size - pre_step_samples > 2 * n_tail:
        segments.append(jack[-n_tail:])
    estimates = [sigma_from_differences(s) for s in segments]
    weights = np.array([n for _, n in estimates], dtype=float)
    if weights.sum() == 0:
        return float("nan")
    variances = np.array([s * s if n else 0.0 for s, n in estimates])
    return float(np.sqrt(variances @ weights / weights.sum()))


def sigma_of_moving(x) -> tuple[float, int]:
    """White-noise sigma of samples whose true value moves smoothly (an actuator in operation):
    its second differences are the noise alone, Var(d2x) = 6 sigma^2, where the motion's own
    (its acceleration times the period squared) is far below it. NaN samples are skipped."""
    d = np.diff(np.asarray(x, dtype=float), 2)
    d = d[np.isfinite(d)]
    if d.size < 2:
        return float("nan"), 0
    spread = _MAD_TO_SIGMA * float(np.median(np.abs(d - np.median(d))))
    kept = d if spread == 0.0 else d[np.abs(d) <= OUTLIER_SIGMAS * spread]
    return max(float(np.sqrt(np.mean(kept * kept) / 6.0)), RESOLUTION_FLOOR_M), int(kept.size)
