"""A kept rig run's mode 2 replayed tick for tick through the Python twin, with its identification's windows.

``rig_to_design.py --logs DIR`` keeps each hidden plant's runs under ``DIR/flow_N/`` beside the fit
(``fit.toml``) and its design (``fit.json``). This replays one mode-2 run of the fit's design
(``mode2_fit``, ``mode2_fit_speed_step``, ``mode2_fit_p_ref_step``, ...) through
:class:`~smartbrake.controller.reference_mode2.Mode2Reference` with the inputs the controller got (the
rig's measured pressures and shaft speed, the feedback age) and prints the largest difference of its
u_v from the FMU's (about 1e-9 when they agree) and each of the fundamental's window points: the time,
``x`` (``c``, or ``U_1`` with the AFC), the window's ``|E|``, whether the valve limited it, the ``x``
it goes to, the failed steps, the best ``|E|`` so far and ``|E0|``, mode 1's residual phasor, with how it is
known (1: measured at ``x = 0``, 2: extrapolated by the secant; controller.cancellation, 8)::

    .venv/bin/python benchmarks/w2_replay_windows.py DIR/flow_15 mode2_fit_speed_step
    .venv/bin/python benchmarks/w2_replay_windows.py --paper DIR/flow_12 mode2_paper_default   # table 2's run
    .venv/bin/python benchmarks/w2_replay_windows.py --afc 3.9 5.5 DIR/flow_13 mode2_fit_speed_step

``--trial`` prints instead one line per identification window while the 2x harmonic is measured or on trial
(controller.cancellation, 9): its end, the window's mean square of ``p_c - r`` (kPa^2) and its parts by least
squares over the window (numpy, on the twin's own phase ``z`` and ``z^2``): the mean's, the 1x's, the 2x's and
the rest, the twin's ``p0`` and the trial's state after it (``p0``: measured at this window, ``on``, ``off``:
failed), ``|U_2|`` and whether the AFC steps per tick::

    .venv/bin/python benchmarks/w2_replay_windows.py --trial DIR/flow_2 mode2_fit

``--afc T0 T1`` prints instead, every 25 ticks from ``T0`` to ``T1`` (s), the AFC's ``U_1`` (V), the time
since the operating point moved (``hold_t``) and the AFC's own (``hold_r``; the steps wait until it reaches
``ADAPT_HOLD / track_sigma``), whether the AFC steps per tick (``id_pt``; docs/mode2-record.md, 8,
*After a speed move*), the AFC's headroom (V; negative: the total command out of it, ``afc_headroom``) with
the command's fundamental ``|V|`` it judges, and the 2x's ``|U_2|`` (8, *Stuck at the headroom after a speed
move*).

Exit code 0; 2 for bad arguments (one line).
"""

from __future__ import annotations

import csv
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from smartbrake.arguments import Parser
from smartbrake.controller.cancellation import Mode2Design, design_mode2
from smartbrake.controller.design import Design
from smartbrake.controller.plant_file import loop_plant
from smartbrake.controller.reference_mode2 import LoopIdentifier, Mode2Reference
from smartbrake.errors import InputError
from smartbrake.fmu_src.controller_defaults import default_mode2_design
from smartbrake.fmu_src.parameter_sets import load_parameter_set
from w2_residual_parts import fit, timeseries

MPA = 1e6
#: The columns of a rig run the controller's inputs and output are taken from
COLUMNS = ("time", "input.p_ref", "plant.p_c", "plant.p_o", "plant.shaft_speed", "plant.feedback_age", "controller.u_v")


def columns(path: Path) -> dict[str, np.ndarray]:
    """:data:`COLUMNS` of a ``timeseries.csv`` (units dropped from the names)."""
    with path.open() as f:
        names = [n.split(" [")[0] for n in next(csv.reader(f), [])]
    missing = [c for c in COLUMNS if c not in names]
    if missing:
        raise InputError(f"{path}: no column {missing[0]!r} (a rig run's timeseries.csv)")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {c: data[:, names.index(c)] for c in COLUMNS}


def fit_mode2(flow: Path) -> Mode2Design:
    """The mode 2 the fit's design in ``flow`` ships (``fit.json`` on ``fit.toml``)."""
    if not (flow / "fit.json").is_file() or not (flow / "fit.toml").is_file():
        raise InputError(f"{flow}: no fit.json and fit.toml (rig_to_design.py --logs DIR's flow_N)")
    d = Design.from_json(flow / "fit.json")
    m2 = design_mode2(d, loop_plant=loop_plant(load_parameter_set(str(flow / "fit.toml"))))
    if d.mode2 is not None:
        m2 = m2.with_adaptation(**{k: v for k, v in d.mode2.parameters.items() if k != "mode"})  # type: ignore[misc]
    return m2


def replay(flow: Path, run: str) -> tuple[float, list[str]]:
    """(largest |u_v twin - FMU| in V, one line per window point of the fundamental) of ``flow/run``."""
    return window_points(fit_mode2(flow), columns(timeseries(flow / run)), "plant.shaft_speed", "plant.feedback_age")


def replay_paper(flow: Path, run: str) -> tuple[float, list[str]]:
    """:func:`replay` of a table-2 run (``rig_to_design.py --table2``): the paper's shipped mode 2, defaults."""
    return window_points(default_mode2_design(), columns(timeseries(flow / run)), "plant.shaft_speed",
                         "plant.feedback_age")


def window_points(m2: Mode2Design, r: Mapping[str, np.ndarray], speed: str,
                  age: str | None) -> tuple[float, list[str]]:
    """:func:`replay`'s figures of a run's columns ``r`` through ``m2``'s twin (the shaft speed the
    controller got from column ``speed``, the feedback age from column ``age``, else 0)."""
    ref = Mode2Reference(m2)
    lines: list[str] = []
    now = [0.0]
    ident = ref.ident[0]
    point = LoopIdentifier.point

    def logged(E, prior, e_ok, e_max, limited, fundamental, ctr, rad, x):  # type: ignore[no-untyped-def]
        x0 = complex(x[0], x[1])
        point(ident, E, prior, e_ok, e_max, limited, fundamental, ctr, rad, x)
        lines.append(f"{now[0]:7.3f} s  x {x0:.3f}  |E| {abs(complex(*E)):.3f}  limited {int(limited)}  -> x "
                     f"{complex(x[0], x[1]):.3f}  fails {ident.fails}  best {ident.best:.3f}  |E0| {abs(complex(*ident.e0)):.3f} e0k {ident.e0known}"
                     f"  kappa {complex(*ident.kap):.3f} known {int(ident.kknown)}")

    ident.point = logged  # type: ignore[method-assign]
    u_v = np.empty(r["time"].size)
    for k in range(u_v.size):
        now[0] = float(r["time"][k])
        u_v[k] = ref.tick(r["input.p_ref"][k] / MPA, r["plant.p_c"][k] / MPA, r["plant.p_o"][k] / MPA,
                          r[speed][k], r[age][k] if age is not None else 0.0)
    return float(np.max(np.abs(r["controller.u_v"][1:] - u_v[:-1]))), lines  # row k: tick k - 1's output


def afc_points(m2: Mode2Design, r: Mapping[str, np.ndarray], t0: float, t1: float) -> list[str]:
    """``--afc``'s lines of a rig run's columns ``r`` through ``m2``'s twin (the module's notes)."""
    ref = Mode2Reference(m2)
    lines: list[str] = []
    for k in range(r["time"].size):
        ref.tick(r["input.p_ref"][k] / MPA, r["plant.p_c"][k] / MPA, r["plant.p_o"][k] / MPA, r["plant.shaft_speed"][k],
                 r["plant.feedback_age"][k])
        t = float(r["time"][k])
        if t0 <= t < t1 and k % 25 == 0:
            u, v = complex(*ref.harm_u[0]), complex(*ref.afc_p[1])
            lines.append(f"{t:7.3f} s  hold_t {ref.hold_t:.3f}  hold_r {ref.hold_r:.3f}  U_1 {u:.3f}  |U_1| {abs(u):.3f}  "
                         f"per tick {int(ref.id_pt)}  headroom {-ref._afc_ex:+.3f} V (|V| {abs(v):.3f})  "
                         f"|U_2| {abs(ref.harmonic):.3f}")
    return lines


def period_points(m2: Mode2Design, r: Mapping[str, np.ndarray], speed: str, t0: float, t1: float) -> list[str]:
    """One line per whole w2 period from ``t0`` to ``t1`` (s) of the run's columns ``r`` through ``m2``'s twin
    (the shaft speed from column ``speed``, fresh feedback): ``c`` at its start, the mean over the period of
    the residual phasor the identification's windows sum (``E``, its magnitude), the share of its ticks
    whose cancellation the valve limited (the windows' ``limited`` counts them), and ``|q|`` (kPa): what a
    window at one ``c`` would measure, period by period (docs/mode2-record.md, 8, *What limits both rig-fit rows*)."""
    ref = Mode2Reference(m2)
    ticks: list[tuple[float, float, float, float, float]] = []
    window = ref._window
    now = [0.0]

    def logged(g, e, omega, rr, sg, f, q_re, q_im, qa, zh):  # type: ignore[no-untyped-def]
        if t0 <= now[0] < t1:
            ticks.append((now[0], f * q_re, -f * q_im, float(ref._limited), qa))
        window(g, e, omega, rr, sg, f, q_re, q_im, qa, zh)

    ref._window = logged  # type: ignore[method-assign]
    cs: dict[float, complex] = {}
    for k in range(r["time"].size):
        now[0] = float(r["time"][k])
        cs[now[0]] = ref.correction
        ref.tick(r["input.p_ref"][k] / MPA, r["plant.p_c"][k] / MPA, r["plant.p_o"][k] / MPA, r[speed][k], 0.0)
    lines: list[str] = []
    if not ticks:
        return lines
    a = np.array(ticks)
    Ts = float(r["time"][1] - r["time"][0])
    n = max(int(round(2.0 * np.pi / (m2.base.inputs.w2_order * abs(float(r[speed][-1])) * Ts))), 1)
    for i in range(0, a.shape[0] - n + 1, n):
        sl = a[i:i + n]
        E = complex(float(sl[:, 1].mean()), float(sl[:, 2].mean()))
        lines.append(f"{sl[0, 0]:7.3f} s  c {cs[float(sl[0, 0])]:.3f}  |E| {abs(E):.3f}  E {E:.3f}  limited "
                     f"{sl[:, 3].mean():.2f}  |q| {1e3 * sl[:, 4].mean():5.1f} kPa")
    return lines


def window_drift(m2: Mode2Design, r: Mapping[str, np.ndarray], speed: str, t0: float, t1: float) -> list[str]:
    """One line per identification window of the fundamental ending from ``t0`` to ``t1`` (s) of the run's
    columns ``r`` through ``m2``'s twin: its start, the ``c`` it measured at, its ``|E|`` (the mean of the residual
    phasor over its measuring part) and ``|E - E'|``, ``E'`` the same mean over as many ticks half the settle
    gap earlier: how far the loop's ring still moves the window (docs/mode2-record.md, 8, *Windows that see their own ring*)."""
    ref = Mode2Reference(m2)
    window = ref._window
    now = [0.0]
    ticks: list[tuple[float, complex, int, complex]] = []
    lines: list[str] = []

    def logged(g, e, omega, rr, sg, f, q_re, q_im, qa, zh):  # type: ignore[no-untyped-def]
        window(g, e, omega, rr, sg, f, q_re, q_im, qa, zh)
        n = ref.id_n
        if n == 0 and ticks and ticks[-1][2] == ref._settle_n + ref.id_len - 1 and t0 <= now[0] < t1:
            y = np.array([v for _, v, _, _ in ticks[-ref.id_len - ref._settle_n:]] + [complex(f * q_re, -f * q_im)])
            m, h = ref.id_len, ref._settle_n // 2
            E, E_early = y[-m:].mean(), y[h:h + m].mean()
            lines.append(f"{ticks[-ref._settle_n - ref.id_len + 1][0]:7.3f} s  c {ticks[-1][3]:.3f}  |E| {abs(E):.3f}  "
                         f"|E - E'| {abs(E - E_early):.3f}")
        if n == 0:
            ticks.clear()
        else:
            ticks.append((now[0], complex(f * q_re, -f * q_im), n, ref.correction))

    ref._window = logged  # type: ignore[method-assign]
    for k in range(r["time"].size):
        now[0] = float(r["time"][k])
        ref.tick(r["input.p_ref"][k] / MPA, r["plant.p_c"][k] / MPA, r["plant.p_o"][k] / MPA, r[speed][k], 0.0)
    return lines


def trial_parts(y: np.ndarray, z1: np.ndarray, z2: np.ndarray) -> str:
    """``--trial``'s split of a window's ``p_c - r`` samples ``y`` (MPa): its mean square and its parts', in kPa^2,
    by least squares on the twin's phase ``z1`` (the w2 frequency's ``exp(j theta)``) and ``z2`` (twice it)."""
    split = fit(y, [z1, z2])
    ms = [float(np.mean(v * v)) * 1e6 for v in (y, split.level, *split.harmonics, split.rest)]
    return f"mean square {ms[0]:8.2f}: mean {ms[1]:7.2f}  1x {ms[2]:7.2f}  2x {ms[3]:7.2f}  rest {ms[4]:6.2f} kPa^2"


def trial_points(m2: Mode2Design, r: Mapping[str, np.ndarray]) -> list[str]:
    """``--trial``'s lines of a rig run's columns ``r`` through ``m2``'s twin (the module's notes)."""
    ref = Mode2Reference(m2)
    window = ref._window
    now = [0.0]
    ticks: list[tuple[float, complex, complex]] = []
    lines: list[str] = []

    def logged(g, e, omega, rr, sg, f, q_re, q_im, qa, zh):  # type: ignore[no-untyped-def]
        ident = ref.ident[1]
        before, fails, u2, n = ident.e0known, ident.fails, abs(complex(*ref.harm_u[1])), ref.id_n
        window(g, e, omega, rr, sg, f, q_re, q_im, qa, zh)
        if n >= ref._settle_n:  # a measuring tick
            ticks.append((e, complex(*zh[0]), complex(*zh[1])))
        if ref.id_n == 0:
            if n == ref._settle_n + ref.id_len - 1 and ((before == 1 and fails == 0) or (ident.e0known == 1 and before != 1)):
                y, z1, z2 = (np.array(c) for c in zip(*ticks, strict=True))
                state = "p0" if before != 1 else ("off" if ident.fails else "on")
                lines.append(f"{now[0]:7.3f} s  {trial_parts(y, z1, z2)}  p0 {1e6 * ref.id_p0[1]:7.2f}  {state:3s}  "
                             f"|U_2| {u2:.3f} V  per tick {int(ref.id_pt)}")
            ticks.clear()

    ref._window = logged  # type: ignore[method-assign]
    for k in range(r["time"].size):
        now[0] = float(r["time"][k])
        ref.tick(r["input.p_ref"][k] / MPA, r["plant.p_c"][k] / MPA, r["plant.p_o"][k] / MPA, r["plant.shaft_speed"][k],
                 r["plant.feedback_age"][k])
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    p = Parser(prog="w2_replay_windows.py", description=__doc__.splitlines()[0])
    p.add_argument("flow", type=Path, help="a plant's folder of kept runs (DIR/flow_N)")
    p.add_argument("run", help="a mode-2 run of the fit's design in it (e.g. mode2_fit_speed_step)")
    p.add_argument("--paper", action="store_true", help="a table-2 run of the paper's design (mode2_paper_default)")
    p.add_argument("--afc", nargs=2, type=float, metavar=("T0", "T1"),
                   help="the AFC's U_1 and its holds every 25 ticks from T0 to T1 (s) instead")
    p.add_argument("--trial", action="store_true", help="the 2x harmonic's trial windows and their parts instead")
    try:
        a = p.parse_args(argv)
        if a.trial:
            print("\n".join(trial_points(fit_mode2(a.flow), columns(timeseries(a.flow / a.run)))))
            return 0
        if a.afc is not None:
            print("\n".join(afc_points(fit_mode2(a.flow), columns(timeseries(a.flow / a.run)), a.afc[0], a.afc[1])))
            return 0
        diff, lines = replay_paper(a.flow, a.run) if a.paper else replay(a.flow, a.run)
    except InputError as e:
        print(f"w2_replay_windows.py: {e}", file=sys.stderr)
        return 2
    print(f"{a.flow / a.run}: max |u_v twin - FMU| {diff:.1e} V; the fundamental's window points:")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
