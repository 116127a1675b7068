"""Robustness of the diagnosis: false alarms in the model, what it does with the world beyond it.

In-model windows (healthy or faulted within the envelope, the paper's noise, ADC 12 bits or finer)
set the novelty threshold and measure the false-alarm rate. Then one change at a time: physical
changes the model lacks, sensor faults, digitisation and disturbances, each at a few severities,
on a healthy actuator or one with modelled faults up to 15 %. For each: the rate of 'unknown',
the accuracy of the levels it still names, and how often it names a wrong level.
`ehafdi-eval --robustness` and `ehafdi-report` print the tables; `ehafdi-train` calibrates the
threshold with calibrate_threshold.

Every change is measured twice, side by side: on a unit not commissioned (known only within its
tolerance), and on one commissioned before the change (on healthy tests of the unit as built, with
its own loop and converter), which is how a fleet in service meets wear and failing sensors.
"""

from __future__ import annotations

import numpy as np

from ehafdi_monitor.core.cascade.cascade import level_from_pct
from ehafdi_physics.parameters import check_change
from ehafdi_sim.core.acquisition import SensorSettings

PAPER_NOISE_UM = (10.0, 1.0)
IN_MODEL_ADC_BITS = (0, 12, 14, 16)      # 0 = ideal
CONFIDENT_MISS = 0.01                    # a true level given less probability than this was ruled out
THRESHOLD_MARGIN = 1.25                  # the threshold sits this far above the largest in-model statistic

# (label, optional case column, severities): the changes of docs/disturbances.md §1, at more severities
PHYSICAL = (
    ("main-stage flow gain GQ2", "flow_gain_factor", (0.98, 0.95, 0.90)),
    ("feedback-wire stiffness", "feedback_wire_factor", (0.95, 0.90, 0.80)),
    ("internal leakage", "leakage_factor", (10.0, 100.0, 1000.0)),
    ("jack dry friction", "friction_factor", (2.0, 3.0, 5.0)),
    ("opposing load [N]", "load_n", (1000.0, 2000.0, 5000.0)),
    ("servo-amplifier gain", "amplifier_gain_factor", (0.85, 0.70, 1.30)),
    ("supply pressure [MPa]", "supply_pressure_mpa", (19.0, 18.0, 15.0)),
)
# (label, {sensor: SensorSettings changes}, sample-clock error): the sensor faults of docs/disturbances.md §2
SENSOR_FAULTS = (
    ("jack sensor stuck at rest, with its noise", {"jack": {"stuck": True}}, 0.0),
    ("jack sensor frozen, no noise", {"jack": {"frozen": True}}, 0.0),
    ("spool sensor gain x0.95", {"spool": {"gain_error_pct": -5.0}}, 0.0),
    ("spool sensor gain x0.9", {"spool": {"gain_error_pct": -10.0}}, 0.0),
    ("jack sensor gain x1.05", {"jack": {"gain_error_pct": 5.0}}, 0.0),
    ("spool sensor bias 5 um", {"spool": {"bias_m": 5e-6}}, 0.0),
    ("sample clock 2 % off", {}, 0.02),
)
# The plant of higher fidelity than the monitor's model (docs/model.md §11), as case columns, and
# the constant loads it is tested at; its commissioned unit is commissioned on the ground (no load).
HIGH_FIDELITY = {"valve_law": "orifice", "bulk_modulus_mpa": 1200.0, "stribeck": True}
HIGH_FIDELITY_LOADS_N = (-5000.0, -2000.0, 0.0, 2000.0, 5000.0)
DISTURBANCES = (
    ("ADC 16 bits", {"adc_bits": 16}),
    ("ADC 14 bits", {"adc_bits": 14}),
    ("ADC 12 bits", {"adc_bits": 12}),
    ("ADC 10 bits", {"adc_bits": 10}),
    ("lost samples 2 %", {"dropout_pct": 2.0}),
    ("lost samples 5 %", {"dropout_pct": 5.0}),
    ("spikes 20/s of 0.2 mm", {"spike_rate_hz": 20.0, "spike_amplitude_m": 2e-4}),
    ("band-limited noise 5 um at 50 Hz", {"coloured_noise_sigma_m": 5e-6, "coloured_noise_corner_hz": 50.0}),
    ("1/f noise 5 um", {"flicker_noise_sigma_m": 5e-6}),
    ("drift 1 mm/s", {"drift_m_per_s": 1e-3}),
)


def fault_cases(n: int, rng: np.random.Generator, top_pct: float = 25.0) -> dict:
    """n cases of both modelled faults uniform in [0, top_pct] % at the paper's noise."""
    return {"clogging_pct": rng.uniform(0, top_pct, n), "gain_loss_pct": rng.uniform(0, top_pct, n),
            "noise_jack_um": np.full(n, PAPER_NOISE_UM[0]), "noise_spool_um": np.full(n, PAPER_NOISE_UM[1]),
            "seed": rng.integers(0, 2**62, n)}


def in_model_cases(n: int, seed: int) -> dict:
    """The in-model set: faults in the envelope, the paper's noise, ADC ideal or 12-16 bits."""
    rng = np.random.default_rng(seed)
    cases = fault_cases(n, rng)
    cases["adc_bits"] = rng.choice(IN_MODEL_ADC_BITS, n)
    return cases


def calibrate_threshold(statistics) -> dict:
    """The novelty threshold from the statistics of in-model windows: a margin above the largest,
    so that on that many windows not one would have been an alarm."""
    s = np.asarray(statistics, dtype=float)
    s = s[np.isfinite(s)]
    if s.size < 100:
        raise ValueError(f"{s.size} in-model windows: too few to set the novelty threshold")
    return {"threshold": float(THRESHOLD_MARGIN * s.max()), "windows": int(s.size),
            "largest": float(s.max()), "quantile_999": float(np.quantile(s, 0.999)),
            "median": float(np.median(s)), "margin": THRESHOLD_MARGIN}


def _level(text) -> int | None:
    return None if text in ("", None) else int(text)


def outcome_counts(rows: list[dict], truth: dict) -> dict:
    """Verdicts of a set of result rows (ehafdi-eval columns) against the true modelled faults. A
    level withheld (between two, before commissioning) is neither right nor wrong: counted apart."""
    n = len(rows)
    verdicts = [r["verdict"] for r in rows]
    named = [i for i, r in enumerate(rows) if r["verdict"] in ("diagnosed", "outside_envelope")]
    want = level_from_pct(np.column_stack([truth["clogging_pct"], truth["gain_loss_pct"]]))
    levels = {i: (_level(rows[i]["clogging_level"]), _level(rows[i]["gain_loss_level"])) for i in named}
    withheld = [i for i in named if None in levels[i]]
    wrong = [i for i in named if any(got is not None and got != w for got, w in zip(levels[i], want[i]))]
    # Wrong, and the published probabilities gave the true level less than CONFIDENT_MISS: a
    # wrong name the uncertainty did not warn of (a boundary case it did warn of is not).
    confident = [i for i in wrong if any(float(rows[i][f"{fault}_p{level}"]) < CONFIDENT_MISS
                                         for fault, level in zip(("clogging", "gain_loss"), want[i]))]
    return {"windows": n, "unknown": verdicts.count("unknown") / n, "invalid": verdicts.count("invalid") / n,
            "named": len(named) / n, "named_right": (len(named) - len(wrong)) / max(len(named), 1),
            "wrong_named": len(wrong) / n, "confidently_wrong": len(confident) / n,
            "level_withheld": len(withheld) / n}


def sensor_settings(changes: dict) -> dict:
    """SensorSettings per sensor from {sensor: {setting: value}}."""
    return {sensor: SensorSettings(**settings) for sensor, settings in changes.items()}


def _rms(rows: list[dict], truth: dict, fault: str) -> float:
    named = [i for i, r in enumerate(rows) if r["verdict"] == "diagnosed"]
    if not named:
        return float("nan")
    err = [float(rows[i][f"{fault}_est_pct"]) - truth[f"{fault}_pct"][i] for i in named]
    return float(np.sqrt(np.mean(np.square(err))))


def plant_columns(plant: dict, n: int) -> dict:
    """Case columns of a plant's physical changes, as the cases reader holds them (numbers)."""
    return {name: np.full(n, check_change(name, value)) for name, value in plant.items()}


def _baseline(diagnoser, commission: int, rng, progress: bool, acquisition: dict | None = None, adc_bits=None,
              plant: dict | None = None):
    """One nominal unit commissioned on `commission` healthy tests (its loop, its converter, its plant)."""
    from ehafdi_tools.evaluation.cases import commission_units

    cases = fault_cases(1, rng, top_pct=0.0)
    if adc_bits is not None:
        cases["adc_bits"] = np.full(1, adc_bits)
    cases.update(plant_columns(plant or {}, 1))
    unit = commission_units(cases, diagnoser, commission, progress, acquisition)[0]
    if isinstance(unit, str):
        raise RuntimeError(f"the nominal unit could not be commissioned: {unit}")
    return unit


def _both(diagnoser, cases, baseline, progress, **options) -> dict:
    """The outcome on units not commissioned, and on units commissioned before the change."""
    from ehafdi_tools.evaluation.cases import evaluate

    out = {}
    for mode, unit in (("uncommissioned", None), ("commissioned", baseline)):
        if mode == "commissioned" and unit is None:
            continue
        rows = evaluate(cases, diagnoser, progress=progress, units=None if unit is None else [unit] * len(
            cases["seed"]), **options)
        out[mode] = {**outcome_counts(rows, cases), "clogging_rms_pp": _rms(rows, cases, "clogging"),
                     "gain_loss_rms_pp": _rms(rows, cases, "gain_loss")}
    return out


def run(diagnoser, *, in_model_windows: int = 5000, windows: int = 100, seed: int = 0, progress: bool = False,
        commission: int = 20, in_flight_units: int = 0) -> dict:
    """Every table of the robustness report, measured on fresh simulated windows, uncommissioned
    and (commission > 0) commissioned on that many healthy tests before the change; with
    in_flight_units, the in-flight tables of both command presets (evaluation.in_flight) too."""
    from ehafdi_tools.evaluation import in_flight
    from ehafdi_tools.evaluation.cases import evaluate

    rng = np.random.default_rng(seed)
    out = {"in_model": {}, "physical": [], "sensor_faults": [], "disturbances": [], "high_fidelity": [],
           "commission": commission}
    cases = in_model_cases(in_model_windows, int(rng.integers(2**31)))
    rows = evaluate(cases, diagnoser, progress=progress)
    counts = outcome_counts(rows, cases)
    out["in_model"] = {**counts, "false_alarm_rate": counts["unknown"],
                       "clogging_rms_pp": _rms(rows, cases, "clogging"), "gain_loss_rms_pp": _rms(rows, cases, "gain_loss"),
                       "residual_largest": float(np.nanmax([float(r["residual"]) for r in rows if r["residual"] != ""])),
                       "threshold": diagnoser.novelty_threshold}
    nominal = _baseline(diagnoser, commission, rng, progress) if commission else None
    for label, column, severities in PHYSICAL:
        for severity in severities:
            cases = fault_cases(windows, rng, top_pct=15.0)
            cases[column] = np.full(windows, float(severity))
            # the supply pressure with the system's pressure transducer, and without it
            for measured in ((True, False) if column == "supply_pressure_mpa" else (True,)):
                name = label if column != "supply_pressure_mpa" else label + (", measured" if measured else
                                                                              ", not measured")
                out["physical"].append({"change": name, "severity": severity,
                                        **_both(diagnoser, cases, nominal, progress, pressure_measured=measured)})
    for label, settings, clock_error in SENSOR_FAULTS:
        cases = fault_cases(windows, rng, top_pct=15.0)
        acquisition = {**sensor_settings(settings), "sample_clock_error": clock_error}
        out["sensor_faults"].append({"fault": label, **_both(diagnoser, cases, nominal, progress,
                                                             acquisition=acquisition)})
    baseline_rms = out["in_model"]["clogging_rms_pp"]
    for label, settings in DISTURBANCES:
        cases = fault_cases(windows, rng)
        if "adc_bits" in settings:      # the loop's own converter: the unit commissioned with it
            cases["adc_bits"] = np.full(windows, settings["adc_bits"])
            acquisition = None
            unit = _baseline(diagnoser, commission, rng, progress, adc_bits=settings["adc_bits"]) if commission \
                else None
        else:
            acquisition = sensor_settings({sensor: settings for sensor in ("jack", "spool")})
            unit = nominal
        row = {"disturbance": label, **_both(diagnoser, cases, unit, progress, acquisition=acquisition)}
        for mode in ("uncommissioned", "commissioned"):
            if mode in row:
                rms = row[mode]["clogging_rms_pp"]
                row[mode]["clogging_rms_vs_in_model"] = rms / baseline_rms if baseline_rms else float("nan")
        out["disturbances"].append(row)
    plant_unit = _baseline(diagnoser, commission, rng, progress, plant=HIGH_FIDELITY) if commission else None
    for load in HIGH_FIDELITY_LOADS_N:
        cases = {**fault_cases(windows, rng), **plant_columns(HIGH_FIDELITY, windows), "load_n": np.full(windows, load)}
        out["high_fidelity"].append({"load_n": load, **_both(diagnoser, cases, plant_unit, progress)})
    if in_flight_units:
        out["in_flight"] = in_flight.run(diagnoser, units=in_flight_units, seed=int(rng.integers(2**31)),
                                         trend_units=min(4, in_flight_units), commission=commission or 20,
                                         progress=progress)
    return out


def _pct(x: float) -> str:
    return f"{100 * x:5.1f} %"


def tables(results: dict) -> str:
    """The robustness tables as markdown: each change on units not commissioned (u) and on units
    commissioned before it (c)."""
    m = results["in_model"]
    lines = ["### In the model", "",
             f"{m['windows']} windows, faults 0-25 %, the paper's noise, ADC ideal or 12-16 bits, units not "
             f"commissioned: false alarms (unknown) {m['false_alarm_rate'] * m['windows']:.0f} "
             f"({_pct(m['false_alarm_rate'])}), wrong named levels {m['wrong_named'] * m['windows']:.0f}, of which "
             f"the published probabilities ruled the true level out (below {CONFIDENT_MISS:.0%}) "
             f"{m['confidently_wrong'] * m['windows']:.0f}; levels withheld {_pct(m['level_withheld'])}; clogging "
             f"RMS {m['clogging_rms_pp']:.3f} pp, gain loss {m['gain_loss_rms_pp']:.4f} pp; largest residual "
             f"{m['residual_largest']:.3g} (threshold {m['threshold']:.3g}).", ""]
    modes = [mode for mode in ("uncommissioned", "commissioned")
             if any(mode in r for r in results["physical"] + results["sensor_faults"])]
    letters = {"uncommissioned": "u", "commissioned": "c"}
    head = "".join(f"| {what} ({letters[mode]}) " for what in ("unknown", "named right", "wrong named",
                                                                "wrong, ruled out") for mode in modes) + "|"
    rule = "|---" * (4 * len(modes)) + "|"

    def cells(r):
        out = ""
        for what in ("unknown", "named_right", "wrong_named", "confidently_wrong"):
            for mode in modes:
                out += f"| {_pct(r[mode][what])} " if mode in r else "| - "
        return out + "|"

    lines += [f"### Physical changes the model lacks (healthy or modelled faults up to 15 %; "
              f"c: commissioned on {results.get('commission', 0)} healthy tests before the change)", "",
              "| change | severity " + head, "|---|---" + rule]
    lines += [f"| {r['change']} | {r['severity']:g} " + cells(r) for r in results["physical"]]
    lines += ["", "### Sensor faults", "", "| sensor fault " + head, "|---" + rule]
    lines += [f"| {r['fault']} " + cells(r) for r in results["sensor_faults"]]
    lines += ["", "### Digitisation and disturbances (faults 0-25 %)", "",
              "| disturbance " + head + " clogging RMS pp (u / c) |", "|---" + rule + "---|"]
    for r in results["disturbances"]:
        rms = " / ".join(f"{r[mode]['clogging_rms_pp']:.3f}" if mode in r and np.isfinite(r[mode]["clogging_rms_pp"])
                         else "-" for mode in modes)
        lines.append(f"| {r['disturbance']} " + cells(r) + f" {rms} |")
    if results.get("high_fidelity"):
        plant = ", ".join(f"{k} {v}" for k, v in HIGH_FIDELITY.items())
        lines += ["", f"### A plant of higher fidelity than the model ({plant}; faults 0-25 %; c: commissioned "
                  f"on the ground, no load)", "",
                  "| constant load [N] " + head + " clogging RMS pp (u / c) | gain loss RMS pp (u / c) |",
                  "|---" + rule + "---|---|"]
        for r in results["high_fidelity"]:
            rms = ["/".join(f"{r[mode][f'{fault}_rms_pp']:.3f}" if mode in r and np.isfinite(r[mode][f"{fault}_rms_pp"])
                            else "-" for mode in modes) for fault in ("clogging", "gain_loss")]
            lines.append(f"| {r['load_n']:g} " + cells(r) + f" {rms[0]} | {rms[1]} |")
    if results.get("in_flight"):
        from ehafdi_tools.evaluation import in_flight
        lines += ["", in_flight.tables(results["in_flight"])]
    return "\n".join(lines)
