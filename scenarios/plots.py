"""The figures of scenario runs and sweeps (matplotlib, loaded only when a figure is drawn).

A scenario run: :func:`plot_outcome` writes ``pressures.png`` (reference and pressures),
``valve.png`` (the valve voltage with its 7 V zero and 10 V limit), ``estimates.png``
(measured against estimated) and ``disturbance.png`` (in mode 2 with the spans where the guard
held mode 1, :func:`fallback_spans`, and why). Every check's window is shaded on
the figure of its signal (green passed, red failed) and numbered as in the report's
table; the bounds of value checks (``max_value``, ``mean_value``, ...) and of error checks
(about the reference) are drawn over their window.

Sweeps: :func:`plot_sweep_checks` draws each check's value against each swept
parameter (``<check name>.png``), :func:`plot_worst_case` the worst run.
"""

from __future__ import annotations

import math
import re
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pydantic import BaseModel

from smartbrake.controller.cancellation import GuardTrip
from smartbrake.errors import InputError
from smartbrake.fmu_src.plant_defaults import U_V_MAX, U_ZERO

from .checks import CheckResult, bound_dimension
from .parameters import CONTROLLER_PARAMETERS, PLANT_PARAMETERS
from .runner import Outcome
from .schema import Scenario

__all__ = ["PLOTS", "fallback_spans", "plot_outcome", "plot_sweep_checks", "plot_worst_case", "plot_file_name", "parameter_unit",
           "U_V_ZERO", "U_V_MAX"]

#: The figures of one scenario run.
PLOTS = ("pressures.png", "valve.png", "estimates.png", "disturbance.png")
#: The valve's virtual zero and its upper limit (V): the controller's output range.
U_V_ZERO = U_ZERO
_MPA = 1e-6
_RPM = 60 / (2 * math.pi)
#: Metrics whose bounds are values of the signal itself, and those about the reference.
_VALUE_METRICS = {"max_value", "min_value", "mean_value"}
_ERROR_METRICS = {"steady_state_error", "max_abs_error"}


#: Top margin of the two stacked-panel figures [in] (room for the upper panel's title only).
STACKED_TOP_MARGIN = 0.35


def _figure(width: float, height: float, *, top: float = 0.45, bottom: float = 0.5, left: float = 0.8,
            right: float = 0.2, hspace: float = 0.12) -> Any:
    """A matplotlib ``Figure`` of its own, not pyplot's: no global state (figures may be drawn in
    threads of one process), nothing to close, and PNG output through Agg whatever the backend.

    Its margins are fixed, in inches (``hspace`` as a fraction of an axes' height), instead of a
    layout engine's: that halves the time to draw a figure, and a sweep draws a dozen of them.
    """
    from matplotlib.figure import Figure, SubplotParams

    return Figure(figsize=(width, height), subplotpars=SubplotParams(
        left=left / width, right=1 - right / width, bottom=bottom / height, top=1 - top / height, hspace=hspace))


def plot_file_name(name: str, taken: set[str]) -> str:
    """A PNG file name made of a check's name (``settles after the step.png`` -> ``settles-after-the-step.png``)."""
    base = re.sub(r"[^A-Za-z0-9._-]+", "-", name).strip("-.").lower() or "check"
    candidate, n = base, 2
    while candidate in taken:
        candidate, n = f"{base}-{n}", n + 1
    taken.add(candidate)
    return f"{candidate}.png"


def _windows(ax: Any, checks: Sequence[tuple[int, CheckResult]], data: Any, scale: float) -> None:
    """Shade each check's window, number it, and draw its bounds where they are values of this axis."""
    t = data["time"]
    by_window: dict[tuple[float, float], list[tuple[int, CheckResult]]] = {}
    for number, check in checks:
        if all(math.isfinite(x) for x in check.window):
            by_window.setdefault(check.window, []).append((number, check))
    for (t0, t1), group in by_window.items():  # one label per window: "1, 2" where two checks share it
        passed = all(check.passed for _, check in group)
        color = "tab:green" if passed else "tab:red"
        ax.axvspan(t0, t1, color=color, alpha=0.08 if passed else 0.15, lw=0)
        ax.annotate(", ".join(str(n) for n, _ in group), xy=((t0 + t1) / 2, 1.0), xycoords=("data", "axes fraction"),
                    ha="center", va="bottom", fontsize=8, color=color, fontweight="bold", annotation_clip=False)
    for _, check in checks:
        t0, t1 = check.window
        if not (math.isfinite(t0) and math.isfinite(t1)):
            continue
        color = "tab:green" if check.passed else "tab:red"
        inside = (t >= t0) & (t <= t1)
        for bound in check.bound:
            if bound is None or not math.isfinite(bound):
                continue
            if check.metric in _VALUE_METRICS:
                ax.hlines(bound * scale, t0, t1, colors=color, linestyles=":", lw=1.5)
            elif check.metric in _ERROR_METRICS and "input.p_ref" in (data.dtype.names or ()) and inside.any():
                ax.plot(t[inside], (data["input.p_ref"][inside] + bound) * scale, color=color, ls=":", lw=1.5)


def _figure_of(check: CheckResult) -> str:
    if check.signal == "controller.u_v":
        return PLOTS[1]
    return PLOTS[0]


#: The legend of the spans where mode 2 held mode 1: each ``w2_fallback`` value and its name.
_TRIPS = ", ".join(f"{w.value} {w.name.lower()}" for w in GuardTrip if w)


def fallback_spans(t: np.ndarray, fallback: np.ndarray) -> list[tuple[float, float, int]]:
    """The spans ``(start s, end s, why)`` where mode 2's guard held mode 1 (``controller.w2_fallback``
    non-zero; ``why`` its value, :class:`~smartbrake.controller.cancellation.GuardTrip`): each from the
    first row of a value to the first row of the next (the run's last time for the last)."""
    why = np.nan_to_num(np.asarray(fallback, dtype=float)).astype(int)
    edges = np.flatnonzero(np.diff(why) != 0) + 1
    starts, ends = np.r_[0, edges], np.r_[edges, len(why) - 1]
    return [(float(t[a]), float(t[b]), int(why[a])) for a, b in zip(starts, ends, strict=True) if why[a] and b > a]


def plot_outcome(outcome: Outcome, folder: Path, figures: Sequence[str] = PLOTS) -> list[str]:
    """Write the figures of one run (:data:`PLOTS`, or those of them in ``figures``) into
    ``folder``; return their file names."""
    data = outcome.result.data
    names = set(data.dtype.names or ())
    t = data["time"]
    made: list[str] = []
    numbered = list(enumerate(outcome.checks, start=1))
    on = {figure: [(n, c) for n, c in numbered if _figure_of(c) == figure] for figure in PLOTS[:2]}

    def save(fig: Any, name: str) -> None:
        fig.savefig(folder / name, dpi=90)
        made.append(name)

    def line(ax: Any, column: str, scale: float = 1.0, **kwargs: Any) -> None:
        if column in names and np.any(np.isfinite(data[column])):
            ax.plot(t, data[column] * scale, **kwargs)

    def legend(ax: Any) -> None:
        if ax.lines:
            ax.legend(loc="best", fontsize=8, framealpha=0.8)

    title = outcome.scenario.name
    windows = " (check windows numbered as in the report: green passed, red failed)" if outcome.checks else ""
    if PLOTS[0] in figures:
        fig = _figure(9, 4, top=0.55)
        ax = fig.subplots()
        if outcome.scenario.inputs.p_ref is not None:
            line(ax, "input.p_ref", _MPA, color="k", ls="--", lw=1, label="p_ref")
        line(ax, "plant.p_c", _MPA, color="tab:blue", label="p_c")
        line(ax, "plant.p_o", _MPA, color="tab:orange", alpha=0.7, label="p_o")
        _windows(ax, on[PLOTS[0]], data, _MPA)
        ax.set(xlabel="time [s]", ylabel="pressure [MPa]")
        ax.set_title(f"{title}: reference and pressures{windows}", fontsize=9, pad=14)
        ax.grid(alpha=0.3)
        legend(ax)
        save(fig, PLOTS[0])

    if PLOTS[1] in figures:
        fig = _figure(9, 3.2, top=0.55)
        ax = fig.subplots()
        ax.axhspan(0, U_V_ZERO, color="0.85", alpha=0.5, lw=0)
        for level, text in ((U_V_ZERO, f"{U_V_ZERO:g} V: valve zero (dead zone below)"),
                            (U_V_MAX, f"{U_V_MAX:g} V: valve fully open")):
            ax.axhline(level, color="0.35", ls="-.", lw=1)
            ax.text(t[0] if len(t) else 0.0, level, f" {text}", va="bottom", ha="left", fontsize=7, color="0.25")
        line(ax, "controller.u_v", color="tab:purple", label="u_v (to the valve)")
        if outcome.scenario.controller.mode == 0:
            line(ax, "input.u_v_open_loop", color="k", ls="--", lw=1, label="u_v open loop")
        _windows(ax, on[PLOTS[1]], data, 1.0)
        ax.set(xlabel="time [s]", ylabel="voltage [V]", ylim=(-0.3, 11.0))
        ax.set_title(f"{title}: valve voltage", fontsize=9, pad=14)
        ax.grid(alpha=0.3)
        legend(ax)
        save(fig, PLOTS[1])

    if PLOTS[2] in figures:
        fig = _figure(9, 5.2, top=STACKED_TOP_MARGIN)
        top, bottom = fig.subplots(2, 1, sharex=True)
        line(top, "plant.p_c", _MPA, color="tab:blue", lw=2.2, alpha=0.55, label="p_c measured")
        line(top, "controller.p_c_hat", _MPA, color="navy", ls="--", lw=1.1, label="p_c estimate")
        line(top, "plant.p_o", _MPA, color="tab:orange", lw=2.2, alpha=0.55, label="p_o measured")
        line(top, "controller.p_o_hat", _MPA, color="darkred", ls=":", lw=1.4, label="p_o estimate")
        top.set(ylabel="pressure [MPa]")
        top.set_title(f"{title}: estimates (thick: measured, thin: the controller's estimate)", fontsize=9)
        line(bottom, "controller.w1_hat", color="tab:green", lw=1.0, label="w1 estimate")
        line(bottom, "controller.w1_filtered", color="k", ls="--", lw=1.2, label="w1 filtered (fed back)")
        bottom.set(xlabel="time [s]", ylabel="voltage [V]")
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
            legend(ax)
        save(fig, PLOTS[2])

    if PLOTS[3] in figures:
        fig = _figure(9, 5.2, top=STACKED_TOP_MARGIN)
        top, bottom = fig.subplots(2, 1, sharex=True)
        line(top, "plant.w2", _MPA, color="tab:brown", lw=2.0, alpha=0.6, label="w2 (plant)")
        line(top, "controller.w2_hat", _MPA, color="k", ls="--", lw=1.0, label="w2 estimate")
        if "controller.w2_fallback" in names:  # a mode-2 run: where its guard held mode 1, and why
            for i, (a, b, why) in enumerate(fallback_spans(t, data["controller.w2_fallback"])):
                top.axvspan(a, b, color="tab:red", alpha=0.12, lw=0,
                            label=f"mode 2 held mode 1 (w2_fallback: {_TRIPS})" if not i else None)
                top.text(a, 1.0, f" {why}", transform=top.get_xaxis_transform(), va="top", fontsize=7, color="tab:red")
        top.set(ylabel="pressure [MPa]")
        top.set_title(f"{title}: disturbance", fontsize=9)
        line(bottom, "input.shaft_speed", _RPM, color="tab:gray", lw=2.0, label="shaft speed (set)")
        line(bottom, "plant.shaft_speed", _RPM, color="k", ls="--", lw=1.0, label="shaft speed (measured)")
        bottom.set(xlabel="time [s]", ylabel="speed [rpm]")
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
            legend(ax)
        save(fig, PLOTS[3])
    return made


def _axis_unit(unit: str) -> tuple[float, str]:
    """A scale and a unit for an axis of values in ``unit`` (Pa shown in kPa, rad/s in rpm)."""
    return {"Pa": (1e-3, "kPa"), "rad/s": (_RPM, "rpm"), "%": (1.0, "%"), "s": (1e3, "ms"),
            "-": (1.0, ""), "": (1.0, "")}.get(unit, (1.0, unit))


def plot_sweep_checks(scenario: Scenario, rows: Sequence[Mapping[str, Any]], parameters: Sequence[str],
                      out: Path, units: Mapping[str, str] | None = None,
                      only: Sequence[int] | None = None) -> list[Path]:
    """One PNG per check of ``scenario``, named after it: its value in every run against each swept parameter.

    ``units`` gives the SI unit of each check's value (by check name) and of each parameter
    (by column); the axes show them with a readable prefix. ``only`` draws the checks of
    those indices alone (each under the name it has among all of them).
    """
    from matplotlib.ticker import MaxNLocator

    units = {**{param: parameter_unit(param) for param in parameters}, **(units or {})}
    written = []
    taken: set[str] = set()
    names = [plot_file_name(check.name, taken) for check in scenario.checks]
    for index, check in enumerate(scenario.checks):
        if only is not None and index not in only:
            continue
        columns = max(1, len(parameters))
        width = max(4.5, 3.6 * columns)
        # margins in inches, so that they hold for any number of axes
        fig = _figure(width, 3.6, left=0.75, right=0.15, bottom=0.54, top=0.43)
        axes = fig.subplots(1, columns, squeeze=False, sharey=True, gridspec_kw={"wspace": 0.08})
        unit = units.get(check.name) or _check_unit(check)
        scale, shown = _axis_unit(unit)
        values = np.array([row[check.name] for row in rows], dtype=float) * scale
        passed = np.array([row[f"{check.name} passed"] for row in rows], dtype=bool)
        for ax, param in zip(axes[0], parameters):
            pscale, punit = _axis_unit(units.get(param, ""))
            x = np.array([row[param] for row in rows], dtype=float) * pscale
            # markers of a line, not a scatter collection: the same dots, drawn in a fraction of the time
            ax.plot(x[passed], values[passed], "o", ms=3.5, color="tab:green", label="passed")
            ax.plot(x[~passed], values[~passed], "x", ms=3.7, color="tab:red", label="failed")
            for bound, text in ((check.min, "min"), (check.max, "max")):
                if bound is not None:
                    ax.axhline(bound * scale, color="k", ls="--", lw=1, label=f"bound ({text})")
            ax.set_xlabel(f"{param} [{punit}]" if punit else param, fontsize=8)
            ax.xaxis.set_major_locator(MaxNLocator(nbins=4))
            ax.tick_params(labelsize=8)
            ax.grid(alpha=0.3)
        axes[0][0].set_ylabel(f"{check.metric} of {check.column}" + (f" [{shown}]" if shown else ""), fontsize=8)
        axes[0][0].legend(fontsize=7, loc="best")
        fig.suptitle(f"{scenario.name}: {check.name} ({int(passed.sum())} of {len(passed)} runs passed)",
                     fontsize=9)
        path = out / names[index]
        fig.savefig(path, dpi=90)
        written.append(path)
    return written


def _check_unit(check: Any) -> str:
    """The SI unit of a check's value, from its metric and signal."""
    try:
        return str(bound_dimension(check.metric, check.column).si_unit)
    except (KeyError, InputError):
        return ""


def _dimension_of(annotation: Any) -> Any:
    for meta in getattr(annotation, "__metadata__", ()):
        if hasattr(meta, "si_unit"):
            return meta
    for arg in typing.get_args(annotation):
        found = _dimension_of(arg)
        if found is not None:
            return found
    return None


def parameter_unit(column: str) -> str:
    """The SI unit of a swept column (``plant.k_pc`` -> ``1/s``), from the scenario schema; "" if it has none."""
    prefix, _, name = column.partition(".")
    fmu_parameters = {"plant": PLANT_PARAMETERS, "controller": CONTROLLER_PARAMETERS}.get(prefix, {})
    if name in fmu_parameters:
        unit = str(fmu_parameters[name].dimension.si_unit)
        return "" if unit in ("1", "dimensionless") else unit
    pending: list[Any] = [Scenario]
    seen: set[Any] = set()
    while pending:
        tp = pending.pop(0)
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            if tp in seen:
                continue
            seen.add(tp)
            field = tp.model_fields.get(name)
            dimension = _dimension_of(field.annotation) if field is not None else None
            if dimension is not None:
                return str(dimension.si_unit)
            pending += [f.annotation for f in tp.model_fields.values()]
        else:
            pending += list(typing.get_args(tp))
    return "rad/s" if name == "shaft_speed" else ""


def plot_worst_case(outcome: Outcome, label: str, out: Path) -> Path:
    """``out/worst_case.png``: pressures and valve voltage of a sweep's worst run."""
    data = outcome.result.data
    fig = _figure(9, 5, top=0.6)
    top, bottom = fig.subplots(2, 1, sharex=True)
    if outcome.scenario.inputs.p_ref is not None:
        top.plot(data["time"], data["input.p_ref"] * 1e-6, "k--", lw=1, label="p_ref")
    top.plot(data["time"], data["plant.p_c"] * 1e-6, label="p_c")
    top.plot(data["time"], data["plant.p_o"] * 1e-6, alpha=0.7, label="p_o")
    top.set(ylabel="pressure [MPa]")
    top.legend(fontsize=8)
    for level in (U_V_ZERO, U_V_MAX):
        bottom.axhline(level, color="0.35", ls="-.", lw=1)
    bottom.plot(data["time"], data["controller.u_v"], color="tab:purple", label="u_v (to the valve)")
    bottom.set(xlabel="time [s]", ylabel="voltage [V]")
    bottom.legend(fontsize=8)
    top.set_title(f"{outcome.scenario.name}: {label}: {outcome.verdict}", fontsize=9, wrap=True)
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    path = out / "worst_case.png"
    fig.savefig(path, dpi=90)
    return path
