"""Commissioning: a unit's healthy baseline learned from its first diagnosable windows.

Each window, diagnosed against the tolerance prior, gives the unit's identifiable parameters
(core.diagnosis.unit: its own first-stage deviations, feedback wire, transducer lags, loop gain
and type, main-stage flow gain) with their covariance. Their information adds up over windows:
the baseline is the Gaussian product of the windows' likelihoods (what each window's samples
say, or its posterior with the prior taken out again) and the prior once, each window's first
stage fitted again about the baseline until it settles. Afterwards the monitor diagnoses the unit
against this baseline, and publishes damage as the change since it.

Operational windows (any command) see the unit's constant deviations as a constant offset of
both damages, which differs from the one step windows see. The first healthy operational windows
after commissioning measure it (operational_baseline); the monitor then reads operational
damage from it.

The risk is a unit commissioned worn: its wear would become its baseline, and every later
damage would read low by it. Automatic commissioning therefore refuses a unit whose damage at
commissioning is significant against the design (the lower 95 % bound of either past the first
level boundary); the maintainer commissions it by service after maintenance, knowingly.
"""

from __future__ import annotations

import dataclasses
import math
import statistics
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from ehafdi_monitor.core.cascade.cascade import LEVEL_BOUNDARIES_PCT
from ehafdi_monitor.core.diagnosis.fit import RefinementError
from ehafdi_monitor.core.diagnosis.levels import Z95
from ehafdi_monitor.core.diagnosis.unit import INDEX, PARAMETERS, UnitModel

COMMISSION_WINDOWS = 20
# Each window's samples are linearised where that window's own fit ended, and step tests barely
# tell the feedback wire from gain loss: along that ridge the windows' linearisations differ, and
# their product is off it. The windows are fitted again about the baseline, until it moves less
# than this share of its sigmas: the refits' own jitter, since the samples a window's fit takes
# (up to the current's leaving saturation) move with the unit's physics.
RELINEARISATION_PASSES = 3
RELINEARISATION_TOLERANCE = 0.25
FIRST_STAGE = [INDEX[name] for name in ("clogging", "gain_loss", "feedback_wire", "spool_lag_s")]


class CommissioningError(ValueError):
    """The windows do not make a baseline; str() says why."""


@dataclass(frozen=True)
class WindowEstimate:
    """What one window says of the unit: names, estimates, covariance (prior included), and noise."""

    names: tuple
    estimate: np.ndarray
    covariance: np.ndarray
    jack_noise_m: float
    spool_noise_m: float
    reading_excess_m2: float = math.nan     # the rest's wobble beyond the spool noise, as sigma_r^2
    # The first-stage unknowns (the first len(information) names): what the samples alone say of
    # them, where the window was fitted (core.diagnosis.fit.Refinement.unit_information); None:
    # the posterior less its prior stands for it.
    information: np.ndarray | None = None
    weighted: np.ndarray | None = None
    refit: Callable | None = field(default=None, compare=False)   # unit -> the window's first-stage fit about it

    @classmethod
    def of_diagnosis(cls, diagnosis) -> "WindowEstimate":
        """The first-stage and late unknowns of a diagnosed window (core.diagnosis.diagnoser)."""
        fit, late = diagnosis.details.get("fit"), diagnosis.details.get("late")
        if fit is None:
            raise CommissioningError("the window was not fitted")
        names = list(fit.unit_names)
        blocks = [fit.unit_covariance]
        estimate = list(fit.unit_estimate)
        if late is not None and late.estimates:
            late_names = list(late.estimates)
            names += late_names
            estimate += [late.estimates[n][0] for n in late_names]
            blocks.append(late.covariance)
        covariance = np.zeros((len(names), len(names)))
        at = 0
        for block in blocks:
            covariance[at:at + block.shape[0], at:at + block.shape[0]] = block
            at += block.shape[0]
        return cls(tuple(names), np.array(estimate), covariance, diagnosis.jack_noise_m, diagnosis.spool_noise_m,
                   fit.reading_excess_m2, fit.unit_information, fit.unit_weighted, diagnosis.details.get("refit"))

    def about(self, unit: UnitModel) -> "WindowEstimate":
        """The window's first stage fitted again with the unit as its prior, so that its samples
        are linearised where the unit is; itself where it cannot be fitted again."""
        if self.refit is None or self.information is None:
            return self
        try:
            fit = self.refit(unit=unit)
        except RefinementError:
            return self
        first = len(self.information)
        if tuple(fit.unit_names) != self.names[:first]:
            return self             # another unknown fixed or freed: not the same window's view
        estimate, covariance = self.estimate.copy(), self.covariance.copy()
        estimate[:first], covariance[:first, :first] = fit.unit_estimate, fit.unit_covariance
        return dataclasses.replace(self, estimate=estimate, covariance=covariance,
                                   information=fit.unit_information, weighted=fit.unit_weighted)


def combine(windows: Sequence[WindowEstimate], prior: UnitModel) -> tuple[np.ndarray, np.ndarray]:
    """The baseline's mean and covariance over PARAMETERS: the prior once, and each window's
    information about the unit with the prior it was fitted under taken out again."""
    n = len(PARAMETERS)
    prior_precision = np.zeros((n, n))
    known = np.diag(prior.covariance) > 0.0
    prior_precision[np.ix_(known, known)] = np.linalg.inv(prior.covariance[np.ix_(known, known)])
    information, weighted = prior_precision.copy(), prior_precision @ prior.mean
    for window in windows:
        first = 0 if window.information is None else len(window.information)
        if first:        # the samples' own information where they were fitted
            index = [INDEX[name] for name in window.names[:first]]
            information[np.ix_(index, index)] += window.information
            weighted[index] += window.weighted
        if len(window.names) > first:     # the late block: its posterior with the prior taken out
            index = [INDEX[name] for name in window.names[first:]]
            own = np.linalg.pinv(window.covariance[first:, first:])
            p = prior_precision[np.ix_(index, index)]
            information[np.ix_(index, index)] += own - p
            weighted[index] += own @ window.estimate[first:] - p @ prior.mean[index]
    # a parameter no window saw and the prior does not bound (the damages at commissioning
    # when no window was fitted) keeps no information: refuse rather than invent it
    seen = np.diag(information) > 0.0
    if not seen[INDEX["clogging"]] or not seen[INDEX["gain_loss"]]:
        raise CommissioningError("no window fitted the unit's damage")
    covariance = np.zeros((n, n))
    mean = prior.mean.copy()
    block = np.ix_(seen, seen)
    # information sums can lose positive definiteness to rounding: clip to the prior's floor
    values, vectors = np.linalg.eigh(information[block])
    values = np.maximum(values, 1e-12 * values.max())
    inverse = (vectors / values) @ vectors.T
    covariance[block] = inverse
    mean[seen] = inverse @ weighted[seen]
    for k, spread in _between_windows(windows, mean).items():
        covariance[k, k] += spread
    return mean, covariance


# The parameters the novelty test fits after the first stage; none of them moves the damages,
# so a spread between windows widens the test's tolerance of them and nothing else. The
# first-stage ones (the damages at commissioning, the feedback wire) are strongly correlated,
# and their baseline keeps the covariance of the windows' information.
SPREAD_PARAMETERS = ("amplifier_gain", "flow_gain", "intra_sample", "jack_lag_s")


MIN_WINDOWS_FOR_SPREAD = 5


def _between_windows(windows: Sequence[WindowEstimate], mean: np.ndarray) -> dict:
    """The variance of each of SPREAD_PARAMETERS from window to window beyond what the windows' own sigmas
    explain (the random-effects estimate of DerSimonian and Laird): what the acquisition does to
    each window that the model does not contain (a monitor channel apart from the loop's, for
    one). The baseline carries it, so that a later window is judged against it; 0 where the
    windows agree within their sigmas, as they do in the model."""
    by_parameter: dict = {}
    for window in windows:
        for j, name in enumerate(window.names):
            variance = window.covariance[j, j]
            if variance > 0.0 and name in SPREAD_PARAMETERS:
                by_parameter.setdefault(INDEX[name], []).append((window.estimate[j], variance))
    spread = {}
    for k, values in by_parameter.items():
        if len(values) < MIN_WINDOWS_FOR_SPREAD:
            continue
        x, v = np.array(values).T
        w = 1.0 / v
        q = float(np.sum(w * (x - mean[k]) ** 2))
        tau2 = (q - (len(x) - 1)) / (w.sum() - (w ** 2).sum() / w.sum())
        if tau2 > 0.0:
            spread[k] = float(tau2)
    return spread


READING_ERROR_Z = 3.0     # the pooled wobble this many of its standard errors above 0: a reading error


def reading_error(windows: Sequence[WindowEstimate]) -> float:
    """sigma_r of the unit's jack record against the loop's own reading, pooled over the windows'
    rests (one rest alone is too short to tell it well); 0 where the pooled wobble is not
    significant, as for a record that is the loop's reading."""
    excess = np.array([w.reading_excess_m2 for w in windows if math.isfinite(w.reading_excess_m2)])
    if excess.size < MIN_WINDOWS_FOR_SPREAD:
        return 0.0
    mean, error = float(excess.mean()), float(excess.std(ddof=1)) / math.sqrt(excess.size)
    return math.sqrt(mean) if mean > READING_ERROR_Z * error else 0.0


def commissionable(diagnosis) -> bool:
    """A window commissioning learns from: one the unit's two-fault model fits, whether or not
    the unit's parameters lie within the tolerance table (what they are is what it learns)."""
    if diagnosis is None or diagnosis.commissioned:
        return False
    return diagnosis.verdict == "diagnosed" or (diagnosis.verdict == "unknown" and
                                                bool(getattr(diagnosis, "details", {}).get("fits_outside_prior")))


def worn_reason(unit: UnitModel) -> str:
    """Why this baseline would hide wear (its damage at commissioning significant against the
    design); '' when it would not."""
    for name, label in (("clogging", "clogging"), ("gain_loss", "gain loss")):
        low_pct = 100.0 * (unit.value(name) - Z95 * unit.sigma(name))
        if low_pct > LEVEL_BOUNDARIES_PCT[0]:
            return (f"the unit reads worn at commissioning ({label} {100 * unit.value(name):.1f} % against the design, "
                    f"at least {low_pct:.1f} %): commission it by service after maintenance")
    return ""


def commission(windows: Sequence[WindowEstimate], prior: UnitModel, serial: str, since: str = "",
               model_id: str = "") -> UnitModel:
    """The unit's baseline from its windows (each diagnosed against the prior)."""
    if not windows:
        raise CommissioningError("no window to commission on")
    mean, covariance = combine(windows, prior)
    error = reading_error(windows)
    for _ in range(RELINEARISATION_PASSES):
        about = UnitModel(serial, mean, covariance, commissioned=True, reading_error_m=error)
        windows = [w.about(about) for w in windows]
        moved_mean, covariance = combine(windows, prior)
        moved = np.abs(moved_mean - mean)[FIRST_STAGE] / np.sqrt(np.diag(covariance)[FIRST_STAGE])
        mean = moved_mean
        if float(np.max(moved)) < RELINEARISATION_TOLERANCE:
            break
    jack = [w.jack_noise_m for w in windows if math.isfinite(w.jack_noise_m)]
    spool = [w.spool_noise_m for w in windows if math.isfinite(w.spool_noise_m)]
    return UnitModel(serial, mean, covariance, commissioned=True, since=since, windows=len(windows),
                     model_id=model_id, jack_noise_m=statistics.median(jack) if jack else float("nan"),
                     spool_noise_m=statistics.median(spool) if spool else float("nan"),
                     reading_error_m=error)


MIN_OPERATIONAL_WINDOWS = 5   # healthy operational windows the baseline needs to learn from them
OPERATIONAL_PASSES = 2        # the refinement's Gauss-Newton passes: the second about the first's result


def operational_evidence(diagnosis) -> tuple | None:
    """What a healthy operational window says of the unit (its fit's evidence), or None for a
    window that was not an operational diagnosis."""
    if diagnosis is None or diagnosis.verdict != "diagnosed" or diagnosis.window_kind != "operational":
        return None
    fit = diagnosis.details.get("fit")
    return None if fit is None else fit.evidence


def operational_baseline(unit: UnitModel, evidence: Sequence) -> UnitModel:
    """The commissioned unit with what its healthy operational windows say of it (their
    operational_evidence): over its damages at commissioning and its held unknowns, a
    Gauss-Newton step of the step baseline's posterior about the point the windows were
    diagnosed against (the unit's operational view). Step windows keep the step baseline."""
    if not unit.commissioned:
        raise CommissioningError("operational windows refine a commissioned baseline only")
    evidence = [e for e in evidence if e is not None]
    if len(evidence) < MIN_OPERATIONAL_WINDOWS:
        raise CommissioningError(f"{len(evidence)} healthy operational windows: the baseline learns from "
                                 f"{MIN_OPERATIONAL_WINDOWS} or more")
    size = len(PARAMETERS)
    information, score = np.zeros((size, size)), np.zeros(size)
    for names, normal, projected in evidence:
        index = [INDEX[name] for name in names]
        information[np.ix_(index, index)] += normal
        score[index] += projected
    prior, at = unit.covariance, unit.operational_view().mean
    posterior = np.linalg.solve(np.eye(size) + prior @ information, prior)     # (I + P H)^-1 P
    posterior = 0.5 * (posterior + posterior.T)
    mean = unit.mean + posterior @ (score + information @ (at - unit.mean))
    return dataclasses.replace(unit, operational_mean=mean, operational_covariance=posterior,
                               operational_windows=unit.operational_windows + len(evidence),
                               operational_passes=unit.operational_passes + 1)
