"""Runs to failure simulated, diagnosed and scored end to end (a few, without the ProgPy peer)."""
import numpy as np
import pytest

from ehafdi_tools.prognostics.runs import diagnosed_runs, evaluate_runs, metrics_table


@pytest.fixture(scope="module")
def diagnoser(tmp_path_factory):
    from ehafdi_monitor.core.diagnosis.diagnoser import Diagnoser
    from helpers.models import usable_model_path
    return Diagnoser.from_file(usable_model_path(tmp_path_factory.mktemp("model")))


def test_every_step_test_is_diagnosed_against_its_true_damage(diagnoser):
    runs = diagnosed_runs(2, diagnoser, seed=5)
    for run in runs:
        for fault, data in run.faults.items():
            t, true, diagnosed, sigma = data.T
            assert np.all(np.diff(t) > 0)
            ok = np.isfinite(diagnosed)
            assert ok.mean() > 0.95
            z = (diagnosed[ok] - true[ok]) / sigma[ok]
            assert np.sqrt(np.mean(z ** 2)) < 1.6          # the diagnoses' own uncertainty holds
        assert run.lives                                    # the leading fault reaches its end of life


def test_the_metrics_of_a_few_runs(diagnoser):
    results = evaluate_runs(3, diagnoser, seed=2, peer=False)
    overall = results["metrics"]["prognoser"]["all"]
    assert overall["cases"] >= 3 and 0.0 <= overall["coverage_5_95"] <= 1.0
    assert overall["ra_0.5_median"] > 0.8
    text = metrics_table(results)
    assert "alpha-lambda" in text and "prognoser" in text


def test_runs_are_diagnosed_against_their_commissioned_unit_as_a_monitor_does(diagnoser):
    """Commissioned on 20 healthy tests, a unit's gain loss is known to a few thousandths of a per
    cent; against the tolerance table alone, to tenths (the unit's own gains are not known)."""
    sigma = {}
    for commission in (0, 20):
        (run,) = diagnosed_runs(1, diagnoser, seed=3, commission=commission)
        sigma[commission] = float(np.nanmedian(run.faults["gain_loss"][:, 3]))
    assert sigma[20] < 0.1 * sigma[0]
