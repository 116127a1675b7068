"""A window replayed under several physics in one kernel call is, row by row, the replay under
each alone, to the bit: the late fit's finite differences batched cannot move a diagnosis."""
import dataclasses

import numpy as np
import pytest

from ehafdi_monitor.core.diagnosis.replay import replay_rows, replay_variants
from ehafdi_physics.faults import fault_laws
from ehafdi_physics.parameters import EhaParameters, changed_parameters

RATE_HZ = 10_000.0


@pytest.fixture(scope="module")
def window():
    """A 10 mm step from rest, its jack record a smooth approach with the paper's noise on it."""
    rng = np.random.default_rng(31)
    n_pre, n = 150, 600
    t = np.arange(n - n_pre) / RATE_HZ
    jack = np.concatenate([np.zeros(n_pre), 0.01 * (1.0 - np.exp(-t / 0.012))]) + 1e-5 * rng.standard_normal(n)
    command = np.concatenate([np.zeros(n_pre), np.full(n - n_pre, 0.01)])
    return command, jack, n_pre


def test_each_variant_is_its_physics_replayed_alone(window):
    command, jack, n_pre = window
    nominal = EhaParameters()
    gains = tuple(np.atleast_1d(g) for g in fault_laws(nominal, 0.08, 0.12))
    variants = [(nominal, 1.0), (changed_parameters(nominal, amplifier_gain_factor=1.001), 1.0),
                (changed_parameters(nominal, flow_gain_factor=0.999), 1.0),
                (dataclasses.replace(nominal, jack_sensor_bandwidth_hz=2000.0), 1.0), (nominal, 0.95)]
    offsets = (2e-6, -1e-7)
    jacks, spools = replay_variants(variants, gains, command, jack, n_pre, offsets, RATE_HZ)
    assert jacks.shape == spools.shape == (len(variants), jack.size)
    for row, (physics, share) in enumerate(variants):
        alone_jack, alone_spool = replay_rows(physics, gains, command, jack[None], n_pre, offsets, share, RATE_HZ)
        np.testing.assert_array_equal(jacks[row], alone_jack[0])
        np.testing.assert_array_equal(spools[row], alone_spool[0])
    # and the variants differ: each row is its own physics, not the first row's
    assert all(np.any(spools[row] != spools[0]) for row in range(1, len(variants)))


def test_variants_of_another_time_step_are_refused(window):
    command, jack, n_pre = window
    nominal = EhaParameters()
    gains = tuple(np.atleast_1d(g) for g in fault_laws(nominal, 0.0, 0.0))
    finer = dataclasses.replace(nominal, time_step_s=nominal.time_step_s / 2)
    with pytest.raises(ValueError, match="time step"):
        replay_variants([(nominal, 1.0), (finer, 1.0)], gains, command, jack, n_pre, (0.0, 0.0), RATE_HZ)
