"""Mode 2's online identification of the loop's response (controller.cancellation, 8): the
secant on windowed residual phasors against maps whose answer is known, and in a closed loop
against the loop's response computed from the design's model (``loop_residual``)."""

from __future__ import annotations

import contextlib
import io
import sys
from pathlib import Path

import numpy as np
import pytest

import smartbrake.scenarios
from smartbrake.cli import main as cli_main
from smartbrake.controller.cancellation import ID_FAILS, GuardTrip, LoopPlant, Mode2Design, design_mode2, loop_residual
from smartbrake.controller.design import RPM_TO_RAD_S, Design
from smartbrake.controller.plant_file import loop_plant
from smartbrake.controller.reference_mode2 import LoopIdentifier
from smartbrake.fmu_src.controller_defaults import (default_mode2_design, design_parameters, named_mode2_design,
                                                    rig_fit_mode2_design)
from smartbrake.fmu_src.parameter_sets import load_parameter_set, parameter_set_text
from smartbrake.hil.hidden_plant import hidden_plant

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import w2_cancellation as bench
from mode2_replay import assert_ticks_as, replayed, timeseries
from scenario_texts import W2_INPUTS

MPA = 1e6
IDENTIFIED = Path(smartbrake.scenarios.__file__).parent / "identified"
E_OK = 0.01
#: The identification of c alone (the default adds the 2x harmonic, test_mode2_harmonic_response)
IDENTIFY = {"adapt_id_dwell": 0.15, "adapt_id_e_ok": E_OK, "adapt_harmonics": 1}


def _run(ident: LoopIdentifier, E_of, x0: complex, prior: complex, fundamental: bool, n: int,
         limited=lambda x: False) -> list[tuple[complex, complex]]:
    """n windows of the identifier on the map ``E_of``: the points (x, E) it visited."""
    x = [x0.real, x0.imag]
    ctr = (1.0, 0.0) if fundamental else (0.0, 0.0)
    points = []
    for _ in range(n):
        xc = complex(*x)
        E = E_of(xc)
        points.append((xc, E))
        ident.point((E.real, E.imag), (prior.real, prior.imag), E_OK, 1.0, limited(xc), fundamental, ctr, 10.0, x)
    return points


def test_the_secant_finds_an_affine_loops_correction_in_three_windows() -> None:
    # E(c) = E0 + kappa c, with the design's kappa 150 degrees off (the paper's design on the
    # rig-fit plant at 400 rpm is about 160 degrees off): c = 1 (the design), c = 0 (mode 1,
    # which measures E0, since |E(1)| is above guard_e_max), then -E0 / kappa exactly
    E0, kappa = 2.0 - 1.0j, 0.8 * np.exp(1j * np.radians(150.0))
    ident = LoopIdentifier()
    pts = _run(ident, lambda c: E0 + kappa * c, 1.0 + 0j, 1.0 + 0j, True, 4)
    assert pts[1][0] == 0j and abs(pts[0][1]) > 1.0
    assert complex(*ident.e0) == pytest.approx(E0, abs=1e-12) and ident.e0known == 1
    assert complex(*ident.kap) == pytest.approx(kappa, abs=1e-12)
    assert pts[2][0] == pytest.approx(-E0 / kappa, abs=1e-12) and abs(pts[2][1]) < 1e-12
    assert pts[3][0] == pts[2][0]  # converged: it stays


def test_a_harmonic_with_a_wrong_prior_falls_back_after_one_window() -> None:
    # U_h starts at 0 (mode 1 at this harmonic); the prior response has the wrong sign, so its
    # step doubles the residual; that window's point gives the secant the true kappa, and the
    # next step goes from the best point (0) to the exact correction
    E0, kappa = 0.3 + 0.4j, -0.2 + 0.5j
    ident = LoopIdentifier()
    pts = _run(ident, lambda u: E0 + kappa * u, 0j, -kappa, False, 3)
    assert pts[0][0] == 0j and abs(pts[1][1]) == pytest.approx(2.0 * abs(E0))
    assert pts[2][0] == pytest.approx(-E0 / kappa, abs=1e-12) and abs(pts[2][1]) < 1e-12


def test_steps_that_keep_making_it_worse_end_at_the_best_point() -> None:
    # a map no secant fits: every step away from 0 is worse than mode 1, so after ID_FAILS
    # halved steps the harmonic stays at 0, which is mode 1
    E0 = 0.5 + 0j

    def E_of(u: complex) -> complex:
        return E0 + (0.3 + 0.1j) * u + 5.0 * abs(u) ** 2

    ident = LoopIdentifier()
    pts = _run(ident, E_of, 0j, 0.3 + 0.1j, False, 12)
    assert pts[-1][0] == 0j and pts[-2][0] == 0j
    assert sum(abs(E) > abs(E0) for _, E in pts) <= ID_FAILS + 1


def test_a_limited_first_point_holds_c() -> None:
    # the valve limits the cancellation at the design's c and the residual is below
    # guard_e_max (the k_dc x 0.7 corners): c holds, nothing winds up
    ident = LoopIdentifier()
    pts = _run(ident, lambda c: 0.7 + 0.1 * c, 1.0 + 0j, 1.0 + 0j, True, 5, limited=lambda c: True)
    assert all(x == 1.0 for x, _ in pts)


def _limited_candidate(moved: bool) -> tuple[LoopIdentifier, list[complex]]:
    """A best point (unlimited, |E| 0.6), then two valve-limited windows far below it at the c it stepped
    to (|E| 0.05, then 0.1): the c of each window after the first one and the one after them."""
    ident = LoopIdentifier()
    ident.moved = moved
    x = [1.0, 0.0]
    xs = []
    for E, lim in ((0.36 - 0.48j, False), (0.03 + 0.04j, True), (0.06 + 0.08j, True)):
        ident.point((E.real, E.imag), (1.0, 0.0), E_OK, 1.0, lim, True, (1.0, 0.0), 1.98, x)
        xs.append(complex(*x))
    return ident, xs


def test_after_a_move_a_limited_window_far_below_the_best_is_measured_again_and_becomes_it() -> None:
    # after a move of the operating point (the goal table's rig-fit speed step 200 -> 400 rpm) the windows
    # near the correction that cancels are valve-limited; a limited window below ID_LIMITED times the best
    # |E| holds c (measured again: the first window at a new c can be a transient's dip), and measured so
    # again it is the best point, from which the next step goes (not halfway back to the unlimited one)
    ident, (x2, x3, x4) = _limited_candidate(True)
    assert x3 == x2 and ident.fails == 0  # held, no failed step
    assert ident.best == pytest.approx(0.1) and complex(*ident.bx) == x2 and ident.blim
    kap = complex(*ident.kap)
    assert x4 == pytest.approx(x2 - (0.06 + 0.08j) / kap, abs=1e-12)


def test_from_the_start_a_limited_window_is_no_best_point() -> None:
    # the start's first steps from mode 1 run to the bound, where a limited window is windup: halfway back
    ident, (x2, x3, _) = _limited_candidate(False)
    assert x3 == pytest.approx(0.5 * (x2 + 1.0), abs=1e-12) and ident.best == pytest.approx(0.6)
    assert not ident.blim


def _held_at_a_dip(again: tuple[tuple[complex, bool], ...]) -> tuple[LoopIdentifier, list[complex]]:
    """From the start on the loop ``E(c) = 2.4 - 1.5 c``: an unlimited best point at c = 1 whose window read 0.5 (a
    passing dip; the loop's 0.9), the prior's step the wrong way and three more, all valve-limited (failed steps,
    each sent halfway back, the last to the best point), then the windows ``again`` at the best point (E,
    limited): the c each of them set."""
    ident = LoopIdentifier()
    x = [1.0, 0.0]
    for lim in (False, True, True, True, True):
        E = 0.5 if lim is False else 2.4 - 1.5 * x[0]
        ident.point((E, 0.0), (1.0, 0.0), E_OK, 1.0, lim, True, (1.0, 0.0), 10.0, x)
    assert complex(*x) == 1.0 and ident.fails == ID_FAILS and ident.best == 0.5  # held at the best point
    xs = []
    for E, lim in again:
        ident.point((E.real, E.imag), (1.0, 0.0), E_OK, 1.0, lim, True, (1.0, 0.0), 10.0, x)
        xs.append(complex(*x))
    return ident, xs


def test_a_best_point_measured_again_limited_above_its_figure_twice_steps_again() -> None:
    # the paper's design on the rig-fit plant from cold at w2 phase 5.50 rad (benchmarks/w2_phases.py): the best
    # point's figure (0.525) was a window that caught a passing dip, every window there since is valve-limited at
    # 0.633; such a window updated nothing and gave back no halving, so c was held there for good (0.247 x mode 1
    # at 14 s). Two such windows in a row that agree and both lie far above the figure (ID_AGREE) replace it and
    # give back one halving: the next c is a quarter Newton step from the best point on the figure measured again
    # (the loop's kappa -1.5, the secant's through the limited windows)
    ident, xs = _held_at_a_dip(((0.9 + 0j, True), (0.9 + 0j, True)))
    assert xs[0] == 1.0  # one window is no evidence: held
    assert ident.best == pytest.approx(0.9) and ident.blim and ident.fails == ID_FAILS - 1
    assert complex(*ident.kap) == pytest.approx(-1.5, abs=1e-12)
    assert xs[1] == pytest.approx(1.0 + 0.25 * 0.9 / 1.5, abs=1e-12)


@pytest.mark.parametrize("again", [((0.9 + 0j, True), (1.3 + 0j, True)),  # two that disagree
                                   ((0.9 + 0j, True), (0.3 + 0j, True)),  # below the figure: limited, no evidence
                                   ((0.52 + 0j, True), (0.53 + 0j, True)),  # within ID_AGREE of the figure
                                   ((0.9 + 0j, False), (0.92 + 0j, True))])  # unlimited: the figure, as before
def test_a_best_point_measured_again_otherwise_holds(again: tuple[tuple[complex, bool], ...]) -> None:
    # the same windows on main's rules: c held at the best point
    _, xs = _held_at_a_dip(again)
    assert xs == [1.0, 1.0]


def test_the_dip_at_w2_phase_5_50_is_no_trap_and_the_fmu_ticks_as_the_python_reference(fmu_dir: Path) -> None:
    # benchmarks/w2_phases.py's cold start at 0.7 MPa, 400 rpm, w2 phase 5.50 rad (the paper's design on the
    # rig-fit plant): the best point's figure 0.525 was a passing dip, every window there since valve-limited at
    # 0.63, c held there for good from 3.94 s, 0.259 x mode 1 over 5-6 s; now those windows replace the figure
    # at 4.44 s and the search goes on (0.120). The FMU's c every tick equals the Python reference's.
    plant = {**bench.rig_fit_parameters(), "w2_phase": 7.0 * np.pi / 4.0}
    res1 = bench.residual(bench.simulate(fmu_dir, 1, plant, rpm=400.0, duration=6.0))
    r = bench.simulate(fmu_dir, 2, plant, rpm=400.0, duration=6.0, record=("w2_correction_re", "w2_correction_im"))
    assert bench.residual(r) < 0.2 * res1  # (measured 0.120; 0.259 before)
    replay = replayed(default_mode2_design(), r)
    assert_ticks_as(r, "w2_correction", replay.c, replay.u_v)


def test_a_warm_start_takes_a_cautious_step_then_the_exact_correction() -> None:
    # after a reference step the loop's kappa is the same and E0 moved: the identifier keeps c
    # and kappa (far_away False), measures there, steps a quarter of the Newton step (ID_FAILS - 1
    # halvings), and the secant of those two points on the affine map gives the exact correction
    E0, kappa = 2.0 - 1.0j, 0.8 * np.exp(1j * np.radians(150.0))
    ident = LoopIdentifier()
    pts = _run(ident, lambda c: E0 + kappa * c, 1.0 + 0j, 1.0 + 0j, True, 4)
    c0 = pts[-1][0]
    assert c0 == pytest.approx(-E0 / kappa, abs=1e-12)
    E1 = 0.5 * E0 + (0.2 + 0.3j)  # the new operating point's mode-1 residual
    ident.restart(False, True)
    assert ident.kknown and ident.fails == ID_FAILS - 1
    pts = _run(ident, lambda c: E1 + kappa * c, c0, 1.0 + 0j, True, 3)
    assert pts[0][0] == c0  # the c of before is the first guess
    assert pts[1][0] == pytest.approx(c0 - 0.25 * (E1 + kappa * c0) / kappa, abs=1e-12)
    assert pts[2][0] == pytest.approx(-E1 / kappa, abs=1e-12) and abs(pts[2][1]) < 1e-12


def test_a_warm_start_whose_cautious_step_fails_stays_at_the_c_of_before() -> None:
    # the cautious first step made it worse (a map no secant fits): c goes back to the first
    # point, the c of before, and stays there
    E0, kappa = 0.4 + 0.1j, 0.8 + 0.2j
    ident = LoopIdentifier()
    _run(ident, lambda c: E0 + kappa * c, 1.0 + 0j, 1.0 + 0j, True, 4)
    c0 = complex(*ident.bx)
    ident.restart(False, True)
    pts = _run(ident, lambda c: 0.1 + 0.1j + 3.0 * abs(c - c0), c0, 1.0 + 0j, True, 6)
    assert pts[1][0] != c0 and all(x == c0 for x, _ in pts[2:])


@pytest.fixture(scope="module")
def fits_nothing(fmu_dir: Path):
    """The rig-fit design on the paper's plant at 400 rpm, mode 2 with the identification, and
    the same run's inputs through the Python reference."""
    m2 = rig_fit_mode2_design().with_adaptation(adapt_id_dwell=0.15, adapt_id_e_ok=E_OK, adapt_harmonics=1)
    r = bench.simulate(fmu_dir, 2, {}, rpm=400.0, duration=4.0, controller={**bench.rig_fit_controller(), **IDENTIFY},
                       record=("w2_correction_re", "w2_correction_im"))
    replay = replayed(m2, r)
    return m2, r, replay.ref, replay.c


def test_the_identified_loop_is_the_one_computed_from_the_model(fits_nothing) -> None:
    # truth: the loop's steady state in phasors at 400 rpm (loop_residual, affine in c to
    # 1e-15): mode 1's residual phasor E0 = E(0) and the correction that cancels -E0 / kappa
    m2, r, ref, c_ref = fits_nothing
    i = 20
    assert m2.omega[i] == pytest.approx(400.0 * RPM_TO_RAD_S)
    args = (m2.base, m2.delay_ticks, m2.track_sigma, float(m2.omega[i]), m2.Phi_w2[i], m2.L_c[i], m2.Pi_po[i],
            m2.L[i], LoopPlant())
    E0 = loop_residual(*args, 0j)
    kappa = loop_residual(*args, 1 + 0j) - E0
    c_star = -E0 / kappa
    assert abs(c_star - 1.0) > 1.0  # the design's c = 1 is far off (2.2 x mode 1's residual)
    ident = ref.ident[0]
    assert ident.e0known == 1  # measured at c = 0
    assert abs(complex(*ident.e0) - E0) < 0.03 * abs(E0)  # (measured 0.5 %)
    assert abs(complex(*ident.kap) - kappa) < 0.2 * abs(kappa)  # (the last secant, near convergence: 11 %)
    c = r["controller.w2_correction_re"][-1] + 1j * r["controller.w2_correction_im"][-1]
    assert abs(c - c_star) < 0.02  # (measured 0.003)
    # c takes per-tick steps again once a window is good (the hybrid): the FMU equals the
    # reference on every tick (row k of the record holds the outputs of the reference's tick k - 1)
    c_fmu = r["controller.w2_correction_re"] + 1j * r["controller.w2_correction_im"]
    assert np.max(np.abs(c_fmu[1:] - c_ref[:-1])) < 1e-9


def test_a_design_that_fits_nothing_is_never_worse_than_mode_1(fmu_dir: Path, fits_nothing) -> None:
    _, r2, _, _ = fits_nothing
    r1 = bench.simulate(fmu_dir, 1, {}, rpm=400.0, duration=4.0)
    t = r2["time"]
    p2p = bench.metrics.peak_to_peak
    # every half second from the first window's end on (the design's c = 1 is 2.2 x mode 1's
    # residual in that window: it takes one window to find out; the guard alone faded it out at 1.6 s)
    for lo in np.arange(1.0, 3.5, 0.5):
        m = (t >= lo) & (t < lo + 0.5)
        assert p2p(t[m], r2["plant.p_c"][m]) <= p2p(t[m], r1["plant.p_c"][m]), lo
    m = t >= 3.0
    assert p2p(t[m], r2["plant.p_c"][m]) < 0.02 * p2p(t[m], r1["plant.p_c"][m])  # (measured 0.003)


def test_the_2x_canceller_with_the_loop_plants_response_meets_the_goal(fmu_dir: Path) -> None:
    # the rig-fit design on the rig-fit plant at 200 rpm: what the canceller at omega leaves is
    # the asymmetric valve's 2 omega (0.190 x mode 1's residual with one harmonic); with G_2 from
    # the design's loop plant (loop_harmonic_response; the paper plant's nominal response was
    # 113 degrees off, and the 2x canceller made it worse: 0.31) the goal 0.1 is met
    rig, ctrl = bench.rig_fit_parameters(), bench.rig_fit_controller()
    r1 = bench.simulate(fmu_dir, 1, rig, rpm=200.0, duration=6.0)
    r2 = bench.simulate(fmu_dir, 2, rig, rpm=200.0, duration=6.0, controller={**ctrl, "adapt_harmonics": 2})
    assert bench.residual(r2) < 0.1 * bench.residual(r1)  # (measured 0.017)
    t = r2["time"]
    m = t >= 5.0
    amp = bench.metrics.amplitude_at_frequency
    f2 = 2.0 * 200.0 / 60.0
    assert amp(t[m], r2["plant.p_c"][m], f2) < 0.2 * amp(t[m], r1["plant.p_c"][m], f2)


def test_after_a_speed_step_mode_2_re_adapts_faster_than_from_a_cold_start(fmu_dir: Path) -> None:
    # the paper's design on the rig-fit plant, the default mode 2, adapted at 200 rpm, then 400 rpm
    # from 3 s: the second second after the step against the same second of a cold start at 400 rpm
    # (p_c peak to peak; benchmarks/w2_readapt.py's figures over mode 1: 0.269 against the cold
    # start's 0.495). With c of 200 rpm kept as it was (the secant through its valve-limited window)
    # it was 0.523, worse than the cold start; model.c's id_carry scales c's phase with the frequency
    plant = bench.rig_fit_parameters()
    step = bench.simulate(fmu_dir, 2, plant, rpm=lambda t: np.where(t < 3.0, 200.0, 400.0), duration=5.0)
    cold = bench.simulate(fmu_dir, 2, plant, rpm=400.0, duration=2.0)

    def pp(r, lo: float) -> float:
        t = r["time"]
        m = (t >= lo) & (t <= lo + 1.0)
        return float(bench.metrics.peak_to_peak(t[m], r["plant.p_c"][m]))

    assert pp(step, 4.0) < 0.75 * pp(cold, 1.0)  # (measured 0.54; 1.06 without the carry)
    assert pp(step, 3.0) < 0.5 * pp(cold, 0.0)  # the first second (0.30; 0.49)


def test_after_a_speed_step_the_limited_correction_that_cancels_is_kept(fmu_dir: Path) -> None:
    # the goal table's rig-fit speed-step row (the paper's design on the rig-fit plant, the default mode 2,
    # 200 -> 400 rpm at 3 s): the windows near the correction that cancels are valve-limited (72-88 % of the
    # ticks at 0.07+1.73j), each counted as a failed step, and the search crept about the carried c to
    # 0.287 x mode 1's residual over 2-3 s after the step (benchmarks/w2_readapt.py); kept as the best point
    # once measured so twice (ID_LIMITED), 0.079. The FMU's c every tick equals the Python reference's.
    plant = bench.rig_fit_parameters()
    res1 = bench.residual(bench.simulate(fmu_dir, 1, plant, rpm=400.0, duration=6.0))
    r = bench.simulate(fmu_dir, 2, plant, rpm=lambda t: np.where(t < 3.0, 200.0, 400.0), duration=6.0,
                       record=("w2_correction_re", "w2_correction_im"))
    t = r["time"]
    m = t >= 5.0
    assert bench.metrics.peak_to_peak(t[m], r["plant.p_c"][m]) < 0.15 * res1  # (measured 0.079; 0.287 before)
    replay = replayed(default_mode2_design(), r)
    assert_ticks_as(r, "w2_correction", replay.c, replay.u_v)
    assert replay.ref.ident[0].blim  # it ends at a limited best point


def test_the_warm_start_after_a_reference_step_ticks_as_the_python_reference(fmu_dir: Path) -> None:
    # the paper's design on the rig-fit plant at 400 rpm, a reference step 0.7 -> 0.5 MPa at 2 s
    # (a move by guard_rearm: the identification restarts warm); the FMU's c every tick equals
    # the reference's on the same inputs, and the first window after the step starts from the c
    # of before (not from mode 1's c = 0)
    m2 = default_mode2_design().with_adaptation(adapt_id_dwell=0.15, adapt_id_e_ok=E_OK, adapt_harmonics=1)
    r = bench.simulate(fmu_dir, 2, bench.rig_fit_parameters(), rpm=400.0, duration=3.5, controller=IDENTIFY,
                       p_ref=lambda t: np.where(t < 2.0, 0.7, 0.5), record=("w2_correction_re", "w2_correction_im"))
    replay = replayed(m2, r)
    ref, c_ref = replay.ref, replay.c
    c = r["controller.w2_correction_re"] + 1j * r["controller.w2_correction_im"]
    # (row k of the record holds the outputs of the step from row k - 1: the reference's tick k - 1)
    assert np.max(np.abs(c[1:] - c_ref[:-1])) < 1e-9
    t = r["time"]
    before = c[np.searchsorted(t, 2.0) - 1]
    assert abs(before - 1.0) > 0.1 and ref.ident[0].kknown  # c and kappa were identified at 0.7 MPa
    after = c[(t > 2.0) & (t < 2.3)]  # the hold (ADAPT_HOLD / track_sigma) and the first window's settling
    assert np.all(after == before)
    assert np.any(c[t > 2.3] != before)  # then it steps on from there


@pytest.fixture(scope="module")
def plant_13_files(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with hidden plant 13's true parameters (``plant.toml``) and the design `smartbrake
    design --plant` makes for them (``design.json``)."""
    tmp = tmp_path_factory.mktemp("plant_13")
    toml = tmp / "plant.toml"
    toml.write_text(parameter_set_text(hidden_plant(13)))
    # --no-predict: these tests measure mode 2's guard itself (the prediction ships mode 1 on this
    # plant, tests/test_mode2_predict.py)
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli_main(["design", "--plant", str(toml), "-o", str(tmp / "design.json"), "--no-predict"]) == 0
    return tmp


@pytest.fixture(scope="module")
def plant_13(plant_13_files: Path) -> tuple[dict, dict, dict, Mode2Design]:
    """Hidden plant 13 (hil.hidden_plant), whose valve resonates near 400 rpm's w2, and the design
    `smartbrake design --plant` makes for its true parameters: the plant, mode 1's and mode 2's
    controller parameters, and the mode-2 design the Python reference ticks."""
    plant = hidden_plant(13)
    toml = plant_13_files / "plant.toml"
    d = Design.from_json(plant_13_files / "design.json")
    mode1 = design_parameters(d)
    m2 = design_mode2(d, loop_plant=loop_plant(load_parameter_set(str(toml))))
    return plant, mode1, {**mode1, **named_mode2_design(str(toml), base=d)}, m2


#: what the guard's tests record of the controller
GUARD_RECORD = ("w2_fallback", "w2_level_mode1", "w2_guard", "w2_correction_re", "w2_correction_im")


def test_mode2_falls_back_to_mode_1_on_a_valve_resonant_at_the_shaft_frequency(fmu_dir: Path, plant_13) -> None:
    # hidden plant 13: its valve resonates at 36.9 rad/s, at 400 rpm's w2 (41.9 rad/s), damped 0.41
    # rising and 0.92 falling; the design `smartbrake design --plant` makes for it, mode 2 loop-aware
    # for it (its rising and falling loops differ 2.4x in gain at w2). Cancelling there makes the
    # residual grow (main: 1.35 x mode 1 in the last second of 3 s, no noise; 2.1 x on the noisy rig
    # emulator); the guard's level monitor (controller.cancellation, 7) sees it grow, measures mode 1's
    # level with the cancellation off, and holds mode 1
    plant, mode1, controller, m2 = plant_13
    r1 = bench.simulate(fmu_dir, 1, plant, rpm=400.0, duration=3.0, controller=mode1)
    r2 = bench.simulate(fmu_dir, 2, plant, rpm=400.0, duration=3.0, controller=controller, record=GUARD_RECORD)
    # after the fall-back mode 2 is mode 1 but for its estimator (scheduled at the shaft's w2, as
    # mode 2's), so 1 % for that difference (measured 0.994; no noise in this run)
    assert bench.residual(r2) <= 1.01 * bench.residual(r1)
    assert r2["controller.w2_fallback"][-1] == GuardTrip.LEVEL
    # the level it compared with is mode 1's: the RMS of p_c - p_ref about a straight line over one
    # w2 period 0.45 s after it switched the cancellation off, against an independent mode-1 run's
    # over its last second: lower (measured 0.71 x: mode 1's residual is still building up there),
    # which makes the guard trip sooner, not later
    t = r1["time"]
    m = t >= 2.0
    e = r1["plant.p_c"][m] - r1["input.p_ref"][m]
    rms1 = np.sqrt(np.mean((e - np.polyval(np.polyfit(t[m], e, 1), t[m])) ** 2))
    assert 0.6 * rms1 < r2["controller.w2_level_mode1"][-1] < rms1
    # the FMU and the Python reference agree on every tick, through the trip
    replay = replayed(m2, r2)
    ref = replay.ref
    assert ref.fallback == GuardTrip.LEVEL
    assert_ticks_as(r2, "w2_correction", replay.c, replay.u_v)


def test_the_per_tick_path_falls_back_to_mode_1_too(fmu_dir: Path, plant_13) -> None:
    # the same plant with c by per-tick Newton steps alone (adapt_id_dwell = 0, the design's kappa):
    # without the guard the residual grows (2.52 x mode 1's in the last second of 3 s); the level
    # monitor sees it grow and falls back (at 1.888 s), after which mode 2 is mode 1 but for its
    # estimator (measured 1.008 x)
    plant, mode1, controller, m2 = plant_13
    per_tick = {**controller, "adapt_id_dwell": 0.0}
    r1 = bench.simulate(fmu_dir, 1, plant, rpm=400.0, duration=3.0, controller=mode1)
    r2 = bench.simulate(fmu_dir, 2, plant, rpm=400.0, duration=3.0, controller=per_tick, record=GUARD_RECORD)
    off = bench.simulate(fmu_dir, 2, plant, rpm=400.0, duration=3.0, controller={**per_tick, "guard_fade_out": 0.0})
    assert bench.residual(off) > 1.5 * bench.residual(r1)  # what the guard is for
    assert bench.residual(r2) <= 1.03 * bench.residual(r1)
    fb = r2["controller.w2_fallback"]
    assert fb[-1] == GuardTrip.LEVEL and np.all(np.isin(fb, (GuardTrip.NONE, GuardTrip.LEVEL)))
    t = r2["time"]
    assert np.all(r2["controller.w2_guard"][t >= t[np.argmax(fb > 0)]] == 0.0)  # the cut holds
    replay = replayed(m2.with_adaptation(adapt_id_dwell=0.0), r2)
    ref = replay.ref
    assert ref.fallback == GuardTrip.LEVEL and not ref.ident[0].have  # no window: the per-tick path
    assert_ticks_as(r2, "w2_correction", replay.c, replay.u_v)


def test_mode_1_with_the_paper_design_on_plant_13_is_a_limit_cycle(fmu_dir: Path) -> None:
    # why table 2 of benchmarks/rig_to_design.py (the paper's shipped design on each hidden plant)
    # leaves plant 13 near 1 x mode 1 whatever mode 2 does (docs/mode2-record.md, 7, *Why the cut is abrupt*): mode 1's
    # loop oscillates by itself there. With no w2 at all (independent of any canceller) its p_c
    # swings rail to rail at about 33.5 rad/s, not at the w2 frequency (41.9 rad/s at 400 rpm);
    # measured 811 kPa peak to peak, u_v 7-10 V, no noise. On the paper's plant it is still.
    quiet = {**hidden_plant(13), "w2_amplitude": 0.0}
    r = bench.simulate(fmu_dir, 1, quiet, rpm=400.0, duration=4.0)
    t = r["time"]
    last = t >= t[-1] - bench.WINDOW
    assert bench.residual(r) > 0.5e6
    u_v = r["controller.u_v"][last]
    assert u_v.min() == pytest.approx(bench.U_ZERO) and u_v.max() == pytest.approx(bench.U_V_MAX)
    e = (r["plant.p_c"] - r["input.p_ref"])[t >= 2.0]
    spectrum = np.abs(np.fft.rfft((e - e.mean()) * np.hanning(len(e))))
    top = np.fft.rfftfreq(len(e), t[1] - t[0])[np.argmax(spectrum)] * 2.0 * np.pi
    assert 30.0 < top < 37.0  # rad/s: the loop's own, not 400 rpm's w2
    still = bench.simulate(fmu_dir, 1, {"w2_amplitude": 0.0}, rpm=400.0, duration=4.0)
    assert bench.residual(still) < 1e3  # Pa


@pytest.mark.parametrize("move", ["speed 400 -> 200 rpm", "reference 0.7 -> 0.5 MPa", "speed 400 -> 380 rpm"])
def test_a_move_by_guard_rearm_re_arms_the_tripped_guard(fmu_dir: Path, plant_13, move: str) -> None:
    # plant 13 at 400 rpm trips the guard (above); at 2.5 s the operating point moves: by more than
    # guard_rearm (0.1, relative) the guard re-arms on the next tick (w2_fallback 0), fades the
    # cancellation in over guard_fade_in (the guard's gain a straight line in time), and the level
    # monitor starts afresh at the new point; at 200 rpm, where the valve does not resonate, mode 2
    # then cancels (measured 0.152 x mode 1 over 3.5-4.5 s, 1 s after the re-arm, and falling).
    # A move by 5 % holds mode 1.
    plant, mode1, controller, m2 = plant_13
    t_move = 2.5
    rpm = {"speed 400 -> 200 rpm": 200.0, "speed 400 -> 380 rpm": 380.0}.get(move, 400.0)
    p_ref = 0.5 if move.startswith("reference") else bench.P_REF
    speed = (lambda t: np.where(t < t_move, 400.0, rpm)) if rpm != 400.0 else 400.0
    ref_of = (lambda t: np.where(t < t_move, bench.P_REF, p_ref)) if p_ref != bench.P_REF else bench.P_REF
    r2 = bench.simulate(fmu_dir, 2, plant, rpm=speed, p_ref=ref_of, duration=4.5, controller=controller,
                        record=GUARD_RECORD)
    t, fb, guard = r2["time"], r2["controller.w2_fallback"], r2["controller.w2_guard"]
    before = (t > 2.0) & (t <= t_move)  # (row k holds the outputs of the step from row k - 1)
    assert np.all(fb[before] == GuardTrip.LEVEL) and np.all(guard[before] == 0.0)
    replay = replayed(m2, r2)
    ref = replay.ref
    assert_ticks_as(r2, "w2_correction", replay.c, replay.u_v)
    after = t > t_move + 1e-9
    if rpm == 380.0:  # 5 %, below guard_rearm: mode 1 holds
        assert np.all(fb[after] == GuardTrip.LEVEL) and np.all(guard[after] == 0.0)
        return
    fade_in = controller["guard_fade_in"]
    assert np.all(fb[after] == GuardTrip.NONE)
    ramp = after & (t <= t_move + fade_in)
    assert guard[ramp] == pytest.approx(np.round((t[ramp] - t_move) / 1e-3) * 1e-3 / fade_in, abs=1e-9)
    assert np.all(guard[t > t_move + fade_in + 1e-9] == 1.0)
    assert ref.lv_op == [pytest.approx(m2.base.inputs.w2_order * rpm * RPM_TO_RAD_S), p_ref]  # its new point
    if rpm == 200.0:
        r1 = bench.simulate(fmu_dir, 1, plant, rpm=speed, duration=4.5, controller=mode1)
        m = t >= 3.5
        p2p = bench.metrics.peak_to_peak
        assert p2p(t[m], r2["plant.p_c"][m]) < 0.2 * p2p(t[m], r1["plant.p_c"][m])
    else:  # the identification searches afresh from the c of before (1: the trip reset it)
        c = r2["controller.w2_correction_re"] + 1j * r2["controller.w2_correction_im"]
        assert np.any(c[after] != 1.0)


def test_the_fmu_ticks_as_the_python_reference_on_a_noisy_rig_run(tmp_path: Path) -> None:
    # the shipped end-to-end mode-2 scenario (hidden plant 7 on the lock-step emulator, the rig's
    # sensor noise, the identified plant's design, mode 2's default identification and 2x
    # harmonic): the controller's inputs are the run's recorded measurements (the pressures and
    # the measured shaft speed, both noisy, and the feedback age), and the FMU's valve command
    # equals the reference's on every tick to the CSV's 10 digits (row k + 1 holds the command
    # of the reference's tick k)
    assert cli_main(["run", str(IDENTIFIED / "mode2_hidden_plant_7.toml"), "-o", str(tmp_path)]) == 0
    r = timeseries(tmp_path)
    m2 = design_mode2(Design.from_json(IDENTIFIED / "hidden_plant_7_design.json"),
                      loop_plant=loop_plant(load_parameter_set(str(IDENTIFIED / "hidden_plant_7_fit.toml"))))
    replay = replayed(m2, r, speed="plant.shaft_speed", feedback_age="plant.feedback_age")
    ref, c_ref, u_ref = replay.ref, replay.c, replay.u_v
    assert np.ptp(r["plant.shaft_speed"]) > 0.0 and np.ptp(r["plant.p_c"][-1000:]) > 10e3  # noisy, and busy
    assert ref.ident[0].have >= 3 and abs(c_ref[-1] - 1.0) > 0.01  # the identification moved c
    assert np.max(np.abs(r["controller.u_v"][1:] - u_ref[:-1])) < 1e-8  # (measured 5e-10: the CSV's rounding)


def test_the_afc_on_the_integrated_w2_frequency_cancels_on_plant_13(fmu_dir: Path, plant_13) -> None:
    # plant 13 at 400 rpm with its design, where the model-based cancellation falls back to mode 1
    # (above): the AFC (controller.cancellation, 8) with its phase reference the integrated w2
    # frequency (w2_afc = 2) cancels there (measured 0.113 x mode 1 over the last 1 s of 3 s, no
    # fall-back, the mean pressure the reference's), where the AFC on the estimated w2's phase
    # (w2_afc = 1) is worse than mode 1 in that second (measured 2.2 x: a burst at 2.5-3 s the guard does
    # not cut, 0.34 x over 3.5-6 s).
    # The FMU and the Python reference agree on every tick.
    plant, mode1, controller, m2 = plant_13
    r1 = bench.simulate(fmu_dir, 1, plant, rpm=400.0, duration=3.0, controller=mode1)
    r2 = bench.simulate(fmu_dir, 2, plant, rpm=400.0, duration=3.0, controller={**controller, "w2_afc": 2},
                        record=(*GUARD_RECORD, "w2_afc_re", "w2_afc_im"))
    assert bench.residual(r2) < 0.2 * bench.residual(r1)
    assert np.all(r2["controller.w2_fallback"] == GuardTrip.NONE)
    assert abs(bench.mean_pressure(r2) - bench.P_REF * MPA) < 0.005 * bench.P_REF * MPA
    replay = replayed(m2.with_adaptation(w2_afc=2), r2)
    assert_ticks_as(r2, "w2_correction", replay.c, replay.u_v)  # c stays 0: U_1 does the cancelling
    assert np.all(replay.c == 0.0) and abs(r2["controller.w2_afc_re"][-1] + 1j * r2["controller.w2_afc_im"][-1]) > 0.1


def test_the_afc_follows_the_2x_on_plant_13_and_the_level_holds(fmu_dir: Path, plant_13) -> None:
    # plant 13 at 400 rpm with its design and the AFC on the integrated w2 frequency (w2_afc = 2, what
    # `design --plant` ships there), the 2x harmonic on (the default): its asymmetric valve couples U_2
    # into the fundamental's residual (controller.cancellation, 9, *the 2x's trial*), so while U_2 adapts
    # the AFC's |E| rises. Before, that rise handed the AFC over from its per-tick steps to windows that
    # searched on from the disturbed U_1 (1-s windows from 2.5 s: 4.2 and 5.2 x the run with the 2x off,
    # the last one 1.13 x); on the noisy emulator the level drifted up from there. Now a rise during the
    # trial does not end the per-tick steps: U_1 follows U_2 and the two settle together (the last 1 s
    # of 6 s 0.41 x the run with the 2x off, every 1-s window from 2 s on within 1.6 x of it: measured
    # at most 1.44 x, in the trial's first second). The truth is the same loop without the 2x canceller;
    # the FMU ticks as the reference.
    plant, _, controller, m2 = plant_13
    settings = {**controller, "w2_afc": 2}
    r2 = bench.simulate(fmu_dir, 2, plant, rpm=400.0, duration=6.0, controller=settings,
                        record=("w2_afc_re", "w2_afc_im", "w2_harmonic2_re", "w2_harmonic2_im", "w2_fallback"))
    off = bench.simulate(fmu_dir, 2, plant, rpm=400.0, duration=6.0, controller={**settings, "adapt_harmonics": 1})
    t = r2["time"]

    def pp(r, start: float) -> float:
        m = bench.metrics.window_mask(t, start, start + 1.0)
        return bench.metrics.peak_to_peak(t[m], r["plant.p_c"][m])

    for start in np.arange(2.0, 5.01, 0.5):
        assert pp(r2, start) < 1.6 * pp(off, start), start
    assert pp(r2, 5.0) < 0.6 * pp(off, 5.0) and pp(r2, 5.0) < pp(r2, 2.0)  # the 2x helps, the level holds
    u2 = r2["controller.w2_harmonic2_re"] + 1j * r2["controller.w2_harmonic2_im"]
    assert abs(u2[-1]) > 0.1  # (measured 0.185 V)
    assert np.all(r2["controller.w2_fallback"] == GuardTrip.NONE)
    replay = replayed(m2.with_adaptation(w2_afc=2), r2)
    assert_ticks_as(r2, "w2_afc", replay.u1, replay.u_v)
    assert replay.ref.ident[1].fails == 0 and replay.ref.id_pt  # the 2x on, the AFC per tick


def _first_harmonic(r, start: float, end: float, rpm: float) -> float:
    """The amplitude (Pa) of p_c at the w2 frequency of ``rpm`` over ``start`` to ``end`` (s): least squares
    together with a line and the 2x, as benchmarks/w2_residual_parts.py's ``1x``."""
    t = r["time"]
    m = (t >= start) & (t < end)
    om = rpm * RPM_TO_RAD_S
    tt = t[m]
    A = np.column_stack([np.ones_like(tt), tt, np.cos(om * tt), np.sin(om * tt), np.cos(2 * om * tt), np.sin(2 * om * tt)])
    x = np.linalg.lstsq(A, r["plant.p_c"][m], rcond=None)[0]
    return float(np.hypot(x[2], x[3]))


def test_the_afc_adapts_at_once_after_a_speed_step_and_holds_after_a_reference_step(fmu_dir: Path, plant_13) -> None:
    # plant 13 with its design and the AFC on the integrated w2 frequency (w2_afc = 2): its residual
    # phasor is demodulated by its own phase reference, not the tracking filter, so after a move of the w2
    # frequency it adapts at once (the warm start's U_1, scaled by the model's phasor, is off here: its
    # valve resonates near 400 rpm's w2); the hold of c and U_h (ADAPT_HOLD) used to keep it still for
    # 0.375 s, cancelling nothing (the 1x over 0.3-0.6 s after the step measured 0.89 x mode 1's, now 0.56 x;
    # over 0.4-0.7 s 0.74 x, now 0.23 x). After a move of the reference the residual is the step's transient,
    # not w2: there U_1 still holds (measured without that hold: the settling 1.20 -> 1.30 s on this plant).
    # Truth: mode 1 on the same step; the FMU ticks as the Python reference.
    plant, mode1, controller, m2 = plant_13
    settings = {**controller, "w2_afc": 2}
    step = 2.0
    speed = lambda t: np.where(t < step, 200.0, 400.0)  # noqa: E731
    r1 = bench.simulate(fmu_dir, 1, plant, rpm=speed, duration=2.8, controller=mode1)
    r2 = bench.simulate(fmu_dir, 2, plant, rpm=speed, duration=2.8, controller=settings, record=("w2_afc_re", "w2_afc_im"))
    for start, frac in ((0.3, 0.7), (0.4, 0.4)):
        a = [_first_harmonic(r, step + start, step + start + 0.3, 400.0) for r in (r1, r2)]
        assert a[1] < frac * a[0], (start, a)
    t = r2["time"]
    u1 = r2["controller.w2_afc_re"] + 1j * r2["controller.w2_afc_im"]
    moved = (t > step + 0.005) & (t < step + 0.1)
    assert np.abs(u1[moved] - u1[moved][0]).max() > 0.01  # it adapts within 0.1 s of the step
    replay = replayed(m2.with_adaptation(w2_afc=2), r2)
    assert_ticks_as(r2, "w2_afc", replay.u1, replay.u_v)
    rr = bench.simulate(fmu_dir, 2, plant, rpm=400.0, p_ref=lambda t: np.where(t < step, 0.7, 0.5), duration=2.6,
                        controller=settings, record=("w2_afc_re", "w2_afc_im"))
    t = rr["time"]
    u1 = rr["controller.w2_afc_re"] + 1j * rr["controller.w2_afc_im"]
    held = (t > step) & (t < step + 0.3)  # the reference 10 % off its low-pass for 0.13 s, then ADAPT_HOLD / track_sigma
    assert np.all(u1[held] == u1[held][0]) and np.any(u1[t > step + 0.4] != u1[held][0])


def test_a_reference_step_keeps_the_2x_off_where_its_trial_failed(fmu_dir: Path, tmp_path: Path) -> None:
    # hidden plant 20 with the design `design --plant` makes for its true parameters, the AFC on the
    # integrated w2 frequency (what ships there), 400 rpm, no noise: at 0.7 MPa the 2x's trial fails
    # (U_2 = 0 from before 3 s), and a reference step 0.7 -> 0.5 MPa at 4 s keeps that verdict. The
    # truth is the same loop without the 2x canceller (adapt_harmonics 1): 1.0-1.5 s after the step
    # the residual is its (measured 1.00 x). Before, the step began a new trial, whose U_2 moved the
    # fundamental through the asymmetric valve (measured 1.81 x; table 3 of rig_to_design.py settled
    # 1.50 s after the step on this plant, 0.65 s with the verdict kept)
    toml = tmp_path / "plant.toml"
    toml.write_text(parameter_set_text(hidden_plant(20)))
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli_main(["design", "--plant", str(toml), "-o", str(tmp_path / "design.json"), "--no-predict"]) == 0
    d = Design.from_json(tmp_path / "design.json")
    controller = {**design_parameters(d), **named_mode2_design(str(toml), base=d), "w2_afc": 2}
    plant = hidden_plant(20)

    def run(extra: dict) -> dict:
        return bench.simulate(fmu_dir, 2, plant, rpm=400.0, p_ref=lambda t: np.where(t < 4.0, 0.7, 0.5), duration=5.5,
                              controller={**controller, **extra}, record=("w2_harmonic2_re", "w2_harmonic2_im"))

    r2, off = run({}), run({"adapt_harmonics": 1})
    t = r2["time"]
    u2 = np.abs(r2["controller.w2_harmonic2_re"] + 1j * r2["controller.w2_harmonic2_im"])
    assert np.all(u2[(t > 3.0) & (t < 4.0)] == 0.0)  # the trial failed before the step
    m = t >= 5.0
    pp = [bench.metrics.peak_to_peak(t[m], r["plant.p_c"][m]) for r in (r2, off)]
    assert pp[0] < 1.1 * pp[1]


#: A user's w2 scenario on the lock-step rig emulator playing hidden plant 13 with the rig's sensor
#: noise, mode 2 with the AFC on the integrated w2 frequency, for 5 s.
NOISY_13 = """name = "w2-13"
duration = "5 s"
communication_step = "1 ms"

[plant]
kind = "rig"
emulator = true
real_time = false
transport = "virtual"
noise_seed = 13
hidden_plant = 13

[controller]
mode = 2
design = "design.json"
mode2_design = "plant.toml"

[controller.parameters]
w2_afc = 2

""" + W2_INPUTS


def test_on_the_noisy_rig_emulator_plant_13s_level_holds_with_the_2x(plant_13_files: Path, plant_13) -> None:
    # the drift `benchmarks/rig_to_design.py --only 13 --mode2-duration 6` measured (the fit's design,
    # 0.132 -> 0.188 x mode 1 over the last 1 s of 3 s -> of 6 s): here with the true plant's design, the
    # same noise seed, p_c peak to peak about its line over 2-3 s and 4-5 s, 30.4 -> 45.8 kPa before
    # (the AFC handed to windows by the 2x's trial, which drifted in the noise; 43.1 over 5-6 s), now
    # 30.4 -> 16.3 kPa (17.8 over 5-6 s). The FMU's valve command equals the reference's on every tick
    # (the run's recorded measurements).
    tmp = plant_13_files
    (tmp / "noisy.toml").write_text(NOISY_13)
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli_main(["run", str(tmp / "noisy.toml"), "-o", str(tmp / "noisy")]) == 0
    r = timeseries(tmp / "noisy")
    t = r["time"]

    def pp(start: float) -> float:
        m = bench.metrics.window_mask(t, start, start + 1.0)
        return bench.metrics.peak_to_peak(t[m], r["plant.p_c"][m])

    assert pp(4.0) < pp(2.0)  # the level holds (measured 16.3 against 30.4 kPa; before, 45.8)
    assert pp(4.0) < 0.15 * 229e3  # table 1's goal against mode 1's 229 kPa there
    replay = replayed(plant_13[3].with_adaptation(w2_afc=2), r, speed="plant.shaft_speed",
                      feedback_age="plant.feedback_age")
    assert np.max(np.abs(r["controller.u_v"][1:] - replay.u_v[:-1])) < 1e-8
    assert replay.ref.ident[1].e0known == 1  # the 2x was tried
