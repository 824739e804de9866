"""``smartbrake run`` and ``smartbrake sweep`` (``validate`` is :mod:`.validate_cli`).

Exit codes (every verb): 0 every check passes, 1 a check fails, 2 bad input or an error,
130 interrupted (SIGINT or SIGTERM: the rig is commanded to its safe state, the scenario's
summary says ``interrupted``, later scenarios do not run). A bad scenario file prints each
problem on its own line, ``FILE:LINE: key: message``, on stderr, and nothing is run or written.
"""

from __future__ import annotations

import sys
from pathlib import Path

from smartbrake.arguments import Parser, WholeNumber
from smartbrake.hil.stop_signals import terminate_as_interrupt

from .files import FMU_DIR_HELP, fmu_folder, scenario_files
from .report import (CAN_LOG_NAME, CSV_NAME, MF4_HELP, describe_check, folder_name, require_mf4, write_index,
                     write_junit, write_running_summary, write_scenario_report)
from .runner import CONTROLLER_MODEL, PLANT_MODEL, Runner
from .sweep import SweepInterrupted, run_sweep
from .validate_cli import EXIT_ERROR, EXIT_FAIL, EXIT_PASS, load_all, report_problems

#: Exit code of a run that SIGINT or SIGTERM ended.
EXIT_INTERRUPTED = 130

__all__ = ["run_main", "sweep_main", "fmu_files"]


def fmu_files(fmu_dir: Path | None) -> dict[str, Path]:
    """Prebuilt FMUs found in ``fmu_dir``."""
    if fmu_dir is None:
        return {}
    return {m: fmu_dir / f"{m}.fmu" for m in (PLANT_MODEL, CONTROLLER_MODEL) if (fmu_dir / f"{m}.fmu").is_file()}


def run_main(argv: list[str]) -> int:
    """``smartbrake run SCENARIO... [-o DIR] [--target sim|rig] [--real-time] [--junit FILE] [--mf4]``."""
    parser = Parser(
        prog="smartbrake run",
        description="Run scenario files and write a report per scenario and an index page. "
        "The FMUs come from --fmu-dir, or from the FMU cache (built there once per source). "
        "A scenario's [sweep] table is ignored here (see smartbrake sweep).",
    )
    parser.add_argument("scenarios", nargs="+", help="scenario files, or directories of them")
    parser.add_argument("-o", "--output", type=Path, default=Path("out/runs"), help="report folder (default out/runs)")
    parser.add_argument("--target", choices=("sim", "rig"), default="sim",
                        help="sim: as written; rig: the plant runs in the built-in rig emulator behind a CAN bus "
                        "(lock-step unless --real-time)")
    parser.add_argument("--real-time", action="store_true",
                        help="pace every run on the built-in rig emulator in real time (default: lock-step, "
                        "unless the scenario says real_time = true)")
    parser.add_argument("--lockstep", action="store_true",
                        help="run the built-in rig emulator in lock-step, also where a scenario asks for real time")
    parser.add_argument("--junit", type=Path, help="also write JUnit XML (a test case per check) to this file")
    parser.add_argument("--fmu-dir", type=fmu_folder, help=FMU_DIR_HELP)
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--mf4", action="store_true", help=MF4_HELP)
    args = parser.parse_args(argv)
    if args.mf4:
        require_mf4()

    scenarios, problems = load_all(scenario_files(args.scenarios))
    if problems:
        report_problems(problems)
        return EXIT_ERROR
    out: Path = args.output
    runner = Runner(fmus=fmu_files(args.fmu_dir), target=args.target, real_time=args.real_time, lockstep=args.lockstep,
                    progress=True)
    reports, taken = [], {"fmu"}
    for path, scenario in scenarios:
        folder = out / folder_name(scenario.name, taken)
        write_running_summary(scenario, path, folder)
        with terminate_as_interrupt():  # SIGTERM ends the run like Ctrl-C: safe state, then the report
            outcome = runner.run(scenario, path, can_log=folder / CAN_LOG_NAME, stream=folder / CSV_NAME)
        report = write_scenario_report(outcome, folder, plots=not args.no_plots, mf4=args.mf4)
        reports.append(report)
        passed = sum(c.passed for c in outcome.checks)
        print(f"{outcome.verdict.upper():5} {scenario.name} ({passed}/{len(outcome.checks)} checks, "
              f"{outcome.elapsed:.2f} s): {report.html}")
        if outcome.timing != "simulation":
            print(f"      timing: {outcome.timing_text()}")
        if outcome.error:
            print(f"      error: {outcome.error}")
        for line in outcome.notes:
            print(f"      note: {line}")
        for line in outcome.fmu_log:
            print(f"      fmu: {line}")
        for check in outcome.failed:
            print(f"      failed: {describe_check(check)}")
        if outcome.interrupted:
            break
    index = write_index(reports, out)
    if args.junit:
        write_junit([r.outcome for r in reports], args.junit)
    print(f"index: {index}")
    verdicts = {r.outcome.verdict for r in reports}
    if "interrupted" in verdicts:
        return EXIT_INTERRUPTED
    if "error" in verdicts:
        return EXIT_ERROR
    return EXIT_FAIL if "fail" in verdicts else EXIT_PASS


def sweep_main(argv: list[str]) -> int:
    """``smartbrake sweep SCENARIO [--scheduler ADDRESS] [--workers N] [-o DIR] [--reports] [--mf4]``."""
    parser = Parser(
        prog="smartbrake sweep",
        description="Run a scenario's [sweep] on Dask: a local pool of worker processes by default (Dask's "
        "process scheduler), or an existing cluster with --scheduler. Writes results.parquet, results.csv, "
        "summary plots and the worst case's report.",
    )
    parser.add_argument("scenario", help="a scenario file with a [sweep] table, or a folder that holds exactly one")
    parser.add_argument("--scheduler", help="address of a running Dask scheduler, e.g. tcp://10.0.0.5:8786")
    parser.add_argument("--workers", type=WholeNumber("a number of workers", 1), default=None,
                        help="local worker processes (default: CPU count)")
    parser.add_argument("-o", "--output", type=Path, default=None, help="output folder (default out/sweeps/<name>)")
    parser.add_argument("--fmu-dir", type=fmu_folder, help=FMU_DIR_HELP)
    parser.add_argument("--reports", action="store_true",
                        help="also write every run's report (data and summary) into DIR/runs/run_<index>; "
                             "by default only the worst case's")
    parser.add_argument("--mf4", action="store_true", help=MF4_HELP)
    args = parser.parse_args(argv)
    if args.mf4:
        require_mf4()
    if args.scheduler and args.workers is not None:
        print("smartbrake sweep: give --scheduler or --workers, not both", file=sys.stderr)
        return EXIT_ERROR
    loaded, problems = load_all(scenario_files([args.scenario]))
    if problems:
        report_problems(problems)
        return EXIT_ERROR
    sweeps = [(path, scenario) for path, scenario in loaded if scenario.sweep is not None]
    if len(sweeps) != 1:
        print(_not_one_sweep(args.scenario, [path for path, _ in sweeps]), file=sys.stderr)
        return EXIT_ERROR
    source, scenario = sweeps[0]

    out: Path = args.output or Path("out/sweeps") / folder_name(scenario.name, set())
    try:
        table = run_sweep(scenario, out, source=source, scheduler=args.scheduler, workers=args.workers,
                          fmus=fmu_files(args.fmu_dir), progress=True, reports=args.reports, mf4=args.mf4)
    except SweepInterrupted as stop:
        print(stop.table.describe(), file=sys.stderr)
        return 130
    print(table.describe())
    return EXIT_FAIL if table.failed else EXIT_PASS


def _not_one_sweep(given: str, sweeps: list[Path]) -> str:
    """Why ``given`` (a file or a folder, as typed) is not one sweep scenario, in one line."""
    if not Path(given).is_dir():
        return f"{given}: the scenario has no [sweep] table"
    if not sweeps:
        return f"{given}: no scenario in the folder has a [sweep] table"
    return (f"{given}: {len(sweeps)} scenarios in the folder have a [sweep] table "
            f"({', '.join(p.name for p in sweeps)}); give one of them")
