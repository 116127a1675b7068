"""The diagnosis of windows of ordinary operation: the fit flies the window's own command, is right
within its sigma on a unit it knows, withholds what a window cannot tell, says 'unknown' where the
model does not fit, and learns a commissioned unit's operational baseline from healthy windows."""

import math

import numpy as np
import pytest

from ehafdi_monitor.core.diagnosis.commissioning import CommissioningError, operational_baseline, operational_evidence
from ehafdi_monitor.core.diagnosis.diagnoser import Diagnoser, OperationalTraces
from ehafdi_monitor.core.diagnosis.information import GATE_SIGMA_PCT
from ehafdi_monitor.core.diagnosis.unit import INDEX, PARAMETERS, UnitModel
from ehafdi_monitor.core.windows.operational import operational_windows
from ehafdi_sim.core.simulator import ActuatorStream, SimulatorConfig
from ehafdi_tools.evaluation.cases import commission_units
from ehafdi_tools.evaluation.population import draw_population

PAPER_NOISE = dict(noise_jack_sigma_m=10e-6, noise_spool_sigma_m=1e-6)
PRESETS = {"active": [0.2, 10.0], "gentle": [0.2, 3.0]}


@pytest.fixture(scope="module")
def diagnoser():
    return Diagnoser.from_file()


def flown(preset: str | None, seconds: float, seed: int, clogging_pct=0.0, gain_loss_pct=0.0, **changes):
    """The operational windows (1 s) of a unit flying a preset (None: holding its position)."""
    values = dict(clogging_pct=clogging_pct, gain_loss_pct=gain_loss_pct, seed=seed, step_test_period_s=0.0,
                  **PAPER_NOISE, **changes)
    if preset:
        values.update(command_profile="random", command_band_hz=PRESETS[preset], command_rms_mm=2.0)
    config = SimulatorConfig.from_values(values)
    rate = float(config["sensor_rate_hz"])
    block = ActuatorStream(config).next_block(int(seconds * rate) + 1)
    windows = operational_windows(np.arange(block.command_m.size) / rate, block.command_m, block.jack_m,
                                  block.spool_m, window_s=1.0)
    return [OperationalTraces.of_window(w) for w in windows[1:]]      # the first starts from rest


def known_unit(**log_factors) -> UnitModel:
    """A unit the monitor knows exactly: commissioned, nothing uncertain."""
    mean = np.zeros(len(PARAMETERS))
    mean[INDEX["intra_sample"]] = 1.0
    for name, value in log_factors.items():
        mean[INDEX[name]] = value
    return UnitModel("known", mean, np.zeros((len(PARAMETERS),) * 2), commissioned=True)


def test_an_active_command_gives_both_faults_within_their_sigma(diagnoser):
    unit = known_unit()
    z = []
    for traces in flown("active", 4.0, 31, 12.0, 8.0):
        d = diagnoser.diagnose_operational(traces, unit=unit, damage_since=(0.12, 0.08))
        assert d.window_kind == "operational" and d.verdict == "diagnosed", d.reason
        assert d.gain_loss is not None and d.gain_loss.sigma_pct < 0.02
        z.append((d.gain_loss.magnitude_pct - 8.0) / d.gain_loss.sigma_pct)
        if d.clogging is not None:
            assert d.bound_sigma_pct["clogging"] <= GATE_SIGMA_PCT
            z.append((d.clogging.magnitude_pct - 12.0) / d.clogging.sigma_pct)
            assert d.clogging.level == 2
        assert d.gain_loss.level == 1
    assert len(z) >= 4 and np.max(np.abs(z)) < 3.5


def test_a_gentle_command_withholds_clogging_where_it_cannot_tell_it(diagnoser):
    unit = known_unit()
    kinds = set()
    for traces in flown("gentle", 6.0, 32, 10.0, 10.0):
        d = diagnoser.diagnose_operational(traces, unit=unit, damage_since=(0.10, 0.10))
        for fault in ("clogging", "gain_loss"):
            told = d.bound_sigma_pct[fault] <= GATE_SIGMA_PCT
            assert (getattr(d, fault) is not None) == told and (fault in d.withheld) == (not told)
            if not told:
                assert "tells too little" in d.withheld[fault] or "tells nothing" in d.withheld[fault]
        kinds.add(tuple(sorted(d.withheld)))
        if d.gain_loss is not None:
            assert abs(d.gain_loss.magnitude_pct - 10.0) < 4 * d.gain_loss.sigma_pct
    assert ("clogging",) in kinds       # a gentle window tells gain loss and withholds clogging


def test_a_held_position_gives_no_diagnosis(diagnoser):
    for traces in flown(None, 3.0, 33, 15.0, 15.0):
        d = diagnoser.diagnose_operational(traces, unit=known_unit())
        assert d.verdict == "withheld" and d.clogging is None and d.gain_loss is None and not d.named
        assert set(d.withheld) == {"clogging", "gain_loss"} and math.isinf(d.bound_sigma_pct["clogging"])


def test_a_window_the_model_does_not_fit_is_unknown_or_names_the_third_fault(diagnoser):
    """A spool transducer that reads 3 % high is no damage of this model: never a named first-stage level."""
    for traces in flown("active", 3.0, 34, 0.0, 0.0):
        bent = traces._replace(spool_m=1.03 * traces.spool_m + 2e-6)
        d = diagnoser.diagnose_operational(bent, unit=known_unit())
        assert d.verdict == "unknown" and "residual" in d.reason


def test_bad_samples_are_refused_with_a_reason(diagnoser):
    traces = flown("active", 2.0, 35)[0]
    lost = traces._replace(jack_m=np.where(np.arange(traces.jack_m.size) == 99, np.nan, traces.jack_m))
    assert diagnoser.diagnose_operational(lost).verdict == "invalid"
    short = traces._replace(spool_m=traces.spool_m[:-1])
    assert "differ" in diagnoser.diagnose_operational(short).reason


def test_healthy_operational_windows_refine_a_commissioned_baseline(diagnoser):
    """A unit within tolerance, commissioned on 20 step tests: its gain-loss sigma in operation is
    set by what the steps tell of its loop gain; 10 s of healthy operation refine it, and the
    damage read afterwards is right within the refined sigma."""
    cases = draw_population(1, 36)
    (unit,) = commission_units(cases, diagnoser, 20)
    changes = {name: float(cases[name][0]) for name in ("flow_gain_factor", "feedback_wire_factor",
                                                        "amplifier_gain_factor", "leakage_factor", "friction_factor")}
    healthy = [diagnoser.diagnose_operational(t, unit=unit) for t in flown("active", 11.0, 37, **changes)]
    refined = operational_baseline(unit, [operational_evidence(d) for d in healthy])
    assert refined.operational_windows == sum(d.verdict == "diagnosed" for d in healthy) >= 8
    np.testing.assert_array_equal(refined.mean, unit.mean)        # step windows keep the step baseline
    before, after = [], []
    for traces in flown("active", 4.0, 38, 6.0, 18.0, **changes):
        before.append(diagnoser.diagnose_operational(traces, unit=unit, damage_since=(0.06, 0.18)).gain_loss)
        after.append(diagnoser.diagnose_operational(traces, unit=refined, damage_since=(0.06, 0.18)).gain_loss)
    assert np.median([f.sigma_pct for f in after]) < 0.3 * np.median([f.sigma_pct for f in before])
    assert all(abs(f.magnitude_pct - 18.0) < 4 * f.sigma_pct and f.level == 3 for f in after)
    restored = UnitModel.from_dict(refined.to_dict())
    np.testing.assert_allclose(restored.operational_mean, refined.operational_mean)
    with pytest.raises(CommissioningError, match="5 or more"):
        operational_baseline(unit, [operational_evidence(d) for d in healthy[:3]])


def test_the_third_fault_and_what_the_model_lacks_in_flight(diagnoser):
    """A main-stage flow-gain loss of 10 % is named as the third fault, the two faults still right;
    a worn piston seal (leakage x1000), which the model lacks, is 'unknown', never a named level."""
    unit = known_unit()
    for traces in flown("active", 3.0, 39, 8.0, 6.0, flow_gain_factor=0.9):
        d = diagnoser.diagnose_operational(traces, unit=unit, damage_since=(0.08, 0.06))
        assert d.verdict == "diagnosed", d.reason
        assert abs(d.flow_gain_loss.magnitude_pct - 10.0) < 0.5 and d.gain_loss.level == 1
    for traces in flown("active", 3.0, 40, 8.0, 6.0, leakage_factor=1000.0):
        d = diagnoser.diagnose_operational(traces, unit=unit, damage_since=(0.08, 0.06))
        assert d.verdict == "unknown" and not d.named and "jack" in d.reason


def test_the_coarse_sensitivities_and_a_halved_step_move_nothing_the_monitor_can_see(diagnoser, monkeypatch):
    """The fit's iterations and sensitivities run on a grid twice the model's step, its last step on
    the model's own: against sensitivities on the model's grid, and against a model of half the
    step, the estimates move by a few hundredths of their sigma and the sigmas by a few per cent."""
    import dataclasses

    from ehafdi_monitor.core.diagnosis import information

    unit = known_unit()
    params, _ = diagnoser.physics_at(None)
    windows = flown("active", 3.0, 41, 12.0, 8.0) + flown("gentle", 3.0, 42, 12.0, 8.0)

    def fits():
        out = []
        for t in windows:
            d = diagnoser.diagnose_operational(t, unit=unit, damage_since=(0.12, 0.08))
            fit = d.details["fit"]
            out.append((fit.clogging, fit.gain_loss, *fit.sigma, d.bound_sigma_pct["clogging"],
                        d.bound_sigma_pct["gain_loss"]))
        return np.array(out)

    coarse = fits()
    with monkeypatch.context() as patch:
        patch.setattr(information, "SENSITIVITY_GRID", 1.0)
        fine = fits()
    patch_params = dataclasses.replace(params, time_step_s=params.time_step_s / 2)
    monkeypatch.setattr(diagnoser, "physics_at", lambda pressure=None: (patch_params, ""))
    halved = fits()
    for other, shift, width in ((fine, 0.02, 0.02), (halved, 0.05, 0.05)):
        moved = np.abs(coarse[:, :2] - other[:, :2]) / other[:, 2:4]
        print(f"estimates moved by at most {np.max(moved):.4f} sigma; sigmas and bounds by "
              f"{np.max(np.abs(coarse[:, 2:] / other[:, 2:] - 1.0)):.4f}")
        assert np.max(moved) < shift, moved
        assert np.max(np.abs(coarse[:, 2:] / other[:, 2:] - 1.0)) < width


# a unit within its tolerances (flow gain -1.6, wire +1.0, amplifier gain -1.7, leakage -0.9 and
# friction -0.5 of their sigmas), whose deviations the fit holds at the table's mean
WITHIN_TOLERANCE = dict(flow_gain_factor=0.9524, feedback_wire_factor=1.0199, amplifier_gain_factor=0.9835,
                        leakage_factor=0.7619, friction_factor=0.9509)


def test_before_commissioning_a_unit_within_tolerance_is_diagnosed_in_flight(diagnoser):
    """Against the tolerance table, the held unknowns are fitted within it for the novelty test: the
    unit's windows are diagnosed, their intervals hold its health, and what the deviations leave
    unfitted was well above the threshold (the test judges them, it does not ignore the residual);
    a worn piston seal is still 'unknown'."""
    unfitted, z, held = [], [], []
    for traces in flown("active", 5.0, 43, **WITHIN_TOLERANCE):
        d = diagnoser.diagnose_operational(traces)
        assert not d.commissioned and d.verdict == "diagnosed", d.reason
        fit = d.details["fit"]
        held.append(d.details["held_fitted"])
        unfitted.append(max(float(np.mean(fit.spool_residual_m ** 2)) / d.spool_noise_m ** 2,
                            float(np.mean(fit.jack_flow_residual_m ** 2)) / d.jack_noise_m ** 2))
        z += [f.magnitude_pct / f.sigma_pct for f in (d.clogging, d.gain_loss) if f is not None]
    assert np.max(np.abs(z)) < 3.0, z
    assert np.median(unfitted) > diagnoser.novelty_threshold, unfitted
    assert held == [u > diagnoser.novelty_threshold for u in unfitted]    # judged at the mean where it fits there
    for traces in flown("active", 2.0, 44, leakage_factor=1000.0, **{k: v for k, v in WITHIN_TOLERANCE.items()
                                                                     if k != "leakage_factor"}):
        d = diagnoser.diagnose_operational(traces)
        assert d.verdict == "unknown" and not d.named and "jack" in d.reason
