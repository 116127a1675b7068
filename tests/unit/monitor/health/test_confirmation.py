"""Confirmed levels: raised on M of N windows, lowered only when M of them exclude the level."""

import numpy as np
import pytest

from ehafdi_monitor.core.diagnosis.diagnoser import Diagnosis
from ehafdi_monitor.core.diagnosis.levels import FaultEstimate
from ehafdi_monitor.core.health.confirmation import LevelConfirmation, check_confirmation
from ehafdi_monitor.core.health.status import fault_level_status


def window(clogging_pct, gain_loss_pct=0.0, sigma_pct=(0.06, 0.005), verdict="diagnosed", commissioned=True):
    faults = [FaultEstimate.from_estimate(pct, s, -1, float("nan"), commissioned)
              for pct, s in zip((clogging_pct, gain_loss_pct), sigma_pct)]
    return Diagnosis(verdict, "", *faults)


def changes(confirmation, diagnoses) -> tuple[int, int]:
    """(changes of the confirmed clogging level, of the status it gives)."""
    levels = [confirmation.update(d)["clogging"] for d in diagnoses]
    statuses = [fault_level_status(level) for level in levels]
    return int(np.count_nonzero(np.diff(levels))), int(np.count_nonzero(np.diff(statuses)))


def test_a_jump_from_level_0_to_3_is_confirmed_on_its_third_window():
    c = LevelConfirmation()
    for _ in range(10):
        assert c.update(window(1.0))["clogging"] == 0
    assert [c.update(window(20.0))["clogging"] for _ in range(3)] == [0, 0, 3]


@pytest.mark.parametrize("sigma", [(0.06, 0.005), (0.14, 0.36)])
@pytest.mark.parametrize("boundary_pct", [5.0, 10.0, 15.0])
def test_a_unit_held_on_a_level_boundary_changes_its_status_at_most_once_in_200_windows(boundary_pct, sigma):
    """The damage grows to a boundary and stays there: the confirmed level moves up once."""
    rng = np.random.default_rng(int(boundary_pct * 10 + sigma[1] * 100))
    commissioned = sigma[1] < 0.01
    c = LevelConfirmation()
    for _ in range(20):
        c.update(window(boundary_pct - 2.0, 2.0, sigma, commissioned=commissioned))
    estimates = boundary_pct + sigma[0] * rng.standard_normal(200)
    diagnoses = [window(e, 2.0, sigma, commissioned=commissioned) for e in estimates]
    per_window = [d.clogging.level if d.clogging.named else -1 for d in diagnoses]
    assert np.count_nonzero(np.diff(per_window)) > 20      # the window's own level flickers
    level_changes, status_changes = changes(c, diagnoses)
    assert level_changes <= 1 and status_changes <= 1


def test_a_level_is_lowered_when_three_windows_exclude_it_and_not_before():
    c = LevelConfirmation()
    for _ in range(5):
        c.update(window(12.0))
    assert c.confirmed["clogging"] == 2
    assert [c.update(window(7.0))["clogging"] for _ in range(3)] == [2, 2, 1]


def test_windows_that_name_no_level_vote_what_their_interval_says():
    c = LevelConfirmation()
    # before commissioning: 11 +- 2 % names no level, but it is certainly above 5 %
    wide = window(11.0, 0.0, (1.0, 0.005), commissioned=False)
    assert not wide.clogging.named
    assert [c.update(wide)["clogging"] for _ in range(3)] == [0, 0, 1]
    unknown = window(30.0, verdict="unknown")
    assert not unknown.named and c.update(unknown)["clogging"] == 1   # one window is no confirmation


def test_reset_and_resize():
    c = LevelConfirmation()
    for _ in range(3):
        c.update(window(20.0))
    c.resize(3, 1)
    assert c.confirmed["clogging"] == 3 and c.update(window(1.0))["clogging"] == 0
    c.reset()
    assert c.confirmed == {"clogging": 0, "gain_loss": 0, "flow_gain_loss": 0}


@pytest.mark.parametrize("windows, votes", [(5, 6), (0, 0), (101, 3), (5.5, 3), (True, 1)])
def test_counts_that_make_no_confirmation_are_refused(windows, votes):
    with pytest.raises(ValueError, match="confirmation"):
        check_confirmation(windows, votes)


def test_real_diagnoses_of_a_unit_on_the_error_boundary_change_its_status_once_in_200_windows():
    """A nominal unit with the paper's noise, clogging held at 15.0 % (levels 2 and 3: WARN and
    ERROR) for 200 step tests, each diagnosed: the window's own status flips, the confirmed one
    changes once."""
    from ehafdi_monitor.core.diagnosis.diagnoser import Diagnoser, WindowTraces, default_model_path
    from ehafdi_monitor.core.windows.windowing import features_of_window
    from ehafdi_tools.offline import simulated_windows

    diagnoser = Diagnoser.from_file(default_model_path())
    c = LevelConfirmation()
    for _ in range(5):
        c.update(window(12.0, 2.0))                    # level 2 confirmed before the damage reaches 15 %
    n = 200
    diagnoses = [diagnoser.diagnose(features_of_window(w), WindowTraces.of_window(w))
                 for _, w in simulated_windows(np.full(n, 0.15), np.full(n, 0.02), seed=np.arange(n) + 700,
                                               noise_jack_m=10e-6, noise_spool_m=1e-6)]
    per_window = [fault_level_status(d.clogging.level) for d in diagnoses if d.named]   # as one window said
    assert np.count_nonzero(np.diff(per_window)) >= 10
    assert changes(c, diagnoses)[1] <= 1
