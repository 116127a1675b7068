"""A jack record that is not the reading the loop closed on (a monitor channel of its own): the
replayed jack's random walk, the reading error pooled at commissioning, and the unit then
diagnosed as a nominal one is; a record that is the loop's reading learns no reading error."""
import dataclasses
import math

import numpy as np
import pytest

from ehafdi_monitor.core.diagnosis.commissioning import WindowEstimate, commissionable, reading_error
from ehafdi_monitor.core.diagnosis.diagnoser import Diagnoser, WindowTraces, default_model_path
from ehafdi_monitor.core.diagnosis.novelty import Z_OUTSIDE
from ehafdi_monitor.core.diagnosis.replay import jack_answer_variance
from ehafdi_monitor.core.diagnosis.unit import UnitModel
from ehafdi_monitor.core.windows.windowing import features_of_window
from ehafdi_tools.evaluation.cases import commission_units, diagnoses
from ehafdi_tools.offline import simulated_windows

PAPER_NOISE = dict(noise_jack_um=10.0, noise_spool_um=1.0)


@pytest.fixture(scope="module")
def diagnoser():
    return Diagnoser.from_file(default_model_path())


def one_unit(separate: bool, seed: int) -> dict:
    return {"clogging_pct": np.zeros(1), "gain_loss_pct": np.zeros(1), "noise_jack_um": np.full(1, 10.0),
            "noise_spool_um": np.full(1, 1.0), "seed": np.array([seed]),
            "separate_jack_channel": np.full(1, 1.0 if separate else 0.0)}


def test_the_replayed_jack_walks_while_it_moves_on_a_reading_the_loop_did_not_see(diagnoser):
    (_, w), = simulated_windows(np.array([0.05]), np.array([0.05]), seed=np.array([3]),
                                noise_jack_m=10e-6, noise_spool_m=1e-6, separate_jack_channel=np.array([1.0]))
    d = diagnoser.diagnose(features_of_window(w), WindowTraces.of_window(w))
    fit = d.details["fit"]
    assert fit.reading_error_m > 5e-6 and fit.jack_extra_variance is not None
    h = fit.horizon
    args = (h["physics"], h["gains"], h["command"], h["feedback"], h["n_pre"], h["state"], h["intra_sample"],
            h["rate_hz"])
    walk = jack_answer_variance(*args, 10e-6)
    n_pre = h["n_pre"]
    assert walk[n_pre + 300] > 2.0 * walk[n_pre - 20] and walk[-1] >= walk[n_pre + 300]   # it grows as it moves
    assert jack_answer_variance(*args, 20e-6)[-1] == pytest.approx(4.0 * walk[-1], rel=0.5)
    assert np.all(jack_answer_variance(*args, 0.0) == 0.0)


def window_estimate(excess):
    return WindowEstimate(("clogging",), np.zeros(1), np.eye(1), 1e-5, 1e-6, excess)


def test_the_reading_error_is_pooled_over_the_rests_and_zero_where_not_significant():
    rng = np.random.default_rng(11)
    assert reading_error([window_estimate(e) for e in rng.normal(2e-10, 2e-10, 20)]) == pytest.approx(
        math.sqrt(2e-10), rel=0.2)
    assert reading_error([window_estimate(e) for e in rng.normal(0.0, 2e-10, 20)]) == 0.0
    assert reading_error([window_estimate(2e-10)] * 4) == 0.0                # too few rests to tell
    assert reading_error([window_estimate(float("nan"))] * 20) == 0.0


@pytest.mark.parametrize("separate", [True, False])
def test_a_unit_commissioned_on_its_own_channel_is_diagnosed_as_a_nominal_one(diagnoser, separate):
    (unit,) = commission_units(one_unit(separate, 606), diagnoser, 20)
    assert isinstance(unit, UnitModel), unit
    if separate:       # the record differs from the loop's reading by sqrt(2) x 10 um of white noise
        assert 8e-6 < unit.reading_error_m < 20e-6
    else:
        assert unit.reading_error_m == 0.0
    assert UnitModel.from_dict(unit.to_dict()).reading_error_m == unit.reading_error_m
    truth = np.array([[3.0, 7.0], [8.0, 12.0], [12.0, 4.0], [20.0, 17.0]])
    for (i, w) in simulated_windows(truth[:, 0] / 100, truth[:, 1] / 100, seed=np.arange(4) + 90,
                                    noise_jack_m=10e-6, noise_spool_m=1e-6,
                                    separate_jack_channel=np.full(4, 1.0 if separate else 0.0)):
        d = diagnoser.diagnose(features_of_window(w), WindowTraces.of_window(w), unit=unit)
        assert d.verdict == "diagnosed", d.reason
        for k, fault in enumerate((d.clogging, d.gain_loss)):
            assert abs(fault.magnitude_pct - truth[i, k]) < max(4.0 * fault.sigma_pct, 0.02), (i, k)
            assert fault.level == int(np.searchsorted([5.0, 10.0, 15.0], truth[i, k], side="right"))


def test_a_baseline_with_a_reading_error_out_of_range_is_refused(diagnoser):
    d = diagnoser.tolerance_prior.to_dict() | {"reading_error_m": -1e-6}
    with pytest.raises(ValueError, match="reading error"):
        UnitModel.from_dict(d)


def test_commissioning_learns_from_a_window_outside_the_tolerances_that_fits_the_model():
    class Window:
        commissioned = False

        def __init__(self, verdict, details):
            self.verdict, self.details = verdict, details

    assert commissionable(Window("diagnosed", {}))
    assert commissionable(Window("unknown", {"fits_outside_prior": True}))
    assert not commissionable(Window("unknown", {"fits_outside_prior": False}))
    assert not commissionable(Window("invalid", {})) and not commissionable(None)


def test_before_commissioning_a_separate_channel_does_not_read_the_loop_gain_outside_its_tolerance(diagnoser):
    """The late fit counts the replayed jack's walk over the rest of the window: weighed as white
    at its own variance, it read the servo-amplifier gain of nominal units 5-9 % low (5-9 prior
    sigmas), and a quarter of the windows `unknown`."""
    n = 12
    windows = simulated_windows(np.zeros(n), np.zeros(n), seed=np.arange(40, 40 + n), noise_jack_m=10e-6,
                                noise_spool_m=1e-6, separate_jack_channel=np.ones(n))
    z, verdicts = [], []
    for _, w in windows:
        d = diagnoser.diagnose(features_of_window(w), WindowTraces.of_window(w))
        estimate, _, mean, prior_sigma = d.details["unit_estimates"]["amplifier_gain"]
        z.append((estimate - mean) / prior_sigma)
        verdicts.append(d.verdict)
    assert max(abs(v) for v in z) < Z_OUTSIDE and abs(np.mean(z)) < 2.0, z
    assert verdicts.count("diagnosed") >= n - 2, verdicts


def test_the_refit_with_a_reading_error_is_given_the_iterations_it_needs(diagnoser):
    """Two nominal units on a separate jack channel, not commissioned, whose refit with the rest's
    reading error (the step-instant state free) takes 9 and 22 iterations: they settle and are
    diagnosed, their intervals holding the truth; held to the first fit's 8, neither settles."""
    cases = {"clogging_pct": np.array([21.6598, 9.2506]), "gain_loss_pct": np.array([0.676497, 2.05338]),
             "noise_jack_um": np.full(2, 10.0), "noise_spool_um": np.full(2, 1.0),
             "seed": np.array([1865953967, 1889301239]), "separate_jack_channel": np.ones(2)}
    truth = np.column_stack([cases["clogging_pct"], cases["gain_loss_pct"]])
    short = Diagnoser.from_file(default_model_path())
    short.refinement = dataclasses.replace(short.refinement, reading_error_iterations=8)
    for i, _, d, _ in diagnoses(cases, diagnoser):
        assert d.verdict == "diagnosed" and d.details["fit"].settled, d.reason
        assert d.iterations > diagnoser.refinement.max_iterations
        for k, fault in enumerate((d.clogging, d.gain_loss)):
            assert fault.ci95_low_pct <= truth[i, k] <= fault.ci95_high_pct, (i, k, fault)
    assert not any(d.details["fit"].settled for _, _, d, _ in diagnoses(cases, short))
