"""ehafdi-eval --recording: CSV and MCAP recordings through the feature and monitor nodes' work.
A recording of ehafdi-simulate --record diagnosed back gives the diagnoses of --cases; the CSV is
streamed in bounded memory; an MCAP written as rosbag2 writes it gives what its CSV gives; every
refusal is one line naming the file and the reason, exit 2."""
import bz2
import gzip
import lzma
import tracemalloc

import numpy as np
import pytest

from ehafdi_sim.tools import simulate
from ehafdi_tools.evaluation import evaluate as evaluation
from ehafdi_tools.evaluation.recording import CUT_BY_START, ENDED, RECORDING_COLUMNS, RecordingMonitor
from ehafdi_tools.recordings import AlignedBlock, RecordingError, open_recording
from helpers.recordings import GeneratedCsv, csv_columns, read_rows, write_bag

CASE = ("7", "14")      # clogging, gain loss %: levels 1 and 2, well inside them


def record(path, *options):
    assert simulate.main(["--record", str(path), *options]) == 0
    return path


def diagnose(recording, out, *options):
    assert evaluation.main(["--recording", str(recording), "--out", str(out), *options]) == 0, options
    return read_rows(out)


def cases(tmp_path, rows, name="cases"):
    path = tmp_path / f"{name}.csv"
    path.write_text("clogging_pct,gain_loss_pct,noise_jack_um,noise_spool_um,seed\n" +
                    "".join(",".join(map(str, r)) + "\n" for r in rows))
    assert evaluation.main(["--cases", str(path), "--out", str(tmp_path / f"{name}.out.csv")]) == 0
    return read_rows(tmp_path / f"{name}.out.csv")


def floats(rows, column):
    return np.array([float(r[column]) for r in rows])


def test_a_simulated_recording_diagnosed_back_gives_the_cases_diagnoses(tmp_path, model, capsys):
    """Noise-free, every window of the run (up and down steps) is the --cases window of the same
    unit and faults: the same features and diagnosis. With noise, the same levels and magnitudes
    that agree within the uncertainty both state."""
    rec = record(tmp_path / "clean.csv", "--clogging-pct", CASE[0], "--gain-loss-pct", CASE[1], "--tests", "4")
    rows = diagnose(rec, tmp_path / "clean.out.csv")
    assert "ehafdi-eval: wrote 4 windows of" in capsys.readouterr().err
    assert list(rows[0]) == list(RECORDING_COLUMNS)
    assert floats(rows, "t_s") == pytest.approx([0.1, 0.6, 1.1, 1.6])
    (case,) = cases(tmp_path, [(*CASE, 0, 0, 0)])
    for row in rows:
        assert row["verdict"] == case["verdict"] == "diagnosed"
        for column in ("clogging_level", "gain_loss_level", "topology", "consistent", "commissioned"):
            assert row[column] == case[column], column
        for column in ("clogging_est_pct", "gain_loss_est_pct"):
            assert float(row[column]) == pytest.approx(float(case[column]), abs=1e-3), column
        for column in ("t_delay_ms", "t_rise_ms", "spool_sat_mm", "spool_speed_max_m_s"):
            assert float(row[column]) == pytest.approx(float(case[column]), rel=1e-3), column

    rec = record(tmp_path / "noisy.csv", "--clogging-pct", CASE[0], "--gain-loss-pct", CASE[1], "--tests", "8",
                 "--noise-jack-um", "10", "--noise-spool-um", "1", "--seed", "3")
    rows = diagnose(rec, tmp_path / "noisy.out.csv")
    by_cases = cases(tmp_path, [(*CASE, 10, 1, seed) for seed in range(8)], "noisy_cases")
    for results in (rows, by_cases):
        assert {(r["verdict"], r["clogging_level"], r["gain_loss_level"]) for r in results} == {("diagnosed", "1", "2")}
        for k, fault in enumerate(("clogging", "gain_loss")):
            error = (floats(results, f"{fault}_est_pct") - float(CASE[k])) / floats(results, f"{fault}_sigma_pct")
            assert np.all(np.abs(error) < 4.0), (fault, error)
    for fault in ("clogging", "gain_loss"):
        a, b = floats(rows, f"{fault}_est_pct"), floats(by_cases, f"{fault}_est_pct")
        sigma = np.median(floats(rows, f"{fault}_sigma_pct"))
        assert abs(a.mean() - b.mean()) < 3 * sigma * np.sqrt(2 / 8), fault
        assert np.median(floats(rows, f"{fault}_sigma_pct")) == pytest.approx(
            np.median(floats(by_cases, f"{fault}_sigma_pct")), rel=0.2)


def test_the_record_has_the_contract_columns_and_every_simulator_option(tmp_path, capsys):
    rec = record(tmp_path / "rec.csv", "--tests", "2", "--dropout-pct", "1", "--seed", "2",
                 "--set", "unit_seed=7", "--set", "supply_pressure_period_s=0.5")
    err = capsys.readouterr().err
    assert "wrote a recording of 2 step tests (11000 samples at 10000 Hz, 1.1 s; unit seed 7:" in err
    columns = csv_columns(rec)
    assert list(columns) == ["t_s", "command_m", "jack_m", "spool_m", "supply_pressure_pa"]
    assert np.all(np.diff(columns["t_s"]) == pytest.approx(1e-4))
    assert 0.002 < np.isnan(columns["jack_m"]).mean() < 0.03       # lost samples: empty fields
    readings = np.flatnonzero(np.isfinite(columns["supply_pressure_pa"]))
    assert readings.tolist() == [0, 5000, 10000] and set(columns["supply_pressure_pa"][readings]) == {21e6}
    command = columns["command_m"]
    steps = np.flatnonzero(np.isfinite(command[1:]) & (np.diff(command) != 0)) + 1
    assert steps.tolist() == [1000, 6000]          # the node's schedule: at 0.1 s, then every 0.5 s, up and down
    for bad, named in ((["--set", "no_such=1"], "no_such"), (["--set", "unit_seed=x"], "unit_seed"),
                       (["--set", "step_test_period_s=0"], "step tests"), (["--tests", "0"], "--tests")):
        assert simulate.main(["--record", str(tmp_path / "bad.csv"), *bad]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and named in err and "Traceback" not in err, err


def test_the_csv_reader_streams_in_bounded_memory():
    """60 s at 10 kHz (17 MB of text) made as it is read: the reader holds a few chunks at a time,
    and hands out blocks long before the stream ends."""
    stream = GeneratedCsv(60.0)
    recording = open_recording(stream, name="generated.csv")
    tracemalloc.start()
    try:
        first_seen, samples = None, 0
        for event in recording.events():
            if first_seen is None:
                first_seen = stream.produced
            samples += event.command_m.size
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert samples == 600_000 and stream.produced > 15e6
    assert first_seen < 0.05 * stream.produced
    assert peak < 12e6, peak


def test_windows_come_as_the_stream_goes(diagnoser):
    """The windows of a generated stream come out while it is still being read."""
    stream = GeneratedCsv(20.0, period_s=0.5)
    monitor = RecordingMonitor(diagnoser)
    produced = [stream.produced for _ in monitor.rows(open_recording(stream, name="steps.csv"))]
    assert len(produced) == 39                     # the steps at 0.5, 1.0 ... 19.5 s
    assert produced[0] < 0.25 * stream.produced


def test_a_window_cut_by_the_start_or_the_end_of_a_recording_is_not_diagnosed(tmp_path, diagnoser):
    rec = record(tmp_path / "rec.csv", "--tests", "2")
    lines = rec.read_text().splitlines(keepends=True)
    cut = tmp_path / "cut.csv"
    cut.write_text(lines[0] + "".join(lines[1 + 900:1 + 6100]))   # from 10 ms before the first step to 10 ms after the second
    rows = list(RecordingMonitor(diagnoser).rows(open_recording(cut)))
    assert [(r["verdict"], r["invalid_reason"]) for r in rows] == [("invalid", CUT_BY_START), ("invalid", ENDED)]


def test_a_supply_pressure_reading_is_what_the_fit_takes(tmp_path, model):
    """Recorded at 19 MPa, healthy: read with its readings the unit is healthy; read without
    (the nominal pressure assumed, unmeasured) it is not."""
    rec = record(tmp_path / "p19.csv", "--tests", "2", "--supply-pressure-mpa", "19")
    measured = diagnose(rec, tmp_path / "measured.csv")
    assert {r["clogging_level"] for r in measured} == {"0"}
    assert np.all(np.abs(floats(measured, "clogging_est_pct")) < 0.05)
    lines = rec.read_text().splitlines()
    plain = tmp_path / "unmeasured.csv"
    plain.write_text("\n".join(line.rsplit(",", 1)[0] for line in lines) + "\n")
    unmeasured = diagnose(plain, tmp_path / "unmeasured.out.csv")
    assert all(r["verdict"] != "diagnosed" or float(r["clogging_est_pct"]) > 2.0 for r in unmeasured)
    given = diagnose(plain, tmp_path / "given.out.csv", "--supply-pressure-mpa", "19")
    assert floats(given, "clogging_est_pct") == pytest.approx(floats(measured, "clogging_est_pct"), abs=1e-4)


@pytest.mark.parametrize("compress", [lzma.compress, gzip.compress, bz2.compress])
def test_recordings_in_the_format_of_another_tool_are_read_compressed(tmp_path, model, compress):
    """The format of the example recordings of other units (t_s to 0.1 ms, no pressure column,
    compressed), whatever the file is called."""
    rec = record(tmp_path / "rec.csv", "--tests", "2", "--clogging-pct", "11.5", "--gain-loss-pct", "6",
                 "--noise-jack-um", "10", "--noise-spool-um", "1")
    columns = csv_columns(rec)
    text = "t_s,command_m,jack_m,spool_m\n" + "".join(
        f"{t:.4f},{c:.9e},{j:.6e},{s:.6e}\n" for t, c, j, s in
        zip(columns["t_s"], columns["command_m"], columns["jack_m"], columns["spool_m"]))
    other = tmp_path / "other.csv.xz"
    other.write_bytes(compress(text.encode()))
    rows = diagnose(other, tmp_path / "other.out.csv", "--supply-pressure-mpa", "21")
    direct = diagnose(rec, tmp_path / "direct.out.csv")
    assert [r["clogging_level"] for r in rows] == [r["clogging_level"] for r in direct] == ["2", "2"]
    assert floats(rows, "clogging_est_pct") == pytest.approx(floats(direct, "clogging_est_pct"), abs=0.02)


def test_an_mcap_recording_as_rosbag2_writes_it_gives_what_its_csv_gives(tmp_path, model):
    """The node set's topics recorded to MCAP by mcap_ros2's own encoder (as `ros2 bag record -s
    mcap` does), the blocks arriving out of order and once twice: the aligner puts them right, and
    the windows and diagnoses are those of the CSV of the same samples."""
    rec = record(tmp_path / "rec.csv", "--tests", "3", "--clogging-pct", CASE[0], "--gain-loss-pct", CASE[1],
                 "--noise-jack-um", "10", "--noise-spool-um", "1")
    columns = csv_columns(rec)
    blocks = int(np.ceil(columns["t_s"].size / 100))
    order = list(range(blocks))
    order[10], order[11] = order[11], order[10]
    order.insert(20, 19)
    write_bag(tmp_path / "rec.mcap", "left_aileron", columns, order=order)
    from_csv = diagnose(rec, tmp_path / "csv.out.csv")
    from_mcap = diagnose(tmp_path / "rec.mcap", tmp_path / "mcap.out.csv")
    assert len(from_mcap) == len(from_csv) == 3
    t0 = 1_700_000_000.0
    for a, b in zip(from_csv, from_mcap):
        assert float(b["t_s"]) - t0 == pytest.approx(float(a["t_s"]), abs=1e-6)
        for column in RECORDING_COLUMNS[1:]:
            if column != "diagnose_ms":
                assert a[column] == b[column], column


def test_refusals_exit_2_with_one_line_naming_the_file_and_the_reason(tmp_path, model, capsys):
    good = "t_s,command_m,jack_m,spool_m\n" + "".join(f"{k / 1e4:.4f},0,0,0\n" for k in range(100))
    mcap = tmp_path / "bag.mcap"
    write_bag(mcap, "eha", {"t_s": np.arange(300) / 1e4, "command_m": np.zeros(300), "jack_m": np.zeros(300),
                            "spool_m": np.zeros(300)})
    two = tmp_path / "two.mcap"
    from ehafdi_tools.recordings import SAMPLE_BLOCK
    block = {"header": {"stamp": {"sec": 1, "nanosec": 0}, "frame_id": ""}, "first_sample_index": 0,
             "sample_period_s": 1e-4, "values_m": [0.0]}
    write_bag(two, "eha", {"t_s": np.arange(300) / 1e4, "command_m": np.zeros(300), "jack_m": np.zeros(300),
                           "spool_m": np.zeros(300)},
              extra_topics=[(f"/rudder/{name}", SAMPLE_BLOCK, block)
                            for name in ("commanded_position", "jack_position", "spool_position")])
    files = {
        "missing.csv": ("t_s,command_m,jack_m\n0,0,0\n", "missing column spool_m"),
        "jump.csv": (good + "0.0105,0,0,0\n", "non-uniform clock at row 102: t_s goes from 0.0099 to 0.0105"),
        "twice.csv": (good + "0.0099,0,0,0\n", "non-uniform clock at row 102"),
        "timeless.csv": (good + ",0,0,0\n", "row 102 has no time"),
        "words.csv": (good + "0.0100,zero,0,0\n", "not a recording from about row"),
        "binary.csv": (b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe", "not a recording"),
        "empty.csv": ("", "not a recording"),
        "header.csv": ("t_s,command_m,jack_m,spool_m\n", "a header and no samples"),
        "one.csv": ("t_s,command_m,jack_m,spool_m\n0,0,0,0\n", "fewer than two samples"),
        "cut.mcap": (mcap.read_bytes()[:2000], "not a recording"),
    }
    for name, (content, _) in files.items():
        path = tmp_path / name
        path.write_bytes(content if isinstance(content, bytes) else content.encode())
    checks = [([str(tmp_path / name)], reason, name) for name, (_, reason) in files.items()]
    checks += [([str(mcap), "--namespace", "rudder"], "unknown topic /rudder/commanded_position", "bag.mcap"),
               ([str(two)], "the sensor topics of 2 actuators (eha, rudder): choose one with --namespace", "two.mcap"),
               ([str(tmp_path / "nowhere.csv")], "no such file", "nowhere.csv"),
               ([str(tmp_path / "jump.csv"), "--namespace", "eha"], "--namespace applies to MCAP", "jump.csv")]
    for argv, reason, name in checks:
        assert evaluation.main(["--recording", *argv, "--out", str(tmp_path / "out.csv")]) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err, err
        line = err.rsplit("\r", 1)[-1]           # after a progress bar that cleared itself
        assert line.startswith(f"ehafdi-eval: {tmp_path / name}") and reason in line, (err, reason)
    healthy = tmp_path / "healthy.csv"
    healthy.write_text(good)
    assert evaluation.main(["--recording", str(tmp_path / "jump.csv"), "--commission-from", str(healthy),
                            "--out", str(tmp_path / "out.csv")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{healthy}: the unit could not be commissioned on it" in err
    for argv in (["--recording", str(healthy)], ["--cases", str(healthy), "--namespace", "x", "--out", "o.csv"]):
        with pytest.raises(SystemExit) as stop:
            evaluation.main(argv)
        assert stop.value.code == 2 and capsys.readouterr().err.count("\n") == 1


def test_a_recording_yields_aligned_blocks_of_its_rows(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text("jack_m,t_s,spool_m,command_m,note\n" + "".join(f"{k},{k / 5000:.4f},,{k % 2},x\n"
                                                                     for k in range(50_001)))
    recording = open_recording(path)
    events = list(recording.events())
    assert all(isinstance(e, AlignedBlock) for e in events)
    assert recording.sample_period_s == 2e-4 and [e.first_sample_index for e in events][:3] == [0, 20_000, 40_000]
    jack = np.concatenate([e.jack_m for e in events])
    assert jack.tolist() == list(range(50_001)) and np.isnan(np.concatenate([e.spool_m for e in events])).all()
    with pytest.raises(RecordingError, match="r.csv: non-uniform clock"):
        path.write_text("t_s,command_m,jack_m,spool_m\n0,0,0,0\n0.0001,0,0,0\n0.00021,0,0,0\n0.0003,0,0,0\n"
                        "0.0005,0,0,0\n")
        list(open_recording(path).events())


def test_a_recording_of_ordinary_operation_flies_the_command_profile(tmp_path, capsys):
    """--step-test-period-s 0 --seconds S with a command profile: S seconds of that command alone,
    the same file for the same seed; the closing line says what was flown."""
    options = ["--step-test-period-s", "0", "--seconds", "2", "--set", "command_profile=random",
               "--set", "command_band_hz=0.2,10", "--noise-jack-um", "10", "--noise-spool-um", "1", "--seed", "3"]
    first = record(tmp_path / "a.csv", *options)
    said = capsys.readouterr().err
    assert "0 step tests, command random 0.2-10 Hz at 2 mm" in said and "20000 samples" in said
    record(tmp_path / "b.csv", *options)
    assert first.read_bytes() == (tmp_path / "b.csv").read_bytes()
    command = csv_columns(first)["command_m"]
    assert command.size == 20_000 and np.std(command) > 3e-4
    assert np.max(np.abs(np.diff(command))) < 5e-5        # no step: a band-limited command
    assert simulate.main(["--record", str(tmp_path / "c.csv"), "--step-test-period-s", "0"]) == 2
    assert "needs --seconds" in capsys.readouterr().err
