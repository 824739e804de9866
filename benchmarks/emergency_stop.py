"""Emergency stops after a grid loss: full, soft and smart braking on both parameter sets,
and the smart brake over uncertainty (Dask).

Usage: ``.venv/bin/python benchmarks/emergency_stop.py [--sweep [--interior N --seed S]] [--workers N] [-o DIR]``

Prints the comparison table (peak low-speed-shaft torque over nominal, oscillation after
standstill over nominal, stopping time, rotor angle to stop, peak disc temperature), the
full brake's peak on each set with the figures that explain it (the brake torque on the
low-speed side over the nominal, the rotor's share of it, the torsional mode's damping
ratio), the reference turbine's goals, the lab rig's shaft torque oscillation at the 200 and
400 rpm disturbance with the servo holding the speed (mode 1 against mode 2), and with ``--sweep`` the smart brake at every corner
of friction +-30 %, stiffness +-20 %, rotor inertia +-10 % against full and soft there,
with the worst case's plot.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from smartbrake.arguments import Parser, WholeNumber
from smartbrake.errors import InputError
from smartbrake.tempdirs import TempFolder


def explain(turbine) -> str:  # type: ignore[no-untyped-def]
    d = turbine.drivetrain
    j_r, j_hss, n = d["rotor_inertia"], d["hss_inertia"] * d["gear_ratio"] ** 2, d["gear_ratio"]
    j_eq = j_r * j_hss / (j_r + j_hss)
    zeta = d["lss_damping"] / (2 * math.sqrt(d["lss_stiffness"] * j_eq))
    brake = turbine.torque_gain * turbine.p_max * n
    return (f"{turbine.name}: full brake torque on the LSS side {brake / turbine.nominal_torque:.3f} x nominal, "
            f"rotor share J_r/(J_r + J_g N^2) = {j_r / (j_r + j_hss):.3f}, torsional mode "
            f"{math.sqrt(d['lss_stiffness'] / j_eq) / (2 * math.pi):.2f} Hz at damping ratio {zeta:.3f}; "
            f"an undamped step of the braking share peaks at twice it: "
            f"{2 * brake * j_r / (j_r + j_hss) / turbine.nominal_torque:.3f} x nominal")


def main(argv: Sequence[str] | None = None) -> int:
    from smartbrake.fmu_src.build import build
    from smartbrake.scenarios import compare, emergency, emergency_sweep

    parser = Parser(prog="emergency_stop.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sweep", action="store_true", help="also run the uncertainty sweep on Dask")
    parser.add_argument("--interior", type=WholeNumber("a number of interior points", 0), default=0, metavar="N",
                        help="with --sweep: also N random points inside the box (seed --seed)")
    parser.add_argument("--seed", type=WholeNumber("a seed", 0), default=1)
    parser.add_argument("--workers", type=WholeNumber("a number of workers", 1), default=2)
    parser.add_argument("-o", "--output", type=Path, default=Path("out/bench_emergency_stop"))
    try:
        args = parser.parse_args(argv)
    except InputError as e:
        print(f"emergency_stop.py: {e}", file=sys.stderr)
        return 2
    with TempFolder("emergency") as tmp:
        fmus = {name: build(name, tmp).path for name in compare.FMUS}
        started = time.perf_counter()
        text, checks, plots = compare.compare(fmus, list(emergency.turbines()), args.output)
        print(text)
        print(f"({time.perf_counter() - started:.1f} s for the six runs)")
        for turbine in emergency.turbines().values():
            print(explain(turbine))
        for what, held in checks:
            print(f"{'PASS' if held else 'FAIL'}  smart brake, nrel-5mw: {what}")
        ok = all(held for _, held in checks)
        for rpm in (200, 400):
            amp = {mode: emergency.shaft_oscillation(emergency.rig_hold(fmus, rpm * math.pi / 30, mode))
                   for mode in (1, 2)}
            held = amp[2] < 5.0
            ok = ok and held
            print(f"{'PASS' if held else 'FAIL'}  lab-rig at {rpm} rpm, smart brake at "
                  f"{emergency.RIG_HOLD_PRESSURE * 1e-6:g} MPa, servo-held: shaft torque oscillation mode 2 "
                  f"+-{amp[2]:.2f} N.m < +-5 N.m (mode 1 +-{amp[1]:.1f} N.m; the paper measured +-20 N.m)")
        if args.sweep:
            started = time.perf_counter()
            points = emergency_sweep.sweep_points() + emergency_sweep.interior_points(args.interior, args.seed)
            results = emergency_sweep.run_sweep(fmus, workers=args.workers, points=points)
            print(f"sweep: {len(results)} points x 3 brakes on {args.workers} workers in "
                  f"{time.perf_counter() - started:.0f} s")
            print(emergency_sweep.describe(results))
            for what, held in emergency_sweep.goals_held(results):
                print(f"{'PASS' if held else 'FAIL'}  smart brake over the sweep: {what}")
                ok = ok and held
            png = emergency_sweep.worst_case_plot(fmus, results, args.output / "sweep_worst_case.png")
            print(f"plot: {png}")
        for png in plots:
            print(f"plot: {png}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
