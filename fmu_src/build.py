"""Build an FMU from ``fmu_src/``: generate from the variable table, compile, zip.

The FMU holds ``modelDescription.xml``, ``binaries/linux64/<id>.so`` and ``sources/``
with every C file needed, so fmpy's source-FMU path (or any importer's) can rebuild the
binary from ``sources/`` alone.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import fmpy

from smartbrake.errors import BuildError
from smartbrake.fmu_src import generate
from smartbrake.fmu_src.vartable import Table, load_table

SRC = Path(__file__).resolve().parent
LAYER = SRC / "fmi"
FMI_HEADERS = Path(fmpy.__file__).resolve().parent / "c-code"

CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden",
          "-Wall", "-Wextra", "-Wpedantic", "-Wshadow", "-Wstrict-prototypes", "-Werror")
SANITIZE_FLAGS = ("-O1", "-g", "-fno-omit-frame-pointer", "-fsanitize=address,undefined",
                  "-fno-sanitize-recover=undefined")

#: A model's inputs from elsewhere: start values for its table (array parameters filled
#: from the controller's default design) and generated C files (name -> text).
DefaultsHook = Callable[[], tuple[Mapping[str, Any], Mapping[str, str]]]
_DEFAULTS: dict[str, DefaultsHook] = {}


def register_defaults(identifier: str, hook: DefaultsHook) -> None:
    """Let a model take start values and generated sources from elsewhere."""
    _DEFAULTS[identifier] = hook


def _model_inputs(identifier: str) -> tuple[Mapping[str, Any], Mapping[str, str]]:
    if identifier == "BrakeController" and identifier not in _DEFAULTS:
        from smartbrake.fmu_src import controller_defaults  # noqa: F401  (registers the hook)
    return _DEFAULTS[identifier]() if identifier in _DEFAULTS else ({}, {})


def models() -> list[str]:
    """Every model that ``fmu_src/`` can build."""
    return sorted(p.parent.name for p in SRC.glob("*/variables.toml"))


@dataclass(frozen=True)
class Built:
    """A built FMU."""

    identifier: str
    path: Path
    sanitized: bool

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.path.read_bytes()).hexdigest()


def table_of(identifier: str) -> Table:
    """The expanded variable table of one model."""
    model_dir = SRC / identifier
    if not (model_dir / "variables.toml").is_file():
        raise BuildError(f"no model {identifier!r} in {SRC} (have: {', '.join(models())})")
    return load_table(model_dir / "variables.toml", _model_inputs(identifier)[0])


def write_sources(identifier: str, dest: Path) -> Table:
    """Write every C file of one model, generated header included, flat into ``dest``."""
    table = table_of(identifier)
    dest.mkdir(parents=True, exist_ok=True)
    for f in sorted(LAYER.glob("*.[ch]")) + sorted((SRC / identifier).glob("*.[ch]")):
        shutil.copy2(f, dest / f.name)
    (dest / "model_vars.h").write_text(generate.header(table))
    for name, text in _model_inputs(identifier)[1].items():
        (dest / name).write_text(text)
    return table


def _compile(sources: Path, table: Table, out: Path, sanitize: bool) -> None:
    cc = os.environ.get("CC", "cc")
    flags = list(CFLAGS) + (list(SANITIZE_FLAGS) if sanitize else [])
    cmd = [cc, *flags, "-I", str(sources), "-I", str(FMI_HEADERS),
           *(str(sources / f) for f in table.source_files), "-o", str(out), "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
    except FileNotFoundError:
        raise BuildError(f"C compiler {cc!r} not found (set CC)") from None
    if proc.returncode != 0:
        raise BuildError(f"compiling {table.identifier} failed:\n{proc.stderr.strip()}")


def build(identifier: str, out_dir: Path, sanitize: bool = False) -> Built:
    """Build ``out_dir/<identifier>.fmu``.

    Parameters
    ----------
    identifier
        The model: a folder of ``fmu_src/`` with a ``variables.toml``.
    out_dir
        Where the FMU lands (created if needed).
    sanitize
        Compile with AddressSanitizer and UndefinedBehaviorSanitizer.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"{identifier}-") as tmp:
        root = Path(tmp)
        table = write_sources(identifier, root / "sources")
        (root / "modelDescription.xml").write_bytes(generate.model_description(table))
        binary_dir = root / "binaries" / fmpy.platform
        binary_dir.mkdir(parents=True)
        _compile(root / "sources", table, binary_dir / f"{identifier}.so", sanitize)
        fmu = out_dir / f"{identifier}.fmu"
        tmp_fmu = fmu.with_suffix(".fmu.part")
        with zipfile.ZipFile(tmp_fmu, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(root.rglob("*")):
                if f.is_file():
                    info = zipfile.ZipInfo(f.relative_to(root).as_posix(), date_time=(2026, 1, 1, 0, 0, 0))
                    info.compress_type = zipfile.ZIP_DEFLATED
                    info.external_attr = 0o644 << 16
                    z.writestr(info, f.read_bytes())
        tmp_fmu.replace(fmu)
    return Built(identifier, fmu, sanitize)


def build_all(out_dir: Path, sanitize: bool = False, progress: Callable[[str], None] | None = None) -> list[Built]:
    """Build every model of ``fmu_src/``."""
    built = []
    for identifier in models():
        b = build(identifier, out_dir, sanitize)
        if progress:
            progress(f"built {b.path}")
        built.append(b)
    return built


def main(argv: list[str] | None = None) -> int:
    """``smartbrake build [MODEL...] [-o DIR] [--sanitize]``."""
    import argparse

    parser = argparse.ArgumentParser(prog="smartbrake build", description="Build the FMUs from fmu_src/.")
    parser.add_argument("models", nargs="*", help=f"models to build (default: all of {', '.join(models())})")
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="output folder (default: build/fmu, or build/fmu-sanitize with --sanitize)")
    parser.add_argument("--sanitize", action="store_true", help="build with ASan and UBSan")
    args = parser.parse_args(argv)
    out = args.output or Path("build") / ("fmu-sanitize" if args.sanitize else "fmu")
    for identifier in args.models or models():
        b = build(identifier, out, args.sanitize)
        print(f"built {b.path}", file=sys.stderr)
    return 0
