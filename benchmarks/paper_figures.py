"""Regenerate the paper's simulated figures as PNG files, with their metrics printed beside them.

    .venv/bin/python benchmarks/paper_figures.py [-o out/paper]

- Figs. 7-8: open-loop valve steps of 8, 9 and 10 V, without w2 and with w2 at 200 and 400 rpm;
- Fig. 9: the estimated w1 and w2 at 10 V and 400 rpm (controller in open loop, estimator running);
- Figs. 12-13: closed-loop tracking of a reference staircase at 0 and 400 rpm.

Metrics: tracking RMS error, overshoot, 2 % settling time and steady-state error per stair
step, and the residual p_c oscillation peak to peak. Everything runs through the project's
master on the two FMUs, exactly as a user's run would.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from smartbrake.arguments import Parser
from smartbrake.errors import InputError
from smartbrake.fmu_src.build import build
from smartbrake.fmu_src.plant_defaults import K_DC, U_ZERO
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot, plant_fmu_slot
from smartbrake.master.recorder import Result
from smartbrake.scenarios import metrics

MPA = 1e6
RPM = 2 * math.pi / 60
STAIRS = ((0.0, 0.0), (0.5, 0.2), (1.5, 0.4), (2.5, 0.6), (3.5, 0.8), (4.5, 0.4))  # (time s, MPa)
STAIR_END = 5.5


def staircase(t: np.ndarray) -> np.ndarray:
    """The reference staircase of Figs. 12-13, in Pa."""
    out = np.zeros_like(t)
    for t0, value in STAIRS:
        out[t >= t0] = value * MPA
    return out


def run(plant: Path, controller: Path, duration: float, *, mode: int, p_ref=None, u_v=None,
        rpm: float = 0.0, plant_parameters: dict | None = None) -> Result:
    loop = closed_loop(plant_fmu_slot(plant), controller_fmu_slot(controller), 1e-3)
    signals = {
        "p_ref": p_ref if p_ref is not None else (lambda t: 0 * t),
        "shaft_speed": lambda t: np.full_like(t, rpm * RPM),
        "u_v_open_loop": u_v if u_v is not None else (lambda t: 7 + 0 * t),
    }
    return loop.run(duration, signals, {"plant": plant_parameters or {}, "controller": {"mode": mode}})


def open_loop_figures(plant: Path, controller: Path, out: Path) -> None:
    fig, axes = plt.subplots(1, 3, figsize=(14, 4), sharey=True)
    print("Figs. 7-8: open-loop valve steps at t = 0.1 s")
    print(f"  {'speed':>8} {'u_v':>5} {'p_c final':>10} {'p_o overshoot':>14} {'p_c p-p (after 1 s)':>20}")
    for ax, rpm in zip(axes, (0.0, 200.0, 400.0)):
        for volts in (8.0, 9.0, 10.0):
            r = run(plant, controller, 3.0, mode=0, rpm=rpm,
                    u_v=lambda t, v=volts: np.where(t >= 0.1, v, U_ZERO),
                    plant_parameters={"w2_amplitude": 1.5e5 if rpm else 0.0})
            t, p_c, p_o = r["time"], r["plant.p_c"] / MPA, r["plant.p_o"] / MPA
            final = float(np.mean(p_c[t > 2.0]))
            over = metrics.overshoot(p_o[t < 1.0], 0.0, K_DC / MPA * (volts - U_ZERO))
            late = t >= 1.0
            ptp = metrics.peak_to_peak(t[late], p_c[late])
            print(f"  {rpm:6.0f} rpm {volts:4.0f} V {final:8.3f} MPa {over:11.4f} MPa {ptp:17.3f} MPa")
            line, = ax.plot(t, p_c, label=f"p_c {volts:g} V")
            ax.plot(t, p_o, ":", color=line.get_color(), label=f"p_o {volts:g} V")
        ax.set_title(f"open-loop steps, {rpm:g} rpm" + (", w2 = 0.15 MPa" if rpm else ", no w2"))
        ax.set_xlabel("time [s]")
        ax.set_xlim(0, 1.5)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("pressure [MPa]")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "fig07_08_open_loop_steps.png", dpi=110)
    plt.close(fig)
    print("  The model has no p_o overshoot (the paper's is about 0.04 MPa on the rig): it is a"
          " deliberate first-order simplification; the rig-fit parameter set adds it.")


def estimate_figure(plant: Path, controller: Path, out: Path) -> None:
    r = run(plant, controller, 3.0, mode=0, rpm=400.0, u_v=lambda t: np.where(t >= 0.1, 10.0, U_ZERO),
            plant_parameters={"w2_amplitude": 1.5e5, "w1": 0.3})
    t = r["time"]
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    axes[0].plot(t, r["plant.p_c"] / MPA, label="p_c")
    axes[0].plot(t, r["controller.p_c_hat"] / MPA, "--", label="p_c estimate")
    axes[0].set_ylabel("MPa")
    axes[1].plot(t, r["controller.w1_hat"], label="w1 estimate")
    axes[1].axhline(0.3, color="k", lw=0.8, ls=":", label="true w1 = 0.3 V")
    axes[1].set_ylabel("V")
    axes[2].plot(t, r["plant.w2"] / MPA, label="true w2")
    axes[2].plot(t, r["controller.w2_hat"] / MPA, "--", label="w2 estimate")
    axes[2].set_ylabel("MPa")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.legend(fontsize=8, loc="lower right")
        ax.grid(alpha=0.3)
    fig.suptitle("Fig. 9: estimated disturbances at 10 V and 400 rpm (open loop)")
    fig.tight_layout()
    fig.savefig(out / "fig09_estimates.png", dpi=110)
    plt.close(fig)
    late = t >= 1.0
    w1_err = float(np.max(np.abs(r["controller.w1_hat"][late] - 0.3)))
    w2_err = float(np.max(np.abs(r["controller.w2_hat"][late] - r["plant.w2"][late]))) / MPA
    print("Fig. 9: estimates at 10 V, 400 rpm, w1 = 0.3 V, w2 = 0.15 MPa")
    print(f"  max |w1_hat - w1| after 1 s = {w1_err:.4f} V;  max |w2_hat - w2| = {w2_err:.4f} MPa")


def tracking_figure(plant: Path, controller: Path, out: Path, rpm: float, number: int) -> None:
    r = run(plant, controller, STAIR_END, mode=1, rpm=rpm, p_ref=staircase,
            plant_parameters={"w2_amplitude": 1.5e5 if rpm else 0.0, "w1": 0.2})
    t, p_c, ref = r["time"], r["plant.p_c"] / MPA, r["input.p_ref"] / MPA
    print(f"Fig. {number}: closed-loop staircase at {rpm:g} rpm (plant w1 = 0.2 V unknown to the controller)")
    print(f"  tracking RMS error {metrics.rms_error(t, p_c, ref):.4f} MPa over the whole run")
    print(f"  {'step':>12} {'overshoot':>10} {'settling 2 %':>13} {'ss error':>10} {'p-p residual':>13}")
    edges = [s[0] for s in STAIRS[1:]] + [STAIR_END]
    for (t0, value), (_, prev), t1 in zip(STAIRS[1:], STAIRS[:-1], edges[1:]):
        w = (t >= t0) & (t <= t1)
        tail = (t >= t1 - 0.4) & (t <= t1)
        over = metrics.overshoot(p_c[w], prev, value)
        settle = metrics.settling_time(t[w], p_c[w], t0, prev, value)
        sse = metrics.steady_state_error(t[tail], p_c[tail], ref[tail])
        ptp = metrics.peak_to_peak(t[tail], p_c[tail])
        print(f"  {prev:.1f}->{value:.1f} MPa {over:9.4f} {settle:11.3f} s"
              f" {sse:9.4f} {ptp:12.4f} MPa")
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    axes[0].plot(t, ref, "k--", label="reference")
    axes[0].plot(t, p_c, label="p_c")
    axes[0].plot(t, r["plant.p_o"] / MPA, alpha=0.6, label="p_o")
    axes[0].set_ylabel("MPa")
    axes[1].plot(t, r["controller.u_v"], label="u_v")
    axes[1].set_ylabel("V")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Fig. {number}: controller performance at {rpm:g} rpm")
    fig.tight_layout()
    fig.savefig(out / f"fig{number}_tracking_{rpm:g}rpm.png", dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="paper_figures.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-o", "--output", type=Path, default=Path("out/paper"))
    try:
        args = parser.parse_args(argv)
    except InputError as e:
        print(f"paper_figures.py: {e}", file=sys.stderr)
        return 2
    args.output.mkdir(parents=True, exist_ok=True)
    plant = build("HydraulicBrake", Path("build/fmu")).path
    controller = build("BrakeController", Path("build/fmu")).path
    open_loop_figures(plant, controller, args.output)
    estimate_figure(plant, controller, args.output)
    tracking_figure(plant, controller, args.output, 0.0, 12)
    tracking_figure(plant, controller, args.output, 400.0, 13)
    print(f"figures in {args.output}/", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
