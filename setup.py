"""What the package build computes rather than lists (the rest of the metadata is in pyproject.toml).

- The installed package ``smartbrake`` is laid out from the repository's top-level folders
  (:data:`FOLDERS`). Every folder below them is a package to setuptools, including those that
  hold only data (the C sources of the FMUs), so that none is flagged as "absent from the
  ``packages`` configuration" and a folder added later needs no edit here.
- The master's C step loop (``master/fast_loop.c``) is compiled here, as the extension
  module ``smartbrake.master._fast_loop``, never at run time.
- A wheel ships the FMUs built for its platform from the sources it ships
  (``smartbrake/fmu_src/prebuilt/``, see ``fmu_src/fmu_cache.py``); an editable install
  builds them on demand instead. ``build_backend.py`` adds what that build imports to the
  wheel's build requirements.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent

#: Import name -> repository folder.
FOLDERS = {
    "smartbrake": "smartbrake",
    "smartbrake.fmu_src": "fmu_src",
    "smartbrake.controller": "controller",
    "smartbrake.master": "master",
    "smartbrake.hil": "hil",
    "smartbrake.scenarios": "scenarios",
}


def packages() -> list[str]:
    """Each mapped folder and every folder below it (``__pycache__`` and hidden ones aside)."""
    found = []
    for package, folder in FOLDERS.items():
        found.append(package)
        for sub in sorted((ROOT / folder).rglob("*")):
            parts = sub.relative_to(ROOT / folder).parts
            if sub.is_dir() and not any(part == "__pycache__" or part.startswith(".") for part in parts):
                found.append(".".join((package, *parts)))
    return found


FAST_LOOP = Extension(
    "smartbrake.master._fast_loop",
    sources=["master/fast_loop.c", "master/fast_loop_module.c"],
    define_macros=[("SB_FAST_LOOP_SHA256", '"{}"'.format(hashlib.sha256((ROOT / "master" / "fast_loop.c").read_bytes()).hexdigest()))],
    extra_compile_args=["-O2", "-Wall", "-Wextra"] if not sys.platform.startswith("win") else [],
)


class BuildPyWithFMUs(build_py):
    """build_py, then (for a wheel) the FMUs into the built package's ``fmu_src/prebuilt/``."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return
        package = Path(self.build_lib)
        dest = package / "smartbrake" / "fmu_src" / "prebuilt"
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, (str(package), os.environ.get("PYTHONPATH"))))}
        subprocess.run([sys.executable, "-c", "import sys; from pathlib import Path; "
                        "from smartbrake.fmu_src.fmu_cache import ship; ship(Path(sys.argv[1]))", str(dest)],
                       env=env, check=True)


setup(package_dir=FOLDERS, packages=packages(), ext_modules=[FAST_LOOP], cmdclass={"build_py": BuildPyWithFMUs})
