"""How soon a w2 run could converge at all: an ideal canceller applied to a mode-1 run.

``rig_to_design.py``'s table 1 times mode 2's convergence from the w2 scenario's start
(``w2_cancellation.settling_time``: the residual within 2x its final value), where the pressure
steps to the reference with w2 on. A canceller can only remove the w2 harmonics; the start's step
response and the sensor noise stay. This takes a mode-1 run (e.g. the one ``rig_to_design.py --logs
DIR`` keeps under ``DIR/flow_N/mode1_fit/``), removes from all of it the steady fundamental and 2x of
p_c (least squares, with the mean, over ``--fit-from`` to the end: what an ideal canceller holding
the final phasors from the start would take away) and prints the settling time of what is left,
against its own final value (``--floor``: as table 1, a final below this share of the mode-1
run's residual counts as that share).

    .venv/bin/python benchmarks/w2_settling_floor.py out/r2d/flow_3/mode1_fit

Exit code 0; 2 for bad arguments (one line).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import w2_cancellation as bench
from w2_residual_parts import P_C, SPEED, TIME, read, timeseries

from smartbrake.arguments import Parser
from smartbrake.errors import InputError


def floor_settling(t: np.ndarray, p_c: np.ndarray, omega: float, fit_from: float, floor: float) -> tuple[float, float, float]:
    """(settling time from t = 0, final residual, mode-1 residual) (s, Pa, Pa) of ``p_c`` less its
    fundamental and 2x at ``omega`` (rad/s) as fitted over ``fit_from`` s to the end."""
    m = t >= fit_from
    x = np.column_stack([np.ones(m.sum()), *(f(k * omega * t[m]) for k in (1, 2) for f in (np.cos, np.sin))])
    beta, *_ = np.linalg.lstsq(x, p_c[m], rcond=None)
    harmonics = sum(beta[1 + 2 * i] * np.cos((i + 1) * omega * t) + beta[2 + 2 * i] * np.sin((i + 1) * omega * t)
                    for i in range(2))
    mode1 = bench.final_residual(t, p_c)
    settle, final = bench.settling_time(t, p_c - harmonics, 0.0, floor * mode1)
    return settle, final, mode1


def main(argv: Sequence[str] | None = None) -> int:
    p = Parser(prog="w2_settling_floor.py", description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, help="a mode-1 run's timeseries.csv, or its run folder")
    p.add_argument("--fit-from", type=float, default=3.0, help="the steady phasors' fit starts here (s, default 3)")
    p.add_argument("--floor", type=float, default=bench.CONVERGENCE_FLOOR,
                   help=f"the final's floor, a share of the run's residual (default {bench.CONVERGENCE_FLOOR:g})")
    try:
        a = p.parse_args(argv)
        path = timeseries(a.run)
        data = read(path)
        t = data[TIME]
        omega = abs(float(data[SPEED][-1]))
        if omega <= 0 or t.size < 2 or not t[0] < a.fit_from < t[-1] - 1.0:
            raise InputError(f"{path}: the run must end at a shaft speed above 0 and last 1 s past --fit-from")
    except InputError as e:
        print(f"w2_settling_floor.py: {e}", file=sys.stderr)
        return 2
    settle, final, mode1 = floor_settling(t, data[P_C], omega, a.fit_from, a.floor)
    print(f"{path}: the run less its steady 1x and 2x settles in {settle:.2f} s, at {final / 1e3:.1f} kPa "
          f"({final / mode1:.3f} x the run's {mode1 / 1e3:.1f} kPa)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
