"""The information a window carries about each fault, against the figures it must give: a step
test's bound near the fit's own sigma, none in a held position, more from an active command than
from a gentle one, information adding over windows, and the gate per fault."""

import math

import numpy as np
import pytest

from ehafdi_monitor.core.diagnosis.information import GATE_SIGMA_PCT, WindowInformation, gate, window_information
from ehafdi_physics.parameters import EhaParameters
from ehafdi_sim.core.command_profiles import COMMAND_PRESETS, CommandProfile

RATE = 10_000.0
NOISE = dict(jack_sigma_m=10e-6, spool_sigma_m=1e-6)      # the paper's
P = EhaParameters()


def step_command(n=2001, rest=100):
    command = np.full(n + rest, 0.01)
    command[:rest] = 0.0
    return command


def preset_command(preset: str, seconds: float, seed: int) -> np.ndarray:
    band, rms_mm = COMMAND_PRESETS[preset]
    return CommandProfile("random", band, rms_mm * 1e-3, RATE, seed).commands(0, int(seconds * RATE))


def test_a_step_test_bounds_both_faults_as_the_fit_finds_them():
    """One 10 mm step test at clogging and gain loss 10 %: about 0.02 pp and 0.002 pp, below the
    step fit's own sigma at the paper's noise (0.06 and 0.004 pp, with the unit's parameters free)."""
    bound = window_information(P, step_command(), RATE, 0.10, 0.10, **NOISE).bound_sigma_pct
    assert 0.010 < bound["clogging"] < 0.06
    assert 0.0010 < bound["gain_loss"] < 0.0044
    assert gate(window_information(P, step_command(), RATE, 0.10, 0.10, **NOISE)) == {"clogging": "", "gain_loss": ""}


def test_a_held_position_tells_nothing_and_is_withheld():
    info = window_information(P, np.full(20_000, 0.004), RATE, 0.10, 0.10, **NOISE)
    assert np.all(info.fisher == 0.0)
    assert info.bound_sigma_pct == {"clogging": math.inf, "gain_loss": math.inf}
    assert all("tells nothing" in reason for reason in gate(info).values())


def test_an_active_command_tells_more_of_clogging_than_a_gentle_one():
    """Clogging acts on the pilot stage, which a slow command never drives hard: the command's
    band decides what a window can tell (10 s windows of each preset, three seeds)."""
    for seed in (1, 2, 3):
        gentle = window_information(P, preset_command("gentle", 10.0, seed), RATE, 0.10, 0.10, **NOISE)
        active = window_information(P, preset_command("active", 10.0, seed), RATE, 0.10, 0.10, **NOISE)
        assert active.bound_sigma_pct["clogging"] < 0.5 * gentle.bound_sigma_pct["clogging"], seed
        assert active.bound_sigma_pct["gain_loss"] < gentle.bound_sigma_pct["gain_loss"], seed


def test_information_adds_over_windows():
    a = window_information(P, preset_command("gentle", 5.0, 4), RATE, 0.05, 0.05, **NOISE)
    b = window_information(P, preset_command("gentle", 5.0, 5), RATE, 0.05, 0.05, **NOISE)
    both = a + b
    np.testing.assert_allclose(both.fisher, a.fisher + b.fisher)
    assert both.samples == a.samples + b.samples
    for fault in ("clogging", "gain_loss"):
        assert both.bound_sigma_pct[fault] < min(a.bound_sigma_pct[fault], b.bound_sigma_pct[fault])
    # four copies of one window: half its bound
    four = a + a + a + a
    assert four.bound_sigma_pct["clogging"] == pytest.approx(a.bound_sigma_pct["clogging"] / 2, rel=1e-9)


def test_the_gate_is_per_fault():
    """Information on gain loss alone: gain loss may be diagnosed, clogging is withheld."""
    info = WindowInformation(np.array([[0.0, 0.0], [0.0, 1e10]]), 100)
    assert info.bound_sigma_pct == {"clogging": math.inf, "gain_loss": pytest.approx(1e-3)}
    reasons = gate(info)
    assert reasons["gain_loss"] == "" and "clogging" in reasons["clogging"]
    wide = WindowInformation(np.diag([1.0 / (2 * GATE_SIGMA_PCT / 100) ** 2, 1e10]), 100)
    assert "above the gate" in gate(wide)["clogging"] and gate(wide)["gain_loss"] == ""


@pytest.mark.parametrize("bad", [np.array([0.0]), np.array([0.0, np.nan]), np.zeros((2, 5))])
def test_bad_commands_are_refused(bad):
    with pytest.raises(ValueError, match="command"):
        window_information(P, bad, RATE, 0.1, 0.1, **NOISE)
