"""ehafdi-population: populations of units drawn from the tolerance table, as ehafdi-eval cases,
and the summary of their results (what is diagnosed, RMS, interval coverage, levels).

    ehafdi-population draw --units 300 --seed 7 --out units.csv            # faults uniform 0-25 %
    ehafdi-population draw --units 200 --seed 8 --healthy --out healthy.csv
    ehafdi-population draw --units 100 --seed 9 --set sensor_bandwidth_hz=1000 --out bw.csv
    ehafdi-eval --cases units.csv --commission 20 --out results.csv
    ehafdi-population summary --cases units.csv --results results.csv

Each row is one unit: its factors drawn from the table (scaled by --tolerance-scale) with the
row's seed, the paper's noise, and the faults.
"""

from __future__ import annotations

import csv
import json
import sys

import numpy as np

from ehafdi_common.cli import ArgumentParser, fail, finite_float, non_negative_int, positive_int
from ehafdi_monitor.core.cascade.cascade import level_from_pct
from ehafdi_physics.parameters import PHYSICAL_CHANGES, ParameterError, change_text
from ehafdi_physics.tolerances import ToleranceTable
from ehafdi_tools.evaluation.cases import (
    CASE_COLUMNS,
    NOISE_JACK_UM,
    NOISE_SPOOL_UM,
    OPTIONAL_CASE_COLUMNS,
    read_cases,
    write_results,
)

FAULTS = ("clogging", "gain_loss")


def draw_population(units: int, seed: int, *, faulted: bool = True, top_pct: float = 25.0,
                    tolerances: ToleranceTable | None = None, scale: float = 1.0, extra: dict | None = None) -> dict:
    """ehafdi-eval cases of `units` units, each drawn from the tolerance table with its own seed
    (the row's seed, also its noise seed); faults uniform in [0, top_pct] % or none; extra:
    more case columns, one value for all."""
    table = (tolerances or ToleranceTable.load()).scaled(scale)
    rng = np.random.default_rng(seed)
    cases = {"clogging_pct": rng.uniform(0, top_pct, units) if faulted else np.zeros(units),
             "gain_loss_pct": rng.uniform(0, top_pct, units) if faulted else np.zeros(units),
             "noise_jack_um": np.full(units, NOISE_JACK_UM), "noise_spool_um": np.full(units, NOISE_SPOOL_UM),
             "seed": rng.integers(1, 2 ** 31, units)}
    drawn = [table.draw(int(s)) for s in cases["seed"]]
    for name in table.tolerances:
        cases[name] = np.array([unit[name] for unit in drawn])
    for name, value in (extra or {}).items():
        cases[name] = np.full(units, value)
    return cases


def _column(results, name) -> np.ndarray:
    return np.array([float(r[name]) if str(r.get(name, "")) not in ("",) else np.nan for r in results])


def summarise(cases: dict, results: list) -> dict:
    """The population's figures: shares of each verdict, and over the diagnosed windows each
    fault's RMS error, 95 % interval coverage, levels named right and named wrong (of all)."""
    verdict = np.array([r["verdict"] for r in results])
    diagnosed = verdict == "diagnosed"
    out = {"units": int(verdict.size), "diagnosed_pct": 100.0 * float(np.mean(diagnosed)),
           "unknown_pct": 100.0 * float(np.mean(verdict == "unknown")),
           "invalid_pct": 100.0 * float(np.mean(verdict == "invalid"))}
    wrong = np.zeros(verdict.size, dtype=bool)
    not_ok = ~diagnosed
    for fault in FAULTS:
        truth = np.asarray(cases[f"{fault}_pct"], dtype=float)
        estimate, sigma = _column(results, f"{fault}_est_pct"), _column(results, f"{fault}_sigma_pct")
        low, high = _column(results, f"{fault}_ci95_low_pct"), _column(results, f"{fault}_ci95_high_pct")
        level = np.array([int(r[f"{fault}_level"]) if str(r[f"{fault}_level"]) != "" else -1 for r in results])
        true_level = np.array([level_from_pct(t) for t in truth])
        d = diagnosed
        out[f"{fault}_rms_pp"] = float(np.sqrt(np.mean((estimate - truth)[d] ** 2))) if d.any() else float("nan")
        out[f"{fault}_sigma_median_pp"] = float(np.median(sigma[d])) if d.any() else float("nan")
        out[f"{fault}_coverage_pct"] = (100.0 * float(np.mean(((low <= truth) & (truth <= high))[d]))
                                        if d.any() else float("nan"))
        out[f"{fault}_levels_right_pct"] = 100.0 * float(np.mean((level == true_level)[d])) if d.any() else float("nan")
        out[f"{fault}_levels_unnamed_pct"] = 100.0 * float(np.mean((level < 0)[d])) if d.any() else float("nan")
        wrong |= d & (level >= 0) & (level != true_level)
        not_ok |= d & (level > 0)
    out["wrong_named_pct"] = 100.0 * float(np.mean(wrong))
    out["not_ok_pct"] = 100.0 * float(np.mean(not_ok))    # unknown, invalid, or some level above 0
    out["commissioned_pct"] = 100.0 * float(np.mean([str(r.get("commissioned", "0")) == "1" for r in results]))
    return out


def table_row(label: str, s: dict) -> str:
    """One markdown row of the docs' population tables."""
    return (f"| {label} | {s['units']} | {s['diagnosed_pct']:.1f} % | {s['unknown_pct']:.1f} % | "
            f"{s['clogging_rms_pp']:.3f} / {s['clogging_coverage_pct']:.1f} % | "
            f"{s['gain_loss_rms_pp']:.4f} / {s['gain_loss_coverage_pct']:.1f} % | "
            f"{s['clogging_levels_right_pct']:.1f} / {s['gain_loss_levels_right_pct']:.1f} % | "
            f"{s['wrong_named_pct']:.2f} % | {s['not_ok_pct']:.1f} % |")


TABLE_HEADER = ("| population | units | diagnosed | unknown | clogging RMS / 95 % coverage | "
                "gain loss RMS / 95 % coverage | levels right (clogging / gain loss) | wrong named | "
                "not OK |\n|---|---|---|---|---|---|---|---|---|")


def _setting(text: str) -> tuple[str, float | str]:
    name, sep, value = text.partition("=")
    if not sep or name not in OPTIONAL_CASE_COLUMNS:
        raise ValueError(f"--set wants NAME=VALUE with NAME one of {', '.join(OPTIONAL_CASE_COLUMNS)}, got {text!r}")
    spec = PHYSICAL_CHANGES.get(name)
    if spec is not None and (spec.choices or spec.switch):     # a plant option: by name, or on/off
        try:
            return name, change_text(name, value)
        except ParameterError as error:
            raise ValueError(f"--set {error}") from None
    try:
        return name, float(value)
    except ValueError:
        raise ValueError(f"--set {name}: not a number: {value!r}") from None


def main(argv=None) -> int:
    parser = ArgumentParser(prog="ehafdi-population", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    draw = sub.add_parser("draw", help="write a population of units as ehafdi-eval cases")
    draw.add_argument("--units", type=positive_int, required=True, help="units in the population")
    draw.add_argument("--seed", type=non_negative_int, required=True, help="seed of the population")
    draw.add_argument("--healthy", action="store_true", help="no faults (default: both uniform in 0..--top-pct)")
    draw.add_argument("--top-pct", type=finite_float, default=25.0, help="largest fault drawn [%%]")
    draw.add_argument("--tolerance-file", help="tolerance table (YAML; default: the shipped one)")
    draw.add_argument("--tolerance-scale", type=finite_float, default=1.0,
                      help="spreads times this (0: every unit nominal)")
    draw.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                      help="one more case column for every unit, e.g. sensor_bandwidth_hz=1000")
    draw.add_argument("--out", required=True, help="cases CSV to write")
    summary = sub.add_parser("summary", help="the figures of a population's ehafdi-eval results")
    summary.add_argument("--cases", required=True, help="the population's cases CSV")
    summary.add_argument("--results", required=True, help="ehafdi-eval's results CSV of those cases")
    summary.add_argument("--label", default="population", help="the table row's label")
    summary.add_argument("--json", action="store_true", help="print the figures as JSON instead of a table row")
    for p in (draw, summary):
        p.error = parser.error
    args = parser.parse_args(argv)
    if args.command == "draw":
        if not 0.0 < args.top_pct <= 50.0:
            parser.error(f"--top-pct must lie in (0, 50], got {args.top_pct:g}")
        if args.tolerance_scale < 0.0:
            parser.error(f"--tolerance-scale must be at least 0, got {args.tolerance_scale:g}")
        try:
            extra = dict(_setting(text) for text in args.set)
            table = ToleranceTable.load(args.tolerance_file)
            cases = draw_population(args.units, args.seed, faulted=not args.healthy, top_pct=args.top_pct,
                                    tolerances=table, scale=args.tolerance_scale, extra=extra)
            columns = list(CASE_COLUMNS) + [c for c in cases if c not in CASE_COLUMNS]
            write_results(args.out, [{c: cases[c][i].item() for c in columns} for i in range(args.units)], columns)
        except (ValueError, OSError) as error:
            return fail(parser.prog, str(error))
        print(f"ehafdi-population: wrote {args.units} units to {args.out}", file=sys.stderr)
        return 0
    try:
        cases = read_cases(args.cases)
        with open(args.results, newline="") as f:
            results = list(csv.DictReader(f))
        if len(results) != cases["seed"].size:
            raise ValueError(f"{args.results} has {len(results)} rows, {args.cases} {cases['seed'].size} units")
        figures = summarise(cases, results)
    except (ValueError, OSError, KeyError) as error:
        return fail(parser.prog, f"{type(error).__name__}: {error}" if isinstance(error, KeyError) else str(error))
    print(json.dumps(figures, indent=1) if args.json else f"{TABLE_HEADER}\n{table_row(args.label, figures)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
