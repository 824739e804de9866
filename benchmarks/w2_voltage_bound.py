"""The smallest mode-2 residual any valve voltage allows: a bound beside the adaptive goal table.

Usage::

    .venv/bin/python benchmarks/w2_voltage_bound.py [--fmu-dir DIR] [--pressures 0.4 0.5 0.6 0.7]

For every row of ``w2_cancellation.py --adaptive`` (the nominal plant, the 8 corners of
k_pc, k_po, k_dc +-30 %, the rig-fit plant; 200 and 400 rpm) it prints the smallest residual
p_c peak to peak (the table's metric, :func:`w2_cancellation.residual`: the last
``WINDOW`` s of an ``ADAPTIVE_DURATION`` s run, linear detrend) that ANY valve voltage within
the valve's range reaches in periodic steady state with the mean p_c at ``P_REF``, as a
ratio to mode 1's residual (the table's own mode-1 runs), beside the goal and mode 2's
current ratio (the table's default variant), its mean p_c and, where that mean is not
``P_REF`` (the valve rails), the bound at that mean. The valve's range is HydraulicBrake's
input range (``u_v``'s min and max, ``plant_defaults.U_V_MIN``, ``U_V_MAX``) above its ``u_zero``.

The first-order valve (the paper's, at the corners and nominal) is linear between the
valve's limits, so the bound is a linear programme (scipy's HiGHS; the model and the LP are
:mod:`smartbrake.scenarios.valve_bound`'s, which the goal table and ``rig_to_design.py`` print
too) over one w2 period of
voltage samples on the exact zero-order-hold discretisation of the FMU's equations (w2 an
exact sinusoid), the detrended window of the metric unrolled from the period: a global
minimum. Above a goal there it proves that no controller, of any structure, meets the goal.
The dead time only rotates a periodic voltage, so it does not change the bound; it places
the command of the FMU check. Two checks per row: HydraulicBrake.fmu driven in open loop by
the optimal voltage gives the LP's figure, and the LP without voltage limits reaches 0 with
the voltage of the analytic inverse (:func:`analytic_inverse`).

The rig-fit valve (second order, damping and dead time switching between rising and falling
commands) is not linear. On its mean linearisation (``plant_file.loop_plant``, the design's)
exact cancellation fits in the range, so that linear model's bound is 0, which says nothing
of the asymmetric valve; the row's figure is an ACHIEVABLE one, not a bound: an iterative
shooting on the FMU itself (:func:`shoot`: the periodic voltage updated from the FMU's
open-loop error through the linear model's inverse, kept in range).

A second table is the evidence for restating the goal of the four k_dc x 0.7 corners (<= 0.2 at
0.7 MPa, where no voltage in range reaches it): per corner and speed, at each of ``--pressures``
(MPa), the u_v exact cancellation needs (:func:`needed_voltage`), the LP's bound over mode 1 (0
where exact cancellation fits), and mode 2's default (adaptive) ratio, judged against the goal
where the bound allows it and given as a ratio to the bound (and to the bound at mode 2's own mean
p_c, which sags where the valve rails) where it does not (:func:`restated`): the goal stated at a
pressure the valve reaches with headroom, or as a ratio to the bound.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from w2_cancellation import (
    ADAPTIVE_DURATION,
    ADAPTIVE_GOALS,
    P_REF,
    W2_AMPLITUDE,
    WINDOW,
    Case,
    adaptive_cases,
    current_fmu_dir,
    mean_pressure,
    residual,
    simulate,
)
from w2_cancellation import MEAN_TOLERANCE as MEAN_SHARE

from smartbrake import units
from smartbrake.arguments import Parser, Quantity

from smartbrake.controller.design import RPM_TO_RAD_S
from smartbrake.controller.plant_file import loop_plant
from smartbrake.errors import InputError
from smartbrake.fmu_src.plant_defaults import K_DC, PLANT_STARTS, U_V_MAX, U_V_MIN
from smartbrake.master.closed_loop import plant_fmu_slot
from smartbrake.master.master import Master
from smartbrake.master.recorder import Result
from smartbrake.scenarios import metrics
from smartbrake.scenarios.valve_bound import (
    MPA,
    TS,
    Needed,
    PeriodicModel,
    lp_bound,
    needed_voltage,
    periodic_model,
    valve_range,
    voltage_floor,
)

def analytic_inverse(model: PeriodicModel, p_ref: float = P_REF) -> np.ndarray:
    """The valve input (V above u_zero) that holds p_c at ``p_ref`` on every sample: the
    mean ``p_ref / k_dc - w1`` and the sinusoid that cancels w2's response, ``-P_w / H``
    at the w2 harmonic of the discrete transfer H."""
    n = model.n
    Pw = np.fft.fft(model.p_w)
    U = np.zeros(n, complex)
    U[0] = n * (p_ref / model.transfer(np.array([0]))[0] - model.w1)
    m = np.array([1, n - 1])
    U[m] = -Pw[m] / model.transfer(m)
    return np.fft.ifft(U).real


def command(model: PeriodicModel, u: np.ndarray, u_zero: float, steps: int) -> np.ndarray:
    """The u_v command (V) for ``steps + 1`` samples whose input in effect is the periodic ``u``:
    ``u`` led by the dead time, within the valve's range (an LP's solution keeps its bounds
    only to HiGHS's feasibility tolerance, and the FMU refuses a u_v outside the range)."""
    k = np.arange(steps + 1)
    return np.clip(u_zero + u[(k + model.dead) % model.n], U_V_MIN, U_V_MAX)


def drive(fmu_dir: Path, parameters: Mapping[str, Any], rpm: float, u_v: np.ndarray) -> Result:
    """HydraulicBrake.fmu alone, in open loop: ``u_v`` one value per 1-ms sample, w2 of the table."""
    m = Master([plant_fmu_slot(fmu_dir / "HydraulicBrake.fmu")], TS)
    m.feed("u_v", "plant.u_v")
    m.feed("shaft_speed", "plant.shaft_speed")
    duration = (len(u_v) - 1) * TS
    return m.run(duration, {"u_v": u_v, "shaft_speed": np.full(len(u_v), rpm * RPM_TO_RAD_S)},
                 parameters={"plant": {"w2_amplitude": W2_AMPLITUDE, **parameters}})


def run_periodic(fmu_dir: Path, parameters: Mapping[str, Any], model: PeriodicModel, u: np.ndarray) -> tuple[float, np.ndarray]:
    """HydraulicBrake.fmu in open loop with the periodic input ``u`` in effect, the table's run
    length: (the table's metric in Pa, the last period's p_c in MPa by phase 0 .. n-1)."""
    u_zero = float(parameters.get("u_zero", PLANT_STARTS["u_zero"]))
    steps = round(ADAPTIVE_DURATION / TS)
    r = drive(fmu_dir, parameters, model.rpm, command(model, u, u_zero, steps))
    k = np.arange(steps - model.n, steps)
    p = np.empty(model.n)
    p[k % model.n] = r["plant.p_c"][k] / MPA
    return residual(r), p


#: How far from P_REF (MPa) mode 2's mean p_c may be before the bound at its own mean is printed too.
MEAN_TOLERANCE = 1e-3
#: The shooting (:func:`shoot`): iterations, learning gain, harmonics of the w2 frequency it
#: shapes (an accepted input's mean p_c is within MEAN_TOLERANCE of P_REF).
SHOOTING_ITERATIONS = 25
SHOOTING_GAIN = 0.3
SHOOTING_HARMONICS = 3


def shoot(fmu_dir: Path, parameters: Mapping[str, Any], model: PeriodicModel, u0: np.ndarray,
          u_range: tuple[float, float]) -> np.ndarray:
    """An achievable periodic input on the FMU (not a bound): iterative learning on the FMU's
    open-loop periodic error from ``P_REF``, ``U_m -= gain E_m / H_m`` on the period's mean and
    first :data:`SHOOTING_HARMONICS` harmonics (H the linear model's transfer; higher
    harmonics, where the asymmetric valve's response is far from the model's, diverge),
    clipped to ``u_range``. Returns the input with the lowest metric among those whose mean
    p_c is within :data:`MEAN_TOLERANCE` of ``P_REF`` (``u0`` if none is)."""
    n = model.n
    m = np.concatenate([np.arange(SHOOTING_HARMONICS + 1), n - np.arange(1, SHOOTING_HARMONICS + 1)])
    H = model.transfer(m)
    u, best, best_u = u0.copy(), math.inf, u0.copy()
    for _ in range(SHOOTING_ITERATIONS):
        pp, p = run_periodic(fmu_dir, parameters, model, u)
        if pp < best and abs(np.mean(p) - P_REF) <= MEAN_TOLERANCE:
            best, best_u = pp, u.copy()
        U = np.fft.fft(u)
        U[m] -= SHOOTING_GAIN * np.fft.fft(p - P_REF)[m] / H
        u = np.clip(np.fft.ifft(U).real, *u_range)
    return best_u


@dataclass(frozen=True)
class Row:
    """One plant and speed: the bound (or, for a nonlinear valve, an achievable figure) and its checks.

    Attributes
    ----------
    case : Case
        The goal table's row.
    mode1, mode2 : float
        The table's mode-1 and mode-2 (default variant) residuals (Pa).
    pp : float
        The LP's bound (linear valve) or the shooting's achievable residual (Pa).
    u : ndarray
        Its valve input in effect over one period (V above u_zero).
    u_zero : float
        The plant's u_zero (V).
    linear : bool
        Whether the valve is linear between its limits (the LP's figure is a bound).
    fmu : float
        The FMU's residual in open loop with ``u`` (Pa).
    fmu_mean : float
        The FMU's mean p_c over its last period with ``u`` (Pa).
    unlimited : float
        The LP's optimum without voltage limits (Pa; 0 is exact cancellation).
    inverse_error : float
        Largest difference (V) between that LP's voltage and :func:`analytic_inverse`'s.
    inverse_range : tuple of float
        The analytic inverse's voltage range (V): exact cancellation on the (linearised) model.
    mode2_mean : float
        Mode 2's mean p_c over the table's window (Pa): below P_REF where the valve rails.
    at_mode2_mean : float
        The LP's bound at mode 2's own mean p_c (Pa; NaN where that mean is within
        :data:`MEAN_TOLERANCE` of P_REF or the valve is not linear).
    """

    case: Case
    mode1: float
    mode2: float
    pp: float
    u: np.ndarray
    u_zero: float
    linear: bool
    fmu: float
    fmu_mean: float
    unlimited: float
    inverse_error: float
    inverse_range: tuple[float, float]
    mode2_mean: float
    at_mode2_mean: float

    @property
    def ratio(self) -> float:
        """The bound (or achievable figure) over mode 1's residual."""
        return self.pp / self.mode1

    @property
    def goal(self) -> float:
        """The table's goal for the row."""
        return ADAPTIVE_GOALS[self.case.group]


def is_linear(parameters: Mapping[str, Any]) -> bool:
    """Whether HydraulicBrake with ``parameters`` is linear between the valve limits: the
    first-order valve with one dead time (the bounds on p_c and p_o do not act near 0.7 MPa)."""
    return int(parameters.get("valve_order", PLANT_STARTS["valve_order"])) == 1 and \
        not parameters.get("dead_time_asymmetric", PLANT_STARTS["dead_time_asymmetric"])


def evaluate(fmu_dir: Path, case: Case) -> Row:
    """The bound of ``case``'s plant and speed, its checks, and the table's mode-1 and mode-2 figures."""
    parameters = dict(case.plant)
    model = periodic_model(loop_plant(parameters), case.rpm, float(parameters.get("w1", PLANT_STARTS["w1"])),
                           W2_AMPLITUDE / MPA)
    u_range = valve_range(parameters)
    u_zero = float(parameters.get("u_zero", PLANT_STARTS["u_zero"]))
    inverse = analytic_inverse(model)
    linear = is_linear(parameters)
    if linear:
        bound, free = (lp_bound(model, limits, P_REF, ADAPTIVE_DURATION, WINDOW) for limits in (u_range, None))
        pp, u, unlimited, error = bound.pp, bound.u, free.pp, float(np.max(np.abs(free.u - inverse)))
    else:
        u = shoot(fmu_dir, parameters, model, np.clip(inverse, *u_range), u_range)
        unlimited, error = math.nan, math.nan
    fmu, p = run_periodic(fmu_dir, parameters, model, u)
    if not linear:
        pp = fmu
    r1 = residual(simulate(fmu_dir, 1, case.plant, rpm=case.rpm, duration=ADAPTIVE_DURATION))
    run2 = simulate(fmu_dir, 2, case.plant, rpm=case.rpm, duration=ADAPTIVE_DURATION, controller=case.controller)
    t = run2["time"]
    mean2 = float(np.mean(run2["plant.p_c"][metrics.window_mask(t, t[-1] - WINDOW, t[-1])]))
    sags = linear and abs(mean2 / MPA - P_REF) > MEAN_TOLERANCE
    at_mean2 = lp_bound(model, u_range, mean2 / MPA, ADAPTIVE_DURATION, WINDOW).pp if sags else math.nan
    return Row(case, r1, residual(run2), pp, u, u_zero, linear, fmu, float(np.mean(p)) * MPA, unlimited, error,
               (u_zero + float(inverse.min()), u_zero + float(inverse.max())), mean2, at_mean2)


def print_rows(rows: list[Row]) -> None:
    """The table, one line per plant and speed (and design, for the rig-fit plant)."""
    print(f"  {'plant':<34} {'rpm':>4} {'mode 1':>9} {'bound':>9} {'ratio':>6} {'goal':>5}  {'verdict':<12} "
          f"{'u_v mean':>8} {'u_v range':>13} {'FMU check':>10} {'FMU mean':>8} {'mode 2':>6} {'its mean':>8} "
          f"{'bound there':>11}")
    for r in rows:
        name = r.case.name if "corner" in r.case.group else r.case.group
        verdict = ("reachable" if r.ratio <= r.goal else "out of reach") if r.linear else \
            ("reachable" if r.ratio <= r.goal else "not shown")
        v = r.u_zero + r.u
        kind = "" if r.linear else "  achievable (shooting on the FMU), not a bound"
        check = f"{r.fmu / 1e3:7.2f}kPa" if r.linear else f"{'-':>10}"
        there = f"{r.at_mode2_mean / r.mode1:11.3f}" if math.isfinite(r.at_mode2_mean) else f"{'-':>11}"
        print(f"  {name:<34} {r.case.rpm:4.0f} {r.mode1 / 1e3:7.1f}kPa {r.pp / 1e3:7.2f}kPa {r.ratio:6.3f} {r.goal:5.3f}  "
              f"{verdict:<12} {v.mean():7.3f}V {v.min():6.3f}-{v.max():6.3f}V {check} {r.fmu_mean / MPA:5.3f}MPa "
              f"{r.mode2 / r.mode1:6.3f} {r.mode2_mean / MPA:5.3f}MPa {there}{kind}")


#: The k_dc x 0.7 corners' table (:func:`restated`): the operating pressures (MPa), and the goal's group.
PRESSURES = (0.4, 0.5, 0.6, 0.7)
CORNERS = "paper design, +-30 % corner"


@dataclass(frozen=True)
class AtPressure:
    """A k_dc x 0.7 corner at one operating pressure: what the valve allows and what mode 2 does.

    Attributes
    ----------
    case : Case
        The corner and speed (the goal table's row).
    p_ref : float
        The constant reference (MPa).
    needed : Needed
        The u_v exact cancellation needs there.
    mode1, bound, mode2 : float
        Mode 1's residual, the LP's bound (0 where exact cancellation fits), mode 2's (its default,
        adaptive), all the table's metric (Pa).
    mode2_mean : float
        Mode 2's mean p_c over the metric's window (Pa).
    at_mean : float
        The LP's bound at that mean (Pa; ``bound`` where it is within :data:`MEAN_TOLERANCE` of
        ``p_ref``): where the valve rails, mode 2 holds a lower pressure, with less ripple.
    """

    case: Case
    p_ref: float
    needed: Needed
    mode1: float
    bound: float
    mode2: float
    mode2_mean: float
    at_mean: float

    @property
    def goal(self) -> float:
        return ADAPTIVE_GOALS[self.case.group]

    @property
    def allowed(self) -> bool:
        """Whether the bound allows the goal: the LP's residual over mode 1's is within it."""
        return self.bound / self.mode1 <= self.goal

    def verdict(self) -> str:
        """Mode 2 against the goal where the bound allows it (the mean p_c held within MEAN_SHARE)."""
        if not self.allowed:
            return f"out of reach: the bound is {self.bound / self.mode1:.3f}"
        if abs(self.mode2_mean - self.p_ref * MPA) > MEAN_SHARE * self.p_ref * MPA:
            return f"FAIL, mean p_c {self.mode2_mean / MPA:.3f} MPa"
        return "pass" if self.mode2 / self.mode1 <= self.goal else "FAIL"


def limited_corners() -> list[Case]:
    """The goal table's k_dc x 0.7 corners (both speeds): exact cancellation needs more than 10 V at 0.7 MPa."""
    return [c for c in adaptive_cases() if c.group == CORNERS and float(c.plant["k_dc"]) < K_DC]


def at_pressure(fmu_dir: Path, case: Case, p_ref: float) -> AtPressure:
    """``case`` at the constant reference ``p_ref`` (MPa): the needed voltage, the bound, and the
    closed loop in mode 1 and 2 (the table's runs, :data:`ADAPTIVE_DURATION` s)."""
    run = {"rpm": case.rpm, "p_ref": p_ref, "duration": ADAPTIVE_DURATION}
    mode1 = residual(simulate(fmu_dir, 1, case.plant, **run))
    run2 = simulate(fmu_dir, 2, case.plant, controller=case.controller, **run)
    bound, mean = voltage_floor(case.plant, case.rpm, p_ref, ADAPTIVE_DURATION, WINDOW), mean_pressure(run2)
    at_mean = (voltage_floor(case.plant, case.rpm, mean / MPA, ADAPTIVE_DURATION, WINDOW)
               if abs(mean / MPA - p_ref) > MEAN_TOLERANCE else bound)
    return AtPressure(case, p_ref, needed_voltage(case.plant, case.rpm, p_ref), mode1, bound, residual(run2), mean, at_mean)


def restated(rows: list[AtPressure]) -> str:
    """The k_dc x 0.7 corners' table at each pressure, and its summary: the evidence for a goal
    stated at a pressure the valve reaches with headroom, or as a ratio to the bound."""
    goal = ADAPTIVE_GOALS[CORNERS]
    lines = [f"the k_dc x 0.7 corners (goal <= {goal:g} x mode 1) at lower operating pressures: the u_v exact "
             f"cancellation needs, the smallest residual any u_v in the valve's range gives (the LP's bound; 0 where "
             f"exact cancellation fits), and mode 2's default (adaptive); the table's metric, w2 {W2_AMPLITUDE / MPA} MPa:",
             f"  {'k_pc/k_po/k_dc':<14} {'rpm':>4} {'p_ref':>8} {'u_v needed':>13} {'':15} {'mode 1':>9} {'bound':>9} "
             f"{'ratio':>6} {'mode 2':>9} {'ratio':>6} {'/bound':>6} {'mean p_c':>9} {'/bound there':>12}  verdict"]
    for r in rows:
        over = f"{r.mode2 / r.bound:6.2f}" if r.bound > 0 else f"{'-':>6}"
        there = f"{r.mode2 / r.at_mean:12.2f}" if r.at_mean > 0 and r.at_mean != r.bound else f"{'-':>12}"
        lines.append(f"  {r.case.name:<14} {r.case.rpm:4.0f} {r.p_ref:5.2f}MPa {r.needed.low:6.2f}-{r.needed.high:5.2f}V "
                     f"{r.needed.label:<15} {r.mode1 / 1e3:6.1f}kPa {r.bound / 1e3:6.2f}kPa {r.bound / r.mode1:6.3f} "
                     f"{r.mode2 / 1e3:6.2f}kPa {r.mode2 / r.mode1:6.3f} {over} {r.mode2_mean / MPA:6.3f}MPa {there}  "
                     f"{r.verdict()}")
    allowed = [r for r in rows if r.allowed]
    top = [r for r in rows if r.p_ref == max(x.p_ref for x in rows) and r.bound > 0]
    lines.append(f"  where the bound allows <= {goal:g}: mode 2 passes {sum(r.verdict() == 'pass' for r in allowed)}/"
                 f"{len(allowed)}" + (f", worst {max(r.mode2 / r.mode1 for r in allowed):.3f}" if allowed else ""))
    if top:
        lines.append(f"  at {top[0].p_ref:g} MPa mode 2 is {min(r.mode2 / r.bound for r in top):.2f}-"
                     f"{max(r.mode2 / r.bound for r in top):.2f} x the bound ({len(top)} rows), "
                     f"{min(r.mode2 / r.at_mean for r in top):.2f}-{max(r.mode2 / r.at_mean for r in top):.2f} x the "
                     f"bound at its own mean p_c")
    return "\n".join(lines)


def parse(argv: list[str] | None) -> tuple[Path, tuple[float, ...]]:
    p = Parser(prog="w2_voltage_bound.py", description=__doc__.splitlines()[0])
    p.add_argument("--fmu-dir", type=Path, default=None,
                   help="the FMUs' folder (default: the FMU cache's, built from the current sources if missing)")
    pressure = Quantity(units.PRESSURE, positive=True)
    p.add_argument("--pressures", type=pressure, nargs="+", default=[x * MPA for x in PRESSURES], metavar="P",
                   help=pressure.help("the k_dc x 0.7 corners' operating pressures",
                                      " ".join(f"{x:g} MPa" for x in PRESSURES)))
    a = p.parse_args(argv)
    if a.fmu_dir is None:
        a.fmu_dir = current_fmu_dir()
    missing = [name for name in ("HydraulicBrake.fmu", "BrakeController.fmu") if not (a.fmu_dir / name).is_file()]
    if missing:
        raise InputError(f"no {' or '.join(missing)} in {a.fmu_dir} (build them with `make fmus`)")
    return a.fmu_dir, tuple(sorted(x / MPA for x in a.pressures))


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    try:
        fmu_dir, pressures = parse(argv)
    except InputError as e:
        print(f"w2_voltage_bound.py: {e}", file=sys.stderr)
        return 2
    t0 = time.time()
    cases = adaptive_cases()
    lo, hi = valve_range({})
    print(f"the smallest residual p_c p-p any valve voltage in [{U_V_MIN:g}, {U_V_MAX:g}] V reaches (acting above "
          f"u_zero: {lo + PLANT_STARTS['u_zero']:g}-{hi + PLANT_STARTS['u_zero']:g} V), periodic steady state, mean p_c "
          f"{P_REF} MPa, w2 {W2_AMPLITUDE / MPA} MPa;\nthe table's metric (last {WINDOW:g} s of {ADAPTIVE_DURATION:g} s, "
          f"linear detrend); ratio to the table's mode 1; 'FMU check' and 'FMU mean' "
          f"the FMU in open loop with the optimal voltage (its p-p and mean p_c);\n'mode 2' the table's default variant "
          f"(ratio), 'its mean' its mean p_c (below {P_REF} MPa where the valve rails at 10 V), 'bound there' the LP's "
          f"ratio at that mean:")
    rows: list[Row] = []
    for i, case in enumerate(cases):
        print(f"  [{i + 1}/{len(cases)}] {case.group}, {case.name}, {case.rpm:.0f} rpm", file=sys.stderr, flush=True)
        rows.append(evaluate(fmu_dir, case))
    print_rows(rows)
    lin = [r for r in rows if r.linear]
    print(f"\nchecks on the {len(lin)} linear rows: HydraulicBrake.fmu in open loop with the LP's voltage vs the LP, "
          f"worst |FMU - LP| {max(abs(r.fmu - r.pp) for r in lin):.3g} Pa;\n  without voltage limits the LP reaches "
          f"{max(r.unlimited for r in lin):.3g} Pa (exact cancellation) with the analytic inverse's voltage, worst "
          f"|u_LP - u_inverse| {max(r.inverse_error for r in lin):.3g} V; that voltage spans "
          f"{min(r.inverse_range[0] for r in lin):.2f}-{max(r.inverse_range[1] for r in lin):.2f} V")
    for r in rows:
        if not r.linear:
            needed = needed_voltage(r.case.plant, r.case.rpm, P_REF)
            inside = needed.reachable
            print(f"  {r.case.group}, {r.case.rpm:.0f} rpm: on the mean linearisation (the design's loop plant) exact "
                  f"cancellation needs {needed.low:.2f}-{needed.high:.2f} V, {'inside' if inside else 'outside'} the "
                  f"range: its bound is {'0' if inside else 'above 0'}, for that linear model only; the asymmetric "
                  f"valve's figure is the shooting's")
    corners = [(case, p_ref) for case in limited_corners() for p_ref in pressures]
    at: list[AtPressure] = []
    for i, (case, p_ref) in enumerate(corners):
        print(f"  [{i + 1}/{len(corners)}] {case.name}, {case.rpm:.0f} rpm, {p_ref:g} MPa", file=sys.stderr, flush=True)
        at.append(at_pressure(fmu_dir, case, p_ref))
    print(f"\n{restated(at)}")
    print(f"({time.time() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
