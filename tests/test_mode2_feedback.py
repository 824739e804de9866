"""Mode 2 knows its feedback (issue 9) and its adaptive parts (issue 15): the C FMU against
the Python reference with the online identification, the 2x harmonic, the AFC and stale feedback;
the freeze directly on the FMU (and mode 1's prediction on stale feedback, against its reference);
and the freeze in lock-step HIL with a ``silent`` fault."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from smartbrake.controller.cancellation import Mode2Design
from smartbrake.controller.design import load_default_design
from smartbrake.controller.reference import ControllerReference
from smartbrake.controller.reference_mode2 import Mode2Reference
from smartbrake.fmu_src.controller_defaults import default_mode2_design, design_parameters
from smartbrake.hil.faults import parse_fault
from smartbrake.hil.session import RigOptions, open_rig
from smartbrake.master.closed_loop import CONTROLLER_OUTPUTS, HIL_CONTROLLER_INPUTS, closed_loop
from smartbrake.master.fmu_check import CONTROLLER_CONTRACT, check_fmu
from smartbrake.master.fmu_slot import FMUSlot

MPA = 1e6
STEP = 1e-3
#: Controller locals read besides the outputs.
STATE = ("w2_correction_re", "w2_correction_im", "w2_guard", "w2_kappa_ratio_re", "w2_kappa_ratio_im",
         "w2_harmonic2_re", "w2_harmonic2_im", "w2_afc_re", "w2_afc_im", "u_ff", "feedback_fresh")
#: guard_rearm 10: these inputs are no plant and never settle, so the hold of the adaptation after
#: a change (cancellation.ADAPT_HOLD) would keep c still; test_mode2 checks the hold in a closed loop
ADAPTIVE = {"adapt_id_dwell": 0.1, "adapt_harmonics": 2, "guard_rearm": 10.0}


def _slot(controller: Path) -> FMUSlot:
    return FMUSlot(check_fmu(controller, CONTROLLER_CONTRACT, "controller"), "controller", HIL_CONTROLLER_INPUTS,
                   (*CONTROLLER_OUTPUTS, *STATE))


def _inputs(n: int, seed: int = 7) -> np.ndarray:
    """p_ref, p_c, p_o (MPa), speed (rad/s), feedback age (s): a w2 at the shaft speed with a
    second harmonic, steps, both valve limits, and three stale windows."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * STEP
    p_ref = np.where(t < 1.2, 0.7, np.where(t < 1.6, 0.98, 0.5))
    speed = np.interp(t, [0, 0.3, 1.5, 2.2, 2.4, 3.0], [0.0, 0.0, 50.0, -30.0, 60.0, 60.0])
    phase = np.cumsum(np.abs(speed)) * STEP
    p_c = 0.6 + 0.15 * np.sin(phase) + 0.03 * np.sin(2 * phase + 0.4) + 0.01 * rng.standard_normal(n)
    p_o = p_c - 0.1 * np.sin(4.0 * t) + 0.01 * rng.standard_normal(n)
    age = np.full(n, STEP)
    age[(t >= 0.9) & (t < 0.95)] = 0.02
    age[(t >= 2.0) & (t < 2.004)] = 1e6
    age[(t >= 1.0) & (t < 1.1)] = 1.0
    return np.column_stack([p_ref, p_c, p_o, speed, age])


def _run_fmu(controller: Path, x: np.ndarray, params: dict) -> np.ndarray:
    slot = _slot(controller)
    slot.start(0, 1_000_000, params)
    rows = []
    try:
        for k, (r, pc, po, sp, age) in enumerate(x):
            slot.set_inputs([r * MPA, pc * MPA, po * MPA, sp, 7.0, age])
            slot.do_step(k * 1_000_000, 1_000_000)
            rows.append(slot.get_outputs().copy())
    finally:
        slot.stop()
    return np.array(rows)


@pytest.fixture(scope="module")
def controller(fmu_build) -> Path:
    return fmu_build("BrakeController")


#: the cases of the tick-for-tick tests: c per tick or with the identification, the AFC (w2_afc = 1) both ways,
#: and the AFC on the integrated w2 frequency (w2_afc = 2)
CASES = pytest.mark.parametrize(("dwell", "afc"), [(0.0, 0), (ADAPTIVE["adapt_id_dwell"], 0), (0.0, 1),
                                                   (ADAPTIVE["adapt_id_dwell"], 1), (ADAPTIVE["adapt_id_dwell"], 2)],
                                ids=["per-tick", "identification", "afc-per-tick", "afc-identification",
                                     "afc-shaft-identification"])


def _design(dwell: float, afc: int) -> tuple[Mode2Design, dict]:
    """The default mode-2 design with these settings, and the FMU parameters that set them."""
    m2 = default_mode2_design().with_adaptation(adapt_gain=0.01, w2_afc=afc, **{**ADAPTIVE, "adapt_id_dwell": dwell})
    return m2, {"mode": 2, "w2_afc": afc, **{k: v for k, v in design_parameters(m2.base, m2).items()
                                             if k.startswith(("adapt_", "guard_"))}}


@CASES
def test_adaptive_mode2_ticks_equal_the_python_reference(controller: Path, dwell: float, afc: int) -> None:
    m2, params = _design(dwell, afc)
    x = _inputs(3000)
    out = _run_fmu(controller, x, params)
    ref = Mode2Reference(m2)
    expected = []
    for r, pc, po, sp, age in x:
        u_v = ref.tick(r, pc, po, sp, age)
        rho, u2, u1 = ref.kappa_ratio, ref.harmonic, ref.afc
        expected.append([u_v, *(ref.x_hat * [MPA, MPA, 1, MPA, MPA]), ref.a, ref.b, ref.guard, rho.real, rho.imag,
                         u2.real, u2.imag, u1.real, u1.imag, ref.u_ff, float(ref.fresh)])
    expected = np.array(expected)
    got = out[:, [0, 1, 2, 3, 5, 6, *range(7, 7 + len(STATE))]]
    # equal but for the rounding of the Pa <-> MPa conversion at the FMU boundary
    np.testing.assert_allclose(got[:, 0], expected[:, 0], rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(got[:, 1:6], expected[:, 1:6], rtol=1e-9, atol=1e-5)
    np.testing.assert_allclose(got[:, 6:], expected[:, 6:], rtol=1e-9, atol=1e-9)
    # the pieces acted (these inputs are no plant: the residual does not follow c): per tick the
    # harmonic adapted (with the identification it starts only once c has cancelled the
    # fundamental, which it cannot here), with the identification rho moved; stale ticks seen
    fresh = got[:, -1]
    if afc:  # U_1 moved, c stayed 0
        assert np.abs(got[:, 13] + 1j * got[:, 14]).max() > 1e-3 and np.all(got[:, 6:8] == 0.0)
    elif dwell > 0:
        assert np.any(got[:, 9] + 1j * got[:, 10] != 1.0)
    else:
        assert np.abs(got[:, 11] + 1j * got[:, 12]).max() > 1e-3
    assert fresh.min() == 0.0 and np.count_nonzero(fresh == 0.0) == 50 + 4 + 100


@CASES
def test_stale_feedback_is_ignored_and_the_adaptation_holds(controller: Path, dwell: float, afc: int) -> None:
    """While the feedback is stale the controller predicts: its command cannot depend on the
    measurements it was given then, and the adapted state does not move (per-tick Newton steps
    with the design's kappa, or the identification's windows)."""
    m2, params = _design(dwell, afc)
    x = _inputs(2700)
    stale = ~(x[:, 4] <= m2.feedback_age_max)
    garbage = x.copy()
    rng = np.random.default_rng(3)
    garbage[stale, 1:3] = rng.uniform(-5.0, 5.0, size=(int(stale.sum()), 2))  # nonsense in the stale ticks
    a, b = _run_fmu(controller, x, params), _run_fmu(controller, garbage, params)
    np.testing.assert_array_equal(a, b)  # bit for bit: the stale measurements were never used
    guard = a[:, len(CONTROLLER_OUTPUTS) + STATE.index("w2_guard")]
    if dwell == 0.0 and not afc:  # c per tick: the growth trip cut to mode 1's law (tick 1189) before stale ticks,
        cut = np.flatnonzero(guard == 0.0)
        assert cut.size and np.any(stale[cut[0]:])  # which mode 1's own estimate beside it predicts through too
    window = np.nonzero((np.arange(len(x)) * STEP >= 1.0) & stale)[0][:100]
    held = a[window][:, 7:16]  # c, guard, rho, U_2, U_1
    np.testing.assert_array_equal(held, np.broadcast_to(a[window[0] - 1, 7:16], held.shape))
    moving = slice(14, 16) if afc else slice(7, 9)  # U_1, or c
    assert np.any(a[window[-1] + 1:, moving] != a[window[0], moving])  # and it moves again after
    # the control of the feedback that is fresh again is not a jump: the command stays in range
    assert np.all((a[:, 0] >= 7.0) & (a[:, 0] <= 10.0))


def test_mode1_predicts_on_stale_feedback_as_its_reference(controller: Path) -> None:
    """Mode 1 (no cancellation) does as mode 2 does: on stale feedback its estimator predicts without
    correcting, so garbage measurements in the stale ticks change nothing, and it is
    controller.reference's tick with the freshness given."""
    params = {"mode": 1}
    x = _inputs(2700)
    stale = ~(x[:, 4] <= default_mode2_design().feedback_age_max)
    garbage = x.copy()
    garbage[stale, 1:3] = np.random.default_rng(3).uniform(-5.0, 5.0, size=(int(stale.sum()), 2))
    a, b = _run_fmu(controller, x, params), _run_fmu(controller, garbage, params)
    np.testing.assert_array_equal(a, b)  # bit for bit: the stale measurements were never used
    ref = ControllerReference(load_default_design())
    expected = []
    for (r, pc, po, _, _), fresh in zip(x, ~stale, strict=True):
        u_v = ref.tick(r, pc, po, fresh=bool(fresh))
        expected.append([u_v, *(ref.x_hat[:3] * [MPA, MPA, 1]), ref.w1_filtered, *(ref.x_hat[3:] * MPA), float(fresh)])
    got = a[:, [*range(len(CONTROLLER_OUTPUTS)), len(CONTROLLER_OUTPUTS) + STATE.index("feedback_fresh")]]
    # equal but for the rounding of the Pa <-> MPa conversion at the FMU boundary
    np.testing.assert_allclose(got, np.array(expected), rtol=1e-9, atol=1e-6)
    assert np.count_nonzero(got[:, -1] == 0.0) == 50 + 4 + 100 and got[:, 0].max() == 10.0 and got[:, 0].min() == 7.0


def _hil(plant: Path, controller: Path, tmp: Path, faults: list[str], params: dict) -> dict[str, np.ndarray]:
    opts = RigOptions(transport="virtual", lockstep=True, plant_fmu=plant, can_log=tmp / "can.blf",
                      plant_parameters={"w2_amplitude": 1.5e5}, faults=[parse_fault(f) for f in faults])
    with open_rig(opts, STEP) as rig:
        result = closed_loop(rig.slot, _slot(controller), STEP).run(
            2.0, {"p_ref": lambda t: np.full_like(t, 0.7 * MPA), "shaft_speed": lambda t: np.full_like(t, 41.9),
                  "u_v_open_loop": lambda t: np.full_like(t, 7.0)},
            parameters={"controller": {"mode": 2, **params}})
    return {k: np.asarray(result[k]) for k in ("time", "plant.p_c", "plant.feedback_age", "controller.u_v",
                                                "controller.feedback_fresh", "controller.w2_correction_re",
                                                "controller.w2_correction_im")}


def test_lockstep_silent_fault_freezes_mode2_and_it_resumes(fmu_build, tmp_path: Path) -> None:
    """A rig that stays silent for 8 periods (below the 10-period abort): the rig slot's data
    age reaches the controller, which freezes for those periods and resumes cleanly."""
    plant, controller = fmu_build("HydraulicBrake"), fmu_build("BrakeController")
    clean = _hil(plant, controller, tmp_path, [], {})
    t_fault = 1.5
    hit = _hil(plant, controller, tmp_path, [f"silent@{t_fault}+0.008"], {})
    t = hit["time"]
    stale = hit["controller.feedback_fresh"] == 0.0
    # the freshness came from the rig slot's data age, which only the fault made stale
    assert clean["controller.feedback_fresh"].min() == 1.0
    assert np.all(hit["plant.feedback_age"][:-1][stale[1:]] > 0.0025)
    assert 5 <= np.count_nonzero(stale) <= 9 and t[stale].min() >= t_fault
    c = hit["controller.w2_correction_re"] + 1j * hit["controller.w2_correction_im"]
    i = np.nonzero(stale)[0]
    assert np.all(c[i] == c[i[0] - 1])  # held through the stale periods
    # no transient worse than one w2 period: from one period (0.15 s at 400 rpm) after the
    # fault, p_c is the clean run's within 2 % of the w2 amplitude
    after = t >= t_fault + 0.008 + 0.15
    assert np.max(np.abs(hit["plant.p_c"][after] - clean["plant.p_c"][after])) < 0.02 * 1.5e5
    # ... and in that first period never further from it than the mode-1 residual's half amplitude
    first = (t >= t_fault) & ~after
    assert np.max(np.abs(hit["plant.p_c"][first] - clean["plant.p_c"][first])) < 0.5 * 1.5e5
