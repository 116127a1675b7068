"""One window in, one diagnosis out: the paper's cascade, the unit's model fitted, uncertainty.

Used by the monitor node and by the offline tools alike, so both give the same answer:
1. the NN1-NN7 cascade of the paper on the seven normalised features (its verdict is kept as
   the 'paper' fields);
2. the window's own sensor noise (noise);
3. the first-stage fit (fit) of the unit's model (unit: its tolerance prior, or its commissioned
   baseline), seeded by NN7: both damages since commissioning with their covariance;
4. the novelty test (novelty) on what the fitted model leaves, after the late fit of the loop's
   and the main stage's unknowns; where it fails, a main-stage flow-gain loss (flow_gain);
5. each fault's level (levels): the most probable one given the magnitude and its uncertainty,
   with the probability of every level and a 95 % interval.

A window of ordinary operation (any command) takes another path: what the window can tell of each
fault (information), and where it can, the operational fit of the same unit model (operational)
and its novelty test; a fault the window cannot tell is withheld, never guessed.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ehafdi_monitor.core.cascade.cascade import FAULTS, TOPOLOGIES, Cascade, CascadeVerdict
from ehafdi_monitor.core.cascade.model_file import ModelFileError, load_model
from ehafdi_monitor.core.cascade.pipeline import pipeline_fingerprint
from ehafdi_monitor.core.diagnosis.fit import RefinementConfig, RefinementError, refine
from ehafdi_monitor.core.diagnosis.flow_gain import fit_flow_gain
from ehafdi_monitor.core.diagnosis.information import gate, window_information
from ehafdi_monitor.core.diagnosis.levels import FLOW_GAIN_SIGMAS, FaultEstimate, supply_pressure_ambiguity
from ehafdi_monitor.core.diagnosis.noise import jack_noise, sigma_of_moving
from ehafdi_monitor.core.diagnosis.novelty import DEFAULT_THRESHOLD, novelty_test
from ehafdi_monitor.core.diagnosis.operational_fit import fit_operational
from ehafdi_monitor.core.diagnosis.replay import rest_response
from ehafdi_monitor.core.diagnosis.unit import UnitModel, prior_unit
from ehafdi_monitor.core.windows.features import FEATURE_NAMES, normalise
from ehafdi_monitor.core.windows.windowing import MAX_MESSAGE_SAMPLES
from ehafdi_physics.parameters import EhaParameters, changed_parameters
from ehafdi_physics.tolerances import ToleranceTable

MODEL_NAME = "ehafdi_model.pt"
STEP_TOLERANCE = 0.01   # the nets know a 0.01 m step only: accept +-1 % of it
PHYSICS_ENVELOPE_PCT = (0.0, 50.0)   # the damage range the simulator, and so the fit, covers
VERDICTS = ("diagnosed", "unknown", "outside_envelope", "invalid", "withheld")
WINDOW_KINDS = ("step", "operational")
SUPPLY_PRESSURE_ENVELOPE = (0.6, 1.2)   # of the nominal supply pressure: the fit's seed stays near
MAX_TRACE_SAMPLES = MAX_MESSAGE_SAMPLES   # a window of 0.2 s and its rest at 10 kHz hold 2,201
JACK_STROKE_M = EhaParameters().jack_max_m   # no command past the end of travel is a step test


def default_model_path() -> Path:
    """The shipped model: the installed share folder, else the source tree."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            return Path(get_package_share_directory("ehafdi_monitor")) / "models" / MODEL_NAME
        except (PackageNotFoundError, OSError):   # not installed, or no ament prefix set
            pass
    except ImportError:
        pass
    return Path(__file__).resolve().parents[3] / "models" / MODEL_NAME   # ehafdi_monitor/models in the source


def resolve_model_path(value: str | os.PathLike | None) -> str:
    """A model_file parameter or option: empty means the shipped model."""
    return str(value) if value else str(default_model_path())


class WindowTraces(NamedTuple):
    """The measured samples of one step window, the rest before the step first."""

    jack_m: np.ndarray
    spool_m: np.ndarray
    pre_step_samples: int
    sample_period_s: float
    step_from_m: float
    step_m: float
    # Samples the feature node's repair filled in (lost or spikes), as indices into jack_m and
    # spool_m: the replayed loop needs a value there, but the data hold none, so no fit compares them.
    jack_repaired: np.ndarray = np.zeros(0, dtype=np.int64)
    spool_repaired: np.ndarray = np.zeros(0, dtype=np.int64)

    @classmethod
    def of_window(cls, window) -> "WindowTraces":
        """The traces of a windowing.Window: its pre-step rest, then its samples."""
        return cls(np.concatenate([window.pre_step_jack_m, window.jack_m]),
                   np.concatenate([window.pre_step_spool_m, window.spool_m]), window.pre_step_samples,
                   window.sample_period_s, window.step_from_m, window.step_m,
                   np.asarray(window.repair.jack_indices, dtype=np.int64),
                   np.asarray(window.repair.spool_indices, dtype=np.int64))

    def observed(self) -> tuple[np.ndarray, np.ndarray]:
        """(jack, spool) as measured: NaN where the repair filled a sample in."""
        jack, spool = np.array(self.jack_m, dtype=float), np.array(self.spool_m, dtype=float)
        jack[np.asarray(self.jack_repaired, dtype=np.int64)] = np.nan
        spool[np.asarray(self.spool_repaired, dtype=np.int64)] = np.nan
        return jack, spool


class OperationalTraces(NamedTuple):
    """The measured samples of one window of ordinary operation, and the command the loop followed."""

    command_m: np.ndarray
    jack_m: np.ndarray
    spool_m: np.ndarray
    sample_period_s: float

    @classmethod
    def of_window(cls, window) -> "OperationalTraces":
        """The traces of a core.windows.operational.OperationalWindow."""
        return cls(window.command_m, window.jack_m, window.spool_m, window.sample_period_s)


def operational_trace_problem(traces: OperationalTraces) -> str:
    """Why the samples of an operational window cannot be what they claim to be; '' when they can."""
    n = len(traces.command_m)
    if not len(traces.jack_m) == len(traces.spool_m) == n:
        return f"command, jack and spool samples differ in number ({n}, {len(traces.jack_m)}, {len(traces.spool_m)})"
    if not 100 <= n <= MAX_TRACE_SAMPLES:
        return f"{n} samples in one window: outside 100-{MAX_TRACE_SAMPLES}"
    for name, x in (("command", traces.command_m), ("jack", traces.jack_m), ("spool", traces.spool_m)):
        if not np.all(np.isfinite(x)):
            return f"a {name} sample is not finite: the replayed loop needs every one"
    if np.max(np.abs(traces.command_m)) > JACK_STROKE_M:
        return f"a command past the jack's {JACK_STROKE_M} m stroke"
    period = traces.sample_period_s
    if not (np.isfinite(period) and 1e-6 <= period <= 1e-2):
        return f"sample period {period!r} s outside 1 us - 10 ms"
    return ""


def trace_problem(traces: WindowTraces) -> str:
    """Why the samples of a window cannot be what they claim to be; '' when they can."""
    n = len(traces.jack_m)
    if len(traces.spool_m) != n:
        return f"jack and spool samples differ in number ({n}, {len(traces.spool_m)})"
    if n > MAX_TRACE_SAMPLES:
        return f"{n} samples in one window: more than {MAX_TRACE_SAMPLES}"
    if not 0 <= traces.pre_step_samples <= n:
        return f"{traces.pre_step_samples} rest samples of {n}"
    for name, indices in (("jack", traces.jack_repaired), ("spool", traces.spool_repaired)):
        indices = np.asarray(indices)
        if indices.size and (indices.ndim != 1 or indices.min() < 0 or indices.max() >= n):
            return f"repaired {name} sample indices outside the {n} samples"
    if not (np.isfinite(traces.step_from_m) and np.isfinite(traces.step_m)):
        return f"step from {traces.step_from_m!r} m by {traces.step_m!r} m: not finite"
    if max(abs(traces.step_from_m), abs(traces.step_from_m + traces.step_m)) > JACK_STROKE_M:
        return (f"step from {traces.step_from_m!r} m by {traces.step_m!r} m: past the jack's"
                f" {JACK_STROKE_M} m stroke")
    period = traces.sample_period_s
    if not (np.isfinite(period) and 1e-6 <= period <= 1e-2):
        return f"sample period {period!r} s outside 1 us - 10 ms"
    return ""


@dataclass(frozen=True)
class Diagnosis:
    """The health of the actuator after one window."""

    verdict: str                      # one of VERDICTS
    reason: str = ""                  # why it is not 'diagnosed'
    clogging: FaultEstimate | None = None
    gain_loss: FaultEstimate | None = None
    topology: str = ""                # NN1's verdict: none, single or combined
    consistent: bool = False          # the paper's levels equal the published ones
    jack_noise_m: float = float("nan")   # the window's own sensor noise
    spool_noise_m: float = float("nan")
    correlation: float = 0.0          # of the two magnitude estimates
    residual: float = float("nan")    # novelty statistic: observed vs the fault model's prediction
    residual_threshold: float = float("nan")
    flow_gain_loss: FaultEstimate | None = None   # main-stage flow-gain loss, estimated (and named)
    supply_pressure_pa: float = float("nan")      # as measured and used; NaN: nominal assumed
                                                  # only where the two-fault model does not fit
    iterations: int = 0               # of the refinement
    unit_serial: str = ""             # the unit diagnosed
    commissioned: bool = False        # against its commissioned baseline (else its tolerance prior)
    window_kind: str = "step"         # one of WINDOW_KINDS
    bound_sigma_pct: dict = field(default_factory=dict)   # operational: each fault's bound from the window's information
    withheld: dict = field(default_factory=dict)          # operational: fault -> why the window withholds it
    details: dict = field(default_factory=dict, compare=False)

    @property
    def faults(self) -> dict:
        return {"clogging": self.clogging, "gain_loss": self.gain_loss}

    @property
    def named(self) -> bool:
        """Levels may be published as named fault levels."""
        return self.verdict in ("diagnosed", "outside_envelope") and (
            self.clogging is not None or self.gain_loss is not None)


class Diagnoser:
    """The trained cascade, its normalisation and envelope, and the physics the fit uses."""

    def __init__(self, cascade: Cascade, metadata: dict, params: EhaParameters | None = None,
                 refinement: RefinementConfig = RefinementConfig(), tolerances: ToleranceTable | None = None):
        self.cascade = cascade
        self.metadata = metadata
        self.model_id: str = metadata["model_id"]
        self.nominal = np.asarray(metadata["nominal_features"], dtype=float)
        self.step_m = abs(float(metadata["training_envelope"]["step_m"]))
        self.step_tolerance = STEP_TOLERANCE
        self.params = params or EhaParameters()
        self.refinement = refinement
        self.novelty_threshold = float(metadata.get("novelty", {}).get("threshold", DEFAULT_THRESHOLD))
        self._physics: dict[float, EhaParameters] = {}     # by measured supply pressure
        self.use_tolerances(tolerances or ToleranceTable.load())

    def use_tolerances(self, tolerances: ToleranceTable) -> None:
        """The manufacturing tolerances of the units diagnosed: the prior of an uncommissioned one."""
        self.tolerances = tolerances
        self.tolerance_prior = prior_unit(tolerances)  # what it knows of a unit not commissioned
        self.default_unit = self.tolerance_prior       # the unit of a window diagnosed without one

    @classmethod
    def from_file(cls, path: str | os.PathLike | None = None, *, expected_fingerprint: str | None = None) -> "Diagnoser":
        """Load a model file; refuse one trained for another simulator or feature pipeline."""
        path = Path(path) if path else default_model_path()
        cascade, metadata = load_model(path, expected_fingerprint=expected_fingerprint or pipeline_fingerprint(),
                                       expected_feature_names=list(FEATURE_NAMES))
        diagnoser = cls(cascade, metadata)
        diagnoser.warm_up()
        return diagnoser

    def warm_up(self) -> None:
        """Run one refinement on the healthy actuator's response, and one operational diagnosis of
        it, so that the compiled kernels are loaded before the first real window (loading them
        takes a second or so)."""
        from ehafdi_physics.step_test import simulate_step_tests
        rest_s = self.refinement.pre_step_s
        r = simulate_step_tests(0.0, 0.0, params=self.params, step_m=self.step_m, rest_s=rest_s)
        n_pre = int(np.sum(r.t_s < 0))
        refine(r.jack_m[0], r.spool_m[0], n_pre, step_from_m=0.0, step_m=self.step_m,
               sample_period_s=float(r.t_s[1] - r.t_s[0]), seed=(0.0, 0.0), params=self.params,
               unit=self.tolerance_prior, config=self.refinement)
        # and the operational path (the closed-loop kernel of the information, the FFTs), whose
        # first window would otherwise wait for them
        command = np.where(r.t_s < 0, 0.0, self.step_m)
        self.diagnose_operational(OperationalTraces(command, r.jack_m[0], r.spool_m[0], float(r.t_s[1] - r.t_s[0])))

    def envelope_problem(self, step_m: float) -> str:
        """Why a window lies outside what the model knows; empty when it does not."""
        if not abs(abs(step_m) - self.step_m) <= self.step_tolerance * self.step_m:
            return f"step of {step_m:.4g} m; the model knows {self.step_m:g} m steps only"
        return ""

    def normalised(self, raw_features) -> np.ndarray:
        return normalise(raw_features, self.nominal)

    def paper_verdict(self, raw_features) -> CascadeVerdict:
        """The paper's NN1-NN7 cascade alone."""
        return self.cascade.diagnose(self.normalised(raw_features))

    def physics_at(self, supply_pressure_pa: float | None) -> tuple[EhaParameters | None, str]:
        """The actuator's parameters at a measured supply pressure (None: not measured, the
        nominal one), or None and why the pressure is outside what the fit covers."""
        if supply_pressure_pa is None or supply_pressure_pa == self.params.supply_pressure_pa:
            return self.params, ""
        low, high = (f * self.params.supply_pressure_pa for f in SUPPLY_PRESSURE_ENVELOPE)
        if not low <= supply_pressure_pa <= high:
            return None, (f"supply pressure {supply_pressure_pa / 1e6:.3g} MPa outside the "
                          f"{low / 1e6:.3g}-{high / 1e6:.3g} MPa the diagnosis covers")
        key = round(float(supply_pressure_pa), -3)         # 1 kPa: far below a transducer's accuracy
        if key not in self._physics:
            if len(self._physics) >= 64:
                self._physics.clear()
            self._physics[key] = changed_parameters(self.params, supply_pressure_mpa=key / 1e6)
        return self._physics[key], ""

    def diagnose(self, raw_features, traces: WindowTraces, supply_pressure_pa: float | None = None,
                 unit: UnitModel | None = None) -> Diagnosis:
        """The diagnosis of one valid window: its seven raw features and its samples.

        supply_pressure_pa: the hydraulic system's pressure measured during the window, if a
        transducer gives it. A supply-pressure drop reads, to the servovalve, exactly as clogging
        plus flow-gain loss; with the reading, the fit uses the actuator at that pressure.
        unit: what the monitor knows of the unit (its commissioned baseline); None: a unit not
        commissioned, known only within the tolerance table.
        """
        unit = unit or self.default_unit
        problem = self.envelope_problem(traces.step_m)
        if problem:
            return Diagnosis("outside_envelope", problem, unit_serial=unit.serial, commissioned=unit.commissioned)
        params, problem = self.physics_at(supply_pressure_pa)
        if problem:
            return Diagnosis("outside_envelope", problem, unit_serial=unit.serial, commissioned=unit.commissioned)
        raw = np.asarray(raw_features, dtype=float)
        if raw.shape != self.nominal.shape or not np.all(np.isfinite(raw)):
            return Diagnosis("invalid", "features missing or not finite")
        problem = trace_problem(traces)
        if problem:
            return Diagnosis("invalid", problem)
        paper = self.paper_verdict(raw)
        n_pre = int(traces.pre_step_samples)
        jack_seen, spool_seen = traces.observed()
        jack_sigma = jack_noise(jack_seen, n_pre, traces.sample_period_s)
        refit = functools.partial(refine, traces.jack_m, spool_seen, n_pre, jack_observed_m=jack_seen,
                                  jack_sigma_m=jack_sigma, step_from_m=traces.step_from_m, step_m=traces.step_m,
                                  sample_period_s=traces.sample_period_s,
                                  seed=(paper.clogging_pct / 100.0, paper.gain_loss_pct / 100.0), params=params,
                                  config=self.refinement)
        try:
            fit = refit(unit=unit)
        except RefinementError as error:
            return Diagnosis("invalid", f"refinement: {error}", topology=paper.topology,
                             jack_noise_m=jack_sigma)
        novelty = novelty_test(fit, jack_sigma, self.novelty_threshold, unit)
        # the two-fault model fits, and only the unit's parameters lie outside what is known of it
        fits_outside_prior = bool(novelty.outside) and novelty.statistic <= novelty.threshold and fit.settled
        flow = None
        if novelty.novel:
            three = fit_flow_gain(fit, jack_sigma, self.novelty_threshold, unit)
            if three is not None:
                flow = FaultEstimate.from_estimate(three.loss * 100.0, three.sigma * 100.0, -1, float("nan"),
                                                   unit.commissioned)
                novelty = three.test
        estimate = np.array([fit.clogging, fit.gain_loss]) * 100.0
        sigma = fit.sigma * 100.0
        faults = {name: FaultEstimate.from_estimate(estimate[k], sigma[k], level, pct, unit.commissioned)
                  for k, (name, level, pct) in enumerate(zip(
                      FAULTS, (paper.clogging_level, paper.gain_loss_level),
                      (paper.clogging_pct, paper.gain_loss_pct)))}
        low, high = PHYSICS_ENVELOPE_PCT
        outside = [f"{name} {e:.1f} %" for name, e in zip(FAULTS, estimate) if e > high]
        if flow is not None and flow.magnitude_pct > high:
            outside.append(f"flow_gain_loss {flow.magnitude_pct:.1f} %")
        ambiguity = "" if supply_pressure_pa is not None else supply_pressure_ambiguity(estimate[0], flow, params)
        if novelty.novel:
            verdict, reason = "unknown", novelty.reason()
        elif not fit.settled:
            verdict, reason = "unknown", ("the fit did not settle: the jack record is not the reading the loop closed "
                                          f"on (it differs by {fit.reading_error_m * 1e6:.1f} um), and the step's "
                                          "answer to that difference cannot be told from the faults")
        elif ambiguity:
            verdict, reason = "unknown", ambiguity
        elif outside:
            verdict, reason = "outside_envelope", f"estimate beyond the modelled {low:g}-{high:g} %: " + ", ".join(outside)
        else:
            verdict, reason = "diagnosed", ""
        consistent = all(f.paper_level == f.level for f in faults.values())
        correlation = float(fit.covariance[0, 1] / np.sqrt(fit.covariance[0, 0] * fit.covariance[1, 1]))
        late = novelty.late.estimates if novelty.late is not None else {}
        return Diagnosis(verdict, reason, faults["clogging"], faults["gain_loss"], paper.topology, consistent,
                         jack_noise_m=jack_sigma, spool_noise_m=fit.plateau_sigma_m, correlation=correlation,
                         residual=novelty.statistic, residual_threshold=novelty.threshold,
                         iterations=fit.iterations, flow_gain_loss=flow,
                         supply_pressure_pa=float("nan") if supply_pressure_pa is None else float(supply_pressure_pa),
                         unit_serial=unit.serial, commissioned=unit.commissioned,
                         details={"estimate_pct": estimate, "residual_sigma_m": fit.residual_sigma_m,
                                  "residual_ratios": novelty.ratios, "outside": novelty.outside,
                                  "unit_estimates": {**fit.nuisance, **late},
                                  "total_damage": fit.total_damage, "reading_error_m": fit.reading_error_m,
                                  "fit": fit, "late": novelty.late, "refit": refit,
                                  "fits_outside_prior": fits_outside_prior and verdict == "unknown"})

    def diagnose_operational(self, traces: OperationalTraces, supply_pressure_pa: float | None = None,
                             unit: UnitModel | None = None, damage_since=(0.0, 0.0)) -> Diagnosis:
        """The diagnosis of one window of ordinary operation. damage_since: the damages (fractions,
        since commissioning) the monitor last knew the unit at: where the window's information
        is judged and the fit starts. A fault the window tells too little of is withheld; with
        both withheld the verdict is 'withheld' and nothing is estimated."""
        unit = (unit or self.default_unit).operational_view()
        kind = {"window_kind": "operational", "unit_serial": unit.serial, "commissioned": unit.commissioned}
        problem = operational_trace_problem(traces)
        if problem:
            return Diagnosis("invalid", problem, **kind)
        params, problem = self.physics_at(supply_pressure_pa)
        if problem:
            return Diagnosis("outside_envelope", problem, **kind)
        jack_sigma, _ = sigma_of_moving(traces.jack_m)
        spool_sigma, _ = sigma_of_moving(traces.spool_m)
        rate_hz = 1.0 / float(traces.sample_period_s)
        total = unit.total_damage(*(min(max(float(v), 0.0), 0.9) for v in damage_since))
        law = self.refinement.clogging_law
        information = window_information(unit.physics(params), traces.command_m, rate_hz, *total, jack_sigma,
                                         spool_sigma, law)
        bounds = information.bound_sigma_pct
        withheld = {fault: why for fault, why in gate(information).items() if why}
        noise = {"jack_noise_m": jack_sigma, "spool_noise_m": spool_sigma, "bound_sigma_pct": bounds,
                 "withheld": withheld, **kind}
        if len(withheld) == len(FAULTS):
            return Diagnosis("withheld", "; ".join(withheld.values()), **noise)
        try:
            fit = fit_operational(traces.command_m, traces.jack_m, traces.spool_m, traces.sample_period_s,
                                  params=params, unit=unit, seed_total=total, spool_sigma_m=spool_sigma,
                                  jack_sigma_m=jack_sigma, law=law, jack_threshold=self.novelty_threshold)
        except RefinementError as error:
            return Diagnosis("invalid", f"operational fit: {error}", **noise)
        # what the model leaves, over what the sensors' noise (and a jack record that is not the
        # loop's own reading, as commissioning measured it) would leave
        answer = unit.reading_error_m ** 2 * float(np.sum(rest_response(unit.physics(params), rate_hz) ** 2))
        def judged(spool_residual, jack_residual) -> dict:
            return {"spool_fit": float(np.mean(spool_residual ** 2)) / (spool_sigma ** 2 + answer),
                    "jack": float(np.mean(jack_residual ** 2)) / jack_sigma ** 2}

        ratios = judged(fit.spool_residual_m, fit.jack_flow_residual_m)
        # a window the model fits at the unit's mean needs no other point; one it does not is judged
        # at the nearest the monitor knows of the unit (its held unknowns fitted within their prior)
        held_fitted = not max(ratios.values()) <= self.novelty_threshold and fit.held_fitted is not None
        if held_fitted:
            ratios = judged(*fit.held_fitted())
        statistic = max(ratios.values())
        estimate, sigma = np.array([fit.clogging, fit.gain_loss]) * 100.0, fit.sigma * 100.0
        faults = {name: None if name in withheld else
                  FaultEstimate.from_estimate(estimate[k], sigma[k], -1, float("nan"), unit.commissioned)
                  for k, name in enumerate(FAULTS)}
        # the main stage's flow gain, against what is known of it: a loss beyond that is the third fault
        flow_sigma = math.hypot(fit.flow_gain_sigma, unit.sigma("flow_gain"))
        flow = None
        if -fit.flow_gain_change > FLOW_GAIN_SIGMAS * flow_sigma:
            flow = FaultEstimate.from_estimate(-fit.flow_gain_change * 100.0, flow_sigma * 100.0, -1, float("nan"),
                                               unit.commissioned)
        low, high = PHYSICS_ENVELOPE_PCT
        outside = [f"{name} {e:.1f} %" for name, e in zip(FAULTS, estimate) if e > high and name not in withheld]
        if not statistic <= self.novelty_threshold:
            worst = max(ratios, key=ratios.get)
            verdict, reason = "unknown", (f"residual {statistic:.3g} (of the {worst.replace('_', ' ')}) above the "
                                          f"threshold {self.novelty_threshold:.3g}: the window does not fit the model")
        elif outside:
            verdict, reason = "outside_envelope", f"estimate beyond the modelled {low:g}-{high:g} %: " + ", ".join(outside)
        else:
            verdict, reason = "diagnosed", ""
        correlation = float(fit.covariance[0, 1] / np.sqrt(fit.covariance[0, 0] * fit.covariance[1, 1]))
        # no cascade runs on a window of any command: the topology is that of the levels told
        present = sum(1 for f in faults.values() if f is not None and f.level > 0)
        return Diagnosis(verdict, reason, faults["clogging"], faults["gain_loss"], TOPOLOGIES[min(present, 2)],
                         correlation=correlation,
                         residual=statistic, residual_threshold=self.novelty_threshold, flow_gain_loss=flow,
                         iterations=fit.iterations,
                         supply_pressure_pa=float("nan") if supply_pressure_pa is None else float(supply_pressure_pa),
                         # a withheld fault's estimate names no level, but its information adds up in the trend
                         **noise, details={"estimate_pct": estimate, "residual_ratios": ratios,
                                           "held_fitted": held_fitted,
                                           "withheld_estimates": {name: (float(estimate[k]), float(sigma[k]))
                                                                  for k, name in enumerate(FAULTS) if name in withheld},
                                           "total_damage": fit.total_damage, "fit": fit,
                                           "information": information})


__all__ = ["Diagnoser", "Diagnosis", "FaultEstimate", "ModelFileError", "OperationalTraces", "VERDICTS",
           "WINDOW_KINDS", "WindowTraces",
           "default_model_path", "resolve_model_path"]
