"""Mode 2 (w2 cancellation) against mode 1 on the simulated closed loop: the issue's table,
the 8 corners, saturation, and the figures.

Usage::

    .venv/bin/python benchmarks/w2_cancellation.py [--fmu-dir DIR] [--out out/w2_cancellation]
                                                  [--no-figures] [--grid] [--adaptive]

``--adaptive`` prints only the table of the adaptive canceller's goals (online
identification, the 2x harmonic, convergence after a change; :func:`adaptive_table`).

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
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from smartbrake.arguments import Parser
from smartbrake.controller.cancellation import SCHED_N, LoopPlant, cancelling_input_range, design_mode2
from smartbrake.controller.design import RPM_TO_RAD_S, load_default_design
from smartbrake.errors import InputError
from smartbrake.fmu_src import fmu_cache
from smartbrake.fmu_src.controller_defaults import design_parameters, rig_fit_loop_plant, rig_fit_mode2_design
from smartbrake.fmu_src.plant_defaults import K_DC, K_PC, K_PO, U_V_MAX, U_ZERO
from smartbrake.master.closed_loop import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS, closed_loop, plant_fmu_slot
from smartbrake.master.export import parse_assignment, typed_value
from smartbrake.master.fmu_check import CONTROLLER_CONTRACT, check_fmu
from smartbrake.master.fmu_slot import FMUSlot
from smartbrake.master.recorder import Result
from smartbrake.master.slot import ParameterValue
from smartbrake.scenarios import metrics
from smartbrake.scenarios.predict import CANDIDATES
from smartbrake.scenarios.valve_bound import Voltage, plant_voltage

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
    controller: Mapping[str, Any] = field(default_factory=dict)


def table_cases() -> list[Case]:
    """The rows of the issue's table."""
    cases: list[Case] = []
    for rpm in (200.0, 400.0):
        cases.append(Case("nominal", "nominal", rpm, {}))
    for rpm in (200.0, 400.0):
        for name, key, f in (("k_pc +20 %", "k_pc", 1.2), ("k_pc -20 %", "k_pc", 0.8),
                             ("k_po +20 %", "k_po", 1.2), ("k_po -20 %", "k_po", 0.8)):
            cases.append(Case("k_pc/k_po +-20 %", name, rpm, {key: {"k_pc": K_PC, "k_po": K_PO}[key] * f}))
    for rpm in (200.0, 400.0):
        for order in (0.95, 1.05):
            # as the issue states it: the plant's w2 at 0.95 / 1.05 x the shaft frequency,
            # the controller assuming order 1 (a clean sine 5 % off since the plant stopped
            # wrapping its shaft angle)
            cases.append(Case("frequency +-5 %", f"plant order {order}", rpm, {"w2_order": order}))
    rig = rig_fit_parameters()
    for rpm in (200.0, 400.0):
        # a user with the rig-fit plant uses the rig-fit design (parameters, no rebuild)
        cases.append(Case("rig-fit", "rig-fit design", rpm, rig, rig_fit_controller()))
    return cases


def rig_fit_parameters() -> dict[str, Any]:
    """The colleague's rig-fit parameter set of HydraulicBrake."""
    from smartbrake.fmu_src.parameter_sets import load_parameter_set

    return dict(load_parameter_set("rig-fit"))


def rig_fit_controller() -> dict[str, float]:
    """The mode-2 parameters of the rig-fit design (``controller_defaults.rig_fit_mode2_design``)."""
    m2 = rig_fit_mode2_design()
    return {k: v for k, v in design_parameters(m2.base, m2).items() if k.startswith(("sched_", "adapt_", "track_", "guard_"))}


def corner_plants() -> list[dict[str, float]]:
    """The 8 corners of k_pc, k_po, k_dc +-30 % (k_dc in Pa/V at the FMU boundary)."""
    out = []
    for s_pc in (0.7, 1.3):
        for s_po in (0.7, 1.3):
            for s_dc in (0.7, 1.3):
                out.append({"k_pc": K_PC * s_pc, "k_po": K_PO * s_po, "k_dc": K_DC * s_dc})
    return out


def simulate(fmu_dir: Path, mode: int, plant: Mapping[str, Any], *, rpm: float | Callable[[np.ndarray], np.ndarray] = 0.0,
             p_ref: float | Callable[[np.ndarray], np.ndarray] = P_REF, duration: float = DURATION,
             controller: Mapping[str, Any] | None = None, w2_amplitude: float = W2_AMPLITUDE,
             record: tuple[str, ...] = ()) -> Result:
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
    record : tuple of str
        Further controller variables to record (``controller.NAME`` columns).

    Returns
    -------
    Result
    """
    speed = (lambda t: rpm(t) * RPM_TO_RAD_S) if callable(rpm) else (lambda t: np.full_like(t, rpm * RPM_TO_RAD_S))
    ref = (lambda t: p_ref(t) * 1e6) if callable(p_ref) else (lambda t: np.full_like(t, p_ref * 1e6))
    path = fmu_dir / "BrakeController.fmu"
    ctrl = FMUSlot(check_fmu(path, CONTROLLER_CONTRACT, "controller"), "controller", CONTROLLER_INPUTS,
                   (*CONTROLLER_OUTPUTS, *record))
    loop = closed_loop(plant_fmu_slot(fmu_dir / "HydraulicBrake.fmu"), ctrl, 1e-3)
    return loop.run(duration, {"p_ref": ref, "shaft_speed": speed, "u_v_open_loop": lambda t: np.full_like(t, U_ZERO)},
                    parameters={"plant": {"w2_amplitude": w2_amplitude, **plant},
                                "controller": {"mode": mode, **(controller or {})}})


def residual(result: Result, window: float = WINDOW) -> float:
    """Peak-to-peak of p_c (Pa) over the last ``window`` seconds, linear detrend."""
    return final_residual(result["time"], result["plant.p_c"], window)


def final_residual(t: np.ndarray, p_c: np.ndarray, window: float = WINDOW) -> float:
    """:func:`residual` of the samples ``p_c`` (Pa) at the times ``t`` (s)."""
    m = metrics.window_mask(t, t[-1] - window, t[-1])
    return metrics.peak_to_peak(t[m], p_c[m])


def window_residuals(t: np.ndarray, p_c: np.ndarray, count: int, window: float = WINDOW) -> np.ndarray:
    """The residuals (Pa, :func:`final_residual`'s) of the last ``count`` windows of ``window`` s one after
    the other, the earliest first: the last is :func:`final_residual`."""
    ends = t[-1] - window * np.arange(count - 1, -1, -1)
    if ends[0] - window < t[0] - 1e-9:
        raise ValueError(f"{count} windows of {window:g} s are longer than the run's {t[-1] - t[0]:g} s")
    return np.array([metrics.peak_to_peak(t[m], p_c[m]) for m in (metrics.window_mask(t, e - window, e) for e in ends)])


def mean_pressure(result: Result, window: float = WINDOW) -> float:
    """Mean p_c (Pa) over the last ``window`` seconds (the residual's window)."""
    t = result["time"]
    return float(np.mean(result["plant.p_c"][metrics.window_mask(t, t[-1] - window, t[-1])]))


def runs(fmu_dir: Path, plant: Mapping[str, Any], rpm: float, controller2: Mapping[str, Any] | None = None,
         duration: float = DURATION) -> tuple[Result, Result]:
    """The mode-1 and the mode-2 run on one plant at a constant speed.

    ``controller2`` are parameters of the mode-2 run only (mode 1 ignores w2_order).
    """
    return (simulate(fmu_dir, 1, plant, rpm=rpm, duration=duration),
            simulate(fmu_dir, 2, plant, rpm=rpm, duration=duration, controller=controller2))


def ratio(fmu_dir: Path, plant: Mapping[str, Any], rpm: float, controller2: Mapping[str, Any] | None = None,
          duration: float = DURATION) -> tuple[float, float, float]:
    """(mode-1 residual, mode-2 residual, ratio) of :func:`runs`."""
    run1, run2 = runs(fmu_dir, plant, rpm, controller2, duration)
    r1, r2 = residual(run1), residual(run2)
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


#: The guard switched off (for the comparison rows).
GUARD_OFF = {"guard_fade_out": 0.0}
#: The per-tick adaptation with the design's kappa (``adapt_id_dwell`` 0, no harmonic), whose guard
#: :func:`mismatched` shows (the default identification measures mode 1 itself).
PER_TICK = {"adapt_id_dwell": 0.0, "adapt_harmonics": 1}


def mismatched(fmu_dir: Path) -> list[dict[str, Any]]:
    """A design that does not match the plant, with and without the guard.

    Rows: the default (paper-model) design on the rig-fit plant, the rig-fit design on the
    paper's plant, at 200 and 400 rpm; ``off`` and ``on`` are the residual ratios mode 2 /
    mode 1 with the guard switched off and with the default guard, both per tick (:data:`PER_TICK`).
    """
    rows = []
    for name, plant, ctrl in (("rig-fit plant, paper design", rig_fit_parameters(), PER_TICK),
                              ("paper's plant, rig-fit design", {}, {**rig_fit_controller(), **PER_TICK})):
        for rpm in (200.0, 400.0):
            r1 = residual(simulate(fmu_dir, 1, plant, rpm=rpm))
            off = residual(simulate(fmu_dir, 2, plant, rpm=rpm, controller={**ctrl, **GUARD_OFF}))
            on = residual(simulate(fmu_dir, 2, plant, rpm=rpm, controller=ctrl))
            rows.append({"name": name, "rpm": rpm, "res1": r1, "off": off / r1, "on": on / r1})
    return rows


def print_table(fmu_dir: Path) -> list[tuple[Case, float, float, float]]:
    """Print and return the issue's table."""
    rows = []
    print(f"{'condition':<18} {'case':<14} {'rpm':>5} {'mode 1 p-p':>11} {'mode 2 p-p':>11} {'ratio':>7} {'goal':>6}")
    for case in table_cases():
        r1, r2, q = ratio(fmu_dir, case.plant, case.rpm, case.controller)
        rows.append((case, r1, r2, q))
        goal = GOALS[case.group]
        flag = "ok" if q <= goal else "MISS"
        print(f"{case.group:<18} {case.name:<14} {case.rpm:5.0f} {r1 / 1e3:9.1f}kPa {r2 / 1e3:9.2f}kPa {q:7.3f} "
              f"{goal:6.2f} {flag}")
    return rows


def saturation(fmu_dir: Path, rpm: float = 400.0) -> list[dict[str, float]]:
    """How much of w2 is still cancelled when the valve limits bind.

    The reference is raised towards the top of the valve range (u_v_max = 10 V is 1.05 MPa
    at the paper's k_dc) so the headroom falls below the cancelling amplitude; the amount
    cancelled is ``1 - A2 / A1``, A the p_c amplitude at the shaft frequency.
    """
    rows = []
    for p_ref in (0.7, 0.85, 0.9, 0.95, 1.0):
        r1 = simulate(fmu_dir, 1, {}, rpm=rpm, p_ref=p_ref)
        r2 = simulate(fmu_dir, 2, {}, rpm=rpm, p_ref=p_ref)
        t = r2["time"]
        m = metrics.window_mask(t, t[-1] - WINDOW, t[-1])
        f = rpm / 60.0
        a1 = metrics.amplitude_at_frequency(t[m], r1["plant.p_c"][m], f)
        a2 = metrics.amplitude_at_frequency(t[m], r2["plant.p_c"][m], f)
        sat = metrics.saturation_time(t[m], r2["controller.u_v"][m], U_ZERO, 10.0) / WINDOW
        rows.append({"p_ref": p_ref, "res1": residual(r1), "res2": residual(r2), "cancelled": 1.0 - a2 / a1,
                     "saturated_fraction": sat, "finite": bool(np.all(np.isfinite(r2["plant.p_c"]))),
                     "mean_error": float(np.mean(r2["plant.p_c"][m]) - p_ref * 1e6)})
    return rows


def ramp_speed(t: np.ndarray) -> np.ndarray:
    """0 rpm for 0.5 s, a ramp to 400 rpm over 3 s, then 400 rpm (rpm)."""
    return np.clip((t - 0.5) / 3.0, 0.0, 1.0) * 400.0


def grid_check() -> list[tuple[float, float, float]]:
    """Interpolation error of the mode-2 schedule at the midpoints, relative to each gain's range.

    Returns ``[(spacing_rpm, L_c error, cancelling-gain error)]`` for the shipped schedule's grid
    (:data:`SCHED_N` points, 20 rpm apart), against a design made exactly at its midpoints.
    """
    d = load_default_design()
    fine = design_mode2(d, omegas=None)
    mids = 0.5 * (fine.omega[:-1] + fine.omega[1:])
    exact = design_mode2(d, omegas=np.concatenate([[0.0], mids[:SCHED_N - 1]]))
    errs_l, errs_g = [], []
    for k, w in enumerate(exact.omega[1:], start=1):
        i = k - 1
        t = (w - fine.omega[i]) / (fine.omega[i + 1] - fine.omega[i])
        Lc = fine.L_c[i] + t * (fine.L_c[i + 1] - fine.L_c[i])
        L = fine.L[i] + t * (fine.L[i + 1] - fine.L[i])
        errs_l.append(np.max(np.abs(Lc - exact.L_c[k])))
        errs_g.append(np.max(np.abs(L - exact.L[k])))
    return [(20.0, float(max(errs_l) / np.abs(fine.L_c).max()), float(max(errs_g) / np.abs(fine.L).max()))]


def figures(fmu_dir: Path, out: Path) -> list[Path]:
    """Mode 1 beside mode 2 at 200 and 400 rpm and through the 0 -> 400 rpm ramp (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for rpm in (200.0, 400.0, None):
        speed = ramp_speed if rpm is None else rpm
        dur = 5.0 if rpm is None else 3.0
        r1 = simulate(fmu_dir, 1, {}, rpm=speed, duration=dur)
        r2 = simulate(fmu_dir, 2, {}, rpm=speed, duration=dur)
        fig, ax = plt.subplots(3 if rpm is None else 2, 1, figsize=(7.0, 6.0 if rpm is None else 4.8), sharex=True)
        t = r1["time"]
        ax[0].plot(t, r1["plant.p_c"] / 1e6, lw=0.9, label="mode 1 (paper, section V)")
        ax[0].plot(t, r2["plant.p_c"] / 1e6, lw=0.9, label="mode 2 (w2 cancellation)")
        ax[0].plot(t, r1["input.p_ref"] / 1e6, "k--", lw=0.7, label="reference")
        ax[0].set_ylabel("p_c [MPa]")
        ax[0].legend(loc="lower right", fontsize=8)
        ax[1].plot(t, r1["controller.u_v"], lw=0.9, label="mode 1")
        ax[1].plot(t, r2["controller.u_v"], lw=0.9, label="mode 2")
        ax[1].set_ylabel("u_v [V]")
        ax[1].set_ylim(6.8, 10.2)
        if rpm is None:
            ax[2].plot(t, r1["input.shaft_speed"] / RPM_TO_RAD_S, "k", lw=0.9)
            ax[2].set_ylabel("speed [rpm]")
        ax[-1].set_xlabel("time [s]")
        for a in ax:
            a.grid(True, lw=0.3)
        title = "speed ramp 0 -> 400 rpm" if rpm is None else f"{rpm:.0f} rpm"
        fig.suptitle(f"Caliper pressure control, w2 = 0.15 MPa, {title}", fontsize=10)
        fig.tight_layout()
        name = "ramp_0_400rpm.png" if rpm is None else f"mode1_vs_mode2_{rpm:.0f}rpm.png"
        fig.savefig(out / name, dpi=130)
        plt.close(fig)
        paths.append(out / name)
    return paths


#: The designs compared (mode-2 parameters on top of the default schedule).
DESIGNS: dict[str, dict[str, float]] = {
    "feed-forward only (regulator equations, no filter, no adaptation)": {"adapt_gain": 0.0, "track_sigma": 1e5,
                                                                          "adapt_id_dwell": 0.0},
    "feed-forward + tracking filter": {"adapt_gain": 0.0, "adapt_id_dwell": 0.0},
    "feed-forward + tracking filter + adaptive c, per tick": {"adapt_id_dwell": 0.0, "adapt_harmonics": 1},
    "feed-forward + tracking filter + identification + 2x (default)": {},
}


def compare_designs(fmu_dir: Path) -> None:
    """Print the designs side by side on the hard rows."""
    rows = [("k_po -20 %", 400.0, {"k_po": 56.0}, {}), ("k_pc +20 %", 200.0, {"k_pc": 48.0}, {}),
            ("plant order 0.95", 400.0, {"w2_order": 0.95}, {}), ("rig-fit", 200.0, rig_fit_parameters(), {}),
            ("rig-fit", 400.0, rig_fit_parameters(), {}), ("rig-fit, rig-fit design", 400.0, rig_fit_parameters(),
                                                            rig_fit_controller())]
    for label, extra in DESIGNS.items():
        cells = []
        for name, rpm, plant, ctrl in rows:
            _, _, q = ratio(fmu_dir, plant, rpm, {**ctrl, **extra})
            cells.append(f"{name}@{rpm:.0f}: {q:.3f}")
        worst = max(row["rms2"] / row["rms1"] for rpm in (0.0, 400.0) for row in corners(fmu_dir, rpm, extra))
        print(f"  {label}\n    " + ", ".join(cells) + f"; worst corner tracking m2/m1 {worst:.3f}")


#: Goals of the adaptive canceller (ratio mode 2 / mode 1; issue 15).
ADAPTIVE_GOALS = {"paper design, +-30 % corner": 0.2, "paper design, rig-fit plant": 0.2,
                  "rig-fit design, rig-fit plant": 0.1, "paper design, nominal": 0.01,
                  "rig-fit design, paper's plant": 1.005}  # never worse than mode 1 (0.5 % for numerical noise)
#: Convergence: a change at CHANGE_AT s, the residual then measured over sliding windows; the
#: runs go on CONVERGENCE_RUN s after it (the final value: their last WINDOW).
CHANGE_AT = 3.0
CONVERGENCE_RUN = 3.0
CONVERGENCE_GOAL = 1.0
#: A final residual below this share of mode 1's counts as this share (:func:`settling_time`'s floor).
CONVERGENCE_FLOOR = 0.02
#: The sliding windows of :func:`settling_time` (s): one w2 period at 200 rpm, every 0.05 s.
SETTLING_WINDOW, SETTLING_STEP = 0.3, 0.05


def adaptive_cases() -> list[Case]:
    """The rows of the adaptive goals: nominal, the 8 corners, the rig-fit plant with both designs, and
    the rig-fit design on the paper's plant (a design that fits nothing)."""
    cases = [Case("paper design, nominal", "nominal", rpm, {}) for rpm in (200.0, 400.0)]
    for rpm in (200.0, 400.0):
        for plant in corner_plants():
            name = "/".join(f"{plant[k] / v:.1f}" for k, v in (("k_pc", K_PC), ("k_po", K_PO), ("k_dc", K_DC)))
            cases.append(Case("paper design, +-30 % corner", name, rpm, plant))
    rig = rig_fit_parameters()
    cases += [Case("paper design, rig-fit plant", "rig-fit", rpm, rig) for rpm in (200.0, 400.0)]
    cases += [Case("rig-fit design, rig-fit plant", "rig-fit", rpm, rig, rig_fit_controller()) for rpm in (200.0, 400.0)]
    # a design that fits nothing: never worse than mode 1 (goal 1.0)
    cases += [Case("rig-fit design, paper's plant", "nominal", rpm, {}, rig_fit_controller()) for rpm in (200.0, 400.0)]
    return cases


def settling_time(t: np.ndarray, p_c: np.ndarray, t_change: float, floor: float) -> tuple[float, float]:
    """(time after ``t_change`` from which the residual stays within 2x its final value, final p-p),
    of the p_c samples ``p_c`` (Pa) at the times ``t`` (s).

    The residual is the p_c peak-to-peak over sliding windows of :data:`SETTLING_WINDOW` (one w2
    period at 200 rpm) every :data:`SETTLING_STEP`; the final value is the last 1 s's
    (:func:`final_residual`). A final value below ``floor`` counts as ``floor`` (a residual of
    nearly nothing has no meaningful "2x"). A residual still outside the bound in the last
    window gives the whole time from the change to the end.
    """
    final = final_residual(t, p_c)
    bound = 2.0 * max(final, floor)
    ends = np.arange(t_change + SETTLING_WINDOW, t[-1] + 1e-9, SETTLING_STEP)
    ok = np.array([metrics.peak_to_peak(t[m], p_c[m]) <= bound
                   for m in (metrics.window_mask(t, e - SETTLING_WINDOW, e) for e in ends)])
    bad = np.nonzero(~ok)[0]
    last_bad = ends[bad[-1]] if bad.size else t_change
    return float(last_bad - t_change), final


#: The convergence rows' changes: the shaft speed from this (rpm) to 400 rpm, the reference from
#: :data:`P_REF` to this (MPa); ``rig_to_design.py``'s table 3 makes the same ones.
STEP_FROM_RPM, STEP_TO_P_REF = 200.0, 0.5
#: The convergence rows' changes at :data:`CHANGE_AT`: the shaft speed (rpm) and the reference (MPa).
CONVERGENCE_CHANGES: dict[str, dict[str, Any]] = {
    f"speed {STEP_FROM_RPM:g} -> 400 rpm": {"rpm": lambda t: np.where(t < CHANGE_AT, STEP_FROM_RPM, 400.0)},
    f"p_ref {P_REF:g} -> {STEP_TO_P_REF:g} MPa": {"rpm": 400.0,
                                                   "p_ref": lambda t: np.where(t < CHANGE_AT, P_REF, STEP_TO_P_REF)}}


@dataclass(frozen=True)
class Settled:
    """Issue 15's convergence rule on one change's figures, the one verdict of the goal table's
    convergence rows (:class:`ConvergenceRow`) and of ``rig_to_design.py``'s tables 1 and 3: mode 2's
    settling time after the change (s, :func:`settling_time`; NaN: not measured), its final residual
    and mode 1's on the same change (Pa), and the ratio goal the final residual must meet."""

    settle: float
    final: float
    mode1: float
    goal: float

    @property
    def ratio(self) -> float:
        return self.final / self.mode1

    @property
    def worse(self) -> bool:
        """Mode 2 settles above mode 1 (no convergence: "never worse than mode 1" fails)."""
        return above_mode1(self.final, self.mode1)

    def final_failures(self) -> list[str]:
        """Why the final residual fails: above mode 1's, or else above its goal; none where it meets it."""
        if self.worse:
            return ["settles above mode 1"]
        return [f"final {self.ratio:.3f} x mode 1 above its goal {self.goal:g}"] if self.ratio > self.goal else []

    def failures(self) -> list[str]:
        """Why the convergence fails: its settling time (not within :data:`CONVERGENCE_GOAL`, or not
        measured), then :meth:`final_failures`; none for a pass."""
        slow = [] if self.settle <= CONVERGENCE_GOAL else [
            "not measured" if math.isnan(self.settle) else f"settles in {self.settle:.2f} s"]
        return [*slow, *self.final_failures()]


@dataclass(frozen=True)
class ConvergenceRow:
    """One convergence row: a plant, a change, a mode-2 variant; the settling time after the change
    (s, :func:`settling_time`), the final residuals of mode 2 and mode 1 (Pa, the last 1 s), the ratio
    goal the final residual must meet (its plant's rows'), mode 2's mean p_c over that second and the
    reference then (Pa), and ``cold``: the same variant from a cold start at the operating point the change
    leads to, its final residual over mode 1's there (NaN: not measured; :func:`convergence_rows`)."""

    plant: str
    change: str
    variant: str
    settle: float
    final: float
    res1: float
    goal: float
    mean: float
    p_ref: float
    cold: float = math.nan

    @property
    def settled(self) -> Settled:
        """The row's figures under issue 15's convergence rule."""
        return Settled(self.settle, self.final, self.res1, self.goal)

    @property
    def ratio(self) -> float:
        return self.settled.ratio

    def failures(self) -> list[str]:
        """Why the row fails: :meth:`Settled.failures` (its settling time, its final residual above
        mode 1's or above its goal), then its mean pressure; none for a pass."""
        out = self.settled.failures()
        if not mean_held(self.mean, self.p_ref):
            out.append(f"mean p_c {self.mean / 1e6:.3f} MPa, not the reference's {self.p_ref / 1e6:g} MPa")
        return out

    def cold_level(self) -> str:
        """A second verdict beside :meth:`verdict`, never instead of it: ``at it`` when the final ratio is
        within :data:`BOUND_MARGIN` of :attr:`cold`'s (the change's final operating point's own level from a
        cold start: a final above the goal there is that point's, not the search after the change), else
        ``above it``; ``-`` when not measured."""
        if math.isnan(self.cold):
            return "-"
        return "at it" if self.ratio <= self.cold + BOUND_MARGIN else "above it"

    def verdict(self) -> str:
        """``pass`` only when the residual settles within :data:`CONVERGENCE_GOAL` to a final value that
        meets its ratio goal around the reference: a residual that is at once within 2x a final value
        that misses the goal does not pass; else ``FAIL`` and why."""
        failures = self.failures()
        return "FAIL, " + ", ".join(failures) if failures else "pass"


def convergence_plants() -> dict[str, tuple[dict[str, Any], str]]:
    """The plants of the convergence rows, each with the group of the table's rows whose ratio goal
    (:data:`ADAPTIVE_GOALS`) its final residual must meet: the paper's design on each."""
    return {"nominal": ({}, "paper design, nominal"),
            "corner 0.7/0.7/0.7": ({"k_pc": K_PC * 0.7, "k_po": K_PO * 0.7, "k_dc": K_DC * 0.7},
                                   "paper design, +-30 % corner"),
            "rig-fit": (rig_fit_parameters(), "paper design, rig-fit plant")}


def convergence_variants(settings: Mapping[str, ParameterValue] | None = None) -> dict[str, dict[str, ParameterValue]]:
    """The convergence rows' mode-2 variants: each of the table's (:data:`ADAPTIVE_VARIANTS`, ``settings``
    on top, as its rows run them) and, unless ``settings`` sets ``w2_afc``, each with the adaptive
    feed-forward that ``design --plant`` ships as ``"afc"`` (``scenarios.predict.CANDIDATES``)."""
    settings = dict(settings or {})
    afc = dict(dict(CANDIDATES)["afc"])
    out: dict[str, dict[str, ParameterValue]] = {}
    for name, extra in ADAPTIVE_VARIANTS.items():
        out[name] = {**extra, **settings}
        if "w2_afc" not in settings:
            out[f"{name} + afc (" + ", ".join(f"{k} {v:g}" for k, v in afc.items()) + ")"] = {**extra, **afc, **settings}
    return out


def convergence_rows(fmu_dir: Path, settings: Mapping[str, ParameterValue] | None = None) -> list[ConvergenceRow]:
    """Settling after a speed step (200 -> 400 rpm) and a reference step (0.7 -> 0.5 MPa) at
    :data:`CHANGE_AT`, on the nominal plant, a k_dc x 0.7 corner and the rig-fit plant, for each of
    :func:`convergence_variants` (mode 1 once per plant and change); each row's ``cold`` from runs as long
    at the change's final operating point (:func:`after_change`) from the start, mode 1's and the variant's."""
    rows = []
    duration = CHANGE_AT + CONVERGENCE_RUN
    for pname, (plant, group) in convergence_plants().items():
        for cname, kw in CONVERGENCE_CHANGES.items():
            r1 = simulate(fmu_dir, 1, plant, duration=duration, **kw)
            res1 = residual(r1)
            there = after_change(kw, duration)
            cold1 = residual(simulate(fmu_dir, 1, plant, duration=duration, **there))
            for variant, controller in convergence_variants(settings).items():
                r2 = simulate(fmu_dir, 2, plant, duration=duration, controller=controller, **kw)
                settle, final = settling_time(r2["time"], r2["plant.p_c"], CHANGE_AT, CONVERGENCE_FLOOR * res1)
                cold = residual(simulate(fmu_dir, 2, plant, duration=duration, controller=controller, **there)) / cold1
                rows.append(ConvergenceRow(pname, cname, variant, settle, final, res1, ADAPTIVE_GOALS[group],
                                           mean_pressure(r2), float(r2["input.p_ref"][-1]), cold))
    return rows


def after_change(change: Mapping[str, Any], end: float) -> dict[str, float]:
    """The constant operating point (``simulate``'s ``rpm`` and ``p_ref``) a change of
    :data:`CONVERGENCE_CHANGES` leads to: its schedules' values at ``end`` (s)."""
    at = np.array([end])
    return {k: float(v(at)[0]) if callable(v) else float(v) for k, v in change.items()}


#: The adaptive variants compared: the design's kappa (per-tick Newton steps), with the 2x
#: harmonic (its response G_2 from the design's loop plant), the online identification of the
#: loop's response (windows, secant), and it with the 2x harmonic.
ADAPTIVE_VARIANTS: dict[str, dict[str, float]] = {
    "design's kappa (adapt_id_dwell 0, per-tick steps)": {"adapt_id_dwell": 0.0, "adapt_harmonics": 1},
    "design's kappa + 2x harmonic (adapt_harmonics 2)": {"adapt_id_dwell": 0.0, "adapt_harmonics": 2},
    "identification (adapt_id_dwell 0.15 s, adapt_id_e_ok 0.01)": {"adapt_id_dwell": 0.15, "adapt_id_e_ok": 0.01,
                                                                   "adapt_harmonics": 1},
    "identification + 2x harmonic (adapt_harmonics 2; the default)": {"adapt_id_dwell": 0.15, "adapt_id_e_ok": 0.01,
                                                                      "adapt_harmonics": 2},
}
#: The mode-2 run's mean p_c over the residual's window must be within this share of the
#: reference for a row to pass (where the valve rails at 10 V it sits lower, 30 kPa at the rig-fit
#: plant's 400 rpm with the design's kappa).
MEAN_TOLERANCE = 0.02
#: A settled residual above this times mode 1's fails the convergence row (the 0.5 % noise
#: tolerance of the "design that fits nothing" row).
NEVER_WORSE = 1.005
#: Mode 1's own spread from second to second (a beat, a limit cycle: ``rig_to_design.py`` table 2's plants
#: 3 and 13) is no excess of mode 2's: over several 1-s windows, mode 2's mean must also be above mode 1's
#: by more than this many standard errors of mode 1's mean.
SPREAD_ERRORS = 2.0


def above_mode1(mode2: float | Sequence[float], mode1: float | Sequence[float]) -> bool:
    """Issue 15's "never worse than mode 1" broken, the one rule of :class:`Settled` and of
    ``rig_to_design.py``'s tables: mode 2's residual above :data:`NEVER_WORSE` times mode 1's on the same
    run. Given the residuals of the same 1-s windows of both runs (:func:`window_residuals`; a single
    final residual is one window), their means, and mode 2's must also exceed mode 1's by more than
    :data:`SPREAD_ERRORS` standard errors of mode 1's mean (none for one window): an excess beyond mode
    1's own second-to-second spread, not the phase of its beat in one second."""
    two, one = np.atleast_1d(np.asarray(mode2, dtype=float)), np.atleast_1d(np.asarray(mode1, dtype=float))
    if two.shape != one.shape or two.ndim != 1 or not one.size:
        raise ValueError(f"mode 2's and mode 1's residuals must be of the same windows ({two.size} and {one.size})")
    mean, error = mean_error(one)
    return float(two.mean()) > max(NEVER_WORSE * mean, mean + SPREAD_ERRORS * error)


def mean_error(residuals: float | Sequence[float]) -> tuple[float, float]:
    """The mean of ``residuals`` and its standard error (the sample deviation over the root of their
    number; 0 for one)."""
    x = np.atleast_1d(np.asarray(residuals, dtype=float))
    return float(x.mean()), float(x.std(ddof=1)) / math.sqrt(x.size) if x.size > 1 else 0.0
#: Simulated time of the adaptive table's runs (s): the identification needs a few windows.
ADAPTIVE_DURATION = 6.0


def valve_peak(case: Case) -> float:
    """The valve voltage (V) the exact cancellation needs at its peak on the case's plant
    (:func:`~smartbrake.controller.cancellation.cancelling_input_range`; the rig-fit valve
    with its mean damping and dead time)."""
    p = {"k_pc": K_PC, "k_po": K_PO, "k_dc": K_DC, **case.plant}
    plant = rig_fit_loop_plant(dict(case.plant)) if "valve_order" in case.plant else LoopPlant(
        float(p["k_pc"]), float(p["k_po"]), float(p["k_dc"]) / 1e6)
    _, high = cancelling_input_range(plant, case.rpm * RPM_TO_RAD_S, P_REF, W2_AMPLITUDE / 1e6, 1e-3)
    return U_ZERO + high


def case_voltage(case: Case) -> Voltage:
    """What the valve allows on ``case``'s plant at the table's operating point: the u_v exact
    cancellation needs and the smallest residual any u_v in range gives (Pa; the table's metric, the
    last :data:`WINDOW` of :data:`ADAPTIVE_DURATION` s), an estimate on the plant's mean linearisation
    (``scenarios.valve_bound.plant_voltage``, as ``rig_to_design.py``'s valve table)."""
    return plant_voltage({"w2_amplitude": W2_AMPLITUDE, **case.plant}, case.rpm, P_REF, ADAPTIVE_DURATION, WINDOW)


#: The goal table's second verdict: mode 2 / mode 1 within this of the valve's bound over mode 1.
BOUND_MARGIN = 0.05


def mean_held(mean: float, p_ref: float = P_REF * 1e6) -> bool:
    """Whether a mode-2 run's mean p_c (Pa) is within :data:`MEAN_TOLERANCE` of the reference ``p_ref``
    (Pa): a small residual around the wrong pressure is no pass (the valve rails, tracking is lost)."""
    return abs(mean - p_ref) <= MEAN_TOLERANCE * p_ref


def bound_verdict(ratio: float, bound: float, mean: float) -> str:
    """The goal table's second verdict, beside the issue's own (never instead of it): mode 2 / mode 1
    ``ratio`` within :data:`BOUND_MARGIN` of ``bound`` (the valve's bound over mode 1, :func:`case_voltage`;
    NaN: the LP found none), the mean p_c (Pa) held (:func:`mean_held`)."""
    if math.isnan(bound):
        return "no bound"
    if not mean_held(mean):
        return "FAIL, mean"
    return "pass" if ratio <= bound + BOUND_MARGIN else "FAIL"


#: Reference (MPa) of the run that measures the cancelling swing: low enough for the valve
#: to hold the whole swing at every corner, so the adaptation converges to exact cancellation.
SWING_P_REF = 0.35


@dataclass(frozen=True)
class VoltageCheck:
    """What the valve must do to cancel w2 exactly at the table's 0.7 MPa (:func:`voltage_check`).

    Attributes
    ----------
    mean : float
        Valve voltage (V) that holds 0.7 MPa on the case's plant, ``u_zero + p_ref / k_dc``.
    swing : float
        Amplitude (V) at the w2 frequency of the valve input that cancels w2, measured on the
        simulated loop at :data:`SWING_P_REF` (mode 2 converged there; the loop is linear, so
        the swing does not depend on the reference).
    residual_ratio : float
        Mode 2 / mode 1 residual of that measuring run (near 0: the swing is the cancelling one).
    """

    mean: float
    swing: float
    residual_ratio: float

    @property
    def peak(self) -> float:
        """The highest valve voltage (V) exact cancellation needs at 0.7 MPa."""
        return self.mean + self.swing

    @property
    def limited(self) -> bool:
        """True when exact cancellation needs more than the valve's top (u_v_max)."""
        return self.peak > U_V_MAX

    @property
    def best_ratio(self) -> float:
        """Linear estimate of the residual left by the best bounded cancellation, the cancelling
        sine at the headroom ``u_v_max - mean`` (in phase, no clipping): ``1 - headroom / swing``
        of the uncancelled fundamental. Mode 1 itself rails at 10 V at these corners, so the
        simulated peak-to-peak ratio against mode 1 comes out a few hundredths lower."""
        return max(0.0, 1.0 - (U_V_MAX - self.mean) / self.swing)


def voltage_check(fmu_dir: Path, case: Case) -> VoltageCheck:
    """Measure the valve voltage exact cancellation needs on ``case``'s plant (:class:`VoltageCheck`)."""
    p = {"k_dc": K_DC, **case.plant}
    r1 = simulate(fmu_dir, 1, case.plant, rpm=case.rpm, p_ref=SWING_P_REF, duration=ADAPTIVE_DURATION)
    r2 = simulate(fmu_dir, 2, case.plant, rpm=case.rpm, p_ref=SWING_P_REF, duration=ADAPTIVE_DURATION,
                  controller=case.controller)
    t = r2["time"]
    m = metrics.window_mask(t, t[-1] - WINDOW, t[-1])
    swing = metrics.amplitude_at_frequency(t[m], r2["controller.u_v"][m], case.rpm / 60.0)
    return VoltageCheck(U_ZERO + P_REF * 1e6 / float(p["k_dc"]), swing, residual(r2) / residual(r1))


def adaptive_table(fmu_dir: Path, settings: Mapping[str, ParameterValue] | None = None) -> list[tuple[str, Case, float]]:
    """Print and return the adaptive canceller's goals (ratio per variant and case) and the convergence rows.

    First the valve voltage exact cancellation needs at the k_dc x 0.7 corners, measured
    (:func:`voltage_check`) beside the design's regulator-equation figure (:func:`valve_peak`):
    above the valve's 10 V no controller cancels w2 there, and a failed goal on such a corner
    says so, with the ratio the best bounded cancellation leaves. ``settings`` are further
    controller parameters of every mode-2 run of the table and the convergence rows
    (:func:`controller_settings`, e.g. ``{"w2_afc": 1}``; the voltage check keeps the default).
    """
    rows = []
    cases = adaptive_cases()
    settings = dict(settings or {})
    if settings:
        print("every mode-2 run with " + ", ".join(f"{k} = {v}" for k, v in settings.items()))
    print(f"the valve at 0.7 MPa: exact cancellation needs the mean plus the cancelling swing (measured at "
          f"{SWING_P_REF} MPa, mode 2 converged; 'regulator eq.' is the design's figure for the true plant);\n"
          f"where that peak is above u_v_max = {U_V_MAX:.0f} V the best a bounded valve does is the sine shrunk "
          f"to the headroom, linear estimate 1 - headroom / swing:")
    print(f"  {'k_pc/k_po/k_dc':<14} {'rpm':>5} {'mean':>7} {'swing':>7} {'peak':>7} {'regulator eq.':>13} "
          f"{'measuring run':>13} {'linear est.':>11}")
    checks: dict[tuple[str, float], VoltageCheck] = {}
    for case in cases:
        if case.group == "paper design, +-30 % corner" and float(case.plant["k_dc"]) < K_DC:
            v = checks[case.name, case.rpm] = voltage_check(fmu_dir, case)
            print(f"  {case.name:<14} {case.rpm:5.0f} {v.mean:6.2f}V {v.swing:6.2f}V {v.peak:6.2f}V "
                  f"{valve_peak(case):12.2f}V {v.residual_ratio:13.3f} {v.best_ratio:11.3f}")
    floors = {(case.group, case.name, case.rpm): case_voltage(case).floor for case in cases}
    print(f"'bound': the smallest residual any u_v in the valve's range gives over mode 1's (an LP, "
          f"scenarios.valve_bound.voltage_floor; 0 where exact cancellation fits), an ESTIMATE from the plant's mean "
          f"linearisation, not a proof: a global minimum on the paper's first-order valve, the mean of the rising and "
          f"falling valve on the rig-fit plant. 'within {BOUND_MARGIN:g} of bound': a second verdict, mode 2 within "
          f"{BOUND_MARGIN:g} of that bound (mean p_c held), beside the issue's own ('verdict'), never instead of it.")
    for variant, extra in ADAPTIVE_VARIANTS.items():
        print(f"{variant}:")
        print(f"  {'condition':<30} {'k_pc/k_po/k_dc':<14} {'rpm':>5} {'mode 1 p-p':>11} {'mode 2 p-p':>11} "
              f"{'ratio':>7} {'bound':>6} {f'within {BOUND_MARGIN:g} of bound':>20} {'goal':>6}  verdict (the issue's goal)")
        within = passing = 0
        for case in cases:
            run1, run2 = runs(fmu_dir, case.plant, case.rpm, {**case.controller, **extra, **settings}, ADAPTIVE_DURATION)
            r1, r2 = residual(run1), residual(run2)
            q, mean = r2 / r1, mean_pressure(run2)
            goal = ADAPTIVE_GOALS[case.group]
            rows.append((variant, case, q))
            bound = floors[case.group, case.name, case.rpm] / r1
            second = bound_verdict(q, bound, mean)
            within += second == "pass"
            v = checks.get((case.name, case.rpm)) if case.group == "paper design, +-30 % corner" else None
            if not mean_held(mean):
                # a small residual around the wrong pressure is no pass: the valve rails and tracking is lost
                flag = f"FAIL, mean p_c {mean / 1e6:.3f} MPa, not the reference's {P_REF} MPa"
                if v is not None and v.limited:
                    flag += f" (voltage-limited: needs {v.peak:.2f} V)"
            elif q <= goal:
                flag = "pass"
            elif v is not None and v.limited:
                flag = (f"FAIL, voltage-limited: needs {v.peak:.2f} V, headroom {U_V_MAX - v.mean:.2f} V of the "
                        f"{v.swing:.2f} V swing (linear estimate {v.best_ratio:.3f})")
            else:
                flag = "FAIL"
            passing += flag == "pass"
            print(f"  {case.group:<30} {case.name:<14} {case.rpm:5.0f} {r1 / 1e3:9.1f}kPa {r2 / 1e3:9.2f}kPa {q:7.3f} "
                  f"{bound:6.3f} {second:>20} {goal:6.2f}  {flag}")
        print(f"  the issue's goals: {passing}/{len(cases)} pass; within {BOUND_MARGIN:g} of the valve's bound: "
              f"{within}/{len(cases)}")
    print(f"\nconvergence: time after the change until the residual stays within 2x its final value "
          f"(goal {CONVERGENCE_GOAL:.1f} s; a final value under {100 * CONVERGENCE_FLOOR:g} % of mode 1's counts as "
          f"{100 * CONVERGENCE_FLOOR:g} %). A row passes only when it settles within {CONVERGENCE_GOAL:g} s AND its "
          f"final residual meets the ratio goal of its plant's rows above (mode 2 / mode 1, p_c's mean within "
          f"{100 * MEAN_TOLERANCE:g} % of the reference): within 2x of a final value that misses its goal is no pass. "
          f"'cold there': the same variant from a cold start at the operating point after the change, its final over "
          f"mode 1's there; 'at it': the row's final within {BOUND_MARGIN:g} of that (a second verdict, beside the "
          f"issue's, never instead of it: a final above the goal that is the operating point's own level).")
    converged = convergence_rows(fmu_dir, settings)
    for variant in dict.fromkeys(row.variant for row in converged):
        print(f"  {variant}:")
        for row in (r for r in converged if r.variant == variant):
            print(f"    {row.plant:<20} {row.change:<22} {row.settle:5.2f} s  final {row.final / 1e3:6.2f} kPa "
                  f"= {row.ratio:5.3f} x mode 1 ({row.res1 / 1e3:5.1f} kPa), cold there {row.cold:5.3f}: "
                  f"{row.cold_level():<8}, goal {row.goal:<5g} {row.verdict()}")
    return rows


def options(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line; ``fmu_dir`` defaults to the FMU cache's folder for the current sources (built
    now if missing), which ``make fmus`` and the tests use: a C change is measured without a rebuild. A bad
    option or value: an InputError."""
    p = Parser(prog="w2_cancellation.py", description=__doc__.splitlines()[0])
    p.add_argument("--fmu-dir", type=Path, default=None,
                   help="a folder with HydraulicBrake.fmu and BrakeController.fmu (default: the FMU cache's, "
                        "built from the current sources if missing)")
    p.add_argument("--out", type=Path, default=Path("out/w2_cancellation"))
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--adaptive", action="store_true", help="only the adaptive canceller's goals")
    p.add_argument("--grid", action="store_true",
                   help="only the mode-2 schedule's interpolation error at its midpoints (grid_check)")
    p.add_argument("--set", action="append", default=[], metavar="controller.NAME=VALUE",
                   help="with --adaptive: a controller parameter of every mode-2 run, typed as smartbrake's --set, "
                        "e.g. controller.w2_afc=1 (the AFC; repeatable)")
    args = p.parse_args(argv)
    if args.fmu_dir is None:
        args.fmu_dir = current_fmu_dir()
    return args


def phase_list(option: str, text: str) -> list[float]:
    """A ``--phases`` option's comma-separated w2 phases (rad); an InputError naming ``option`` if one
    is not a finite number."""
    try:
        phases = [float(v) for v in text.split(",")]
    except ValueError:
        phases = []
    if not phases or not all(np.isfinite(phases)):
        raise InputError(f"{option} {text}: not a comma-separated list of phases in rad")
    return phases


def controller_settings(texts: Sequence[str], controller_fmu: Path) -> dict[str, ParameterValue]:
    """``--set controller.NAME=VALUE`` options as controller parameters of the mode-2 runs, typed and
    range-checked against the controller FMU as smartbrake's ``--set`` (e.g. ``{"w2_afc": 1}``).

    Raises
    ------
    InputError
        Not of that form, another slot, or a value the FMU's variable does not take.
    """
    fmu = check_fmu(controller_fmu, CONTROLLER_CONTRACT, "controller")
    out: dict[str, ParameterValue] = {}
    for text in texts:
        slot, name, value = parse_assignment(text)
        if slot != "controller":
            raise InputError(f"--set {text!r}: only controller parameters of the mode-2 runs")
        out[name] = typed_value(fmu, slot, name, value)
    return out


def current_fmu_dir() -> Path:
    """The FMU cache's folder of HydraulicBrake.fmu and BrakeController.fmu for the current sources
    (built now if missing): what ``make fmus`` and the tests use."""
    plant, controller = fmu_cache.fmu(fmu_cache.PLANT), fmu_cache.fmu(fmu_cache.CONTROLLER)
    assert plant.parent == controller.parent  # one cache entry per source key
    return controller.parent


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    t0 = time.time()
    try:
        args = options(argv)
        if args.set and not args.adaptive:
            raise InputError("--set: only with --adaptive")
        settings = controller_settings(args.set, args.fmu_dir / "BrakeController.fmu")
    except InputError as e:
        print(f"w2_cancellation.py: {e}", file=sys.stderr)
        return 2
    if args.grid:
        for spacing, l_c, gain in grid_check():
            print(f"schedule every {spacing:g} rpm, at its midpoints: L_c off by {l_c:.1e}, the cancelling gain by "
                  f"{gain:.1e} (of each one's largest value)")
        return 0
    if args.adaptive:
        adaptive_table(args.fmu_dir, settings)
        print(f"({time.time() - t0:.1f} s)")
        return 0
    print_table(args.fmu_dir)
    print("\n8 corners of k_pc, k_po, k_dc +-30 % (staircase 0.3/0.7/0.5/0.8 MPa), RMS tracking error:")
    print(f"{'k_pc':>6} {'k_po':>6} {'k_dc':>6} {'rpm':>5} {'mode 1':>9} {'mode 2':>9} {'m2/m1':>6} {'stable':>6}")
    for rpm in (0.0, 200.0, 400.0):
        for row in corners(args.fmu_dir, rpm):
            p = row["plant"]
            print(f"{p['k_pc']:6.1f} {p['k_po']:6.1f} {p['k_dc'] / 1e6:6.3f} {rpm:5.0f} {row['rms1'] / 1e3:7.1f}kPa "
                  f"{row['rms2'] / 1e3:7.1f}kPa {row['rms2'] / row['rms1']:6.3f} {row['finite']!s:>6}")
    print("\nSaturation at 400 rpm (u_v in [7, 10] V):")
    print(f"{'p_ref':>6} {'mode 1 p-p':>11} {'mode 2 p-p':>11} {'cancelled':>9} {'saturated':>9} {'mean err':>9}")
    for row in saturation(args.fmu_dir):
        print(f"{row['p_ref']:6.2f} {row['res1'] / 1e3:9.1f}kPa {row['res2'] / 1e3:9.1f}kPa {100 * row['cancelled']:8.1f}% "
              f"{100 * row['saturated_fraction']:8.1f}% {row['mean_error'] / 1e3:7.1f}kPa")
    print("\nthe guard: mismatched designs, per tick (mode 2 / mode 1 residual; guard off = guard_fade_out 0):")
    for row in mismatched(args.fmu_dir):
        print(f"  {row['name']:<36} {row['rpm']:5.0f} rpm: guard off {row['off']:.3f}, guard on {row['on']:.3f}")
    print("\nextra: the same frequency error the other way round (plant order 1, controller assuming 1/0.95, 1/1.05):")
    for rpm in (200.0, 400.0):
        for order in (0.95, 1.05):
            _, _, q = ratio(args.fmu_dir, {}, rpm, {"w2_order": 1.0 / order})
            print(f"  {rpm:5.0f} rpm, f_w2/f_ctrl {order}: ratio {q:.3f}")
    print("\ndesign comparison (ratio mode 2 / mode 1):")
    compare_designs(args.fmu_dir)
    if not args.no_figures:
        for path in figures(args.fmu_dir, args.out):
            print(f"wrote {path}")
    print(f"({time.time() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
