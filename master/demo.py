"""``smartbrake demo``: the showcase. Build the FMUs, run the paper's experiments and HIL, write the reports.

1. Build ``HydraulicBrake.fmu`` and ``BrakeController.fmu`` into ``build/fmu``.
2. Plot the plant's valve steps in Model Exchange (CVode) and Co-Simulation.
3. Run every shipped scenario (``scenarios/*.toml``) with ``smartbrake run``: the paper's
   open-loop steps, tracking at 0, 200 and 400 rpm, the speed ramp, the emergency stop,
   the rig-fit plant against the paper's controller, and the HIL scenarios against the
   built-in rig emulator over a cross-process CAN bus (a rig fault among them must end in
   the safe state). Reports land in ``out/demo/scenarios``, with an index page and JUnit
   XML. The rig runs in lock-step there, so that the verdicts do not depend on how well
   this machine keeps time.
4. Run the controller against the emulated rig in real time (``smartbrake hil``) and print
   its jitter and health figures; plot and logs in ``out/demo/hil``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from smartbrake.fmu_src.build import build


def valve_steps(fmu: Path, out: Path) -> Path:
    """Simulate valve steps 7 -> 8, 9, 10 V in Model Exchange (CVode) and Co-Simulation."""
    import fmpy
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, fmi_type, solver in ((axes[0], "ModelExchange", "CVode"), (axes[1], "CoSimulation", None)):
        for volts in (8.0, 9.0, 10.0):
            signal = np.array([(0.0, 7.0, 0.0), (0.1, 7.0, 0.0), (0.1, volts, 0.0), (1.0, volts, 0.0)],
                              dtype=[("time", float), ("u_v", float), ("shaft_speed", float)])
            extra = {"solver": solver} if solver else {}
            r = fmpy.simulate_fmu(str(fmu), fmi_type=fmi_type, stop_time=1.0, output_interval=1e-3,
                                  input=signal, output=["p_c", "p_o"], **extra)
            line, = ax.plot(r["time"], r["p_c"] * 1e-6, label=f"p_c, {volts:g} V")
            ax.plot(r["time"], r["p_o"] * 1e-6, "--", color=line.get_color(), label=f"p_o, {volts:g} V")
            print(f"{fmi_type:<14} {volts:4.1f} V: p_c(1 s) = {r['p_c'][-1] * 1e-6:.4f} MPa", file=sys.stderr)
        ax.set_title(f"{fmi_type}" + (f" ({solver})" if solver else " (internal RK4)"))
        ax.set_xlabel("time [s]")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("pressure [MPa]")
    axes[1].legend(fontsize=8)
    fig.suptitle("HydraulicBrake: valve steps 7 V -> 8, 9, 10 V at t = 0.1 s")
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    png = out / "valve_steps.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def main(argv: list[str] | None = None) -> int:
    """Run the showcase; the exit code is ``smartbrake run``'s (0: every check passed)."""
    import time

    import smartbrake.scenarios
    from smartbrake.scenarios.cli import run_main

    parser = argparse.ArgumentParser(prog="smartbrake demo", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-o", "--output", type=Path, default=Path("out/demo"), help="where the plots and reports go")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    fmu_dir = Path("build/fmu")
    for identifier in ("HydraulicBrake", "BrakeController"):
        built = build(identifier, fmu_dir)
        print(f"built {built.path}", file=sys.stderr)
    png = valve_steps(fmu_dir / "HydraulicBrake.fmu", args.output)
    print(f"plot: {png}")
    scenarios = Path(smartbrake.scenarios.__file__).parent
    reports = args.output / "scenarios"
    code = run_main([str(scenarios), "-o", str(reports), "--fmu-dir", str(fmu_dir),
                     "--junit", str(reports / "junit.xml"), "--lockstep"])
    from smartbrake.hil.cli import hil_main

    print("real-time HIL against the emulated rig (timing figures of this machine):")
    hil_code = hil_main(["-o", str(args.output / "hil"), "--plant-fmu", str(fmu_dir / "HydraulicBrake.fmu"),
                         "--controller-fmu", str(fmu_dir / "BrakeController.fmu")])
    print(f"showcase done in {time.perf_counter() - started:.0f} s; open {reports / 'index.html'}")
    return code or hil_code
