"""Evaluation of the prognoser (and of the ProgPy peer) on run-to-failure diagnosis sequences.

`evaluate_prognosis(trajectories)` is the reusable part: each trajectory gives, per fault, rows
(t_h, true damage %, diagnosed magnitude %, sigma %), a NaN magnitude meaning "no usable
diagnosis". It replays the diagnoses in order, predicts after each one, and scores the
predictions against the true end of life with ehafdi_tools.prognostics.metrics. Its synthetic
trajectories test the prognoser alone; `ehafdi-eval --trajectory` and `--prognostics` pass the
diagnoses of simulated step tests to the same function.

    python -m ehafdi_tools.prognostics.evaluate --trajectories 100 --out rows.csv
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from ehafdi_monitor.core.prognosis.trend import DIAGNOSED, FAULTS, FaultPrognoser, PrognosisConfig
from ehafdi_tools.prognostics import metrics as pm

PROGNOSER, PROGPY = "prognoser", "progpy"
LINEAR_KIND, ACCELERATING_KIND, MAINTENANCE_KIND = "linear", "accelerating", "maintenance"
CLOGGING_SIGMA_PCT = (0.1, 0.2)                 # expected standard uncertainty of NN7, clogging
GAIN_LOSS_SIGMA_PCT = (0.004, 0.006)            # and gain loss, at the paper's noise
ROW_COLUMNS = ("trajectory", "kind", "fault", "method", "t_h", "lambda", "true_pct", "damage_pct",
               "damage_sigma_pct", "rate_pct_per_h", "rate_sigma_pct_per_h", "model", "eol_h", "eol_low_h",
               "eol_high_h", "true_eol_h", "life_start_h", "in_cone", "covered")


@dataclass(frozen=True)
class Trajectory:
    """One run to failure: per fault an (n, 4) array [t_h, true %, diagnosed %, sigma %].

    lives: optional exact Life per fault (synthetic runs know it); else true_life() finds it
    from the true damage at the tests."""
    name: str
    kind: str
    faults: Mapping[str, np.ndarray]
    lives: Mapping[str, "Life"] = field(default_factory=dict)


@dataclass(frozen=True)
class Life:
    """Where a fault's final life segment starts and when it truly reaches the end of life."""
    start_h: float
    true_eol_h: float


@dataclass
class EvaluationResult:
    metrics: dict
    rows: list = field(default_factory=list)
    seconds: dict = field(default_factory=dict)


# ---- ground truth ----------------------------------------------------------------------------

def true_life(t_h, true_pct, eol_pct: float) -> Life | None:
    """The final life segment (after the last drop of the true damage) and the time the true
    damage reaches eol_pct in it (linear between tests); None if it never does."""
    t, d = np.asarray(t_h, float), np.asarray(true_pct, float)
    drops = np.flatnonzero(np.diff(d) < 0)
    first = int(drops[-1]) + 1 if drops.size else 0
    above = np.flatnonzero(d[first:] >= eol_pct)
    if not above.size:
        return None
    j = first + int(above[0])
    if j == first:
        return Life(float(t[first]), float(t[first]))
    frac = (eol_pct - d[j - 1]) / (d[j] - d[j - 1])
    return Life(float(t[first]), float(t[j - 1] + frac * (t[j] - t[j - 1])))


# ---- synthetic run-to-failure sequences -------------------------------------------------------

def _growth(rng, life_h: float, start_pct: float, eol_pct: float, accelerating: bool):
    """damage(tau) from start_pct reaching eol_pct at tau = life_h: linear or exponential."""
    if not accelerating:
        rate = (eol_pct - start_pct) / life_h
        return lambda tau: start_pct + rate * tau
    u = rng.uniform(0.5, 3.0)                   # rate grows by e^u over the life
    k = u / life_h
    rate = (eol_pct - start_pct) * k / math.expm1(u)
    return lambda tau: start_pct + rate * np.expm1(k * tau) / k


def synthetic_trajectories(n: int = 100, seed: int = 0, eol_pct: float = 15.0,
                           outlier_rate: float = 0.02) -> list:
    """n runs to failure: half linear, 30 % accelerating, 20 % with a maintenance reset;
    irregular test times with gaps; Gaussian diagnosis noise (a little above the stated sigma)
    and occasional wild windows."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        slot = i % 10
        kind = LINEAR_KIND if slot < 5 else ACCELERATING_KIND if slot < 8 else MAINTENANCE_KIND
        truths, ends, starts = {}, [], []
        for fault in FAULTS:
            start = rng.uniform(0.0, 3.0)
            accelerating = kind == ACCELERATING_KIND or (kind == MAINTENANCE_KIND and rng.random() < 0.5)
            life = rng.uniform(200.0, 2000.0)
            first = _growth(rng, life, start, eol_pct, accelerating)
            if kind == MAINTENANCE_KIND:
                t_m = rng.uniform(0.3, 0.6) * life
                reset = rng.uniform(0.0, 1.5)
                life2 = rng.uniform(200.0, 2000.0)
                second = _growth(rng, life2, reset, eol_pct, accelerating)
                truths[fault] = (lambda f1, f2, tm: lambda t: np.where(t < tm, f1(t), f2(t - tm)))(first, second, t_m)
                ends.append(t_m + life2)
                starts.append(t_m)
            else:
                truths[fault] = first
                ends.append(life)
                starts.append(0.0)
        duration = 1.05 * max(ends)
        n_tests = int(rng.integers(80, 200))
        gaps = rng.exponential(1.0, n_tests)
        t = np.cumsum(gaps) / gaps.sum() * duration
        if rng.random() < 0.5:                  # one long gap without step tests
            g0 = rng.uniform(0.1, 0.8) * duration
            t = t[(t < g0) | (t > g0 + rng.uniform(0.05, 0.15) * duration)]
        faults = {}
        for fault in FAULTS:
            lo, hi = CLOGGING_SIGMA_PCT if fault == "clogging" else GAIN_LOSS_SIGMA_PCT
            sigma = rng.uniform(lo, hi) * rng.uniform(0.9, 1.1, t.size)
            truth = truths[fault](t)
            diagnosed = truth + rng.normal(0.0, sigma * rng.uniform(1.0, 1.3))
            wild = rng.random(t.size) < outlier_rate
            diagnosed[wild] = np.where(rng.random(wild.sum()) < 0.5, rng.uniform(0.0, 25.0, wild.sum()),
                                       truth[wild] + rng.normal(0.0, 30.0 * sigma[wild]))
            faults[fault] = np.column_stack([t, truth, diagnosed, sigma])
        lives = {}
        for fault, start_h, end_h in zip(FAULTS, starts, ends):
            after = faults[fault][faults[fault][:, 0] >= start_h, 0]
            if after.size:                      # the life is seen from its first test on
                lives[fault] = Life(float(after[0]), float(end_h))
        out.append(Trajectory(f"synthetic-{i:03d}", kind, faults, lives))
    return out


# ---- running the methods ------------------------------------------------------------------------

def _as_trajectory(item, index: int) -> Trajectory:
    if isinstance(item, Trajectory):
        return item
    return Trajectory(f"trajectory-{index:03d}", "unknown", {f: np.asarray(v, float) for f, v in item.items()})


def _row(traj, fault, method, t_h, life, true_pct, eol, low, high, **est) -> dict:
    lam = (t_h - life.start_h) / (life.true_eol_h - life.start_h) if life.true_eol_h > life.start_h else math.nan
    eol_f = math.nan if eol is None else eol
    covered = "" if low is None or high is None else int(low <= life.true_eol_h <= high)
    in_cone = int(bool(pm.in_alpha_cone([t_h], [eol_f], life.true_eol_h, 0.2)[0]))
    return dict(trajectory=traj.name, kind=traj.kind, fault=fault, method=method, t_h=t_h, **{"lambda": lam},
                true_pct=true_pct, eol_h=eol_f, eol_low_h=math.nan if low is None else low,
                eol_high_h=math.nan if high is None else high, true_eol_h=life.true_eol_h,
                life_start_h=life.start_h,
                in_cone=in_cone, covered=covered, **est)


def run_prognoser(data: np.ndarray, config: PrognosisConfig, fault: str):
    """Yield (index, FaultPrognosis) after every diagnosis of one fault's sequence."""
    prognoser = FaultPrognoser(fault, config)
    for i, (t, _, y, s) in enumerate(data[:, :4]):
        prognoser.update(t, y, s, DIAGNOSED if math.isfinite(y) else "invalid")
        yield i, prognoser.prognosis()


def run_peer(data: np.ndarray, eol_pct: float, predict_at: set, **peer_options):
    """Yield (index, PeerPrediction) at the indices in predict_at."""
    from ehafdi_tools.prognostics.progpy_peer import ProgpyPeer
    peer = ProgpyPeer(end_of_life_pct=eol_pct, **peer_options)
    for i, (t, _, y, s) in enumerate(data[:, :4]):
        peer.update(t, y, s, DIAGNOSED if math.isfinite(y) else "invalid")
        if i in predict_at:
            yield i, peer.predict()


def evaluate_prognosis(trajectories: Sequence, config: PrognosisConfig | None = None, *, eol_pct: float = 15.0,
                       peer: bool = True, peer_predictions: int = 12, peer_options: Mapping | None = None,
                       progress: bool = False) -> EvaluationResult:
    """Replay every fault of every trajectory through the prognoser (a prediction after each
    diagnosis) and, with peer=True, through the ProgPy peer (about peer_predictions
    predictions per life, at the same diagnoses as the comparison subset of the prognoser)."""
    config = config or PrognosisConfig(end_of_life_pct=eol_pct)
    peer_options = dict(peer_options or {})
    items = [_as_trajectory(t, i) for i, t in enumerate(trajectories)]
    rows, seconds = [], {PROGNOSER: 0.0, PROGPY: 0.0}
    iterator = items
    if progress:
        from tqdm import tqdm
        iterator = tqdm(items, desc="prognosis", unit="trajectory", file=sys.stderr)
    for traj in iterator:
        for fault, data in traj.faults.items():
            data = np.asarray(data, float)
            life = traj.lives.get(fault) or true_life(data[:, 0], data[:, 1], eol_pct)
            if life is None:
                continue
            in_life = np.flatnonzero((data[:, 0] >= life.start_h) & (data[:, 0] < life.true_eol_h))
            stride = max(1, len(in_life) // max(peer_predictions, 1))
            subset = set(int(i) for i in in_life[::stride])
            started = time.perf_counter()
            for i, p in run_prognoser(data, config, fault):
                if i not in in_life:
                    continue
                e = p.end_of_life
                rows.append(_row(traj, fault, PROGNOSER, float(data[i, 0]), life, float(data[i, 1]),
                                 e.time_h, e.low_h, e.high_h, damage_pct=p.damage_pct,
                                 damage_sigma_pct=p.damage_sigma_pct, rate_pct_per_h=p.rate_pct_per_h,
                                 rate_sigma_pct_per_h=p.rate_sigma_pct_per_h, model=p.model,
                                 peer_subset=int(i in subset)))
            seconds[PROGNOSER] += time.perf_counter() - started
            if peer:
                started = time.perf_counter()
                for i, q in run_peer(data, eol_pct, subset, **peer_options):
                    rows.append(_row(traj, fault, PROGPY, float(data[i, 0]), life, float(data[i, 1]),
                                     q.eol_h, q.eol_low_h, q.eol_high_h, damage_pct=q.damage_pct,
                                     damage_sigma_pct=q.damage_sigma_pct, rate_pct_per_h=q.rate_pct_per_h,
                                     rate_sigma_pct_per_h=q.rate_sigma_pct_per_h, model="linear+random walk",
                                     peer_subset=1))
                seconds[PROGPY] += time.perf_counter() - started
    metrics = {PROGNOSER: summarise(rows, PROGNOSER),
               f"{PROGNOSER} (peer subset)": summarise([r for r in rows if r.get("peer_subset")], PROGNOSER)}
    if peer:
        metrics[PROGPY] = summarise(rows, PROGPY)
    return EvaluationResult(metrics=metrics, rows=rows, seconds=seconds)


# ---- the rows of ehafdi-eval --trajectory ----------------------------------------------------

TRAJECTORY_COLUMNS = ("t_h",) + tuple(f"{fault}_{c}" for fault in FAULTS for c in (
    "est_pct", "rate_pct_per_h", "eol_h", "eol_low_h", "eol_high_h"))


def trajectory_rows(t_h: Sequence[float], diagnoses: Sequence[Mapping], config: PrognosisConfig | None = None,
                    eol_pct: float = 15.0) -> list:
    """The prognoser over one trajectory of step tests, in order: one row per test with the
    TRAJECTORY_COLUMNS of the `--trajectory` contract ('' where not predicted). diagnoses[i] is
    {fault: (magnitude_pct, sigma_pct, verdict)} of test i."""
    from ehafdi_monitor.core.prognosis.trend import Prognoser
    prognoser = Prognoser(config or PrognosisConfig(end_of_life_pct=eol_pct))
    rows = []
    for t, diagnosis in zip(t_h, diagnoses):
        prognoser.update(float(t), diagnosis)
        row = {"t_h": float(t)}
        for fault in FAULTS:
            p = prognoser[fault].prognosis(now_h=float(t)) if prognoser[fault].diagnoses_used else None
            e = p.end_of_life if p is not None else None
            row.update({f"{fault}_est_pct": _cell(None if p is None else p.damage_pct),
                        f"{fault}_rate_pct_per_h": _cell(None if p is None else p.rate_pct_per_h),
                        f"{fault}_eol_h": _cell(None if e is None else e.time_h),
                        f"{fault}_eol_low_h": _cell(None if e is None else e.low_h),
                        f"{fault}_eol_high_h": _cell(None if e is None else e.high_h)})
        rows.append(row)
    return rows


def _cell(value):
    return "" if value is None or not math.isfinite(value) else float(value)


# ---- scoring ------------------------------------------------------------------------------------

def _cases(rows, method):
    cases = {}
    for r in rows:
        if r["method"] == method:
            cases.setdefault((r["trajectory"], r["fault"]), []).append(r)
    return cases


def case_metrics(case_rows: Sequence[dict], alpha: float = 0.2, ph_alpha: float = 0.05) -> dict:
    """The Saxena metrics of one fault's life from its prediction rows (ordered by time)."""
    t = np.array([r["t_h"] for r in case_rows], float)
    eol = np.array([r["eol_h"] for r in case_rows], float)
    low = np.array([r["eol_low_h"] for r in case_rows], float)
    high = np.array([r["eol_high_h"] for r in case_rows], float)
    true_eol = case_rows[0]["true_eol_h"]
    start = case_rows[0]["life_start_h"]
    life = true_eol - start
    out = {"kind": case_rows[0]["kind"], "life_h": life,
           "alpha_lambda_from_0.5": pm.alpha_lambda_from(t, eol, true_eol, alpha, first_h=start),
           "ra_0.5": pm.relative_accuracy(t, eol, true_eol, 0.5, first_h=start)}
    for lam in pm.STANDARD_LAMBDAS:
        out[f"alpha_lambda_{lam:g}"] = pm.alpha_lambda(t, eol, true_eol, lam, alpha, first_h=start)
    for sustained in (False, True):
        ph = pm.prognostic_horizon(t, eol, true_eol, ph_alpha, life_start_h=start, sustained=sustained)
        out["ph_sustained_frac" if sustained else "ph_frac"] = 0.0 if ph is None else ph / life
    ok = np.isfinite(low) & np.isfinite(high)
    out["intervals"] = int(ok.sum())
    out["covered"] = int(((low <= true_eol) & (true_eol <= high))[ok].sum())
    late = ok & (t >= pm.lambda_time(start, true_eol, 0.5))
    out["intervals_from_0.5"] = int(late.sum())
    out["covered_from_0.5"] = int(((low <= true_eol) & (true_eol <= high))[late].sum())
    out["predicted_frac"] = float(np.isfinite(eol).mean())
    return out


def summarise(rows: Sequence[dict], method: str, alpha: float = 0.2, ph_alpha: float = 0.05) -> dict:
    """Per kind of trajectory and over all: alpha-lambda from lambda 0.5 on, RA at 0.5, PH, coverage."""
    per_case = [case_metrics(sorted(c, key=lambda r: r["t_h"]), alpha, ph_alpha)
                for c in _cases(rows, method).values()]
    summary = {}
    for kind in sorted({c["kind"] for c in per_case}) + ["all"]:
        cs = [c for c in per_case if kind in ("all", c["kind"])]
        if not cs:
            continue
        intervals = sum(c["intervals"] for c in cs)
        ra = np.array([c["ra_0.5"] for c in cs], float)
        summary[kind] = {
            "cases": len(cs),
            "alpha_lambda_from_0.5": float(np.mean([c["alpha_lambda_from_0.5"] for c in cs])),
            **{f"alpha_lambda_{lam:g}": float(np.mean([c[f"alpha_lambda_{lam:g}"] for c in cs]))
               for lam in pm.STANDARD_LAMBDAS},
            "ra_0.5_median": float(np.nanmedian(ra)) if np.isfinite(ra).any() else math.nan,
            "ra_0.5_predicted": float(np.isfinite(ra).mean()),
            "ph_median_frac_of_life": float(np.median([c["ph_frac"] for c in cs])),
            "ph_sustained_median_frac_of_life": float(np.median([c["ph_sustained_frac"] for c in cs])),
            "coverage_5_95": sum(c["covered"] for c in cs) / intervals if intervals else math.nan,
            "coverage_5_95_from_0.5": _ratio(sum(c["covered_from_0.5"] for c in cs),
                                             sum(c["intervals_from_0.5"] for c in cs)),
            "predictions_with_interval": intervals,
            "predicted_frac": float(np.mean([c["predicted_frac"] for c in cs])),
        }
    return summary


def _ratio(count: int, of: int) -> float:
    return count / of if of else math.nan


# ---- the effect of one outlier ------------------------------------------------------------------

def outlier_effect(trajectories: Sequence, config: PrognosisConfig | None = None, *, eol_pct: float = 15.0,
                   lam: float = 0.5, sizes_sigma=(-100.0, -10.0, -4.0, 4.0, 10.0, 100.0), peer: bool = True,
                   peer_options: Mapping | None = None) -> dict:
    """Replace the last diagnosis before t_lambda with one outlier of each size (in units of the
    diagnosis's sigma) and compare the end of life predicted then with the clean prediction.
    Returns per method the shifts |dEoL| as a fraction of the clean predicted life and of the
    clean predicted RUL (median, p95, max) and the fraction within 5 % of life."""
    config = config or PrognosisConfig(end_of_life_pct=eol_pct)
    peer_options = dict(peer_options or {})
    shifts = {PROGNOSER: [], PROGPY: []}
    for k, item in enumerate(trajectories):
        traj = _as_trajectory(item, k)
        for fault, data in traj.faults.items():
            data = np.asarray(data, float)
            life = traj.lives.get(fault) or true_life(data[:, 0], data[:, 1], eol_pct)
            if life is None:
                continue
            t_lam = pm.lambda_time(life.start_h, life.true_eol_h, lam)
            upto = data[(data[:, 0] <= t_lam) & (data[:, 0] >= life.start_h)]
            if len(upto) < 10:
                continue
            upto = upto.copy()
            upto[-1, 2] = upto[-1, 1]           # the clean reference: the last diagnosis exact
            methods = [PROGNOSER] + ([PROGPY] if peer else [])
            for method in methods:
                clean = _final_eol(method, upto, config, fault, eol_pct, peer_options)
                if clean is None:
                    continue
                for size in sizes_sigma:
                    bad = upto.copy()
                    bad[-1, 2] = bad[-1, 1] + size * bad[-1, 3]
                    moved = _final_eol(method, bad, config, fault, eol_pct, peer_options)
                    shift = math.inf if moved is None else abs(moved - clean)
                    shifts[method].append((size, shift / (clean - life.start_h),
                                           shift / max(clean - upto[-1, 0], 1e-9)))
    out = {}
    for method, values in shifts.items():
        if not values:
            continue
        a = np.array(values, float)
        out[method] = {"cases": len(a)}
        for size in sorted(set(a[:, 0])):
            b = a[a[:, 0] == size]
            out[method][f"{size:+g} sigma"] = {
                "life_median": float(np.median(b[:, 1])),
                "life_p95": float(np.quantile(b[:, 1], 0.95, method="inverted_cdf")),   # inf-safe
                "life_max": float(b[:, 1].max()), "within_5pct_of_life": float(np.mean(b[:, 1] <= 0.05)),
                "rul_median": float(np.median(b[:, 2])), "rul_max": float(b[:, 2].max())}
    return out


def _final_eol(method, data, config, fault, eol_pct, peer_options):
    if method == PROGNOSER:
        prognoser = FaultPrognoser(fault, config)
        prognoser.extend(data[:, 0], data[:, 2], data[:, 3])
        return prognoser.prognosis().end_of_life.time_h
    *_, (_, q) = run_peer(data, eol_pct, {len(data) - 1}, **peer_options)
    return q.eol_h


# ---- command line -------------------------------------------------------------------------------

def write_rows(path, rows) -> None:
    columns = list(ROW_COLUMNS) + ["peer_subset"]
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, columns, extrasaction="ignore")
        writer.writeheader()
        for r in rows:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="prognostic_eval", description=__doc__.split("\n\n")[0])
    parser.add_argument("--trajectories", type=int, default=100, help="synthetic runs to failure")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--outlier-rate", type=float, default=0.02, help="fraction of wild windows")
    parser.add_argument("--no-peer", action="store_true", help="skip the ProgPy peer")
    parser.add_argument("--out", help="CSV of every prediction")
    parser.add_argument("--json", help="write the metrics as JSON here")
    args = parser.parse_args(argv)
    trajectories = synthetic_trajectories(args.trajectories, args.seed, outlier_rate=args.outlier_rate)
    started = time.perf_counter()
    result = evaluate_prognosis(trajectories, peer=not args.no_peer, progress=True)
    linear = [t for t in trajectories if t.kind == LINEAR_KIND]
    effect = outlier_effect(linear, peer=not args.no_peer)
    report = {"metrics": result.metrics, "outlier_effect": effect,
              "seconds": {**result.seconds, "total": time.perf_counter() - started}}
    text = json.dumps(report, indent=1, default=float)
    print(text)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text)
    if args.out:
        write_rows(args.out, result.rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
