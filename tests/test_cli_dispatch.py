"""The ``smartbrake`` dispatcher and ``smartbrake scenarios``: --version, a closed pipe, the shipped scenarios."""

from __future__ import annotations

import importlib.metadata
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from smartbrake.cli import EXIT_BROKEN_PIPE, main
from smartbrake.scenarios.shipped_cli import SHIPPED
from smartbrake.scenarios.load import validate

ROOT = Path(__file__).resolve().parents[1]


def smartbrake(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "smartbrake", *args], cwd=cwd, capture_output=True, text=True,
                          env={**os.environ, "PYTHONWARNINGS": "ignore"}, timeout=300)


def test_version_is_the_installed_distributions(tmp_path: Path) -> None:
    for flag in ("--version", "-V"):
        proc = smartbrake(flag, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout == f"smartbrake {importlib.metadata.version('smartbrake')}\n"
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert "version" not in declared and "version" in declared["dynamic"]  # one source: smartbrake.__version__


def test_help_into_a_closed_pipe_ends_quietly(tmp_path: Path) -> None:
    """``smartbrake -h | head -0``: the reader is gone before the first line is written."""
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before the child exists: no race with its start-up
    try:
        proc = subprocess.Popen([sys.executable, "-m", "smartbrake", "-h"], cwd=tmp_path, stdout=write_end,
                                stderr=subprocess.PIPE, text=True)
    finally:
        os.close(write_end)
    assert proc.stderr is not None
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == EXIT_BROKEN_PIPE, err
    assert err == ""


def test_help_lists_every_verb(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: smartbrake [--version] VERB")
    assert "  scenarios " in out and "  run " in out


def scenario_paths(folder: Path) -> list[str]:
    """The scenario files in ``folder`` and in its subfolders (as ``sub/file.toml``), the top level first."""
    def inside(d: Path) -> list[Path]:
        return sorted(p for p in d.glob("*.toml") if "[[checks]]" in p.read_text())

    subfolders = sorted(d for d in folder.iterdir() if d.is_dir() and inside(d))
    return [p.relative_to(folder).as_posix() for d in [folder, *subfolders] for p in inside(d)]


def test_scenarios_list_shows_each_shipped_file_with_its_name(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenarios", "list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    shipped = scenario_paths(SHIPPED)
    assert len(shipped) >= 10
    # the identified plant's scenarios (beside the fit and design they name) under their folder's name
    assert {"identified/tracking_hidden_plant_7.toml", "identified/mode2_hidden_plant_7.toml"} <= set(shipped)
    assert [line.split()[0] for line in lines] == shipped
    for line, path in zip(lines, shipped):
        assert line.split()[1] == tomllib.loads((SHIPPED / path).read_text())["name"]


def test_scenarios_copy_writes_valid_scenarios_and_never_overwrites_unasked(tmp_path: Path,
                                                                            capsys: pytest.CaptureFixture[str]) -> None:
    dest = tmp_path / "mine"
    assert main(["scenarios", "copy", str(dest)]) == 0
    copied = scenario_paths(dest)
    assert copied == scenario_paths(SHIPPED)
    assert all(validate(dest / name) == [] for name in copied)  # the identified ones find their fit and design
    assert sorted(p.name for p in (dest / "identified").iterdir()) == sorted(p.name for p in (SHIPPED / "identified").iterdir())
    assert str(dest) in capsys.readouterr().out
    mine = dest / copied[0]
    mine.write_text(mine.read_text() + "\n# my edit\n")
    assert main(["scenarios", "copy", str(dest)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"smartbrake scenarios: {dest}: would overwrite ") and len(err.splitlines()) == 1
    assert mine.read_text().endswith("# my edit\n")
    assert main(["scenarios", "copy", "--force", str(dest)]) == 0
    assert not mine.read_text().endswith("# my edit\n")


@pytest.mark.parametrize("verb", [["scenarios", "copy"], ["simulate", "--duration", "0.01", "-o"],
                                  ["run", str(SHIPPED / "open_loop_step_9v.toml"), "--no-plots", "-o"]],
                         ids=lambda v: v[0])
def test_an_output_folder_that_cannot_be_made_is_one_line_and_exit_2(verb: list[str], tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """Under a file no folder can be made: the OSError is one line naming the path and exit 2
    (it was mkdir's traceback and exit 1)."""
    (tmp_path / "a_file").write_text("")
    dest = tmp_path / "a_file" / "mine"
    assert main([*verb, str(dest)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[-1].startswith(f"smartbrake {verb[0]}: {dest}") and err[-1].endswith(": Not a directory"), err
    assert not any("Traceback" in line for line in err)
