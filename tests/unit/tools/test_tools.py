"""The console tools end to end: ehafdi-simulate, ehafdi-train (quick), ehafdi-bench (ehafdi-eval has
test_evaluation.py)."""

import csv
import json

import numpy as np
import pytest

from ehafdi_monitor.core.diagnosis.diagnoser import Diagnoser
from ehafdi_sim.tools import simulate as cli
from ehafdi_tools import bench
from ehafdi_tools.training import train as training


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_simulate_writes_one_step_test(tmp_path):
    out = tmp_path / "run.csv"
    assert cli.main(["--clogging-pct", "7", "--gain-loss-pct", "14", "--noise-jack-um", "10",
                     "--noise-spool-um", "1", "--seed", "3", "--out", str(out)]) == 0
    rows = read_csv(out)
    assert list(rows[0]) == ["t_s", "command_m", "jack_m", "spool_m"]
    t = np.array([float(r["t_s"]) for r in rows])
    assert len(rows) == 2001 and t[0] == 0.0 and t[-1] == pytest.approx(0.2)
    assert np.allclose(np.diff(t), 1e-4)
    jack = np.array([float(r["jack_m"]) for r in rows])
    assert abs(jack[-200:].mean() - 0.01) < 2e-5       # reached the commanded 0.01 m
    assert 5e-6 < np.std(jack[-200:]) < 2e-5            # with the 10 um sensor noise
    assert cli.main(["--clogging-pct", "70", "--out", str(out)]) == 0   # 0.7 is a valid damage
    assert cli.main(["--clogging-pct", "120", "--out", str(out)]) == 2


def test_train_quick_writes_a_loadable_model(tmp_path):
    out = tmp_path / "model.pt"
    assert training.main(["--quick", "--max-epochs", "15", "--out", str(out)]) == 0
    diagnoser = Diagnoser.from_file(out)
    report = json.loads(out.with_suffix(".report.json").read_text())
    assert report["model_id"] == diagnoser.model_id
    assert set(report["training_report"]["nets"]) == {f"NN{i}" for i in range(1, 8)}
    assert report["dataset"]["dropped_invalid_rows"] == 0
    assert diagnoser.paper_verdict(diagnoser.nominal).topology in ("none", "single", "combined")


def test_bench_simulation_section_reports_ratios():
    figures = bench.bench_simulation(batch_size=200, real_time_s=0.2)
    assert figures["one_actuator_real_time_factor"] > 1
    assert figures["batch_speedup_vs_baseline"] > 1
    ratio = figures["one_actuator_plant_options_on_real_time_factor"] / figures["one_actuator_real_time_factor"]
    assert figures["plant_options_on_vs_off"] == pytest.approx(ratio, abs=2e-3) and 0 < ratio < 1


def test_bench_fleet_ratios_divide_by_one_actuator_in_a_process_per_node():
    fleet = {"simulator": 2.0, "feature_and_monitor": 2.4, "feature_and_monitor_own_computer": 1.8}
    per_node = {"simulator": 5.0, "feature": 4.8, "monitor": 1.2}
    assert bench.ratios_to_one_process_per_node(fleet, per_node) == {
        "simulator": 0.4, "feature_and_monitor": 0.4, "feature_and_monitor_own_computer": 0.3}


def test_bench_fleet_histories_resume_as_a_monitor_in_service(tmp_path):
    from ehafdi_monitor.core.prognosis.tracker import HealthTracker

    document = bench.fleet_document(3, 0.05)
    bench.preload_histories(document, tmp_path, rows=450)
    for name, actuator in document["actuators"].items():
        tracker = HealthTracker.for_actuator(name, tmp_path)
        assert tracker.resumed == 450
        prognosis = tracker.prognoser.prognosis()
        for fault in ("clogging", "gain_loss"):
            p = prognosis[fault]
            assert p.diagnoses_used == tracker.config.window     # a full window, one segment
            # the stored magnitudes are clipped at 0 % like a diagnosis's: at 0 % their scatter is
            # below the stated sigma, so a lone tail point may be held as an outlier
            assert p.segment == 0 and p.outliers <= 1
            assert abs(p.damage_pct - actuator["simulator_node"][f"{fault}_pct"]) < 5 * p.damage_sigma_pct + 0.01


def test_bench_sensor_replay_loops_from_rest_to_rest():
    """The monitoring computer's replayed input: each actuator's loop holds whole up-and-down
    pairs of step tests in whole blocks and ends at rest where it began, so its seam is no step."""
    document = bench.fleet_document(8, 0.05)
    replay = bench.SensorReplay(document, loop_s=2.0)
    lengths = set()
    for name, (command, jack, spool) in replay.signals.items():
        assert command.size % replay.block_n == 0
        changes = np.flatnonzero(np.diff(command))
        assert changes.size == 4 and command[0] == command[-1] == 0.0, name    # two pairs
        assert changes[0] >= 0.1 * replay.rate_hz - 1                        # rest before the first step
        assert command.size - changes[-1] > 0.3 * replay.rate_hz             # and after the last
        for signal, noise in ((jack, 10e-6), (spool, 1e-6)):
            assert abs(signal[-500:].mean() - signal[:500].mean()) < noise, name
        lengths.add(command.size)
    assert len(lengths) > 1          # the actuators' tests spread over the period, as in the fleet


def test_the_bench_fleet_has_the_shipped_fleet_file_s_blocks():
    """The bench measures the deployment config/fleet.yaml ships: its sensor blocks."""
    from pathlib import Path

    from ehafdi_bringup.fleet_file import load_fleet_file

    shipped = Path(__file__).resolve().parents[3] / "ehafdi_bringup" / "config" / "fleet.yaml"
    defaults = load_fleet_file(str(shipped)).actuators[0]
    document = bench.fleet_document(2, bench.FLEET_BLOCK_S)["defaults"]
    assert defaults.of("simulator_node")["block_period_s"] == document["simulator_node"]["block_period_s"]
