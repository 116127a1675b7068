"""ehafdi-eval --recording of ordinary operation: operational windows diagnosed against a unit
commissioned on step tests or on healthy operation alone, a withheld fault an empty level and
magnitude with its bound sigma, a held position 'withheld' rows, and step recordings unchanged."""
import numpy as np

from ehafdi_sim.tools import simulate
from ehafdi_tools.evaluation import evaluate as evaluation
from helpers.recordings import read_rows

UNIT = ["--flow-gain-factor", "1.02", "--feedback-wire-factor", "0.987", "--amplifier-gain-factor", "1.005",
        "--leakage-factor", "1.2", "--friction-factor", "0.95", "--noise-jack-um", "10", "--noise-spool-um", "1"]


def record(path, preset, seconds, *options):
    band = {"active": "0.2,10", "gentle": "0.2,3"}[preset] if preset else None
    profile = ["--set", "command_profile=random", "--set", f"command_band_hz={band}"] if band else []
    assert simulate.main(["--record", str(path), "--step-test-period-s", "0", "--seconds", str(seconds), *profile,
                          *UNIT, *options]) == 0
    return path


def diagnose(recording, out, *options):
    assert evaluation.main(["--recording", str(recording), "--out", str(out), *options]) == 0, options
    return read_rows(out)


def test_operational_recordings_are_diagnosed_against_a_unit_commissioned_on_operation(tmp_path, capsys):
    healthy = record(tmp_path / "healthy.csv", "active", 24, "--seed", "11")
    worn = record(tmp_path / "worn.csv", "active", 6, "--seed", "12", "--clogging-pct", "8", "--gain-loss-pct", "12")
    rows = diagnose(worn, tmp_path / "worn.out.csv", "--commission-from", str(healthy))
    assert "refined by 40 operational windows" in capsys.readouterr().err
    assert len(rows) == 5 and all(r["window_kind"] == "operational" and r["verdict"] == "diagnosed" for r in rows)
    for r in rows:
        assert r["gain_loss_level"] == "2" and abs(float(r["gain_loss_est_pct"]) - 12) < 4 * float(r["gain_loss_sigma_pct"])
        assert float(r["gain_loss_bound_sigma_pct"]) <= 0.25
        if float(r["clogging_bound_sigma_pct"]) <= 0.25:
            assert r["clogging_level"] == "1"
        else:                                   # withheld: empty level and magnitude, its bound given
            assert r["clogging_level"] == r["clogging_est_pct"] == ""


def test_gentle_operation_withholds_clogging_and_a_held_position_is_withheld(tmp_path):
    gentle = record(tmp_path / "gentle.csv", "gentle", 5, "--seed", "13", "--gain-loss-pct", "6")
    rows = diagnose(gentle, tmp_path / "gentle.out.csv")       # not commissioned: against its tolerances
    told = [r for r in rows if r["gain_loss_est_pct"]]
    assert told and all(r["window_kind"] == "operational" for r in rows)
    withheld = [r for r in rows if r["clogging_est_pct"] == ""]
    assert withheld and all(float(r["clogging_bound_sigma_pct"]) > 0.25 for r in withheld)
    held = record(tmp_path / "held.csv", None, 3, "--seed", "14")
    rows = diagnose(held, tmp_path / "held.out.csv")
    assert [r["verdict"] for r in rows] == ["withheld"] * 2
    assert all("tells nothing" in r["invalid_reason"] and r["gain_loss_level"] == "" for r in rows)
    assert np.isinf(float(rows[0]["clogging_bound_sigma_pct"]))
    steps_only = diagnose(gentle, tmp_path / "steps_only.csv", "--operational-window-s", "0")
    assert steps_only == []
