"""Commissioning: the windows' samples add up about one point, and the baseline holds the truth
of a unit whose feedback wire and gain loss lie along the ridge step tests barely resolve."""
import dataclasses
import math

import numpy as np
import pytest

from ehafdi_monitor.core.diagnosis import commissioning
from ehafdi_monitor.core.diagnosis.commissioning import WindowEstimate, commission
from ehafdi_monitor.core.diagnosis.diagnoser import Diagnoser, WindowTraces, default_model_path
from ehafdi_monitor.core.diagnosis.unit import INDEX
from ehafdi_monitor.core.windows.windowing import features_of_window
from ehafdi_tools.offline import simulated_windows

PAPER_NOISE = dict(noise_jack_m=10e-6, noise_spool_m=1e-6)
# A unit within the tolerance table whose 20 step windows, combined where each was fitted, put
# its feedback wire 8 sigmas off (stiffer wire read as gain loss at commissioning).
RIDGE_UNIT = {"flow_gain_factor": 0.968, "feedback_wire_factor": 1.038, "amplifier_gain_factor": 0.992,
              "leakage_factor": 1.035, "friction_factor": 0.913}


@pytest.fixture(scope="module")
def diagnoser():
    return Diagnoser.from_file(default_model_path())


def estimates(diagnoser, changes, seeds):
    n = len(seeds)
    out = []
    for _, w in simulated_windows(np.zeros(n), np.zeros(n), seed=np.asarray(seeds),
                                  changes={k: np.full(n, v) for k, v in changes.items()}, **PAPER_NOISE):
        d = diagnoser.diagnose(features_of_window(w), WindowTraces.of_window(w), unit=diagnoser.tolerance_prior)
        assert d.verdict == "diagnosed", d.reason
        out.append(WindowEstimate.of_diagnosis(d))
    return out


def test_what_the_samples_say_does_not_depend_on_the_prior_they_were_fitted_under(diagnoser):
    (window,) = estimates(diagnoser, RIDGE_UNIT, [31])
    first = len(window.information)
    assert window.names[:first] == ("clogging", "gain_loss", "feedback_wire", "spool_lag_s")
    own = np.linalg.solve(window.information, window.weighted)     # the samples' own estimate
    sigma = np.sqrt(np.diag(np.linalg.inv(window.information)))
    # the same window fitted with a prior ten times tighter and a wire 0.01 (half a tolerance) stiffer
    prior = diagnoser.tolerance_prior
    mean, covariance = prior.mean.copy(), prior.covariance.copy()
    mean[INDEX["feedback_wire"]] += 0.01
    covariance[INDEX["feedback_wire"], INDEX["feedback_wire"]] /= 100.0
    shifted = window.about(dataclasses.replace(prior, mean=mean, covariance=covariance))
    assert shifted is not window and not np.allclose(shifted.estimate[:first], window.estimate[:first])
    again = np.linalg.solve(shifted.information, shifted.weighted)
    # linearised half a tolerance away, the estimate moves by under a quarter of its sigma
    assert np.all(np.abs(again - own) < 0.25 * sigma), (again - own) / sigma
    np.testing.assert_allclose(np.sqrt(np.diag(np.linalg.inv(shifted.information))), sigma, rtol=0.05)


def test_the_baseline_of_a_unit_along_the_ridge_holds_its_feedback_wire(diagnoser, monkeypatch):
    windows = estimates(diagnoser, RIDGE_UNIT, list(range(500, 520)))
    truth = {"clogging": 0.0, "gain_loss": 0.0, "feedback_wire": math.log(RIDGE_UNIT["feedback_wire_factor"])}
    baseline = commission(windows, diagnoser.tolerance_prior, "SN-R")
    z = {k: (baseline.value(k) - v) / baseline.sigma(k) for k, v in truth.items()}
    assert abs(z["gain_loss"]) < 2.0 and abs(z["feedback_wire"]) < 2.0, z
    assert abs(z["clogging"]) < 3.0, z      # its friction and leakage, which the model lacks, weigh on it
    # each window linearised where its own fit ended: the product lands off the ridge
    monkeypatch.setattr(commissioning, "RELINEARISATION_PASSES", 0)
    product = commission(windows, diagnoser.tolerance_prior, "SN-R")
    assert abs(product.value("feedback_wire") - truth["feedback_wire"]) > 3.0 * product.sigma("feedback_wire")
    assert abs(product.value("feedback_wire") - baseline.value("feedback_wire")) > 2.0 * baseline.sigma("feedback_wire")
