"""The package type-checks: mypy, as configured in pyproject.toml, reports no error.

mypy cannot follow setuptools' ``package-dir`` mapping (``smartbrake.fmu_src`` is the
folder ``fmu_src/``, ...), so it reads the package through ``typecheck/smartbrake/``, a
tree of symlinks laid out as the installed package is; the first test keeps that tree in
step with the mapping.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TREE = ROOT / "typecheck" / "smartbrake"


def _expected_tree() -> dict[str, Path]:
    """Entry of ``typecheck/smartbrake/`` -> what it must link to, from pyproject.toml."""
    mapping = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    expected: dict[str, Path] = {}
    for package, folder in mapping.items():
        if package == "smartbrake":
            expected.update({path.name: path for path in (ROOT / folder).glob("*.py")})
        else:
            parent, _, name = package.rpartition(".")
            assert parent == "smartbrake", f"{package}: only subpackages of smartbrake are mapped to folders"
            expected[name] = ROOT / folder
    return expected


def test_the_typecheck_tree_is_the_installed_package_layout() -> None:
    entries = {path.name: path for path in TREE.iterdir()}
    not_links = sorted(name for name, path in entries.items() if not path.is_symlink())
    assert not not_links, f"typecheck/smartbrake/ must hold symlinks only, not {not_links}"
    expected = _expected_tree()
    actual = {name: path.resolve() for name, path in entries.items()}
    assert actual == {name: path.resolve() for name, path in expected.items()}, (
        "typecheck/smartbrake/ must link each module of smartbrake/ and each folder that "
        "pyproject.toml maps to a subpackage (e.g. `ln -s ../../smartbrake/new.py typecheck/smartbrake/`)"
    )


@pytest.mark.skipif(importlib.util.find_spec("mypy") is None,
                    reason="mypy is not installed: it comes with the test extra (pip install -e '.[test]')")
def test_mypy_reports_no_error() -> None:
    proc = subprocess.run([sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    output = proc.stdout + proc.stderr
    print(output)
    assert proc.returncode == 0, f"mypy failed (exit code {proc.returncode}):\n{output}"
