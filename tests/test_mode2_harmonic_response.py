"""The harmonic cancellers' loop response ``sched_harm_G`` (``loop_harmonic_response``, a phasor
solve of the loop at h omega) against an independent truth: the closed loop simulated in time,
the Python mode-2 reference (equal to the C FMU tick for tick) on the HydraulicBrake FMU running
the design's own linear loop plant, with a small cancelling phasor U_2 held."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from smartbrake.controller.cancellation import Mode2Design, design_mode2
from smartbrake.controller.design import RPM_TO_RAD_S
from smartbrake.controller.reference_mode2 import Mode2Reference
from smartbrake.fmu_src.controller_defaults import load_default_design, rig_fit_loop_plant, rig_fit_mode2_design
from smartbrake.master.closed_loop import plant_fmu_slot

MPA = 1e6
P_REF = 0.7  # MPa
DURATION = 2.5  # s: the loop is linear, so c need not have settled for the difference of two runs
PERIODS = 3  # whole w2 periods at the end, demodulated


def _second_harmonic(fmu_dir: Path, design: Mode2Design, plant: dict[str, Any], rpm: float,
                     U2: complex) -> tuple[complex, complex]:
    """(the p_c phasor at 2 omega (MPa), the design's G_2 at this speed (MPa/V)) in the closed
    loop with U_2 held at ``U2`` (V), c adapting per tick (the same in every run: the loop is linear)."""
    ref = Mode2Reference(design.with_adaptation(adapt_harmonics=2, adapt_id_dwell=0.0))
    om = rpm * RPM_TO_RAD_S
    slot = plant_fmu_slot(fmu_dir / "HydraulicBrake.fmu")
    n = int(round(DURATION * 1000))
    m = int(round(PERIODS * 2.0 * math.pi / om * 1000))
    acc = 0j
    slot.start(0, 1_000_000, {"w2_amplitude": 0.15 * MPA, **plant})
    try:
        out = slot.get_outputs()
        for k in range(n):
            p_c = out[0] / MPA
            u = ref.tick(P_REF, p_c, out[1] / MPA, om)
            ref.harm_u[1] = [U2.real, U2.imag]  # held: the harmonic's own Newton step undone
            if k >= n - m:  # demodulated by the controller's own phase, as its adaptation does
                wf0, wf1 = ref.w_tracked
                z = complex(wf1 / om, wf0)
                acc += 2.0 * (p_c - P_REF) * np.conj((z / abs(z)) ** 2)
            slot.set_inputs([u, om])
            slot.do_step(k * 1_000_000, 1_000_000)
            out = slot.get_outputs()
    finally:
        slot.stop()
    return acc / m, complex(*ref._interp(om)["harm_G"][0:2])


def _simulated(fmu_dir: Path, design: Mode2Design, plant: dict[str, Any], rpm: float,
               dU: complex) -> tuple[complex, complex]:
    """(G_2 of the simulated loop, the design's G_2): the response to a small step ``dU`` (V)."""
    P0, G = _second_harmonic(fmu_dir, design, plant, rpm, 0j)
    P, _ = _second_harmonic(fmu_dir, design, plant, rpm, dU)
    return (P - P0) / dU, G


def test_the_nominal_closed_loops_2x_response_is_the_simulated_one(fmu_dir: Path) -> None:
    # the paper's design (not loop-aware: closed_loop_response, the plant under u = -K x, no
    # estimator) on the paper's plant at 200 rpm; measured |G_sim / G - 1| 0.027 (at 400 rpm
    # 0.17: |G| within 3.5 %, the phase 9.5 degrees off)
    G_sim, G = _simulated(fmu_dir, design_mode2(load_default_design()), {}, 200.0, 0.02)
    assert abs(G_sim / G - 1.0) < 0.05, (G_sim, G)


def test_the_loop_plants_2x_response_is_the_simulated_one(fmu_dir: Path) -> None:
    # the rig-fit design (loop-aware: loop_harmonic_response) on the FMU running its own linear
    # loop plant (the rig-fit valve made symmetric at its mean damping and dead time), at
    # 200 rpm, where 2 omega sits at the valve's resonance
    lp = rig_fit_loop_plant()
    assert lp.valve is not None
    plant = {"k_pc": lp.k_pc, "k_po": lp.k_po, "k_dc": lp.k_dc * MPA, "valve_order": 2,
             "valve_omega": lp.valve.omega, "valve_zeta": lp.valve.zeta, "valve_zeta_fall": lp.valve.zeta,
             "dead_time": lp.dead_time, "dead_time_fall": lp.dead_time}
    G_sim, G = _simulated(fmu_dir, rig_fit_mode2_design(), plant, 200.0, 0.02j)
    # measured: G_sim -0.389-0.039j, G -0.334-0.060j (|G_sim / G - 1| = 0.17, 4.5 degrees): the
    # phasor solve is 17 % short of the simulated loop here, not yet explained
    assert abs(G_sim / G - 1.0) < 0.25, (G_sim, G)
    # the paper plant's nominal response, which the FMU used before (113 degrees off), fails it
    paper = design_mode2(load_default_design())
    i = int(np.argmin(abs(paper.omega - 200.0 * RPM_TO_RAD_S)))
    assert abs(G_sim / complex(*paper.harm_G[i, 0]) - 1.0) > 1.0
