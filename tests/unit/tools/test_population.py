"""ehafdi-population: units drawn from the tolerance table as ehafdi-eval cases, and the figures of
their results."""
import csv

import numpy as np
import pytest

from ehafdi_physics.tolerances import ToleranceTable
from ehafdi_tools.evaluation.cases import read_cases
from ehafdi_tools.evaluation.population import draw_population, main, summarise


def test_a_population_is_its_seed_and_each_unit_its_own_draw():
    a, b = draw_population(20, 5), draw_population(20, 5)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not np.array_equal(a["seed"], draw_population(20, 6)["seed"])
    table = ToleranceTable.load()
    for i in (0, 7):
        assert {k: a[k][i] for k in table.tolerances} == pytest.approx(table.draw(int(a["seed"][i])))
    assert a["clogging_pct"].min() >= 0 and a["clogging_pct"].max() <= 25 and a["clogging_pct"].std() > 3


def test_healthy_nominal_and_extra_columns():
    cases = draw_population(10, 1, faulted=False, scale=0.0, extra={"adc_bits": 16})
    assert not cases["clogging_pct"].any() and not cases["gain_loss_pct"].any()
    assert all(np.all(cases[k] == 1.0) for k in ToleranceTable.load().tolerances)
    assert np.all(cases["adc_bits"] == 16)


def test_the_summary_counts_what_each_window_says():
    cases = {"clogging_pct": np.array([4.0, 12.0, 6.0]), "gain_loss_pct": np.array([0.0, 7.0, 1.0])}

    def row(verdict, c, g, c_level, g_level, half=0.5):
        return {"verdict": verdict, "commissioned": "1",
                "clogging_est_pct": c, "clogging_sigma_pct": 0.1, "clogging_ci95_low_pct": c - half,
                "clogging_ci95_high_pct": c + half, "clogging_level": c_level,
                "gain_loss_est_pct": g, "gain_loss_sigma_pct": 0.01, "gain_loss_ci95_low_pct": g - half,
                "gain_loss_ci95_high_pct": g + half, "gain_loss_level": g_level}

    unknown = {key: "" for key in row("unknown", 0.0, 0.0, 0, 0)}
    unknown.update(verdict="unknown", commissioned="1")
    results = [row("diagnosed", 4.3, 0.0, 0, 0), row("diagnosed", 11.0, 7.0, 2, 1, half=0.2), unknown]
    s = summarise(cases, results)
    assert s["diagnosed_pct"] == pytest.approx(200 / 3) and s["unknown_pct"] == pytest.approx(100 / 3)
    assert s["clogging_rms_pp"] == pytest.approx(np.sqrt((0.3 ** 2 + 1.0 ** 2) / 2))
    assert s["clogging_coverage_pct"] == 50.0 and s["gain_loss_coverage_pct"] == 100.0
    assert s["clogging_levels_right_pct"] == 100.0 and s["gain_loss_levels_right_pct"] == 100.0
    assert s["wrong_named_pct"] == 0.0 and s["not_ok_pct"] == pytest.approx(200 / 3)   # unknown, and level 2
    results[1]["clogging_level"] = 3
    assert summarise(cases, results)["wrong_named_pct"] == pytest.approx(100 / 3)


def test_the_command_line(tmp_path, capsys):
    out = tmp_path / "units.csv"
    assert main(["draw", "--units", "4", "--seed", "3", "--set", "sensor_bandwidth_hz=1000", "--out", str(out)]) == 0
    cases = read_cases(out)
    assert cases["seed"].size == 4 and np.all(cases["sensor_bandwidth_hz"] == 1000.0)
    assert "wrote 4 units to" in capsys.readouterr().err
    with pytest.raises(SystemExit) as refused:
        main(["draw", "--units", "4", "--seed", "3", "--top-pct", "80", "--out", str(out)])
    assert refused.value.code == 2
    assert main(["draw", "--units", "4", "--seed", "3", "--set", "colour=3", "--out", str(out)]) == 2
    assert "--set wants NAME=VALUE" in capsys.readouterr().err
    results = tmp_path / "results.csv"
    with open(results, "w", newline="") as f:
        writer = csv.DictWriter(f, ["verdict"])
        writer.writeheader()
        writer.writerow({"verdict": "invalid"})
    assert main(["summary", "--cases", str(out), "--results", str(results)]) == 2
    assert "has 1 rows" in capsys.readouterr().err


def test_the_plant_options_are_set_by_name_and_read_back(tmp_path, capsys):
    """--set valve_law=orifice and stribeck=on write the option as a user reads it; the cases
    reader takes them back as the numbers of its columns; a wrong name is one line and status 2."""
    out = tmp_path / "units.csv"
    assert main(["draw", "--units", "3", "--seed", "4", "--set", "valve_law=orifice", "--set", "stribeck=on",
                 "--set", "bulk_modulus_mpa=1200", "--out", str(out)]) == 0
    with open(out) as f:
        rows = list(csv.DictReader(f))
    assert {(r["valve_law"], r["stribeck"], r["bulk_modulus_mpa"]) for r in rows} == {("orifice", "1", "1200")}
    cases = read_cases(out)
    assert np.all(cases["valve_law"] == 1.0) and np.all(cases["stribeck"] == 1.0)
    capsys.readouterr()
    assert main(["draw", "--units", "3", "--seed", "4", "--set", "valve_law=turbulent", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "valve_law must be linear or orifice" in err[0], err
