"""``smartbrake validate``, ``smartbrake run`` and ``smartbrake sweep``.

Exit codes (every verb): 0 every check passes (or the files are valid), 1 a check fails,
2 bad input or an error. A bad scenario file prints each problem on its own line,
``FILE:LINE: key: message``, on stderr, and nothing is run or written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .load import Problem, load_scenario, scenario_files, validate

__all__ = ["validate_main", "run_main", "sweep_main", "EXIT_PASS", "EXIT_FAIL", "EXIT_ERROR"]

EXIT_PASS, EXIT_FAIL, EXIT_ERROR = 0, 1, 2


def _problems(paths: list[Path]) -> list[Problem]:
    return [problem for path in paths for problem in validate(path)]


def _report_problems(problems: list[Problem]) -> None:
    for problem in problems:
        print(problem, file=sys.stderr)


def validate_main(argv: list[str]) -> int:
    """``smartbrake validate SCENARIO...``: check scenario files (or directories of them) without running."""
    parser = argparse.ArgumentParser(prog="smartbrake validate", description="Check scenario files without running them.")
    parser.add_argument("scenarios", nargs="+", help="scenario files, or directories of them")
    args = parser.parse_args(argv)
    paths = scenario_files(args.scenarios)
    problems = _problems(paths)
    _report_problems(problems)
    bad = {problem.file for problem in problems}
    for path in paths:
        if str(path) not in bad:
            print(f"{path}: ok")
    return EXIT_ERROR if problems else EXIT_PASS


def _fmus(fmu_dir: Path | None) -> dict[str, Path]:
    """Prebuilt FMUs found in ``fmu_dir``."""
    if fmu_dir is None:
        return {}
    from .runner import CONTROLLER_MODEL, PLANT_MODEL

    return {m: fmu_dir / f"{m}.fmu" for m in (PLANT_MODEL, CONTROLLER_MODEL) if (fmu_dir / f"{m}.fmu").is_file()}


def run_main(argv: list[str]) -> int:
    """``smartbrake run SCENARIO... [-o DIR] [--target sim|rig] [--real-time] [--junit FILE]``."""
    parser = argparse.ArgumentParser(
        prog="smartbrake run",
        description="Run scenario files and write a report per scenario and an index page. "
        "The FMUs are built once per invocation into DIR/fmu (or taken from --fmu-dir). "
        "A scenario's [sweep] table is ignored here (see smartbrake sweep).",
    )
    parser.add_argument("scenarios", nargs="+", help="scenario files, or directories of them")
    parser.add_argument("-o", "--output", type=Path, default=Path("out/runs"), help="report folder (default out/runs)")
    parser.add_argument("--target", choices=("sim", "rig"), default="sim",
                        help="sim: as written; rig: the plant runs in the built-in rig emulator behind a CAN bus "
                        "(lock-step unless --real-time)")
    parser.add_argument("--real-time", action="store_true", help="with --target rig: pace the loop in real time")
    parser.add_argument("--lockstep", action="store_true",
                        help="run the built-in rig emulator in lock-step, also where a scenario asks for real time")
    parser.add_argument("--junit", type=Path, help="also write JUnit XML (a test case per check) to this file")
    parser.add_argument("--fmu-dir", type=Path, help="use the FMUs in this folder where present (default: build them)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    args = parser.parse_args(argv)

    paths = scenario_files(args.scenarios)
    problems = _problems(paths)
    if problems:
        _report_problems(problems)
        return EXIT_ERROR
    if not paths:
        print("smartbrake run: no scenario files (a scenario is a *.toml file with a [[checks]] table)", file=sys.stderr)
        return EXIT_ERROR
    scenarios = [(path, load_scenario(path)) for path in paths]

    from .report import CAN_LOG_NAME, describe_check, folder_name, write_index, write_junit, write_scenario_report
    from .runner import Runner

    out: Path = args.output
    runner = Runner(out / "fmu", fmus=_fmus(args.fmu_dir), target=args.target, real_time=args.real_time, lockstep=args.lockstep,
                    progress=True)
    reports, taken = [], {"fmu"}
    for path, scenario in scenarios:
        folder = out / folder_name(scenario.name, taken)
        folder.mkdir(parents=True, exist_ok=True)
        outcome = runner.run(scenario, path, can_log=folder / CAN_LOG_NAME)
        report = write_scenario_report(outcome, folder, plots=not args.no_plots)
        reports.append(report)
        passed = sum(c.passed for c in outcome.checks)
        print(f"{outcome.verdict.upper():5} {scenario.name} ({passed}/{len(outcome.checks)} checks, "
              f"{outcome.elapsed:.2f} s): {report.html}")
        if outcome.error:
            print(f"      error: {outcome.error}")
        for check in outcome.failed:
            print(f"      failed: {describe_check(check)}")
    index = write_index(reports, out)
    if args.junit:
        write_junit([r.outcome for r in reports], args.junit)
    print(f"index: {index}")
    verdicts = {r.outcome.verdict for r in reports}
    if "error" in verdicts:
        return EXIT_ERROR
    return EXIT_FAIL if "fail" in verdicts else EXIT_PASS


def sweep_main(argv: list[str]) -> int:
    """``smartbrake sweep SCENARIO [--scheduler ADDRESS] [--workers N] [-o DIR]``."""
    parser = argparse.ArgumentParser(
        prog="smartbrake sweep",
        description="Run a scenario's [sweep] on Dask: a local cluster of worker processes on the loopback "
        "interface by default, or an existing cluster with --scheduler. Writes results.parquet, results.csv "
        "and summary plots.",
    )
    parser.add_argument("scenario", type=Path, help="a scenario file with a [sweep] table")
    parser.add_argument("--scheduler", help="address of a running Dask scheduler, e.g. tcp://10.0.0.5:8786")
    parser.add_argument("--workers", type=int, default=None, help="local worker processes (default: CPU count)")
    parser.add_argument("-o", "--output", type=Path, default=None, help="output folder (default out/sweeps/<name>)")
    parser.add_argument("--fmu-dir", type=Path, help="use the FMUs in this folder where present (default: build them)")
    args = parser.parse_args(argv)
    if args.workers is not None and args.workers < 1:
        print("smartbrake sweep: --workers must be at least 1", file=sys.stderr)
        return EXIT_ERROR
    if args.scheduler and args.workers is not None:
        print("smartbrake sweep: give --scheduler or --workers, not both", file=sys.stderr)
        return EXIT_ERROR
    problems = _problems(scenario_files([args.scenario]))
    if problems:
        _report_problems(problems)
        return EXIT_ERROR
    scenario = load_scenario(args.scenario)
    if scenario.sweep is None:
        print(f"{args.scenario}: the scenario has no [sweep] table", file=sys.stderr)
        return EXIT_ERROR

    from .report import folder_name
    from .sweep import run_sweep

    out: Path = args.output or Path("out/sweeps") / folder_name(scenario.name, set())
    table = run_sweep(scenario, out, source=args.scenario, scheduler=args.scheduler, workers=args.workers,
                      fmus=_fmus(args.fmu_dir), progress=True)
    print(table.describe())
    return EXIT_FAIL if table.failed else EXIT_PASS
