"""Cases in, one result row per case out: simulated, cut, diagnosed (ehafdi-eval --cases).

Each case is one unit. Its window is simulated by the plant integrated four times finer than the
monitor's model (PLANT_TIME_STEP_S: within 0.005 um of the continuous solution), so that the
monitor never diagnoses its own discretisation. With commission=N the monitor first commissions
the unit on N healthy step tests of its own (the case's physical and acquisition columns, no
fault, seeds derived from the case's seed and none equal to it), as the monitor node would;
without, the unit is diagnosed uncommissioned, against the tolerance table.
"""

from __future__ import annotations

import csv
import sys
import time

import numpy as np
from tqdm import tqdm

from ehafdi_monitor.core.cascade.cascade import FAULTS
from ehafdi_monitor.core.diagnosis.commissioning import CommissioningError, WindowEstimate, commission, commissionable
from ehafdi_monitor.core.diagnosis.diagnoser import Diagnoser, WindowTraces
from ehafdi_monitor.core.windows.features import InvalidWindowError
from ehafdi_monitor.core.windows.windowing import features_of_window
from ehafdi_physics.parameters import PHYSICAL_CHANGES, EhaParameters, ParameterError, change_text, check_change
from ehafdi_physics.step_test import PLANT_TIME_STEP_S, with_time_step
from ehafdi_sim.core.acquisition import SENSOR_SETTINGS
from ehafdi_tools.offline import simulated_windows

NOISE_JACK_UM, NOISE_SPOOL_UM = 10.0, 1.0   # docs/model.md §2.7, the noise of the Table III test


CASE_COLUMNS = ("clogging_pct", "gain_loss_pct", "noise_jack_um", "noise_spool_um", "seed")


# Optional: the world beyond the two faults (nominal when absent), repeated in the results when given:
# the physical changes, both sensors' bandwidth at once, both sensors' converter and dropout, and
# a monitor jack channel apart from the loop's (0/1).
OPTIONAL_CASE_COLUMNS = tuple(PHYSICAL_CHANGES) + ("sensor_bandwidth_hz", "adc_bits", "dropout_pct",
                                                   "separate_jack_channel")


FEATURE_COLUMNS = ("t_delay_ms", "t_rise_ms", "t_settle_ms", "overshoot_pct", "t_peak_ms", "spool_sat_mm",
                   "spool_speed_max_m_s")


FEATURE_SCALE = np.array([1e3, 1e3, 1e3, 1e2, 1e3, 1e3, 1.0])   # SI -> the columns' units


UNCERTAINTY_COLUMNS = tuple(f"{fault}_{what}" for fault in FAULTS for what in (
    "sigma_pct", "ci95_low_pct", "ci95_high_pct", "p0", "p1", "p2", "p3", "paper_level"))


THIRD_FAULT_COLUMNS = ("flow_gain_loss_level", "flow_gain_loss_est_pct", "flow_gain_loss_sigma_pct")


RESULT_COLUMNS = CASE_COLUMNS + FEATURE_COLUMNS + (
    "topology", "clogging_level", "gain_loss_level", "clogging_est_pct", "gain_loss_est_pct", "consistent",
    "diagnose_ms") + UNCERTAINTY_COLUMNS + ("verdict", "residual", "invalid_reason") + THIRD_FAULT_COLUMNS + (
    "commissioned",)


def read_cases(path) -> dict:
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = [c for c in CASE_COLUMNS if c not in (reader.fieldnames or [])]
        if missing:
            raise ValueError(f"{path}: missing columns {missing}; expected {','.join(CASE_COLUMNS)}")
        rows = list(reader)
    if not rows:
        raise ValueError(f"{path}: no cases")
    cases = {}
    for column in CASE_COLUMNS:
        try:
            values = np.array([float(r[column]) for r in rows])
        except ValueError as error:
            raise ValueError(f"{path}: column {column}: {error}") from None
        if not np.all(np.isfinite(values)):
            raise ValueError(f"{path}: column {column} holds a value that is not finite")
        cases[column] = values
    for column in ("clogging_pct", "gain_loss_pct"):
        bad = (cases[column] < 0) | (cases[column] >= 100)
        if bad.any():
            raise ValueError(f"{path}: {column} must be a damage in [0, 100) %, row {int(np.argmax(bad)) + 1} "
                             f"has {cases[column][bad][0]:g}")
    for column in ("noise_jack_um", "noise_spool_um"):
        if np.any(cases[column] < 0):
            raise ValueError(f"{path}: {column} must be >= 0")
    seeds = cases["seed"]
    if np.any(seeds != np.round(seeds)) or np.any(seeds < 0) or np.any(seeds >= 2**63):
        raise ValueError(f"{path}: seed must be a whole number >= 0")
    cases["seed"] = seeds.astype(np.int64)
    for column in OPTIONAL_CASE_COLUMNS:
        if column in (reader.fieldnames or []):
            cases[column] = np.array([_optional(path, column, r[column], k + 1) for k, r in enumerate(rows)])
    if "adc_bits" in cases:
        cases["adc_bits"] = cases["adc_bits"].astype(np.int64)
    return cases


def _optional(path, column: str, text: str, row: int) -> float:
    """One value of an optional column, checked against the simulator's range for it."""
    try:
        if column in PHYSICAL_CHANGES:
            return check_change(column, text)
        if column == "sensor_bandwidth_hz":
            return check_change("jack_sensor_bandwidth_hz", text)
        value = float(text)
        if column == "separate_jack_channel":
            if value not in (0.0, 1.0):
                raise ParameterError(f"separate_jack_channel must be 0 or 1, got {text!r}")
            return value
        spec = SENSOR_SETTINGS[column]
        if not (np.isfinite(value) and spec.low <= value <= spec.high) or (column == "adc_bits" and value != int(value)):
            raise ParameterError(f"{column} must be in [{spec.low:g}, {spec.high:g}], got {text!r}")
        return value
    except (ValueError, ParameterError) as error:
        raise ValueError(f"{path}: row {row}: {error}") from None


def _changes(cases: dict) -> dict | None:
    """The physical changes of the cases; sensor_bandwidth_hz sets both sensors' bandwidth."""
    changes = {c: cases[c] for c in PHYSICAL_CHANGES if c in cases}
    if "sensor_bandwidth_hz" in cases:
        for sensor in ("jack", "spool"):
            changes.setdefault(f"{sensor}_sensor_bandwidth_hz", cases["sensor_bandwidth_hz"])
    return changes or None


def case_windows(cases: dict, progress: bool, acquisition: dict | None = None, desc: str = "diagnosing"):
    n = cases["clogging_pct"].size
    windows = simulated_windows(cases["clogging_pct"] / 100, cases["gain_loss_pct"] / 100,
                                noise_jack_m=cases["noise_jack_um"] * 1e-6,
                                noise_spool_m=cases["noise_spool_um"] * 1e-6, seed=cases["seed"],
                                params=with_time_step(EhaParameters(), PLANT_TIME_STEP_S),
                                changes=_changes(cases), adc_bits=cases.get("adc_bits"),
                                dropout_pct=cases.get("dropout_pct"), acquisition=acquisition,
                                separate_jack_channel=cases.get("separate_jack_channel"))
    return tqdm(windows, total=n, desc=desc, unit="window", disable=not progress, file=sys.stderr)


def commissioning_seeds(seed: int, n: int) -> np.ndarray:
    """The seeds of a case's n commissioning tests: derived from its own, none equal to it."""
    seeds = np.random.SeedSequence([int(seed), 0x636F6D6D]).generate_state(n, dtype=np.uint64) >> np.uint64(1)
    return np.where(seeds == int(seed), seeds + np.uint64(1), seeds).astype(np.int64)


def commissioning_cases(cases: dict, n: int) -> dict:
    """n healthy step tests per case, of the same unit and acquisition, case after case."""
    count = cases["clogging_pct"].size
    out = {c: np.repeat(np.asarray(v), n) for c, v in cases.items() if np.ndim(v) == 1 and len(v) == count}
    out["clogging_pct"] = np.zeros(count * n)
    out["gain_loss_pct"] = np.zeros(count * n)
    out["seed"] = np.concatenate([commissioning_seeds(seed, n) for seed in cases["seed"]])
    return out


def commission_units(cases: dict, diagnoser: Diagnoser, n: int, progress: bool = False,
                     acquisition: dict | None = None, pressure_measured: bool = True) -> list:
    """Each case's unit commissioned on n healthy tests of its own, as the monitor node does: a
    core.diagnosis.unit.UnitModel per case, or the reason it could not be commissioned."""
    tests = commissioning_cases(cases, n)
    estimates = [[] for _ in range(cases["clogging_pct"].size)]
    for i, _, d, _ in diagnoses(tests, diagnoser, progress, acquisition, pressure_measured, desc="commissioning"):
        if not isinstance(d, str) and commissionable(d):
            estimates[i // n].append(WindowEstimate.of_diagnosis(d))
    units = []
    for k, windows in enumerate(estimates):
        try:
            units.append(commission(windows, diagnoser.tolerance_prior, f"case-{k}", model_id=diagnoser.model_id))
        except CommissioningError as error:
            units.append(str(error))
    return units


def _invalid(row: dict, reason: str) -> None:
    row.update(dict.fromkeys(RESULT_COLUMNS[len(CASE_COLUMNS):], ""), topology=f"invalid: {reason}",
               verdict="invalid", invalid_reason=reason, commissioned=0)


def _diagnosis_columns(d) -> dict:
    named = d.named
    out = {"topology": d.topology, "consistent": int(d.consistent), "verdict": d.verdict,
           "residual": d.residual, "invalid_reason": "" if d.verdict in ("diagnosed", "unknown") else d.reason,
           "commissioned": int(d.commissioned)}
    for name, fault in d.faults.items():
        if fault is None:          # an operational window withheld it: no level, no magnitude
            out.update({f"{name}_{c}": "" for c in ("level", "est_pct", "sigma_pct", "ci95_low_pct", "ci95_high_pct",
                                                       "paper_level", "p0", "p1", "p2", "p3")})
            continue
        out[f"{name}_level"] = fault.level if named and fault.named else ""   # '' where no level is named
        out[f"{name}_est_pct"] = fault.magnitude_pct
        out.update({f"{name}_sigma_pct": fault.sigma_pct, f"{name}_ci95_low_pct": fault.ci95_low_pct,
                    f"{name}_ci95_high_pct": fault.ci95_high_pct, f"{name}_paper_level": fault.paper_level})
        out.update({f"{name}_p{k}": p for k, p in enumerate(fault.level_probabilities)})
    flow = d.flow_gain_loss     # estimated only where the two-fault model does not fit
    out.update({"flow_gain_loss_level": flow.level if flow is not None and named and flow.named else "",
                "flow_gain_loss_est_pct": flow.magnitude_pct if flow is not None else "",
                "flow_gain_loss_sigma_pct": flow.sigma_pct if flow is not None else ""})
    return out


def result_columns(cases: dict) -> tuple:
    """RESULT_COLUMNS, with the optional case columns the cases have after the required ones."""
    given = tuple(c for c in OPTIONAL_CASE_COLUMNS if c in cases)
    return CASE_COLUMNS + given + RESULT_COLUMNS[len(CASE_COLUMNS):]


def diagnoses(cases: dict, diagnoser: Diagnoser, progress: bool = False, acquisition: dict | None = None,
              pressure_measured: bool = True, units: list | None = None, desc: str = "diagnosing"):
    """Yield (case index, raw features or None, Diagnosis or the invalid reason, ms) per case: the
    work of the feature and monitor nodes for the window (features, cascade, refinement, novelty).
    acquisition: sensor settings common to all cases (offline.simulated_windows).
    pressure_measured: the monitor reads the supply pressure (the case's supply_pressure_mpa,
    else the nominal) from its transducer, as simulator_node publishes it on supply_pressure;
    without, the diagnosis assumes the nominal and cannot tell a pressure drop from clogging.
    units: each case's commissioned unit (commission_units; a reason string where it could not
    be, and the case is diagnosed as the monitor does then, against the tolerance table); None:
    every case a unit not commissioned."""
    pressure = None
    if pressure_measured:
        nominal_mpa = diagnoser.params.supply_pressure_pa / 1e6
        pressure = np.asarray(cases.get("supply_pressure_mpa", np.full(cases["clogging_pct"].size, nominal_mpa)))
    for i, window in case_windows(cases, progress, acquisition, desc):
        unit = None if units is None or isinstance(units[i], str) else units[i]   # not commissioned: the prior
        started = time.perf_counter()
        try:
            raw = features_of_window(window)
        except InvalidWindowError as error:
            yield i, None, str(error), 0.0
            continue
        d = diagnoser.diagnose(raw, WindowTraces.of_window(window),
                               None if pressure is None else float(pressure[i]) * 1e6, unit=unit)
        elapsed_ms = (time.perf_counter() - started) * 1e3
        yield i, raw, (d.reason if d.verdict == "invalid" or d.clogging is None else d), elapsed_ms


def evaluate(cases: dict, diagnoser: Diagnoser, progress: bool = False, acquisition: dict | None = None,
             pressure_measured: bool = True, commission: int = 0, units: list | None = None) -> list[dict]:
    """One result row per case, in the order of result_columns(cases); diagnose_ms is the work of
    the feature and monitor nodes for that window (features, cascade, refinement, novelty test).
    commission: commission each case's unit on that many healthy tests of its own first; or
    units: each case's unit as commissioned already (commission_units)."""
    n = cases["clogging_pct"].size
    inputs = [c for c in result_columns(cases) if c in cases]
    named = {c for c in inputs if c in PHYSICAL_CHANGES and (PHYSICAL_CHANGES[c].choices or PHYSICAL_CHANGES[c].switch)}
    results = [{c: change_text(c, cases[c][i]) if c in named else cases[c][i] for c in inputs} for i in range(n)]
    if commission:
        units = commission_units(cases, diagnoser, commission, progress, acquisition, pressure_measured)
    for i, raw, d, elapsed_ms in diagnoses(cases, diagnoser, progress, acquisition, pressure_measured, units):
        row = results[i]
        if isinstance(d, str):
            _invalid(row, d)
            continue
        row.update(zip(FEATURE_COLUMNS, raw * FEATURE_SCALE))
        row.update(_diagnosis_columns(d), diagnose_ms=elapsed_ms)
    return results


def write_results(path, results, columns=RESULT_COLUMNS) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, columns)
        writer.writeheader()
        for row in results:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})


def random_cases(n: int, seed: int, noise_jack_um: float = NOISE_JACK_UM, noise_spool_um: float = NOISE_SPOOL_UM,
                 top_pct: float = 25.0) -> dict:
    """n cases with both faults uniform in [0, top_pct] %, at the given noise; fresh seeds."""
    rng = np.random.default_rng(seed)
    return {"clogging_pct": rng.uniform(0, top_pct, n), "gain_loss_pct": rng.uniform(0, top_pct, n),
            "noise_jack_um": np.full(n, noise_jack_um), "noise_spool_um": np.full(n, noise_spool_um),
            "seed": rng.integers(0, 2**62, n)}
