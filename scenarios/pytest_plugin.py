"""pytest plugin: scenario files are collected as tests (``pytest scenarios/``).

Which files: a ``*.toml`` file is a scenario when it has a ``[[checks]]`` table
(:func:`~smartbrake.scenarios.files.is_scenario_file`), so ``pyproject.toml`` and other
TOML files are never collected. pytest collects files in the directories (and files) it
is given; the project's ``testpaths`` is ``tests/``, so a plain ``pytest`` runs no
scenario file unless asked to.

What is collected: one test item per check, named after the check
(``scenarios/emergency_stop.toml::no pressure spike``), plus ``safe stop`` for a scenario
that expects one. The scenario runs once, when its first item runs; a check fails with
its metric, the value and the bound; a run that failed (an FMU refusing a value, a rig
not answering) fails every item with the error. A file with problems is one failing item
that lists them (``FILE:LINE: key: message``). A scenario on a rig with a real bus is
skipped unless ``--smartbrake-real-rig`` is given.

Options: ``--smartbrake-fmu-dir DIR`` (use the FMUs in DIR where present; default: the
FMU cache, built there once per source), ``--smartbrake-report DIR`` (also write
each scenario's report there, and an index page), ``--smartbrake-target rig`` (run
simulation scenarios against the rig emulator).

This module is the ``pytest11`` entry point, loaded by every pytest run in an environment
with smartbrake installed: it imports nothing but :mod:`.files`. The items are
:mod:`.pytest_items`, imported when a scenario file is collected.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from .files import FMU_DIR_HELP, fmu_folder, is_scenario_file


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("smartbrake", "smartbrake scenario files")
    group.addoption("--smartbrake-fmu-dir", type=fmu_folder, default=None, help=FMU_DIR_HELP)
    group.addoption("--smartbrake-report", type=Path, default=None,
                    help="write each scenario's report (CSV, plots, HTML) and an index page here")
    group.addoption("--smartbrake-target", choices=("sim", "rig"), default="sim",
                    help="rig: run simulation scenarios against the rig emulator (lock-step)")
    group.addoption("--smartbrake-real-rig", action="store_true", default=False,
                    help="also run scenarios that need a real rig on a CAN bus")
    group.addoption("--smartbrake-lockstep", action="store_true", default=False,
                    help="run the built-in rig emulator in lock-step also where a scenario asks for real "
                         "time (deterministic on a machine with unreliable timing)")


def pytest_collect_file(file_path: Path, parent: pytest.Collector) -> pytest.Collector | None:
    if file_path.suffix == ".toml" and is_scenario_file(file_path):
        # The one function-local import of the package's own code (tests/test_import_direction.py
        # allows it): the items pull in the runner, the master and the rig, which a pytest run
        # without scenario files must not pay for.
        from . import pytest_items

        return pytest_items.ScenarioFile.from_parent(parent, path=file_path)
    return None


def pytest_sessionfinish(session: pytest.Session) -> None:
    state = getattr(session.config, "_smartbrake_scenarios", None)
    if state is not None:
        state.finish()


