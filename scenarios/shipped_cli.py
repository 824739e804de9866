"""``smartbrake scenarios list`` and ``smartbrake scenarios copy DIR``: the shipped scenario files.

The scenarios ship inside the installed package (:data:`SHIPPED`); ``copy`` puts them where
a user can edit and run them (``smartbrake run DIR``). Light on imports, like
:mod:`.validate_cli`: it reads the files' ``name`` only.
"""

from __future__ import annotations

import shutil
import sys
import tomllib
from pathlib import Path

from smartbrake.arguments import Parser
from smartbrake.errors import InputError

from .files import scenario_files
from .validate_cli import EXIT_PASS

__all__ = ["SHIPPED", "shipped", "scenarios_main"]

#: The folder of the shipped scenario files (inside the installed package).
SHIPPED = Path(__file__).resolve().parent


def shipped() -> list[Path]:
    """The shipped scenario files, sorted."""
    return scenario_files([SHIPPED])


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
        width = max(len(path.name) for path in files)
        for path in files:
            print(f"{path.name:<{width}}  {_name(path)}")
        print(f"({len(files)} scenarios in {SHIPPED}; smartbrake scenarios copy DIR copies them)", file=sys.stderr)
        return EXIT_PASS
    folder: Path = args.folder
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{folder}: not a folder")
    clash = sorted(path.name for path in files if (folder / path.name).exists())
    if clash and not args.force:
        raise InputError(f"{folder}: would overwrite {', '.join(clash)} (--force to overwrite)")
    folder.mkdir(parents=True, exist_ok=True)
    data = sorted(p for p in SHIPPED.glob("*.csv") if p.is_file())  # profiles that scenarios may name
    for path in [*files, *data]:
        shutil.copyfile(path, folder / path.name)
    print(f"copied {len(files)} scenarios to {folder}; run them with: smartbrake run {folder}")
    return EXIT_PASS
