"""ehafdi-report: the engineering report, DIR/report.md and DIR/figures/*.png (and *.json: the numbers of the
figures that are not in report.md's tables alone).

The paper's Figs. 4-5 and 7-10 redrawn from this simulator; its Tables I-III beside the paper's
cascade (NN1-NN6 levels, NN7 magnitudes) and this diagnosis (refined magnitudes with their
uncertainty, most probable levels); a held-out evaluation of both; the comparison with the peers
(`ehafdi-eval --compare`), the robustness tables and identifiability (`--robustness`), error and
coverage of populations against manufacturing tolerance (evaluation/tolerance_sweep.py), and the
prognostics metrics with RUL figures (`--prognostics`). Every number comes from the functions the
other tools use; this module only arranges them. No ROS process is needed. matplotlib is a
dependency of this tool only, so it is imported here and nowhere else.
"""

from __future__ import annotations

import io
import json
import math
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime, timezone
from functools import cached_property
from pathlib import Path

import numpy as np

from ehafdi_common.cli import ArgumentParser, fail, positive_int
from ehafdi_monitor.core.cascade.cascade import (
    FAULTS,
    LEVEL_BOUNDARIES_PCT,
    N_LEVELS,
    TOPOLOGIES,
    level_from_pct,
    topology_targets,
)
from ehafdi_monitor.core.diagnosis import diagnoser as diagnosis
from ehafdi_monitor.core.diagnosis.diagnoser import Diagnoser, ModelFileError
from ehafdi_monitor.core.windows.features import FEATURE_NAMES, FeatureConfig, normalise
from ehafdi_physics.step_test import STEP_M, WINDOW_S, simulate_step_tests
from ehafdi_tools.evaluation import robustness, tolerance_sweep
from ehafdi_tools.evaluation.cases import NOISE_JACK_UM, NOISE_SPOOL_UM, diagnoses, random_cases
from ehafdi_tools.evaluation.compare import COMPARED, compare, comparison_table
from ehafdi_tools.evaluation.identifiability import identifiability_table
from ehafdi_tools.evaluation.paper_tables import PAPER_TABLE_I, PAPER_TABLE_II, PAPER_TABLE_III, paper_cases
from ehafdi_tools.offline import nominal_features, simulated_features
from ehafdi_tools.prognostics.evaluate import ACCELERATING_KIND, LINEAR_KIND, MAINTENANCE_KIND, PROGNOSER, PROGPY
from ehafdi_tools.prognostics.metrics import plot_rul, rul_profile
from ehafdi_tools.prognostics.runs import evaluate_runs, metrics_table

PROG = "ehafdi-report"
CLOGGING_SERIES_PCT = (0, 4, 7, 12, 17, 25)     # the curves of the paper's Figs. 4 and 7
GAIN_LOSS_SERIES_PCT = (0, 2, 7, 14, 21, 25)    # Figs. 5 and 8
TIME_HISTORY_RATE_HZ = 100_000.0   # smooth curves for the time plots; the features stay at 10 kHz
SPOOL_PLOT_S = 15e-3               # Figs. 7-8 show the spool transient only
JACK_PLOT_S = 0.15
FEATURE_SWEEP_MAX_PCT = 30.0       # Figs. 9-10 range; the nets are trained up to 25 %
HELD_OUT_SEED = 20171220           # fixed, and unrelated to the training set's seeds
COMPARE_SEED = 20171221            # each section its own fresh set, the same on every run
COMMISSION_WINDOWS = 20             # the commissioned diagnosis: each unit on this many healthy tests first
ROBUSTNESS_SEED = 20171222
PROGNOSTICS_SEED = 20171223
TOLERANCE_SEED = tolerance_sweep.SEED   # 20171224; each scale's population seed derives from it
TOLERANCE_UNITS = 20                # units per scale: about 2 minutes for the five scales on two cores
COVERAGE_BAND_PCT = (90.0, 98.0)    # where a 95 % interval's coverage is read as right
HELD_OUT_MAX_PCT = 25.0
PAPER_CLEAN_TARGET_PP = 0.05       # [P17] section VIII: NN7 errors mostly under 0.05 %
PAPER_NOISY_LIMIT_PP = 1.0         # [P17] Table III: errors above 1 % are highlighted in red
NEAR_BOUNDARY_PP = 0.5
EOL_PCT = 15.0                     # end of life of the prognostics section: level 3
RUL_ALPHA = 0.2                    # the alpha of the alpha-lambda metric and its cone
RESET_SHOWN_AFTER_H = 1.0          # a life starting later than this began at a maintenance
NAMED = ("diagnosed", "outside_envelope")   # verdicts that publish named levels

FEATURE_LABELS = {   # legend names, FEATURE_NAMES order
    "delay_time_s": "delay time $t_d$",
    "rise_time_s": "rise time $t_r$ (10-90 %)",
    "settling_time_s": "settling time $t_s$ (5 %)",
    "overshoot_ratio": "peak overshoot $M_p$",
    "peak_time_s": "time to peak $t_p$",
    "spool_saturation_m": "spool saturation $X_{S,sat}$",
    "spool_speed_max_m_s": "max spool speed $V_{S,max}$",
}
FAULT_LABELS = {"clogging": "clogging", "gain_loss": "gain loss"}

STYLE = {   # the one look of every figure
    "figure.dpi": 100, "savefig.dpi": 100, "font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9,
    "legend.fontsize": 8, "xtick.labelsize": 8, "ytick.labelsize": 8, "lines.linewidth": 1.4,
    "axes.grid": True, "grid.alpha": 0.3, "axes.spines.top": False, "axes.spines.right": False,
    "legend.framealpha": 0.9, "image.cmap": "Blues",
}
FAULT_CMAPS = {"clogging": "plasma", "gain_loss": "viridis"}


@dataclass(frozen=True)
class Settings:
    seeds: int               # noise seeds per Table III case
    held_out_cases: int      # random fault cases, once clean and once noisy
    feature_step_pct: float  # grid of the Figs. 9-10 sweep
    compare_cases: int       # noisy windows of the comparison with the peers
    in_model_windows: int    # robustness: the false-alarm set
    robustness_windows: int  # robustness: windows per change and severity
    runs: int                # prognostics: simulated runs to failure
    peer: bool               # prognostics: the ProgPy peer too
    tolerance_units: int     # tolerance sweep: units per scale (each diagnosed, then commissioned and diagnosed)
    tolerance_scales: tuple  # tolerance sweep: the scales s of the table's spreads
    in_flight_units: int = 10   # robustness: commissioned units per population flying the command presets


FULL = Settings(seeds=20, held_out_cases=1000, feature_step_pct=1.0, compare_cases=300, in_model_windows=5000,
                robustness_windows=100, runs=100, peer=True, tolerance_units=TOLERANCE_UNITS,
                tolerance_scales=tolerance_sweep.SCALES)
QUICK = Settings(seeds=2, held_out_cases=40, feature_step_pct=5.0, compare_cases=30, in_model_windows=300,
                 robustness_windows=10, runs=3, peer=False, tolerance_units=2, tolerance_scales=(0.0, 1.0),
                 in_flight_units=2)


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)   # stdout keeps the one final line


def _pyplot():
    """matplotlib.pyplot on the Agg backend (no display); ImportError if matplotlib is missing."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _model_path(path) -> Path:
    if path:
        return Path(path)
    return diagnosis.default_model_path()


def _value(v, fmt="{:.3f}") -> str:
    return "-" if isinstance(v, str) else ("n/a" if not np.isfinite(v) else fmt.format(v))


def _pair(a, b, fmt="{:.3f}") -> str:
    return f"{_value(a, fmt)} / {_value(b, fmt)}"


def _errors(a, b, limit=PAPER_NOISY_LIMIT_PP, fmt="{:.3f}") -> str:
    """A pair of |errors|, those above the paper's red limit in bold."""
    return " / ".join(f"**{_value(v, fmt)}**" if np.isfinite(v) and v > limit else _value(v, fmt) for v in (a, b))


def _levels(a, b) -> str:
    return " / ".join(v if isinstance(v, str) else (f"L{int(v)}" if v >= 0 else "-") for v in (a, b))


def outcomes(cases: dict, diagnoser: Diagnoser, progress: bool = True) -> dict:
    """Per case, as arrays: the truth, the paper's cascade (NN1-NN6 levels, NN7 magnitudes) and the
    published diagnosis (verdict, levels, refined magnitudes, sigma, 95 % interval), from
    evaluation.diagnoses, the offline tools' one pipeline. NaN / -1 where a window has none."""
    n = cases["clogging_pct"].size
    nan2 = lambda: np.full((n, 2), np.nan)   # noqa: E731
    out = {"truth": np.column_stack([cases["clogging_pct"], cases["gain_loss_pct"]]),
           "verdict": np.full(n, "invalid", dtype=object), "reason": np.full(n, "", dtype=object),
           "topology": np.full(n, "", dtype=object), "paper_level": np.full((n, 2), -1), "nn7_pct": nan2(),
           "level": np.full((n, 2), -1), "pct": nan2(), "sigma_pct": nan2(), "low_pct": nan2(), "high_pct": nan2(),
           "ms": np.full(n, np.nan)}
    for i, _, d, ms in diagnoses(cases, diagnoser, progress=progress):
        if isinstance(d, str):
            out["reason"][i] = d
            continue
        out["verdict"][i], out["reason"][i], out["topology"][i], out["ms"][i] = d.verdict, d.reason, d.topology, ms
        for k, fault in enumerate(FAULTS):
            f = d.faults[fault]
            out["paper_level"][i, k], out["nn7_pct"][i, k] = f.paper_level, f.paper_magnitude_pct
            out["pct"][i, k], out["sigma_pct"][i, k] = f.magnitude_pct, f.sigma_pct
            out["low_pct"][i, k], out["high_pct"][i, k] = f.ci95_low_pct, f.ci95_high_pct
            if d.named:
                out["level"][i, k] = f.level
    out["named"] = np.isin(out["verdict"], NAMED)
    out["has_paper"] = out["verdict"] != "invalid"
    return out


def _confusion(want: np.ndarray, got: np.ndarray) -> np.ndarray:
    m = np.zeros((2, N_LEVELS, N_LEVELS), int)
    for k in range(2):
        np.add.at(m[k], (want[:, k], got[:, k]), 1)
    return m


def _rms(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(x ** 2, axis=0)) if len(x) else np.full(2, np.nan)


def _summary(o: dict, presence_threshold_pct: float) -> dict:
    """Levels and magnitudes of one held-out set: the paper's cascade on every window it saw, the
    published diagnosis on the windows it named."""
    truth, want = o["truth"], level_from_pct(o["truth"]).reshape(-1, 2)
    paper, named = o["has_paper"], o["named"]
    near = np.min(np.abs(truth[..., None] - np.array(LEVEL_BOUNDARIES_PCT)), axis=-1) <= NEAR_BOUNDARY_PP
    paper_right = o["paper_level"][paper] == want[paper]
    right = o["level"][named] == want[named]
    topo_true = topology_targets(truth[paper, 0], truth[paper, 1], presence_threshold_pct)
    topo_got = np.array([TOPOLOGIES.index(t) for t in o["topology"][paper]], int)
    nn7_err = o["nn7_pct"][paper] - truth[paper]
    err = o["pct"][named] - truth[named]
    sigma = o["sigma_pct"][named]
    covered = (o["low_pct"][named] <= truth[named]) & (truth[named] <= o["high_pct"][named])
    with np.errstate(divide="ignore", invalid="ignore"):
        z = err / sigma
    verdicts = list(o["verdict"])
    return {"n": len(truth), "invalid": verdicts.count("invalid"), "unknown": verdicts.count("unknown"),
            "outside_envelope": verdicts.count("outside_envelope"), "named": int(named.sum()),
            "invalid_reasons": sorted({str(r) for r, v in zip(o["reason"], verdicts) if v == "invalid"}),
            "paper_level_accuracy": paper_right.mean(axis=0), "paper_both": float(paper_right.all(axis=1).mean()),
            "topology_accuracy": float((topo_true == topo_got).mean()),
            "level_accuracy": right.mean(axis=0), "both_accuracy": float(right.all(axis=1).mean()),
            "disagree": int((o["paper_level"][named] != o["level"][named]).any(axis=1).sum()),
            "wrong": (~right).sum(axis=0), "wrong_near_boundary": (~right & near[named]).sum(axis=0),
            "paper_confusion": _confusion(want[paper], o["paper_level"][paper]),
            "confusion": _confusion(want[named], o["level"][named]),
            "true": truth[named], "error_pp": err, "nn7_true": truth[paper], "nn7_error_pp": nn7_err,
            "nn7_rms_pp": _rms(nn7_err), "nn7_max_pp": np.abs(nn7_err).max(axis=0, initial=0.0),
            "rms_pp": _rms(err), "max_abs_pp": np.abs(err).max(axis=0, initial=0.0),
            "sigma_median_pp": np.median(sigma, axis=0) if len(sigma) else np.full(2, np.nan),
            "z_rms": _rms(z[np.isfinite(z).all(axis=1)]), "coverage": covered.mean(axis=0)}


class Report:
    """Everything the report shows, computed on first use (--figures-only computes only its part)."""

    def __init__(self, diagnoser: Diagnoser, model_path: Path, settings: Settings, log=_log):
        self.diagnoser = diagnoser
        self.model_path = model_path
        self.settings = settings
        self.log = log
        self.seconds: dict[str, float] = {}   # section -> time it took, for report.md

    @contextmanager
    def _timed(self, section: str):
        """The time the block takes, added to the section's and logged."""
        started = time.perf_counter()
        yield
        self.seconds[section] = self.seconds.get(section, 0.0) + time.perf_counter() - started
        self.log(f"  {section}: {self.seconds[section]:.1f} s")

    # ---- data -------------------------------------------------------------------------------

    @cached_property
    def time_histories(self) -> dict:
        """fault -> (percentages, StepResponses) of the Figs. 4-5 / 7-8 series, noise-free."""
        out = {}
        for fault, series in (("clogging", CLOGGING_SERIES_PCT), ("gain_loss", GAIN_LOSS_SERIES_PCT)):
            pct = np.array(series, float)
            other = np.zeros_like(pct)
            clog, gain = (pct, other) if fault == "clogging" else (other, pct)
            out[fault] = (pct, simulate_step_tests(clog / 100, gain / 100, sensor_rate_hz=TIME_HISTORY_RATE_HZ,
                                                   duration_s=WINDOW_S))
        return out

    @cached_property
    def feature_sweep(self) -> dict:
        """fault -> (percentages, normalised features (n, 7)), clean, at the 10 kHz sensor rate."""
        nominal = nominal_features()
        pct = np.arange(0.0, FEATURE_SWEEP_MAX_PCT + 1e-9, self.settings.feature_step_pct)
        out = {}
        for fault in FAULT_LABELS:
            other = np.zeros_like(pct)
            clog, gain = (pct, other) if fault == "clogging" else (other, pct)
            raw, reasons = simulated_features(clog / 100, gain / 100, config=FeatureConfig())
            bad = [f"{p:g} %: {r}" for p, r in zip(pct, reasons) if r]
            if bad:
                self.log(f"  {FAULT_LABELS[fault]} sweep: invalid windows at {'; '.join(bad)}")
            out[fault] = (pct, normalise(raw, nominal))
        return out

    @cached_property
    def held_out(self) -> dict:
        """'clean' / 'noisy' -> outcomes() on uniform random faults the nets never saw."""
        with self._timed("held-out sets"):
            n = self.settings.held_out_cases
            rng = np.random.default_rng(HELD_OUT_SEED)
            clog, gain = rng.uniform(0, HELD_OUT_MAX_PCT, n), rng.uniform(0, HELD_OUT_MAX_PCT, n)
            seeds = rng.integers(2**31, 2**32, n)
            out = {}
            for name, jack_um, spool_um in (("clean", 0.0, 0.0), ("noisy", NOISE_JACK_UM, NOISE_SPOOL_UM)):
                self.log(f"held-out set, {name}: {n} cases")
                cases = {"clogging_pct": clog, "gain_loss_pct": gain, "noise_jack_um": np.full(n, jack_um),
                         "noise_spool_um": np.full(n, spool_um), "seed": seeds.astype(np.int64)}
                out[name] = outcomes(cases, self.diagnoser)
        return out

    @cached_property
    def paper_results(self) -> dict:
        with self._timed("paper tables"):
            self.log(f"paper cases: Tables I-II clean, Table III x {self.settings.seeds} seeds")
            out = outcomes(paper_cases(self.settings.seeds), self.diagnoser)
        return out

    @cached_property
    def held_out_summary(self) -> dict:
        return {name: _summary(o, self.diagnoser.cascade.presence_threshold_pct) for name, o in self.held_out.items()}

    @cached_property
    def comparison(self) -> dict:
        """evaluation.compare on a fresh noisy set."""
        with self._timed("comparison"):
            n = self.settings.compare_cases
            self.log(f"comparison with the peers: {n} noisy windows")
            out = compare(random_cases(n, seed=COMPARE_SEED), self.diagnoser, progress=True,
                          commission=COMMISSION_WINDOWS)
        return out

    @cached_property
    def robustness_results(self) -> dict:
        with self._timed("robustness"):
            s = self.settings
            cases = sum(len(severities) for *_, severities in robustness.PHYSICAL) + len(robustness.SENSOR_FAULTS) \
                + len(robustness.DISTURBANCES)
            self.log(f"robustness: {s.in_model_windows} in-model windows, then {cases} changes x "
                     f"{s.robustness_windows} windows")
            out = robustness.run(self.diagnoser, in_model_windows=s.in_model_windows, windows=s.robustness_windows,
                                 seed=ROBUSTNESS_SEED, progress=True, in_flight_units=s.in_flight_units)
        return out

    @cached_property
    def identifiability(self) -> tuple[dict, str]:
        with self._timed("identifiability"):
            out = identifiability_table()
        return out

    @cached_property
    def prognostics(self) -> dict:
        with self._timed("prognostics"):
            s = self.settings
            self.log(f"prognostics: {s.runs} runs to failure{', with the ProgPy peer' if s.peer else ''}")
            out = evaluate_runs(s.runs, self.diagnoser, seed=PROGNOSTICS_SEED, eol_pct=EOL_PCT, peer=s.peer,
                                progress=True)
        return out

    @cached_property
    def tolerance_results(self) -> dict:
        """tolerance_sweep.sweep: per scale, a population diagnosed uncommissioned and commissioned."""
        with self._timed("tolerance sweep"):
            s = self.settings
            self.log(f"error against tolerance: {s.tolerance_units} units at each of the scales "
                     f"{', '.join(f'{x:g}' for x in s.tolerance_scales)}")
            out = tolerance_sweep.sweep(self.diagnoser, s.tolerance_units, s.tolerance_scales, seed=TOLERANCE_SEED,
                                        commission=COMMISSION_WINDOWS, top_pct=HELD_OUT_MAX_PCT, progress=True,
                                        log=self.log)
        return out

    @cached_property
    def rul_examples(self) -> list[dict]:
        """One life per kind of run (linear, accelerating, maintenance: those present), the one with
        the most predictions, with its rows per method."""
        lives: dict = {}
        for row in self.prognostics["rows"]:
            life = lives.setdefault((row["kind"], row["trajectory"], row["fault"]), {})
            life.setdefault(row["method"], []).append(row)
        out = []
        def preferred(candidate):   # a maintenance run shows best on a life that starts at its reset
            rows = candidate[1][PROGNOSER]
            return (candidate[0][0] != MAINTENANCE_KIND or rows[0]["life_start_h"] > RESET_SHOWN_AFTER_H, len(rows))

        for kind in (LINEAR_KIND, ACCELERATING_KIND, MAINTENANCE_KIND):
            candidates = [(key, methods) for key, methods in lives.items() if key[0] == kind and PROGNOSER in methods]
            if candidates:
                (_, name, fault), methods = max(candidates, key=preferred)
                out.append({"kind": kind, "trajectory": name, "fault": fault,
                            "methods": {m: sorted(rows, key=lambda r: r["t_h"]) for m, rows in methods.items()}})
        return out
    def figure_jack_step(self, plt):
        fig, axes = _figure(plt, 1, 2, f"Jack step response (paper Figs. 4-5), {STEP_M * 1e3:g} mm step, no noise",
                            (10, 4.2))
        for ax, fault in zip(axes[0], FAULT_LABELS):
            pct, r = self.time_histories[fault]
            show = r.t_s <= JACK_PLOT_S
            inset = ax.inset_axes([0.42, 0.1, 0.55, 0.5])
            for p, colour, jack in zip(pct, _colours(plt, fault, len(pct)), r.jack_true_m):
                for a in (ax, inset):
                    a.plot(r.t_s[show] * 1e3, jack[show] * 1e3, color=colour, label=_series_label(fault, p))
            ax.axhline(STEP_M * 1e3, color="0.5", lw=0.8, ls="--")
            inset.axhline(STEP_M * 1e3, color="0.5", lw=0.8, ls="--")
            peaks = r.jack_true_m.max(axis=1) * 1e3
            t_peaks = r.t_s[r.jack_true_m.argmax(axis=1)] * 1e3
            inset.set_xlim(t_peaks.min() - 12, t_peaks.max() + 12)
            inset.set_ylim(STEP_M * 1e3 - 0.25, peaks.max() + 0.08)
            inset.set_title("overshoot (zoom)", fontsize=8)
            inset.set_xlabel("ms", fontsize=7, labelpad=1)
            inset.set_ylabel("mm", fontsize=7, labelpad=1)
            inset.tick_params(labelsize=7)
            ax.indicate_inset_zoom(inset, edgecolor="0.4")
            ax.set(title=f"growing {FAULT_LABELS[fault]}", xlabel="time from step (ms)", ylabel="jack position (mm)",
                   xlim=(0, JACK_PLOT_S * 1e3), ylim=(0, peaks.max() * 1.05))
            ax.legend(loc="upper left")
        return fig

    def figure_spool_response(self, plt):
        fig, axes = _figure(plt, 2, 2, "Spool position and speed after the step (paper Figs. 7-8), no noise", (10, 6.4))
        for col, fault in enumerate(FAULT_LABELS):
            pct, r = self.time_histories[fault]
            show = r.t_s <= SPOOL_PLOT_S
            for p, colour, spool, speed in zip(pct, _colours(plt, fault, len(pct)), r.spool_true_m, r.spool_speed_m_s):
                axes[0, col].plot(r.t_s[show] * 1e3, spool[show] * 1e3, color=colour, label=_series_label(fault, p))
                axes[1, col].plot(r.t_s[show] * 1e3, speed[show], color=colour, label=_series_label(fault, p))
            axes[0, col].set(title=f"growing {FAULT_LABELS[fault]}: spool position", xlabel="time from step (ms)",
                             ylabel="spool position (mm)")
            axes[1, col].set(title=f"growing {FAULT_LABELS[fault]}: spool speed (model state)",
                             xlabel="time from step (ms)", ylabel="spool speed (m/s)")
            for ax in axes[:, col]:
                ax.set_xlim(0, SPOOL_PLOT_S * 1e3)
            axes[0, col].legend(loc="lower right")
            axes[1, col].legend(loc="upper right")
        return fig

    def figure_normalised_features(self, plt):
        fig, axes = _figure(plt, 1, 2, "Normalised features vs fault (paper Figs. 9-10), clean, 10 kHz sensor",
                            (10, 4.8))
        colours = plt.get_cmap("tab10")(np.arange(len(FEATURE_NAMES)))
        markers = "os^vDPX"
        for ax, fault in zip(axes[0], FAULT_LABELS):
            pct, x = self.feature_sweep[fault]
            # Clogging moves the jack times by 1-2 % only: an inset spreads that cluster out.
            close = np.nanmax(np.abs(x - 1.0), axis=0) < 0.05
            inset = ax.inset_axes([0.15, 0.07, 0.5, 0.33]) if fault == "clogging" and close.sum() > 1 else None
            for k, name in enumerate(FEATURE_NAMES):
                style = dict(color=colours[k], marker=markers[k], ms=3.5)
                ax.plot(pct, x[:, k], label=FEATURE_LABELS[name], **style)
                if inset is not None and close[k]:
                    inset.plot(pct, x[:, k], **style)
            ax.axvspan(HELD_OUT_MAX_PCT, FEATURE_SWEEP_MAX_PCT, color="0.85", alpha=0.5, lw=0,
                       label="beyond the training range")
            ax.axhline(1.0, color="0.5", lw=0.8, ls="--")
            ax.set(title=f"single fault: {FAULT_LABELS[fault]}", xlabel=f"{FAULT_LABELS[fault]} (%)",
                   ylabel="feature / nominal value (-)", xlim=(0, FEATURE_SWEEP_MAX_PCT))
            if inset is not None:
                lo, hi = np.nanmin(x[:, close]), np.nanmax(x[:, close])
                pad = 0.1 * (hi - lo)
                span = np.nanmax(x) - np.nanmin(x)
                ax.set_ylim(np.nanmin(x) - 0.85 * span, np.nanmax(x) + 0.05 * span)   # room for the inset
                inset.set(xlim=(0, FEATURE_SWEEP_MAX_PCT), ylim=(lo - pad, hi + pad))
                inset.set_title("zoom near 1", fontsize=7, pad=2)
                inset.axvspan(HELD_OUT_MAX_PCT, FEATURE_SWEEP_MAX_PCT, color="0.85", alpha=0.5, lw=0)
                inset.tick_params(labelsize=7)
        handles, labels = axes[0, 0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=4)
        return fig

    def figure_level_confusion(self, plt):
        fig, axes = _figure(plt, 2, 4, f"True level vs the paper's NN1-NN6 and the published (most probable) level, "
                            f"held-out random faults (0-{HELD_OUT_MAX_PCT:g} %), clean and {_noise_label('noisy')}, "
                            f"model {self.diagnoser.model_id}", (14, 7.2))
        ticks = [f"L{k}\n{_level_range(k)}" for k in range(N_LEVELS)]
        for row, name in enumerate(("clean", "noisy")):
            s = self.held_out_summary[name]
            for k, fault in enumerate(FAULT_LABELS):
                for j, (which, label, accuracy, n) in enumerate((
                        ("paper_confusion", "NN1-NN6", s["paper_level_accuracy"][k], s["n"] - s["invalid"]),
                        ("confusion", "published", s["level_accuracy"][k], s["named"]))):
                    ax, m = axes[row, 2 * k + j], s[which][k]
                    ax.imshow(m, vmin=0, vmax=max(1, m.max()))
                    ax.grid(False)
                    for (i, jj), count in np.ndenumerate(m):
                        if count:
                            ax.text(jj, i, str(count), ha="center", va="center", fontsize=9,
                                    color="white" if count > 0.55 * m.max() else "black")
                    ax.set_xticks(range(N_LEVELS), ticks, fontsize=7)
                    ax.set_yticks(range(N_LEVELS), ticks, fontsize=7)
                    ax.set(title=f"{FAULT_LABELS[fault]}, {label}, {name}\n{100 * accuracy:.1f} % right (n = {n})",
                           xlabel=f"{label} level", ylabel="true level")
        return fig

    def figure_magnitude_error(self, plt):
        fig, axes = _figure(plt, 2, 2, "Magnitude error on held-out random faults: NN7 and the refined (published) "
                            f"magnitude, clean and {_noise_label('noisy')}", (11, 6.8), sharex=True)
        for row, (name, target, label) in enumerate((
                ("clean", PAPER_CLEAN_TARGET_PP, f"paper: most errors < {PAPER_CLEAN_TARGET_PP:g} pp"),
                ("noisy", PAPER_NOISY_LIMIT_PP, f"paper: red above {PAPER_NOISY_LIMIT_PP:g} pp"))):
            s = self.held_out_summary[name]
            for col, fault in enumerate(FAULT_LABELS):
                ax, nn7, err = axes[row, col], s["nn7_error_pp"][:, col], s["error_pp"][:, col]
                ax.scatter(s["nn7_true"][:, col], nn7, s=6, alpha=0.5, color="0.6", label="NN7 - true")
                ax.scatter(s["true"][:, col], err, s=8, alpha=0.7, color=plt.get_cmap(FAULT_CMAPS[fault])(0.35),
                           label="refined - true")
                ax.axhline(0.0, color="0.5", lw=0.8)
                worst = float(np.nanmax(np.abs(np.concatenate([nn7, err])), initial=0.0))
                if worst > 0.1 * target:
                    for sign in (1, -1):
                        ax.axhline(sign * target, color="tab:red", lw=1.0, ls="--", label=label if sign > 0 else None)
                    limit = max(1.6 * target, 1.1 * worst)
                else:   # far inside the paper's figure: scale to the data, or every point sits on zero
                    limit = 1.3 * worst if worst > 0 else 1.0
                    ax.text(0.01, 0.03, f"{label}: off scale", transform=ax.transAxes, fontsize=7, color="tab:red")
                ax.set(title=f"{FAULT_LABELS[fault]}, {name}: RMS {s['nn7_rms_pp'][col]:.3g} (NN7), "
                             f"{s['rms_pp'][col]:.3g} pp (refined)\n95 % interval coverage "
                             f"{100 * s['coverage'][col]:.1f} %, median sigma {s['sigma_median_pp'][col]:.2g} pp",
                       ylabel="estimated - true (pp)", ylim=(-limit, limit), xlim=(0, HELD_OUT_MAX_PCT))
                if row == 1:
                    ax.set_xlabel(f"true {FAULT_LABELS[fault]} (%)")
                ax.legend(loc="upper right")
        return fig

    def figure_rul_against_time(self, plt):
        examples = self.rul_examples
        methods = [PROGNOSER] + ([PROGPY] if self.settings.peer else [])
        fig, axes = _figure(plt, len(methods), max(len(examples), 1),
                            f"Remaining useful life against time, end of life at {EOL_PCT:g} %, alpha = {RUL_ALPHA:g} "
                            f"cone (simulated runs, every step test diagnosed)", (4.2 * max(len(examples), 1) + 1,
                                                                                  3.6 * len(methods) + 0.6))
        if not examples:
            axes[0, 0].text(0.5, 0.5, "no life reached its end of life", ha="center", va="center")
            axes[0, 0].set_axis_off()
        for col, example in enumerate(examples):
            for row, method in enumerate(methods):
                ax, rows = axes[row, col], example["methods"].get(method, [])
                if not rows:
                    ax.set_axis_off()
                    continue
                column = {key: np.array([r[key] for r in rows], float) for key in ("t_h", "eol_h", "eol_low_h",
                                                                                 "eol_high_h")}
                true_eol, start = rows[0]["true_eol_h"], rows[0]["life_start_h"]
                profile = rul_profile(column["t_h"], column["eol_h"], column["eol_low_h"], column["eol_high_h"],
                                      true_eol, alpha=RUL_ALPHA)
                life = f"maintenance at {start:.0f} h, " if start > RESET_SHOWN_AFTER_H else ""
                plot_rul(profile, ax, label="ProgPy" if method == PROGPY else "prognoser",
                         color="C1" if method == PROGPY else "C0",
                         title=f"{example['kind']}: {example['trajectory']}, {FAULT_LABELS[example['fault']]}\n"
                               f"{life}true end of life {true_eol:.0f} h")
                # Early predictions may run far off: keep the cone readable.
                ax.set_ylim(0, 1.6 * float(np.max(profile.true_rul_h, initial=1.0)))
        return fig

    def figure_error_vs_tolerance(self, plt):
        r = self.tolerance_results
        fig, axes = _figure(plt, 1, 3, f"Error and 95 % coverage against manufacturing tolerance\n{r['units']} units "
                            f"per point, faults 0-{HELD_OUT_MAX_PCT:g} %, {_noise_label('noisy')}; uncommissioned "
                            f"and commissioned on {r['commission_windows']} healthy tests", (13, 5.0))
        s = r["scale"]
        styles = {"uncommissioned": dict(ls="--", marker="s", mfc="white"), "commissioned": dict(ls="-", marker="o")}
        for mode, style in styles.items():
            data = r[mode]
            for fault in FAULT_LABELS:
                colour = plt.get_cmap(FAULT_CMAPS[fault])(0.35)
                label = f"{FAULT_LABELS[fault]}, {mode}"
                axes[0, 0].plot(s, data[f"{fault}_rms_pp"], color=colour, label=label, **style)
                axes[0, 1].plot(s, data[f"{fault}_coverage_pct"], color=colour, label=label, **style)
            axes[0, 2].plot(s, data["diagnosed_pct"], color="0.2", label=mode, **style)
        axes[0, 0].set_yscale("log")
        axes[0, 0].set(title="(a) RMS error of the diagnosed windows", ylabel="RMS error (pp)")
        low, high = COVERAGE_BAND_PCT
        band = axes[0, 1].axhspan(low, high, color="tab:green", alpha=0.15, lw=0, label=f"{low:g}-{high:g} %")
        axes[0, 1].axhline(95.0, color="tab:green", lw=0.8, ls=":")
        shown = np.concatenate([r[m][f"{f}_coverage_pct"] for m in styles for f in FAULT_LABELS])
        floor = float(np.nanmin(shown, initial=low))
        axes[0, 1].set(title="(b) 95 % interval holds the truth", ylabel="coverage (%)",
                       ylim=(min(low - 5.0, floor - 5.0), 101.0))
        axes[0, 2].set(title="(c) windows diagnosed (not unknown, not invalid)", ylabel="diagnosed (%)",
                       ylim=(0.0, 101.0))
        for ax in axes[0]:
            ax.set_xticks(s, [f"{x:g}" for x in s])
            ax.set_xlabel("tolerance scale s (the table's spreads × s)")
        handles, labels = axes[0, 0].get_legend_handles_labels()   # the four series of (a) and (b)
        fig.legend(handles + [band], labels + [band.get_label()], loc="outside lower center", ncols=5)
        axes[0, 2].legend(loc="lower left")
        return fig

    def figure_error_vs_information(self, plt):
        r = self.robustness_results["in_flight"]
        fig, axes = _figure(plt, 1, 2, f"In flight: error against the window's information\n{r['units']} commissioned "
                            f"units, 1 s windows of both command presets, faults 0-25 %, {_noise_label('noisy')}",
                            (11, 5.0))
        markers = {"active": "o", "gentle": "s"}
        for k, fault in enumerate(FAULT_LABELS):
            ax = axes[0, k]
            colour = plt.get_cmap(FAULT_CMAPS[fault])(0.55)
            rows = [x for x in r["rows"] if x["population"] == "faulted" and x[f"{fault}_told"]
                    and x["verdict"] == "diagnosed"]
            for preset, marker in markers.items():
                mine = [x for x in rows if x["preset"] == preset]
                if mine:
                    ax.scatter([x[f"{fault}_bound_sigma_pct"] for x in mine],
                               [abs(x[f"{fault}_est_pct"] - x[f"{fault}_true_pct"]) + 1e-6 for x in mine],
                               marker=marker, s=14, color=colour, alpha=0.7, label=preset)
            bounds = np.array([x[f"{fault}_bound_sigma_pct"] for x in rows]) if rows else np.array([1e-3, 1.0])
            span = np.geomspace(max(float(np.min(bounds)), 1e-4) / 2, float(np.max(bounds)) * 2, 10)
            ax.plot(span, 2 * span, color="0.3", ls="--", lw=0.8, label="twice the bound")
            ax.axvline(r["gate_pct"], color="tab:red", lw=0.8, ls=":", label=f"gate {r['gate_pct']:g} pp")
            ax.set(xscale="log", yscale="log", title=f"({'ab'[k]}) {FAULT_LABELS[fault]}",
                   xlabel="window's bound sigma (pp)", ylabel="|error| (pp)")
            ax.legend(loc="upper left")
        return fig

    FIGURES = {   # file stem -> (drawing method, caption)
        "jack_step": ("figure_jack_step", "Jack position after the step for growing clogging (left) and "
                      "gain loss (right); the insets zoom on the overshoot (paper Figs. 4-5)."),
        "spool_response": ("figure_spool_response", "Spool position (top) and spool speed from the model state "
                           "(bottom) over the first 15 ms (paper Figs. 7-8)."),
        "normalised_features": ("figure_normalised_features", "The seven features divided by their nominal values "
                                "for each single fault, 0-30 % (paper Figs. 9-10)."),
        "level_confusion": ("figure_level_confusion", "True level vs the paper's NN1-NN6 level (every window with a "
                            "cascade verdict) and the published, most probable level (the named windows), on the "
                            "held-out set, clean (top) and noisy (bottom)."),
        "magnitude_error": ("figure_magnitude_error", "NN7 estimate (grey) and the refined, published magnitude "
                            "(colour) minus the true magnitude on the held-out set, with the paper's accuracy "
                            "figures as dashed lines."),
        "rul_against_time": ("figure_rul_against_time", "Predicted remaining useful life (median and 5-95 % "
                             "interval) against time for one life of each kind of run, the true RUL and the "
                             f"alpha = {RUL_ALPHA:g} cone."),
        "error_vs_information": ("figure_error_vs_information", "In flight: each diagnosed operational window's "
                                 "error against the bound sigma its information sets (Cramer-Rao), per fault and "
                                 "preset; windows right of the gate withhold the fault."),
        "error_vs_tolerance": ("figure_error_vs_tolerance", "Populations of units drawn from the tolerance table "
                               "with its spreads times s (0: every unit nominal), each diagnosed uncommissioned "
                               "(dashed) and commissioned on healthy tests of its own (solid): (a) RMS error per "
                               "fault, (b) 95 % interval coverage with the 90-98 % band, (c) share diagnosed."),
    }

    FIGURE_DATA = {"jack_step": ("time_histories",), "spool_response": ("time_histories",),
                   "normalised_features": ("feature_sweep",), "level_confusion": ("held_out_summary",),
                   "magnitude_error": ("held_out_summary",), "rul_against_time": ("rul_examples",),
                   "error_vs_tolerance": ("tolerance_results",), "error_vs_information": ("robustness_results",)}

    # figures whose numbers are also written beside them, as NAME.json: --figures-only writes no report.md
    FIGURE_JSON = {"error_vs_tolerance": "tolerance_results"}

    def draw(self, plt, names, figures_dir: Path) -> dict:
        figures_dir.mkdir(parents=True, exist_ok=True)
        written = {}
        for name in names:
            method, _ = self.FIGURES[name]
            for data in self.FIGURE_DATA.get(name, ()):
                getattr(self, data)   # computed outside the style: ProgPy sets rcParams when imported
            with plt.rc_context():
                plt.rcdefaults()      # whatever a library set globally (ProgPy does), then the one style
                plt.rcParams.update(STYLE)
                fig = getattr(self, method)(plt)
                path = figures_dir / f"{name}.png"
                _save(fig, path)
                plt.close(fig)
            written[name] = path
            self.log(f"  wrote {path} ({path.stat().st_size // 1024} kB)")
            if name in self.FIGURE_JSON:
                data_path = path.with_suffix(".json")
                data_path.write_text(json.dumps(_jsonable(getattr(self, self.FIGURE_JSON[name])), indent=1) + "\n",
                                     encoding="utf-8")
                self.log(f"  wrote {data_path}")
        return written

    # ---- report.md --------------------------------------------------------------------------

    def markdown(self, figures: dict, out_dir: Path, started: float, command: str) -> str:
        def fig(name):
            return f"![{name}]({figures[name].relative_to(out_dir).as_posix()})\n\n*{self.FIGURES[name][1]}*\n"

        body = ["## Fault signatures", "", fig("jack_step"), self.jack_commentary(), "", fig("spool_response"),
                self.spool_commentary(), "", fig("normalised_features"), self.feature_table(), ""]
        body += self.paper_table_sections()
        body += self.held_out_sections() + [fig("level_confusion"), fig("magnitude_error")]
        body += self.comparison_section()
        body += self.robustness_section()
        body += self.in_flight_section() + [fig("error_vs_information")]
        body += self.tolerance_section() + [fig("error_vs_tolerance")]
        body += self.prognostics_section() + [fig("rul_against_time")]
        elapsed_s = time.perf_counter() - started   # everything is computed by now
        body += self.timing_section(elapsed_s)
        return "\n".join(self.metadata_section(command, elapsed_s) + body) + "\n"

    def metadata_section(self, command: str, elapsed_s: float) -> list[str]:
        m = self.diagnoser.metadata
        ds, tr = m.get("dataset", {}), m.get("training_report", {})
        lines = ["# EHA-FDI engineering report", "",
                 f"Generated {datetime.now(timezone.utc):%Y-%m-%d %H:%M UTC} by `{command}` in {elapsed_s:.0f} s.", "",
                 "## Model", "",
                 f"* model id **{m['model_id']}**, file `{self.model_path.name}`, created {m.get('created_utc', '?')}, "
                 f"trained in {m.get('training_seconds', '?')} s",
                 f"* simulator fingerprint `{m.get('simulator_fingerprint', '?')}`; training envelope "
                 f"{_envelope(m.get('training_envelope', {}))}"]
        if ds:
            lines.append(f"* dataset: {ds.get('rows')} rows from {ds.get('fault_cases')} fault cases "
                         f"(split by case: {_dict_text(ds.get('rows_per_split', {}))}), "
                         f"{ds.get('dropped_invalid_rows', 0)} invalid rows dropped")
        novelty = m.get("novelty")
        if novelty:
            lines.append(f"* novelty threshold {novelty['threshold']:.3g}, {novelty.get('margin', '?')} times the "
                         f"largest residual ({novelty.get('largest', float('nan')):.3g}) of "
                         f"{novelty.get('windows', '?')} in-model calibration windows")
        test = tr.get("cascade_test")
        if test:
            lines.append(f"* training report, cascade on its test split (n = {test['n']}): topology "
                         f"{_pct(test['topology_accuracy'])}, clogging level {_pct(test['clogging_level_accuracy'])}, "
                         f"gain-loss level {_pct(test['gain_loss_level_accuracy'])}, both levels "
                         f"{_pct(test['both_levels_accuracy'])}, consistent {_pct(test['consistent_fraction'])}, "
                         f"NN7 max |error| {_pair(*test['max_abs_error_pct'], fmt='{:.3g}')} pp (clogging / gain loss)")
        nets = tr.get("nets", {})
        if nets:
            lines += ["", "| net | rows train / val / test | parameters | epochs (best) | stop | test result |",
                      "|---|---|---|---|---|---|"]
            for name, e in nets.items():
                if "test_accuracy" in e:
                    result = f"accuracy {_pct(e['test_accuracy'])}"
                elif "test_max_abs_error_pct" in e:
                    result = f"max \\|error\\| {_pair(*e['test_max_abs_error_pct'], fmt='{:.2g}')} pp"
                else:
                    result = "-"
                lines.append(f"| {name} | {e.get('n_train')} / {e.get('n_val')} / {e.get('n_test')} | "
                             f"{e.get('n_parameters')} | {e.get('epochs')} ({e.get('best_epoch')}) | "
                             f"{e.get('stop_reason')} | {result} |")
        lines += ["", "## Definitions and caveats", "",
                  "Features ([P17] section V names them only; definitions of docs/model.md §5), computed on the "
                  f"{WINDOW_S * 1e3:g} ms window after the {STEP_M * 1e3:g} mm step, sampled at 10 kHz, with the "
                  "commanded position as the reference: delay time t_d = first time at 50 % of the step; rise time "
                  "t_r = 10 % to 90 %; settling time t_s = last exit from the ±5 % band; peak overshoot M_p = "
                  "(max − step)/step; time to peak t_p; spool saturation X_S,sat = the plateau of the spool while "
                  "the servo current is saturated; max spool speed V_S,max = slope of the spool's straight ramp. "
                  "Each estimator fits the raw samples around the event located on a lightly smoothed signal, so it "
                  "is unbiased under white sensor noise. Features are normalised by their nominal (no-fault, "
                  "noise-free) values.", "",
                  "**The paper's cascade** is NN1-NN6 for the levels and NN7 for the magnitudes, as in [P17]. "
                  "**This diagnosis**, the one `health` publishes: the magnitudes refined by a model-based fit of "
                  "the window's samples seeded by NN7 (core/diagnosis/fit.py), each with its standard uncertainty "
                  "sigma from the window's own noise and a 95 % interval; the level of each fault is the most "
                  "probable one given that magnitude and sigma (core/diagnosis/levels.py). A window that fails the "
                  "novelty test (core/diagnosis/novelty.py) gets the verdict *unknown* and names no level. Pairs of values "
                  "are clogging / gain loss; pp is a percentage point of damage.", "",
                  "The simulator's parameter values are a reconstruction, not the authors' values (docs/model.md "
                  "§8): absolute times, overshoots and spool values differ from the paper's figures, so the figures "
                  "here compare by their trends, not by their numbers. The noise level of the paper's Table III is "
                  f"not given; this report uses docs/model.md §2.7 (jack {NOISE_JACK_UM:g} µm, spool "
                  f"{NOISE_SPOOL_UM:g} µm, white, Gaussian, per sensor sample).", ""]
        return lines
    def jack_commentary(self) -> str:
        parts, trends = [], []
        for fault in FAULT_LABELS:
            pct, r = self.time_histories[fault]
            overshoot = (r.jack_true_m.max(axis=1) / STEP_M - 1) * 100
            t_peak = r.t_s[r.jack_true_m.argmax(axis=1)] * 1e3
            trends.append(np.diff(overshoot))
            parts.append(f"{FAULT_LABELS[fault]} {pct[0]:g} → {pct[-1]:g} %: overshoot {overshoot[0]:.2f} → "
                         f"{overshoot[-1]:.2f} % of the step, peak at {t_peak[0]:.1f} → {t_peak[-1]:.1f} ms")
        agree = bool(np.all(trends[0] > 0) and np.all(trends[1] < 0))
        return (f"The paper (Figs. 4-5): clogging raises the overshoot (less stability margin), gain loss damps the "
                f"response. Here {'the same' if agree else '**not** the same'}: " + "; ".join(parts) + ".")

    def spool_commentary(self) -> str:
        parts, change = [], {}
        for fault in FAULT_LABELS:
            pct, r = self.time_histories[fault]
            plateau = r.spool_true_m.max(axis=1)
            speed = r.spool_speed_m_s.max(axis=1)
            change[fault] = (plateau[-1] / plateau[0] - 1, speed[-1] / speed[0] - 1)
            parts.append(f"{FAULT_LABELS[fault]} {pct[-1]:g} %: spool plateau {_rel(plateau[-1], plateau[0])}, "
                         f"max spool speed {_rel(speed[-1], speed[0])}")
        kept = 1e-3   # a change below 0.1 % counts as "kept"
        agree = (abs(change["clogging"][0]) < kept and change["clogging"][1] < -kept
                 and change["gain_loss"][0] < -kept and abs(change["gain_loss"][1]) < kept)
        return ("The paper (Figs. 7-8): clogging slows the spool and keeps its saturated position; gain loss lowers "
                f"the saturated position and keeps the speed. Here {'the same' if agree else '**not** the same'}, "
                "relative to nominal: " + "; ".join(parts) + ".")

    def feature_table(self) -> str:
        lines = [f"Trend of each normalised feature over 0-{FEATURE_SWEEP_MAX_PCT:g} % (the paper: all monotonic "
                 "within the prognostic range), and its value at 25 %:", "",
                 "| feature | clogging: trend | clogging: at 25 % | gain loss: trend | gain loss: at 25 % |",
                 "|---|---|---|---|---|"]
        for k, name in enumerate(FEATURE_NAMES):
            cells = []
            for fault in FAULT_LABELS:
                pct, x = self.feature_sweep[fault]
                at = np.flatnonzero(np.isclose(pct, HELD_OUT_MAX_PCT))
                cells += [_trend(x[:, k]), f"{x[at[0], k]:.4f}" if at.size else "-"]
            plain = FEATURE_LABELS[name].replace("$", "").replace("{", "").replace("}", "")
            lines.append(f"| {plain} | " + " | ".join(cells) + " |")
        return "\n".join(lines)


    def paper_table_sections(self) -> list[str]:
        o = self.paper_results
        n1, n2, seeds = len(PAPER_TABLE_I), len(PAPER_TABLE_II), self.settings.seeds
        header = ("| clogging % | gain loss % | levels, paper | levels NN1-NN6, ours | levels, this diagnosis | "
                  "NN7 %, paper | NN7 %, ours | refined %, this diagnosis | \\|error\\| pp, paper's NN7 | "
                  "\\|error\\| pp, our NN7 | \\|error\\| pp, refined | sigma pp, refined |")
        out = ["## The paper's Tables I-III", "",
               "Beside the paper's own levels and NN7 values: our cascade's levels (NN1-NN6) and NN7 values, then "
               "this diagnosis's published levels, refined magnitudes and their sigma. Levels are clogging / gain "
               "loss (L0 < 5 %, L1 5-10 %, L2 10-15 %, L3 ≥ 15 %); ✗ marks a level that differs from the paper's. "
               "Errors are |estimate − true| in percentage points.", ""]
        for title, table, offset in (("Table I: single faults, clean", PAPER_TABLE_I, 0),
                                     ("Table II: combined faults, clean", PAPER_TABLE_II, n1)):
            out += [f"### {title}", "", header, "|" + "---|" * 12]
            single = table is PAPER_TABLE_I
            for i, paper in enumerate(table):
                idx, want = offset + i, (paper[2], paper[3])
                paper_levels = [("-" if single and paper[k] == 0 else paper[2 + k]) for k in range(2)]
                if o["has_paper"][idx]:
                    cascade = _levels(*o["paper_level"][idx]) + _mark(o["paper_level"][idx], want)
                    ours = (_levels(*o["level"][idx]) + _mark(o["level"][idx], want) if o["named"][idx]
                            else str(o["verdict"][idx]))
                else:
                    cascade = ours = f"invalid: {o['reason'][idx]}"
                nn7, est, sigma = o["nn7_pct"][idx], o["pct"][idx], o["sigma_pct"][idx]
                out.append(f"| {paper[0]:g} | {paper[1]:g} | {_levels(*paper_levels)} | {cascade} | {ours} | "
                           f"{_pair(paper[4], paper[5])} | {_pair(*nn7)} | {_pair(*est)} | "
                           f"{_pair(abs(paper[4] - paper[0]), abs(paper[5] - paper[1]))} | "
                           f"{_pair(*np.abs(nn7 - paper[:2]))} | {_pair(*np.abs(est - paper[:2]))} | "
                           f"{_pair(*sigma, fmt='{:.2g}')} |")
            out.append("")
        out += [f"### Table III: combined faults, noise jack {NOISE_JACK_UM:g} µm / spool {NOISE_SPOOL_UM:g} µm, "
                f"{seeds} seeds per case", "",
                f"Ours over {seeds} noise seeds per case: how many got both levels right (our NN1-NN6, and this "
                f"diagnosis's published levels), the mean and worst |error| of our NN7 and of the refined "
                f"magnitude, the mean sigma, and in how many seeds the 95 % interval held the truth. The paper ran "
                f"one noisy simulation per case. Errors above {PAPER_NOISY_LIMIT_PP:g} pp (the paper's red) are in "
                "bold.", "",
                "| clogging % | gain loss % | levels, paper | levels right, NN1-NN6 | levels right, this diagnosis | "
                "NN7 %, paper | NN7 % mean, ours | refined % mean | \\|error\\| pp, paper | worst \\|error\\| pp, "
                "our NN7 | worst \\|error\\| pp, refined | sigma pp, mean | 95 % interval holds the truth |",
                "|" + "---|" * 13]
        for k, paper in enumerate(PAPER_TABLE_III):
            rows = slice(n1 + n2 + k * seeds, n1 + n2 + (k + 1) * seeds)
            truth, want = np.array(paper[:2], float), np.array(paper[2:4])
            seen, named = o["has_paper"][rows], o["named"][rows]
            cascade_right = int(((o["paper_level"][rows] == want).all(axis=1) & seen).sum())
            right = int(((o["level"][rows] == want).all(axis=1) & named).sum())
            unknown = int((o["verdict"][rows] == "unknown").sum())
            nn7, est = o["nn7_pct"][rows][seen], o["pct"][rows][named]
            sigma = o["sigma_pct"][rows][named]
            held = ((o["low_pct"][rows][named] <= truth) & (truth <= o["high_pct"][rows][named])).sum(axis=0)
            notes = "".join(f" ({count} {what})" for count, what in ((seeds - int(seen.sum()), "invalid"),
                                                                    (unknown, "unknown")) if count)
            out.append(f"| {paper[0]:g} | {paper[1]:g} | {_levels(*want)} | {cascade_right}/{seeds} | "
                       f"{right}/{seeds}{notes} | {_pair(paper[4], paper[5])} | {_pair(*_mean(nn7))} | "
                       f"{_pair(*_mean(est))} | {_errors(abs(paper[4] - paper[0]), abs(paper[5] - paper[1]))} | "
                       f"{_errors(*_worst(nn7, truth))} | {_errors(*_worst(est, truth))} | "
                       f"{_pair(*_mean(sigma), fmt='{:.2g}')} | {held[0]}/{len(est)} / {held[1]}/{len(est)} |")
        out.append("")
        return out

    def held_out_sections(self) -> list[str]:
        n = self.settings.held_out_cases
        out = ["## Held-out evaluation", "",
               f"{n} fault cases with clogging and gain loss drawn independently and uniformly in "
               f"[0, {HELD_OUT_MAX_PCT:g}] % (seed {HELD_OUT_SEED}), run once clean and once with noise (jack "
               f"{NOISE_JACK_UM:g} µm, spool {NOISE_SPOOL_UM:g} µm). Almost all are combined faults; the "
               "single-fault routes (NN2-NN4) are exercised by Table I. The published diagnosis is judged on the "
               "windows it names (not *unknown*, not invalid); the paper's cascade on every window it saw.", "",
               "### Levels", "",
               "| set | windows | invalid / unknown | NN1-NN6: clogging | NN1-NN6: gain loss | NN1-NN6: both | "
               "topology (NN1) | published: clogging | published: gain loss | published: both | NN1-NN6 and "
               "published disagree | wrong published levels near a boundary |", "|" + "---|" * 12]
        for name in ("clean", "noisy"):
            s = self.held_out_summary[name]
            near = " / ".join(f"{a} of {b}" for a, b in zip(s["wrong_near_boundary"], s["wrong"]))
            out.append(f"| {name} | {s['n']} | {s['invalid']} / {s['unknown']} | "
                       f"{_pct(s['paper_level_accuracy'][0])} | {_pct(s['paper_level_accuracy'][1])} | "
                       f"{_pct(s['paper_both'])} | "
                       f"{_pct(s['topology_accuracy'])} | {_pct(s['level_accuracy'][0])} | "
                       f"{_pct(s['level_accuracy'][1])} | {_pct(s['both_accuracy'])} | {s['disagree']} of "
                       f"{s['named']} | {near} |")
        out += ["", f"'Near a boundary': wrongly levelled windows (clogging / gain loss) whose true magnitude lies "
                f"within {NEAR_BOUNDARY_PP:g} pp of a level boundary (5, 10, 15 %). 'Disagree': windows where a "
                "level of NN1-NN6 differs from the published one (`consistent` false).", "",
                "### Magnitudes", "",
                "| set | NN7: RMS pp | NN7: worst pp | refined: RMS pp | refined: worst pp | refined: median sigma pp "
                "| RMS of error / sigma | 95 % interval holds the truth |", "|" + "---|" * 8]
        for name in ("clean", "noisy"):
            s = self.held_out_summary[name]
            out.append(f"| {name} | {_pair(*s['nn7_rms_pp'], fmt='{:.3g}')} | {_pair(*s['nn7_max_pp'], fmt='{:.3g}')} "
                       f"| {_pair(*s['rms_pp'], fmt='{:.3g}')} | {_pair(*s['max_abs_pp'], fmt='{:.3g}')} | "
                       f"{_pair(*s['sigma_median_pp'], fmt='{:.2g}')} | {_pair(*s['z_rms'], fmt='{:.2f}')} | "
                       f"{_pct(s['coverage'][0])} / {_pct(s['coverage'][1])} |")
        out += ["", "RMS of error / sigma near 1 means the stated sigma matches the error; the 95 % intervals "
                "should hold the truth in about 95 % of windows."]
        reasons = sorted({r for s in self.held_out_summary.values() for r in s["invalid_reasons"]})
        if reasons:
            out += ["", "Invalid windows: " + "; ".join(reasons) + "."]
        return out + [""]

    def comparison_section(self) -> list[str]:
        c = self.comparison
        m = c["methods"]
        lines = ["## The diagnosis against its peers", "",
                 f"`evaluation.compare` (as `ehafdi-eval --compare`) on {self.settings.compare_cases} fresh random "
                 f"cases, both faults uniform in [0, 25] %, noise jack {NOISE_JACK_UM:g} µm / spool "
                 f"{NOISE_SPOOL_UM:g} µm (seed {COMPARE_SEED}); every method sees the same windows:", ""]
        lines += [f"* `{name}`: {text}" for name, text in COMPARED.items()]
        return lines + ["", "```", comparison_table(c), "```", "",
                        f"Clogging RMS: {m['paper']['clogging']['rms_pp']:.3f} pp from NN7, "
                        f"{m['diagnosis']['clogging']['rms_pp']:.3f} pp from this diagnosis, "
                        f"{m['least_squares']['clogging']['rms_pp']:.3f} pp from the peer; the times include the "
                        "features (and, for the peer, the cascade that seeds it).", ""]

    def robustness_section(self) -> list[str]:
        s, r = self.settings, self.robustness_results
        worst, text = self.identifiability
        return ["## Robustness: the world beyond the two faults", "",
                f"`robustness.run` (as `ehafdi-eval --robustness`, seed {ROBUSTNESS_SEED}): {s.in_model_windows} "
                f"in-model windows for the false-alarm rate, then {s.robustness_windows} windows for each change and "
                "severity, one change at a time. 'Named right': both levels right among the windows that name "
                "levels; 'wrong named level' is a share of all windows.", "",
                robustness.tables(r), "",
                "### Identifiability", "",
                "Cramér-Rao bounds of each candidate fault from the Fisher information of one replayed window "
                "(`identifiability_table()`), the worst over a healthy and two faulted actuators, with the largest "
                "correlation with another candidate:", "",
                "```", text, "```", "", self.identifiability_commentary(worst, r), ""]

    def identifiability_commentary(self, worst: dict, r: dict) -> str:
        """What is named, what is unknown, and what cannot be told apart, with the measured figures."""
        friction, flow = worst["friction_factor"], worst["flow_gain_factor"]

        def flat(row):      # the commissioned unit's outcome where measured, as a fleet in service meets it
            return {**row, **(row.get("commissioned") or row["uncommissioned"])}
        r = {**r, "physical": [flat(x) for x in r["physical"]], "sensor_faults": [flat(x) for x in r["sensor_faults"]]}
        by_change: dict = {}
        for row in r["physical"]:
            by_change.setdefault(row["change"], []).append(row)
        unknown = []   # the changes (and severities) the novelty test catches in >= 99 % of windows
        for change, rows in by_change.items():
            caught = [f"{x['severity']:g}" for x in rows if x["unknown"] >= 0.99]
            if caught:
                unknown.append(f"{change} " + ("at every severity" if len(caught) == len(rows) else
                                               f"at {', '.join(caught)}"))
        named = [c for c, rows in by_change.items() if all(x["unknown"] < 0.99 for x in rows)]
        sensor_wrong = sum(round(x["wrong_named"] * x["windows"]) for x in r["sensor_faults"])
        sensor_windows = sum(x["windows"] for x in r["sensor_faults"])
        def supply_text(measured: bool) -> str:
            rows = next((rows for c, rows in by_change.items()
                         if c.startswith("supply pressure") and c.endswith(", measured") == measured), [])
            return ", ".join(f"{x['severity']:g} MPa: {_short_pct(x['unknown'])} unknown, "
                             f"{_short_pct(x['wrong_named'])} wrong" for x in rows)
        return (f"**Named:** clogging and gain loss (level, magnitude, sigma) wherever the two-fault model fits; "
                f"where it does not but the fit with a main-stage flow-gain loss does, that loss is named too "
                f"(core/diagnosis/flow_gain.py: its bound, {flow['bound']:.2g} against {flow['worth_naming']:g} worth naming, "
                f"is small once friction is held nominal). Caught in under 99 % of windows at every severity tested: "
                f"{', '.join(named) or 'none'}. "
                f"**Unknown** (residual above the threshold {self.diagnoser.novelty_threshold:.3g}, no level named) in "
                f"at least 99 % of windows: {'; '.join(unknown) or 'none'}. Sensor faults named a wrong level in "
                f"{sensor_wrong} of {sensor_windows} windows. **Cannot be told apart:** jack dry friction from the "
                f"main-stage flow gain (correlation {friction['max_correlation']:.3f}), so friction is taken as "
                "nominal and a friction change reads as a small flow-gain loss or as nothing; and a supply-pressure "
                "drop reads as clogging plus a main-stage flow loss, because the model's clogging law is a loss of "
                "pilot pressure (docs/model.md §3) and the main-stage flow falls with the supply pressure too. With "
                "the system's pressure transducer on `supply_pressure` the fit uses the measured pressure "
                f"({supply_text(True)}); without it, where the two readings give different clogging levels, the "
                f"verdict is unknown ({supply_text(False)}).")

    def in_flight_section(self) -> list[str]:
        return ["## Diagnosis in flight", "", "The in-flight tables of the robustness section (`in_flight.run`): "
                "units within the tolerance table, commissioned on 20 step tests, a first healthy flight refining "
                "their baseline, then flying each command preset (docs/diagnosis.md §10). Each diagnosed window's "
                "error against its own bound:", ""]

    def tolerance_section(self) -> list[str]:
        r = self.tolerance_results
        lines = ["## Error and coverage against manufacturing tolerance", "",
                 f"`tolerance_sweep.sweep` (seed {TOLERANCE_SEED}, one population seed per scale): at each scale s, "
                 f"{r['units']} units drawn from the tolerance table with its spreads times s (0: every unit nominal), "
                 f"faults uniform in [0, {HELD_OUT_MAX_PCT:g}] %, noise jack {NOISE_JACK_UM:g} µm / spool "
                 f"{NOISE_SPOOL_UM:g} µm; each population diagnosed uncommissioned (the table as the prior) and "
                 f"commissioned on {r['commission_windows']} healthy tests of each unit's own. RMS and coverage are "
                 "over the diagnosed windows.", "",
                 "| s | commissioned | clogging RMS pp | gain-loss RMS pp | clogging coverage | gain-loss coverage "
                 "| diagnosed | wrong named |", "|" + "---|" * 8]
        for k, s in enumerate(r["scale"]):
            for mode in tolerance_sweep.MODES:
                d = r[mode]
                lines.append(f"| {s:g} | {'yes' if mode == 'commissioned' else 'no'} | "
                             f"{_value(d['clogging_rms_pp'][k], '{:.3g}')} | {_value(d['gain_loss_rms_pp'][k], '{:.3g}')} | "
                             f"{_value(d['clogging_coverage_pct'][k], '{:.1f} %')} | "
                             f"{_value(d['gain_loss_coverage_pct'][k], '{:.1f} %')} | "
                             f"{_value(d['diagnosed_pct'][k], '{:.1f} %')} | "
                             f"{_value(d['wrong_named_pct'][k], '{:.1f} %')} |")
        return lines + [""]

    def prognostics_section(self) -> list[str]:
        s, p = self.settings, self.prognostics
        seconds = ", ".join(f"{method} {t:.0f} s" for method, t in p["seconds"].items() if t > 0)
        methods = "the prognoser and the ProgPy peer" if s.peer else "the prognoser (without the ProgPy peer)"
        return ["## Prognostics: runs to failure", "",
                f"`prognostic_runs.evaluate_runs` (as `ehafdi-eval --prognostics`, seed {PROGNOSTICS_SEED}): "
                f"{s.runs} simulated runs to failure (random rates, some accelerating, some with a maintenance reset, "
                f"irregular test times, the paper's noise), every step test simulated and diagnosed, then {methods} "
                f"over the diagnoses, scored with the PHM metrics of Saxena et al. (end of life {EOL_PCT:g} %, "
                f"alpha {RUL_ALPHA:g}). The prognoser predicts after every diagnosis"
                + ("; the peer at about 12 per life." if s.peer else "."), "",
                metrics_table(p), "", f"Prediction time: {seconds or 'n/a'}.", ""]

    def timing_section(self, elapsed_s: float) -> list[str]:
        lines = ["## Run time", "", "| section | seconds |", "|---|---|"]
        lines += [f"| {name} | {t:.1f} |" for name, t in self.seconds.items()]
        return lines + [f"| whole report | {elapsed_s:.1f} |", ""]
# ---- the one style helper and small formatters ---------------------------------------------

def _jsonable(value):
    """A figure's data as JSON values: arrays as lists, NumPy scalars as numbers, NaN as null."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    return None if isinstance(value, float) and not math.isfinite(value) else value


def _figure(plt, nrows, ncols, title, size, **subplot_kw):
    fig, axes = plt.subplots(nrows, ncols, figsize=size, squeeze=False, layout="constrained", **subplot_kw)
    fig.suptitle(title, fontsize=11)
    return fig, axes


def _save(fig, path: Path) -> None:
    """PNG with a 256-colour palette: line plots lose nothing visible and shrink 2-3 times."""
    from PIL import Image  # Pillow is a dependency of matplotlib itself

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=STYLE["savefig.dpi"])
    buffer.seek(0)
    with Image.open(buffer) as image:
        image.convert("RGB").quantize(256, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)


def _colours(plt, fault, n):
    """Nominal in black, then darker-to-lighter steps of the fault's colour map as the fault grows."""
    ramp = plt.get_cmap(FAULT_CMAPS[fault])(np.linspace(0.15, 0.85, max(n - 1, 1)))
    return [(0, 0, 0, 1)] + list(ramp)[:n - 1]


def _noise_label(held_out_set: str) -> str:
    return "clean" if held_out_set == "clean" else f"noise {NOISE_JACK_UM:g} µm / {NOISE_SPOOL_UM:g} µm"


def _series_label(fault, pct) -> str:
    return "nominal (0 %)" if pct == 0 else f"{FAULT_LABELS[fault]} {pct:g} %"


def _level_range(k) -> str:
    b = LEVEL_BOUNDARIES_PCT
    return f"<{b[0]:g} %" if k == 0 else (f"≥{b[-1]:g} %" if k == len(b) else f"{b[k - 1]:g}-{b[k]:g} %")


def _trend(x, tolerance=1e-3) -> str:
    x = x[np.isfinite(x)]
    if x.size < 2:
        return "n/a"
    if np.max(np.abs(x - x[0])) <= tolerance * abs(x[0]):
        return f"constant (±{tolerance * 100:g} %)"
    d = np.diff(x)
    if np.all(d >= 0):
        return "increasing"
    if np.all(d <= 0):
        return "decreasing"
    return "**not monotonic**"


def _rel(value, nominal) -> str:
    change = round((value / nominal - 1) * 100, 2) + 0.0   # + 0.0: no "-0.00"
    return f"{change:+.2f} %"


def _pct(fraction) -> str:
    return f"{100 * fraction:.1f} %"


def _dict_text(d: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in d.items())


def _envelope(env: dict) -> str:
    if not env:
        return "?"
    c, g = env.get("clogging_pct", ["?", "?"]), env.get("gain_loss_pct", ["?", "?"])
    return (f"clogging {c[0]:g}-{c[1]:g} %, gain loss {g[0]:g}-{g[1]:g} %, step {env.get('step_m', 0) * 1e3:g} mm, "
            f"sensor {env.get('sensor_rate_hz', 0) / 1e3:g} kHz")




def _mark(levels, want) -> str:
    return "" if tuple(int(v) for v in levels) == tuple(int(v) for v in want) else " ✗"


def _mean(x: np.ndarray) -> np.ndarray:
    return x.mean(axis=0) if len(x) else np.full(2, np.nan)


def _worst(x: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.abs(x - truth).max(axis=0) if len(x) else np.full(2, np.nan)


def _short_pct(fraction: float) -> str:
    return f"{100 * fraction:.0f} %" if fraction in (0.0, 1.0) else f"{100 * fraction:.1f} %"


def main(argv=None) -> int:
    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, help="output folder: report.md and figures/*.png (with --evidence: "
                        "one PNG per window)")
    parser.add_argument("--evidence", metavar="FILE.mcap",
                        help="draw each step window of a monitor's evidence file instead: the recorded jack and spool "
                             "against the fitted response, the residuals with the band the novelty test allows, and "
                             "the health and prognosis the node published")
    parser.add_argument("--namespace", metavar="NS", help="with --evidence: the actuator (default: the only one)")
    parser.add_argument("--model", help="model file (default: the shipped model)")
    parser.add_argument("--seeds", type=positive_int, help=f"noise seeds per Table III case (default {FULL.seeds}, "
                        f"{QUICK.seeds} with --quick)")
    parser.add_argument("--quick", action="store_true",
                        help=f"a small report in well under a minute (for tests): {QUICK.held_out_cases} held-out "
                             f"cases, {QUICK.seeds} seeds, {QUICK.compare_cases} compared windows, "
                             f"{QUICK.in_model_windows} in-model and {QUICK.robustness_windows} windows per change, "
                             f"{QUICK.runs} runs to failure without the ProgPy peer, {QUICK.tolerance_units} units at "
                             f"{len(QUICK.tolerance_scales)} tolerance scales")
    parser.add_argument("--tolerance-units", type=positive_int, metavar="N",
                        help=f"units per tolerance scale of the error_vs_tolerance figure (default "
                             f"{FULL.tolerance_units}, {QUICK.tolerance_units} with --quick); each costs about "
                             f"{COMMISSION_WINDOWS + 2} simulated and diagnosed windows per scale")
    parser.add_argument("--figures-only", nargs="*", metavar="NAME", choices=list(Report.FIGURES),
                        help="write only these figures (default all) and no report.md; names: "
                             + ", ".join(Report.FIGURES))
    args = parser.parse_args(argv)
    if args.evidence:
        return evidence_figures(args)
    if args.namespace is not None:
        parser.error("--namespace goes with --evidence")
    settings = QUICK if args.quick else FULL
    if args.seeds is not None:
        settings = Settings(**{**settings.__dict__, "seeds": args.seeds})
    if args.tolerance_units is not None:
        settings = Settings(**{**settings.__dict__, "tolerance_units": args.tolerance_units})
    try:
        plt = _pyplot()
    except ImportError:
        return fail(PROG, "the report needs matplotlib, which is not installed: pip install matplotlib")
    started = time.perf_counter()
    out_dir = Path(args.out)
    if out_dir.exists() and not out_dir.is_dir():
        return fail(PROG, f"--out {out_dir} is a file, not a folder")
    model_path = _model_path(args.model)
    try:
        diagnoser = Diagnoser.from_file(model_path)
    except (ModelFileError, OSError) as error:
        return fail(PROG, str(error))
    try:   # refuse an unwritable folder before the long work
        (out_dir / "figures").mkdir(parents=True, exist_ok=True)
        (out_dir / ".write-test").touch()
        (out_dir / ".write-test").unlink()
    except OSError as error:
        return fail(PROG, f"cannot write to {out_dir}: {error.strerror or error}")
    report = Report(diagnoser, model_path, settings)
    names = args.figures_only or list(Report.FIGURES)
    what = "figures" if args.figures_only is not None else "report"
    _log(f"{PROG}: model {diagnoser.model_id}, {'quick' if args.quick else 'full'} {what} into {out_dir}")
    figures = report.draw(plt, names, out_dir / "figures")
    data = [f"{name}.json" for name in figures if name in Report.FIGURE_JSON]
    written = f"{len(figures)} figures{' and ' + ', '.join(data) if data else ''} in {out_dir / 'figures'}"
    if args.figures_only is None:
        command = f"{PROG} " + " ".join(sys.argv[1:] if argv is None else argv)
        path = out_dir / "report.md"
        path.write_text(report.markdown(figures, out_dir, started, command), encoding="utf-8")
        written = f"{path} and {written}"
    print(f"{PROG}: wrote {written} in {time.perf_counter() - started:.0f} s (model {diagnoser.model_id})")
    return 0


def evidence_figures(args) -> int:
    """--evidence FILE.mcap --out DIR: a PNG per step window of the file."""
    from ehafdi_tools.evidence_report import draw_evidence
    from ehafdi_tools.recordings import RecordingError, open_recording

    started = time.perf_counter()
    try:
        plt = _pyplot()
    except ImportError:
        return fail(PROG, "the figures need matplotlib, which is not installed: pip install matplotlib")
    out_dir = Path(args.out)
    try:
        if open_recording(args.evidence, args.namespace).kind != "mcap":
            return fail(PROG, f"{args.evidence}: not an MCAP file (--evidence draws a monitor's evidence file)")
        diagnoser = Diagnoser.from_file(_model_path(args.model))
        out_dir.mkdir(parents=True, exist_ok=True)
        written = draw_evidence(plt, _save, args.evidence, out_dir, diagnoser, args.namespace)
    except (RecordingError, ModelFileError) as error:
        return fail(PROG, str(error))
    except OSError as error:
        return fail(PROG, f"cannot write to {out_dir}: {error.strerror or error}")
    print(f"{PROG}: wrote {len(written)} window figures of {args.evidence} to {out_dir} in "
          f"{time.perf_counter() - started:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
