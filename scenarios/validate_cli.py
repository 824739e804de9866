"""``smartbrake validate``, and what the scenario verbs share: exit codes and problem lists.

Kept apart from :mod:`.cli` (``run`` and ``sweep``, which import the runner, the master
and the rig) so that checking a file loads only the schema.

Exit codes (every scenario verb): 0 every check passes (or the files are valid), 1 a
check fails, 2 bad input or an error. A bad scenario file prints each problem on its own
line, ``FILE:LINE: key: message``, on stderr, and nothing is run or written.
"""

from __future__ import annotations

import sys
from pathlib import Path

from smartbrake.arguments import Parser
from smartbrake.errors import Problem

from .files import scenario_files
from .load import validate_file
from .schema import Scenario

__all__ = ["validate_main", "load_all", "report_problems", "EXIT_PASS", "EXIT_FAIL", "EXIT_ERROR"]

EXIT_PASS, EXIT_FAIL, EXIT_ERROR = 0, 1, 2


def load_all(paths: list[Path]) -> tuple[list[tuple[Path, Scenario]], list[Problem]]:
    """Validate each file once: the valid scenarios, parsed, and every problem of the others."""
    scenarios: list[tuple[Path, Scenario]] = []
    problems: list[Problem] = []
    for path in paths:
        scenario, found = validate_file(path)
        problems += found
        if scenario is not None:
            scenarios.append((path, scenario))
    return scenarios, problems


def report_problems(problems: list[Problem]) -> None:
    """Print each problem on its own line on stderr."""
    for problem in problems:
        print(problem, file=sys.stderr)


def validate_main(argv: list[str]) -> int:
    """``smartbrake validate SCENARIO...``: check scenario files (or directories of them) without running."""
    parser = Parser(prog="smartbrake validate", description="Check scenario files without running them.")
    parser.add_argument("scenarios", nargs="+", help="scenario files, or directories of them")
    args = parser.parse_args(argv)
    scenarios, problems = load_all(scenario_files(args.scenarios))
    report_problems(problems)
    for path, _ in scenarios:
        print(f"{path}: ok")
    return EXIT_ERROR if problems else EXIT_PASS
