"""HydraulicBrake as an FMU: validator, exported API, the source-FMU path, a second importer
(libcosim), and the warning-free builds."""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from fmu_harness import Instance, cs_run, unpack

# Every function of the FMI 2.0 C API (fmi2Functions.h): common, ME and CS.
FMI2_API = {
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate", "fmi2FreeInstance",
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
    "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal",
    "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative",
    # Model Exchange
    "fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode", "fmi2CompletedIntegratorStep",
    "fmi2SetTime", "fmi2SetContinuousStates", "fmi2GetDerivatives", "fmi2GetEventIndicators",
    "fmi2GetContinuousStates", "fmi2GetNominalsOfContinuousStates",
    # Co-Simulation
    "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives", "fmi2DoStep", "fmi2CancelStep",
    "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus", "fmi2GetStringStatus",
}
assert len(FMI2_API) == 44


def exported(so: Path) -> set[str]:
    """The dynamic symbols a shared library defines (nm -D --defined-only)."""
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
    return {line.split()[-1] for line in out.splitlines() if line.strip() and line.split()[1] in "TtDdBbRrWwVvi"}


def binary(unzipped: Path) -> Path:
    return next((unzipped / "binaries").glob("*/HydraulicBrake.so"))


def test_validator_reports_nothing(plant_fmu):
    assert validate_fmu(str(plant_fmu)) == []


def test_exports_exactly_the_fmi2_api(plant_fmu):
    names = exported(binary(unpack(plant_fmu)))
    assert names >= FMI2_API, sorted(FMI2_API - names)
    assert names - FMI2_API == set()


def test_fmu_is_both_binary_and_source(plant_fmu):
    with zipfile.ZipFile(plant_fmu) as z:
        files = set(z.namelist())
    assert "modelDescription.xml" in files
    assert {"sources/fmi_layer.c", "sources/model.c", "sources/model_vars.h", "sources/fmi_layer.h",
            "sources/model.h"} <= files


def _build_from_sources(plant_fmu: Path, dest: Path) -> Path:
    """Unzip, strip binaries/, rebuild with fmpy's CMake source path, zip again."""
    from fmpy.build import build_platform_binary

    if shutil.which("cmake") is None:
        pytest.skip("cmake is not installed")
    root = dest / "unzipped"
    with zipfile.ZipFile(plant_fmu) as z:
        z.extractall(root)
    shutil.rmtree(root / "binaries")
    (dest / "cmake").mkdir()
    build_platform_binary(root.resolve(), build_dir=(dest / "cmake").resolve())
    out = dest / "rebuilt.fmu"
    with zipfile.ZipFile(out, "w") as z:
        for f in sorted(root.rglob("*")):
            if f.is_file():
                z.write(f, f.relative_to(root).as_posix())
    return out


def _valve_step(fmu: Path) -> dict[str, np.ndarray]:
    with Instance(fmu, "CS") as inst:
        inst.initialize(valve_order=2, shaft_speed=20.0)
        return cs_run(inst, 0.5, 1e-3, ["p_c", "p_o", "w2"], [(0.1, {"u_v": 9.0}), (0.3, {"u_v": 8.0})])


@pytest.fixture(scope="module")
def rebuilt(plant_fmu, tmp_path_factory) -> Path:
    """The FMU with its binary rebuilt by fmpy from sources/ alone."""
    return _build_from_sources(plant_fmu, tmp_path_factory.mktemp("source-fmu"))


def test_source_fmu_rebuilds_and_simulates_identically(plant_fmu, rebuilt):
    assert validate_fmu(str(rebuilt)) == []
    so = binary(unpack(rebuilt))
    assert exported(so) >= FMI2_API
    a, b = _valve_step(plant_fmu), _valve_step(rebuilt)
    for name in ("p_c", "p_o", "w2"):
        # different compiler flags (-O2 vs CMake Release -O3): equal to rounding
        np.testing.assert_allclose(b[name], a[name], rtol=1e-12, atol=1e-6)
    assert np.max(np.abs(a["p_c"])) > 1e5


def test_source_fmu_rebuild_exports_only_the_fmi2_api(rebuilt):
    """The sources themselves must hide the layer's internals, not only our build's
    -fvisibility=hidden: an importer's CMake build has no such flag."""
    names = exported(binary(unpack(rebuilt)))
    assert names - FMI2_API == set()


# ---------------------------------------------------------------- a second importer: libcosim

def test_libcosim_runs_the_fmu_like_fmpy(plant_fmu):
    libcosimpy = pytest.importorskip("libcosimpy")
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    assert libcosimpy is not None
    # libcosim crashes on an FMU it cannot load: validate first
    assert validate_fmu(str(plant_fmu)) == []
    log_output_level(CosimLogLevel.WARNING)
    step_ns = 1_000_000
    ex = CosimExecution.from_step_size(step_ns)
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=str(plant_fmu), instance_name="plant"))
    variables = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}
    observer = CosimObserver.create_time_series()
    ex.add_observer(observer)
    override = CosimManipulator.create_override()
    ex.add_manipulator(override)
    assert observer.start_time_series(idx, variables["p_c"], CosimVariableType.REAL)
    assert ex.step(100)  # to t = 0.1 s
    assert override.slave_real_values(idx, [variables["u_v"]], [9.0])
    assert ex.step(500)  # to t = 0.6 s
    t_ns, _, p_c = observer.time_series_real_samples(idx, variables["p_c"], 1, 600)
    assert len(p_c) == 600 and t_ns[-1] == 600 * step_ns
    p_c = np.array(p_c)

    with Instance(plant_fmu, "CS") as inst:
        inst.initialize()
        ref = cs_run(inst, 0.6, 1e-3, ["p_c"], [(0.1, {"u_v": 9.0})])
    np.testing.assert_allclose(np.array(t_ns) * 1e-9, ref["time"][1:], rtol=0, atol=1e-12)
    np.testing.assert_allclose(p_c, ref["p_c"][1:], rtol=1e-6, atol=1e-6 * np.max(ref["p_c"]))
    assert p_c[-1] > 0.6e6


# ---------------------------------------------------------------- warning-free builds

def test_every_fmu_builds_with_warnings_as_errors(tmp_path):
    from smartbrake.fmu_src import build as b

    flags = set(b.CFLAGS)
    assert {"-Wall", "-Wextra", "-Werror"} <= flags
    for identifier in b.models():
        for sanitize in (False, True):
            built = b.build(identifier, tmp_path / ("san" if sanitize else "plain"), sanitize=sanitize)
            assert built.path.is_file()
