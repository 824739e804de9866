"""What a w2 run's residual is made of, window by window: the mean level against the w2 harmonics.

The residual the goals measure is p_c's peak to peak about its least-squares line
(``scenarios.metrics.peak_to_peak``): a mean level that settles along a curve counts in it as well
as the disturbance's harmonics. Per sliding window (0.3 s every 0.25 s by default, the convergence
windows' length) of a run's ``timeseries.csv`` (``smartbrake run``'s, e.g. the runs that
``rig_to_design.py --logs DIR`` keeps under ``DIR/flow_N/mode2_fit/``) this prints

- ``p-p``: that residual;
- ``mean p-p``: the peak to peak, about its line, of the mean level, p_c averaged over one w2 period
  (a moving mean that removes every harmonic of the shaft frequency exactly);
- ``mean - ref``: the mean level's offset from the reference over the window;
- ``1x``, ``2x``: the amplitudes at the w2 frequency (the run's last shaft speed times ``--order``)
  and twice it, least squares together with a line;
- ``rest p-p``: the peak to peak of what the line and both harmonics leave (sensor noise, other
  frequencies, a changing amplitude);
- ``guard``: the controller's ``w2_fallback`` at the window's end (why mode 2's guard holds mode 1,
  ``controller.cancellation.GuardTrip``; 0: it does not), where the run records it;
- with ``--against RUN``, ``apart``: the largest ``|p_c - p_c of RUN|`` in the window, RUN another run of the
  same scenario on the same ticks (mode 1's: whether mode 2, its guard fallen back, runs on mode 1's trajectory);
- with ``--less``, ``p-p less 1x``, ``less 2x``, ``less both``: the window's p-p (about its line, as ``p-p``) of
  p_c less the least-squares 1x, the 2x, and both: what the residual would be without that part, to set beside a
  settling bound (``w2_cancellation.settling_time``'s 2x the final p-p; peak to peak does not add up by parts).

    .venv/bin/python benchmarks/w2_residual_parts.py out/r2d/flow_20/mode2_fit
    .venv/bin/python benchmarks/w2_residual_parts.py out/r2d/flow_20/mode1_fit/mode1-fit/timeseries.csv --window 1
    .venv/bin/python benchmarks/w2_residual_parts.py out/r2d/flow_13/mode2_paper_default --window 1 --step 1 \
        --against out/r2d/flow_13/mode1_paper
    .venv/bin/python benchmarks/w2_residual_parts.py out/r2d/flow_9/mode2_fit_speed_step --step 0.05 --less

Exit code 0; 2 for bad arguments (one line).
"""

from __future__ import annotations

import csv
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smartbrake.arguments import Parser
from smartbrake.errors import InputError
from smartbrake.scenarios import metrics

#: The columns read, as the recorder names them (the last where the run has it).
TIME, P_C, P_REF, SPEED = "time [s]", "plant.p_c [Pa]", "input.p_ref [Pa]", "input.shaft_speed [rad/s]"
FALLBACK = "controller.w2_fallback [1]"


@dataclass(frozen=True)
class Parts:
    """One window's residual and its parts (Pa; see the module's notes)."""

    start: float
    end: float
    peak_to_peak: float
    mean_peak_to_peak: float
    mean_offset: float
    first: float
    second: float
    rest: float
    guard: float = float("nan")  # w2_fallback at the window's end (NaN: not recorded)
    apart: float = float("nan")  # max |p_c - the other run's| (NaN: no other run)
    less_first: float = float("nan")  # p-p of p_c less the fitted 1x
    less_second: float = float("nan")  # p-p of p_c less the fitted 2x
    less_both: float = float("nan")  # p-p of p_c less both


@dataclass(frozen=True)
class Fit:
    """``y`` by least squares on a constant, trend columns and each harmonic's phasor (:func:`fit`), per sample."""

    level: np.ndarray  # the constant and the trend
    harmonics: list[np.ndarray]  # each harmonic's part
    amplitudes: list[float]  # ... its amplitude
    rest: np.ndarray  # what they leave


def fit(y: np.ndarray, phasors: Sequence[np.ndarray], trend: Sequence[np.ndarray] = ()) -> Fit:
    """``y`` by least squares on a constant, the ``trend`` columns and the real and imaginary parts of each of
    ``phasors`` (``exp(j k theta)`` on the samples of ``y``: the k-th harmonic of the phase ``theta``)."""
    x = np.column_stack([np.ones(y.size), *trend, *(f(z) for z in phasors for f in (np.real, np.imag))])
    beta = np.linalg.lstsq(x, y, rcond=None)[0]
    h = 1 + len(trend)  # the first harmonic's column
    cols = [[h + 2 * k, h + 2 * k + 1] for k in range(len(phasors))]
    return Fit(x[:, :h] @ beta[:h], [x[:, c] @ beta[c] for c in cols], [float(np.hypot(*beta[c])) for c in cols],
               y - x @ beta)


def timeseries(path: Path) -> Path:
    """A run's ``timeseries.csv``: ``path`` itself, or the one file in the run folder ``path`` (or in its one
    subfolder, as ``smartbrake run -o`` leaves it)."""
    if path.is_file():
        return path
    found = sorted(path.glob("timeseries.csv")) or sorted(path.glob("*/timeseries.csv"))
    if len(found) != 1:
        raise InputError(f"{path}: no single timeseries.csv in it" if path.is_dir() else f"{path}: no such file")
    return found[0]


def read(path: Path) -> dict[str, np.ndarray]:
    """The columns :data:`TIME`, :data:`P_C`, :data:`P_REF` and :data:`SPEED` of a ``timeseries.csv``, and
    :data:`FALLBACK` where it has it."""
    with path.open() as f:
        header = next(csv.reader(f), [])
    missing = [c for c in (TIME, P_C, P_REF, SPEED) if c not in header]
    if missing:
        raise InputError(f"{path}: no column {missing[0]!r}")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {c: data[:, header.index(c)] for c in (TIME, P_C, P_REF, SPEED, FALLBACK) if c in header}


def parts(t: np.ndarray, p_c: np.ndarray, p_ref: np.ndarray, omega: float, window: float = 0.3,
          step: float = 0.25, guard: np.ndarray | None = None, other: np.ndarray | None = None) -> list[Parts]:
    """:class:`Parts` of every window of ``window`` s ending at ``window``, ``window + step``, ... up to
    the end, for the w2 frequency ``omega`` (rad/s, > 0) on uniformly sampled ``t``; with the run's
    ``w2_fallback`` samples ``guard`` and another run's p_c on the same ticks ``other``, those columns too."""
    n = max(1, int(round(2 * np.pi / omega / float(np.median(np.diff(t))))))  # samples in one w2 period
    level = np.convolve(p_c, np.ones(n) / n, mode="valid")  # centred on the period's middle
    t_level = t[n - 1:] - (t[n - 1] - t[0]) / 2
    out = []
    for end in np.arange(t[0] + window, t[-1] + 1e-9, step):
        m = metrics.window_mask(t, end - window, end)
        tm, pm = t[m], p_c[m]
        split = fit(pm, [np.cos(k * omega * tm) + 1j * np.sin(k * omega * tm) for k in (1, 2)], [tm - tm.mean()])
        h1, h2 = split.harmonics
        lm = metrics.window_mask(t_level, end - window, end)
        mean_pp = metrics.peak_to_peak(t_level[lm], level[lm]) if lm.sum() > 1 else float("nan")
        out.append(Parts(float(end - window), float(end), metrics.peak_to_peak(tm, pm), mean_pp,
                         float(np.mean(pm - p_ref[m])), split.amplitudes[0], split.amplitudes[1], float(np.ptp(split.rest)),
                         float("nan") if guard is None else float(guard[m][-1]),
                         float("nan") if other is None else float(np.max(np.abs(pm - other[m]))),
                         metrics.peak_to_peak(tm, pm - h1), metrics.peak_to_peak(tm, pm - h2),
                         metrics.peak_to_peak(tm, pm - h1 - h2)))
    return out


def report(rows: Sequence[Parts], source: Path, omega: float, less: bool = False) -> str:
    """The table of ``rows`` (kPa); ``less``: with the ``--less`` columns."""
    extra = f" {'less 1x':>8} {'less 2x':>8} {'less both':>9}" if less else ""
    lines = [f"{source}: w2 at {omega:.2f} rad/s; kPa per window",
             f"{'window (s)':>11} {'p-p':>8} {'mean p-p':>8} {'mean - ref':>10} {'1x':>7} {'2x':>7} {'rest p-p':>8} "
             f"{'guard':>5} {'apart':>8}" + extra]
    lines += [f"{r.start:5.2f}-{r.end:<5.2f} {r.peak_to_peak / 1e3:8.2f} {r.mean_peak_to_peak / 1e3:8.2f} "
              f"{r.mean_offset / 1e3:10.2f} {r.first / 1e3:7.2f} {r.second / 1e3:7.2f} {r.rest / 1e3:8.2f} "
              f"{r.guard:5.0f} {r.apart / 1e3:8.3f}"
              + (f" {r.less_first / 1e3:8.2f} {r.less_second / 1e3:8.2f} {r.less_both / 1e3:9.2f}" if less else "")
              for r in rows]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = Parser(prog="w2_residual_parts.py", description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, help="a run's timeseries.csv, or its run folder")
    p.add_argument("--window", type=float, default=0.3, help="window length (s, default 0.3)")
    p.add_argument("--step", type=float, default=0.25, help="from one window's end to the next's (s, default 0.25)")
    p.add_argument("--order", type=float, default=1.0, help="w2's order: its frequency over the shaft's (default 1)")
    p.add_argument("--against", type=Path, default=None, metavar="RUN",
                   help="another run of the same ticks (its timeseries.csv or run folder): the largest |p_c difference| per window")
    p.add_argument("--less", action="store_true", help="also each window's p-p less the 1x, the 2x and both")
    try:
        a = p.parse_args(argv)
        if not (a.window > 0 and a.step > 0 and a.order > 0):
            raise InputError("--window, --step and --order must be > 0")
        path = timeseries(a.run)
        data = read(path)
        omega = a.order * abs(float(data[SPEED][-1]))
        if omega <= 0 or data[TIME].size < 2 or data[TIME][-1] - data[TIME][0] < a.window:
            raise InputError(f"{path}: the run must end at a shaft speed above 0 and last at least --window")
        other = None
        if a.against is not None:
            second = read(timeseries(a.against))
            if second[TIME].shape != data[TIME].shape or np.any(second[TIME] != data[TIME]):
                raise InputError(f"--against {a.against}: not the same ticks as {path}")
            other = second[P_C]
    except InputError as e:
        print(f"w2_residual_parts.py: {e}", file=sys.stderr)
        return 2
    print(report(parts(data[TIME], data[P_C], data[P_REF], omega, a.window, a.step, data.get(FALLBACK), other), path, omega,
                 a.less))
    return 0


if __name__ == "__main__":
    sys.exit(main())
