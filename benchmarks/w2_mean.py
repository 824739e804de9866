"""Mode 2's mean brake pressure where the valve limits the cancellation: the k_dc x 0.7 corners.

Usage::

    .venv/bin/python benchmarks/w2_mean.py [--fmu-dir DIR] [--set controller.NAME=VALUE ...]

At the k_dc x 0.7 corners of +-30 % the 0.7-MPa reference needs a mean valve command of 9.86 V,
0.14 V below the valve's top (``w2_cancellation.py --adaptive`` prints it), so any ripple of the
command above 0.14 V is clipped there and a clipped ripple lowers the mean. Per corner, speed and
mode (6 s, the goal table's runs; figures over the last 1 s): the mean p_c against the goal table's
2 % (``w2_cancellation.mean_held``), the mean and the range of u_v, the fraction of ticks at
u_v_max, the estimator's input disturbance w1 (the loop's integral state: the mean command it adds
is ``-w1_filtered``) and the mean and half the range of mode 2's feed-forward u_ff.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import w2_cancellation as bench

from smartbrake.arguments import Parser
from smartbrake.errors import InputError
from smartbrake.fmu_src.plant_defaults import K_DC, K_PC, K_PO, U_V_MAX
from smartbrake.master.recorder import Result
from smartbrake.master.slot import ParameterValue

#: The corners (k_pc, k_po factors; k_dc x 0.7) and speeds (rpm).
CORNERS = ((0.7, 0.7), (0.7, 1.3), (1.3, 0.7), (1.3, 1.3))
SPEEDS = (200.0, 400.0)


def row(result: Result) -> str:
    """The figures of one run over its last ``bench.WINDOW`` seconds."""
    t = result["time"]
    m = t >= t[-1] - bench.WINDOW
    u_v, u_ff = result["controller.u_v"][m], result["controller.u_ff"][m]
    mean = bench.mean_pressure(result)
    held = "held" if bench.mean_held(mean) else "LOW" if mean < bench.P_REF * 1e6 else "HIGH"
    return (f"mean p_c {mean / 1e6:6.4f} MPa {held:<4} u_v mean {np.mean(u_v):6.3f} V, {u_v.min():5.2f}-{u_v.max():5.2f} V, "
            f"at {U_V_MAX:g} V {np.mean(u_v >= U_V_MAX):5.3f}, w1_filtered {np.mean(result['controller.w1_filtered'][m]):7.4f} V, "
            f"u_ff mean {np.mean(u_ff):7.4f} V, half range {np.ptp(u_ff) / 2:6.3f} V")


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point."""
    p = Parser(prog="w2_mean.py", description=__doc__.splitlines()[0])
    p.add_argument("--fmu-dir", type=Path, default=None, help="default: the FMU cache's for the current sources")
    p.add_argument("--set", action="append", default=[], metavar="controller.NAME=VALUE",
                   help="a controller parameter of the mode-2 runs (repeatable)")
    try:
        args = p.parse_args(argv)
        fmu_dir = args.fmu_dir or bench.current_fmu_dir()
        settings: dict[str, ParameterValue] = bench.controller_settings(args.set, fmu_dir / "BrakeController.fmu")
    except InputError as e:
        print(f"w2_mean.py: {e}", file=sys.stderr)
        return 2
    for s_pc, s_po in CORNERS:
        plant = {"k_pc": K_PC * s_pc, "k_po": K_PO * s_po, "k_dc": K_DC * 0.7}
        for rpm in SPEEDS:
            for mode in (1, 2):
                result = bench.simulate(fmu_dir, mode, plant, rpm=rpm, duration=bench.ADAPTIVE_DURATION,
                                        controller=settings if mode == 2 else None, record=("u_ff",))
                print(f"{s_pc:.1f}/{s_po:.1f}/0.7 {rpm:4.0f} rpm mode {mode}: {row(result)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
