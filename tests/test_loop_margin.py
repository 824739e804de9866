"""``design --plant`` designs for the whole plant: its dead times and valve, not only its gains.

Hidden plant 4 has a long falling dead time (29.6 ms; rising 27.1 ms) and a lightly damped
rising valve (zeta 0.34). The paper's tuning for its gains is unstable on the rising linear
model, and the HydraulicBrake FMU with that design holds a 0.4 MPa step in a limit cycle (about
470 kPa peak to peak). The tuning :func:`robust_tuning` picks has the modulus margin on both
linear models, and the FMU (the independent truth: the nonlinear valve, switching between its
rising and falling dynamics and dead times) holds the step.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from smartbrake.cli import main
from smartbrake.controller.design import Design, design, load_default_design
from smartbrake.controller.loop_margin import MODULUS_MARGIN, _loop, directions, loop_margins, return_ratio, robust_tuning
from smartbrake.controller.plant_file import design_keywords
from smartbrake.fmu_src.parameter_sets import parameter_set_text
from smartbrake.hil.hidden_plant import hidden_plant

SEED = 4
#: A held 0.4 MPa step, its last second measured (peak to peak of p_c, linear detrend).
SCENARIO = """name = "hold-step"
duration = "2.5 s"
communication_step = "1 ms"

[plant]
kind = "fmu"
parameter_set = "plant.toml"

[controller]
mode = 1
design = "{design}"

[inputs.p_ref]
kind = "steps"
initial = 0
steps = [["0.1 s", "0.4 MPa"]]

[[checks]]
name = "held step p-p"
metric = "peak_to_peak"
signal = "p_c"
t_start = "1.5 s"
t_end = "2.5 s"
max = "10 MPa"
"""


def _held_peak_to_peak(tmp_path: Path, d: Design, name: str) -> float:
    d.to_json(tmp_path / f"{name}.json")
    scenario = tmp_path / f"{name}.toml"
    scenario.write_text(SCENARIO.format(design=f"{name}.json"))
    assert main(["run", str(scenario), "-o", str(tmp_path / name)]) == 0
    summary = json.loads(next((tmp_path / name).glob("*/summary.json")).read_text())
    return float(summary["checks"][0]["value"])


def test_the_paper_plant_keeps_the_paper_tuning() -> None:
    tuning = robust_tuning(design().inputs, {})
    assert tuning.slowdown == 1.0
    np.testing.assert_allclose(tuning.design.K, load_default_design().K, rtol=1e-12)
    assert tuning.design.inputs.tuning.startswith("the paper's tuning")
    assert all(m.holds for m in tuning.margins)


def test_the_return_ratio_is_the_closed_loops_own() -> None:
    """The return ratio computed piecewise (plant, then controller) equals the one of the whole
    loop's state space, and its closed loop is unstable exactly where the Nyquist curve says so."""
    plant = hidden_plant(SEED)
    d = design(**design_keywords(plant))
    w = np.array([3.0, 40.0, 400.0])
    for direction in directions(plant):
        A, B, C = _loop(d, plant, direction)
        z = np.exp(1j * w * d.inputs.Ts)
        whole = [-(C @ np.linalg.solve(zk * np.eye(A.shape[0]) - A, B)) for zk in z]
        np.testing.assert_allclose(return_ratio(d, plant, direction, w), whole, rtol=1e-9)


def test_a_long_falling_dead_time_gets_a_tuning_with_margin_that_holds_a_step(tmp_path: Path) -> None:
    plant = hidden_plant(SEED)
    (tmp_path / "plant.toml").write_text(parameter_set_text(plant))
    old = design(**design_keywords(plant))
    assert not all(m.holds for m in loop_margins(old, plant))
    assert max(m.spectral_radius for m in loop_margins(old, plant)) > 1.0  # the rising model is unstable
    assert main(["design", "--plant", str(tmp_path / "plant.toml"), "-o", str(tmp_path / "new.json"), "--no-predict"]) == 0
    new = Design.from_json(tmp_path / "new.json")
    margins = loop_margins(new, plant)
    assert [m.direction for m in margins] == ["rising", "falling"]
    assert all(m.spectral_radius < 1.0 and m.modulus >= MODULUS_MARGIN for m in margins)
    assert "slowdown" in new.inputs.tuning and new.inputs.R > old.inputs.R
    # the FMU: the old tuning's limit cycle is several hundred kPa; the new design settles
    assert _held_peak_to_peak(tmp_path, old, "old") > 200e3
    assert _held_peak_to_peak(tmp_path, new, "new") < 20e3


@pytest.mark.parametrize("seed", [3, 13, 17])
def test_the_worst_hidden_plants_get_a_stable_loop_with_margin(seed: int) -> None:
    plant = hidden_plant(seed)
    tuning = robust_tuning(design(**design_keywords(plant)).inputs, plant)
    assert tuning.slowdown > 1.0
    assert all(m.holds for m in tuning.margins)


def test_a_plant_no_tuning_reaches_gets_the_largest_margin_and_says_so() -> None:
    plant = hidden_plant(SEED)
    tuning = robust_tuning(design(**design_keywords(plant)).inputs, plant, slowdowns=(1.0, 1.25))
    assert not tuning.holds  # neither is stable on the rising model (loop_margins above)
    assert tuning.design.inputs.tuning.startswith("slowdown") and "SHORT of the required 0.4" in tuning.design.inputs.tuning
