"""``smartbrake compare``: emergency stops with full, soft and smart braking, compared.

For each parameter set it runs the three-FMU loop of :mod:`smartbrake.scenarios.emergency`
once per strategy, plots the three on the same axes (``comparison_<set>.png``), prints the
table (also ``comparison.txt``) and checks the issue's goals on the reference turbine:
the smart brake's peak low-speed-shaft torque at most 1.2 x nominal, its oscillation after
standstill at most 25 % of the soft brake's, its stopping time within +15 % of the soft
brake's. Exit code 1 when a goal is missed.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping
from pathlib import Path

from smartbrake.arguments import Parser
from smartbrake.fmu_src import fmu_cache
from smartbrake.fmu_src.build import build
from smartbrake.scenarios import emergency

FMUS: tuple[str, ...] = ("Drivetrain", "HydraulicBrake", "BrakeController", "BrakeSupervisor")


def goals(m: Mapping[str, emergency.Metrics]) -> list[tuple[str, bool]]:
    """The reference turbine's goals: (what, held) for the smart brake against the soft one."""
    smart, soft = m["smart"], m["soft"]
    return [
        (f"peak LSS torque {smart.peak_lss_over_nominal:.3f} x nominal <= 1.2", smart.peak_lss_over_nominal <= 1.2),
        (f"residual oscillation {smart.residual_over_nominal / soft.residual_over_nominal:.1%} of the soft "
         f"brake's <= 25 %", smart.residual_over_nominal <= 0.25 * soft.residual_over_nominal),
        (f"stopping time {smart.stopping_time / soft.stopping_time - 1:+.1%} against the soft brake's <= +15 %",
         smart.stopping_time <= 1.15 * soft.stopping_time),
    ]


def compare(fmus: Mapping[str, Path], names: list[str], out: Path) -> tuple[str, list[tuple[str, bool]], list[Path]]:
    """Run, plot and tabulate; returns the table, the goal checks and the plots."""
    sets = emergency.turbines()
    rows: dict[tuple[str, str], emergency.Metrics] = {}
    checks: list[tuple[str, bool]] = []
    plots = []
    for name in names:
        turbine = sets[name]
        results = {kind: emergency.run(fmus, turbine, kind) for kind in emergency.STRATEGIES}
        m = {kind: emergency.metrics(r, turbine) for kind, r in results.items()}
        rows.update({(name, kind): v for kind, v in m.items()})
        plots.append(emergency.plot(results, turbine, out / f"comparison_{name}.png"))
        if name == "nrel-5mw":
            checks = goals(m)
    text = emergency.table(rows)
    out.mkdir(parents=True, exist_ok=True)
    (out / "comparison.txt").write_text(text + "\n")
    return text, checks, plots


def main(argv: list[str] | None = None) -> int:
    """``smartbrake compare [--set NAME ...] [-o DIR] [--fmu-dir DIR]``."""
    sets = list(emergency.turbines())
    parser = Parser(prog="smartbrake compare", description=__doc__,
                    formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--set", dest="sets", action="append", choices=sets,
                        help=f"parameter set (repeatable; default: {', '.join(sets)})")
    parser.add_argument("-o", "--output", type=Path, default=Path("out/compare"), help="where plots and table go")
    parser.add_argument("--fmu-dir", type=Path, default=None,
                        help="build the FMUs into this folder (default: take them from the FMU cache)")
    args = parser.parse_args(argv)
    fmus = {identifier: build(identifier, args.fmu_dir).path if args.fmu_dir else fmu_cache.fmu(identifier)
            for identifier in FMUS}
    text, checks, plots = compare(fmus, args.sets or sets, args.output)
    print(text)
    for what, held in checks:
        print(f"{'PASS' if held else 'FAIL'}  smart brake, nrel-5mw: {what}")
    for png in plots:
        print(f"plot: {png}")
    return 0 if all(held for _, held in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
