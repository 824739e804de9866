"""``smartbrake identify``: the fit finds a plant it was not told, and says what it cannot find.

The truth is independent of the fit: a plant drawn by :func:`hidden_plant` (or with an
added modulation), simulated by the plant FMU on the inputs of
``scenarios/identify_excitation.toml`` with the rig's sensor noise (seeded), then fitted
from the noisy pressures alone. The HIL path (emulator over CAN, lock-step) is
``tests/test_identify_e2e.py``.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import tomllib
from collections.abc import Sequence
from pathlib import Path

import can
import numpy as np
import pytest

from smartbrake.cli import main
from smartbrake.errors import InputError
from smartbrake.fmu_src.parameter_sets import load_parameter_set
from smartbrake.hil.codec import Codec
from smartbrake.hil.emulator import DEFAULT_NOISE
from smartbrake.hil.emulator_control import PeriodEndCodec
from smartbrake.hil.hidden_plant import hidden_plant
from smartbrake.hil import identify_cli
from smartbrake.hil.identify import Fit, PlantModel, identify, ljung_box, w2_fmu_parameters
from smartbrake.hil.identify_log import PlantLog, read_log
from smartbrake.hil.make_dbc import DBC_PATH
from smartbrake.hil.messages import RigFeedback, RigMessage, RigSetpoint, ValveCommand
from smartbrake.scenarios.files import scenario_files
from smartbrake.scenarios.load import load_scenario, validate
from smartbrake.scenarios.schema import MODE2_DESIGN_NAMES

import smartbrake.scenarios
from smartbrake.fmu_src import controller_defaults, fmu_cache

EXCITATION = Path(smartbrake.scenarios.__file__).parent / "identify_excitation.toml"
#: Relative tolerance of the issue's goal on every identifiable parameter, and the dead time's (s).
REL, DEAD = 0.03, 1e-3


def simulated_log(truth: dict, seed: int, u_v: np.ndarray, speed: np.ndarray, step: float = 1e-3) -> PlantLog:
    """The plant FMU at ``truth`` on these inputs, with the rig's sensor noise."""
    t = np.arange(len(u_v)) * step
    clean = PlantLog("simulated", t, u_v, speed, np.zeros_like(t), np.zeros_like(t), 0)
    model = PlantModel(clean)
    try:
        p_c, p_o = model.simulate(truth)
    finally:
        model.close()
    rng = np.random.default_rng(seed)
    return PlantLog("simulated", t, u_v, speed, p_c + rng.normal(0, DEFAULT_NOISE["p_c"], len(t)),
                    p_o + rng.normal(0, DEFAULT_NOISE["p_o"], len(t)), 0)


def excitation_inputs() -> tuple[np.ndarray, np.ndarray]:
    scenario = load_scenario(EXCITATION)
    t = np.arange(scenario.steps() + 1) * scenario.communication_step
    return scenario.inputs.u_v.evaluate(t), scenario.inputs.shaft_speed_profile().evaluate(t)


def write_csv(log: PlantLog, path: Path) -> Path:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time [s]", "controller.u_v [V]", "input.shaft_speed [rad/s]", "plant.p_c [Pa]", "plant.p_o [Pa]"])
        w.writerows(zip(log.t, log.u_v, log.shaft_speed, log.p_c, log.p_o, strict=True))
    return path


def test_w2_mapping_reproduces_the_fmus_disturbance() -> None:
    """The Cartesian harmonics -> (A, phi, m, pad) mapping against the FMU's w2 formula."""
    A, phi, m, pad, n = 1.5e5, 0.7, 0.25, -1.1, 1.0
    a1, b1 = A * math.cos(phi), A * math.sin(phi)
    # -(A m / 2) cos(2 th + phi - pad) = a2 sin(2 th) + b2 cos(2 th)
    a2, b2 = 0.5 * A * m * math.sin(phi - pad), -0.5 * A * m * math.cos(phi - pad)
    got = w2_fmu_parameters(a1, b1, a2, b2)
    th = np.linspace(0.0, 20.0, 500)
    fmu = A * (1 + m * np.sin(th - pad)) * np.sin(n * th + phi)
    mine = got["w2_amplitude"] * (1 + got["w2_modulation"] * np.sin(th - got["w2_pad_angle"])) * np.sin(
        n * th + got["w2_phase"])
    assert mine == pytest.approx(fmu, abs=1e-6 * A)
    assert got["w2_second_harmonic_amplitude"] == pytest.approx(A * m / 2)


def test_identify_finds_a_hidden_plant_with_a_modulated_w2() -> None:
    truth = {**hidden_plant(3), "w2_phase": 0.6, "w2_modulation": 0.2, "w2_pad_angle": 0.9}
    u_v, speed = excitation_inputs()
    fit = identify(simulated_log(truth, 11, u_v, speed))
    for name in ("k_pc", "k_po", "k_dc", "u_zero", "valve_omega", "valve_zeta", "valve_zeta_fall", "w2_amplitude",
                 "w2_order"):
        assert fit.values[name] == pytest.approx(truth.get(name, 1.0 if name == "w2_order" else 7.0), rel=REL), name
    for name in ("dead_time", "dead_time_fall"):
        assert abs(fit.values[name] - truth[name]) < DEAD, name
    assert fit.values["w2_modulation"] == pytest.approx(0.2, abs=0.01)
    assert fit.values["w2_pad_angle"] == pytest.approx(0.9, abs=0.05)
    assert fit.values["w2_phase"] == pytest.approx(truth["w2_phase"], abs=0.01)
    assert fit.values["w2_second_harmonic_amplitude"] == pytest.approx(0.2 * 1.5e5 / 2, rel=REL)
    # the residual is the noise, and white
    assert fit.rms["p_c"] == pytest.approx(DEFAULT_NOISE["p_c"], rel=0.05)
    assert fit.ljung_box["p_c"][1] > 0.01 and fit.ljung_box["p_o"][1] > 0.01
    # the 95 % intervals cover the truth for nearly every parameter
    checked = [n for n in ("k_pc", "k_po", "k_dc", "dead_time", "dead_time_fall", "valve_omega", "valve_zeta",
                           "valve_zeta_fall", "w2_phase", "w2_modulation", "w2_pad_angle") if n in truth]
    covered = [n for n in checked if fit.ci95[n][0] <= truth[n] <= fit.ci95[n][1]]
    assert len(covered) >= len(checked) - 2, set(checked) - set(covered)
    # w1 apart from u_zero only where a pressure stays at commands below the valve's zero
    # (here w2's constant at standstill holds one); the truth is 0
    assert set(fit.unidentified) <= {"w1"}
    if "w1" not in fit.unidentified:
        assert fit.ci95["w1"][0] - 0.01 <= 0.0 <= fit.ci95["w1"][1] + 0.01


def test_identify_cli_warns_once_per_parameter_the_log_cannot_identify(tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    """Rising steps at standstill only: no falling dead time or damping, no w2."""
    u_v = np.full(3001, 7.0)
    for at, volts in ((300, 8.0), (1100, 9.0), (1900, 9.5)):
        u_v[at:] = volts
    truth = hidden_plant(4)
    log = simulated_log({**truth, "w2_amplitude": 0.0}, 5, u_v, np.zeros_like(u_v))
    fit_file = tmp_path / "fit.toml"
    assert main(["identify", str(write_csv(log, tmp_path / "timeseries.csv")), "-o", str(fit_file)]) == 0
    err = capsys.readouterr().err
    warned = [line.split(" not identifiable")[0].rsplit(" ", 1)[1] for line in err.splitlines() if "warning:" in line]
    assert sorted(warned) == sorted({"dead_time_fall", "valve_zeta_fall", "w1", "w2_order", "w2_amplitude", "w2_phase",
                                     "w2_modulation", "w2_pad_angle", "w2_second_harmonic_amplitude",
                                     "w2_second_harmonic_phase"})
    values = load_parameter_set(str(fit_file))
    assert float(values["k_dc"]) == pytest.approx(truth["k_dc"], rel=REL)
    assert abs(float(values["dead_time"]) - truth["dead_time"]) < DEAD
    assert (tmp_path / "fit.png").stat().st_size > 10_000
    # and the design takes the file (--no-predict: this plant has no w2 for mode 2 to cancel)
    assert main(["design", "--plant", str(fit_file), "-o", str(tmp_path / "design.json"), "--no-predict"]) == 0
    assert "mode 2: loop-aware" in capsys.readouterr().out


def test_identify_cli_takes_the_plant_fmu_and_no_plots_as_simulate_does(tmp_path: Path,
                                                                        capsys: pytest.CaptureFixture[str]) -> None:
    """``--plant-fmu`` (as simulate's, hil's, rig's) is the FMU fitted; ``--no-plots`` (as run's) writes no PNG."""
    u_v = np.full(1201, 7.0)
    u_v[200:], u_v[700:] = 8.5, 9.0
    truth = hidden_plant(4)
    log = write_csv(simulated_log({**truth, "w2_amplitude": 0.0}, 5, u_v, np.zeros_like(u_v)), tmp_path / "ts.csv")
    fit_file = tmp_path / "fit.toml"
    assert main(["identify", str(log), "-o", str(fit_file), "--no-plots",
                 "--plant-fmu", str(fmu_cache.fmu(fmu_cache.PLANT))]) == 0
    assert capsys.readouterr().out.splitlines()[-1].startswith(f"wrote {fit_file}: residual RMS")
    assert [p.name for p in tmp_path.iterdir() if p.suffix == ".png"] == []
    assert float(load_parameter_set(str(fit_file))["k_dc"]) == pytest.approx(truth["k_dc"], rel=REL)


@pytest.mark.parametrize(("args", "message"), [
    (["-o", "{tmp}/fit.json"], "-o/--output: {tmp}/fit.json must end in .toml (a parameter-set file)"),
    (["-o", "{tmp}/fit.toml", "--plot", "{tmp}/f.png", "--no-plots"],
     "--plot {tmp}/f.png: give a plot file or --no-plots, not both"),
    (["-o", "{tmp}/fit.toml", "--fmu", "{tmp}/p.fmu"], "unrecognized arguments: --fmu"),
    (["-o", "{tmp}/fit.toml", "--plant-fmu"], "argument --plant-fmu: expected one argument"),
])
def test_identify_cli_bad_options_are_one_line_as_every_verbs(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                               args: list[str], message: str) -> None:
    """``smartbrake identify: ...``, as the dispatcher prints every verb's InputError (it was ``...: error: ...``)."""
    log = tmp_path / "timeseries.csv"
    log.write_text("time [s]\n0\n")
    assert main(["identify", str(log), *(a.format(tmp=tmp_path) for a in args)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("smartbrake identify: ") and message.format(tmp=tmp_path) in err[0], err
    assert list(tmp_path.iterdir()) == [log]


FULL = "time [s],controller.u_v [V],input.shaft_speed [rad/s],plant.p_c [Pa],plant.p_o [Pa]"


@pytest.mark.parametrize(("header", "rows", "message"), [
    ("time [s],controller.u_v [V],input.shaft_speed [rad/s],plant.p_c [Pa]", 200, "no p_o column"),
    (FULL.replace("p_c [Pa]", "p_c [MPa]"), 200, "in 'MPa', expected 'Pa'"),
    (FULL, 60, "60 samples; the fit needs at least 100"),
])
def test_identify_cli_bad_log_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                     header: str, rows: int, message: str) -> None:
    path = tmp_path / "timeseries.csv"
    n = header.count(",") + 1
    path.write_text(header + "\n" + "".join(",".join([f"{k * 1e-3:g}"] + ["0"] * (n - 1)) + "\n" for k in range(rows)))
    assert main(["identify", str(path), "-o", str(tmp_path / "fit.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and str(path) in err[0]


@pytest.mark.parametrize(("text", "message"), [
    ("", ": cannot read the log (the file is empty)"),
    (FULL + "\n", ": the log has a header and no rows"),
    (FULL + "\n0,1,0,0,0\n0.001,1,0,0\n", ", line 3: 4 cells, the header has 5 columns"),
    (FULL + "\n0,1,0,0,0\n0.001,1,0,x,0\n", ", line 3: 'plant.p_c [Pa]' is 'x', not a number"),
])
def test_a_malformed_log_is_named_by_its_line_in_one_line_and_exit_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, message: str) -> None:
    path = tmp_path / "timeseries.csv"
    path.write_text(text)
    assert main(["identify", str(path), "-o", str(tmp_path / "fit.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"smartbrake identify: {path}{message}"], err
    assert list(tmp_path.iterdir()) == [path]


def test_a_rig_log_is_aligned_as_the_rig_received_it(tmp_path: Path) -> None:
    """Lock-step feedback answers the command of its own row (shift 1); the speed set point
    goes out every 10 ms, DBC-quantized, and acts a period after the valve command."""
    path = tmp_path / "timeseries.csv"
    rows = ["time [s],controller.u_v [V],input.shaft_speed [rad/s],plant.p_c [Pa],plant.p_o [Pa],plant.loop_delay [s]"]
    rows += [f"{k * 1e-3:g},7.00013,{20.944 if k >= 100 else 0.0},0,0,0.001" for k in range(300)]
    path.write_text("\n".join(rows) + "\n")
    log = read_log(path)
    assert log.feedback_shift == 1
    assert log.u_v[0] == pytest.approx(7.0002)  # 0.2 mV resolution
    assert log.shaft_speed[100] == 0.0 and log.shaft_speed[101] == pytest.approx(20.94)


def test_the_schemas_mode2_names_are_the_designs() -> None:
    assert MODE2_DESIGN_NAMES == controller_defaults.MODE2_DESIGN_NAMES


def blf_of(path: Path, frames: list[tuple[RigMessage | can.Message, bool]], times: Sequence[float] | None = None
           ) -> Path:
    """A CAN log of ``frames`` (a message and whether it was received), E2E-protected as on the bus,
    at ``times`` (s; default 1 ms apart)."""
    master, rig = Codec(), Codec()
    writer = can.BLFWriter(str(path))
    for k, (value, rx) in enumerate(frames):
        frame = value if isinstance(value, can.Message) else (rig if rx else master).encode(value)
        frame.timestamp, frame.is_rx = 1.0 + (1e-3 * k if times is None else times[k]), rx
        writer.on_message_received(frame)
    writer.stop()
    return path


def write_blf(path: Path, commands: int, setpoints: bool = True) -> Path:
    """A lock-step rig's CAN log of ``commands`` periods: set point, command, its answer, the
    emulator's end of the period."""
    frames: list[tuple[RigMessage | can.Message, bool]] = []
    period_end = PeriodEndCodec()
    for k in range(commands):
        if setpoints and k % 10 == 0:
            frames.append((RigSetpoint(0.0, True), False))
        frames.append((ValveCommand(7.0, True, k % 256), False))
        frames.append((RigFeedback(0.0, 0.0, 0, k % 256), True))
        frames.append((period_end.encode(k), True))
    return blf_of(path, frames)


@pytest.mark.parametrize(("commands", "setpoints", "args", "message"), [
    (300, True, [], "a BLF log is decoded through the rig's DBC: give --dbc FILE"),
    (300, True, ["--dbc", "{renamed}"], "no signal RigSetpoint.ShaftSpeedSetpoint"),
    (300, True, ["--dbc", "{missing}"], "--dbc: {missing}: no such file"),
    (50, True, ["--dbc", "{dbc}"], "50 enabled ValveCommand frames (id 0x100); the fit needs at least 100"),
    (300, False, ["--dbc", "{dbc}"], "no RigSetpoint frame (id 0x110): no shaft speed in the log"),
    (300, True, ["--dbc", "{no_feedback}"], "no RigFeedback frame (id 0x7ff) answers a ValveCommand"),
])
def test_identify_cli_bad_blf_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                     commands: int, setpoints: bool, args: list[str],
                                                     message: str) -> None:
    blf = write_blf(tmp_path / "can.blf", commands, setpoints)
    names = {"dbc": str(DBC_PATH), "missing": str(tmp_path / "nosuch.dbc"), "renamed": str(tmp_path / "renamed.dbc"),
             "no_feedback": str(tmp_path / "moved.dbc")}
    (tmp_path / "renamed.dbc").write_text(DBC_PATH.read_text().replace("ShaftSpeedSetpoint", "ShaftSpeedTarget"))
    # RigFeedback under another frame id: the log's feedback frames are not it
    (tmp_path / "moved.dbc").write_text(DBC_PATH.read_text().replace("BO_ 257 ", "BO_ 2047 ").replace(" 257 ", " 2047 "))
    assert main(["identify", str(blf), "-o", str(tmp_path / "fit.toml"), *(a.format(**names) for a in args)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message.format(**names) in err[0], err
    assert not (tmp_path / "fit.toml").exists()


def test_a_blf_frame_the_dbc_cannot_decode_is_one_line_and_exit_2(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    short = can.Message(arbitration_id=Codec().frame_id("ValveCommand"), is_extended_id=False,
                        data=b"\x01\x02")  # a ValveCommand of 2 bytes, not 5
    blf = blf_of(tmp_path / "can.blf", [(short, False)])
    assert main(["identify", str(blf), "--dbc", str(DBC_PATH), "-o", str(tmp_path / "fit.toml")]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"smartbrake identify: {blf}: cannot read the BLF log (Wrong data size: 2 instead of 5 bytes)"]


def test_a_blf_log_has_one_row_per_command_and_its_answer(tmp_path: Path) -> None:
    """The rows of a lock-step BLF: the command, the set point sent before it, the feedback answering it."""
    log = read_log(write_blf(tmp_path / "can.blf", 300), DBC_PATH)
    assert len(log.t) == 300 and log.step == pytest.approx(1e-3) and log.feedback_shift == 1
    assert np.all(log.u_v == 7.0) and np.all(log.shaft_speed == 0.0)
    csv_log = write_csv(PlantLog("x", log.t, log.u_v, log.shaft_speed, log.p_c, log.p_o, 0), tmp_path / "t.csv")
    with pytest.raises(InputError, match="only a BLF log is decoded through a DBC"):
        read_log(csv_log, DBC_PATH)


def test_a_blf_row_holds_the_answer_to_its_own_command_whenever_it_came(tmp_path: Path) -> None:
    """Real time: an answer that comes after the next command (still its command's row), a
    reordered, a corrupted and a foreign one (not used: the row before's held), by script."""
    frames: list[tuple[RigMessage | can.Message, bool]] = []

    def answer(k: int, echo: int | None = None) -> RigFeedback:
        return RigFeedback(1.0e3 * k, 2.0e3 * k, 0, k % 256 if echo is None else echo)

    expected = []
    for k in range(120):
        if k % 10 == 0:
            frames.append((RigSetpoint(0.0, True), False))
        frames.append((ValveCommand(7.0, True, k), False))
        if k == 11:  # command 10's answer came after command 11 was sent: still row 10's
            frames += [(answer(10), True), (answer(11), True)]
        elif k == 20:  # a reordered answer to the command before: not used
            frames += [(answer(20), True), (answer(19), True)]
        elif k == 30:  # a corrupted answer (wrong CRC): not used
            corrupted = Codec().encode(answer(30))
            corrupted.data[0] ^= 0xFF
            frames.append((corrupted, True))
        elif k == 40:  # echoes a sequence that was never sent: not used
            frames.append((answer(40, echo=200), True))
        elif k != 10:
            frames.append((answer(k), True))
        expected.append({30: 29, 40: 39}.get(k, k))
    log = read_log(blf_of(tmp_path / "can.blf", frames), DBC_PATH)
    assert log.feedback_shift == 0  # real time (no EmulatorPeriodEnd), stated nothing: sampled on arrival
    assert list(log.p_c) == [1.0e3 * k for k in expected] and list(log.p_o) == [2.0e3 * k for k in expected]


def test_the_identified_scenarios_validate_and_use_the_shipped_fit() -> None:
    """``scenarios/identified/``: the end-to-end goals as checks, on the fit shipped beside them
    (``tests/test_identify_e2e.py`` checks that the flow still makes that fit and design)."""
    folder = EXCITATION.parent / "identified"
    paths = scenario_files([folder])
    assert [p.name for p in paths] == ["mode2_hidden_plant_7.toml", "tracking_hidden_plant_7.toml"]
    for path in paths:
        assert [str(problem) for problem in validate(path)] == []
        scenario = load_scenario(path)
        design = scenario.controller.design
        assert scenario.plant.hidden_plant == 7
        assert isinstance(design, Path) and design.resolve() == (folder / "hidden_plant_7_design.json").resolve()
    mode2 = load_scenario(paths[0]).controller.mode2_design
    assert mode2 is not None and Path(mode2).resolve() == (folder / "hidden_plant_7_fit.toml").resolve()


def test_identify_cli_a_fit_whose_residual_is_not_finite_is_one_line_exit_2_and_no_fit_toml(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    """It printed ``wrote fit.toml`` and exited 2 without a word. Now FIT.toml is not written (no untrue
    result under the name a scenario takes); the fit is kept to look at as FIT.failed.toml, which says why."""
    u_v = np.full(1201, 7.0)
    u_v[200:], u_v[700:] = 8.5, 9.0
    log = write_csv(simulated_log({**hidden_plant(4), "w2_amplitude": 0.0}, 5, u_v, np.zeros_like(u_v)),
                    tmp_path / "ts.csv")

    def diverged(*args: object, **kwargs: object) -> Fit:  # the real fit, as if the FMU had not followed the log
        fit = identify(*args, **kwargs)  # type: ignore[arg-type]
        return dataclasses.replace(fit, rms={**fit.rms, "p_c": math.nan})

    monkeypatch.setattr(identify_cli, "identify", diverged)
    fit_file = tmp_path / "fit.toml"
    assert main(["identify", str(log), "-o", str(fit_file)]) == 2
    captured = capsys.readouterr()
    kept, plot = tmp_path / "fit.failed.toml", tmp_path / "fit.failed.png"
    assert captured.err.splitlines()[-1] == (
        f"smartbrake identify: {log}: the fit's residual RMS is not finite (p_c nan Pa): the plant FMU did not "
        f"follow the log; {fit_file} not written, the failed fit is in {kept} and {plot}")
    assert "wrote" not in captured.out and not fit_file.exists()
    assert kept.read_text().startswith("# NOT A FIT, kept to look at: the fit's residual RMS is not finite")
    assert math.isnan(tomllib.loads(kept.read_text())["identify"]["residual_rms_p_c"]) and plot.stat().st_size > 10_000
    # what is on disk stays true: a good fit removes the earlier failed one's files and says so ...
    monkeypatch.setattr(identify_cli, "identify", identify)
    assert main(["identify", str(log), "-o", str(fit_file)]) == 0
    assert capsys.readouterr().out.splitlines()[-1].endswith(f"; removed an earlier failed fit's {kept} and {plot}")
    assert not kept.exists() and not plot.exists()
    good = fit_file.read_text()
    assert "NOT A FIT" not in good and math.isfinite(tomllib.loads(good)["identify"]["residual_rms_p_c"])
    # ... and a later failed fit leaves the good one as it was (nothing lost), saying it is an earlier fit's
    monkeypatch.setattr(identify_cli, "identify", diverged)
    assert main(["identify", str(log), "-o", str(fit_file)]) == 2
    assert capsys.readouterr().err.splitlines()[-1].endswith(
        f"; {fit_file} not written ({fit_file} and {tmp_path / 'fit.png'} there are an earlier fit's), the failed "
        f"fit is in {kept} and {plot}")
    assert fit_file.read_text() == good and kept.exists()


def test_the_whiteness_test_of_a_residual_that_is_exactly_zero_is_nan_not_a_crash() -> None:
    """A noise-free lock-step log of the plant FMU is fitted exactly (``smartbrake hil --lockstep`` then
    ``identify``): the residual is all zeros, and the Ljung-Box test divided by its zero variance (a
    traceback). It has nothing to test: NaN. A residual with a lag-1 correlation still gives the statistic."""
    q, p = ljung_box(np.zeros(200))
    assert math.isnan(q) and math.isnan(p)
    r = np.tile([1.0, -1.0], 100)  # autocorrelation -1, 1, -1, ... at lags 1, 2, ...: Q by hand
    lags = 10
    q, p = ljung_box(r, lags)
    n = len(r)
    acf = [sum(r[k:] * r[:-k]) / sum(r * r) for k in range(1, lags + 1)]
    assert q == pytest.approx(n * (n + 2) * sum(a * a / (n - k) for k, a in enumerate(acf, 1))) and p < 1e-10
