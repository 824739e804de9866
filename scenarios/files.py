"""Which files are scenarios: ``*.toml`` files with a ``[[checks]]`` table; and the folder
of prebuilt FMUs a run is given (:func:`fmu_folder`).

Reads text only (no schema), so that the pytest plugin can decide what to collect
without importing the scenario models.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from smartbrake.errors import InputError

__all__ = ["FMU_DIR_HELP", "fmu_folder", "is_scenario_file", "scenario_files"]

#: The help of the option that takes :func:`fmu_folder` (``--fmu-dir``, ``--smartbrake-fmu-dir``).
FMU_DIR_HELP = ("use the FMUs in this folder (an existing one) where present, the others from the FMU cache "
                "(default: all from the FMU cache)")


#: A line that opens a ``[[checks]]`` table: what makes a TOML file a scenario to run.
_CHECKS_TABLE = re.compile(r"^[ \t]*\[\[[ \t]*checks[ \t]*\]\]", re.MULTILINE)


def is_scenario_file(path: str | Path) -> bool:
    """Whether ``path`` is a scenario to run: a ``*.toml`` file with a ``[[checks]]`` table.

    The test is on the text, not the parsed TOML, so that a scenario with a syntax error
    is still recognised (and reported) rather than skipped; ``pyproject.toml`` and other
    TOML files have no ``[[checks]]`` and are left alone.
    """
    path = Path(path)
    if path.suffix != ".toml" or not path.is_file():
        return False
    try:
        return _CHECKS_TABLE.search(path.read_text(encoding="utf-8", errors="replace")) is not None
    except OSError:
        return False


def scenario_files(paths: list[str | Path]) -> list[Path]:
    """Expand files and directories into scenario files (directories: :func:`is_scenario_file`, sorted).

    Files named explicitly are kept whatever their content.

    Raises
    ------
    InputError
        If a path does not exist, or is a directory that holds no scenario file; the message
        names the path as given.
    """
    found: list[Path] = []
    for text in map(str, paths):
        entry = Path(text)
        if entry.is_dir():
            inside = sorted(p for p in entry.glob("*.toml") if is_scenario_file(p))
            if not inside:
                raise InputError(f"{text}: a folder with no scenario files (a scenario is a *.toml file "
                                 "with a [[checks]] table)")
            found += inside
        elif entry.is_file():
            found.append(entry)
        else:
            raise InputError(f"{text}: no such scenario file or directory")
    return found


def fmu_folder(text: str) -> Path:
    """An argparse type (``--fmu-dir``, ``--smartbrake-fmu-dir``): a folder that exists. The FMUs
    in it are used where present, the others come from the FMU cache; a path that is no folder
    is an error, not a silent fall-back to the cache."""
    path = Path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: {'not a folder' if path.exists() else 'no such folder'}")
    return path
