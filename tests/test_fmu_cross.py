"""The win64 and aarch64-linux binaries, FMI 2.0 and 3.0, tested where they run: the C harness
(tests/harness/fmu_loop.c, an FMI 2.0 or 3.0 importer) built by mingw runs under wine, built by
the aarch64 cross compiler under qemu-aarch64. The plant alone and the closed loop over 2 s
agree with the FMI 2.0 linux64 run to 1e-12 relative; that run agrees with the same loop driven
through fmpy from Python, and the FMI 3.0 linux build with it to the bit.

Run with -s to see the deviations. Without the cross compiler, wine or qemu, a test skips
and says which is missing."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import c_harness
import numpy as np
import pytest

RTOL = 1e-12
COLUMNS = ("t", "p_c", "p_o", "u_v")
#: The platform folders of (this machine, Windows, ARM) per FMI version.
FOLDERS = {2: ("linux64", "win64", "aarch64-linux"), 3: ("x86_64-linux", "x86_64-windows", "aarch64-linux")}


@pytest.fixture(scope="module")
def fmus_of(fmu_build):
    """FMI version -> (plant, controller) of that version."""
    return lambda version: (fmu_build("HydraulicBrake", fmi_version=version),
                            fmu_build("BrakeController", fmi_version=version))


@pytest.fixture(scope="module")
def fmus(fmu_build) -> tuple[Path, Path]:
    return fmu_build("HydraulicBrake"), fmu_build("BrakeController")


@pytest.fixture(scope="module")
def config(fmus, tmp_path_factory) -> Path:
    return c_harness.write_config(*fmus, tmp_path_factory.mktemp("harness-config"))


@pytest.fixture(scope="module")
def linux64(fmus, config, tmp_path_factory) -> dict[str, np.ndarray]:
    """The harness on this machine with the linux64 binaries: the reference trajectories."""
    if shutil.which("cc") is None:
        pytest.skip("no C compiler (cc)")
    exe = c_harness.compile_harness("cc", config, tmp_path_factory.mktemp("linux64") / "fmu_loop")
    libs = [str(c_harness.binary(f, "linux64")) for f in fmus]
    return {"plant": c_harness.run([str(exe), "plant", libs[0]]), "loop": c_harness.run([str(exe), "loop", *libs])}


def _max_rel(a: np.ndarray, b: np.ndarray) -> float:
    scale = np.maximum(np.abs(b), 1e-300)
    return float(np.max(np.abs(a - b)[b != 0] / scale[b != 0])) if np.any(b != 0) else 0.0


def _compare(label: str, got: np.ndarray, ref: np.ndarray) -> None:
    devs = {name: _max_rel(got[:, k], ref[:, k]) for k, name in enumerate(COLUMNS)}
    print(f"\n{label}: max relative deviation from linux64 " + ", ".join(f"{k} {v:.3g}" for k, v in devs.items()))
    np.testing.assert_array_equal(got[:, 0], ref[:, 0])
    for k in range(1, 4):
        np.testing.assert_allclose(got[:, k], ref[:, k], rtol=RTOL, atol=RTOL * np.max(np.abs(ref[:, k])))


def _has_binary(fmu: Path, folder: str) -> bool:
    with zipfile.ZipFile(fmu) as z:
        return any(n.startswith(f"binaries/{folder}/") for n in z.namelist())


@pytest.mark.parametrize("run", ["plant", "loop"])
def test_the_harness_agrees_with_fmpy(fmus, linux64, run):
    """The C harness is a faithful importer: the same loop through fmpy gives the same numbers."""
    ref = c_harness.fmpy_loop(*fmus, closed=run == "loop")
    np.testing.assert_array_equal(linux64[run], ref)
    assert np.max(ref[:, 1]) > 5e5  # the caliper pressure responds (p_c in Pa)
    if run == "loop":
        assert 7.0 < np.median(ref[1000:, 3]) <= 10.0  # closed loop: the controller drives the valve


@pytest.mark.parametrize("run", ["plant", "loop"])
def test_the_fmi3_build_equals_the_fmi2_build_on_linux(fmus_of, config, linux64, tmp_path, run):
    if shutil.which("cc") is None:
        pytest.skip("no C compiler (cc)")
    exe = c_harness.compile_harness("cc", config, tmp_path / "fmu_loop3", fmi_version=3)
    libs = [str(c_harness.binary(f, "x86_64-linux")) for f in fmus_of(3)]
    got = c_harness.run([str(exe), run, *libs[: 1 if run == "plant" else 2]])
    np.testing.assert_array_equal(got, linux64[run])


@pytest.fixture(scope="module")
def wine_prefix(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("wineprefix")


@pytest.mark.parametrize("version", sorted(FOLDERS))
@pytest.mark.parametrize("run", ["plant", "loop"])
def test_win64_dlls_under_wine(fmus_of, config, linux64, wine_prefix, tmp_path, run, version):
    fmus, folder = fmus_of(version), FOLDERS[version][1]
    cc, wine = c_harness.tool("x86_64-w64-mingw32-gcc"), c_harness.tool("wine") or c_harness.tool("wine64")
    if cc is None:
        pytest.skip("no x86_64-w64-mingw32-gcc (Debian gcc-mingw-w64-x86-64): cannot build the win64 harness")
    if wine is None:
        pytest.skip("no wine (Debian wine64): cannot run the win64 DLLs")
    if not all(_has_binary(f, folder) for f in fmus):
        pytest.skip(f"the FMUs have no binaries/{folder} (built without mingw)")
    exe = c_harness.compile_harness(cc, config, tmp_path / "fmu_loop.exe", fmi_version=version)
    dlls = []
    for f in fmus:  # next to the program: wine resolves plain file names from its folder
        dll = c_harness.binary(f, folder)
        shutil.copy2(dll, tmp_path / dll.name)
        dlls.append(dll.name)
    got = c_harness.run([wine, str(exe), run, *dlls[: 1 if run == "plant" else 2]],
                        env={"WINEPREFIX": str(wine_prefix), "WINEDEBUG": "-all",
                             "TMPDIR": str(wine_prefix)},  # wine's server folder, else left in the system's
                        cwd=tmp_path)
    _compare(f"FMI {version} {folder} under wine, {run}", got, linux64[run])


@pytest.mark.parametrize("version", sorted(FOLDERS))
@pytest.mark.parametrize("run", ["plant", "loop"])
def test_aarch64_libraries_under_qemu(fmus_of, config, linux64, tmp_path, run, version):
    fmus, folder = fmus_of(version), FOLDERS[version][2]
    cc, qemu = c_harness.tool("aarch64-linux-gnu-gcc"), c_harness.tool("qemu-aarch64")
    if cc is None:
        pytest.skip("no aarch64-linux-gnu-gcc (Debian gcc-aarch64-linux-gnu): cannot build the aarch64 harness")
    if qemu is None:
        pytest.skip("no qemu-aarch64 (Debian qemu-user): cannot run the aarch64 libraries")
    sysroot = Path("/usr/aarch64-linux-gnu")
    if not (sysroot / "lib").is_dir():
        pytest.skip(f"no aarch64 C library at {sysroot} (Debian libc6-arm64-cross)")
    if not all(_has_binary(f, folder) for f in fmus):
        pytest.skip(f"the FMUs have no binaries/{folder} (built without the aarch64 cross compiler)")
    exe = c_harness.compile_harness(cc, config, tmp_path / "fmu_loop", fmi_version=version)
    libs = [str(c_harness.binary(f, folder)) for f in fmus]
    got = c_harness.run([qemu, "-L", str(sysroot), str(exe), run, *libs[: 1 if run == "plant" else 2]])
    _compare(f"FMI {version} {folder} under qemu, {run}", got, linux64[run])
