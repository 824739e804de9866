"""The scenario runner and ``smartbrake run``: verdicts against the plant's analytic answers, every output file."""

from __future__ import annotations

import csv
import hashlib
import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from scenario_texts import scenario_text

from smartbrake.cli import main
from smartbrake.scenarios import cli, validate_cli
from smartbrake.scenarios import load as load_module
from smartbrake.scenarios.load import Problem, validate_text
from smartbrake.scenarios.runner import Overrides, Runner
from smartbrake.scenarios.schema import Scenario

K_DC = 0.35e6  # Pa/V, the plant FMU's start value: open loop settles at k_dc * (u_v - 7 V)


def load(text: str, base: Path = Path(".")):
    scenario, problems = validate_text(text, "test.toml", base)
    assert problems == [], problems
    return scenario


@pytest.fixture(scope="module")
def fmus(fmu_build) -> dict[str, Path]:
    return {"HydraulicBrake": fmu_build("HydraulicBrake"), "BrakeController": fmu_build("BrakeController")}


@pytest.fixture(scope="module")
def runner(fmus: dict[str, Path]) -> Runner:
    return Runner(fmus=fmus)


def test_a_check_that_holds_passes_and_one_that_does_not_fails(runner: Runner) -> None:
    passing = runner.run(load(scenario_text(limit=0.8)))
    assert passing.verdict == "pass", passing.checks
    final = passing.checks[0]
    assert final.value == pytest.approx(K_DC * 2.0, rel=1e-3)  # k_dc * (9 V - 7 V)
    failing = runner.run(load(scenario_text(limit=0.5)))
    assert failing.verdict == "fail"
    assert [c.name for c in failing.failed] == ["stays below 0.5 MPa"]
    assert failing.failed[0].value == pytest.approx(K_DC * 2.0, rel=1e-3)
    assert failing.failed[0].bound == (None, 0.5e6)


def test_plant_parameters_and_sweep_overrides_reach_the_fmu(runner: Runner) -> None:
    text = scenario_text().replace('kind = "fmu"', 'kind = "fmu"\nparameters = { k_dc = "0.3 MPa/V" }')
    scenario = load(text)
    assert runner.run(scenario).checks[0].value == pytest.approx(0.3e6 * 2.0, rel=1e-3)
    swept = runner.run(scenario, overrides=Overrides(plant={"k_dc": 0.4e6}))
    assert swept.checks[0].value == pytest.approx(0.4e6 * 2.0, rel=1e-3)
    assert swept.plant_parameters["k_dc"] == 0.4e6


def test_a_design_table_is_designed_and_set_on_the_controller(runner: Runner) -> None:
    from smartbrake.controller.design import design

    text = scenario_text().replace("mode = 0", 'mode = 1\n[controller.design]\nk_dc = "0.5 MPa/V"\nr = 0.2')
    text = text.replace('[inputs.u_v]\nkind = "steps"\ninitial = "7 V"\nsteps = [["0.2 s", "9 V"]]',
                        '[inputs.p_ref]\nkind = "constant"\nvalue = "0.5 MPa"')
    outcome = runner.run(load(text))
    expected = design(k_dc=0.5, R=0.2)
    assert outcome.design["N_bar"] == pytest.approx(expected.N_bar, rel=1e-12)
    assert outcome.design["K"] == pytest.approx(list(expected.K), rel=1e-12)
    assert outcome.error == ""
    # the loop is closed: p_c ends at p_ref whatever the design
    p_c = outcome.result.data["plant.p_c"]
    assert p_c[-1] == pytest.approx(0.5e6, abs=5e3)


def test_an_fmu_that_refuses_a_value_is_an_error_not_a_failure(runner: Runner) -> None:
    text = scenario_text() + '\n[[events]]\naction = "set_parameter"\nat = "0.5 s"\ntarget = "plant"\nname = "u_zero"\nvalue = "6 V"\n'
    outcome = runner.run(load(text))  # u_zero is fixed after initialization: the FMU refuses
    assert outcome.verdict == "error"
    assert "u_zero" in outcome.error
    assert outcome.checks == []
    assert 0 < len(outcome.result.data) < 1001  # the rows before the event are kept


# ---------------------------------------------------------------------------- the command line
def smartbrake(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "smartbrake", *args], cwd=cwd, capture_output=True, text=True,
                          env={**os.environ, "PYTHONWARNINGS": "ignore"}, timeout=300)


@pytest.fixture(scope="module")
def fmu_dir(fmus: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One folder with both FMUs, for ``--fmu-dir`` / ``--smartbrake-fmu-dir``."""
    folders = {path.parent for path in fmus.values()}
    if len(folders) == 1:
        return folders.pop()
    folder = tmp_path_factory.mktemp("fmu-pair")
    for name, path in fmus.items():
        (folder / f"{name}.fmu").write_bytes(path.read_bytes())
    return folder


@pytest.fixture(scope="module")
def passing_run(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> tuple[Path, subprocess.CompletedProcess[str]]:
    work = tmp_path_factory.mktemp("run-pass")
    (work / "step.toml").write_text(scenario_text("open loop step"))
    proc = smartbrake("run", "step.toml", "-o", "out", "--fmu-dir", str(fmu_dir), "--junit", "junit.xml", "--mf4",
                      cwd=work)
    return work, proc


def test_run_exit_code_0_when_every_check_passes(passing_run) -> None:
    _, proc = passing_run
    assert proc.returncode == 0, proc.stderr
    assert "PASS  open loop step (2/2 checks" in proc.stdout


def test_run_writes_csv_with_units_and_mf4_on_request_with_the_same_channels(passing_run) -> None:
    from asammdf import MDF

    work, _ = passing_run
    folder = work / "out" / "open-loop-step"
    with (folder / "timeseries.csv").open() as f:
        header = next(csv.reader(f))
    assert header[0] == "time [s]"
    assert {"plant.p_c [Pa]", "input.u_v_open_loop [V]", "controller.u_v [V]", "input.shaft_speed [rad/s]"} <= set(header)
    table = np.genfromtxt(folder / "timeseries.csv", delimiter=",", skip_header=1)
    assert table.shape == (1001, len(header))
    with MDF(folder / "timeseries.mf4") as mdf:  # every CSV column, with its unit, and nothing else
        columns = [(c[:-1].rsplit(" [", 1) if c.endswith("]") else [c, ""]) for c in header[1:]]
        assert set(mdf.channels_db) - {"time"} == {name for name, _ in columns}
        for column, (name, unit) in enumerate(columns, start=1):
            signal = mdf.get(name)
            assert signal.unit == unit, name
            np.testing.assert_allclose(signal.samples, table[:, column], rtol=1e-9, err_msg=name)
            np.testing.assert_allclose(signal.timestamps, table[:, 0], atol=1e-12)
    assert table[-1, header.index("plant.p_c [Pa]")] == pytest.approx(K_DC * 2.0, rel=1e-3)


def test_run_summary_holds_checks_verdict_checksums_and_design(passing_run, fmu_dir: Path) -> None:
    work, _ = passing_run
    summary = json.loads((work / "out" / "open-loop-step" / "summary.json").read_text())
    assert summary["verdict"] == "pass"
    assert [c["name"] for c in summary["checks"]] == ["final pressure", "stays below 0.8 MPa"]
    assert summary["metrics"]["final pressure"]["value"] == pytest.approx(K_DC * 2.0, rel=1e-3)
    for slot, model in (("plant", "HydraulicBrake"), ("controller", "BrakeController")):
        expected = hashlib.sha256((fmu_dir / f"{model}.fmu").read_bytes()).hexdigest()
        assert summary["fmus"][slot]["sha256"] == expected
    assert summary["design"]["format"] == "smartbrake-design/1"
    assert len(summary["design"]["K"]) == 2
    assert summary["controller_parameters"] == {"mode": 0}


def test_run_html_shows_every_check_and_plot_and_the_index_links_it(passing_run) -> None:
    work, proc = passing_run
    folder = work / "out" / "open-loop-step"
    page = (folder / "report.html").read_text()
    for text in ("final pressure", "stays below 0.8 MPa", "PASS", "pressures.png", "valve.png", "estimates.png",
                 "disturbance.png", "timeseries.mf4"):
        assert text in page
    for png in ("pressures.png", "valve.png", "estimates.png", "disturbance.png"):
        assert (folder / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    index = (work / "out" / "index.html").read_text()
    assert 'href="open-loop-step/report.html"' in index
    assert f"index: {work / 'out' / 'index.html'}" in proc.stdout or "index: out/index.html" in proc.stdout


def test_run_exit_code_1_and_junit_failures_when_a_check_fails(tmp_path: Path, fmu_dir: Path) -> None:
    (tmp_path / "a.toml").write_text(scenario_text("a", limit=0.5))
    (tmp_path / "b.toml").write_text(scenario_text("b", limit=0.8))
    proc = smartbrake("run", "a.toml", "b.toml", "-o", "out", "--fmu-dir", str(fmu_dir), "--junit", "j.xml",
                      "--no-plots", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert "failed: stays below 0.5 MPa: max_value of plant.p_c" in proc.stdout
    root = ET.parse(tmp_path / "j.xml").getroot()
    assert (root.get("tests"), root.get("failures"), root.get("errors")) == ("4", "1", "0")
    failures = root.findall(".//testcase/failure")
    assert len(failures) == 1
    assert "= 700 kPa" in failures[0].get("message") and "<= 500 kPa" in failures[0].get("message")
    suites = {s.get("name"): s for s in root.findall("testsuite")}
    assert suites["a"].get("failures") == "1" and suites["b"].get("failures") == "0"


def test_run_exit_code_2_one_line_per_problem_and_nothing_written(tmp_path: Path, fmu_dir: Path) -> None:
    good = scenario_text("good")
    bad = good.replace('duration = "1 s"', 'duration = "-1 s"').replace('min = "0.69 MPa"', 'min = "0.69 V"')
    (tmp_path / "good.toml").write_text(good)
    (tmp_path / "bad.toml").write_text(bad)
    proc = smartbrake("run", "good.toml", "bad.toml", "-o", "out", "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 2, proc.stderr
    assert lines[0].startswith("bad.toml:2: duration: ")
    line = bad.splitlines().index('min = "0.69 V"') + 1
    assert lines[1].startswith(f"bad.toml:{line}: checks[0].min: ") and "not a pressure" in lines[1]
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()
    assert proc.stdout == ""


@pytest.mark.parametrize("verb", ["run", "sweep"])
def test_an_fmu_dir_that_is_no_folder_is_one_line_and_exit_2(tmp_path: Path, verb: str,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "step.toml").write_text(scenario_text("step"))
    (tmp_path / "a_file").write_text("")
    for given, why in ((tmp_path / "nonexistent", "no such folder"), (tmp_path / "a_file", "not a folder")):
        assert main([verb, str(tmp_path / "step.toml"), "-o", str(tmp_path / "out"), "--fmu-dir", str(given)]) == 2
        assert capsys.readouterr().err.splitlines() == [f"smartbrake {verb}: argument --fmu-dir: {given}: {why}"]
    assert not (tmp_path / "out").exists()


def test_an_fmu_dir_without_the_fmus_takes_them_from_the_cache(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "step.toml").write_text(scenario_text("step"))
    (tmp_path / "empty").mkdir()
    assert main(["run", str(tmp_path / "step.toml"), "-o", str(tmp_path / "out"), "--fmu-dir", str(tmp_path / "empty"),
                 "--no-plots"]) == 0
    assert "PASS  step (2/2 checks" in capsys.readouterr().out


def test_validate_verb(tmp_path: Path) -> None:
    (tmp_path / "good.toml").write_text(scenario_text("good"))
    (tmp_path / "pyproject.toml").write_text('[project]\nname = "x"\n')  # not a scenario: skipped in a directory
    proc = smartbrake("validate", ".", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "good.toml: ok"
    text = scenario_text("good").replace("mode = 0", "mode = 7")
    (tmp_path / "good.toml").write_text(text)
    proc = smartbrake("validate", "good.toml", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"good.toml:{text.splitlines().index('mode = 7') + 1}: controller.mode: must be 0, 1 or 2, not 7"


def test_validate_run_and_sweep_parse_each_file_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    parsed: list[str] = []
    real = load_module.validate_text

    def counting(text: str, file: str = "<scenario>", base_dir: Path | None = None) -> tuple[Scenario | None, list[Problem]]:
        parsed.append(file)
        return real(text, file, base_dir)

    monkeypatch.setattr(load_module, "validate_text", counting)
    good = tmp_path / "good.toml"
    good.write_text(scenario_text("good"))
    assert validate_cli.validate_main([str(good)]) == validate_cli.EXIT_PASS
    assert parsed == [str(good)]
    parsed.clear()
    assert cli.sweep_main([str(good)]) == cli.EXIT_ERROR  # no [sweep] table: known from the one parse
    assert parsed == [str(good)]
    parsed.clear()

    class Stop(Exception):
        pass

    def stop_at_the_runner(*args: object, **kwargs: object) -> None:
        raise Stop

    monkeypatch.setattr(cli, "Runner", stop_at_the_runner)
    with pytest.raises(Stop):
        cli.run_main([str(good), "-o", str(tmp_path / "out")])
    assert parsed == [str(good)]


@pytest.mark.parametrize("verb", ["run", "validate", "sweep"])
def test_every_scenario_verb_names_the_folder_that_holds_no_scenario(tmp_path: Path, verb: str) -> None:
    folder = tmp_path / "some.toml"
    folder.mkdir()
    (folder / "pyproject.toml").write_text("[project]\nname = 'x'\n")  # TOML, but no scenario
    proc = smartbrake(verb, "some.toml/", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr == f"smartbrake {verb}: some.toml/: a folder with no scenario files (a scenario is a *.toml " \
                          "file with a [[checks]] table)\n"


def test_sweep_takes_a_folder_only_with_exactly_one_sweep_scenario(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """As ``run`` takes every scenario of a folder, ``sweep`` takes the folder's sweep scenario; with none
    or several it names them in one line and exits 2 (never silently the first)."""
    sweep = '\n[sweep]\nmethod = "grid"\n\n[sweep.plant]\nk_pc = ["30 1/s", "40 1/s"]\n'
    swept: list[str] = []

    class Done(Exception):
        pass

    def run_sweep(scenario: Scenario, *args: object, **kwargs: object) -> None:
        swept.append(scenario.name)
        raise Done

    monkeypatch.setattr(cli, "run_sweep", run_sweep)
    folder = tmp_path / "scenarios"
    folder.mkdir()
    (folder / "a_plain.toml").write_text(scenario_text("plain"))
    assert cli.sweep_main([str(folder)]) == cli.EXIT_ERROR
    assert capsys.readouterr().err == f"{folder}: no scenario in the folder has a [sweep] table\n"
    (folder / "b_swept.toml").write_text(scenario_text("swept") + sweep)
    with pytest.raises(Done):
        cli.sweep_main([str(folder), "-o", str(tmp_path / "out")])
    assert swept == ["swept"]  # the sweep scenario, not the first file
    (folder / "c_swept.toml").write_text(scenario_text("also-swept") + sweep)
    assert cli.sweep_main([str(folder)]) == cli.EXIT_ERROR
    assert capsys.readouterr().err == (f"{folder}: 2 scenarios in the folder have a [sweep] table "
                                       "(b_swept.toml, c_swept.toml); give one of them\n")
    assert swept == ["swept"]
