"""Mode 2 never worse than mode 1 after a change (issue 15; controller.cancellation, 7 and 8): the
identification's fall-back from windows the valve limits, when nothing better was measured."""

from __future__ import annotations

import contextlib
import io
import sys
from pathlib import Path

import numpy as np
import pytest

from smartbrake.cli import main as cli_main
from smartbrake.controller.cancellation import ID_FAILS, design_mode2
from smartbrake.controller.design import Design
from smartbrake.controller.plant_file import loop_plant
from smartbrake.controller.reference_mode2 import LoopIdentifier
from smartbrake.fmu_src.controller_defaults import default_mode2_design, design_parameters, named_mode2_design
from smartbrake.fmu_src.parameter_sets import load_parameter_set, parameter_set_text
from smartbrake.hil.hidden_plant import hidden_plant
from smartbrake.master.recorder import Result

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import w2_cancellation as bench
from mode2_replay import assert_ticks_as, replayed

E_OK = 0.01
#: the affine loop of the unit tests, E(x) = E0 + KAPPA x: E0 is mode 1's residual phasor (x = 0)
E0, KAPPA = 0.7 + 0.2j, -0.3 + 0.8j


def _windows(ident: LoopIdentifier, x0: complex, n: int, limited) -> list[complex]:
    """n windows of the identifier from x0 on the affine loop: the x of each."""
    x = [x0.real, x0.imag]
    xs = []
    for _ in range(n):
        xc = complex(*x)
        xs.append(xc)
        E = E0 + KAPPA * xc
        ident.point((E.real, E.imag), (KAPPA.real, KAPPA.imag), E_OK, 1.0, limited(xc), True, (0.0, 0.0), 10.0, x)
    return xs


def _warm() -> LoopIdentifier:
    """An identifier that knows kappa from a search at the last operating point, restarted warm."""
    ident = LoopIdentifier()
    _windows(ident, 0.3 + 0j, 4, lambda x: False)
    assert ident.kknown and complex(*ident.kap) == pytest.approx(KAPPA)
    ident.restart(False, True)
    return ident


def test_a_limited_point_better_than_mode_1_goes_halfway_towards_it_not_to_it() -> None:
    # the warm start's first window, the valve limiting it (|x| above 0.5) and no point measured: its
    # |E| is 0.2 |E0|, and E0 extrapolated by the known kappa says so. The failed step sends x halfway
    # towards mode 1 (0.34 V, not limited), not to mode 1 itself (x = 0), whose window is a cut of the
    # cancellation that swings above mode 1's residual (main went to 0 at once)
    x0 = -0.8 * E0 / KAPPA
    ident = _warm()
    xs = _windows(ident, x0, 2 * ID_FAILS, lambda x: abs(x) > 0.5)
    assert xs[1] == pytest.approx(0.5 * x0, abs=1e-15)
    assert all(x != 0j for x in xs)
    assert ident.best < 0.6 * abs(E0)  # the search goes on from the measured point


def test_a_limited_point_worse_than_mode_1_still_goes_to_mode_1() -> None:
    # the same, but the held point is 1.8 |E0|: worse than mode 1 by the extrapolated E0, so mode 1
    x0 = 0.8 * E0 / KAPPA
    ident = _warm()
    xs = _windows(ident, x0, 2, lambda x: abs(x) > 0.5)
    assert xs[1] == 0j



def test_a_limited_window_where_x_was_is_no_failed_step() -> None:
    # the warm start after a reference move: its first windows are at the c of before (the search's
    # end), the valve limits them (|x| above 0.5) and they are 0.0 |E0|, but nothing is measured better
    # at the new point. A window at the x of the window before is a re-measurement, no step: x holds
    # there. Main counted each as a failed step, the warm start's last one allowed, and went halfway
    # towards mode 1 at the first (hidden plant 11's table-3 reference step: |E| 0.052 against E0's
    # 0.377 at c = 1, then 0.459 at c = 0.5, the last 1 s 0.997 x mode 1; 0.625 when it cut to mode 1)
    ident = _warm()
    x0 = complex(*ident.px)
    assert abs(x0) > 0.5
    xs = _windows(ident, x0, 2 * ID_FAILS, lambda x: abs(x) > 0.5)
    assert xs == [x0] * (2 * ID_FAILS)
    assert ident.fails == ID_FAILS - 1

def _designed_for(seed: int, folder: Path) -> tuple[dict, dict, Design, Path]:
    """Hidden plant ``seed``, and what ``smartbrake design --plant`` makes for its true parameters: the
    plant, mode 1's controller parameters, mode 2's (``named_mode2_design``, as ``design --plant``
    ships it), the design and its parameter-set file."""
    toml = folder / "plant.toml"
    toml.write_text(parameter_set_text(hidden_plant(seed)))
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli_main(["design", "--plant", str(toml), "-o", str(folder / "design.json"), "--no-predict"]) == 0
    d = Design.from_json(folder / "design.json")
    mode1 = design_parameters(d)
    return mode1, {**mode1, **named_mode2_design(str(toml), base=d)}, d, toml


def _with_afc(seed: int, folder: Path) -> tuple[dict, dict, dict, object]:
    """Hidden plant ``seed``, the design ``smartbrake design --plant`` makes for its true parameters, with the
    AFC (``w2_afc = 2``, what ``design --plant`` ships for its fit): the plant, mode 1's and mode 2's controller
    parameters and the mode-2 design the Python reference ticks."""
    mode1, controller, d, toml = _designed_for(seed, folder)
    m2 = design_mode2(d, loop_plant=loop_plant(load_parameter_set(str(toml)))).with_adaptation(w2_afc=2)
    return hidden_plant(seed), mode1, {**controller, "w2_afc": 2}, m2


def _speed_step(fmu_dir: Path, designed: tuple[dict, dict, dict, object]) -> tuple[Result, Result]:
    """Mode 1's and mode 2's runs (no noise, 7 s) of table 3's speed step 200 -> 400 rpm at 4 s on a plant
    of :func:`_with_afc`; mode 2's U_1 and valve command checked tick for tick against the Python twin."""
    plant, mode1, controller, m2 = designed
    speed = {"rpm": lambda t: np.where(t < 4.0, 200.0, 400.0)}
    r1 = bench.simulate(fmu_dir, 1, plant, duration=7.0, controller=mode1, **speed)
    r2 = bench.simulate(fmu_dir, 2, plant, duration=7.0, controller=controller, record=("w2_afc_re", "w2_afc_im"),
                        **speed)
    replay = replayed(m2, r2)
    assert_ticks_as(r2, "w2_afc", replay.u1, replay.u_v)
    return r1, r2


@pytest.fixture(scope="module")
def plant_15(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, dict, dict, object]:
    """Hidden plant 15 (voltage-limited: exact cancellation needs about 11 V of a 10-V valve), as
    :func:`_with_afc`."""
    return _with_afc(15, tmp_path_factory.mktemp("plant_15"))


def test_after_a_speed_step_the_limited_windows_end_below_mode_1(fmu_dir: Path, plant_15) -> None:
    # rig_to_design.py's table 3 on plant 15, no noise: 200 -> 400 rpm at 4 s, mode 2 adapted. The AFC's
    # per-tick steps hand over to windows at 5.1 s; every window is limited (U_1 holds) and none is
    # measured better, so the third failed step's fall-back was mode 1 (U_1 = 0 at 6.12 s), whose cut
    # left the last 1 s at 1.083 x mode 1 (1.022 on the noisy rig emulator). Now U_1 goes halfway there
    # (the held windows' |E| 0.33 against the extrapolated E0's 0.74) and the search goes on: 0.805
    r1, r2 = _speed_step(fmu_dir, plant_15)
    t, u1 = r2["time"], r2["controller.w2_afc_re"] + 1j * r2["controller.w2_afc_im"]
    assert np.all(u1[t > 4.5] != 0.0)  # never back at mode 1
    assert bench.final_residual(t, r2["plant.p_c"]) <= 0.9 * bench.final_residual(r1["time"], r1["plant.p_c"])


@pytest.fixture(scope="module")
def plant_6(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, dict, dict, object]:
    """Hidden plant 6 (voltage-limited), as :func:`_with_afc`."""
    return _with_afc(6, tmp_path_factory.mktemp("plant_6"))


def test_after_a_speed_step_the_afcs_limited_windows_step_within_the_headroom(fmu_dir: Path, plant_6) -> None:
    # table 3's speed step 200 -> 400 rpm at 4 s on plant 6, no noise. The warm start leaves U_1 33 degrees
    # off the cancelling phasor; the uncancelled 1x swells the command's fundamental out of the AFC's
    # headroom, so every window after the step is limited: per tick the steps that grow |U_1| are dropped,
    # and the windows held U_1 (no better point known). Main stayed at 0.16 x mode 1 from 7 s on (the last
    # 1 s 0.197; from a cold start 0.082). Now a limited window after a move hands the AFC to the windows,
    # whose step there drops only its part that grows |U_1|: 0.097
    r1, r2 = _speed_step(fmu_dir, plant_6)
    assert bench.final_residual(r2["time"], r2["plant.p_c"]) <= 0.15 * bench.final_residual(r1["time"], r1["plant.p_c"])


def test_after_a_reference_step_the_limited_windows_at_the_c_of_before_hold_it(fmu_dir: Path,
                                                                                tmp_path: Path) -> None:
    # rig_to_design.py's table 3 on hidden plant 11 (voltage-limited), the model-based design `design
    # --plant` makes for its true parameters, no noise: 0.7 -> 0.5 MPa at 4 s, 400 rpm, mode 2 adapted
    # (c = 1). The warm start's windows at c = 1 are limited but far below mode 1; main counted the
    # first as the warm start's last failed step and halved c (0.5 at 4.6 s): the last 1 s 0.576 x mode 1
    # (0.997 on the noisy rig emulator). Now c holds at 1: 0.067. The FMU ticks as the Python twin.
    mode1, controller, d, toml = _designed_for(11, tmp_path)
    assert controller["w2_afc"] == 0
    m2 = design_mode2(d, loop_plant=loop_plant(load_parameter_set(str(toml))))
    step = {"rpm": 400.0, "p_ref": lambda t: np.where(t < 4.0, 0.7, 0.5), "duration": 7.0}
    r1 = bench.simulate(fmu_dir, 1, hidden_plant(11), controller=mode1, **step)
    r2 = bench.simulate(fmu_dir, 2, hidden_plant(11), controller=controller,
                        record=("w2_correction_re", "w2_correction_im"), **step)
    replay = replayed(m2, r2)
    assert_ticks_as(r2, "w2_correction", replay.c, replay.u_v)
    t, c = r2["time"], r2["controller.w2_correction_re"] + 1j * r2["controller.w2_correction_im"]
    assert np.all(c[t > 3.5] == c[np.searchsorted(t, 3.5)])  # held through the step
    assert bench.final_residual(t, r2["plant.p_c"]) <= 0.15 * bench.final_residual(r1["time"], r1["plant.p_c"])


def test_once_faded_out_mode_2_is_mode_1s_loop_from_a_cold_start(fmu_dir: Path) -> None:
    # rig_to_design.py's table 2, per tick, on hidden plant 15 (not the paper design's plant), no noise: the
    # guard's saturation trip at 1.43 s fades the cancellation out by 1.93 s. Faded out, mode 2 ran mode 1's
    # law on its own speed-scheduled estimator (w2 at 41.9 rad/s, where the paper's design_speed puts it at
    # 0): another loop, which never came onto mode 1's trajectory (p_c 135 Pa off mode 1's over 4-5 s). Now
    # the guard fades the feedback over to mode 1's own estimator, run beside the scheduled one: mode 2 comes
    # onto the run of mode 1 itself (a second FMU run), and the FMU ticks as the Python twin.
    plant, run = hidden_plant(15), {"rpm": 400.0, "duration": 5.0}
    r1 = bench.simulate(fmu_dir, 1, plant, **run)
    r2 = bench.simulate(fmu_dir, 2, plant, controller=bench.PER_TICK, record=("w2_correction_re", "w2_correction_im",
                                                                               "w2_guard"), **run)
    replay = replayed(default_mode2_design().with_adaptation(**bench.PER_TICK), r2)
    assert_ticks_as(r2, "w2_correction", replay.c, replay.u_v)
    t = r2["time"]
    assert np.all(r2["controller.w2_guard"][t > 2.0] == 0.0)  # faded out
    last = t > 4.0
    assert np.max(np.abs(r2["plant.p_c"][last] - r1["plant.p_c"][last])) < 20.0  # Pa: mode 1's own trajectory
    assert bench.final_residual(t, r2["plant.p_c"]) <= bench.NEVER_WORSE * bench.final_residual(r1["time"], r1["plant.p_c"])


def test_mode_1_measured_better_again_gives_no_step_back() -> None:
    # a cold start whose every step away from mode 1 (x = 0) the valve limits (hidden plant 15, table 2's default
    # column: voltage-limited), while mode 1's own level moves 2 % from window to window. The failed steps run
    # out at x = 0; each window there that came out lower than the one before gave back a halving, and x left
    # mode 1 for another limited trial every third window (no noise: the last 1 s of 6 s 1.083 x mode 1). A
    # best point of mode 1 measured better again is mode 1's level moving, no evidence for a step: x stays
    ident, x, xs, at_zero = LoopIdentifier(), [1.0, 0.0], [], 0
    for _ in range(8 * ID_FAILS):
        xc = complex(*x)
        xs.append(xc)
        if xc == 0:
            E, at_zero = E0 * (1.0 - 0.02 * (at_zero % 2)), at_zero + 1
        else:
            E = E0 + KAPPA * xc  # better than mode 1, but limited
        ident.point((E.real, E.imag), (KAPPA.real, KAPPA.imag), E_OK, 1.0, xc != 0, True, (0.0, 0.0), 10.0, x)
    assert xs[1] == 0j and xs[2] != 0j  # mode 1 measured first, then a step
    assert all(x == 0j for x in xs[2 * ID_FAILS:])


def test_mode_1_measured_better_again_before_the_steps_ran_out_gives_a_step_back() -> None:
    # rig_to_design.py's table 2, the default column, hidden plant 12 (rig emulator): mode 1 (x = 0) at |E|
    # 1.184, the secant's first step 2.05+1.68j limited and worse (1.916), x back at mode 1, measured 1.147.
    # One failed step of ID_FAILS: the better mode 1 gives its halving back (the full step, -E/kappa), as
    # before 50f5667; with none (main) the half step led to a guard trip, 1.002 x mode 1 over the last 1 s of
    # 6 s, the full one to 0.463. Only once the steps ran out at mode 1 (plant 15, the test above) none
    ident, x = LoopIdentifier(), [1.0, 0.0]
    for E, limited in ((E0 + KAPPA, True), (E0, False), (2.0 * E0, True), (0.97 * E0, False)):
        xc = complex(*x)
        ident.point((E.real, E.imag), (KAPPA.real, KAPPA.imag), E_OK, 1.0, limited, True, (0.0, 0.0), 10.0, x)
    assert xc == 0j and ident.fails == 0
    assert complex(*x) == pytest.approx(-complex(*ident.be) / complex(*ident.kap), abs=1e-12)


def test_a_cold_start_the_valve_limits_everywhere_ends_at_mode_1(fmu_dir: Path) -> None:
    # the same on the FMU: rig_to_design.py's table 2, the default column, hidden plant 15, no noise (1.083 x
    # mode 1 over the last 1 s of 6 s; 1.010 on the rig emulator): now x stays at mode 1, 0.999, and the FMU
    # ticks as the Python twin
    plant, run = hidden_plant(15), {"rpm": 400.0, "duration": 6.0}
    r1 = bench.simulate(fmu_dir, 1, plant, **run)
    r2 = bench.simulate(fmu_dir, 2, plant, record=("w2_correction_re", "w2_correction_im"), **run)
    replay = replayed(default_mode2_design(), r2)
    assert_ticks_as(r2, "w2_correction", replay.c, replay.u_v)
    t = r2["time"]
    assert np.all(replay.c[t > 4.0] == 0.0)
    assert bench.final_residual(t, r2["plant.p_c"]) <= bench.NEVER_WORSE * bench.final_residual(r1["time"], r1["plant.p_c"])
