"""The FMUs on demand: one cache of built FMUs, keyed by the hash of their sources.

Every command that needs the FMUs asks :func:`fmu` (or :func:`fmus`). The answer is, in
this order:

1. the FMUs shipped in the wheel (``smartbrake/fmu_src/prebuilt/``), if they were built
   from the sources installed beside them;
2. the cache folder ``CACHE/fmu/KEY/`` (``CACHE`` is ``$SMARTBRAKE_CACHE``, else
   ``$XDG_CACHE_HOME/smartbrake``, else ``~/.cache/smartbrake``);
3. else the FMU is built now, once, into that folder (which needs a C compiler).

``KEY`` is the SHA-256 of everything a build reads: the files of ``fmu_src/`` and of
``controller/`` (the controller FMU compiles the default design in), the compiler flags
and the FMI platform. It does not depend on the current directory, and a change of any
source gives a new key, so a stale FMU is never taken. ``smartbrake build`` still builds
into a folder of one's choice.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

import fmpy

from smartbrake.errors import BuildError
from smartbrake.fmu_src import build
from smartbrake.tempdirs import TempFolder

__all__ = ["PLANT", "CONTROLLER", "PREBUILT", "source_key", "cache_root", "fmu", "fmus", "ship"]

#: The two models of ``fmu_src/``.
PLANT, CONTROLLER = "HydraulicBrake", "BrakeController"

#: Where the wheel ships the FMUs built from its sources, with their key in ``KEY``.
PREBUILT = build.SRC / "prebuilt"
#: The folders whose files a build reads (``controller/``: the default design).
SOURCE_FOLDERS = (build.SRC, build.SRC.parent / "controller")
_SUFFIXES = {".c", ".h", ".toml", ".json", ".py"}


def _source_files() -> list[tuple[str, Path]]:
    """(name as ``folder/relative/path``, path) of every source file, sorted by name."""
    files = []
    for folder in SOURCE_FOLDERS:
        for path in folder.rglob("*"):
            rel = path.relative_to(folder)
            if path.suffix in _SUFFIXES and path.is_file() and not any(
                    part in ("__pycache__", PREBUILT.name) or part.startswith(".") for part in rel.parts):
                files.append((f"{folder.name}/{rel.as_posix()}", path))
    return sorted(files)


def source_key(sanitize: bool = False) -> str:
    """The SHA-256 (hex) of what a build of the FMUs reads, with the flags and platform."""
    digest = hashlib.sha256()
    digest.update(repr((build.CFLAGS, build.SANITIZE_FLAGS if sanitize else (), fmpy.platform)).encode())
    for name, path in _source_files():
        digest.update(f"{name}\0".encode())
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()


def cache_root() -> Path:
    """``$SMARTBRAKE_CACHE``, else ``$XDG_CACHE_HOME/smartbrake``, else ``~/.cache/smartbrake``."""
    if os.environ.get("SMARTBRAKE_CACHE"):
        return Path(os.environ["SMARTBRAKE_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "smartbrake"


def _shipped(identifier: str, key: str) -> Path | None:
    path = PREBUILT / f"{identifier}.fmu"
    try:
        if path.is_file() and (PREBUILT / "KEY").read_text().strip() == key:
            return path
    except OSError:
        pass
    return None


def fmu(identifier: str, sanitize: bool = False, fmi_version: int = 2) -> Path:
    """The FMU of one model for the installed sources: shipped, cached, or built now into the cache.

    Parameters
    ----------
    identifier : str
        A model of ``fmu_src/`` (``"HydraulicBrake"``, ``"BrakeController"``).
    sanitize : bool
        The AddressSanitizer and UndefinedBehaviorSanitizer build (never shipped).
    fmi_version : int
        2 (FMI 2.0) or 3 (FMI 3.0, cached beside: ``fmu3/``, never shipped).

    Raises
    ------
    BuildError
        If the FMU has to be built and cannot be (no C compiler, a compile error).
    """
    key = source_key(sanitize)
    if not sanitize and fmi_version == 2 and (shipped := _shipped(identifier, key)) is not None:
        return shipped
    folder = cache_root() / (("fmu" if fmi_version == 2 else f"fmu{fmi_version}") + ("-sanitize" if sanitize else "")) / key[:16]
    path = folder / f"{identifier}.fmu"
    if path.is_file():
        return path
    folder.mkdir(parents=True, exist_ok=True)
    print(f"smartbrake: building {identifier}.fmu into {folder} (once for these sources)", file=sys.stderr)
    # Build beside the cache entry and move it in: a concurrent build of the same key wins or
    # loses whole, never leaves half a file; a build killed by SIGKILL leaves a folder that the
    # next build in this folder reaps (TempFolder).
    with TempFolder("build", folder) as tmp:
        try:
            built = build.build(identifier, tmp, sanitize, fmi_version=fmi_version)
        except BuildError as exc:
            raise BuildError(f"{path}: cannot build it from {build.SRC}: {exc}") from None
        os.replace(built.path, path)
    return path


def fmus(sanitize: bool = False) -> dict[str, Path]:
    """Every model's FMU (:func:`fmu`), by identifier."""
    return {identifier: fmu(identifier, sanitize) for identifier in build.models()}


def ship(dest: Path) -> Path:
    """Build every model into ``dest`` with the key file: the wheel's ``prebuilt/`` (setup.py)."""
    dest.mkdir(parents=True, exist_ok=True)
    for identifier in build.models():
        build.build(identifier, dest)
    (dest / "KEY").write_text(source_key() + "\n")
    return dest

