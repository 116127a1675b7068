"""ehafdi-eval: simulate fault cases, extract the features and diagnose them; the paper's tables and
the comparison of the diagnosis with its peers."""

from __future__ import annotations

import csv
import json
import sys
import time

from ehafdi_common.cli import (
    ArgumentParser,
    fail,
    finite_float,
    in_range,
    non_negative_int,
    positive_float,
    positive_int,
)
from ehafdi_monitor.core.diagnosis.commissioning import COMMISSION_WINDOWS
from ehafdi_monitor.core.diagnosis.diagnoser import Diagnoser, ModelFileError
from ehafdi_monitor.core.windows.operational import OPERATIONAL_OVERLAP, OPERATIONAL_WINDOW_S, check_operational
from ehafdi_tools.evaluation.cases import (
    CASE_COLUMNS,
    evaluate,
    random_cases,
    read_cases,
    result_columns,
    write_results,
)
from ehafdi_tools.evaluation.compare import compare, comparison_table
from ehafdi_tools.evaluation.paper_tables import paper_cases, paper_tables
from ehafdi_tools.prognostics.evaluate import TRAJECTORY_COLUMNS
from ehafdi_tools.prognostics.trajectory import read_trajectory, trajectory

DEFAULT_SEED = 20171226   # of the fresh sets: a run measures again what the last one did

# ---- the diagnosis against its peers, on the same windows ---------------------------------------


def main(argv=None) -> int:
    parser = ArgumentParser(prog="ehafdi-eval", description=__doc__)
    parser.add_argument("--cases", help="CSV with columns " + ",".join(CASE_COLUMNS))
    parser.add_argument("--out", help="results CSV (with --cases), or the comparison as JSON (with --compare)")
    parser.add_argument("--model", help="model file (default: the shipped model)")
    parser.add_argument("--paper-tables", action="store_true",
                        help="run the cases of the paper's Tables I-III and print them beside the paper's")
    parser.add_argument("--seeds", type=positive_int, default=20, help="noise seeds per Table III case")
    parser.add_argument("--compare", action="store_true",
                        help="compare the diagnosis with the paper's cascade, levels from NN7 and a scipy "
                             "least-squares fit on the same windows (--cases, or N fresh random cases)")
    parser.add_argument("--n", type=positive_int, default=300, help="random cases for --compare without --cases")
    parser.add_argument("--trajectory", help="CSV of one run's step tests in order, columns t_h," + ",".join(CASE_COLUMNS)
                        + ": diagnose each, run the prognoser, write the predicted end of life per test to --out")
    parser.add_argument("--eol-pct", type=finite_float, default=15.0, help="end-of-life threshold [%%] (--trajectory)")
    parser.add_argument("--robustness", action="store_true",
                        help="false alarms on in-model windows, and what each physical change, sensor fault and "
                             "disturbance does to the verdict (tables; --out writes them as JSON)")
    parser.add_argument("--prognostics", action="store_true",
                        help="N simulated runs to failure, every step test diagnosed, then the prognoser and the "
                             "ProgPy peer scored with the PHM metrics (--out writes them as JSON)")
    parser.add_argument("--runs", type=positive_int, default=100, help="runs to failure of --prognostics")
    parser.add_argument("--no-peer", action="store_true", help="--prognostics without the ProgPy peer (faster)")
    parser.add_argument("--seed", type=non_negative_int, default=DEFAULT_SEED,
                        help="seed of the fresh windows, cases and runs of --robustness, --prognostics and --compare "
                             f"without --cases (default {DEFAULT_SEED}; another seed draws other sets)")
    parser.add_argument("--in-model-windows", type=positive_int, default=5000, help="in-model windows of --robustness")
    parser.add_argument("--windows", type=positive_int, default=100, help="windows per case of --robustness")
    parser.add_argument("--in-flight-units", type=non_negative_int, default=10, metavar="N",
                        help="commissioned units per population of --robustness's in-flight tables (both command "
                             "presets, healthy units and a held position); 0: none (default 10)")
    parser.add_argument("--commission", type=non_negative_int, default=None, metavar="N",
                        help="commission each case's (with --prognostics and --trajectory: each run's) unit on N "
                             "healthy step tests of its own first, as the monitor node does; 0: a unit not "
                             "commissioned (the default with --cases and --compare; --prognostics and --trajectory: "
                             f"{COMMISSION_WINDOWS})"),
    parser.add_argument("--supply-pressure-unmeasured", action="store_true",
                        help="with --cases: the monitor has no supply-pressure transducer (by default it reads "
                             "supply_pressure_mpa, or the nominal, as the node set does)")
    parser.add_argument("--recording", metavar="FILE",
                        help="diagnose every step window of a recording (CSV t_s,command_m,jack_m,spool_m"
                             "[,supply_pressure_pa], or MCAP: a rosbag2 recording or a monitor's evidence file) as "
                             "the feature and monitor nodes would; --out gets one row per window")
    parser.add_argument("--namespace", metavar="NS",
                        help="with --recording of MCAP: the actuator whose <NS>/jack_position ... topics to read "
                             "(default: the only one in the file)")
    parser.add_argument("--commission-from", metavar="HEALTHY_FILE",
                        help="with --recording: commission the unit on the healthy windows of this recording first "
                             "(its first --commission N diagnosable ones, 20 by default), as ~/commission does")
    parser.add_argument("--operational-window-s", type=in_range(0.0, 6.0, unit="s"), default=OPERATIONAL_WINDOW_S,
                        metavar="S",
                        help="with --recording: also cut windows of ordinary operation this long (any command; a "
                             "window holding a step test is left to the step windows), as the feature node's "
                             f"operational_window_s; 0: step windows only (default {OPERATIONAL_WINDOW_S:g})")
    parser.add_argument("--operational-overlap", type=in_range(0.0, 0.9), default=OPERATIONAL_OVERLAP,
                        metavar="F",
                        help="with --recording: the share of an operational window the next one repeats "
                             f"(0-0.9, default {OPERATIONAL_OVERLAP:g})")
    parser.add_argument("--supply-pressure-mpa", type=positive_float, metavar="P",
                        help="with --recording: the supply pressure the monitor reads where the recording holds "
                             "no reading (by default none: the nominal is assumed, not measured)")
    args = parser.parse_args(argv)
    if not (args.cases or args.paper_tables or args.compare or args.trajectory or args.robustness or args.prognostics
            or args.recording):
        parser.error("give --cases CASES.csv, --recording FILE, --trajectory RUN.csv, --paper-tables, --compare, "
                     "--robustness or --prognostics")
    if args.recording and not args.out:
        parser.error("--recording needs --out RESULTS.csv")
    if args.recording and args.operational_window_s > 0:
        problem = check_operational(args.operational_window_s, args.operational_overlap)
        if problem:
            parser.error(f"--operational-window-s/--operational-overlap: {problem}")
    if (args.namespace is not None or args.commission_from or args.supply_pressure_mpa is not None) \
            and not args.recording:
        parser.error("--namespace, --commission-from and --supply-pressure-mpa go with --recording")
    if args.trajectory and not args.out:
        parser.error("--trajectory needs --out PROGNOSIS.csv")
    if not 0.0 < args.eol_pct < 100.0:
        parser.error(f"--eol-pct must lie in (0, 100), got {args.eol_pct:g}")
    if args.cases and not args.out and not args.compare:
        parser.error("--cases needs --out RESULTS.csv")
    if args.recording:
        return diagnose_recording(parser.prog, args)
    try:
        diagnoser = Diagnoser.from_file(args.model)
        cases = read_cases(args.cases) if args.cases else None
        run = read_trajectory(args.trajectory) if args.trajectory else None
        if args.out:
            open(args.out, "a").close()   # refuse an unwritable path before the long work
    except (ModelFileError, ValueError, OSError) as error:
        return fail(parser.prog, str(error))
    if args.prognostics:
        from ehafdi_tools.prognostics.runs import evaluate_runs, metrics_table
        results = evaluate_runs(args.runs, diagnoser, seed=args.seed, eol_pct=args.eol_pct,
                                peer=not args.no_peer, progress=True,
                                commission=COMMISSION_WINDOWS if args.commission is None else args.commission)
        print(metrics_table(results))
        if args.out:
            with open(args.out, "w") as f:
                json.dump({k: v for k, v in results.items() if k != "rows"}, f, indent=1, default=float)
            print(f"ehafdi-eval: wrote the prognostic metrics to {args.out}", file=sys.stderr)
        return 0
    if args.robustness:
        from ehafdi_tools.evaluation import robustness
        results = robustness.run(diagnoser, in_model_windows=args.in_model_windows, windows=args.windows,
                                 seed=args.seed, progress=True, commission=args.commission or 20,
                                 in_flight_units=args.in_flight_units)
        print(robustness.tables(results))
        if args.out:
            with open(args.out, "w") as f:
                json.dump(results, f, indent=1)
            print(f"ehafdi-eval: wrote the robustness tables to {args.out}", file=sys.stderr)
        return 0
    if run is not None:
        rows = trajectory(run, diagnoser, args.eol_pct, progress=True,
                          commission=COMMISSION_WINDOWS if args.commission is None else args.commission)
        write_results(args.out, rows, TRAJECTORY_COLUMNS)
        print(f"ehafdi-eval: wrote the prognosis after each of {len(rows)} step tests to {args.out}", file=sys.stderr)
        return 0
    if args.compare:
        summary = compare(cases if cases is not None else random_cases(args.n, seed=args.seed), diagnoser,
                          progress=True, commission=args.commission or 0)
        print(comparison_table(summary))
        if args.out:
            with open(args.out, "w") as f:
                json.dump(summary, f, indent=1)
            print(f"ehafdi-eval: wrote the comparison of {summary['windows']} windows to {args.out}", file=sys.stderr)
        return 0
    if cases is not None:
        results = evaluate(cases, diagnoser, progress=True, pressure_measured=not args.supply_pressure_unmeasured,
                           commission=args.commission or 0)
        write_results(args.out, results, result_columns(cases))
        print(f"ehafdi-eval: wrote {len(results)} rows to {args.out}", file=sys.stderr)
    if args.paper_tables:
        print(paper_tables(evaluate(paper_cases(args.seeds), diagnoser, progress=True), args.seeds))
    return 0


def diagnose_recording(prog: str, args) -> int:
    """--recording: every window of the recording, one row each, streamed to --out."""
    from ehafdi_tools.evaluation.recording import RECORDING_COLUMNS, recording_monitor
    from ehafdi_tools.recordings import RecordingError, open_recording

    started = time.perf_counter()
    try:
        recording = open_recording(args.recording, args.namespace)
        healthy = open_recording(args.commission_from, args.namespace) if args.commission_from else None
        diagnoser = Diagnoser.from_file(args.model)
        out = open(args.out, "w", newline="")
    except (RecordingError, ModelFileError) as error:
        return fail(prog, str(error))
    except OSError as error:
        return fail(prog, f"--out {args.out}: cannot write: {error.strerror or error}")
    rows = diagnosed = operational = 0
    try:
        with out:
            monitor, unit = recording_monitor(recording, diagnoser, commission_from=healthy,
                                              commission_windows=args.commission or COMMISSION_WINDOWS,
                                              pressure_pa=None if args.supply_pressure_mpa is None
                                              else args.supply_pressure_mpa * 1e6, progress=True,
                                              operational_window_s=args.operational_window_s,
                                              operational_overlap=args.operational_overlap)
            writer = csv.DictWriter(out, RECORDING_COLUMNS)
            writer.writeheader()
            for row in monitor.rows(recording, progress=True):
                writer.writerow({k: (f"{v:.6f}" if k == "t_s" else f"{v:.6g}" if isinstance(v, float) else v)
                                 for k, v in row.items()})
                rows += 1
                diagnosed += row["verdict"] == "diagnosed"
                operational += row["window_kind"] == "operational"
    except RecordingError as error:
        return fail(prog, str(error))
    except OSError as error:
        return fail(prog, f"--out {args.out}: cannot write: {error.strerror or error}")
    print(f"{prog}: wrote {rows} windows of {recording.path} ({operational} operational, {diagnosed} diagnosed; "
          f"{unit}) to {args.out} in "
          f"{time.perf_counter() - started:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
