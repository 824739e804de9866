"""``design --plant`` predicts mode 2 on the plant and never ships a mode 2 predicted worse than mode 1.

The truths: the scenario a user writes by hand with the design and the fit (run by ``smartbrake
run``, its residual also computed here with numpy from its ``timeseries.csv``) gives the ratio
the prediction gave; on hidden plant 13, where cancelling harms (its valve resonates at 400 rpm's
w2), the shipped mode 2 is mode 1 tick for tick, while the loop-aware mode 2 without the choice
is not.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from scenario_texts import W2

from smartbrake.cli import main
from smartbrake.controller.design import Design, load_default_design
from smartbrake.controller.mode2_choice import AS_MODE_1, Mode2Choice, plant_digest
from smartbrake.fmu_src.controller_defaults import named_mode2_design
from smartbrake.fmu_src.parameter_sets import load_parameter_set, parameter_set_noise, parameter_set_text
from smartbrake.hil import session
from smartbrake.hil.emulator import RigEmulator
from smartbrake.hil.hidden_plant import hidden_plant
from smartbrake.scenarios import predict as prediction
from smartbrake.scenarios.predict import NOISE_SEEDS, Prediction, choose, predict

IDENTIFIED = Path(__file__).resolve().parents[1] / "scenarios" / "identified"

#: The plant of the rig emulator in lock-step with the rig's sensor noise, as the prediction runs it
#: (the noise the fit reports: its [identify] table's noise_p_c and noise_p_o).
RIG = ('[plant]\nkind = "rig"\nemulator = true\nreal_time = false\ntransport = "virtual"\nnoise_seed = {seed}\n'
       'parameter_set = "{fit}"\nnoise = {{ p_c = {p_c!r}, p_o = {p_o!r} }}\n')
FMU = '[plant]\nkind = "fmu"\nparameter_set = "{fit}"\n'


def run(tmp: Path, name: str, **fields: object) -> Path:
    """``smartbrake run`` a w2 scenario at 400 rpm (:data:`scenario_texts.W2`); its output folder,
    with what the command printed in ``stdout.txt``."""
    path = tmp / f"{name}.toml"
    path.write_text(W2.format(name=name, bound="10 MPa", **fields))
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["run", str(path), "-o", str(tmp / name)]) in (0, 1)
    (tmp / name / "stdout.txt").write_text(out.getvalue())
    return next((tmp / name).glob("*/summary.json")).parent


def columns(folder: Path) -> dict[str, np.ndarray]:
    with (folder / "timeseries.csv").open() as f:
        header = next(csv.reader(f))
    data = np.loadtxt(folder / "timeseries.csv", delimiter=",", skiprows=1)
    return {name: data[:, k] for k, name in enumerate(header)}


def residual(folder: Path) -> float:
    """p_c peak to peak over 2-3 s about its least-squares line, with numpy alone."""
    c = columns(folder)
    t, p = c["time [s]"], c["plant.p_c [Pa]"]
    m = (t >= 2.0) & (t <= 3.0)
    line = np.polyval(np.polyfit(t[m], p[m], 1), t[m])
    return float(np.ptp(p[m] - line))


def test_the_prediction_is_the_run_of_the_scenario_a_user_writes(tmp_path: Path) -> None:
    # the shipped fit of hidden plant 7 and its design: the prediction's ratio at 400 rpm is the
    # ratio of the two scenarios a user writes (mode 1, and mode 2 with mode2_design = the fit)
    fit = IDENTIFIED / "hidden_plant_7_fit.toml"
    design = Design.from_json(IDENTIFIED / "hidden_plant_7_design.json")
    (tmp_path / "d.json").write_text(json.dumps({k: v for k, v in design.to_dict().items() if k != "mode2"}))
    seed = NOISE_SEEDS[1]  # one seed of the prediction's (the median over seeds: the test below)
    predicted = predict(str(fit), design, [("model-based", {})], seeds=[seed])
    plant = RIG.format(seed=seed, fit=fit, **parameter_set_noise(str(fit)))
    out = {mode: run(tmp_path, f"mode{mode}", rig=plant, mode=mode, design="d.json",
                     mode2=f'mode2_design = "{fit}"' if mode == 2 else "") for mode in (1, 2)}
    measured = {mode: json.loads((out[mode] / "summary.json").read_text())["checks"][0]["value"] for mode in (1, 2)}
    for mode in (1, 2):  # the check's figure is p_c's peak to peak about its line
        assert measured[mode] == pytest.approx(residual(out[mode]), rel=1e-9)
    assert predicted.residuals[("mode 1", seed, "400 rpm")] == pytest.approx(measured[1], rel=1e-12)
    assert predicted.ratios("model-based")["400 rpm"] == pytest.approx(measured[2] / measured[1], rel=1e-12)
    assert predicted.ratios("model-based")["400 rpm"] < 0.15  # mode 2 cancels on this plant
    assert predicted.fell_back == frozenset()


@pytest.mark.parametrize(("plant_set", "expected", "says"), [
    ("fit", {"p_c": 5.0e3, "p_o": 3.5e3}, "p_c 5 kPa, p_o 3.5 kPa (the fit's [identify] noise estimate)"),
    ("rig-fit", {"p_c": 2.0e3, "p_o": 2.0e3}, "2 kPa (the emulator's default"),
])
def test_the_prediction_runs_with_the_noise_the_fit_measured(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                            capsys: pytest.CaptureFixture[str], plant_set: str,
                                                            expected: dict[str, float], says: str) -> None:
    # a fit whose [identify] table reports 5 and 3.5 kPa: every run's emulator has that noise (a named
    # set reports none: the emulator's 2 kPa), and the printout says which
    fit = tmp_path / "fit.toml"
    text = (IDENTIFIED / "hidden_plant_7_fit.toml").read_text()
    text = re.sub(r"(?m)^noise_p_c = .*$", "noise_p_c = 5000.0", text)
    fit.write_text(re.sub(r"(?m)^noise_p_o = .*$", "noise_p_o = 3500.0", text))
    seen: list[dict[str, float]] = []

    class Recording(RigEmulator):
        def start(self) -> Recording:
            seen.append({k: self.noise_std[k] for k in ("p_c", "p_o")})
            return super().start()

    monkeypatch.setattr(session, "RigEmulator", Recording)
    monkeypatch.setattr(prediction, "DURATION", 0.1)  # the noise reaches the runs at any length
    monkeypatch.setattr(prediction, "WINDOW", 0.05)
    plant = str(fit) if plant_set == "fit" else plant_set
    predict(plant, load_default_design(), [], seeds=[1])  # mode 1's runs (mode 2's are made alike)
    assert seen == [expected] * len(prediction.SPEEDS_RPM)
    assert f"sensor noise: {says}" in capsys.readouterr().err


@pytest.fixture(scope="module")
def plant_13(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """Hidden plant 13 as a parameter-set file, and ``design --plant``'s stderr for it (the model-based
    candidate alone: what this plant does to another canceller is not this test's)."""
    tmp = tmp_path_factory.mktemp("predict_13")
    (tmp / "plant.toml").write_text(parameter_set_text(hidden_plant(13)))
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        assert main(["design", "--plant", str(tmp / "plant.toml"), "-o", str(tmp / "d.json"),
                     "--mode2-candidate", "model-based"]) == 0
    return tmp, err.getvalue()


def test_where_mode_2_is_predicted_worse_it_ships_as_mode_1_tick_for_tick(plant_13: tuple[Path, str]) -> None:
    tmp, err = plant_13
    choice = Design.from_json(tmp / "d.json").mode2
    assert choice is not None and choice.candidate == AS_MODE_1 and dict(choice.parameters) == {"mode": 1}
    assert choice.plant_sha256 == plant_digest(load_parameter_set(str(tmp / "plant.toml")))  # tied to its plant
    assert min(choice.score(name) for name in choice.predicted) > 1.0  # every candidate worse, or it fell back
    warnings = [line for line in err.splitlines() if "warning" in line]
    assert len(warnings) == 1 and warnings[0].endswith("mode 2 ships as mode 1"), err
    # the user's scenario in mode 2 with the design and the fit runs mode 1, tick for tick
    design = json.loads((tmp / "d.json").read_text())
    (tmp / "raw.json").write_text(json.dumps({k: v for k, v in design.items() if k != "mode2"}))
    plant, mode2 = FMU.format(fit=tmp / "plant.toml"), 'mode2_design = "plant.toml"'
    mode1 = columns(run(tmp, "mode1", rig=plant, mode=1, design="d.json", mode2=""))
    shipped = columns(run(tmp, "shipped", rig=plant, mode=2, design="d.json", mode2=mode2))
    said = [line.strip() for line in (tmp / "shipped" / "stdout.txt").read_text().splitlines() if "note:" in line]
    assert len(said) == 1 and said[0].startswith("note: mode 2 runs as mode 1: the design ") and "d.json" in said[0]
    summary = json.loads(next((tmp / "shipped").glob("*/summary.json")).read_text())
    assert summary["notes"] == [said[0].removeprefix("note: ")] and summary["controller_parameters"]["mode"] == 1
    raw = columns(run(tmp, "raw", rig=plant, mode=2, design="raw.json", mode2=mode2))
    for name in ("plant.p_c [Pa]", "plant.p_o [Pa]", "controller.u_v [V]"):
        np.testing.assert_array_equal(shipped[name], mode1[name])
    assert np.max(np.abs(raw["controller.u_v [V]"] - mode1["controller.u_v [V]"])) > 0.1  # mode 2 itself differs


@pytest.mark.parametrize(("options", "says"), [
    (["--mode2-candidate", "afc:nope=1"], "--mode2-candidate 'afc:nope=1': the controller FMU has no parameter 'nope'"),
    (["--mode2-candidate", "slow:adapt_gain=-3"], "--mode2-candidate 'slow': controller.parameters.adapt_gain: "),
    (["--mode2-candidate", "slow:adapt_gain"], "'adapt_gain' is not PARAM=VALUE"),
    (["--mode2-candidate", "slow:adapt_gain=fast"], "adapt_gain = 'fast' is not a number"),
    (["--mode2-candidate", "mode 1"], "a candidate needs a name (not 'mode 1')"),
    (["--mode2-candidate", "a", "--mode2-candidate", "a:adapt_gain=0"], "'a' given more than once"),
])
def test_a_bad_candidate_exits_2_with_one_line_before_any_run(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                              options: list[str], says: str) -> None:
    assert main(["design", "--plant", str(IDENTIFIED / "hidden_plant_7_fit.toml"), "-o", str(tmp_path / "d.json"),
                 *options]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith("smartbrake design: ") and says in err, err
    assert not (tmp_path / "d.json").exists()


def test_no_predict_and_candidates_need_a_plant(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for options in (["--no-predict"], ["--mode2-candidate", "a"]):
        assert main(["design", *options, "-o", str(tmp_path / "d.json")]) == 2
        assert capsys.readouterr().err == f"smartbrake design: {options[0]}: only with --plant\n"
    # with --no-predict the design ships the loop-aware mode 2 as it is, and nothing is run
    assert main(["design", "--plant", str(IDENTIFIED / "hidden_plant_7_fit.toml"), "-o", str(tmp_path / "d.json"),
                 "--no-predict"]) == 0
    assert "predicting" not in capsys.readouterr().err
    assert "mode2" not in json.loads((tmp_path / "d.json").read_text())


def _prediction(mode2: dict[str, list[dict[str, float]]], fell_back: set[tuple[str, int, str]] | None = None) -> Prediction:
    """A prediction with mode 1 at 100 kPa (200 rpm) and 200 kPa (400 rpm) for every seed, and
    each candidate's mode-2 residuals per seed (a list, seeds 1, 2, ...)."""
    seeds = tuple(range(1, len(next(iter(mode2.values()))) + 1))
    residuals = {("mode 1", seed, point): r for seed in seeds for point, r in (("200 rpm", 100.0), ("400 rpm", 200.0))}
    residuals |= {(name, seed, point): r for name, runs in mode2.items() for seed, run in zip(seeds, runs)
                  for point, r in run.items()}
    return Prediction("p.toml", seeds, residuals, frozenset(fell_back or ()),
                      {name: {"adapt_gain": float(k)} for k, name in enumerate(mode2)})


def test_the_choice_keeps_the_lowest_worst_speed_median_ratio_and_else_mode_1() -> None:
    # a: worst 0.5 (400 rpm); b: worst 0.3 -> b; each the median of three seeds (b's 1.5 at 400 rpm
    # with seed 3 is out-voted)
    two = _prediction({"a": [{"200 rpm": 10.0, "400 rpm": 100.0}] * 3,
                       "b": [{"200 rpm": 30.0, "400 rpm": 60.0}, {"200 rpm": 20.0, "400 rpm": 40.0},
                             {"200 rpm": 40.0, "400 rpm": 300.0}]})
    chosen = choose(two)
    assert (chosen.candidate, dict(chosen.parameters)) == ("b", {"adapt_gain": 1.0})
    assert chosen.predicted["b"] == {"200 rpm": 0.3, "400 rpm": 0.3} and chosen.score("a") == 0.5
    # b's guard fell back at 200 rpm with two of the three seeds: a, though its ratio is higher;
    # with one of three, b still
    fb = {("b", 1, "200 rpm"), ("b", 3, "200 rpm")}
    assert choose(_prediction({k: v for k, v in [("a", [{"200 rpm": 10.0, "400 rpm": 100.0}] * 3),
                                                  ("b", [{"200 rpm": 30.0, "400 rpm": 60.0}] * 3)]}, fb)).candidate == "a"
    assert choose(_prediction({"a": [{"200 rpm": 10.0, "400 rpm": 100.0}] * 3,
                               "b": [{"200 rpm": 30.0, "400 rpm": 60.0}] * 3}, {("b", 1, "200 rpm")})).candidate == "b"
    # every candidate worse than mode 1 at one speed, or fallen back: mode 1
    worse = choose(_prediction({"a": [{"200 rpm": 10.0, "400 rpm": 201.0}], "b": [{"200 rpm": 101.0, "400 rpm": 20.0}]}))
    assert (worse.candidate, dict(worse.parameters)) == (AS_MODE_1, {"mode": 1})
    fallen = choose(_prediction({"a": [{"200 rpm": 10.0, "400 rpm": 100.0}], "b": [{"200 rpm": 30.0, "400 rpm": 60.0}]},
                                {("a", 1, "400 rpm"), ("b", 1, "200 rpm")}))
    assert fallen.as_mode_1 and math.isinf(fallen.score("a")) and "every candidate's guard fell back" in fallen.why()


def test_the_choice_reaches_the_mode_2_design_a_scenario_applies(tmp_path: Path) -> None:
    # the design file keeps the choice; a plant's mode-2 design takes its parameters on top of
    # the loop-aware schedule, the paper's named design does not
    fit = str(IDENTIFIED / "hidden_plant_7_fit.toml")
    choice = Mode2Choice("slow", {"adapt_gain": 0.0}, {"slow": {"400 rpm": 0.5}}, {"slow": ("400 rpm",)}, "fit.toml")
    base = load_default_design()
    Design(**{**vars(base), "mode2": choice}).to_json(tmp_path / "d.json")
    read = Design.from_json(tmp_path / "d.json")
    assert read.mode2 == choice
    plain = named_mode2_design(fit, base=base)
    chosen = named_mode2_design(fit, base=read)
    assert plain["adapt_gain"] > 0.0 and chosen == {**plain, "adapt_gain": 0.0}
    assert named_mode2_design("paper", base=read) == named_mode2_design("paper", base=base)


def test_the_default_candidates_are_those_the_controller_fmu_has() -> None:
    names = [name for name, _ in prediction.candidates()]
    assert names[0] == "model-based"
    has_afc = "w2_afc" in prediction.CONTROLLER_PARAMETERS
    assert names == (["model-based", "afc"] if has_afc else ["model-based"])
