"""``smartbrake identify LOG -o FIT.toml``: a plant parameter set from a logged run.

Usage::

    smartbrake identify LOG -o FIT.toml [--plot FIT.png | --no-plots] [--plant-fmu PLANT.fmu] [--dbc RIG.dbc]

``LOG`` is a run's ``timeseries.csv`` (or ``timeseries.mf4`` with asammdf) holding the
valve command, the shaft speed, p_o and p_c (:mod:`smartbrake.hil.identify_log`), or a rig
run's CAN log ``can.blf`` decoded through ``--dbc`` (:mod:`smartbrake.hil.identify_blf`); a run of
``scenarios/identify_excitation.toml`` makes every parameter identifiable. ``FIT.toml`` is
a parameter-set file: ``[plant] parameter_set = "FIT.toml"`` in a scenario and
``smartbrake design --plant FIT.toml`` take it. It holds the FMU's parameters (SI, the unit
beside each), and an ``[identify]`` table with the 95 % confidence intervals, the residual
RMS, the Ljung-Box whiteness test and the parameters the log could not identify (one
warning line each on stderr). The plot (default ``FIT.png``; none with ``--no-plots``, as
``run`` and ``simulate`` take it) shows measured and fitted p_o and p_c with the residual. Bad
input: one line on stderr (``smartbrake identify: ...``, as every verb's), exit code 2. So is a fit
whose residual is not finite (the plant FMU did not follow the log): ``FIT.toml`` is not written, the
fit is kept to look at as ``FIT.failed.toml`` (its first line says why) with its plot
``FIT.failed.png``; an earlier fit's ``FIT.toml`` stays, and the line says it is an earlier
fit's. A good fit removes an earlier failed fit's files: what is on disk is the last fit.

A real-time log is fitted on its commands' real send times, each held to the next
(:mod:`smartbrake.hil.identify_time`; one FMU run of a 13-s excitation log costs about
0.07-0.12 s there, against 0.03-0.06 s on a lock-step log's rows: the figures of
:mod:`smartbrake.hil.identify`). That takes the rig to have applied each command when it
was sent and held it: what the excitation's checks "commands held within the rig's
watchdog" and "loop delay within 5 periods" say of a run. A residual well above the noise
says the log is not that.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from smartbrake.arguments import Parser
from smartbrake.errors import InputError
from smartbrake.hil.identify import NOT_FMU, REPORTED, Fit, identify
from smartbrake.hil.identify_align import SAMPLED
from smartbrake.hil.identify_log import read_log

PROG = "smartbrake identify"


def _number(value: float) -> str:
    return repr(float(value))


def fit_toml(fit: Fit) -> str:
    """The parameter-set file of a fit (TOML text)."""
    log = fit.log
    lines = [
        f"# Plant parameters identified by `smartbrake identify` from {log.source}",
        f"# ({len(log.t)} samples, {log.duration:g} s): output error in p_c and p_o on the plant FMU.",
        "# Apply with [plant] parameter_set = \"<this file>\"; the [identify] table is information only.",
        f'description = "identified from {Path(log.source).name}: residual RMS p_c {fit.rms["p_c"] / 1e3:.3g} kPa, '
        f'p_o {fit.rms["p_o"] / 1e3:.3g} kPa"',
        f"valve_order = {fit.valve_order}",
        "dead_time_asymmetric = true",
    ]
    for name, value in fit.parameter_set().items():
        if name in REPORTED:
            note = " (not identified: held)" if name in fit.unidentified else ""
            lines.append(f"{name} = {_number(value)}  # {REPORTED[name]}{note}")
    lines += ["", "[identify]", f"source = {_quoted(log.source)}", f"samples = {len(log.t)}",
              f"fmu_runs = {fit.fmu_runs}"]
    for signal in ("p_c", "p_o"):
        q, p = fit.ljung_box[signal]
        lines.append(f"residual_rms_{signal} = {_number(fit.rms[signal])}  # Pa")
        lines.append(f"noise_{signal} = {_number(fit.noise[signal])}  # Pa, estimated from the log")
        lines.append(f"ljung_box_{signal} = {{ q = {_number(q)}, p_value = {_number(p)}, lags = 20 }}")
    for name in NOT_FMU:
        lines.append(f"{name} = {_number(fit.values[name])}  # {REPORTED[name]}")
    lines.append("unidentified = [" + ", ".join(_quoted(n) for n in fit.unidentified) + "]")
    lines += ["", "[identify.ci95]  # 95 % confidence intervals, SI"]
    for name in REPORTED:
        if name not in fit.unidentified:
            lo, hi = fit.ci95[name]
            lines.append(f"{name} = [{_number(lo)}, {_number(hi)}]")
    lines += ["", "[identify.why]  # the parameters the log cannot identify"]
    lines += [f"{name} = {_quoted(reason)}" for name, reason in fit.unidentified.items()]
    return "\n".join(lines) + "\n"


def _quoted(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def plot_fit(fit: Fit, path: Path) -> Path:
    """Measured and fitted p_o and p_c over the log, with the residuals (PNG)."""
    import matplotlib  # heavy, optional for the fit itself

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log = fit.log
    n = len(fit.p_c_fit)
    t = log.t[:n]
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True, layout="constrained")
    fig.suptitle(f"smartbrake identify: {Path(log.source).name}, measured and fitted", fontsize=10)
    for ax, signal, measured, fitted in ((axes[0], "p_c", log.p_c[:n], fit.p_c_fit),
                                         (axes[1], "p_o", log.p_o[:n], fit.p_o_fit)):
        ax.plot(t, measured * 1e-6, lw=0.8, label=f"{signal} measured")
        ax.plot(t, fitted * 1e-6, lw=0.8, ls="--", label=f"{signal} fitted")
        ax.set_ylabel(f"{signal} [MPa]")
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    for signal, measured, fitted in (("p_c", log.p_c[:n], fit.p_c_fit), ("p_o", log.p_o[:n], fit.p_o_fit)):
        axes[2].plot(t, (measured - fitted) * 1e-3, lw=0.5,
                     label=f"{signal} residual (RMS {fit.rms[signal] / 1e3:.2f} kPa)")
    axes[2].set_ylabel("residual [kPa]")
    axes[2].set_xlabel("time [s]")
    axes[2].legend(loc="upper right", fontsize=8)
    axes[2].grid(alpha=0.3)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def summary(fit: Fit) -> list[str]:
    """One line per identified parameter: value and 95 % interval, in display units."""
    display = {"Pa/V": (1e-6, "MPa/V"), "Pa": (1e-6, "MPa"), "s": (1e3, "ms")}
    out = []
    for name, unit in REPORTED.items():
        if name in fit.unidentified:
            continue
        scale, shown = display.get(unit, (1.0, unit))
        lo, hi = fit.ci95[name]
        out.append(f"  {name:30s} {fit.values[name] * scale:12.6g} {shown:6s} "
                   f"(95 %: {lo * scale:.6g} .. {hi * scale:.6g})")
    return out


def identify_main(argv: list[str]) -> int:
    """Run ``smartbrake identify``; 0 on success. Bad input raises InputError (one line and exit 2 through
    the dispatcher, as every verb's)."""
    p = Parser(prog=PROG, description="Fit the plant's parameters to a logged run and write a parameter-set file.")
    p.add_argument("log", type=Path, metavar="LOG",
                   help="the run's timeseries.csv (or timeseries.mf4), or a rig run's can.blf (with --dbc)")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="FIT.toml", help="parameter-set file to write")
    p.add_argument("--plot", type=Path, default=None, metavar="PNG",
                   help="the fit plot (default: the output's name with .png)")
    p.add_argument("--no-plots", action="store_true", help="write the parameter-set file only (as run --no-plots)")
    p.add_argument("--plant-fmu", type=Path, default=None, metavar="FMU",
                   help="the plant FMU to fit, as simulate's and hil's (default: HydraulicBrake from the FMU cache)")
    p.add_argument("--dbc", type=Path, default=None, metavar="DBC",
                   help="the CAN database that decodes a BLF log (the shipped rig's: hil/brake_rig.dbc); "
                        "the master's period is its ValveCommand GenMsgCycleTime")
    p.add_argument("--sampled", choices=tuple(SAMPLED), default=None,
                   help="when the rig samples the pressures it answers a command with, in a real-time log: "
                        "on-arrival (the default: as the command arrives, before it acts; the emulator's "
                        "--answer command) or after-period (one period after it took effect; the emulator's "
                        "--answer schedule). A lock-step log is after-period; a wrong statement moves the "
                        "fitted dead times by one period")
    ns = p.parse_args(argv)
    if ns.output.suffix.lower() != ".toml":
        raise InputError(f"-o/--output: {ns.output} must end in .toml (a parameter-set file)")
    if ns.plot is not None and ns.no_plots:
        raise InputError(f"--plot {ns.plot}: give a plot file or --no-plots, not both")
    log = read_log(ns.log, ns.dbc, ns.sampled)
    held = ("each command held one period" if log.sent is None else
            f"each command held from its send time to the next ({log.sent[-1]:g} s of real time)")
    print(f"{PROG}: {len(log.t)} samples, {log.duration:g} s from {log.source}; {held}", file=sys.stderr)
    fit = identify(log, ns.plant_fmu, progress=lambda text: print(text, file=sys.stderr, flush=True))
    for name, reason in fit.unidentified.items():
        print(f"{PROG}: warning: {name} not identifiable: {reason}", file=sys.stderr)
    problem = not_finite(fit)
    good = [ns.output] if ns.no_plots else [ns.output, ns.plot or ns.output.with_suffix(".png")]
    failed = [failed_path(path) for path in good]
    target = good if problem is None else failed
    target[0].parent.mkdir(parents=True, exist_ok=True)  # an OSError names the path (the dispatcher)
    header = "" if problem is None else f"# NOT A FIT, kept to look at: {problem}\n"
    target[0].write_text(header + fit_toml(fit), encoding="utf-8")
    if not ns.no_plots:
        plot_fit(fit, target[1])
    if problem is not None:  # an earlier good fit stays, and the line says it is one
        earlier = [path for path in good if path.exists()]
        kept = (f" ({' and '.join(map(str, earlier))} there {'is' if len(earlier) == 1 else 'are'} an earlier "
                "fit's)" if earlier else "")
        raise InputError(f"{ns.log}: {problem}; {ns.output} not written{kept}, the failed fit is in "
                         f"{' and '.join(map(str, target))}")
    stale = [path for path in failed if path.exists()]  # an earlier failed fit's: this one replaces it
    for path in stale:
        path.unlink()
    whiteness = ", ".join(f"{s} p = {fit.ljung_box[s][1]:.2f}" for s in ("p_c", "p_o"))
    print("\n".join(summary(fit)))
    print(f"wrote {' and '.join(map(str, target))}: residual RMS p_c {fit.rms['p_c'] / 1e3:.3g} kPa, "
          f"p_o {fit.rms['p_o'] / 1e3:.3g} kPa (noise {fit.noise['p_c'] / 1e3:.3g} kPa); "
          f"Ljung-Box whiteness {whiteness}; {fit.fmu_runs} FMU runs"
          + (f"; removed an earlier failed fit's {' and '.join(map(str, stale))}" if stale else ""))
    return 0


def not_finite(fit: Fit) -> str | None:
    """What is wrong with a fit whose residual is not a number (the plant FMU did not follow the log), or None."""
    bad = [f"{s} {fit.rms[s]:g} Pa" for s in ("p_c", "p_o") if not np.isfinite(fit.rms[s])]
    return None if not bad else f"the fit's residual RMS is not finite ({', '.join(bad)}): the plant FMU did not follow the log"


def failed_path(output: Path) -> Path:
    """Where a fit that is not one is kept: beside ``FIT.toml`` as ``FIT.failed.toml``, which no scenario names."""
    return output.with_name(f"{output.stem}.failed{output.suffix}")
