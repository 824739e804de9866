"""One convergence row of the goal table (``w2_cancellation.py --adaptive``) as a timeline of its guard.

A row runs mode 1 and mode 2 on a plant through a change at ``CHANGE_AT`` (a speed step 200 -> 400 rpm
or a reference step 0.7 -> 0.5 MPa) and judges the last 1 s. This prints, per ``--step`` of time, the
p_c peak to peak of mode 2 and of mode 1, the guard's gain and why it fell back (``w2_fallback``,
:class:`~smartbrake.controller.cancellation.GuardTrip`), the correction ``c`` and the AFC's ``U_1``,
the level monitor's last level and mode 1's measured one (``w2_level``, ``w2_level_mode1``, RMS), then the final
ratio the row's verdict reads, mode 2 / mode 1 (``--phase``: the plant's w2 phase; ``--duration``: a longer run)::

    .venv/bin/python benchmarks/w2_guard_timeline.py --change p_ref --set controller.adapt_id_dwell=0 \\
        --set controller.adapt_harmonics=1 --set controller.w2_afc=2

Exit code 0; 2 for bad arguments (one line).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from smartbrake.arguments import Parser
from smartbrake.errors import InputError
from smartbrake.master.slot import ParameterValue
from smartbrake.scenarios import metrics
from w2_cancellation import (CHANGE_AT, CONVERGENCE_CHANGES, CONVERGENCE_RUN, controller_settings, convergence_plants,
                             current_fmu_dir, final_residual, simulate, window_residuals)

#: The controller outputs the timeline reads.
RECORD = ("w2_guard", "w2_fallback", "w2_correction_re", "w2_correction_im", "w2_afc_re", "w2_afc_im", "w2_level",
          "w2_level_mode1")


def timeline(fmu_dir: Path, plant: str, change: str, controller: Mapping[str, ParameterValue], step: float,
             phase: float = 0.0, duration: float = CHANGE_AT + CONVERGENCE_RUN) -> tuple[list[str], float]:
    """(one line per ``step`` of the run, the final ratio mode 2 / mode 1) of one convergence row, the plant's w2 at
    ``phase`` (rad), ``duration`` s."""
    kw = CONVERGENCE_CHANGES[next(k for k in CONVERGENCE_CHANGES if k.startswith(change))]
    params = {**convergence_plants()[plant][0], "w2_phase": phase}
    r1 = simulate(fmu_dir, 1, params, duration=duration, **kw)
    r2 = simulate(fmu_dir, 2, params, duration=duration, controller=controller, record=RECORD, **kw)
    t, lines = r2["time"], []
    for a in np.arange(0.0, duration - 1e-9, step):
        m = (t >= a) & (t < a + step)
        i = int(np.nonzero(m)[0][-1])
        c = complex(r2["controller.w2_correction_re"][i], r2["controller.w2_correction_im"][i])
        u1 = complex(r2["controller.w2_afc_re"][i], r2["controller.w2_afc_im"][i])
        lines.append(f"{a:5.2f}-{a + step:4.2f} s  p-p {metrics.peak_to_peak(t[m], r2['plant.p_c'][m]) / 1e3:6.1f} / "
                     f"{metrics.peak_to_peak(r1['time'][m], r1['plant.p_c'][m]) / 1e3:6.1f} kPa  guard "
                     f"{r2['controller.w2_guard'][i]:4.2f}  fallback {int(r2['controller.w2_fallback'][i])}  "
                     f"c {c:.3f}  U_1 {u1:.3f}  level {r2['controller.w2_level'][i] / 1e3:5.1f} / mode 1's "
                     f"{r2['controller.w2_level_mode1'][i] / 1e3:5.1f} kPa RMS")
    n = int((duration - CHANGE_AT) // 1.0)
    one, two = window_residuals(r1["time"], r1["plant.p_c"], n), window_residuals(t, r2["plant.p_c"], n)
    lines.append(f"the last {n} 1-s windows, p-p mode 2 / mode 1 (kPa): "
                 + "  ".join(f"{b / 1e3:.1f}/{a / 1e3:.1f}" for a, b in zip(one, two, strict=True)))
    return lines, final_residual(t, r2["plant.p_c"]) / final_residual(r1["time"], r1["plant.p_c"])


def main(argv: Sequence[str] | None = None) -> int:
    p = Parser(prog="w2_guard_timeline.py", description=__doc__.splitlines()[0])
    p.add_argument("--plant", default="rig-fit", help="a convergence plant: " + ", ".join(convergence_plants()))
    p.add_argument("--change", default="p_ref", choices=("speed", "p_ref"))
    p.add_argument("--step", type=float, default=0.25, help="s per line (default 0.25)")
    p.add_argument("--phase", type=float, default=0.0, help="the plant's w2 phase (rad, default 0)")
    p.add_argument("--duration", type=float, default=CHANGE_AT + CONVERGENCE_RUN, help="simulated s (default: the row's 6)")
    p.add_argument("--set", action="append", default=[], metavar="controller.NAME=VALUE",
                   help="a controller parameter of the mode-2 run (repeatable)")
    try:
        args = p.parse_args(argv)
        fmu_dir = current_fmu_dir()
        if args.plant not in convergence_plants():
            raise InputError(f"--plant {args.plant!r}: one of " + ", ".join(convergence_plants()))
        if not args.step > 0.0:
            raise InputError(f"--step {args.step}: a positive time (s)")
        if not args.duration > CHANGE_AT + 1.0:
            raise InputError(f"--duration {args.duration}: beyond the change at {CHANGE_AT:g} s and a 1-s window (s)")
        controller = controller_settings(args.set, fmu_dir / "BrakeController.fmu")
    except InputError as e:
        print(f"w2_guard_timeline.py: {e}", file=sys.stderr)
        return 2
    lines, ratio = timeline(fmu_dir, args.plant, args.change, controller, args.step, args.phase, args.duration)
    print("\n".join(lines))
    print(f"final (last 1 s) mode 2 / mode 1: {ratio:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
