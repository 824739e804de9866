"""The 2x harmonic's trial and the AFC (controller.cancellation, 9; docs/mode2-record.md, 9, *The trial on a
voltage-limited plant*): while ``U_2`` is on trial the AFC keeps its per-tick steps whatever the window, which follow the
1x that ``U_2`` moves through an asymmetric valve, where the window's mean square handed ``U_1`` to windows
that held it."""

from __future__ import annotations

import contextlib
import io
import sys
from pathlib import Path

import numpy as np
import pytest

from smartbrake.cli import main as cli_main
from smartbrake.controller.cancellation import design_mode2
from smartbrake.controller.design import Design
from smartbrake.controller.plant_file import loop_plant
from smartbrake.fmu_src.controller_defaults import default_mode2_design, design_parameters, named_mode2_design
from smartbrake.fmu_src.parameter_sets import load_parameter_set, parameter_set_text
from smartbrake.hil.hidden_plant import hidden_plant

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import w2_cancellation as bench
from mode2_replay import assert_ticks_as, replayed


@pytest.fixture(scope="module")
def plant_3(tmp_path_factory: pytest.TempPathFactory):
    """Hidden plant 3 (hil.hidden_plant) and the design ``smartbrake design --plant`` makes for its true
    parameters, with the AFC on the integrated w2 frequency (``w2_afc = 2``, what ships on the fits)."""
    tmp = tmp_path_factory.mktemp("plant_3")
    toml = tmp / "plant.toml"
    toml.write_text(parameter_set_text(hidden_plant(3)))
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli_main(["design", "--plant", str(toml), "-o", str(tmp / "design.json"), "--no-predict"]) == 0
    d = Design.from_json(tmp / "design.json")
    mode1 = design_parameters(d)
    controller = {**mode1, **named_mode2_design(str(toml), base=d), "w2_afc": 2}
    m2 = design_mode2(d, loop_plant=loop_plant(load_parameter_set(str(toml))))
    m2 = m2.with_adaptation(w2_afc=2)
    return hidden_plant(3), mode1, controller, m2


def test_after_a_speed_step_the_afc_follows_the_1x_the_2x_moves(fmu_dir: Path, plant_3) -> None:
    # 200 -> 400 rpm at 3 s, no noise: the 2x's trial at 400 rpm raises the 1x through the valve's
    # asymmetry while it lowers the 2x; judged on the raw mean square that window handed U_1 to
    # windows, which held it, and the run ended at 0.061 x mode 1 (0.038 now)
    plant, mode1, controller, m2 = plant_3
    r1 = bench.simulate(fmu_dir, 1, plant, rpm=400.0, duration=6.0, controller=mode1)
    r2 = bench.simulate(fmu_dir, 2, plant, rpm=lambda t: np.where(t < 3.0, 200.0, 400.0), duration=6.0,
                        controller=controller, record=("w2_afc_re", "w2_afc_im", "w2_harmonic2_re", "w2_harmonic2_im"))
    assert bench.residual(r2) < 0.05 * bench.residual(r1)
    assert abs(complex(r2["controller.w2_harmonic2_re"][-1], r2["controller.w2_harmonic2_im"][-1])) > 0.1  # the 2x on
    replay = replayed(m2, r2)
    assert_ticks_as(r2, "w2_afc", replay.u1, replay.u_v)


def test_on_trial_the_afc_steps_per_tick_whatever_the_window(fmu_dir: Path) -> None:
    # the goal table's paper design on the rig-fit plant at 200 rpm, its default adaptation (windows, the 2x)
    # with w2_afc = 2: while U_2 is on trial the AFC keeps its per-tick steps whatever the window; where a
    # window less its mean and 1x above its p0's handed U_1 to windows, the run ended at 0.218 x mode 1
    # (above the goal 0.2), 0.181 now; the Python twin ticks as the FMU
    settings = {**bench.ADAPTIVE_VARIANTS["identification + 2x harmonic (adapt_harmonics 2; the default)"], "w2_afc": 2}
    r1, r2 = bench.runs(fmu_dir, bench.rig_fit_parameters(), 200.0, settings, bench.ADAPTIVE_DURATION)
    assert bench.residual(r2) < 0.2 * bench.residual(r1)
    r = bench.simulate(fmu_dir, 2, bench.rig_fit_parameters(), rpm=200.0, duration=bench.ADAPTIVE_DURATION,
                       controller=settings, record=("w2_afc_re", "w2_afc_im"))
    replay = replayed(default_mode2_design().with_adaptation(**settings), r)
    assert_ticks_as(r, "w2_afc", replay.u1, replay.u_v)
