"""``smartbrake demo``: the showcase. Build the FMUs, run the paper's experiments and HIL, write the reports.

1. Take every FMU from the FMU cache (built there once).
2. Compare emergency stops after a grid loss on the NREL 5-MW reference turbine with full,
   soft and smart braking (``smartbrake compare``): the plot and the table in ``out/demo/compare``.
3. Plot the plant's valve steps in Model Exchange (CVode) and Co-Simulation.
4. Run every shipped scenario (``scenarios/*.toml``) with ``smartbrake run``: the paper's
   open-loop steps, tracking at 0, 200 and 400 rpm, the speed ramp, the emergency stop,
   the rig-fit plant against the paper's controller, and the HIL scenarios against the
   built-in rig emulator over a cross-process CAN bus (a rig fault among them must end in
   the safe state). Reports land in ``out/demo/scenarios``, with an index page and JUnit
   XML. The rig runs in lock-step there, so that the verdicts do not depend on how well
   this machine keeps time.
5. Run the controller against the emulated rig in real time (``smartbrake hil``) and print
   its jitter and health figures; plot and logs in ``out/demo/hil``.
6. Write ``out/demo/index.html``, which links all of the above.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import fmpy
import numpy as np

import smartbrake.scenarios
from smartbrake.arguments import Parser
from smartbrake.fmu_src import fmu_cache
from smartbrake.fmu_src.plant_defaults import U_ZERO
from smartbrake.hil.cli import hil_main
from smartbrake.tempdirs import TempFolder
from smartbrake.scenarios.cli import run_main
from smartbrake.scenarios.compare import main as compare_main
from smartbrake.scenarios.report import write_links_page


def valve_steps(fmu: Path, out: Path) -> Path:
    """Simulate valve steps 7 -> 8, 9, 10 V in Model Exchange (CVode) and Co-Simulation."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    unzipped = TempFolder("demo")  # fmpy would unpack the FMU for every run, and leave it on an error
    fmpy.extract(str(fmu), str(unzipped.path))
    for ax, fmi_type, solver in ((axes[0], "ModelExchange", "CVode"), (axes[1], "CoSimulation", None)):
        for volts in (8.0, 9.0, 10.0):
            signal = np.array([(0.0, U_ZERO, 0.0), (0.1, U_ZERO, 0.0), (0.1, volts, 0.0), (1.0, volts, 0.0)],
                              dtype=[("time", float), ("u_v", float), ("shaft_speed", float)])
            extra = {"solver": solver} if solver else {}
            r = fmpy.simulate_fmu(str(unzipped.path), fmi_type=fmi_type, stop_time=1.0, output_interval=1e-3,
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
    unzipped.remove()
    return png


def main(argv: list[str] | None = None) -> int:
    """Run the showcase; 0 when every scenario check, the HIL run and the comparison's goals passed."""
    parser = Parser(prog="smartbrake demo", description=__doc__,
                    formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-o", "--output", type=Path, default=Path("out/demo"), help="where the plots and reports go")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    fmus = fmu_cache.fmus()
    for path in fmus.values():
        print(f"FMU: {path}", file=sys.stderr)
    print("emergency stops after a grid loss, NREL 5-MW: full, soft and smart braking")
    compare_code = compare_main(["--set", "nrel-5mw", "-o", str(args.output / "compare")])
    png = valve_steps(fmus[fmu_cache.PLANT], args.output)
    print(f"plot: {png}")
    scenarios = Path(smartbrake.scenarios.__file__).parent
    reports = args.output / "scenarios"
    code = run_main([str(scenarios), "-o", str(reports), "--fmu-dir", str(fmus[fmu_cache.PLANT].parent),
                     "--junit", str(reports / "junit.xml"), "--lockstep"])
    print("real-time HIL against the emulated rig (timing figures of this machine):")
    hil_code = hil_main(["-o", str(args.output / "hil"), "--plant-fmu", str(fmus[fmu_cache.PLANT]),
                         "--controller-fmu", str(fmus[fmu_cache.CONTROLLER]),
                         # the timing figures of a shared VM, not a verdict: bounds far above its
                         # stalls (~100 ms, longer under load), so neither the fail-safe defaults (10
                         # periods of data age, 5 of loop delay, 10 ms watchdog) nor a stall decide
                         # the showcase's exit code
                         "--max-feedback-age", "2", "--max-loop-delay", "2", "--watchdog", "2"])
    hil = args.output / "hil"
    index = write_links_page(args.output / "index.html", "smartbrake showcase",
                             "Everything the showcase wrote, in the order it ran.", [
        ("emergency stops", args.output / "compare" / "comparison_nrel-5mw.png",
         "full, soft and smart braking after a grid loss on the NREL 5-MW reference turbine"),
        ("comparison table", args.output / "compare" / "comparison.txt", "their figures, one line per brake"),
        ("valve steps", png, "the plant's valve steps 7 V -> 8, 9, 10 V in Model Exchange and Co-Simulation"),
        ("scenario runs", reports / "index.html", "every shipped scenario: verdicts, checks, plots, data"),
        ("JUnit XML", reports / "junit.xml", "the scenario checks as test cases"),
        ("HIL run", hil / "hil.png", "the controller against the emulated rig in real time: pressures, valve, timing"),
        ("HIL health", hil / "health.json", "jitter, lateness, overruns, E2E counts and the rig's state"),
        ("HIL data", hil / "run.csv", "every recorded column of the HIL run"),
        ("CAN log", hil / "can.blf", "the HIL run's CAN traffic (BLF)"),
    ])
    print(f"showcase done in {time.perf_counter() - started:.0f} s; open {index}")
    return code or hil_code or compare_code
