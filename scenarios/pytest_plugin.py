"""pytest plugin: scenario files are collected as tests (``pytest scenarios/``).

Which files: a ``*.toml`` file is a scenario when it has a ``[[checks]]`` table
(:func:`~smartbrake.scenarios.load.is_scenario_file`), so ``pyproject.toml`` and other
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

Options: ``--smartbrake-fmu-dir DIR`` (use the FMUs in DIR where present; default: build
them once per session into a temporary folder), ``--smartbrake-report DIR`` (also write
each scenario's report there, and an index page), ``--smartbrake-target rig`` (run
simulation scenarios against the rig emulator).
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from .load import is_scenario_file, load_scenario, validate

__all__ = ["ScenarioFile", "CheckItem", "ProblemItem", "ScenarioCheckFailed"]


class ScenarioCheckFailed(Exception):
    """A check of a scenario failed, or the scenario could not run."""


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("smartbrake", "smartbrake scenario files")
    group.addoption("--smartbrake-fmu-dir", type=Path, default=None,
                    help="use the FMUs in this folder where present (default: build them once per session)")
    group.addoption("--smartbrake-report", type=Path, default=None,
                    help="write each scenario's report (CSV, MF4, plots, HTML) and an index page here")
    group.addoption("--smartbrake-target", choices=("sim", "rig"), default="sim",
                    help="rig: run simulation scenarios against the rig emulator (lock-step)")
    group.addoption("--smartbrake-real-rig", action="store_true", default=False,
                    help="also run scenarios that need a real rig on a CAN bus")
    group.addoption("--smartbrake-lockstep", action="store_true", default=False,
                    help="run the built-in rig emulator in lock-step also where a scenario asks for real "
                         "time (deterministic on a machine with unreliable timing)")


def pytest_collect_file(file_path: Path, parent: pytest.Collector) -> pytest.Collector | None:
    if file_path.suffix == ".toml" and is_scenario_file(file_path):
        return ScenarioFile.from_parent(parent, path=file_path)
    return None


class _Session:
    """What the scenario files of one pytest session share: the runner (FMUs built once) and the reports."""

    def __init__(self, config: pytest.Config) -> None:
        from .cli import _fmus
        from .runner import Runner

        fmu_dir: Path | None = config.getoption("--smartbrake-fmu-dir")
        self.report_dir: Path | None = config.getoption("--smartbrake-report")
        build_dir = (self.report_dir / "fmu") if self.report_dir else Path(tempfile.mkdtemp(prefix="smartbrake-fmu-"))
        self.runner = Runner(build_dir, fmus=_fmus(fmu_dir), target=config.getoption("--smartbrake-target"),
                             lockstep=config.getoption("--smartbrake-lockstep"))
        self.reports: list[Any] = []
        self.taken: set[str] = {"fmu"}

    @classmethod
    def of(cls, config: pytest.Config) -> _Session:
        session = getattr(config, "_smartbrake_scenarios", None)
        if session is None:
            session = cls(config)
            config._smartbrake_scenarios = session  # type: ignore[attr-defined]
        return session


def pytest_sessionfinish(session: pytest.Session) -> None:
    state = getattr(session.config, "_smartbrake_scenarios", None)
    if state is not None and state.report_dir is not None and state.reports:
        from .report import write_index

        write_index(state.reports, state.report_dir)


class ScenarioFile(pytest.File):
    """A scenario file: one item per check."""

    _outcome: Any = None

    def collect(self) -> Iterator[pytest.Item]:
        problems = validate(self.path)
        if problems:
            yield ProblemItem.from_parent(self, name="validate", problems=[str(p) for p in problems])
            return
        scenario = load_scenario(self.path)
        self.scenario = scenario
        names = [check.name for check in scenario.checks] + (["safe stop"] if scenario.expect_safe_stop else [])
        for name in names:
            yield CheckItem.from_parent(self, name=name)

    def outcome(self) -> Any:
        """Run the scenario once (on the first item that asks)."""
        if self._outcome is None:
            from .report import CAN_LOG_NAME, folder_name, write_scenario_report

            state = _Session.of(self.config)
            folder = state.report_dir / folder_name(self.scenario.name, state.taken) if state.report_dir else None
            if folder is not None:
                folder.mkdir(parents=True, exist_ok=True)
            self._outcome = state.runner.run(self.scenario, self.path,
                                             can_log=folder / CAN_LOG_NAME if folder is not None else None)
            if folder is not None:
                state.reports.append(write_scenario_report(self._outcome, folder))
        return self._outcome


class CheckItem(pytest.Item):
    """One check of a scenario."""

    def runtest(self) -> None:
        from .report import describe_check
        from .schema import RigPlant

        parent: ScenarioFile = self.parent  # type: ignore[assignment]
        plant = parent.scenario.plant
        if isinstance(plant, RigPlant) and plant.bus is not None and not self.config.getoption("--smartbrake-real-rig"):
            pytest.skip("needs a real rig on a CAN bus (--smartbrake-real-rig)")
        outcome = parent.outcome()
        if outcome.error:
            raise ScenarioCheckFailed(f"the scenario did not run: {outcome.error}")
        check = next(c for c in outcome.checks if c.name == self.name)
        if not check.passed:
            raise ScenarioCheckFailed(f"check failed: {describe_check(check)}")

    def repr_failure(self, excinfo: pytest.ExceptionInfo[BaseException], style: Any = None) -> str:
        if isinstance(excinfo.value, ScenarioCheckFailed):
            return f"{self.path}: {excinfo.value}"
        return str(super().repr_failure(excinfo, style))

    def reportinfo(self) -> tuple[Path, int | None, str]:
        return self.path, None, f"{self.path.name}::{self.name}"


class ProblemItem(pytest.Item):
    """A scenario file that does not validate: fails with every problem, one per line."""

    def __init__(self, *, problems: list[str], **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.problems = problems

    def runtest(self) -> None:
        raise ScenarioCheckFailed("\n".join(self.problems))

    def repr_failure(self, excinfo: pytest.ExceptionInfo[BaseException], style: Any = None) -> str:
        return str(excinfo.value)

    def reportinfo(self) -> tuple[Path, int | None, str]:
        return self.path, None, f"{self.path.name}::validate"
