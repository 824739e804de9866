"""The whole user flow, from a rig to its controller, against the emulated rig in lock-step.

The emulator runs a plant with hidden parameters (:func:`hidden_plant`, seed 7: k_pc,
k_po, k_dc within +-30 %, dead times 15-30 ms, a second-order valve) and the rig's sensor
noise. Then, as a user would:

1. ``smartbrake run`` the shipped ``identify_excitation.toml`` against it;
2. ``smartbrake identify`` its ``timeseries.csv`` -> ``fit.toml`` (and its ``can.blf``
   through the DBC: the same fit; both the fit and the design are the ones shipped in
   ``scenarios/identified/``, whose scenarios check the goals below);
3. ``smartbrake design --plant fit.toml`` -> ``fit.json`` (and the mode-2 schedule);
4. the tracking and mode-2 scenarios, with that design, pass against the emulator.

Goals (issue 15): the mode-2 residual is at most 0.15 x mode 1's, and the tracking RMS at
most 1.2 x what the design for the true plant gives on it (the truth written as a
parameter-set file, designed by the same command). Everything is lock-step, so no figure
depends on this machine's timing. ``pytest -s`` prints the figures.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

import smartbrake.scenarios
from scenario_texts import W2
from smartbrake.cli import main
from smartbrake.fmu_src.parameter_sets import load_parameter_set, parameter_set_text
from smartbrake.hil.hidden_plant import hidden_plant
from smartbrake.hil.codec import resolution
from smartbrake.hil.identify_log import read_log
from smartbrake.hil.make_dbc import DBC_PATH

SCENARIOS = Path(smartbrake.scenarios.__file__).parent
IDENTIFIED = SCENARIOS / "identified"
SEED = 7
RIG = f"""[plant]
kind = "rig"
emulator = true
real_time = false
transport = "virtual"
noise_seed = {SEED}
hidden_plant = {SEED}
"""
TRACKING = """name = "{name}"
duration = "2.5 s"
communication_step = "1 ms"
{rig}
[controller]
mode = 1
design = "{design}"

[inputs.p_ref]
kind = "steps"
initial = 0
steps = [["0.5 s", "0.2 MPa"], ["1.5 s", "0.4 MPa"]]

[[checks]]
name = "tracking RMS"
metric = "rms_error"
t_start = "0.5 s"
max = "60 kPa"

[[checks]]
name = "steady state at 0.4 MPa"
metric = "steady_state_error"
t_start = "2.1 s"
min = "-10 kPa"
max = "10 kPa"

[[checks]]
name = "no limit cycle at 0.4 MPa"
metric = "peak_to_peak"
signal = "p_c"
t_start = "2.1 s"
t_end = "2.5 s"
max = "100 kPa"
"""


def numbers(tree: object) -> list[float]:
    """Every number of a JSON document, in order."""
    if isinstance(tree, dict):
        return [x for v in tree.values() for x in numbers(v)]
    if isinstance(tree, list):
        return [x for v in tree for x in numbers(v)]
    return [float(tree)] if isinstance(tree, int | float) and not isinstance(tree, bool) else []


def run(path: Path, out: Path, *options: str) -> dict:
    code = main(["run", str(path), "-o", str(out), *options])
    (summary,) = out.glob("*/summary.json")
    data = json.loads(summary.read_text())
    assert code == 0, [c for c in data["checks"] if not c["passed"]] or data.get("error")
    return data


def metric(summary: dict, name: str) -> float:
    (check,) = [c for c in summary["checks"] if c["name"] == name]
    return float(check["value"])


def test_from_the_rig_to_its_controller(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    excitation = (SCENARIOS / "identify_excitation.toml").read_text()
    rig_block = excitation[excitation.index("\n[plant]\n") + 1:excitation.index("\n[controller]\n") + 1]
    (tmp_path / "excitation.toml").write_text(excitation.replace(rig_block, RIG + "\n"))
    run(tmp_path / "excitation.toml", tmp_path / "excitation", "--mf4")
    (log,) = (tmp_path / "excitation").glob("*/timeseries.csv")
    # the run's MF4 holds the same log (float32 channels: the valve command within one DBC quantum)
    csv_log, mf4_log = read_log(log), read_log(log.with_suffix(".mf4"))
    assert mf4_log.feedback_shift == csv_log.feedback_shift == 1
    assert mf4_log.p_c == pytest.approx(csv_log.p_c) and mf4_log.u_v == pytest.approx(csv_log.u_v, abs=2.1e-4)

    assert main(["identify", str(log), "-o", str(tmp_path / "fit.toml")]) == 0
    # the run's CAN log, decoded through the DBC, gives the same fit (its rows are the commands
    # and their answers: the CSV's from its second row, the valve command to the DBC's resolution)
    blf = log.with_name("can.blf")
    blf_log = read_log(blf, DBC_PATH)
    rows = slice(1, len(blf_log.t) + 1)
    assert blf_log.feedback_shift == 1 and len(blf_log.t) == len(csv_log.t) - 1
    assert np.array_equal(blf_log.p_c, csv_log.p_c[rows]) and np.array_equal(blf_log.p_o, csv_log.p_o[rows])
    assert np.array_equal(blf_log.shaft_speed, csv_log.shaft_speed[rows])
    quantum = resolution("ValveCommand", "ValveVoltage")
    assert np.max(np.abs(blf_log.u_v - csv_log.u_v[rows])) <= 1.001 * quantum
    assert main(["identify", str(blf), "--dbc", str(DBC_PATH), "-o", str(tmp_path / "fit_blf.toml")]) == 0
    fitted, from_blf = (load_parameter_set(str(tmp_path / f)) for f in ("fit.toml", "fit_blf.toml"))
    intervals = tomllib.loads((tmp_path / "fit.toml").read_text())["identify"]["ci95"]
    for name, (lo, hi) in intervals.items():
        if name in fitted:
            assert abs(float(from_blf[name]) - float(fitted[name])) <= 0.05 * (hi - lo) / 2, name
    # the shipped scenarios/identified/ fit and design are this flow's (they check its goals)
    shipped_fit = load_parameter_set(str(IDENTIFIED / "hidden_plant_7_fit.toml"))
    assert {k: float(v) for k, v in fitted.items()} == pytest.approx({k: float(v) for k, v in shipped_fit.items()},
                                                                    rel=1e-6, abs=1e-9)
    truth = hidden_plant(SEED)
    (tmp_path / "truth.toml").write_text(parameter_set_text(truth))
    # the fit's design as the user makes it (with the prediction of mode 2); the true plant's is
    # the tracking reference only
    for plant, predict in (("fit", []), ("truth", ["--no-predict"])):
        assert main(["design", "--plant", str(tmp_path / f"{plant}.toml"), "-o", str(tmp_path / f"{plant}.json"),
                     *predict]) == 0
    design, shipped_design = (json.loads(p.read_text()) for p in (tmp_path / "fit.json",
                                                                  IDENTIFIED / "hidden_plant_7_design.json"))
    # the controller's numbers; the mode 2 it ships is the prediction's, which depends on the
    # candidates the controller FMU has: here it is mode 2 (it meets the goal below), not mode 1
    assert "mode 1" not in (design["mode2"]["candidate"], shipped_design["mode2"]["candidate"])
    assert numbers({k: v for k, v in design.items() if k != "mode2"}) == pytest.approx(
        numbers({k: v for k, v in shipped_design.items() if k != "mode2"}), rel=1e-6, abs=1e-9)

    rms = {}
    for plant in ("fit", "truth"):
        path = tmp_path / f"tracking_{plant}.toml"
        path.write_text(TRACKING.format(name=f"tracking-{plant}", rig=RIG, design=f"{plant}.json"))
        rms[plant] = metric(run(path, tmp_path / f"tracking_{plant}"), "tracking RMS")
    residual = {}
    for mode, mode2 in ((1, ""), (2, 'mode2_design = "fit.toml"')):
        path = tmp_path / f"mode{mode}.toml"
        path.write_text(W2.format(name=f"w2-mode{mode}", rig=RIG, mode=mode, design="fit.json", mode2=mode2,
                                  bound="1 MPa"))
        residual[mode] = metric(run(path, tmp_path / f"mode{mode}"), "residual at 400 rpm")
    with capsys.disabled():
        print(f"\nend to end (hidden plant {SEED}): tracking RMS {rms['fit'] / 1e3:.2f} kPa with the fitted design, "
              f"{rms['truth'] / 1e3:.2f} kPa with the true plant's: ratio {rms['fit'] / rms['truth']:.3f} (goal <= 1.2); "
              f"w2 residual at 400 rpm mode 1 {residual[1] / 1e3:.1f} kPa, mode 2 {residual[2] / 1e3:.2f} kPa: "
              f"ratio {residual[2] / residual[1]:.3f} (goal <= 0.15)")
    assert rms["fit"] <= 1.2 * rms["truth"]
    assert residual[2] <= 0.15 * residual[1]
