"""The pytest items of scenario files: one per check (see :mod:`.pytest_plugin`).

Imported by the plugin only when it collects a scenario file, so that the plugin's entry
point costs a pytest run that has none nothing but reading file names.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from .cli import fmu_files
from .load import load_scenario, validate
from .report import CAN_LOG_NAME, ScenarioReport, describe_check, folder_name, write_index, write_scenario_report
from .runner import Outcome, Runner
from .schema import RigPlant

__all__ = ["ScenarioFile", "CheckItem", "ProblemItem", "ScenarioCheckFailed"]


class ScenarioCheckFailed(Exception):
    """A check of a scenario failed, or the scenario could not run."""


class _Session:
    """What the scenario files of one pytest session share: the runner (FMUs built once) and the reports."""

    def __init__(self, config: pytest.Config) -> None:
        fmu_dir: Path | None = config.getoption("--smartbrake-fmu-dir")
        self.report_dir: Path | None = config.getoption("--smartbrake-report")
        self.runner = Runner(fmus=fmu_files(fmu_dir), target=config.getoption("--smartbrake-target"),
                             lockstep=config.getoption("--smartbrake-lockstep"))
        self.reports: list[ScenarioReport] = []
        self.taken: set[str] = {"fmu"}

    def finish(self) -> None:
        """Write the index page of the reports, if any were asked for."""
        if self.report_dir is not None and self.reports:
            write_index(self.reports, self.report_dir)

    @classmethod
    def of(cls, config: pytest.Config) -> _Session:
        session = getattr(config, "_smartbrake_scenarios", None)
        if session is None:
            session = cls(config)
            config._smartbrake_scenarios = session  # type: ignore[attr-defined]
        return session


class ScenarioFile(pytest.File):
    """A scenario file: one item per check."""

    _outcome: Outcome | None = None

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

    def outcome(self) -> Outcome:
        """Run the scenario once (on the first item that asks)."""
        if self._outcome is None:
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
