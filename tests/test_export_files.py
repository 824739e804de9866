"""``smartbrake export``: the SSP archive and the OSP structure as files, and the command line."""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest
from fmpy.ssp.ssd import read_ssd, read_ssv

from smartbrake.cli import main as smartbrake
from smartbrake.errors import FMUError, InputError
from smartbrake.master.export import ClosedLoopSystem, fmpy_parameter_set, main, typed_value, write_osp, write_ssp
from smartbrake.master.fmu_check import PLANT_CONTRACT, check_fmu

OSP_NS = {"o": "http://opensimulationplatform.com/MSMI/OSPSystemStructure"}


@pytest.fixture(scope="module")
def fmus(fmu_build) -> tuple[Path, Path]:
    return fmu_build("HydraulicBrake"), fmu_build("BrakeController")


def _system(fmus: tuple[Path, Path], **parameters: dict) -> ClosedLoopSystem:
    return ClosedLoopSystem(fmus[0], fmus[1], step=2e-3, p_ref=0.7e6, shaft_speed=30.0,
                            parameters=parameters, stop_time=3.0)


def test_the_ssp_archive_is_valid_ssp_1_0_with_both_fmus(fmus, tmp_path: Path) -> None:
    ssp = write_ssp(_system(fmus, controller={"mode": 1}, plant={"k_pc": "45", "supply_limit": "true"}),
                    tmp_path / "a.ssp")
    with zipfile.ZipFile(ssp) as z:
        assert sorted(z.namelist()) == ["SystemStructure.ssd", "resources/BrakeController.fmu",
                                        "resources/HydraulicBrake.fmu", "resources/controller.ssv",
                                        "resources/plant.ssv"]
        assert z.read("resources/HydraulicBrake.fmu") == fmus[0].read_bytes()
        assert z.read("resources/BrakeController.fmu") == fmus[1].read_bytes()
    ssd = read_ssd(str(ssp), validate=True)  # against the SSP 1.0 schema
    assert ssd.version == "1.0"
    components = {c.name: c for c in ssd.system.elements}
    assert set(components) == {"plant", "controller"}
    assert components["plant"].source == "resources/HydraulicBrake.fmu"
    connections = {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections}
    assert connections == {("plant", "p_c", "controller", "p_c"), ("plant", "p_o", "controller", "p_o"),
                           ("controller", "u_v", "plant", "u_v")}
    # only connected inputs are connectors: the external signals stay start values
    inputs = {(c.name, k.name) for c in components.values() for k in c.connectors if k.kind == "input"}
    assert inputs == {("controller", "p_c"), ("controller", "p_o"), ("plant", "u_v")}
    values = {p.name: (p.type, p.value) for p in read_ssv(str(ssp), resource="resources/controller.ssv").parameters}
    assert values == {"p_ref": ("Real", "700000.0"), "shaft_speed": ("Real", "30.0"),
                      "u_v_open_loop": ("Real", "7.0"), "mode": ("Integer", "1")}
    values = {p.name: (p.type, p.value) for p in read_ssv(str(ssp), resource="resources/plant.ssv").parameters}
    assert values == {"shaft_speed": ("Real", "30.0"), "k_pc": ("Real", "45.0"), "supply_limit": ("Boolean", "true")}
    text = zipfile.ZipFile(ssp).read("SystemStructure.ssd").decode()
    assert 'baseStepSize="0.002"' in text and 'stopTime="3.0"' in text


def test_fmpy_parameter_set_prefixes_the_component_names(fmus, tmp_path: Path) -> None:
    ssp = write_ssp(_system(fmus, controller={"mode": 0}), tmp_path / "a.ssp")
    names = {p.name: p.value for p in fmpy_parameter_set(ssp).parameters}
    assert names["controller.mode"] == "0" and names["plant.shaft_speed"] == "30.0"


def test_the_osp_structure_has_simulators_initial_values_and_connections(fmus, tmp_path: Path) -> None:
    xml = write_osp(_system(fmus, controller={"mode": 1}), tmp_path / "osp")
    assert (tmp_path / "osp" / "HydraulicBrake.fmu").read_bytes() == fmus[0].read_bytes()
    assert (tmp_path / "osp" / "BrakeController.fmu").read_bytes() == fmus[1].read_bytes()
    root = ET.parse(xml).getroot()
    assert root.find("o:BaseStepSize", OSP_NS).text == "0.002"
    sims = {s.get("name"): s for s in root.findall("o:Simulators/o:Simulator", OSP_NS)}
    assert {n: s.get("source") for n, s in sims.items()} == {"plant": "HydraulicBrake.fmu",
                                                             "controller": "BrakeController.fmu"}
    initial = {(n, v.get("variable")): (v[0].tag.split("}")[1], v[0].get("value"))
               for n, s in sims.items() for v in s.findall("o:InitialValues/o:InitialValue", OSP_NS)}
    assert initial[("controller", "mode")] == ("Integer", "1")
    assert initial[("controller", "p_ref")] == ("Real", "700000.0")
    assert initial[("plant", "shaft_speed")] == ("Real", "30.0")
    pairs = [tuple((v.get("simulator"), v.get("name")) for v in c) for c in root.findall("o:Connections/o:VariableConnection", OSP_NS)]
    assert sorted(pairs) == sorted([(("plant", "p_c"), ("controller", "p_c")), (("plant", "p_o"), ("controller", "p_o")),
                                    (("controller", "u_v"), ("plant", "u_v"))])


@pytest.mark.parametrize("parameters, message", [
    ({"plant": {"nope": 1.0}}, "has no variable 'nope'"),
    ({"plant": {"p_c": 1.0}}, "is output"),
    ({"controller": {"p_c": 1.0}}, "driven by a connection"),
    ({"plant": {"u_v": 8.0}}, "driven by a connection"),
    ({"controller": {"mode": "1.5"}}, "not a valid Integer"),
    ({"plant": {"k_pc": "fast"}}, "k_pc = 'fast': "),  # read as a quantity, like a scenario value
    ({"plant": {"supply_limit": "maybe"}}, "not a valid Boolean"),
    ({"rig": {"x": 1.0}}, "unknown slot"),
])
def test_bad_parameters_are_refused_in_one_line(fmus, tmp_path: Path, parameters, message) -> None:
    with pytest.raises(InputError, match=message) as info:
        write_ssp(ClosedLoopSystem(fmus[0], fmus[1], parameters=parameters), tmp_path / "a.ssp")
    assert "\n" not in str(info.value)
    assert not (tmp_path / "a.ssp").exists()


def test_an_fmu_without_its_binary_is_refused_before_anything_is_written(fmus, tmp_path: Path) -> None:
    broken = tmp_path / "HydraulicBrake.fmu"
    with zipfile.ZipFile(fmus[0]) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item))
    with pytest.raises(FMUError, match="no binary for this platform"):
        write_osp(ClosedLoopSystem(broken, fmus[1]), tmp_path / "osp")
    assert not (tmp_path / "osp").exists()


def test_the_command_writes_both_and_prints_where(fmus, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert main(["-o", str(out), "--plant-fmu", str(fmus[0]), "--controller-fmu", str(fmus[1]), "--p-ref", "0.6 MPa",
                 "--shaft-speed", "400 rpm", "--mode", "1", "--set", "plant.k_pc=41", "--step", "0.001"]) == 0
    printed = capsys.readouterr().out
    assert str(out / "smartbrake.ssp") in printed and str(out / "osp" / "OspSystemStructure.xml") in printed
    values = {p.name: p.value for p in read_ssv(str(out / "smartbrake.ssp"), resource="resources/controller.ssv").parameters}
    assert values["p_ref"] == "600000.0" and values["mode"] == "1"
    assert float(values["shaft_speed"]) == pytest.approx(400 * 2 * 3.141592653589793 / 60, rel=1e-15)


@pytest.mark.parametrize("argv, message", [
    (["--set", "k_pc=4"], "use plant.NAME=VALUE"),
    (["--set", "plant.nope=4"], "no variable 'nope'"),
    (["--step", "-1"], "argument --step: '-1' must be > 0 s"),
    (["--p-ref", "nan"], "finite"),
    (["--p-ref", "2 MPa"], "outside [0, 1.05] MPa"),
    (["--p-ref", "0:0.2 MPa,1:0.4 MPa"], "not a staircase"),
    (["--plant-fmu", "missing.fmu"], "no such file"),
    # one way in for each value: an external signal has its own option, the mode --mode or --set
    (["--set", "controller.p_ref=0.3 MPa", "--p-ref", "0.6 MPa"],
     "--set controller.p_ref=0.3 MPa and --p-ref both give controller.p_ref (an external signal, exported as its "
     "start value): give it with --p-ref only"),
    (["--set", "controller.p_ref=0.3 MPa"], "and --p-ref both give controller.p_ref"),  # --p-ref has a default
    (["--set", "plant.shaft_speed=10"], "--set plant.shaft_speed=10 and --shaft-speed both give plant.shaft_speed"),
    (["--set", "controller.shaft_speed=10"], "and --shaft-speed both give controller.shaft_speed"),
    (["--set", "controller.u_v_open_loop=8 V"], "--set controller.u_v_open_loop=8 V and --u-v-open-loop both give"),
    (["--mode", "1", "--set", "controller.mode=2"],
     "--mode 1 and --set controller.mode=2 both set controller.mode: give one of them"),
])
def test_bad_command_lines_exit_2_with_one_line(fmus, tmp_path: Path, capsys, argv, message) -> None:
    base = ["export", "-o", str(tmp_path / "out"), "--plant-fmu", str(fmus[0]), "--controller-fmu", str(fmus[1])]
    assert smartbrake(base + argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
    assert not (tmp_path / "out").exists()


def test_set_takes_a_unit_as_a_scenario_file_does_and_the_fmus_range(fmus) -> None:
    plant = check_fmu(fmus[0], PLANT_CONTRACT, "plant")
    assert typed_value(plant, "plant", "w2_amplitude", "0.2 MPa") == pytest.approx(0.2e6)
    assert typed_value(plant, "plant", "w2_amplitude", "2 bar") == pytest.approx(0.2e6)
    assert typed_value(plant, "plant", "w2_amplitude", "2e5") == 2e5  # a bare number is SI (Pa)
    with pytest.raises(InputError, match=r"plant\.w2_amplitude = '3 V': .*pressure"):
        typed_value(plant, "plant", "w2_amplitude", "3 V")
    with pytest.raises(InputError, match=r"plant\.w2_amplitude = -1 Pa is outside HydraulicBrake\.fmu's range \[0, 1e\+07\]"):
        typed_value(plant, "plant", "w2_amplitude", "-1e-6 MPa")
