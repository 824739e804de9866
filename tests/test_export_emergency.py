"""The emergency stop's four FMUs as an SSP archive and an OSP structure, run unchanged in
libcosim and Ecos against the project's master (``algorithm="jacobi"``: every engine
delivers a connected value one step late), and the comparison shown to tell the
algorithms apart. The row alignment is that of ``test_export_engines.py``: libcosim's
sample n and Ecos's time after n steps are the master's row n."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd

from smartbrake.errors import InputError
from smartbrake.fmu_src.plant_defaults import U_ZERO
from smartbrake.master.export import write_osp, write_ssp
from smartbrake.scenarios import emergency

STEP, STEP_NS, DURATION, N = 1e-3, 1_000_000, 1.5, 1500
KIND = "smart"
#: slot -> outputs compared (the speeds, the shaft torque, the pressure and the supervisor's reference)
COMPARED = {"drivetrain": ("disc_speed", "lss_torque"), "plant": ("p_c",), "brake": ("p_ref",)}
SCALE = {"disc_speed": 1.0, "lss_torque": 4.18e6, "p_c": 1e6, "p_ref": 1e6}  # nominal magnitudes, SI
TOLERANCE = 1e-9  # relative to SCALE


@pytest.fixture(scope="module")
def fmus(fmu_build):
    return {k: fmu_build(k) for k in ("Drivetrain", "HydraulicBrake", "BrakeController", "BrakeSupervisor")}


@pytest.fixture(scope="module")
def turbine():
    return emergency.turbines()["nrel-5mw"]


@pytest.fixture(scope="module")
def system(fmus, turbine):
    return emergency.export_system(fmus, turbine, KIND, DURATION)


@pytest.fixture(scope="module")
def ssp(system, tmp_path_factory) -> Path:
    return write_ssp(system, tmp_path_factory.mktemp("export") / "emergency.ssp")


@pytest.fixture(scope="module")
def osp(system, tmp_path_factory) -> Path:
    return write_osp(system, tmp_path_factory.mktemp("export") / "osp")


def _master(fmus, turbine, algorithm) -> dict[str, np.ndarray]:
    signals = {"aero_torque": np.zeros(N + 1), "generator_torque": np.zeros(N + 1),
               "u_v_open_loop": np.full(N + 1, U_ZERO)}
    r = emergency.loop(fmus, STEP, algorithm).run(DURATION, signals, emergency.export_parameters(turbine, KIND))
    return {f"{slot}.{name}": r[f"{slot}.{name}"] for slot, names in COMPARED.items() for name in names}


@pytest.fixture(scope="module")
def jacobi(fmus, turbine):
    return _master(fmus, turbine, "jacobi")


@pytest.fixture(scope="module")
def gauss_seidel(fmus, turbine):
    return _master(fmus, turbine, "gauss-seidel")


def _agree(rows: np.ndarray, values: dict[str, np.ndarray], jacobi, gauss_seidel) -> None:
    assert len(rows) >= N and rows.min() == 0 and rows.max() == N
    apart = 0.0
    for key, v in values.items():
        scale = SCALE[key.split(".")[1]]
        err = np.max(np.abs(v - jacobi[key][rows])) / scale
        assert err < TOLERANCE, f"{key} differs from the master's jacobi run by {err:.3g} of {scale:g}"
        apart = max(apart, np.max(np.abs(v - gauss_seidel[key][rows])) / scale)
    assert apart > 1e3 * TOLERANCE  # the comparison can tell the algorithms apart
    # a real stop: the smart brake rose after the trip and the disc slowed
    assert values["brake.p_ref"][-1] > 0.5e6 and values["drivetrain.disc_speed"][-1] < values["drivetrain.disc_speed"][0]


def test_the_archive_holds_four_fmus_wired_as_the_loop(ssp: Path) -> None:
    with zipfile.ZipFile(ssp) as z:
        names = set(z.namelist())
    assert {f"resources/{k}.fmu" for k in ("Drivetrain", "HydraulicBrake", "BrakeController", "BrakeSupervisor")} <= names
    ssd = read_ssd(str(ssp), validate=True)  # against the SSP 1.0 schema
    assert sorted(c.name for c in ssd.system.elements) == sorted(emergency.SLOTS)
    wired = {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections}
    assert wired == set(emergency.CONNECTIONS)


def test_a_connected_input_cannot_take_a_start_value(fmus, turbine, monkeypatch) -> None:
    monkeypatch.setattr(emergency, "export_parameters",
                        lambda t, k: {"plant": {"shaft_speed": 1.0}, "brake": {}, "controller": {}, "drivetrain": {}})
    with pytest.raises(InputError, match=r"plant.shaft_speed is driven by a connection"):
        emergency.export_system(fmus, turbine, KIND, DURATION)


def _libcosim(execution) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    observer = CosimObserver.create_time_series(buffer_size=N + 10)
    execution.add_observer(observer)
    refs = {}
    for slot, names in COMPARED.items():
        index = execution.slave_index_from_instance_name(slot)
        vrs = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
        for name in names:
            refs[f"{slot}.{name}"] = (index, vrs[name])
            assert observer.start_time_series(index, vrs[name], CosimVariableType.REAL)
    assert execution.step(N)
    values, steps = {}, None
    for key, (index, vr) in refs.items():
        # libcosimpy 0.0.6 loses the last sample of a read that includes step 0: read it apart
        _, s0, v0 = observer.time_series_real_samples(index, vr, 0, 2)
        _, s1, v1 = observer.time_series_real_samples(index, vr, 1, N)
        steps = [*s0[:1], *s1]
        values[key] = np.array([*v0[:1], *v1])
    assert steps == list(range(N + 1))
    return np.arange(N + 1), values


def test_libcosim_runs_the_ssp_archive_like_the_masters_jacobi(ssp: Path, jacobi, gauss_seidel) -> None:
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution

    rows, values = _libcosim(CosimExecution.from_ssp_file(str(ssp), STEP_NS))
    _agree(rows, values, jacobi, gauss_seidel)


def test_libcosim_runs_the_osp_structure_like_the_masters_jacobi(osp: Path, jacobi, gauss_seidel) -> None:
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution

    rows, values = _libcosim(CosimExecution.from_osp_config_file(str(osp.parent)))
    _agree(rows, values, jacobi, gauss_seidel)


def test_ecos_runs_the_ssp_archive_like_the_masters_jacobi(ssp: Path, jacobi, gauss_seidel, ecospy) -> None:
    EcosSimulation = ecospy.EcosSimulation

    keys = [f"{slot}.{name}" for slot, names in COMPARED.items() for name in names]
    sim = EcosSimulation(ssp_path=str(ssp), step_size=STEP)
    try:
        assert sim.init(parameter_set="smartbrake")
        assert sim.get_integer("brake::strategy") == 3  # the parameter set reached the supervisor
        samples = []
        for k in range(N + 1):
            if k:
                sim.step(1)
            samples.append([sim.get_time(), *(sim.get_real(key.replace(".", "::")) for key in keys)])
        sim.terminate()
    finally:
        sim.free()
    a = np.array(samples)
    rows = np.rint(a[:, 0] / STEP).astype(int)
    assert np.max(np.abs(a[:, 0] - rows * STEP)) < 1e-9
    _agree(rows, {key: a[:, j + 1] for j, key in enumerate(keys)}, jacobi, gauss_seidel)
