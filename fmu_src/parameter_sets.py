"""Parameter sets of our FMUs: named ones (``fmu_src/<Model>/parameter_sets.toml``) and files.

A parameter-set file (``*.toml``, e.g. what ``smartbrake identify`` writes) holds one set
at its top level: ``description`` and ``name = value`` pairs, plus an optional
``[identify]`` table of information that is not applied (the fit's intervals and
residuals). Wherever a set's name is taken, such a file's path is taken too.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from pathlib import Path

import tomli_w

from smartbrake.errors import InputError
from smartbrake.fmu_src.vartable import SRC, ParameterValue


def _file(model: str) -> Path:
    return SRC / model / "parameter_sets.toml"


def parameter_set_names(model: str = "HydraulicBrake") -> list[str]:
    """The names of every set of one model."""
    path = _file(model)
    return sorted(tomllib.loads(path.read_text())) if path.is_file() else []


#: The table of a parameter-set file that is information, not values.
INFORMATION_TABLE = "identify"


def is_parameter_file(name: str) -> bool:
    """Whether a set's name is a parameter-set file's path (it ends in ``.toml``)."""
    return name.lower().endswith(".toml")


def _checked(values: dict[str, object], where: str) -> dict[str, ParameterValue]:
    for k, v in values.items():
        if not isinstance(v, (bool, int, float)):
            raise InputError(f"{where} {k} = {v!r} is not a number or a boolean")
    return values  # type: ignore[return-value]


def parameter_set_text(values: Mapping[str, ParameterValue], table: str | None = None) -> str:
    """The TOML of a parameter set (values SI): a parameter-set file, or with ``table`` one
    named set of a ``parameter_sets.toml``."""
    body = {k: v for k, v in values.items()}
    return tomli_w.dumps({table: body} if table else body)


def _read_file(path: Path) -> dict[str, object]:
    """A parameter-set file's TOML; unreadable or malformed: InputError."""
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"{path}: cannot read the parameter-set file ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: {exc}") from None


def load_parameter_file(path: Path) -> dict[str, ParameterValue]:
    """The start values of a parameter-set file, without its description and ``[identify]`` table.

    Raises
    ------
    InputError
        Unreadable or malformed file, or a value that is not a number or a boolean.
    """
    data = _read_file(path)
    values = {k: v for k, v in data.items() if k not in ("description", INFORMATION_TABLE)}
    return _checked(values, f"{path}:")


def load_parameter_set(name: str, model: str = "HydraulicBrake") -> dict[str, ParameterValue]:
    """The start values of one named set, or of a parameter-set file, without its description.

    Parameters
    ----------
    name
        The set, e.g. ``"rig-fit"``, or a file's path ending in ``.toml``
        (:func:`load_parameter_file`).
    model
        The FMU whose ``parameter_sets.toml`` holds the set.

    Raises
    ------
    InputError
        If the model has no such set, or the file is malformed.
    """
    if is_parameter_file(name):
        return load_parameter_file(Path(name))
    path = _file(model)
    try:
        data = tomllib.loads(path.read_text()) if path.is_file() else {}
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: {exc}") from None
    if name not in data:
        known = ", ".join(sorted(data)) or "none"
        raise InputError(f"unknown parameter set {name!r} of {model} (known: {known})")
    values = {k: v for k, v in data[name].items() if k != "description"}
    return _checked(values, f"{path}: [{name}]")


#: The sensor noise a parameter-set file's ``[identify]`` table reports: its key of each signal.
NOISE_KEYS: dict[str, str] = {"p_c": "noise_p_c", "p_o": "noise_p_o"}


def parameter_set_noise(name: str) -> dict[str, float]:
    """The sensor noise (standard deviation, Pa) of p_c and p_o that a parameter-set file's
    ``[identify]`` table reports (``noise_p_c``, ``noise_p_o``: what ``smartbrake identify``
    estimated from the log); empty for a named set or a file that reports none.

    Raises
    ------
    InputError
        Unreadable or malformed file, or a noise figure that is not a finite number >= 0.
    """
    if not is_parameter_file(name):
        return {}
    path = Path(name)
    data = _read_file(path)
    table = data.get(INFORMATION_TABLE, {})
    if not isinstance(table, dict):
        return {}
    noise: dict[str, float] = {}
    for signal, key in NOISE_KEYS.items():
        if key not in table:
            continue
        value = table[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise InputError(f"{path}: [{INFORMATION_TABLE}] {key} = {value!r} is not a noise level (a number >= 0, Pa)")
        noise[signal] = float(value)
    return noise
