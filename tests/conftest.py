"""Shared fixtures: every FMU of ``fmu_src/`` is built once per test session.

``fmu_build(identifier, sanitize=False, fmi_version=2)`` builds (or reuses) one FMU and returns its path.
By default they come from the FMU cache (:mod:`smartbrake.fmu_src.fmu_cache`), keyed by
the hash of their sources, so a stale build can never be tested by mistake and an
unchanged source is built once, not per session. Environment variables:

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
from collections.abc import Callable
from typing import Any

import pytest
from hypothesis import HealthCheck, settings

from smartbrake.fmu_src import fmu_cache
from smartbrake.fmu_src.build import build

sys.path.insert(0, str(Path(__file__).resolve().parent))

SANITIZED_RUN = os.environ.get("SMARTBRAKE_TEST_SANITIZED") == "1"

# Property tests decide on their examples, never on the machine's speed: no per-example deadline
# and no "too slow" health check (a stalled VM trips both), and the same examples on every run.
settings.register_profile("smartbrake", deadline=None, derandomize=True, database=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("smartbrake")

FmuBuild = Callable[..., Path]


@pytest.fixture(scope="session")
def fmu_build() -> FmuBuild:
    """A function ``(identifier, sanitize=False, fmi_version=2) -> Path`` that builds each FMU
    at most once (FMI 3.0 builds in a folder of their own: the file names are the same)."""
    cache: dict[tuple[str, bool, int], Path] = {}
    dirs = {False: os.environ.get("SMARTBRAKE_FMU_DIR"), True: os.environ.get("SMARTBRAKE_FMU_SANITIZE_DIR")}

    def get(identifier: str, sanitize: bool = SANITIZED_RUN, fmi_version: int = 2) -> Path:
        key = (identifier, sanitize, fmi_version)
        if key not in cache:
            folder = dirs[sanitize]
            if folder is None:
                cache[key] = fmu_cache.fmu(identifier, sanitize=sanitize, fmi_version=fmi_version)
            else:
                out = Path(folder) if fmi_version == 2 else Path(folder) / f"fmi{fmi_version}"
                if (out / f"{identifier}.fmu").is_file() and os.environ.get("SMARTBRAKE_FMU_REUSE") == "1":
                    cache[key] = out / f"{identifier}.fmu"
                else:
                    cache[key] = build(identifier, out, sanitize=sanitize, fmi_version=fmi_version).path
        return cache[key]

    return get


@pytest.fixture(scope="session")
def fmu_dir(fmu_build: FmuBuild) -> Path:
    """One folder with both FMUs of the session build (the benchmarks take a folder)."""
    controller = fmu_build("BrakeController")
    plant = fmu_build("HydraulicBrake")
    folder = controller.parent / "both"
    folder.mkdir(exist_ok=True)
    for src in (controller, plant):
        dst = folder / src.name
        if not dst.exists():
            dst.symlink_to(src)
    return folder


@pytest.fixture(scope="session")
def plant_fmu(fmu_build: FmuBuild) -> Path:
    """The HydraulicBrake FMU under test (the sanitizer build in a sanitizer re-run)."""
    return fmu_build("HydraulicBrake", sanitize=SANITIZED_RUN)


@pytest.fixture(scope="session")
def plant_fmu_sanitized(fmu_build: FmuBuild) -> Path:
    """The ASan+UBSan build of HydraulicBrake."""
    return fmu_build("HydraulicBrake", sanitize=True)


@pytest.fixture
def ecospy(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Any:
    """The ecospy module (skips the test where it cannot be loaded), with the system's temporary
    folder pointed at the test's own: Ecos unpacks an SSP archive into an ``ecos_ssp_*`` folder
    there and leaves it, also after ``free()``."""
    try:
        import ecospy
    except (ImportError, OSError) as exc:  # ecospy needs Debian's libtbb12 (make system-deps)
        pytest.skip(f"ecospy cannot be loaded: {exc}")
    monkeypatch.setenv("TMPDIR", str(tmp_path))  # read by the C++ library at each call
    return ecospy
