"""``benchmarks/rig_to_design.py``'s own logic, without a run: the ratios and verdicts of its
tables on fixed numbers, the scenarios it makes from the shipped templates, and its argument
errors (exit 2, one line). The end-to-end flow itself is ``test_identify_e2e.py``'s."""

from __future__ import annotations

import importlib
import sys
import tomllib
from pathlib import Path
from types import ModuleType

import pytest

from smartbrake.scenarios.load import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def _bench() -> ModuleType:
    # the benchmark imports its sibling identification.py by name, as it does run as a script
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        return importlib.import_module("rig_to_design")
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))


bench = _bench()


def ratio(run: float, reference: float, goal: float, failed: tuple[str, ...] = (), reference_failed: tuple[str, ...] = ()):
    check = "residual within the goal"
    return bench.Ratio(bench.Outcome(run, failed), bench.Outcome(reference, reference_failed), goal, check)


def test_a_ratio_passes_within_its_goal_and_only_with_every_other_check() -> None:
    assert ratio(60e3, 50e3, 1.2).ratio == 1.2 and ratio(60e3, 50e3, 1.2).verdict() == "pass"  # the goal is <=
    assert ratio(60.1e3, 50e3, 1.2).verdict() == "FAIL"
    assert ratio(14e3, 100e3, 0.15).passed and not ratio(16e3, 100e3, 0.15).passed
    # the goal's own check failing is the ratio's verdict, not another reason
    assert ratio(16e3, 100e3, 0.15, failed=("residual within the goal",)).failed_checks() == []
    # a pass for another reason is no pass: any other failed check, of the run or its reference
    other = ratio(10e3, 100e3, 0.15, failed=("no rig fault bits",))
    assert other.verdict() == "FAIL" and other.failed_checks() == ["no rig fault bits"]
    ref = ratio(10e3, 100e3, 0.15, reference_failed=("steady state at 0.4 MPa",))
    assert ref.verdict() == "FAIL" and ref.failed_checks() == ["reference: steady state at 0.4 MPa"]


def plant(seed: int, tracking: float, mode2: float, default: float, adaptive: float):
    return bench.PlantResult(seed, ratio(tracking * 50e3, 50e3, 1.2), ratio(mode2 * 500e3, 500e3, 0.15),
                             {"default": ratio(default * 400e3, 400e3, 0.2), "adaptive": ratio(adaptive * 400e3, 400e3, 0.2)})


def test_the_tables_rows_summary_and_verdict() -> None:
    rows = [plant(1, 1.0, 0.08, 1.0, 0.15), plant(2, 1.25, 0.28, 0.9, 0.1), plant(3, 0.99, 0.04, 1.0, 0.3)]
    text = bench.report(rows)
    lines = text.splitlines()
    (row2,) = [line for line in lines if line.startswith("    2 |")]
    assert "62.50 /         50.00  1.250" in row2 and row2.count("FAIL") == 2  # tracking and mode 2
    assert "tracking fit design / true design: worst 1.250 (plant 2), 2/3 pass (goal <= 1.2)" in text
    assert "mode 2 / mode 1 with the fit's design: worst 0.280 (plant 2), 2/3 pass (goal <= 0.15)" in text
    assert "both goals: 2/3 plants" in text
    assert "mode 2 default / mode 1: worst 1.000 (plant 1), 0/3 pass (goal <= 0.2)" in text
    assert "mode 2 adaptive / mode 1: worst 0.300 (plant 3), 2/3 pass (goal <= 0.2)" in text
    # the exit verdict: table 1 and the adaptive column; the default column is a figure only
    assert bench.passed([plant(1, 1.0, 0.08, 1.0, 0.15)])
    assert not bench.passed([plant(1, 1.0, 0.08, 1.0, 0.25)])
    assert not bench.passed([plant(1, 1.21, 0.08, 0.1, 0.1)])


def test_a_plant_whose_flow_failed_is_a_failing_row(tmp_path: Path) -> None:
    rows = [plant(1, 1.0, 0.08, 1.0, 0.15), bench.Failed(2, "mode2_fit.toml: the run failed (exit 2): no FMU")]
    text = bench.report(rows)
    assert "    2 | the flow failed: mode2_fit.toml: the run failed (exit 2): no FMU" in text
    assert "worst 1.000 (plant 1), 1/2 pass (goal <= 1.2)" in text and "both goals: 1/2 plants" in text
    assert not bench.passed(rows)
    assert "no plant measured, 0/1 pass" in bench.report([bench.Failed(3, "x")])
    figure = bench.plot(rows, tmp_path / "ratios.png")
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_scenarios_made_from_the_shipped_templates(tmp_path: Path) -> None:
    template = bench.W2_TEMPLATE.read_text()
    text = bench.scenario_text(template, name="mode2-paper-adaptive", description="made", seed=12, mode=2, design=None,
                               mode2_design=None, check="residual within 0.2x", bound="106.6 kPa",
                               parameters={"adapt_id_dwell": "0.5 s"}, duration=6.0)
    data = tomllib.loads(text)
    assert data["plant"]["hidden_plant"] == data["plant"]["noise_seed"] == 12
    assert data["controller"] == {"mode": 2, "parameters": {"adapt_id_dwell": "0.5 s"}}  # the shipped design, paper's mode 2
    assert data["duration"] == "6 s" and not text.startswith("#") and data["description"] == "made"
    first, *others = data["checks"]
    assert (first["name"], first["max"], first["t_start"], first["t_end"]) == ("residual within 0.2x", "106.6 kPa", "5 s", "6 s")
    assert others == tomllib.loads(template)["checks"][1:]  # the other checks as shipped
    (tmp_path / "s.toml").write_text(text)
    scenario = load_scenario(tmp_path / "s.toml")  # a valid scenario
    assert scenario.controller.mode == 2 and scenario.controller.design is None

    fit = bench.scenario_text(template, name="mode1-fit", description="made", seed=3, mode=1, design="fit.json",
                              mode2_design=None, check="residual", bound="10 MPa")
    data = tomllib.loads(fit)
    assert data["controller"] == {"mode": 1, "design": "fit.json"} and data["duration"] == "3 s"
    tracking = tomllib.loads(bench.scenario_text(bench.TRACKING_TEMPLATE.read_text(), name="t", description="d", seed=3,
                                                 mode=1, design="truth.json", mode2_design=None, check="rms",
                                                 bound="63 kPa"))
    assert tracking["checks"][0]["metric"] == "rms_error" and tracking["checks"][0]["max"] == "63 kPa"
    assert [c["name"] for c in tracking["checks"]][1:] == ["steady state at 0.4 MPa", bench.LIMIT_CYCLE, "no rig fault bits"]
    with pytest.raises(ValueError, match="no 'hidden_plant' in \\[plant\\]"):
        bench.scenario_text(template.replace("hidden_plant = 7\n", ""), name="x", description="d", seed=3, mode=1,
                            design=None, mode2_design=None, check="c", bound="1 MPa")


@pytest.mark.parametrize("argv, message", [
    (["--plants", "0"], "argument --plants: 0 is not a number of plants (must be >= 1)"),
    (["--jobs", "0"], "argument --jobs: 0 is not a number of processes (must be >= 1)"),
    (["--plants", "two"], "'two' is not a number of plants (a whole number >= 1)"),
    (["--logs", "{file}"], "not a folder"),
    (["--seeds", "3"], "unrecognized arguments: --seeds 3"),
    (["--plot", "ratios.pdf"], "the figure is a .png file"),
])
def test_bad_arguments_exit_2_in_one_line(argv: list[str], message: str, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "file").write_text("")
    assert bench.main([a.format(file=tmp_path / "file") for a in argv]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and err.startswith("rig_to_design.py: ") and message in err


def test_main_prints_the_tables_and_a_failed_flow_exits_1(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    def flow(seed: int, folder: Path):
        if seed == 2:
            raise RuntimeError("smartbrake identify failed (exit 2): too short a log")
        return plant(seed, 1.0, 0.05, 1.0, 0.1)

    monkeypatch.setattr(bench, "plant_flow", flow)
    assert bench.main(["--plants", "2", "--logs", str(tmp_path)]) == 1
    out, err = capsys.readouterr()
    assert "    1 |" in out and "    2 | the flow failed: smartbrake identify failed (exit 2): too short a log" in out
    assert "plant 2: failed: smartbrake identify failed" in err
    monkeypatch.setattr(bench, "plant_flow", lambda seed, folder: plant(seed, 1.0, 0.05, 1.0, 0.1))
    assert bench.main(["--plants", "2"]) == 0


def test_the_share_of_the_window_at_the_valves_limits(tmp_path: Path) -> None:
    t = [i * 1e-3 for i in range(1001)]
    # 10 V over [0.5, 0.75), the design's lower limit over [0.8, 0.9), inside the range elsewhere
    u = [10.0 if 0.5 <= x < 0.75 - 1e-9 else 6.9999 if 0.8 <= x < 0.9 - 1e-9 else 8.5 for x in t]
    lines = ["time [s],plant.p_c [Pa],controller.u_v [V]", *(f"{x:.3f},0.0,{v}" for x, v in zip(t, u))]
    (tmp_path / "timeseries.csv").write_text("\n".join(lines) + "\n")
    share = bench.valve_at_limits(tmp_path / "timeseries.csv", {"u_v_min": 6.9999, "u_v_max": 10.0}, (0.4, 1.0))
    assert share == pytest.approx((0.25 + 0.1) / 0.6, abs=2e-3)
    assert bench.limits(bench.Outcome(1.0, (), share), bench.Outcome(1.0, (), 0.0)) == "58%/0%"
