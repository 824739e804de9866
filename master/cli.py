"""``smartbrake simulate``: run the closed loop (controller FMU + plant FMU) once.

Writes ``result.csv`` (every signal and output per communication point, header
``name [unit]``) and ``result.png`` (reference and pressures, valve voltage, estimates)
into the output folder and prints where they are. ``--plant``, ``--design`` and
``--mode2-design`` set the plant's and the controller's parameters as ``smartbrake export``'s
do (a scenario's ``[plant] parameter_set`` and ``[controller] design`` and ``mode2_design``:
:func:`~smartbrake.master.export.plant_parameters`, :func:`~smartbrake.master.export.controller_design`). A run that fails part-way still writes
the rows recorded before the failure, then reports the failure in one line (exit 2).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from smartbrake.arguments import Parser
from smartbrake.errors import RunAborted
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot, plant_fmu_slot
from smartbrake.master.export import (CONNECTIONS, CONTROLLER, MPA, PLANT, REFERENCE_HELP, SIGNAL_FEEDS, assignments,
                                      common_options, controller_design, fmu_paths, parse_reference, plant_parameters,
                                      typed_value)
from smartbrake.master.fmu_slot import FMUSlot
from smartbrake.master.master import to_ns
from smartbrake.master.recorder import Result
from smartbrake.master.slot import ParameterValue
from smartbrake.units import format_quantity


def staircase(steps: list[tuple[float, float]], time: np.ndarray) -> np.ndarray:
    """The staircase in Pa at ``time`` (s): each value holds from its time (to the ns) on."""
    t_ns = np.rint(time * 1e9).astype(np.int64)
    starts = np.array([to_ns(t) for t, _ in steps], dtype=np.int64)
    values = np.array([v for _, v in steps])
    return values[np.searchsorted(starts, t_ns, side="right") - 1]


def _parameters(slot: FMUSlot, values: dict[str, ParameterValue | str]) -> dict[str, ParameterValue]:
    """The start values of ``slot``; the loop's connections and the signals it feeds every step refuse theirs."""
    return {name: typed_value(slot.fmu, slot.name, name, value, (*CONNECTIONS, *SIGNAL_FEEDS))
            for name, value in values.items()}


def plot(result: Result, png: Path, title: str) -> Path:
    """Reference, p_c and p_o; u_v; the controller's estimates, over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = result["time"]
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    ax = axes[0]
    ax.plot(t, result["input.p_ref"] / MPA, "k--", label="p_ref")
    ax.plot(t, result["plant.p_c"] / MPA, label="p_c")
    ax.plot(t, result["plant.p_o"] / MPA, label="p_o", alpha=0.8)
    ax.set_ylabel("pressure [MPa]")
    ax.legend(loc="lower right", fontsize=8)
    ax = axes[1]
    ax.plot(t, result["controller.u_v"], label="u_v")
    ax.set_ylabel("valve [V]")
    ax.legend(loc="lower right", fontsize=8)
    ax = axes[2]
    ax.plot(t, result["controller.p_c_hat"] / MPA, label="p_c_hat [MPa]")
    ax.plot(t, result["controller.w2_hat"] / MPA, label="w2_hat [MPa]")
    ax.plot(t, result["plant.w2"] / MPA, ":", label="w2 (plant) [MPa]")
    ax.plot(t, result["controller.w1_hat"], label="w1_hat [V]", alpha=0.7)
    ax.plot(t, result["controller.w1_filtered"], label="w1_filtered [V]")
    ax.set_ylabel("estimates")
    ax.set_xlabel("time [s]")
    ax.legend(loc="lower right", fontsize=8, ncol=2)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=100)
    plt.close(fig)
    return png


def simulate_main(argv: list[str] | None = None) -> int:
    """``smartbrake simulate``: one closed-loop run; writes result.csv and result.png."""
    parser = Parser(prog="smartbrake simulate", description=__doc__.split("\n\n")[0])
    parser.add_argument("-o", "--output", type=Path, default=Path("out/simulate"), help="output folder (default out/simulate)")
    parser.add_argument("--p-ref", default="0.5 MPa", help=REFERENCE_HELP + " (default 0.5 MPa)")
    parser.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default="gauss-seidel",
                        help="gauss-seidel (default) or jacobi (a connected value arrives one step late)")
    parser.add_argument("--no-plots", action="store_true", help="write result.csv only (as run --no-plots)")
    common_options(parser)
    args = parser.parse_args(argv)
    params = assignments(args.set, args.mode)
    params[PLANT] = plant_parameters(params, args.plant)
    plant_fmu, controller_fmu = fmu_paths(args)
    plant = plant_fmu_slot(plant_fmu)
    controller = controller_fmu_slot(controller_fmu)
    params[CONTROLLER], notes = controller_design(params, controller.fmu, args.design, args.mode2_design)
    parameters = {"plant": _parameters(plant, params[PLANT]),
                  "controller": _parameters(controller, params[CONTROLLER])}
    for line in notes:
        print(f"note: {line}", file=sys.stderr)
    steps = parse_reference(args.p_ref, parameters["plant"])
    master = closed_loop(plant, controller, args.step, args.algorithm)
    signals = {"p_ref": lambda t: staircase(steps, t), "shaft_speed": lambda t: np.full(t.shape, args.shaft_speed),
               "u_v_open_loop": lambda t: np.full(t.shape, args.u_v_open_loop)}
    csv = args.output / "result.csv"
    try:
        result = master.run(args.duration, signals, parameters)
    except RunAborted as exc:
        exc.result.to_csv(csv)
        print(f"partial result: {csv}", file=sys.stderr)
        raise
    result.to_csv(csv)
    print(f"result: {csv}")
    if not args.no_plots:
        title = (f"closed loop, {args.algorithm}, step {args.step * 1e3:g} ms, "
                 f"{format_quantity(args.shaft_speed, 'rad/s')}, mode {parameters['controller'].get('mode', 'default')}")
        print(f"plot: {plot(result, args.output / 'result.png', title)}")
    p_c = result["plant.p_c"]
    tail = p_c[-max(1, len(p_c) // 10):]
    print(f"p_c over the last tenth: mean {np.mean(tail) / MPA:.4f} MPa, peak-to-peak {np.ptp(tail) / MPA:.4f} MPa "
          f"(p_ref at the end {result['input.p_ref'][-1] / MPA:g} MPa)", file=sys.stderr)
    return 0
