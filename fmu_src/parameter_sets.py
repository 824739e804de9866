"""Named parameter sets of our FMUs (``fmu_src/<Model>/parameter_sets.toml``)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from smartbrake.errors import InputError
from smartbrake.fmu_src.vartable import SRC, ParameterValue


def _file(model: str) -> Path:
    return SRC / model / "parameter_sets.toml"


def parameter_set_names(model: str = "HydraulicBrake") -> list[str]:
    """The names of every set of one model."""
    path = _file(model)
    return sorted(tomllib.loads(path.read_text())) if path.is_file() else []


def load_parameter_set(name: str, model: str = "HydraulicBrake") -> dict[str, ParameterValue]:
    """The start values of one named set, without its description.

    Parameters
    ----------
    name
        The set, e.g. ``"rig-fit"``.
    model
        The FMU whose ``parameter_sets.toml`` holds the set.

    Raises
    ------
    InputError
        If the model has no such set, or the file is malformed.
    """
    path = _file(model)
    try:
        data = tomllib.loads(path.read_text()) if path.is_file() else {}
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: {exc}") from None
    if name not in data:
        known = ", ".join(sorted(data)) or "none"
        raise InputError(f"unknown parameter set {name!r} of {model} (known: {known})")
    values = {k: v for k, v in data[name].items() if k != "description"}
    for k, v in values.items():
        if not isinstance(v, (bool, int, float)):
            raise InputError(f"{path}: [{name}] {k} = {v!r} is not a number or a boolean")
    return values
