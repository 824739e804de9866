"""Mode 2 (w2 cancellation) against mode 1 on the simulated closed loop: the issue's table,
the 8 corners, saturation, and the figures.

Usage::

    .venv/bin/python benchmarks/w2_cancellation.py [--fmu-dir build/fmu] [--out out/w2_cancellation]
                                                  [--no-figures] [--grid]

Every number is a closed-loop co-simulation of BrakeController.fmu and HydraulicBrake.fmu
(``master.closed_loop``, 1 ms steps). Metric: the residual peak-to-peak of p_c
(``scenarios.metrics.peak_to_peak``, linear detrend) over the last ``WINDOW`` seconds of a
run at a constant reference of 0.7 MPa with the plant's w2 amplitude 0.15 MPa; the ratio
is mode 2 over mode 1 on the same plant.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from smartbrake.controller.cancellation import Mode2Design, ValveModel, default_mode2_design, design_mode2
from smartbrake.controller.design import RPM_TO_RAD_S, design_grid, interpolate_grid, load_default_design
from smartbrake.fmu_src.controller_defaults import design_parameters
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot, plant_fmu_slot
from smartbrake.master.recorder import Result
from smartbrake.scenarios import metrics

#: Constant caliper-pressure reference of the table (MPa).
P_REF = 0.7
#: Plant w2 amplitude of the table (Pa).
W2_AMPLITUDE = 1.5e5
#: Simulated time per case (s) and the final window the residual is measured over (s).
DURATION = 4.0
WINDOW = 1.0

#: The issue's goals (ratio mode 2 / mode 1).
GOALS = {"nominal": 0.1, "k_pc/k_po +-20 %": 0.2, "frequency +-5 %": 0.15, "rig-fit": 0.2}


@dataclass(frozen=True)
class Case:
    """One row of the table: a plant and a speed."""

    group: str
    name: str
    rpm: float
    plant: Mapping[str, Any]


def table_cases() -> list[Case]:
    """The rows of the issue's table."""
    cases: list[Case] = []
    for rpm in (200.0, 400.0):
        cases.append(Case("nominal", "nominal", rpm, {}))
    for rpm in (200.0, 400.0):
        for name, key, f in (("k_pc +20 %", "k_pc", 1.2), ("k_pc -20 %", "k_pc", 0.8),
                             ("k_po +20 %", "k_po", 1.2), ("k_po -20 %", "k_po", 0.8)):
            cases.append(Case("k_pc/k_po +-20 %", name, rpm, {key: {"k_pc": 40.0, "k_po": 70.0}[key] * f}))
    for rpm in (200.0, 400.0):
        for order in (0.95, 1.05):
            cases.append(Case("frequency +-5 %", f"w2_order {order}", rpm, {"w2_order": order}))
    rig = rig_fit_parameters()
    for rpm in (200.0, 400.0):
        cases.append(Case("rig-fit", "rig-fit", rpm, rig))
    return cases


def rig_fit_parameters() -> dict[str, Any]:
    """The colleague's rig-fit parameter set of HydraulicBrake."""
    from smartbrake.fmu_src.parameter_sets import load_parameter_set

    return dict(load_parameter_set("rig-fit"))


def corner_plants() -> list[dict[str, float]]:
    """The 8 corners of k_pc, k_po, k_dc +-30 % (k_dc in Pa/V at the FMU boundary)."""
    out = []
    for s_pc in (0.7, 1.3):
        for s_po in (0.7, 1.3):
            for s_dc in (0.7, 1.3):
                out.append({"k_pc": 40.0 * s_pc, "k_po": 70.0 * s_po, "k_dc": 0.35e6 * s_dc})
    return out


def simulate(fmu_dir: Path, mode: int, plant: Mapping[str, Any], *, rpm: float | Callable[[np.ndarray], np.ndarray] = 0.0,
             p_ref: float | Callable[[np.ndarray], np.ndarray] = P_REF, duration: float = DURATION,
             controller: Mapping[str, Any] | None = None, w2_amplitude: float = W2_AMPLITUDE) -> Result:
    """One closed-loop run.

    Parameters
    ----------
    fmu_dir : Path
        Folder with BrakeController.fmu and HydraulicBrake.fmu.
    mode : int
        Controller mode (1 or 2).
    plant : mapping
        Plant parameters on top of ``w2_amplitude``.
    rpm : float or callable
        Shaft speed in rpm, constant or a function of time (s).
    p_ref : float or callable
        Reference in MPa, constant or a function of time.
    duration : float
        Simulated time (s).
    controller : mapping, optional
        Further controller parameters (e.g. another design's).
    w2_amplitude : float
        Plant w2 amplitude (Pa).

    Returns
    -------
    Result
    """
    speed = (lambda t: rpm(t) * RPM_TO_RAD_S) if callable(rpm) else (lambda t: np.full_like(t, rpm * RPM_TO_RAD_S))
    ref = (lambda t: p_ref(t) * 1e6) if callable(p_ref) else (lambda t: np.full_like(t, p_ref * 1e6))
    loop = closed_loop(plant_fmu_slot(fmu_dir / "HydraulicBrake.fmu"), controller_fmu_slot(fmu_dir / "BrakeController.fmu"),
                       1e-3)
    return loop.run(duration, {"p_ref": ref, "shaft_speed": speed, "u_v_open_loop": lambda t: np.full_like(t, 7.0)},
                    parameters={"plant": {"w2_amplitude": w2_amplitude, **plant},
                                "controller": {"mode": mode, **(controller or {})}})


def residual(result: Result, window: float = WINDOW) -> float:
    """Peak-to-peak of p_c (Pa) over the last ``window`` seconds, linear detrend."""
    t = result["time"]
    m = metrics.window_mask(t, t[-1] - window, t[-1])
    return metrics.peak_to_peak(t[m], result["plant.p_c"][m])


def ratio(fmu_dir: Path, plant: Mapping[str, Any], rpm: float, controller2: Mapping[str, Any] | None = None,
          duration: float = DURATION) -> tuple[float, float, float]:
    """(mode-1 residual, mode-2 residual, ratio) on one plant at a constant speed."""
    r1 = residual(simulate(fmu_dir, 1, plant, rpm=rpm, duration=duration))
    r2 = residual(simulate(fmu_dir, 2, plant, rpm=rpm, duration=duration, controller=controller2))
    return r1, r2, r2 / r1


def staircase(t: np.ndarray) -> np.ndarray:
    """Reference staircase for the tracking comparison (MPa): 0.3 -> 0.7 -> 0.5 -> 0.8."""
    return np.select([t < 0.5, t < 1.5, t < 2.5], [0.3, 0.7, 0.5], 0.8)


def tracking_rms(result: Result, t0: float = 0.5) -> float:
    """RMS tracking error p_c - p_ref (Pa) from ``t0`` on."""
    t = result["time"]
    m = t >= t0
    return metrics.rms_error(t[m], result["plant.p_c"][m], result["input.p_ref"][m])


def corners(fmu_dir: Path, rpm: float, controller2: Mapping[str, Any] | None = None) -> list[dict[str, Any]]:
    """Stability and tracking at the 8 corners: staircase reference at ``rpm``."""
    rows = []
    for plant in corner_plants():
        r1 = simulate(fmu_dir, 1, plant, rpm=rpm, p_ref=staircase, duration=3.5)
        r2 = simulate(fmu_dir, 2, plant, rpm=rpm, p_ref=staircase, duration=3.5, controller=controller2)
        e1, e2 = tracking_rms(r1), tracking_rms(r2)
        finite = bool(np.all(np.isfinite(r2["plant.p_c"])))
        rows.append({"plant": plant, "rpm": rpm, "rms1": e1, "rms2": e2, "finite": finite,
                     "res1": residual(r1, 0.9), "res2": residual(r2, 0.9)})
    return rows


def print_table(fmu_dir: Path) -> list[tuple[Case, float, float, float]]:
    """Print and return the issue's table."""
    rows = []
    print(f"{'condition':<18} {'case':<14} {'rpm':>5} {'mode 1 p-p':>11} {'mode 2 p-p':>11} {'ratio':>7} {'goal':>6}")
    for case in table_cases():
        r1, r2, q = ratio(fmu_dir, case.plant, case.rpm)
        rows.append((case, r1, r2, q))
        goal = GOALS[case.group]
        flag = "ok" if q <= goal else "MISS"
        print(f"{case.group:<18} {case.name:<14} {case.rpm:5.0f} {r1 / 1e3:9.1f}kPa {r2 / 1e3:9.2f}kPa {q:7.3f} "
              f"{goal:6.2f} {flag}")
    return rows


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fmu-dir", type=Path, default=Path("build/fmu"))
    p.add_argument("--out", type=Path, default=Path("out/w2_cancellation"))
    p.add_argument("--no-figures", action="store_true")
    args = p.parse_args(argv)
    t0 = time.time()
    print_table(args.fmu_dir)
    print(f"({time.time() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
