"""Shared fixtures: every FMU of ``fmu_src/`` is built once per test session.

``fmu_build(identifier, sanitize=False)`` builds (or reuses) one FMU and returns its path.
By default the FMUs land in a session temporary folder, so a stale ``build/fmu`` can never
be tested by mistake. Environment variables:

``SMARTBRAKE_FMU_DIR`` / ``SMARTBRAKE_FMU_SANITIZE_DIR``
    use (and build into) these folders instead, e.g. ``build/fmu`` and ``build/fmu-sanitize``;
``SMARTBRAKE_TEST_SANITIZED=1``
    hand the sanitizer builds out by default (``fmu_build(name)``, ``plant_fmu``): the
    sanitizer re-runs of the FMU tests set it, together with ``LD_PRELOAD`` of libasan.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Callable

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

SANITIZED_RUN = os.environ.get("SMARTBRAKE_TEST_SANITIZED") == "1"

FmuBuild = Callable[..., Path]


@pytest.fixture(scope="session")
def fmu_build(tmp_path_factory: pytest.TempPathFactory) -> FmuBuild:
    """A function ``(identifier, sanitize=False) -> Path`` that builds each FMU at most once."""
    from smartbrake.fmu_src.build import build

    cache: dict[tuple[str, bool], Path] = {}
    dirs = {False: os.environ.get("SMARTBRAKE_FMU_DIR"), True: os.environ.get("SMARTBRAKE_FMU_SANITIZE_DIR")}

    def get(identifier: str, sanitize: bool = SANITIZED_RUN) -> Path:
        key = (identifier, sanitize)
        if key not in cache:
            out = Path(dirs[sanitize]) if dirs[sanitize] else tmp_path_factory.mktemp(
                "fmu-sanitize" if sanitize else "fmu", numbered=True)
            existing = out / f"{identifier}.fmu"
            if dirs[sanitize] and existing.is_file() and os.environ.get("SMARTBRAKE_FMU_REUSE") == "1":
                cache[key] = existing
            else:
                cache[key] = build(identifier, out, sanitize=sanitize).path
        return cache[key]

    return get


@pytest.fixture(scope="session")
def plant_fmu(fmu_build: FmuBuild) -> Path:
    """The HydraulicBrake FMU under test (the sanitizer build in a sanitizer re-run)."""
    return fmu_build("HydraulicBrake", sanitize=SANITIZED_RUN)


@pytest.fixture(scope="session")
def plant_fmu_sanitized(fmu_build: FmuBuild) -> Path:
    """The ASan+UBSan build of HydraulicBrake."""
    return fmu_build("HydraulicBrake", sanitize=True)
