"""What the AFC's per-tick steps leave after a speed move, against one Newton step on a period's mean.

``rig_to_design.py`` table 3's speed step (200 -> 400 rpm at 4 s) settles the AFC (``w2_afc = 2``) by its
per-tick Newton steps (``U_1 -= gs E / kappa``, ``gs = adapt_gain`` per tick; model.c ``afc_step``) from the
warm start ``afc_model``. This prints, for a kept run of the fit's design (``rig_to_design.py --logs DIR``'s
``DIR/flow_N/mode2_fit_speed_step``, or a rerun of its scenario with ``smartbrake run``):

- the run's settling time after ``--change`` and its final residual (``w2_cancellation.settling_time``), as
  a ratio to ``--against``'s (mode 1's run of the same scenario), and the peak to peak of each settling
  window (:data:`w2_cancellation.SETTLING_WINDOW` every :data:`w2_cancellation.SETTLING_STEP`) up to ``--t1``;
- the run replayed through the twin (:class:`~smartbrake.controller.reference_mode2.Mode2Reference`, which
  ticks as the FMU), every 0.05 s from ``--t0``: over the next whole w2 period the mean ``U_1`` (V), its
  distance from the run's last ``U_1``, the mean demodulated residual ``P = 2 e conj(z_a)`` (kPa), the target
  of one Newton step on that mean with the design's ``G_1`` (``U_1 - P / G_1``) and its distance from the
  last ``U_1``, and the response that mean implies, ``P / (U_1 - U_1 last)`` (MPa/V; where they are 0.02 V
  apart or more); before them ``U_1`` over the model's cancelling phasor ``M`` (model.c ``afc_model``) just
  before ``--t0`` and at the end (the warm start keeps that ratio across the move)::

    .venv/bin/python benchmarks/w2_afc_newton.py DIR/flow_9 mode2_fit_speed_step --against mode1_fit_speed_step

``RUN`` and ``--against`` are run folders (or ``timeseries.csv`` files), relative to ``FLOW`` unless
absolute. Exit code 0; 2 for bad arguments (one line).
"""

from __future__ import annotations

import cmath
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import w2_cancellation
from smartbrake.arguments import Parser
from smartbrake.controller.reference_mode2 import Mode2Reference
from smartbrake.errors import InputError
from w2_replay_windows import MPA, columns, fit_mode2
from w2_residual_parts import timeseries

#: From one replayed line to the next (s)
LINE_STEP = 0.05
#: The implied response is printed only where the period's mean U_1 is this far from the last (V)
APART_MIN = 0.02


def settling(run: dict[str, np.ndarray], mode1: dict[str, np.ndarray] | None, change: float, t1: float) -> list[str]:
    """The lines of the settling time, the final residual and each settling window's peak to peak (kPa)."""
    t, p_c = run["time"], run["plant.p_c"]
    settle, final = w2_cancellation.settling_time(t, p_c, change, 0.0)
    ratio = ""
    if mode1 is not None:
        ratio = f" = {final / w2_cancellation.final_residual(mode1['time'], mode1['plant.p_c']):.3f} x mode 1"
    lines = [f"settles in {settle:.2f} s after {change:g} s; final {final / 1e3:.1f} kPa{ratio}, bound {2 * final / 1e3:.1f} kPa",
             "window end after the change (s): p-p (kPa)"]
    metrics = w2_cancellation.metrics
    ends = np.arange(change + w2_cancellation.SETTLING_WINDOW, t1 + 1e-9, w2_cancellation.SETTLING_STEP)
    cells = [f"{e - change:.2f}: {metrics.peak_to_peak(t[m], p_c[m]) / 1e3:.0f}"
             for e in ends for m in (metrics.window_mask(t, e - w2_cancellation.SETTLING_WINDOW, e),)]
    lines.extend("  " + "  ".join(cells[i:i + 8]) for i in range(0, len(cells), 8))
    return lines


def newton_lines(flow: Path, run: dict[str, np.ndarray], t0: float, t1: float) -> list[str]:
    """The replayed lines (the module's notes)."""
    ref = Mode2Reference(fit_mode2(flow))
    times: list[float] = []
    P: list[complex] = []
    U: list[complex] = []
    omega = 0.0
    before = (0.0, 0j)  # (w2 frequency, U_1) on the last tick before t0
    for k in range(run["time"].size):
        t = float(run["time"][k])
        ref.tick(run["input.p_ref"][k] / MPA, run["plant.p_c"][k] / MPA, run["plant.p_o"][k] / MPA,
                 run["plant.shaft_speed"][k], run["plant.feedback_age"][k])
        if t < t0:
            before = (ref.id_op[0], complex(*ref.harm_u[0]))
        else:
            e = (run["plant.p_c"][k] - run["input.p_ref"][k]) / MPA
            za = ref._za
            times.append(t)
            P.append(2.0 * e * complex(za[0], -za[1]))
            U.append(complex(*ref.harm_u[0]))
            omega = ref.id_op[0]
    if not times or omega <= 0.0:
        raise InputError(f"no AFC ticks from {t0:g} s (a run of a design that ships w2_afc = 2)")
    G = complex(*ref._interp(omega)["afc_G"])
    n = round(2.0 * math.pi / (omega * ref._Ts))
    tt, PP, UU = np.array(times), np.array(P), np.array(U)
    last = UU[-1]
    lines = [f"w2 at {omega:.2f} rad/s ({n} ticks a period); design G_1 {G:.3f} MPa/V; last U_1 {last:.3f} V"]
    if before[0] > 0.0:  # U_1 over the model's cancelling phasor (afc_model), before t0 and at the end
        r0, r1 = before[1] / complex(*ref._afc_model(before[0])), last / complex(*ref._afc_model(omega))
        lines.append(f"U_1 / M (MPa): {abs(r0):.3f} at {math.degrees(cmath.phase(r0)):.1f} deg before {t0:g} s "
                     f"({before[0]:.2f} rad/s), {abs(r1):.3f} at {math.degrees(cmath.phase(r1)):.1f} deg at the end")
    for a in np.arange(t0, t1 - 1e-9, LINE_STEP):
        i = int(np.searchsorted(tt, a - 1e-9))
        if i + n > tt.size:
            break
        Pm, Um = PP[i:i + n].mean(), UU[i:i + n].mean()
        target = Um - Pm / G
        implied = f"{Pm / (Um - last):.3f}" if abs(Um - last) >= APART_MIN else "-"
        lines.append(f"{a:6.2f} s  U_1 {Um:.3f}  |U_1 - last| {abs(Um - last):.3f}  |P| {abs(Pm) * 1e3:5.1f} kPa  "
                     f"target {target:.3f}  |target - last| {abs(target - last):.3f}  implied G_1 {implied}")
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    p = Parser(prog="w2_afc_newton.py", description=__doc__.splitlines()[0])
    p.add_argument("flow", type=Path, help="a plant's folder of kept runs (DIR/flow_N: fit.json, fit.toml)")
    p.add_argument("run", type=Path, help="a mode-2 run of the fit's design (e.g. mode2_fit_speed_step)")
    p.add_argument("--against", type=Path, default=None, metavar="RUN", help="mode 1's run of the same scenario")
    p.add_argument("--change", type=float, default=4.0, help="the speed move's time (s, default 4)")
    p.add_argument("--t0", type=float, default=4.0, help="the first replayed line (s, default 4)")
    p.add_argument("--t1", type=float, default=5.3, help="the last line's end (s, default 5.3)")
    try:
        a = p.parse_args(argv)
        if not a.t0 < a.t1:
            raise InputError("--t0 must be below --t1")
        run = columns(timeseries(a.run if a.run.is_absolute() else a.flow / a.run))
        mode1 = None
        if a.against is not None:
            mode1 = columns(timeseries(a.against if a.against.is_absolute() else a.flow / a.against))
        lines = settling(run, mode1, a.change, a.t1) + newton_lines(a.flow, run, a.t0, a.t1)
    except InputError as e:
        print(f"w2_afc_newton.py: {e}", file=sys.stderr)
        return 2
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
