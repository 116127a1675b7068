"""The command profiles flown besides the step tests: their RMS and band, seeded streams that do
not depend on block lengths, doublets and sweeps of the documented shape, and bad settings refused."""

import numpy as np
import pytest
from scipy import signal

from ehafdi_physics.parameters import ParameterError
from ehafdi_sim.core.command_profiles import COMMAND_PRESETS, CommandProfile

RATE = 10_000.0


def run(profile: CommandProfile, seconds: float, block: int = 1000) -> np.ndarray:
    n = int(seconds * RATE)
    return np.concatenate([profile.commands(k, min(block, n - k)) for k in range(0, n, block)])


@pytest.mark.parametrize("preset", sorted(COMMAND_PRESETS))
def test_the_random_profile_has_its_rms_and_its_band(preset):
    band, rms_mm = COMMAND_PRESETS[preset]
    x = run(CommandProfile("random", band, rms_mm * 1e-3, RATE, seed=3), 600.0)
    assert np.sqrt(np.mean(x ** 2)) == pytest.approx(rms_mm * 1e-3, rel=0.05)
    f, power = signal.welch(x, fs=RATE, nperseg=2 ** 17)
    inside = power[(f >= band[0]) & (f <= band[1])].sum() / power.sum()
    assert inside > 0.85                                      # a 4th-order Butterworth edge's skirts
    assert power[f > 3 * band[1]].sum() / power.sum() < 1e-3


def test_the_random_profile_is_its_seed_whatever_the_blocks():
    a = run(CommandProfile("random", (0.2, 3.0), 2e-3, RATE, seed=7), 5.0, block=100)
    b = run(CommandProfile("random", (0.2, 3.0), 2e-3, RATE, seed=7), 5.0, block=4096)
    c = run(CommandProfile("random", (0.2, 3.0), 2e-3, RATE, seed=8), 5.0)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    # a block that starts later skips the samples before it, as a stalled simulator does
    skipping = CommandProfile("random", (0.2, 3.0), 2e-3, RATE, seed=7)
    skipping.commands(0, 1000)
    np.testing.assert_array_equal(skipping.commands(30_000, 500), a[30_000:30_500])
    with pytest.raises(ValueError, match="stream"):
        skipping.commands(100, 10)


def test_doublets_are_plus_then_minus_their_amplitude_once_a_period():
    x = run(CommandProfile("doublets", (0.2, 2.5), 2e-3, RATE, seed=0), 10.0)
    half = int(RATE / (2 * 2.5))
    period = int(RATE / 0.2)
    np.testing.assert_array_equal(x[:half], 2e-3)
    np.testing.assert_array_equal(x[half:2 * half], -2e-3)
    assert np.all(x[2 * half:period] == 0.0)
    np.testing.assert_array_equal(x[period:2 * period], x[:period])


def test_a_sweep_spans_its_band_without_a_jump_where_it_repeats():
    profile = CommandProfile("sweep", (0.5, 5.0), 2e-3, RATE, seed=0)
    x = run(profile, 100.0)
    assert np.sqrt(np.mean(x ** 2)) == pytest.approx(2e-3, rel=0.03)
    assert np.max(np.abs(x)) == pytest.approx(np.sqrt(2) * 2e-3, rel=1e-3)
    # no sample-to-sample step above the fastest sine's own (2 pi f_high A / rate)
    assert np.max(np.abs(np.diff(x))) < 1.01 * 2 * np.pi * 5.0 * np.sqrt(2) * 2e-3 / RATE
    f, power = signal.welch(x, fs=RATE, nperseg=2 ** 16)
    assert power[(f >= 0.4) & (f <= 6.0)].sum() / power.sum() > 0.95


def test_steps_and_a_zero_rms_add_nothing():
    assert not np.any(CommandProfile("steps", (0.2, 3.0), 2e-3, RATE, seed=0).commands(0, 100))
    assert not np.any(CommandProfile("random", (0.2, 3.0), 0.0, RATE, seed=0).commands(0, 100))


@pytest.mark.parametrize("profile, band, rms, says", [
    ("gust", (0.2, 3.0), 2e-3, "command_profile"),
    ("random", (3.0, 0.2), 2e-3, "low < high"),
    ("random", (0.2, 6000.0), 2e-3, "half the sensor rate"),
    ("random", (0.2,), 2e-3, "two frequencies"),
    ("random", (0.2, 3.0), -1e-3, "RMS"),
])
def test_bad_profiles_are_refused_naming_why(profile, band, rms, says):
    with pytest.raises(ParameterError, match=says):
        CommandProfile(profile, band, rms, RATE, seed=0)
