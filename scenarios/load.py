"""Reading scenario files: every problem at once, each as ``FILE:LINE: key: message``.

:func:`validate` reports all problems of a file rather than the first (FMPy-validator
style): TOML syntax, then the schema (unknown or missing keys, wrong types, wrong
units, impossible values), then, once the schema is satisfied, the cross-field
:mod:`.rules`. :func:`load_scenario` returns the scenario or raises one
:class:`~smartbrake.errors.InputError` listing every problem.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any

from pydantic import ValidationError
from pydantic_core import ErrorDetails

from smartbrake.errors import InputError, Problem, ScenarioError

from .locate import KeyLocator, format_key_path
from .profiles import KeyPath
from .rules import cross_field_problems
from .schema import Scenario

__all__ = ["validate", "validate_text", "validate_file", "load_scenario"]

#: Keys whose value picks a table's type; pydantic puts that value in error locations.
_DISCRIMINATORS = ("kind", "action", "method", "distribution")


def _clean_location(loc: tuple[Any, ...], data: Any) -> KeyPath:
    """Drop union tags from a pydantic error location, guided by the raw data."""
    path: list[str | int] = []
    current: Any = data
    skipped: set[str] = set()
    for element in loc:
        if isinstance(element, str) and element.startswith("<"):
            continue  # our callable-discriminator tags
        if isinstance(current, dict):
            tag = next(
                (key for key in _DISCRIMINATORS if key not in skipped and current.get(key) == element),
                None,
            )
            if tag is not None:
                skipped.add(tag)
                continue
            path.append(element)
            current = current.get(element) if isinstance(element, str) else None
        elif isinstance(current, list) and isinstance(element, int):
            path.append(element)
            current = current[element] if 0 <= element < len(current) else None
        else:
            path.append(element)
            current = None
        skipped = set()
    return tuple(path)


def _describe(error: ErrorDetails) -> tuple[str, str | None]:
    """Message for one pydantic error, and a key to append to its location (or None)."""
    kind, ctx = error["type"], error.get("ctx") or {}
    if kind == "missing":
        return "missing required key", None
    if kind == "extra_forbidden":
        return "unknown key", None
    if kind == "union_tag_invalid":
        key = ctx["discriminator"].strip("'")
        return f"{key} must be one of {ctx['expected_tags']}, not {ctx['tag']!r}", key
    if kind == "union_tag_not_found":
        key = ctx["discriminator"].strip("'")
        return "missing required key", key
    if kind == "value_error":
        return str(ctx.get("error", error["msg"])), None
    if kind == "literal_error":
        return f"must be {ctx['expected']}, not {error['input']!r}", None
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        return f"expected a table, got {error['input']!r}", None
    message = error["msg"][0].lower() + error["msg"][1:]
    if not isinstance(error.get("input"), dict | list):
        message += f", got {error['input']!r}"
    return message, None


def _schema_problems(exc: ValidationError, data: Any, file: str, locator: KeyLocator) -> list[Problem]:
    problems = []
    for error in exc.errors(include_url=False):
        message, extra = _describe(error)
        path = _clean_location(tuple(error["loc"]), data)
        if extra is not None:
            path = (*path, extra)
        problems.append(Problem(file, locator.line_of(path), format_key_path(path), message))
    return sorted(problems, key=lambda problem: problem.line)


def validate_text(
    text: str, file: str = "<scenario>", base_dir: Path | None = None
) -> tuple[Scenario | None, list[Problem]]:
    """Validate the text of a scenario file.

    Parameters
    ----------
    text : str
        TOML text.
    file : str, optional
        Name used in problems.
    base_dir : pathlib.Path, optional
        Directory that relative paths in the scenario are relative to (default: the
        current directory).

    Returns
    -------
    tuple of (Scenario or None, list of Problem)
        The scenario if there are no problems, else None; and every problem found.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        match = re.search(r"\(at line (\d+), column (\d+)\)", str(exc))
        line = int(match.group(1)) if match else 1
        reason = re.sub(r"\s*\(at line \d+, column \d+\)", "", str(exc))
        column = f" (column {match.group(2)})" if match else ""
        return None, [Problem(file, line, "", f"TOML syntax error: {reason}{column}")]
    locator = KeyLocator(text)
    context = {"base_dir": base_dir if base_dir is not None else Path.cwd()}
    try:
        scenario = Scenario.model_validate(data, context=context)
    except ValidationError as exc:
        return None, _schema_problems(exc, data, file, locator)
    problems = sorted(
        (
            Problem(file, locator.line_of(path), format_key_path(path), message)
            for path, message in cross_field_problems(scenario)
        ),
        key=lambda problem: problem.line,
    )
    return (None if problems else scenario), problems


def _read(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read scenario file: {exc}") from None


def validate_file(path: str | Path) -> tuple[Scenario | None, list[Problem]]:
    """Read and validate a scenario file once: the scenario (if valid) and every problem.

    Parameters
    ----------
    path : str or pathlib.Path
        The scenario file. Relative paths inside it are relative to its directory.

    Returns
    -------
    tuple of (Scenario or None, list of Problem)
        As :func:`validate_text`.

    Raises
    ------
    InputError
        If the file cannot be read at all.
    """
    path = Path(path)
    return validate_text(_read(path), str(path), path.parent)


def validate(path: str | Path) -> list[Problem]:
    """Return every problem of a scenario file (empty if it is valid); see :func:`validate_file`."""
    return validate_file(path)[1]


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Parameters
    ----------
    path : str or pathlib.Path
        The scenario file.

    Returns
    -------
    Scenario
        All values in SI.

    Raises
    ------
    InputError
        If the file cannot be read.
    ScenarioError
        (An InputError) if the file has any problem; its message lists every
        problem, one ``FILE:LINE: key: message`` per line.
    """
    scenario, problems = validate_file(path)
    if problems or scenario is None:
        raise ScenarioError(problems)
    return scenario
