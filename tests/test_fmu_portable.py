"""The FMUs as third-party importers meet them (issue 11, defects 1-6): steps at the end of a
run, a standard build description, a rebuilt binary that loads outside Python, old glibc,
and zip entries that are regular files."""

from __future__ import annotations

import re
import shutil
import stat
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from c_harness import HARNESS, binary
from fmpy.build import build_platform_binary
from fmpy.model_description import read_build_description
from fmu_harness import ERROR, OK, Instance, description, status_of
from smartbrake.fmu_src import generate

MODELS = ["HydraulicBrake", "BrakeController"]

#: The newest glibc symbol version a shipped binary may need, per platform: the plant's
#: GLIBC_2.14 (memcpy) on x86_64, the aarch64 port's first release 2.17.
GLIBC_LIMIT = {"linux64": (2, 14), "aarch64-linux": (2, 17)}


# ---------------------------------------------------------------- defect 1: tiny and rounded steps

@pytest.fixture
def controller(fmu_build):
    with Instance(fmu_build("BrakeController"), "CS") as inst:
        inst.initialize()
        inst.set(p_ref=2e6)
        yield inst


def test_a_step_below_the_rounding_of_ts_is_a_no_op(controller):
    """OMSimulator ends a run with a last step of 2.19e-13 s: it returns OK and ticks nothing."""
    controller.fmu.doStep(0.0, 1e-3)
    before = controller.get("u_v", "p_c_hat")
    controller.set(p_c=1e6)
    assert status_of(controller.fmu.doStep, 1e-3, 2.1938e-13) == OK
    assert controller.get("u_v", "p_c_hat") == before
    assert controller.fmu.getRealStatus(2) == pytest.approx(1e-3 + 2.1938e-13, rel=0, abs=1e-18)  # last time


def test_a_float_sum_of_ts_steps_is_that_many_ticks(fmu_build):
    """t1 - t0 of float sums of 0.001 is a multiple of Ts within rounding: the same ticks."""
    t = [0.0]
    for _ in range(300):
        t.append(t[-1] + 0.001)
    h = t[300] - t[100]  # 0.19999999999999907, not 0.2
    assert h != 0.2
    outs = []
    for step in (h, 0.2):
        with Instance(fmu_build("BrakeController"), "CS") as inst:
            inst.initialize()
            inst.set(p_ref=2e6, p_c=0.5e6)
            inst.fmu.doStep(0.0, step)
            outs.append(inst.get("u_v", "p_c_hat", "w1_hat"))
    assert outs[0] == outs[1]


@pytest.mark.parametrize("h", [0.5e-3, 1.5e-3, 2.1938e-13 + 1e-4])
def test_a_truly_fractional_step_is_still_an_error(controller, h):
    controller.log.clear()
    assert status_of(controller.fmu.doStep, 0.0, h) == ERROR
    assert "not a whole multiple of Ts" in " ".join(controller.log.errors())


# ---------------------------------------------------------------- defect 2: buildDescription.xml

@pytest.mark.parametrize("model", MODELS)
def test_build_description_names_sources_includes_and_libm(fmu_build, model):
    fmu = fmu_build(model)
    (config,) = read_build_description(str(fmu), validate=True)  # fmpy validates against the FMI 3 schema
    assert config.modelIdentifier == model
    (files,) = config.sourceFileSets
    assert files.language == "C99"
    with zipfile.ZipFile(fmu) as z:
        names = set(z.namelist())
        text = z.read("sources/buildDescription.xml").decode()
    assert files.sourceFiles == description(fmu).buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert {f"sources/{f}" for f in files.sourceFiles} <= names
    assert re.search(r'<IncludeDirectory name="\."', text)
    assert re.search(r'<Library name="m" external="true"', text)


def _libraries(unzipped: Path) -> list[str]:
    """The libraries of the build description, as an importer reads them."""
    text = (unzipped / "sources" / "buildDescription.xml").read_text()
    return re.findall(r'<Library name="([^"]+)"', text)


@pytest.fixture(scope="module")
def dlopen_check(tmp_path_factory) -> Path:
    """tests/harness/dlopen_check.c, built without libm: a process that has not loaded it."""
    if shutil.which("cc") is None:
        pytest.skip("no C compiler (cc)")
    exe = tmp_path_factory.mktemp("dlopen") / "dlopen_check"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Werror", "-Wl,--as-needed", str(HARNESS / "dlopen_check.c"),
                    "-o", str(exe), "-ldl"], check=True)
    needed = subprocess.run(["readelf", "-d", str(exe)], capture_output=True, text=True, check=True).stdout
    assert "libm.so" not in needed
    return exe


@pytest.mark.parametrize("model", MODELS)
def test_rebuilt_from_sources_loads_with_dlopen_now_outside_python(fmu_build, model, tmp_path, dlopen_check):
    """fmpy.build.build_platform_binary rebuilds from sources/ alone, linking the libraries of
    buildDescription.xml (fmpy's CMake template takes them as CMAKE_C_STANDARD_LIBRARIES);
    the result loads with dlopen(RTLD_NOW) in a C program without libm, which needs the
    binary itself to declare libm."""
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not installed")
    root = tmp_path / "unzipped"
    with zipfile.ZipFile(fmu_build(model)) as z:
        z.extractall(root)
    shutil.rmtree(root / "binaries")
    libs = " ".join(f"-l{lib}" for lib in _libraries(root))
    assert libs == "-lm"
    (tmp_path / "cmake").mkdir()
    build_platform_binary(root.resolve(), build_dir=(tmp_path / "cmake").resolve(),
                          cmake_options={"CMAKE_C_STANDARD_LIBRARIES:STRING": libs})
    so = root / "binaries" / "linux64" / f"{model}.so"
    proc = subprocess.run([str(dlopen_check), str(so)], check=False, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "loaded" in proc.stdout


def test_dlopen_check_sees_an_undefined_libm_symbol(dlopen_check, tmp_path):
    """The checker itself: a library that uses sin without linking libm does not load."""
    src = tmp_path / "nolibm.c"
    src.write_text("#include <math.h>\nvolatile double x = 0.5;\ndouble fmi2Instantiate(void) { return sin(x); }\n")
    so = tmp_path / "nolibm.so"
    subprocess.run(["cc", "-shared", "-fPIC", "-O0", str(src), "-o", str(so)], check=True)
    proc = subprocess.run([str(dlopen_check), str(so)], check=False, capture_output=True, text=True)
    assert proc.returncode != 0 and "sin" in proc.stderr


# ---------------------------------------------------------------- defect 4: old glibc

def _glibc_versions(so: Path) -> set[tuple[int, ...]]:
    out = subprocess.run(["objdump", "-T", str(so)], capture_output=True, text=True, check=True).stdout
    return {tuple(int(x) for x in v.split(".")) for v in re.findall(r"\(GLIBC_([0-9.]+)\)", out)}


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("folder", sorted(GLIBC_LIMIT))
def test_linux_binaries_need_no_newer_glibc_than_the_plant(fmu_build, model, folder):
    if shutil.which("objdump") is None:
        pytest.skip("objdump (binutils) is not installed")
    fmu = fmu_build(model)
    with zipfile.ZipFile(fmu) as z:
        if not any(n.startswith(f"binaries/{folder}/") for n in z.namelist()):
            pytest.skip(f"no binaries/{folder} (its cross compiler is not installed)")
    versions = _glibc_versions(binary(fmu, folder))
    assert versions, "no versioned glibc symbols: not a glibc binary?"
    assert max(versions) <= GLIBC_LIMIT[folder], sorted(versions)


# ---------------------------------------------------------------- defect 6: zip entries

@pytest.mark.parametrize("model", MODELS)
def test_zip_entries_are_regular_files(fmu_build, model):
    with zipfile.ZipFile(fmu_build(model)) as z:
        infos = z.infolist()
    assert infos
    for info in infos:
        mode = info.external_attr >> 16
        assert info.create_system == 3, info.filename
        assert stat.S_ISREG(mode), (info.filename, oct(mode))
        assert stat.S_IMODE(mode) == 0o644, (info.filename, oct(mode))
    if shutil.which("zipinfo"):
        listing = subprocess.run(["zipinfo", str(fmu_build(model))], capture_output=True, text=True,
                                 check=True).stdout
        rows = [line for line in listing.splitlines() if line[:1] in "-?d"]
        assert rows and all(line.startswith("-rw-r--r--") for line in rows), rows[:3]


def test_generated_build_lists_agree_with_the_compiler_command(fmu_build, tmp_path):
    """One list serves the build description and smartbrake's compiler command."""
    from smartbrake.fmu_src import build

    table = build.write_sources("HydraulicBrake", tmp_path)
    cmd = build.compile_command(tmp_path, table, tmp_path / "x.so", build.native_target())
    assert [a for a in cmd if a.startswith("-l")] == [f"-l{lib}" for lib in generate.BUILD_LIBRARIES]
    assert np.all([str(tmp_path / f) in cmd for f in table.source_files])
