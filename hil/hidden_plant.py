"""A plant with hidden parameters for the rig emulator: the truth an identification must find.

:func:`hidden_plant` draws, from a seed, a plant that is not the paper's: k_pc, k_po and
k_dc each uniform within +-30 % of the paper's values, a second-order valve (omega 35-70
rad/s, damping 0.3-0.7 rising and 0.8-1.3 falling), dead times 15-30 ms rising and falling
(asymmetric), and the paper's u_zero, w1 = 0 and w2 (0.15 MPa, order 1, phase 0, no
modulation: zero at standstill, as in the shipped scenarios; a random phase would put a
constant of up to 0.15 MPa on p_c at 0 rpm, which the paper's controller does not reject). The same seed gives the same plant
on every machine (numpy's PCG64), so a test or benchmark compares a fit with the truth
without reading it from the run.

A scenario selects it with ``[plant] hidden_plant = SEED`` (emulator only); the emulator
gets the values as its plant's start values, and its sensor noise as usual from
``noise_seed``.
"""

from __future__ import annotations

import numpy as np

from smartbrake.fmu_src.plant_defaults import K_DC, K_PC, K_PO, PLANT_STARTS

#: Relative spread of k_pc, k_po and k_dc around the paper's values.
SPREAD = 0.3
#: Dead-time range, s (rising and falling drawn apart).
DEAD_TIME_RANGE = (0.015, 0.030)
#: The valve's natural frequency range, rad/s.
VALVE_OMEGA_RANGE = (35.0, 70.0)


def hidden_plant(seed: int) -> dict[str, float | int | bool]:
    """The hidden plant of ``seed``: HydraulicBrake parameter values (SI)."""
    rng = np.random.default_rng(np.random.SeedSequence([0x5EED, int(seed)]))

    def around(value: float) -> float:
        return float(value * rng.uniform(1.0 - SPREAD, 1.0 + SPREAD))

    return {
        "k_pc": around(K_PC),
        "k_po": around(K_PO),
        "k_dc": around(K_DC),
        "valve_order": 2,
        "valve_omega": float(rng.uniform(*VALVE_OMEGA_RANGE)),
        "valve_zeta": float(rng.uniform(0.3, 0.7)),
        "valve_zeta_fall": float(rng.uniform(0.8, 1.3)),
        "dead_time": float(rng.uniform(*DEAD_TIME_RANGE)),
        "dead_time_fall": float(rng.uniform(*DEAD_TIME_RANGE)),
        "dead_time_asymmetric": True,
        "w2_amplitude": float(PLANT_STARTS["w2_amplitude"]),
    }
