"""``smartbrake scenarios list`` and ``smartbrake scenarios copy DIR``: the shipped scenario files.

The scenarios ship inside the installed package (:data:`SHIPPED`); ``copy`` puts them where
a user can edit and run them (``smartbrake run DIR``). A subfolder of scenarios (such as
``identified/``: scenarios with the fit and design files they name beside them) is listed
under its folder's name and copied whole, into a folder of that name. Light on imports,
like :mod:`.validate_cli`: it reads the files' ``name`` only.
"""

from __future__ import annotations

import shutil
import sys
import tomllib
from pathlib import Path

from smartbrake.arguments import Parser
from smartbrake.errors import InputError

from .files import is_scenario_file, scenario_files
from .validate_cli import EXIT_PASS

__all__ = ["SHIPPED", "shipped", "scenarios_main"]

#: The folder of the shipped scenario files (inside the installed package).
SHIPPED = Path(__file__).resolve().parent


def shipped() -> list[Path]:
    """The shipped scenario files: the top-level ones, then each subfolder's (:func:`groups`), sorted."""
    return [path for folder in [SHIPPED, *groups()] for path in scenario_files([folder])]


def groups() -> list[Path]:
    """The subfolders of :data:`SHIPPED` that hold scenario files, sorted."""
    return sorted(d for d in SHIPPED.iterdir() if d.is_dir() and any(is_scenario_file(p) for p in d.glob("*.toml")))


def _shown(path: Path) -> str:
    """A shipped file as ``list`` shows it: its path under :data:`SHIPPED`."""
    return path.relative_to(SHIPPED).as_posix()


def _name(path: Path) -> str:
    try:
        return str(tomllib.loads(path.read_text(encoding="utf-8")).get("name", ""))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return ""


def scenarios_main(argv: list[str]) -> int:
    """``smartbrake scenarios list`` and ``smartbrake scenarios copy DIR [--force]``."""
    parser = Parser(prog="smartbrake scenarios", description=f"The scenario files shipped with smartbrake (in {SHIPPED}).")
    verbs = parser.add_subparsers(dest="action", required=True, metavar="{list,copy}")
    verbs.add_parser("list", help="one line per shipped scenario: its file and its name")
    copy = verbs.add_parser("copy", help="copy the shipped scenarios into a folder, to edit and run")
    copy.add_argument("folder", type=Path, help="destination (created if missing)")
    copy.add_argument("--force", action="store_true", help="overwrite files of the same name")
    args = parser.parse_args(argv)
    files = shipped()
    if args.action == "list":
        width = max(len(_shown(path)) for path in files)
        for path in files:
            print(f"{_shown(path):<{width}}  {_name(path)}")
        print(f"({len(files)} scenarios in {SHIPPED}; smartbrake scenarios copy DIR copies them)", file=sys.stderr)
        return EXIT_PASS
    folder: Path = args.folder
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{folder}: not a folder")
    # the top level's profiles that scenarios may name, and each subfolder whole (the files its scenarios name)
    copied = [*files, *sorted(p for p in SHIPPED.glob("*.csv") if p.is_file()),
              *sorted(p for d in groups() for p in d.iterdir() if p.is_file() and p not in files)]
    clash = sorted(_shown(path) for path in copied if (folder / _shown(path)).exists())
    if clash and not args.force:
        raise InputError(f"{folder}: would overwrite {', '.join(clash)} (--force to overwrite)")
    for path in copied:
        target = folder / _shown(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, target)
    runs = " and ".join(f"smartbrake run {folder / _shown(d)}" if d != SHIPPED else f"smartbrake run {folder}"
                        for d in [SHIPPED, *groups()])
    print(f"copied {len(files)} scenarios to {folder}; run them with: {runs}")
    return EXIT_PASS
