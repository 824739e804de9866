"""The Drivetrain FMU's own cost per Co-Simulation step: the exact step against RK4 with bisection.

Two builds of the same sources, compiled here into a temporary folder: the shipped one (the
exact step wherever the friction coefficient is constant) and one with
``-DSMARTBRAKE_DRIVETRAIN_RK4`` (RK4 at internal_step with bisection everywhere, the step
before issue 13). Both run the same NREL 5-MW emergency stop in ``fmu_cost.c``'s bare loop
(``sb_drivetrain_cost``: the brake ramped to 28,116.2 N.m over 0.6 s, grid loss, the inputs
set at every step; the disc stops and sticks), in this process, alternating, best of
``--repeat``, in CPU time. Prints ns per step of each, their ratio, the event count, and how
far RK4's trajectory is from the exact one (the exact step's own distance to DOP853 and expm
is what ``pytest -s tests/test_drivetrain_exact.py`` prints).

Run: ``.venv/bin/python benchmarks/bench_drivetrain.py [--steps N] [--repeat R]``. It prints
figures; it asserts nothing.
"""

from __future__ import annotations

import ctypes
import math
import subprocess
import sys
from pathlib import Path

import numpy as np

from bench_master import harness  # fmu_cost.c compiled, both harness prototypes declared

from smartbrake.arguments import Parser, WholeNumber
from smartbrake.errors import InputError
from smartbrake.fmu_src import build as fmu_build
from smartbrake.tempdirs import TempFolder

STEP = 1e-3
BRAKE = 28116.2  # N.m, NREL 5-MW ServoDyn HSSBrTqF
RAMP = 0.6  # s, HSSBrDT
INPUTS = ("aero_torque", "generator_torque", "brake_torque")
OUTPUTS = ("rotor_speed", "disc_speed", "lss_torque", "disc_energy")


def library(work: Path, extra: tuple[str, ...]) -> tuple[bytes, bytes, list[int]]:
    """Drivetrain compiled as a shared library with ``extra`` flags: (path, GUID, value references)."""
    name = "rk4" if extra else "exact"
    src = work / f"src-{name}"
    table = fmu_build.write_sources("Drivetrain", src)
    out = work / f"Drivetrain-{name}.so"
    cmd = fmu_build.compile_command(src, table, out, fmu_build.native_target(), extra=("-fPIC", *extra))
    subprocess.run(cmd, check=True)
    vrs = {v.name: v.vr for v in table.variables}
    return str(out).encode(), table.guid.encode(), [vrs[n] for n in (*INPUTS, *OUTPUTS)]


def run(dll: ctypes.CDLL, lib: tuple[bytes, bytes, list[int]], n: int) -> tuple[float, np.ndarray]:
    """(CPU seconds per step, record n x 4)."""
    record = np.zeros((n, len(OUTPUTS)))
    cpu = ctypes.c_double()
    vrs = lib[2]
    rc = dll.sb_drivetrain_cost(lib[0], lib[1], (ctypes.c_uint * len(vrs))(*vrs), n, STEP, BRAKE, RAMP,
                                record.ctypes.data, ctypes.byref(cpu))
    if rc != 0:
        raise RuntimeError(f"fmu_cost.c: sb_drivetrain_cost returned {rc}")
    return cpu.value / n, record


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="bench_drivetrain.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=WholeNumber("a number of steps", 1), default=30_000, help="communication steps of 1 ms (default 30000: 30 s)")
    parser.add_argument("--repeat", type=WholeNumber("a number of runs", 1), default=5, help="runs of each build; the best counts (default 5)")
    try:
        args = parser.parse_args(argv)
    except InputError as e:
        print(f"bench_drivetrain.py: {e}", file=sys.stderr)
        return 2
    with TempFolder("drivetrain") as tmp:
        work = tmp
        dll = harness(work)
        builds = {"exact": library(work, ()), "rk4": library(work, ("-DSMARTBRAKE_DRIVETRAIN_RK4",))}
        best = {name: math.inf for name in builds}
        records: dict[str, np.ndarray] = {}
        for _ in range(args.repeat):
            for name, lib in builds.items():
                cost, records[name] = run(dll, lib, args.steps)
                best[name] = min(best[name], cost)
    exact, rk4 = records["exact"], records["rk4"]
    stopped = np.nonzero(exact[:, 1] == 0.0)[0]
    print(f"Drivetrain CS, NREL 5-MW emergency stop, {args.steps} steps of {STEP * 1e3:g} ms, best of {args.repeat} "
          f"(CPU time):")
    print(f"  exact step          {best['exact'] * 1e9:8.1f} ns/step")
    print(f"  RK4 with bisection  {best['rk4'] * 1e9:8.1f} ns/step")
    print(f"  RK4 / exact         {best['rk4'] / best['exact']:8.2f}x")
    if len(stopped):
        print(f"  the disc stops at {(stopped[0] + 1) * STEP:.3f} s (exact) and stays stuck")
    scale = np.max(np.abs(exact), axis=0)
    dev = np.max(np.abs(rk4 - exact), axis=0) / np.where(scale > 0, scale, 1.0)
    print("  RK4's largest deviation from the exact step, relative to each output's largest value: "
          + ", ".join(f"{n} {d:.1e}" for n, d in zip(OUTPUTS, dev)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
