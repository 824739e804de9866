"""The 2x canceller's warm start across a speed move (controller.cancellation, 9; model.c harm_carry)."""

from __future__ import annotations

import contextlib
import io
import sys
from pathlib import Path

import numpy as np

from smartbrake.cli import main as cli_main
from smartbrake.controller.cancellation import design_mode2
from smartbrake.controller.design import Design
from smartbrake.controller.plant_file import loop_plant
from smartbrake.controller.reference_mode2 import Mode2Reference
from smartbrake.fmu_src.controller_defaults import design_parameters, named_mode2_design
from smartbrake.fmu_src.parameter_sets import load_parameter_set, parameter_set_text
from smartbrake.hil.hidden_plant import hidden_plant

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import w2_cancellation as bench  # noqa: E402

MPA = 1e6


def test_a_speed_move_carries_the_2x_to_where_it_converges(fmu_dir: Path, tmp_path: Path) -> None:
    # hidden plant 17 with the design `design --plant` makes for its true parameters (the 2x on, the
    # AFC on the integrated w2 frequency), no noise, 200 -> 400 rpm at 3 s: the 2x's trial passed
    # before the move, and its U_2 carried by G_2(200 rpm) / G_2(400 rpm) starts where U_2 ends up at
    # 400 rpm (the truth: U_2 at 4.5 s, 1.5 s of adaptation later): measured 0.19 of |U_2(4.5 s)| off,
    # where the restart at U_2 = 0 was 1.0 off. The FMU's U_2 and u_v are the Python reference's tick for tick.
    toml = tmp_path / "plant.toml"
    toml.write_text(parameter_set_text(hidden_plant(17)))
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli_main(["design", "--plant", str(toml), "-o", str(tmp_path / "design.json"), "--no-predict"]) == 0
    d = Design.from_json(tmp_path / "design.json")
    controller = {**design_parameters(d), **named_mode2_design(str(toml), base=d), "w2_afc": 2}
    assert controller["adapt_harmonics"] == 2
    r = bench.simulate(fmu_dir, 2, hidden_plant(17), rpm=lambda t: np.where(t < 3.0, 200.0, 400.0), duration=4.5,
                       controller=controller, record=("w2_harmonic2_re", "w2_harmonic2_im"))
    t = r["time"]
    u2 = r["controller.w2_harmonic2_re"] + 1j * r["controller.w2_harmonic2_im"]
    before, after, end = u2[np.searchsorted(t, 2.99)], u2[np.searchsorted(t, 3.02)], u2[-1]
    assert abs(before) > 0.02 and abs(end) > 0.02  # on at both speeds
    assert abs(after - end) < 0.3 * abs(end), (before, after, end)
    ref = Mode2Reference(design_mode2(d, loop_plant=loop_plant(load_parameter_set(str(toml)))).with_adaptation(w2_afc=2))
    u_v, u2_ref = [], []
    for p_ref, p_c, p_o, w in zip(r["input.p_ref"], r["plant.p_c"], r["plant.p_o"], r["input.shaft_speed"], strict=True):
        u_v.append(ref.tick(p_ref / MPA, p_c / MPA, p_o / MPA, w))
        u2_ref.append(complex(ref.harm_u[1][0], ref.harm_u[1][1]))
    assert np.max(np.abs(u2[1:] - np.array(u2_ref)[:-1])) < 1e-9
    assert np.max(np.abs(r["controller.u_v"][1:] - np.array(u_v)[:-1])) < 1e-9
