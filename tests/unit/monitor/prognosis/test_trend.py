"""core.prognosis: trend and model recovery, interval coverage, outliers, segments, no trend."""
import math

import numpy as np
import pytest

from ehafdi_monitor.core.prognosis.trend import (
    ACCEPTED,
    EXPONENTIAL,
    IGNORED,
    LINEAR,
    NEW_SEGMENT,
    SEGMENT_CLOCK,
    SEGMENT_MAINTENANCE,
    SUSPECT,
    FaultPrognoser,
    Prognoser,
    PrognosisConfig,
    crossing_times,
    fit_segment,
    prognose,
)

SIGMA = 0.15                      # pp, a clogging diagnosis at the paper's noise


def linear_run(seed, n=40, life_h=700.0, start=1.0, sigma=SIGMA, until=1.0, eol=15.0):
    """Irregular test times over `until` of a linear life reaching eol at life_h."""
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.0, until * life_h, n))
    rate = (eol - start) / life_h
    truth = start + rate * t
    return t, truth + rng.normal(0.0, sigma, n), np.full(n, sigma), rate


def exponential_run(seed, n=60, life_h=500.0, start=1.0, u=2.0, sigma=SIGMA, until=1.0, eol=15.0):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.0, until * life_h, n))
    k = u / life_h
    r0 = (eol - start) * k / math.expm1(u)
    truth = start + r0 * np.expm1(k * t) / k
    return t, truth + rng.normal(0.0, sigma, n), np.full(n, sigma), (r0, k)


def gamma_run(seed, n=120, rate=0.05, shape=1.0, start=1.0, sigma=SIGMA, until=0.7, eol=15.0):
    """Regular-ish test times over `until` of a gamma-process life (mean rate, shape per hour):
    (t, diagnosed, sigma, true end of life)."""
    rng = np.random.default_rng(seed)
    grid = np.arange(0.0, 3.0 * (eol - start) / rate, 0.25)
    path = start + np.concatenate([[0.0], np.cumsum(rng.gamma(shape * 0.25, rate / shape, grid.size - 1))])
    life = float(np.interp(eol, path, grid))
    t = np.sort(rng.uniform(0.0, until * life, n))
    truth = np.interp(t, grid, path)
    return t, truth + rng.normal(0.0, sigma, n), np.full(n, sigma), life


def test_linear_rate_recovered_within_its_sigma():
    # A straight line could still be a random growth that happened to run straight: the rate's
    # sigma allows for it, so the errors are within one sigma more often than 68 %.
    z = []
    for seed in range(30):
        t, y, s, rate = linear_run(seed)
        p = prognose(t, y, s)
        assert p.model == LINEAR
        z.append((p.rate_pct_per_h - rate) / p.rate_sigma_pct_per_h)
    z = np.abs(z)
    assert z.max() < 3.0 and np.mean(z < 1.0) >= 0.6


def test_the_mean_rate_of_a_random_growth_is_recovered_within_its_sigma():
    z = []
    for seed in range(30):
        t, y, s, _ = gamma_run(seed, shape=0.5)
        p = prognose(t, y, s)
        z.append((p.rate_pct_per_h - 0.05) / p.rate_sigma_pct_per_h)
    z = np.abs(z)
    assert z.max() < 4.0 and 0.5 <= np.mean(z < 1.0) <= 0.9      # about 68 % within one sigma
    assert np.mean(z < 2.0) >= 0.85


def test_damage_now_and_threshold_crossing_of_a_clean_line():
    t = np.linspace(0.0, 400.0, 41)
    y = 1.0 + 0.02 * t
    p = prognose(t, y, np.full(t.size, 0.01))
    assert p.damage_pct == pytest.approx(9.0, abs=0.01)
    assert p.rate_pct_per_h == pytest.approx(0.02, rel=1e-3)
    assert p.end_of_life.time_h == pytest.approx(700.0, rel=1e-3)
    assert p.end_of_life.low_h < 700.0 < p.end_of_life.high_h
    assert p.threshold(10.0).time_h == pytest.approx(450.0, rel=1e-3)
    assert p.diagnoses_used == 41 and p.segment == 0


def test_exponential_chosen_for_exponential_data_and_linear_for_linear():
    exp_chosen = sum(prognose(*exponential_run(seed)[:3]).model == EXPONENTIAL for seed in range(10))
    lin_chosen = sum(prognose(*linear_run(seed, n=60)[:3]).model == LINEAR for seed in range(10))
    assert exp_chosen >= 9 and lin_chosen >= 9


def test_exponential_growth_constant_recovered():
    t, y, s, (r0, k) = exponential_run(3, n=80, u=2.5)
    p = prognose(t, y, s)
    assert p.model == EXPONENTIAL and p.model_probability > 0.99
    assert p.growth_per_h == pytest.approx(k, rel=0.15)
    assert p.rate_pct_per_h == pytest.approx(r0 * math.exp(k * t[-1]), rel=0.05)


def test_short_history_stays_linear():
    # a few points cannot justify the extra growth parameter
    t, y, s, _ = exponential_run(0, n=7, u=1.0)
    assert prognose(t, y, s).model == LINEAR


@pytest.mark.parametrize("kind", ["linear", "exponential"])
def test_end_of_life_interval_coverage_over_seeds(kind):
    """5-95 % intervals hold the true end of life of a smooth growth at least 80 % of the time. They
    allow for a random growth the diagnoses cannot rule out, so they are wider than the smooth
    models' alone, but stay a fraction of the life left."""
    hits, widths = [], []
    for seed in range(60):
        if kind == "linear":
            t, y, s, _ = linear_run(100 + seed, n=30, until=0.6)
            truth = 700.0
        else:
            t, y, s, _ = exponential_run(100 + seed, n=40, until=0.7, u=1.5)
            truth = 500.0
        e = prognose(t, y, s).end_of_life
        assert e.predicted
        hits.append(e.low_h <= truth <= e.high_h)
        widths.append((e.high_h - e.low_h) / (truth - t[-1]))
    assert np.mean(hits) >= 0.8              # 60 seeds: 1.00 (linear), 0.97 (exponential)
    # measured medians: 0.16 (linear), 0.30 (exponential)
    assert np.median(widths) < (0.25 if kind == "linear" else 0.5)


@pytest.mark.parametrize("shape", [0.5, 2.0, 8.0])
def test_end_of_life_interval_coverage_of_a_random_growth(shape):
    """The damage grows as a gamma process: the intervals carry its randomness, and hold the true
    end of life about 90 % of the time; the smooth models alone hold it far less often."""
    hits, smooth_hits = [], []
    for seed in range(40):
        t, y, s, truth = gamma_run(200 + seed, shape=shape, n=100, until=0.6)
        e = prognose(t, y, s).end_of_life
        alone = prognose(t, y, s, PrognosisConfig(random_growth=False)).end_of_life
        hits.append(e.predicted and e.low_h <= truth <= e.high_h)
        smooth_hits.append(alone.predicted and alone.low_h <= truth <= alone.high_h)
    # 40 seeds: 0.85, 0.85, 0.975 (the smooth models alone: 0.25, 0.23, 0.35); at shape 8 the
    # diagnosis noise dominates the growth's own and the intervals are conservative
    assert np.mean(hits) >= 0.8 and (shape >= 8 or np.mean(hits) <= 0.99)
    if shape < 8:
        assert np.mean(smooth_hits) < np.mean(hits) - 0.15


def test_one_outlier_moves_the_end_of_life_by_less_than_five_percent():
    for seed in range(5):
        t, y, s, _ = linear_run(seed, n=40, until=0.6)
        clean = prognose(t, y, s).end_of_life.time_h
        rul = clean - t[-1]
        for where in (0, 20, 39):           # first, middle and last diagnosis
            for size in (-100.0, -10.0, 4.0, 10.0, 100.0):
                bad = y.copy()
                bad[where] += size * SIGMA
                moved = prognose(t, bad, s).end_of_life.time_h
                assert moved is not None
                # the newest diagnosis says most of the damage now, if the growth may be random:
                # one below the gate (4 sigma) moves it more
                limit = 0.15 if (where, size) == (39, 4.0) else 0.05
                assert abs(moved - clean) <= limit * rul, (seed, where, size)


def test_wild_window_is_held_as_suspect_then_counted_as_outlier():
    t, y, s, _ = linear_run(1, n=30, until=0.5)
    fp = FaultPrognoser()
    fp.extend(t[:20], y[:20], s[:20])
    assert fp.update(t[20], 30.0, SIGMA) == SUSPECT
    assert fp.update(t[21], y[21], s[21]) == ACCEPTED
    p = fp.prognosis()
    assert p.outliers == 1 and p.diagnoses_used == 21


def test_maintenance_drop_starts_a_new_segment_with_a_positive_rate():
    rng = np.random.default_rng(4)
    t = np.arange(0.0, 600.0, 10.0)
    truth = np.where(t < 300.0, 1.0 + 0.03 * t, 0.5 + 0.02 * (t - 300.0))
    y = truth + rng.normal(0.0, SIGMA, t.size)
    fp = FaultPrognoser()
    outcomes = fp.extend(t, y, np.full(t.size, SIGMA))
    assert outcomes.count(NEW_SEGMENT) == 1
    assert outcomes[outcomes.index(NEW_SEGMENT) - 2:outcomes.index(NEW_SEGMENT)] == [SUSPECT, SUSPECT]
    p = fp.prognosis()
    assert p.segment == 1 and p.segment_reason == SEGMENT_MAINTENANCE and p.segment_start_h == 300.0
    assert p.rate_pct_per_h == pytest.approx(0.02, abs=4 * p.rate_sigma_pct_per_h)
    assert p.damage_pct == pytest.approx(0.5 + 0.02 * 290.0, abs=0.2)
    assert p.end_of_life.time_h == pytest.approx(300.0 + 14.5 / 0.02, rel=0.05)


def test_maintenance_with_tiny_sigma_and_growth_right_after():
    # gain loss: sigma 0.005 pp, the new level already grows between the confirming points
    t = np.arange(0.0, 400.0, 5.0)
    truth = np.where(t < 200.0, 2.0 + 0.05 * t, 0.3 + 0.04 * (t - 200.0))
    y = truth + np.random.default_rng(0).normal(0.0, 0.005, t.size)
    fp = FaultPrognoser("gain_loss")
    assert fp.extend(t, y, np.full(t.size, 0.005)).count(NEW_SEGMENT) == 1
    assert fp.prognosis().rate_pct_per_h == pytest.approx(0.04, rel=0.01)


@pytest.mark.parametrize("slope", [0.0, -0.002])
def test_no_trend_is_not_predicted(slope):
    rng = np.random.default_rng(2)
    t = np.sort(rng.uniform(0.0, 500.0, 60))
    y = 3.0 + slope * t + rng.normal(0.0, SIGMA, t.size)
    p = prognose(t, y, np.full(t.size, SIGMA))
    for prediction in p.thresholds:
        assert not prediction.predicted and prediction.time_h is None and prediction.low_h is None
        assert "growth" in prediction.reason
    assert math.isfinite(p.damage_pct) and math.isfinite(p.rate_pct_per_h)


def test_extrapolation_beyond_the_horizon_is_not_predicted():
    t = np.linspace(0.0, 10.0, 20)         # 10 h of data, end of life 700 h away
    p = prognose(t, 1.0 + 0.02 * t, np.full(t.size, 0.001))
    assert not p.end_of_life.predicted and "horizon" in p.end_of_life.reason
    capped = prognose(np.linspace(0, 400, 40), 1 + 0.02 * np.linspace(0, 400, 40), np.full(40, 0.01),
                      PrognosisConfig(horizon_h=100.0))
    assert not capped.end_of_life.predicted and capped.threshold(10.0).predicted


def test_irregular_times_and_a_long_gap():
    rng = np.random.default_rng(5)
    t = np.sort(np.concatenate([rng.uniform(0, 100, 15), rng.uniform(300, 350, 10)]))
    rate = 0.025
    y = 1.0 + rate * t + rng.normal(0.0, SIGMA, t.size)
    p = prognose(t, y, np.full(t.size, SIGMA))
    assert abs(p.rate_pct_per_h - rate) < 3 * p.rate_sigma_pct_per_h
    assert p.end_of_life.low_h < 560.0 < p.end_of_life.high_h


def test_the_scatter_beyond_the_stated_sigma_is_estimated_and_widens_the_interval():
    t, _, _, _ = linear_run(0, n=60)
    truth = 1.0 + 0.02 * t
    y = truth + np.random.default_rng(9).normal(0.0, 4 * SIGMA, t.size)   # 4x the stated sigma
    p = prognose(t, y, np.full(t.size, SIGMA))
    assert 2.5 < p.noise_scale < 6.0
    small = prognose(t, truth + np.random.default_rng(9).normal(0.0, SIGMA / 4, t.size), np.full(t.size, SIGMA))
    assert small.noise_scale < 0.5                                          # a quarter of it
    assert p.rate_sigma_pct_per_h > 2.5 * prognose(t, truth + (y - truth) / 4,
                                                   np.full(t.size, SIGMA)).rate_sigma_pct_per_h


def test_incremental_equals_batch_and_memory_is_bounded():
    t, y, s, _ = linear_run(6, n=120)
    config = PrognosisConfig(window=50)
    fp = FaultPrognoser(config=config)
    for row in zip(t, y, s):
        fp.update(*row)
    batch = prognose(t, y, s, config)
    assert fp.prognosis() == batch
    assert batch.diagnoses_used == 50


def test_unusable_diagnoses_are_ignored_and_a_restarted_clock_starts_a_segment():
    fp = FaultPrognoser()
    assert fp.update(1.0, 2.0, 0.1, "unknown") == IGNORED
    assert fp.update(1.0, math.nan, 0.1) == IGNORED
    assert fp.update(1.0, 2.0, 0.1) == ACCEPTED
    assert fp.update(1.0, 2.1, 0.1) == IGNORED             # same time again
    assert fp.update(2.0, 2.1, 0.1) == ACCEPTED
    assert fp.update(0.5, 2.2, 0.1) == ACCEPTED            # the clock went back
    p = fp.prognosis()
    assert p.segment_reason == SEGMENT_CLOCK and p.diagnoses_used == 1 and p.model == "none"
    assert not p.end_of_life.predicted


def test_prognoser_of_an_actuator_and_config_checks():
    prognoser = Prognoser()
    for i in range(10):
        prognoser.update(float(i), {"clogging": (1 + 0.5 * i, 0.1), "gain_loss": (0.2, 0.005, "diagnosed")})
    p = prognoser.prognosis()
    assert p["clogging"].end_of_life.time_h == pytest.approx(28.0, rel=0.02)
    assert not p["gain_loss"].end_of_life.predicted
    with pytest.raises(ValueError):
        PrognosisConfig(linear_prior=1.0)
    assert PrognosisConfig(thresholds_pct=(10.0, 15.0), end_of_life_pct=12.0).all_thresholds_pct == (10, 12, 15)


def test_crossing_times_and_fit_segment():
    tau = crossing_times(15.0, d=np.array([5.0, 5.0, 5.0, 16.0]), r=np.array([0.1, -0.1, 0.1, 0.1]),
                         k=np.array([0.0, 0.0, 0.01, 0.0]))
    assert tau[0] == pytest.approx(100.0) and tau[1] == math.inf
    assert tau[2] == pytest.approx(math.log(1 + 0.01 * 10 / 0.1) / 0.01)
    assert tau[3] == pytest.approx(-10.0)
    with pytest.raises(ValueError):
        fit_segment([1.0], [1.0], [0.1], 1.0, PrognosisConfig())


def test_a_fit_moved_to_another_reference_time_is_the_fit_made_there():
    # Linear only (fewer diagnoses than the exponential model needs): re-referencing is exact.
    t, y, s, _ = linear_run(3, n=6)
    config = PrognosisConfig()
    moved = fit_segment(t, y, s, t_ref=float(t[-1]), config=config).at(float(t[-1]) + 50.0)
    refit = fit_segment(t, y, s, t_ref=float(t[-1]) + 50.0, config=config)
    assert moved.t_ref == refit.t_ref
    np.testing.assert_allclose(moved.moments(True), refit.moments(True), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(moved.cov, refit.cov, rtol=1e-9, atol=1e-15)


def test_an_exponential_fit_moved_forward_follows_its_own_trajectories():
    t, y, s, _ = exponential_run(4)
    p = fit_segment(t, y, s, t_ref=float(t[-1]), config=PrognosisConfig())
    d, r, k, _, q = p.sample(20000, np.random.default_rng(0), averaging=True)
    dt = 30.0
    phi = np.where(k == 0, dt, np.expm1(k * dt) / np.where(k == 0, 1.0, k))
    ahead = d + r * phi + np.sqrt(q * phi) * np.random.default_rng(1).standard_normal(d.size)   # and its random growth
    damage, damage_sigma, *_ = p.at(float(t[-1]) + dt).moments(True)
    assert damage == pytest.approx(float(np.mean(ahead)), abs=4 * float(np.std(ahead)) / math.sqrt(ahead.size))
    assert damage_sigma == pytest.approx(float(np.std(ahead)), rel=0.03)


def run_prognoser(config, t, y, s):
    prognoser = FaultPrognoser(config=config)
    predictions = []
    for row in zip(t, y, s):
        prognoser.update(*row)
        predictions.append(prognoser.prognosis())
    return predictions, prognoser.fits


# measured: 0.015 / 0.03 (linear), 0.26 / 0.59 (exponential, whose growth and diffusion grids move
# most between fits) of the 5-95 % interval, at the 95th percentile and at most
@pytest.mark.parametrize("run, eol_limits", [
    (lambda: linear_run(5, n=420, life_h=1000.0, until=0.8), (0.1, 0.2)),
    (lambda: exponential_run(6, n=420, until=0.8), (0.35, 0.75))], ids=["linear", "exponential"])
def test_a_long_history_updated_between_refits_predicts_as_refitting_it_every_time(run, eol_limits):
    t, y, s, _ = run()
    every, every_fits = run_prognoser(PrognosisConfig(refit_fraction=0.0), t, y, s)
    cadenced, cadenced_fits = run_prognoser(PrognosisConfig(refit_fraction=0.05), t, y, s)
    assert every_fits >= len(t) and cadenced_fits < 0.25 * every_fits
    pairs = list(zip(every[20:], cadenced[20:]))
    predicted = [(a.end_of_life.time_h is not None, b.end_of_life.time_h is not None) for a, b in pairs]
    assert np.mean([x == y for x, y in predicted]) >= 0.95   # the two predict at the same diagnoses
    both = [pair for pair, (x, y) in zip(pairs, predicted) if x and y]
    assert len(both) >= 200
    # it trails by at most 5 % of the diagnoses (and holds the exponential model back for as long)
    eol = np.array([abs(a.end_of_life.time_h - b.end_of_life.time_h) / (a.end_of_life.high_h - a.end_of_life.low_h)
                    for a, b in both])
    damage = np.array([abs(a.damage_pct - b.damage_pct) / a.damage_sigma_pct for a, b in pairs])
    # of the 5-95 % interval (between fits the growth and diffusion grids are the last fit's)
    assert np.percentile(eol, 95) < eol_limits[0] and eol.max() < eol_limits[1]
    assert np.percentile(damage, 95) < 0.5 and damage.max() < 1.5    # of the damage's sigma
    # the damage now follows the newest diagnosis time, refit or not
    assert cadenced[-1].t_h == t[-1]


def test_refit_fraction_is_checked():
    with pytest.raises(ValueError, match="refit_fraction"):
        PrognosisConfig(refit_fraction=1.0)


def test_one_high_diagnosis_between_fits_does_not_switch_the_model():
    t, y, s, _ = linear_run(8, n=300, life_h=1000.0, until=0.7)
    prognoser = FaultPrognoser(config=PrognosisConfig())
    prognoser.extend(t, y, s)
    before = prognoser.prognosis()
    assert before.model == LINEAR
    t_next = float(t[-1]) + float(np.median(np.diff(t)))
    expected = before.damage_pct + before.rate_pct_per_h * (t_next - t[-1])
    fits = prognoser.fits
    assert prognoser.update(t_next, expected + 4.5 * SIGMA, SIGMA) == ACCEPTED   # below the gate
    after = prognoser.prognosis()
    assert prognoser.fits == fits                                # taken in between fits
    assert after.model == LINEAR
    assert after.model_probability >= before.model_probability - 1e-12
    life = before.end_of_life.time_h - t[0]
    assert abs(after.end_of_life.time_h - before.end_of_life.time_h) <= 0.05 * life
