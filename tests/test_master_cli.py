"""``smartbrake simulate``: result files, the reference staircase, options and bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from smartbrake.cli import main as smartbrake
from smartbrake.errors import InputError
from smartbrake.master.cli import parse_reference, simulate_main, staircase
from smartbrake.scenarios.load import load_scenario
from smartbrake.scenarios.runner import Runner

IDENTIFIED = Path(__file__).resolve().parents[1] / "scenarios" / "identified"


@pytest.fixture(scope="module")
def fmus(fmu_build) -> list[str]:
    return ["--plant-fmu", str(fmu_build("HydraulicBrake")), "--controller-fmu", str(fmu_build("BrakeController"))]


def _csv(path: Path) -> dict[str, np.ndarray]:
    header = path.read_text().splitlines()[0].split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {h.split(" [")[0]: data[:, i] for i, h in enumerate(header)}


def test_simulate_writes_the_result_and_the_plot(fmus, tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    assert simulate_main([*fmus, "-o", str(out), "--duration", "0.6", "--p-ref", "0:0.2 MPa,0.3:6 bar",
                          "--shaft-speed", "400 rpm", "--mode", "1", "--set", "plant.k_pc=45"]) == 0
    printed = capsys.readouterr().out
    assert str(out / "result.csv") in printed and str(out / "result.png") in printed
    assert (out / "result.png").stat().st_size > 10_000
    r = _csv(out / "result.csv")
    assert len(r["time"]) == 601
    np.testing.assert_allclose(r["input.p_ref"][[0, 299, 300, 600]], [0.2e6, 0.2e6, 0.6e6, 0.6e6])
    np.testing.assert_allclose(r["input.shaft_speed"], 400 * 2 * np.pi / 60, rtol=1e-9)
    assert r["plant.p_c"][-1] > 0.3e6


def test_the_algorithm_option_changes_the_run(fmus, tmp_path: Path) -> None:
    for algorithm in ("gauss-seidel", "jacobi"):
        assert simulate_main([*fmus, "-o", str(tmp_path / algorithm), "--duration", "0.3", "--no-plots",
                              "--algorithm", algorithm]) == 0
    gs, j = _csv(tmp_path / "gauss-seidel" / "result.csv"), _csv(tmp_path / "jacobi" / "result.csv")
    assert np.max(np.abs(gs["plant.p_c"] - j["plant.p_c"])) > 1e3
    # the controller's first command reaches the plant one step later with jacobi
    assert not (tmp_path / "jacobi" / "result.png").exists()


def test_mode_0_passes_the_open_loop_voltage_through(fmus, tmp_path: Path) -> None:
    assert simulate_main([*fmus, "-o", str(tmp_path), "--duration", "0.05", "--no-plots", "--mode", "0",
                          "--u-v-open-loop", "8.25"]) == 0
    assert np.all(_csv(tmp_path / "result.csv")["controller.u_v"][1:] == 8.25)


def test_design_and_mode2_design_run_as_a_scenario_with_them(fmus, fmu_build, tmp_path: Path, capsys) -> None:
    """``--plant FIT --design D --mode2-design NAME`` (export's options): the run of a scenario with
    ``parameter_set = FIT`` in its ``[plant]`` and ``design = D``, ``mode2_design = NAME`` in its
    ``[controller]``, tick for tick; without them, another run. (NAME "paper": a fit's loop-aware
    schedule takes the same code path, and seconds to design.)"""
    design, fit, plant = IDENTIFIED / "hidden_plant_7_design.json", "paper", IDENTIFIED / "hidden_plant_7_fit.toml"
    common = ["--mode", "2", "--shaft-speed", "400 rpm", "--p-ref", "0.7 MPa", "--duration", "0.4",
              "--set", "plant.w2_amplitude=0.15 MPa", "--no-plots"]
    assert smartbrake(["simulate", *fmus, "-o", str(tmp_path / "d"), *common, "--plant", str(plant),
                       "--design", str(design), "--mode2-design", str(fit)]) == 0
    assert smartbrake(["simulate", *fmus, "-o", str(tmp_path / "none"), *common]) == 0
    (tmp_path / "s.toml").write_text(
        f'name = "s"\nduration = "0.4 s"\ncommunication_step = "1 ms"\n[plant]\nkind = "fmu"\n'
        f'parameter_set = "{plant}"\n[plant.parameters]\nw2_amplitude = "0.15 MPa"\n[controller]\nmode = 2\ndesign = "{design}"\n'
        f'mode2_design = "{fit}"\n[inputs.p_ref]\nkind = "constant"\nvalue = "0.7 MPa"\n'
        f'[inputs.shaft_speed]\nkind = "constant"\nvalue = "400 rpm"\n')
    runner = Runner(fmus={"HydraulicBrake": fmu_build("HydraulicBrake"), "BrakeController": fmu_build("BrakeController")})
    outcome = runner.run(load_scenario(tmp_path / "s.toml"))
    assert not outcome.error and outcome.result is not None
    got, plain = _csv(tmp_path / "d" / "result.csv"), _csv(tmp_path / "none" / "result.csv")
    for name in ("plant.p_c", "plant.p_o", "controller.u_v"):
        np.testing.assert_allclose(got[name], outcome.result[name], rtol=1e-9, atol=1e-9)
    assert np.max(np.abs(got["controller.u_v"] - plain["controller.u_v"])) > 0.01


def test_a_staircase_holds_each_value_from_its_time() -> None:
    steps = parse_reference("0:0.1MPa, 1.5 ms:400 kPa ,1:0.2 MPa")
    t = np.arange(5) * 1e-3 / 1.0
    np.testing.assert_allclose(staircase(steps, t), [0.1e6, 0.1e6, 0.4e6, 0.4e6, 0.4e6])
    assert parse_reference("7 bar") == [(0.0, pytest.approx(0.7e6))]
    assert parse_reference("7e5") == [(0.0, 7e5)]  # a bare number is SI (Pa), as in a scenario file


def test_the_reference_has_the_range_of_a_scenario_file() -> None:
    """[0, k_dc * (10 V - u_zero)]: 1.05 MPa for the nominal plant, more with a larger k_dc."""
    assert parse_reference("1.05 MPa") == [(0.0, pytest.approx(1.05e6))]
    with pytest.raises(InputError, match=r"--p-ref '5 MPa': the pressure reference reaches 5 MPa, outside \[0, 1.05\] MPa"):
        parse_reference("5 MPa")
    with pytest.raises(InputError, match="outside"):
        parse_reference("0:0.2 MPa,1:-1 bar")
    assert parse_reference("1.2 MPa", {"k_dc": 0.5e6}) == [(0.0, pytest.approx(1.2e6))]  # 0.5 MPa/V * 3 V
    with pytest.raises(InputError, match="pressure"):
        parse_reference("3 V")


@pytest.mark.parametrize("text", ["abc", "0:1,x:2", "0.1:1", "0:1,0:2", "0:1,0.5:inf", "nan"])
def test_a_bad_reference_is_an_input_error(text: str) -> None:
    with pytest.raises(InputError):
        parse_reference(text)


@pytest.mark.parametrize("argv, message", [
    (["--duration", "0.0015"], "not a positive whole number"),
    (["--duration", "-1"], "argument --duration: '-1' must be > 0 s"),
    (["--step", "0"], "argument --step: '0' must be > 0 s"),
    (["--step", "2 V"], "argument --step: '2 V' is not a time"),
    (["--u-v-open-loop", "12"], "'12' is out of range: voltage within [0 V, 10 V]"),
    (["--u-v-open-loop", "12000 mV"], "'12000 mV' is out of range"),
    (["--p-ref", "0:1,0:2"], "times must increase"),
    (["--p-ref", "5 MPa"], "outside [0, 1.05] MPa"),
    (["--set", "plant.k_pc"], "use plant.NAME=VALUE"),
    # the loop's connections and the signals it feeds every step: export's and hil's one message
    (["--set", "plant.u_v=3"], "plant.u_v is driven by a connection (from controller.u_v, every step); it cannot be set"),
    (["--set", "plant.u_v=12"], "plant.u_v is driven by a connection (from controller.u_v, every step)"),
    (["--set", "controller.p_ref=0.3 MPa"], "controller.p_ref is driven by a connection (from input.p_ref, every step)"),
    (["--set", "plant.shaft_speed=10"], "plant.shaft_speed is driven by a connection (from input.shaft_speed, every"),
    (["--set", "controller.nope=3"], "has no variable 'nope'"),
    (["--set", "controller.mode=one"], "not a valid Integer"),
    (["--algorithm", "newton"], "invalid choice"),
    (["--shaft-speed", "fast"], "cannot read"),
    (["--mode", "3"], "argument --mode: invalid choice: 3"),
    (["--set", "controller.mode=3"], "controller.mode = 3 is outside BrakeController.fmu's range [0, 2]"),
    (["--mode", "2", "--set", "controller.mode=1"], "--mode 2 and --set controller.mode=1 both set controller.mode"),
    (["--mode2-design", "rig-fat"], "--mode2-design rig-fat: unknown mode-2 design 'rig-fat'"),
    (["--design", "nope.json"], "nope.json"),
    (["--plant", "rig-fat"], "--plant rig-fat: unknown parameter set 'rig-fat' of HydraulicBrake (known: rig-fit)"),
])
def test_bad_input_exits_2_with_one_line(fmus, tmp_path: Path, capsys, argv, message) -> None:
    assert smartbrake(["simulate", *fmus, "-o", str(tmp_path), "--no-plots", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert message in err[-1] and err[-1].startswith("smartbrake simulate: ")
    assert len(err) <= 2  # the line, and for a run that started, where its partial result is


@pytest.mark.parametrize("verb", ["simulate", "export", "hil"])
def test_an_input_the_loop_drives_is_refused_in_the_same_line_by_every_command(fmus, tmp_path: Path, capsys,
                                                                                 verb: str) -> None:
    """One check (``master.export.start_value``) for every command's ``--set``; hil's names the option it read."""
    out = tmp_path / "out"
    argv = ["hil", "-o", str(out)] if verb == "hil" else [verb, *fmus, "-o", str(out)]
    assert smartbrake([*argv, "--set", "controller.p_c=0.2 MPa"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    prefix = f"smartbrake {verb}: " + ("--set 'controller.p_c=0.2 MPa': " if verb == "hil" else "")
    assert err == [prefix + "controller.p_c is driven by a connection (from plant.p_c, every step); it cannot be set"]
    assert not out.exists()
