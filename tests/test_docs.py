"""The docs site builds with every Sphinx warning an error, and holds what the docs issue asks for.

The references are generated from the code at build time, so the built pages are checked
against the code itself: every verb of the CLI and every key of the scenario schema appears.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from smartbrake.cli import VERBS
from smartbrake.scenarios.schema import Check, Scenario

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The site as ``make docs`` builds it (into a folder of the test; this interpreter's venv,
    which make must not reinstall mid-suite: its install stamps are taken as up to date)."""
    out = tmp_path_factory.mktemp("docs-html")
    proc = subprocess.run(["make", "-s", "-o", ".venv/.installed-stamp", "-o", ".venv/.installed-test-stamp", "docs",
                           f"BIN={Path(sys.executable).parent}", f"DOCS_OUT={out}"],
                          cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, f"make docs failed:\n{proc.stdout}\n{proc.stderr}"
    return out


def _text(page: Path) -> str:
    return re.sub(r"<[^>]+>", "", page.read_text(encoding="utf-8"))


def test_the_site_has_a_tutorial_a_howto_per_use_and_the_references(site: Path) -> None:
    for page in ("index", "tutorial", "howto/import-fmus", "howto/scenario", "howto/hil", "howto/sweep", "howto/identify",
                 "reference/scenario", "reference/cli", "reference/api", "architecture"):
        assert (site / f"{page}.html").is_file(), page


def test_the_cli_reference_has_every_verb_with_its_options(site: Path) -> None:
    text = _text(site / "reference" / "cli.html")
    for verb in VERBS:
        assert f"usage: smartbrake {verb}" in text, verb
    assert "--junit" in text and "--real-time" in text


def test_the_scenario_reference_has_every_key_of_the_schema(site: Path) -> None:
    text = _text(site / "reference" / "scenario.html")
    for model in (Scenario, Check):
        for key in model.model_fields:
            assert key in text, f"{model.__name__}.{key}"
    assert "Communication step of the master" in text  # a #: comment of the schema


def test_the_api_reference_is_generated_from_the_docstrings(site: Path) -> None:
    text = _text(site / "reference" / "api.html")
    assert "closed_loop" in text and "Runner" in text and "write_junit" in text


def test_every_link_and_image_of_the_site_resolves(site: Path) -> None:
    broken = []
    for page in site.rglob("*.html"):
        for target in re.findall(r'(?:href|src)="([^"#?]+)', page.read_text(encoding="utf-8")):
            if re.match(r"[a-z]+:", target):
                continue
            if not (page.parent / target).exists():
                broken.append(f"{page.relative_to(site)}: {target}")
    assert broken == []
