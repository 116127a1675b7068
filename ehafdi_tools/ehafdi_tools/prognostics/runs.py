"""Runs to failure simulated and diagnosed end to end: the prognostics evaluation (docs/prognostics.md).

The simulator draws random runs to failure (ehafdi_sim core.degradation: random rates, some
accelerating, some with a maintenance reset, some growing at random as gamma processes of shape
0.5, 2 and 8 per hour, irregular test times, the paper's noise); every
step test is simulated and diagnosed through the same pipeline as `ehafdi-eval --cases`; the
diagnoses, with their uncertainties and verdicts, go through the prognoser (and the ProgPy peer)
as tools.prognostic_eval scores them with the PHM metrics of Saxena et al.
"""

from __future__ import annotations

import math

import numpy as np

from ehafdi_monitor.core.diagnosis.commissioning import COMMISSION_WINDOWS
from ehafdi_monitor.core.diagnosis.diagnoser import Diagnoser
from ehafdi_sim.core.degradation import FAULTS, STOCHASTIC_PROFILES, random_trajectories
from ehafdi_tools.evaluation.cases import commission_units, diagnoses
from ehafdi_tools.prognostics.evaluate import (
    ACCELERATING_KIND,
    LINEAR_KIND,
    MAINTENANCE_KIND,
    Life,
    Trajectory,
    evaluate_prognosis,
    outlier_effect,
)


def _kind(run) -> str:
    if run.profile in STOCHASTIC_PROFILES:
        return f"{run.profile} {run.shape_per_h:g}/h"
    if run.maintenance:
        return MAINTENANCE_KIND
    return ACCELERATING_KIND if run.profile == "exponential" else LINEAR_KIND


def _life(run, fault: str) -> Life | None:
    """The fault's last life segment, if the run reaches its end of life (a slower fault may not:
    the run ends when the leading one fails, and nothing can be scored past its last test)."""
    eol = run.eol_h(fault)
    if not (math.isfinite(eol) and eol <= run.t_h[-1]):
        return None
    resets = [m.t_h for m in run.maintenance if m.fault == fault and m.t_h < eol]
    return Life(max(resets, default=float(run.t_h[0])), eol)


def diagnosed_runs(n: int, diagnoser: Diagnoser, seed: int = 0, eol_pct: float = 15.0,
                   progress: bool = False, commission: int = COMMISSION_WINDOWS, **options) -> list[Trajectory]:
    """n simulated runs to failure with every step test diagnosed; NaN where not diagnosed.
    commission: each run's unit is first commissioned on this many healthy step tests of its own,
    as the monitor node does, and its tests are diagnosed against that baseline (0: against the
    tolerance table, a unit never commissioned).
    options: of ehafdi_sim.core.degradation.random_trajectories (the mix of growth profiles)."""
    runs = random_trajectories(n, seed, eol_pct=eol_pct, **options)
    columns = ("t_h", "clogging_pct", "gain_loss_pct", "noise_jack_um", "noise_spool_um", "seed")
    cases = {c: np.concatenate([getattr(r, c) for r in runs]) for c in columns}
    cases["seed"] = cases["seed"].astype(np.int64)
    units = None
    if commission:
        first = np.cumsum([0] + [len(r) for r in runs[:-1]])         # each run's first test stands for its unit
        per_run = commission_units({c: v[first] for c, v in cases.items()}, diagnoser, commission, progress)
        units = list(np.repeat(np.array(per_run, dtype=object), [len(r) for r in runs]))
    diagnosed = np.full((cases["t_h"].size, 2), np.nan)
    sigma = np.full_like(diagnosed, np.nan)
    for i, _, d, _ in diagnoses(cases, diagnoser, progress=progress, units=units):
        if not isinstance(d, str) and d.verdict == "diagnosed":
            diagnosed[i] = [d.clogging.magnitude_pct, d.gain_loss.magnitude_pct]
            sigma[i] = [d.clogging.sigma_pct, d.gain_loss.sigma_pct]
    out, start = [], 0
    for k, run in enumerate(runs):
        rows = slice(start, start + len(run))
        start += len(run)
        faults, lives = {}, {}
        for j, fault in enumerate(FAULTS):
            faults[fault] = np.column_stack([run.t_h, run.damage(fault), diagnosed[rows, j], sigma[rows, j]])
            life = _life(run, fault)
            if life is not None:
                lives[fault] = life
        out.append(Trajectory(f"run {k}", _kind(run), faults, lives))
    return out


STOCHASTIC_FRACTION = 0.3     # of the runs of evaluate_runs, grown as gamma processes


def evaluate_runs(n: int, diagnoser: Diagnoser, seed: int = 0, eol_pct: float = 15.0, peer: bool = True,
                  progress: bool = False, stochastic_fraction: float = STOCHASTIC_FRACTION,
                  commission: int = COMMISSION_WINDOWS) -> dict:
    """The PHM metrics of the prognoser (and ProgPy) on n diagnosed runs, and the outlier effect."""
    runs = diagnosed_runs(n, diagnoser, seed, eol_pct, progress, commission, stochastic_fraction=stochastic_fraction)
    result = evaluate_prognosis(runs, eol_pct=eol_pct, peer=peer, progress=progress)
    linear = [r for r in runs if r.kind == LINEAR_KIND]
    return {"runs": n, "commission": commission, "tests": int(sum(len(r.faults["clogging"]) for r in runs)),
            "undiagnosed_tests": int(sum(np.isnan(r.faults["clogging"][:, 2]).sum() for r in runs)),
            "metrics": result.metrics, "outlier_effect": outlier_effect(linear, eol_pct=eol_pct, peer=peer),
            "seconds": result.seconds, "rows": result.rows}


METRICS_SHOWN = (("alpha_lambda_0.5", "alpha-lambda met at lambda 0.5 (alpha 0.2)"),
                 ("alpha_lambda_from_0.5", "alpha-lambda met at every lambda 0.5, 0.6, ..., 0.9"),
                 ("ra_0.5_median", "relative accuracy at lambda 0.5, median"),
                 ("ph_median_frac_of_life", "prognostic horizon, median, fraction of life"),
                 ("coverage_5_95", "5-95 % end-of-life intervals holding the truth"),
                 ("coverage_5_95_from_0.5", "the same, from lambda 0.5 on"),
                 ("predicted_frac", "predictions made (the rest: not predicted, said so)"))


def metrics_table(results: dict) -> str:
    """The PHM metrics per method and kind of life, as markdown."""
    commission = results.get("commission", 0)
    units = (f"each unit commissioned on {commission} healthy step tests first" if commission else
             "units not commissioned (diagnosed against the tolerance table)")
    lines = [f"{results['runs']} runs to failure, {results['tests']} step tests diagnosed "
             f"({results['undiagnosed_tests']} not diagnosed); {units}", ""]
    for method, kinds in results["metrics"].items():
        if "subset" in method:
            continue
        names = [k for k in kinds if k != "all"] + ["all"]
        lines += [f"**{method}**", "", "| metric | " + " | ".join(f"{k} ({kinds[k]['cases']})" for k in names) + " |",
                  "|---|" + "---|" * len(names)]
        for key, label in METRICS_SHOWN:
            lines.append(f"| {label} | " + " | ".join(f"{kinds[k].get(key, float('nan')):.3f}" for k in names) + " |")
        lines.append("")
    effect = results["outlier_effect"]
    for method, sizes in effect.items():
        within = [f"{size}: {v['within_5pct_of_life'] * 100:.0f} %" for size, v in sizes.items() if isinstance(v, dict)]
        lines.append(f"One outlier window, {method}: end of life within 5 % of life in " + ", ".join(within))
    return "\n".join(lines)
