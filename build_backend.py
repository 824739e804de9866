"""The package's build backend: setuptools', plus what building a wheel's FMUs imports.

A wheel ships the FMUs prebuilt (``setup.py``), and building them imports fmpy (the FMI
headers), the controller design (numpy, scipy, control, and threadpoolctl for its BLAS threads),
the unit module (pydantic, pint) and the parameter-set module (tomli-w). Those are added to the wheel's
build requirements only, with the version bounds of ``[project] dependencies``; an editable
install, which builds the FMUs on demand, needs no more than setuptools.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from setuptools import build_meta
from setuptools.build_meta import *  # noqa: F403  (the whole PEP 517 interface)

#: The runtime dependencies that building the FMUs imports (pydantic and pint: smartbrake.units;
#: tomli-w: smartbrake.fmu_src.parameter_sets, which the controller defaults import; threadpoolctl:
#: smartbrake.controller.blas, which the mode-2 design imports).
FMU_BUILD_IMPORTS = ("fmpy", "numpy", "scipy", "control", "pydantic", "pint", "tomli-w", "threadpoolctl")


def _fmu_build_requires() -> list[str]:
    dependencies = tomllib.loads((Path(__file__).with_name("pyproject.toml")).read_text())["project"]["dependencies"]
    return [d for d in dependencies if re.match(r"[A-Za-z0-9_.-]+", d).group() in FMU_BUILD_IMPORTS]  # type: ignore[union-attr]


def get_requires_for_build_wheel(config_settings: dict[str, str | list[str]] | None = None) -> list[str]:
    return [*build_meta.get_requires_for_build_wheel(config_settings), *_fmu_build_requires()]
