"""The design file on disk: its format tag, the shipped default and reading its JSON.

Kept apart from :mod:`smartbrake.controller.design` (numpy, scipy) so that a tool that
needs only a value of the shipped design's inputs (the scenario schema's sample time)
reads it without importing the design maths.
"""

from __future__ import annotations

import json
import os
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

from smartbrake.errors import InputError

DESIGN_FORMAT = "smartbrake-design/1"
DEFAULT_DESIGN_FILE = "default_design.json"


def default_design_path() -> Path:
    """Path of the shipped default design file, ``controller/default_design.json``."""
    return Path(str(resources.files("smartbrake.controller").joinpath(DEFAULT_DESIGN_FILE)))


def read_design_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The JSON object of a design file, with its format tag and ``inputs`` object checked.

    Raises
    ------
    InputError
        Unreadable file, invalid JSON, another format, or no ``inputs`` object.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"cannot read design file {os.fspath(path)!r}: {exc.strerror}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"design file {os.fspath(path)!r} is not valid JSON: {exc}") from None
    check_design_object(data)
    return data


def check_design_object(d: Any) -> None:
    """Raise :class:`InputError` unless ``d`` is a design object: the format tag and ``inputs``."""
    if not isinstance(d, dict) or d.get("format") != DESIGN_FORMAT:
        raise InputError(f"design file: format must be {DESIGN_FORMAT!r}")
    if not isinstance(d.get("inputs"), dict):
        raise InputError("design file: missing object 'inputs'")


@cache
def default_sample_time() -> float:
    """The controller sample time Ts (s) of the shipped default design."""
    return float(read_design_file(default_design_path())["inputs"]["Ts"])
