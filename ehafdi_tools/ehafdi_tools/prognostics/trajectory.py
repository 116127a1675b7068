"""One run's step tests diagnosed in order, then prognosed (ehafdi-eval --trajectory)."""

from __future__ import annotations

import csv

import numpy as np

from ehafdi_monitor.core.diagnosis.commissioning import COMMISSION_WINDOWS
from ehafdi_monitor.core.diagnosis.diagnoser import Diagnoser
from ehafdi_monitor.core.prognosis.trend import PrognosisConfig
from ehafdi_tools.evaluation.cases import CASE_COLUMNS, commission_units, diagnoses, read_cases
from ehafdi_tools.prognostics.evaluate import trajectory_rows


def read_trajectory(path) -> dict:
    """The step tests of one run: the case columns plus t_h (hours), in the order they ran."""
    cases = read_cases(path)
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if "t_h" not in (reader.fieldnames or []):
            raise ValueError(f"{path}: missing column t_h; expected t_h,{','.join(CASE_COLUMNS)}")
        try:
            t_h = np.array([float(r["t_h"]) for r in reader])
        except ValueError as error:
            raise ValueError(f"{path}: column t_h: {error}") from None
    if not np.all(np.isfinite(t_h)):
        raise ValueError(f"{path}: column t_h holds a value that is not finite")
    cases["t_h"] = t_h
    return cases


def trajectory(cases: dict, diagnoser: Diagnoser, eol_pct: float, progress: bool = False,
               commission: int = COMMISSION_WINDOWS) -> list[dict]:
    """Diagnose each step test of a run, then run the prognoser over them in order: one row per
    test with the TRAJECTORY_COLUMNS ('' where not predicted). commission: the run's unit is first
    commissioned on this many healthy step tests of its own (its first test's acquisition), as the
    monitor does; 0, or a commissioning refused: diagnosed against the tolerance table."""
    units = None
    if commission:
        (unit,) = commission_units({c: np.asarray(v)[:1] for c, v in cases.items()}, diagnoser, commission, progress)
        units = [unit] * cases["t_h"].size
    per_test = [{} for _ in range(cases["t_h"].size)]
    for i, _, d, _ in diagnoses(cases, diagnoser, progress, units=units):
        if not isinstance(d, str):
            verdict = "diagnosed" if d.verdict == "diagnosed" else d.verdict
            per_test[i] = {name: (f.magnitude_pct, f.sigma_pct, verdict) for name, f in d.faults.items()}
    return trajectory_rows(cases["t_h"], per_test, PrognosisConfig(end_of_life_pct=eol_pct), eol_pct=eol_pct)
