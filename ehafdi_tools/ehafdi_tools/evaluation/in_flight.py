"""The in-flight diagnosis on unit populations: units within the tolerance table, commissioned on
step tests, their baseline refined by a first healthy flight, then flying each command preset with
faults 0-25 %, healthy, and holding their position. Per preset: how often each fault is told, its
accuracy against the truth and against the window's own bound, levels, coverage, false alarms,
and how long a flight takes for the trend to know clogging to 0.5 pp.

The flights are the simulator's (ehafdi_sim.core.simulator.ActuatorStream, the node's own stream),
the windows the feature node's (core.windows.operational), the diagnoses the monitor's
(core.health.monitoring.ActuatorMonitor), so the figures are those of the node set.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
from tqdm import tqdm

from ehafdi_monitor.core.cascade.cascade import level_from_pct
from ehafdi_monitor.core.diagnosis.commissioning import COMMISSION_WINDOWS
from ehafdi_monitor.core.diagnosis.information import GATE_SIGMA_PCT
from ehafdi_monitor.core.health.monitoring import ActuatorMonitor, WindowInput
from ehafdi_monitor.core.health.units import UnitState
from ehafdi_monitor.core.prognosis.tracker import HealthTracker
from ehafdi_monitor.core.prognosis.trend import Prognoser
from ehafdi_monitor.core.windows.operational import node_operational_windower
from ehafdi_sim.core.command_profiles import COMMAND_PRESETS
from ehafdi_sim.core.simulator import ActuatorStream, SimulatorConfig
from ehafdi_tools.evaluation.cases import commission_units
from ehafdi_tools.evaluation.population import draw_population

FAULTS = ("clogging", "gain_loss")
PAPER_NOISE = {"noise_jack_sigma_m": 10e-6, "noise_spool_sigma_m": 1e-6}
BASELINE_FLIGHT_S = 30.0        # the first flight after commissioning, gentle: its first 20 told windows refine the baseline
Z95 = 1.959963984540054
TREND_TARGET_PCT = 0.5          # the clogging sigma the trend is to reach


def fly(unit_changes: dict, preset: str | None, seconds: float, seed: int, clogging_pct: float = 0.0,
        gain_loss_pct: float = 0.0) -> list:
    """The operational windows of a unit flying a preset (None: holding its position), as the
    feature node cuts them; the first, which starts from rest, is left out."""
    values = {"clogging_pct": clogging_pct, "gain_loss_pct": gain_loss_pct, "seed": int(seed),
              "step_test_period_s": 0.0, **PAPER_NOISE, **unit_changes}
    if preset is not None:
        band, rms_mm = COMMAND_PRESETS[preset]
        values.update(command_profile="random", command_band_hz=list(band), command_rms_mm=rms_mm)
    config = SimulatorConfig.from_values(values)
    rate = float(config["sensor_rate_hz"])
    block = ActuatorStream(config).next_block(int(round(seconds * rate)) + 1)
    windower = node_operational_windower(sample_period_s=1.0 / rate)
    return windower.push(0.0, block.command_m, block.jack_m, block.spool_m)[1:]


def _monitor(diagnoser, unit) -> ActuatorMonitor:
    monitor = ActuatorMonitor(diagnoser, HealthTracker(), stale_timeout_s=math.inf, auto_commission=False)
    monitor.unit = UnitState.of("unit", diagnoser.tolerance_prior, unit)
    return monitor


def diagnosed(monitor: ActuatorMonitor, windows) -> list:
    """(Diagnosis or None when withheld, window, ms) per window, in order."""
    out = []
    for window in windows:
        started = time.perf_counter()
        assessment = monitor.receive(WindowInput.of_operational(window, window.start_time_s, window.end_time_s),
                                     window.end_time_s, window.end_time_s, track=False)
        ms = (time.perf_counter() - started) * 1e3
        out.append((None if assessment is None else assessment.diagnosis, window, ms, dict(monitor.last_bounds)))
    return out


def run(diagnoser, *, units: int = 20, seconds: float = 10.0, seed: int = 0, trend_units: int = 4,
        trend_s: float = 240.0, commission: int = COMMISSION_WINDOWS, progress: bool = False) -> dict:
    """Rows per (preset, population) and the trend's clogging sigma over long gentle flights."""
    faulted = draw_population(units, seed)
    healthy = draw_population(units, seed + 1, faulted=False)
    tolerance_columns = [c for c in faulted if c.endswith("_factor")]
    out = {"rows": [], "trend": [], "units": units, "seconds": seconds, "gate_pct": GATE_SIGMA_PCT}
    for population, cases in (("faulted", faulted), ("healthy", healthy)):
        baselines = commission_units(cases, diagnoser, commission, progress)
        for i in tqdm(range(units), desc=f"flying {population} units", disable=not progress, file=sys.stderr):
            if isinstance(baselines[i], str):
                continue
            changes = {c: float(cases[c][i]) for c in tolerance_columns}
            truth = (float(cases["clogging_pct"][i]), float(cases["gain_loss_pct"][i]))
            unit_seed = int(cases["seed"][i])
            monitor = _monitor(diagnoser, baselines[i])
            diagnosed(monitor, fly(changes, "gentle", BASELINE_FLIGHT_S, unit_seed + 1))   # refines the baseline
            monitor.learn_from_operation = False
            flights = [(p, p) for p in COMMAND_PRESETS] + ([("held", None)] if population == "healthy" else [])
            for k, (label, preset) in enumerate(flights):
                for d, window, ms, bounds in diagnosed(monitor, fly(changes, preset, seconds, unit_seed + 2 + k, *truth)):
                    out["rows"].append(_row(population, label, i, truth, d, window, ms, bounds))
    for i in range(min(trend_units, units)):
        out["trend"].append(_trend(diagnoser, faulted, i, tolerance_columns, trend_s, commission, seed))
    return out


def _row(population, preset, unit, truth, d, window, ms, bounds) -> dict:
    row = {"population": population, "preset": preset, "unit": unit, "t_s": window.start_time_s,
           "verdict": "withheld" if d is None else d.verdict, "diagnose_ms": ms}
    for k, fault in enumerate(FAULTS):
        f = None if d is None else d.faults[fault]
        row[f"{fault}_true_pct"] = truth[k]
        row[f"{fault}_bound_sigma_pct"] = bounds.get(fault, math.nan)
        row[f"{fault}_told"] = f is not None
        row[f"{fault}_est_pct"] = f.magnitude_pct if f is not None else math.nan
        row[f"{fault}_sigma_pct"] = f.sigma_pct if f is not None else math.nan
        row[f"{fault}_level"] = f.level if f is not None and d.named and f.named else -1
    return row


def _trend(diagnoser, cases, i, columns, seconds, commission, seed) -> dict:
    """A long gentle flight of one faulted unit: the trend's clogging sigma, minute by minute,
    from every window's clogging (told or withheld, each by its own sigma)."""
    one = {c: np.asarray(v)[i:i + 1] for c, v in cases.items()}
    (baseline,) = commission_units(one, diagnoser, commission)
    if isinstance(baseline, str):
        return {"unit": i, "reached_s": math.nan, "sigma_by_minute": []}
    changes = {c: float(cases[c][i]) for c in columns}
    truth = (float(cases["clogging_pct"][i]), float(cases["gain_loss_pct"][i]))
    monitor = _monitor(diagnoser, baseline)
    diagnosed(monitor, fly(changes, "gentle", BASELINE_FLIGHT_S, int(cases["seed"][i]) + 1))
    monitor.learn_from_operation = False
    prognoser = Prognoser()
    reached, by_minute = math.nan, []
    for d, window, _, _ in diagnosed(monitor, fly(changes, "gentle", seconds, int(cases["seed"][i]) + 7, *truth)):
        if d is None:
            continue
        told = {f: (x.magnitude_pct, x.sigma_pct) for f, x in d.faults.items() if x is not None}
        told.update(d.details.get("withheld_estimates", {}))
        if "clogging" in told:
            prognoser.update(window.end_time_s / 3600.0, {"clogging": told["clogging"]})
        sigma = prognoser.prognosis(window.end_time_s / 3600.0).faults["clogging"].damage_sigma_pct
        if math.isnan(reached) and sigma <= TREND_TARGET_PCT:
            reached = window.end_time_s
        if window.end_time_s % 60.0 < 1.0 - 1e-9:
            by_minute.append(sigma)
    estimate = prognoser.prognosis().faults["clogging"].damage_pct
    return {"unit": i, "reached_s": reached, "sigma_by_minute": by_minute, "clogging_true_pct": truth[0],
            "clogging_trend_pct": estimate}


def summary(results: dict) -> dict:
    """Per (population, preset) the figures of the targets."""
    out = {}
    rows = results["rows"]
    for key in sorted({(r["population"], r["preset"]) for r in rows}):
        mine = [r for r in rows if (r["population"], r["preset"]) == key]
        s = {"windows": len(mine), "withheld_both": np.mean([r["verdict"] == "withheld" for r in mine]),
             "diagnose_ms_median": float(np.median([r["diagnose_ms"] for r in mine]))}
        s["not_ok"] = float(np.mean([r["verdict"] not in ("diagnosed", "withheld") or any(
            r[f"{f}_told"] and r[f"{f}_level"] != 0 for f in FAULTS) for r in mine]))
        for f in FAULTS:
            told = [r for r in mine if r[f"{f}_told"] and r["verdict"] == "diagnosed"]
            s[f"{f}_told"] = len(told) / len(mine) if mine else math.nan
            s[f"{f}_longest_gap_s"] = _longest_gap(mine, f)
            if not told:
                continue
            e = np.array([r[f"{f}_est_pct"] - r[f"{f}_true_pct"] for r in told])
            sig = np.array([r[f"{f}_sigma_pct"] for r in told])
            bound = np.array([r[f"{f}_bound_sigma_pct"] for r in told])
            named = [r for r in told if r[f"{f}_level"] >= 0]
            s.update({f"{f}_rms_pp": float(np.sqrt(np.mean(e ** 2))), f"{f}_sigma_median_pp": float(np.median(sig)),
                      f"{f}_bound_median_pp": float(np.median(bound)),
                      f"{f}_within_2_bounds": float(np.mean(np.abs(e) <= 2 * bound)),
                      f"{f}_within_2_sigmas": float(np.mean(np.abs(e) <= 2 * sig)),
                      f"{f}_coverage": float(np.mean(np.abs(e) <= Z95 * sig)),
                      f"{f}_levels_right": float(np.mean([r[f"{f}_level"] == level_from_pct(r[f"{f}_true_pct"])
                                                           for r in named])) if named else math.nan,
                      f"{f}_wrong_named": int(sum(r[f"{f}_level"] != level_from_pct(r[f"{f}_true_pct"])
                                                  for r in named))})
        out[key] = s
    return out


def _longest_gap(rows, fault) -> float:
    """The longest stretch of a unit's flight between windows telling the fault [s] (inf: never)."""
    worst = 0.0
    for unit in {r["unit"] for r in rows}:
        times = sorted(r["t_s"] for r in rows if r["unit"] == unit)
        told = [r["t_s"] for r in rows if r["unit"] == unit and r[f"{fault}_told"] and r["verdict"] == "diagnosed"]
        if not told:
            return math.inf
        edges = [times[0] - 1.0] + sorted(told) + [times[-1]]
        worst = max(worst, max(b - a for a, b in zip(edges, edges[1:])))
    return worst


def tables(results: dict) -> str:
    """The in-flight tables as markdown."""
    s = summary(results)
    lines = [f"### In flight ({results['units']} commissioned units per population, {results['seconds']:g} s of "
             f"each preset after a {BASELINE_FLIGHT_S:g} s healthy gentle flight; 1 s windows; gate "
             f"{results['gate_pct']:g} pp)", "",
             "| preset | fault | told | longest gap s | RMS pp | sigma pp (median) | bound pp (median) | "
             "within 2 bounds | 95 % coverage | levels right | wrong named |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for (population, preset), x in s.items():
        if population != "faulted":
            continue
        for f in FAULTS:
            if f"{f}_rms_pp" not in x:
                lines.append(f"| {preset} | {f.replace('_', ' ')} | {x[f'{f}_told']:.0%} | - | - | - | - | - | - | - | - |")
                continue
            lines.append(f"| {preset} | {f.replace('_', ' ')} | {x[f'{f}_told']:.0%} | {x[f'{f}_longest_gap_s']:.0f} | "
                         f"{x[f'{f}_rms_pp']:.3f} | {x[f'{f}_sigma_median_pp']:.3f} | {x[f'{f}_bound_median_pp']:.3f} | "
                         f"{x[f'{f}_within_2_bounds']:.0%} | {x[f'{f}_coverage']:.0%} | {x[f'{f}_levels_right']:.1%} | "
                         f"{x[f'{f}_wrong_named']} |")
    lines += ["", "| healthy units | windows | withheld (both faults) | anything but OK (of the others) | "
              "diagnosis ms (median) |", "|---|---|---|---|---|"]
    for (population, preset), x in s.items():
        if population == "healthy":
            lines.append(f"| {preset} | {x['windows']} | {x['withheld_both']:.0%} | {x['not_ok']:.1%} | "
                         f"{x['diagnose_ms_median']:.0f} |")
    trend = [t for t in results["trend"] if t["sigma_by_minute"]]
    if trend:
        reached = [t["reached_s"] for t in trend]
        lines += ["", f"Gentle flights of {len(trend)} faulted units: the trend's clogging sigma reaches "
                      f"{TREND_TARGET_PCT:g} pp after " + ", ".join("never" if math.isnan(r) else f"{r / 60:.1f} min"
                                                                  for r in reached) +
                  "; its estimate against the truth: " + ", ".join(
                      f"{t['clogging_trend_pct']:.2f} / {t['clogging_true_pct']:.2f} %" for t in trend) + "."]
    return "\n".join(lines)
