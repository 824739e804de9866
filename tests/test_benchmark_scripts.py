"""Every script in ``benchmarks/`` (a glob: a new one is covered) answers ``--help`` with exit code 0 and its
docstring's first line, and a bad option with exit code 2 and one line on stderr that names the script, no
traceback (:class:`smartbrake.arguments.Parser`). Run in this process through the script's ``main(argv)``; a
script without one runs as a subprocess. These catch a renamed import or a broken option, which otherwise
shows only when someone runs the script the docs point to."""

from __future__ import annotations

import importlib
import inspect
import os
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

from smartbrake.arguments import plain_text

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
SCRIPTS = sorted(BENCHMARKS.glob("*.py"))
BAD = "--no-such-option"

sys.path.insert(0, str(BENCHMARKS))


def module(script: Path) -> ModuleType:
    """The script imported by its name, as the scripts import each other."""
    return importlib.import_module(script.stem)


def run(script: Path, argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of the script with ``argv``: its ``main(argv)`` in this process, else a
    subprocess."""
    main = getattr(module(script), "main", None)
    if main is None or not inspect.signature(main).parameters:
        env = {**os.environ, "COLUMNS": "10000"}
        proc = subprocess.run([sys.executable, str(script), *argv], capture_output=True, text=True, env=env,
                              cwd=BENCHMARKS.parent, timeout=120)
        return proc.returncode, proc.stdout, proc.stderr
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's --help
        code = exc.code if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    return int(code), out, err


def words(text: str) -> str:
    """``text`` with its whitespace as single blanks (a wrapped line read as one)."""
    return " ".join(text.split())


def test_every_script_is_found() -> None:
    names = {s.stem for s in SCRIPTS}
    assert {"w2_guard_timeline", "w2_mean", "rig_tick", "bench_master", "paper_figures"} <= names
    assert len(names) >= 25


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda s: s.stem)
def test_help_exits_0_with_the_first_docstring_line(script: Path, capsys: pytest.CaptureFixture[str],
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "10000")  # argparse wraps the description to the terminal's width
    doc = module(script).__doc__
    assert doc, f"{script.name}: no module docstring"
    code, out, err = run(script, ["--help"], capsys)
    assert code == 0, err
    assert words(plain_text(doc.strip().splitlines()[0]) or "") in words(out)
    assert f"usage: {script.name}" in out  # the prog a user types, also when run from pytest


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda s: s.stem)
def test_a_bad_option_exits_2_in_one_line_naming_the_script(script: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(script, [BAD], capsys)
    assert (code, out) == (2, ""), err
    assert err.count("\n") == 1 and err.startswith(f"{script.name}: "), err
    assert BAD in err or "required" in err  # a script with positionals asks for them first
