"""ehafdi-report --quick end to end: every figure is a real PNG with something drawn on it,
report.md embeds each one, the paper's tables have the paper's rows, and the held-out, comparison,
robustness, tolerance and prognostics sections hold their tables with the expected rows and
numbers; the error_vs_tolerance figure on a tiny population, and its data. Bad arguments exit 2
with one line. No ROS process; matplotlib is needed."""
import contextlib
import io
import json
import re
import struct
import sys

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from PIL import Image  # noqa: E402  (Pillow comes with matplotlib)

from ehafdi_monitor.core.diagnosis.diagnoser import Diagnoser
from ehafdi_tools import report
from ehafdi_tools.evaluation import identifiability, robustness, tolerance_sweep
from ehafdi_tools.evaluation.compare import COMPARED
from ehafdi_tools.prognostics.runs import METRICS_SHOWN

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PAPER_TABLES = {"### Table I:": (8, 12), "### Table II:": (16, 12), "### Table III:": (16, 13)}
NUMBER = r"-?\d+(\.\d+)?(e-?\d+)?"
PAIR = re.compile(rf"{NUMBER} / {NUMBER}")
PERCENT = re.compile(r"(\d+\.\d) %")


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        status = report.main(["--out", str(out), "--quick"])
    assert status == 0, stderr.getvalue()[-2000:]
    return {"dir": out, "md": (out / "report.md").read_text(encoding="utf-8"), "stdout": stdout.getvalue(),
            "stderr": stderr.getvalue()}


def png_size(path):
    """(width, height) from the IHDR chunk; asserts the file is a complete PNG."""
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, f"{path.name}: not a PNG"
    assert data[12:16] == b"IHDR" and data.endswith(b"IEND\xaeB`\x82"), f"{path.name}: truncated PNG"
    return struct.unpack(">II", data[16:24])


def section(markdown, heading):
    """The text under the first line that starts with `heading`, up to the next heading of its level."""
    lines = markdown.splitlines()
    starts = [i for i, line in enumerate(lines) if line.startswith(heading)]
    assert starts, f"no heading {heading!r}"
    level = heading.split(" ", 1)[0]
    body = []
    for line in lines[starts[0] + 1:]:
        if line.startswith("#") and len(line.split(" ", 1)[0]) <= len(level):
            break
        body.append(line)
    return "\n".join(body)


def table_rows(markdown, heading):
    """Cells of the data rows of the first markdown table under `heading`."""
    lines = section(markdown, heading).splitlines()
    first = next((i for i, line in enumerate(lines) if line.startswith("|")), None)
    assert first is not None, f"{heading}: no markdown table"
    table = []
    for line in lines[first:]:
        if not line.startswith("|"):
            break
        table.append(line)
    assert len(table) >= 2 and set(table[1]) <= set("|-: "), f"{heading}: no markdown table"
    return [[c.strip() for c in line.strip("|").split("|")] for line in table[2:]]


def code_block(markdown, heading):
    """The lines of the first fenced block under `heading`."""
    text = section(markdown, heading)
    assert text.count("```") >= 2, f"{heading}: no fenced block"
    return text.split("```", 2)[1].strip("\n").splitlines()


def percentages(cell):
    return [float(m) for m in PERCENT.findall(cell)]


# ---- figures ----------------------------------------------------------------------------------

def test_every_figure_is_a_png_with_content(quick_report):
    for name in report.Report.FIGURES:
        path = quick_report["dir"] / "figures" / f"{name}.png"
        assert path.is_file(), f"missing {path}"
        width, height = png_size(path)
        assert width >= 600 and height >= 300, (name, width, height)
        assert 10_000 < path.stat().st_size < 200_000, (name, path.stat().st_size)   # drawn, small for the docs
        with Image.open(path) as image:
            colours = image.convert("RGB").getcolors(maxcolors=1 << 16)
        assert colours is not None and len(colours) > 30, f"{name}: next to nothing drawn"


def test_report_embeds_every_figure(quick_report):
    markdown = quick_report["md"]
    for name in report.Report.FIGURES:
        assert f"](figures/{name}.png)" in markdown
    assert "model id" in markdown and "reconstruction" in markdown


def test_last_line_says_what_was_written_where(quick_report):
    lines = quick_report["stdout"].strip().splitlines()
    assert len(lines) == 1, lines   # progress goes to stderr
    assert lines[0].startswith("ehafdi-report: wrote ") and str(quick_report["dir"] / "report.md") in lines[0]
    assert f"{len(report.Report.FIGURES)} figures" in lines[0] and "diagnosing" in quick_report["stderr"]   # tqdm
    assert "commissioning" in quick_report["stderr"] and "tolerance scale 1:" in quick_report["stderr"]
    assert "and error_vs_tolerance.json in" in lines[0]


# ---- the paper's tables and the held-out sets ----------------------------------------------------

@pytest.mark.parametrize("heading, shape", PAPER_TABLES.items())
def test_paper_tables_have_the_papers_rows_and_this_diagnosis(quick_report, heading, shape):
    rows, cells = shape
    body = table_rows(quick_report["md"], heading)
    assert len(body) == rows
    for line in body:
        assert len(line) == cells and re.fullmatch(r"\d+", line[0]), line
        assert all(PAIR.fullmatch(c) for c in line[5:8]), line   # paper's NN7, our NN7, refined
        if cells == 12:   # clean: the refined magnitude is within 0.05 pp of the truth
            refined = [float(v) for v in line[7].split(" / ")]
            assert abs(refined[0] - float(line[0])) < 0.05 and abs(refined[1] - float(line[1])) < 0.05, line
        else:             # noisy: levels right k/seeds, and interval counts
            assert re.match(rf"\d+/{report.QUICK.seeds}", line[4]), line
            assert re.fullmatch(r"\d+/\d+ / \d+/\d+", line[12]), line


def test_held_out_levels_and_magnitudes(quick_report):
    markdown = quick_report["md"]
    levels = table_rows(markdown, "### Levels")
    magnitudes = table_rows(markdown, "### Magnitudes")
    assert [r[0] for r in levels] == ["clean", "noisy"] and [r[0] for r in magnitudes] == ["clean", "noisy"]
    for row in levels:
        assert len(row) == 12 and int(row[1]) == report.QUICK.held_out_cases, row
        accuracies = [percentages(c) for c in row[3:10]]
        assert all(len(a) == 1 and 0 <= a[0] <= 100 for a in accuracies), row
        assert accuracies[4][0] >= 80 and accuracies[5][0] >= 80, row   # published levels
    for row in magnitudes:
        assert len(row) == 8 and all(PAIR.fullmatch(c) for c in row[1:7]), row
        coverage = percentages(row[7])
        assert len(coverage) == 2 and all(50 <= c <= 100 for c in coverage), row
    noisy = magnitudes[1]
    nn7_rms, refined_rms = (float(noisy[i].split(" / ")[0]) for i in (1, 3))
    assert 0 < refined_rms < 0.5 and 0 < nn7_rms < 1.0, noisy


# ---- peers, robustness, prognostics ------------------------------------------------------------

def test_comparison_table_has_every_method(quick_report):
    block = code_block(quick_report["md"], "## The diagnosis against its peers")
    windows = int(re.match(r"(\d+) windows", block[0]).group(1))
    assert 0.8 * report.QUICK.compare_cases <= windows <= report.QUICK.compare_cases
    rows = {line.split("|")[0].strip(): line for line in block[2:] if "|" in line}
    assert set(rows) == set(COMPARED)
    for method in ("diagnosis", "diagnosis_commissioned", "least_squares"):
        coverage = [float(v) for v in rows[method].split("|")[4].replace("%", "").split()]
        assert len(coverage) == 2 and all(0 <= c <= 100 for c in coverage), rows[method]


def test_robustness_tables_have_a_row_per_change(quick_report):
    markdown = quick_report["md"]
    in_model = section(markdown, "### In the model")
    assert f"{report.QUICK.in_model_windows} windows" in in_model
    supply_unmeasured = sum(len(s) for _, column, s in robustness.PHYSICAL if column == "supply_pressure_mpa")
    expected = {"### Physical changes": sum(len(s) for *_, s in robustness.PHYSICAL) + supply_unmeasured,
                "### Sensor faults": len(robustness.SENSOR_FAULTS),
                "### Digitisation and disturbances": len(robustness.DISTURBANCES),
                "### A plant of higher fidelity": len(robustness.HIGH_FIDELITY_LOADS_N)}
    for heading, n in expected.items():
        rows = table_rows(markdown, heading)
        assert len(rows) == n, heading
        assert all(len(percentages(" ".join(r))) >= 5 for r in rows), heading


def test_identifiability_and_what_is_named(quick_report):
    text = section(quick_report["md"], "### Identifiability")
    block = code_block(quick_report["md"], "### Identifiability")
    assert [line.split("|")[0].strip() for line in block[1:]] == list(identifiability.CANDIDATES)
    assert re.search(r"friction.*flow gain \(correlation 0\.\d+\)", text)
    assert "supply-pressure drop reads as clogging plus a main-stage flow loss" in text
    assert "**Unknown**" in text and "**Named:**" in text


def test_prognostics_metrics_without_the_peer(quick_report):
    text = section(quick_report["md"], "## Prognostics")
    assert f"{report.QUICK.runs} runs to failure" in text and "**progpy**" not in text
    rows = table_rows(text.replace("**prognoser**", "## prognoser"), "## prognoser")
    assert [r[0] for r in rows] == [label for _, label in METRICS_SHOWN]
    for row in rows:
        values = [float(v) for v in row[1:]]
        assert len(values) >= 2 and all(0 <= v <= 1 for v in values), row   # kinds and "all"


# ---- error and coverage against tolerance ------------------------------------------------------

TINY_SCALES = (0.0, 1.0)
SUMMARY_KEYS = ("units", "diagnosed_pct", "clogging_rms_pp", "gain_loss_rms_pp", "clogging_coverage_pct",
                "gain_loss_coverage_pct", "wrong_named_pct", "commissioned_pct")


@pytest.fixture(scope="module")
def tolerance_figure(tmp_path_factory):
    """The figure alone, from a report on 2 units at s = 0 and 1."""
    model = report._model_path(None)
    settings = report.Settings(**{**report.QUICK.__dict__, "tolerance_units": 2, "tolerance_scales": TINY_SCALES})
    rep = report.Report(Diagnoser.from_file(model), model, settings, log=lambda message: None)
    out = tmp_path_factory.mktemp("tolerance")
    with contextlib.redirect_stderr(io.StringIO()):
        written = rep.draw(report._pyplot(), ["error_vs_tolerance"], out)
    return {"dir": out, "written": written, "data": rep.tolerance_results, "report": rep}


def test_error_vs_tolerance_figure_is_drawn(tolerance_figure):
    path = tolerance_figure["dir"] / "error_vs_tolerance.png"
    assert tolerance_figure["written"] == {"error_vs_tolerance": path}
    width, height = png_size(path)
    assert width >= 1000 and height >= 300, (width, height)   # three panels side by side
    with Image.open(path) as image:
        assert len(image.convert("RGB").getcolors(maxcolors=1 << 16)) > 30


def test_error_vs_tolerance_data_per_scale_and_mode(tolerance_figure):
    r = tolerance_figure["data"]
    assert set(r) == {"scale", "seed", "units", "commission_windows", *tolerance_sweep.MODES}
    assert r["scale"].tolist() == list(TINY_SCALES) and r["units"] == 2
    assert r["commission_windows"] == report.COMMISSION_WINDOWS == 20
    assert r["seed"].tolist() == [tolerance_sweep.scale_seed(report.TOLERANCE_SEED, s) for s in TINY_SCALES]
    for mode in tolerance_sweep.MODES:
        for key in SUMMARY_KEYS:
            assert r[mode][key].shape == (len(TINY_SCALES),), (mode, key)
        assert r[mode]["units"].tolist() == [2, 2]
        assert np.all((r[mode]["diagnosed_pct"] >= 0) & (r[mode]["diagnosed_pct"] <= 100)), mode
    # commission=20 really commissioned every unit, commission=0 none
    assert r["commissioned"]["commissioned_pct"].tolist() == [100.0, 100.0]
    assert r["uncommissioned"]["commissioned_pct"].tolist() == [0.0, 0.0]
    for mode in tolerance_sweep.MODES:
        for fault in ("clogging", "gain_loss"):
            rms, coverage = r[mode][f"{fault}_rms_pp"], r[mode][f"{fault}_coverage_pct"]
            assert np.all(np.isfinite(rms) & (rms > 0) & (rms < 2.0)), (mode, fault, rms)
            assert np.all(np.isin(coverage, [0.0, 50.0, 100.0])), (mode, fault, coverage)   # of 2 units
    # the unit's own baseline removes the tolerance's share of the gain-loss error
    assert np.all(r["commissioned"]["gain_loss_rms_pp"] < 0.5 * r["uncommissioned"]["gain_loss_rms_pp"]), r


def test_error_vs_tolerance_data_is_written_beside_the_figure(tolerance_figure):
    def refuse(constant):
        raise AssertionError(f"not JSON: {constant}")
    text = (tolerance_figure["dir"] / "error_vs_tolerance.json").read_text(encoding="utf-8")
    saved, r = json.loads(text, parse_constant=refuse), tolerance_figure["data"]
    assert saved["scale"] == list(TINY_SCALES) and saved["seed"] == r["seed"].tolist() and saved["units"] == 2
    for mode in tolerance_sweep.MODES:
        assert saved[mode]["gain_loss_rms_pp"] == pytest.approx(r[mode]["gain_loss_rms_pp"].tolist())
        assert saved[mode]["diagnosed_pct"] == pytest.approx(r[mode]["diagnosed_pct"].tolist())


def test_error_vs_tolerance_table_has_a_row_per_scale_and_mode(tolerance_figure):
    text = "\n".join(tolerance_figure["report"].tolerance_section())
    rows = table_rows(text, "## Error and coverage")
    assert [(row[0], row[1]) for row in rows] == [("0", "no"), ("0", "yes"), ("1", "no"), ("1", "yes")]
    r = tolerance_figure["data"]
    assert float(rows[3][3]) == pytest.approx(r["commissioned"]["gain_loss_rms_pp"][1], rel=1e-2)
    assert all(len(percentages(" ".join(row[4:]))) == 4 for row in rows), rows


def test_quick_report_has_the_tolerance_section(quick_report):
    rows = table_rows(quick_report["md"], "## Error and coverage against manufacturing tolerance")
    assert len(rows) == 2 * len(report.QUICK.tolerance_scales)
    name = "error_vs_tolerance"
    assert f"](figures/{name}.png)" in quick_report["md"] and (quick_report["dir"] / "figures" / f"{name}.json").is_file()
    assert "| tolerance sweep |" in quick_report["md"]   # its time in the run-time table


def test_scale_seeds_are_fixed_and_distinct():
    seeds = [tolerance_sweep.scale_seed(tolerance_sweep.SEED, s) for s in tolerance_sweep.SCALES]
    assert len(set(seeds)) == len(seeds)
    assert tolerance_sweep.scale_seed(tolerance_sweep.SEED, 1.0) == seeds[tolerance_sweep.SCALES.index(1.0)]
    assert tolerance_sweep.scale_seed(tolerance_sweep.SEED + 1, 1.0) != seeds[tolerance_sweep.SCALES.index(1.0)]


@pytest.mark.parametrize("units, scales", [(0, (0.0,)), (-1, (0.0,)), (2, (-0.5,)), (2, (1.0, 1.0)), (2, ())])
def test_sweep_refuses_bad_input_before_any_work(units, scales):
    with pytest.raises(ValueError):
        tolerance_sweep.sweep(None, units, scales)   # no diagnoser: it must fail before using one


def test_tolerance_units_reaches_the_sweep(tmp_path, monkeypatch):
    asked = []
    real = tolerance_sweep.sweep

    def recorded(diagnoser, units, scales, **kwargs):   # the real sweep, cut to one unit at s = 0
        asked.append((units, tuple(scales)))
        return real(diagnoser, 1, scales[:1], **kwargs)
    monkeypatch.setattr(tolerance_sweep, "sweep", recorded)
    with contextlib.redirect_stderr(io.StringIO()):
        assert report.main(["--out", str(tmp_path), "--quick", "--tolerance-units", "7",
                            "--figures-only", "error_vs_tolerance"]) == 0
    assert asked == [(7, report.QUICK.tolerance_scales)]
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == ["error_vs_tolerance.json",
                                                                         "error_vs_tolerance.png"]


# ---- the command line ----------------------------------------------------------------------------

def test_figures_only_writes_no_report(tmp_path):
    with contextlib.redirect_stderr(io.StringIO()):
        assert report.main(["--out", str(tmp_path), "--quick", "--figures-only", "jack_step"]) == 0
    assert [p.name for p in (tmp_path / "figures").iterdir()] == ["jack_step.png"]
    assert [p.name for p in tmp_path.iterdir()] == ["figures"]


def test_missing_matplotlib_is_a_clear_error(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "matplotlib", None)   # import matplotlib now raises ImportError
    assert report.main(["--out", str(tmp_path)]) == 2
    assert "pip install matplotlib" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("args", [[], ["--out", "{out}", "--seeds", "0"], ["--out", "{out}", "--seeds", "x"],
                                  ["--out", "{out}", "--figures-only", "nope"], ["--out", "{out}", "--bogus"],
                                  ["--out", "{out}", "--tolerance-units", "0"],
                                  ["--out", "{out}", "--tolerance-units", "-3"],
                                  ["--out", "{out}", "--tolerance-units", "x"],
                                  ["--out", "{file}"], ["--out", "{out}", "--model", "{out}/no-such-model.pt"]])
def test_bad_arguments_exit_2_with_one_line(tmp_path, capsys, args):
    (tmp_path / "a-file").write_text("not a folder")
    argv = [a.format(out=tmp_path / "out", file=tmp_path / "a-file") for a in args]
    try:
        status = report.main(argv)
    except SystemExit as exit_info:   # the parser's errors
        status = exit_info.code
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2, argv
    assert len(err) == 1 and err[0].startswith("ehafdi-report: ") and "Traceback" not in err[0], err


def test_help_lists_the_figures(capsys):
    with pytest.raises(SystemExit) as exit_info:
        report.main(["--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert "magnitude_error" in out and "rul_against_time" in out and "error_vs_tolerance" in out
    assert "--tolerance-units N" in out and f"default {report.FULL.tolerance_units}" in out
