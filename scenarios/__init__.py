"""Scenario files: what to run, with which inputs and events, and what to check.

A scenario is a TOML file (see ``scenarios/example.toml``) read with
:func:`load_scenario`, or checked with :func:`validate`, which returns every problem
as ``FILE:LINE: key: message``. Values carry units (``"0.7 MPa"``, ``"400 rpm"``) and
are SI floats once loaded.

Modules: :mod:`.units` (the unit registry and SI conversion), :mod:`.schema` (the
models), :mod:`.profiles` (input time courses), :mod:`.metrics` (pure metric
functions), :mod:`.checks` (checks on a result), :mod:`.signals` (result columns),
:mod:`.parameters` (plant and controller parameters, from the FMUs' variable tables),
:mod:`.rules` (cross-field rules), :mod:`.locate` (key-to-line locator), :mod:`.load`
(reading files), :mod:`.runner` (running a scenario: FMUs, slots, master, checks,
verdict), :mod:`.report` (CSV, MF4, plots, summary, HTML, index, JUnit), :mod:`.sweep`
(parameter sweeps on Dask), :mod:`.cli` (``smartbrake validate/run/sweep``) and
:mod:`.pytest_plugin` (scenario files as pytest items).
"""

from .checks import METRICS, CheckResult, evaluate_check
from .load import Problem, ScenarioError, load_scenario, validate, validate_text
from .schema import Check, Scenario

__all__ = [
    "METRICS",
    "Check",
    "CheckResult",
    "Problem",
    "Scenario",
    "ScenarioError",
    "evaluate_check",
    "load_scenario",
    "validate",
    "validate_text",
]
