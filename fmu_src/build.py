"""Build an FMU from ``fmu_src/``: generate from the variable table, compile, zip.

The FMU holds ``modelDescription.xml``, a binary per platform whose compiler is present
(``binaries/linux64/<id>.so``, ``binaries/win64/<id>.dll``, ``binaries/aarch64-linux/<id>.so``)
and ``sources/`` with every C file needed and ``sources/buildDescription.xml``, so fmpy's
source-FMU path (or any importer's) can rebuild the binary from ``sources/`` alone.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import stat
import subprocess
import sys
import zipfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import fmpy

from smartbrake.arguments import Parser, WholeNumber
from smartbrake.errors import BuildError
from smartbrake.fmu_src import controller_defaults, generate
from smartbrake.fmu_src.vartable import SRC, Table, load_table
from smartbrake.tempdirs import TempFolder

LAYER = SRC / "fmi"
#: The FMI layer of each standard version: the files copied into ``sources/`` beside the
#: model's own. Both share fmu_model.h, the model-facing API, so model.c is compiled as it is,
#: fmu_states.h, the models' continuous states from one list, and layer_common.h, what the
#: two layers do alike.
_SHARED = (LAYER / "fmu_model.h", LAYER / "fmu_states.h", LAYER / "layer_common.h")
LAYER_FILES = {
    2: (*_SHARED, LAYER / "fmi_layer.h", LAYER / "fmi_layer.c"),
    3: (*_SHARED, SRC / "fmi3" / "fmi_layer.h", SRC / "fmi3" / "fmi_layer.c"),
}
FMI_VERSIONS = tuple(LAYER_FILES)
FMI_HEADERS = Path(fmpy.__file__).resolve().parent / "c-code"

CFLAGS = ("-std=c99", "-O2", "-shared",
          "-Wall", "-Wextra", "-Wpedantic", "-Wshadow", "-Wstrict-prototypes", "-Werror")
SANITIZE_FLAGS = ("-O1", "-g", "-fno-omit-frame-pointer", "-fsanitize=address,undefined",
                  "-fno-sanitize-recover=undefined")

#: A model's inputs from elsewhere: start values for its table (array parameters filled
#: from the controller's default design) and generated C files (name -> text).
ModelInputs = Callable[[], tuple[Mapping[str, Any], Mapping[str, str]]]
MODEL_INPUTS: Mapping[str, ModelInputs] = {"BrakeController": controller_defaults.controller_inputs}


def _model_inputs(identifier: str) -> tuple[Mapping[str, Any], Mapping[str, str]]:
    return MODEL_INPUTS[identifier]() if identifier in MODEL_INPUTS else ({}, {})


@dataclass(frozen=True)
class Target:
    """A platform the FMUs carry a binary for, and the compiler that builds it."""

    folder: str                 #: the platform folder under ``binaries/`` (FMI 2.0 names)
    folder3: str                #: the platform folder of FMI 3.0 (architecture-os tuples)
    compiler: str               #: the compiler's command, unless the environment names another
    compiler_env: str           #: the environment variable that names another compiler
    suffix: str                 #: of the shared library: ``.so`` or ``.dll``
    flags: tuple[str, ...]      #: on top of CFLAGS
    package: str                #: the Debian package of the compiler, for the note when it is missing


TARGETS = (
    Target("linux64", "x86_64-linux", "cc", "CC", ".so", ("-fPIC", "-fvisibility=hidden", "-DFMU_GLIBC_COMPAT"), "gcc"),
    Target("win64", "x86_64-windows", "x86_64-w64-mingw32-gcc", "CC_WIN64", ".dll", ("-static-libgcc",),
           "gcc-mingw-w64-x86-64"),
    Target("aarch64-linux", "aarch64-linux", "aarch64-linux-gnu-gcc", "CC_AARCH64", ".so",
           ("-fPIC", "-fvisibility=hidden", "-DFMU_GLIBC_COMPAT"), "gcc-aarch64-linux-gnu"),
)


def target(folder: str) -> Target:
    """The target of one platform folder."""
    for t in TARGETS:
        if t.folder == folder:
            return t
    raise BuildError(f"no platform {folder!r} (have: {', '.join(t.folder for t in TARGETS)})")


def native_target() -> Target:
    """The target of this machine: its binary is built with ``$CC`` (default ``cc``)."""
    t = target(fmpy.platform)
    return Target(t.folder, t.folder3, "cc", "CC", t.suffix, t.flags, t.package)


def compiler_of(t: Target) -> str | None:
    """The compiler command of a target, or None when it is not installed."""
    cc = os.environ.get(t.compiler_env, t.compiler)
    return cc if shutil.which(cc) else None


def available_targets(note: Callable[[str], None] | None = None) -> list[Target]:
    """The native target and every cross target whose compiler is installed; ``note`` gets a
    line for each cross compiler that is missing."""
    native = native_target()
    out = [native]
    for t in TARGETS:
        if t.folder == native.folder:
            continue
        if compiler_of(t):
            out.append(t)
        elif note:
            note(f"note: no {t.compiler} (Debian package {t.package}, or set {t.compiler_env}): "
                 f"no binaries/{t.folder}")
    return out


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


def write_sources(identifier: str, dest: Path, fmi_version: int = 2) -> Table:
    """Write every C file of one model, the FMI layer of ``fmi_version`` and the generated
    header included, flat into ``dest``."""
    table = table_of(identifier)
    if fmi_version not in LAYER_FILES:
        raise BuildError(f"FMI version {fmi_version} is not one of {', '.join(map(str, FMI_VERSIONS))}")
    dest.mkdir(parents=True, exist_ok=True)
    for f in list(LAYER_FILES[fmi_version]) + sorted((SRC / identifier).glob("*.[ch]")):
        shutil.copy2(f, dest / f.name)
    (dest / "model_vars.h").write_text(generate.header(table))
    for name, text in _model_inputs(identifier)[1].items():
        (dest / name).write_text(text)
    (dest / "buildDescription.xml").write_bytes(generate.build_description(table))
    return table


def compile_command(sources: Path, table: Table, out: Path, t: Target, sanitize: bool = False,
                    extra: tuple[str, ...] = ()) -> list[str]:
    """The compiler command line for one target: the sources, include directories,
    definitions and libraries of ``sources/buildDescription.xml`` (one list serves both)."""
    cc = compiler_of(t) or os.environ.get(t.compiler_env, t.compiler)
    flags = [*CFLAGS, *t.flags, *(SANITIZE_FLAGS if sanitize else ()), *extra]
    # the standard FMI headers as system headers: their warnings (fmi3FunctionTypes.h's "()") are not ours
    return [cc, *flags, *(f"-I{sources / d}" for d in generate.BUILD_INCLUDE_DIRS), "-isystem", str(FMI_HEADERS),
            *(f"-D{k}={v}" for k, v in generate.BUILD_DEFINITIONS.items()),
            *(str(sources / f) for f in table.source_files), "-o", str(out),
            *(f"-l{lib}" for lib in generate.BUILD_LIBRARIES)]


def _compile(sources: Path, table: Table, out: Path, sanitize: bool, t: Target | None = None) -> None:
    t = t or native_target()
    cmd = compile_command(sources, table, out, t, sanitize)
    cc = cmd[0]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
    except FileNotFoundError:
        raise BuildError(f"C compiler {cc!r} not found (set CC)") from None
    if proc.returncode != 0:
        raise BuildError(f"compiling {table.identifier} failed:\n{proc.stderr.strip()}")


def build(identifier: str, out_dir: Path, sanitize: bool = False, targets: list[Target] | None = None,
          fmi_version: int = 2) -> Built:
    """Build ``out_dir/<identifier>.fmu``.

    Parameters
    ----------
    identifier
        The model: a folder of ``fmu_src/`` with a ``variables.toml``.
    out_dir
        Where the FMU lands (created if needed).
    sanitize
        Compile with AddressSanitizer and UndefinedBehaviorSanitizer (the native binary only).
    targets
        The platforms to build binaries for (default: every one whose compiler is present).
    fmi_version
        2 (FMI 2.0) or 3 (FMI 3.0): the same model code and variable table, the layer and
        ``modelDescription.xml`` of that version.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    with TempFolder("build") as root:  # a build killed by SIGKILL leaves a folder the next one reaps
        table = write_sources(identifier, root / "sources", fmi_version)
        (root / "modelDescription.xml").write_bytes(generate.model_description(table, fmi_version))
        for t in [native_target()] if sanitize else (targets or available_targets()):
            binary_dir = root / "binaries" / (t.folder if fmi_version == 2 else t.folder3)
            binary_dir.mkdir(parents=True)
            _compile(root / "sources", table, binary_dir / f"{identifier}{t.suffix}", sanitize, t)
        fmu = out_dir / f"{identifier}.fmu"
        tmp_fmu = fmu.with_suffix(".fmu.part")
        write_zip(root, tmp_fmu)
        tmp_fmu.replace(fmu)
    return Built(identifier, fmu, sanitize)


#: The external attributes of a zip entry: a regular file (S_IFREG), rw-r--r--, so that
#: ``zipinfo`` and unzip show ``-rw-r--r--`` and not ``?rw-r--r--``.
ZIP_FILE_ATTRIBUTES = (stat.S_IFREG | 0o644) << 16


def write_zip(root: Path, dest: Path) -> None:
    """Zip every file under ``root`` into ``dest``: sorted, fixed dates, regular-file entries."""
    with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as z:
        for f in sorted(root.rglob("*")):
            if f.is_file():
                info = zipfile.ZipInfo(f.relative_to(root).as_posix(), date_time=(2026, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.create_system = 3  # Unix: the attributes below are st_mode bits
                info.external_attr = ZIP_FILE_ATTRIBUTES
                z.writestr(info, f.read_bytes())


def build_all(out_dir: Path, sanitize: bool = False, progress: Callable[[str], None] | None = None,
              fmi_version: int = 2) -> list[Built]:
    """Build every model of ``fmu_src/``."""
    built = []
    targets = [native_target()] if sanitize else available_targets(progress)
    for identifier in models():
        b = build(identifier, out_dir, sanitize, targets, fmi_version)
        if progress:
            progress(f"built {b.path}")
        built.append(b)
    return built


def output_dir(fmi_version: int, sanitize: bool, output: Path | None = None) -> Path:
    """Where ``smartbrake build`` puts the FMUs: build/fmu, build/fmu3 (and -sanitize);
    with ``-o DIR``, FMI 2.0 in DIR and FMI 3.0 in DIR/fmi3."""
    if output is not None:
        return output if fmi_version == 2 else output / "fmi3"
    return Path("build") / (("fmu" if fmi_version == 2 else "fmu3") + ("-sanitize" if sanitize else ""))


def main(argv: list[str] | None = None) -> int:
    """``smartbrake build [MODEL...] [-o DIR] [--sanitize] [--fmi-version 2|3]``."""
    parser = Parser(prog="smartbrake build", description="Build the FMUs from fmu_src/.")
    parser.add_argument("models", nargs="*", help=f"models to build (default: all of {', '.join(models())})")
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="output folder (default: build/fmu and build/fmu3, or build/fmu-sanitize and "
                             "build/fmu3-sanitize with --sanitize; with -o DIR, FMI 3.0 goes to DIR/fmi3)")
    parser.add_argument("--sanitize", action="store_true", help="build with ASan and UBSan")
    parser.add_argument("--fmi-version", type=WholeNumber("an FMI version"), choices=FMI_VERSIONS, action="append",
                        default=None,
                        help="the FMI version to build, 2 or 3 (repeatable; default: both)")
    args = parser.parse_args(argv)
    targets = [native_target()] if args.sanitize else available_targets(lambda line: print(line, file=sys.stderr))
    for version in args.fmi_version or FMI_VERSIONS:
        out = output_dir(version, args.sanitize, args.output)
        for identifier in args.models or models():
            b = build(identifier, out, args.sanitize, targets, version)
            print(f"built {b.path}", file=sys.stderr)
    return 0
