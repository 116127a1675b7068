"""Operational windows: their length and overlap, the same windows whatever the blocks, and
the stretches that are not ordinary operation (a step test, a lost sample, a gap, an end stop)."""

import numpy as np
import pytest

from ehafdi_monitor.core.windows.operational import (
    OperationalWindower,
    check_operational,
    node_operational_windower,
    operational_windows,
)

RATE = 10_000.0


def record(seconds: float, seed: int = 1):
    rng = np.random.default_rng(seed)
    n = int(seconds * RATE)
    t = np.arange(n) / RATE
    command = 0.002 * np.sin(2 * np.pi * 1.3 * t)
    return t, command, command + 1e-5 * rng.standard_normal(n), 1e-6 * rng.standard_normal(n)


def test_windows_have_the_length_and_the_overlap_asked():
    t, c, j, s = record(5.0)
    plain = operational_windows(t, c, j, s, window_s=1.0)
    assert len(plain) == 4 and all(w.valid for w in plain)
    assert [w.command_m.size for w in plain] == [10_001] * 4
    np.testing.assert_allclose([w.start_time_s for w in plain], [0.0, 1.0, 2.0, 3.0], atol=1e-9)
    half = operational_windows(t, c, j, s, window_s=1.0, overlap=0.5)
    np.testing.assert_allclose([w.start_time_s for w in half][:3], [0.0, 0.5, 1.0], atol=1e-9)
    np.testing.assert_array_equal(half[1].jack_m, j[5000:15001])
    assert [w.index for w in half] == list(range(len(half)))


def test_the_blocks_do_not_change_the_windows():
    t, c, j, s = record(3.5)
    whole = operational_windows(t, c, j, s, window_s=0.5, overlap=0.25)
    windower = node_operational_windower(0.5, 0.25)
    pieces, at = [], 0
    for size in [1, 999, 37, 4000, 12345] * 3:
        if at >= t.size:
            break
        pieces += windower.push(t[at], c[at:at + size], j[at:at + size], s[at:at + size])
        at += size
    assert len(pieces) == len(whole)
    for a, b in zip(whole, pieces):
        assert a.start_time_s == pytest.approx(b.start_time_s)
        np.testing.assert_array_equal(a.spool_m, b.spool_m)


def test_a_step_test_is_not_cut_and_a_lost_sample_or_an_end_stop_is_no_operational_window():
    t, c, j, s = record(4.1)
    c = c.copy()
    c[12_000:] += 0.01                       # a 10 mm step in the second window
    j = j.copy()
    j[25_000] = np.nan                       # a lost jack sample in the third
    j[35_000:] = 0.2                         # the fourth at the end stop
    windower = node_operational_windower(1.0)
    windows = windower.push(0.0, c, j, s)
    assert windower.skipped_steps == 1 and [round(w.start_time_s) for w in windows] == [0, 2, 3]
    assert windows[0].valid
    assert "lost" in windows[1].reason
    assert "end stop" in windows[2].reason


def test_a_gap_starts_the_cutting_afresh():
    windower = OperationalWindower(window_s=0.1)
    t, c, j, s = record(0.3)
    out = windower.push(0.0, c[:800], j[:800], s[:800])
    out += windower.push(0.5, c[800:], j[800:], s[800:])       # 0.42 s of samples missing
    assert [round(w.start_time_s, 9) for w in out] == [0.5, 0.6]     # none from the 800 samples before it


@pytest.mark.parametrize("window_s, overlap, words", [(0.0, 0.0, "positive"), (1.0, 0.95, "overlap"),
                                                      (7.0, 0.0, "more than"), (0.005, 0.0, "fewer than")])
def test_settings_that_cut_no_window_say_why(window_s, overlap, words):
    assert words in check_operational(window_s, overlap)
    with pytest.raises(ValueError, match=words):
        OperationalWindower(window_s=window_s, overlap=overlap)
