"""``smartbrake hil`` and ``smartbrake rig`` in subprocesses: outputs, and one-line errors."""

from __future__ import annotations

import json
import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from smartbrake.cli import main
from smartbrake.errors import BusError, InputError
from smartbrake.fmu_src.plant_defaults import K_DC
from smartbrake.hil.canlog import valve_commands
from smartbrake.hil.cli import load_profile, parse_noise, parse_start_value, start_values
from smartbrake.hil.messages import NodeState
from smartbrake.hil.session import RigOptions, open_rig, rig_command


#: s: how long a subprocess (or a wait for its first rows) may take; it only bounds a hang (a loaded 2-core
#: machine took over 60 s to start two Python processes and reach the first rows).
HANG = 600.0


def smartbrake(*args: str, timeout: float = HANG) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "smartbrake", *args], capture_output=True, text=True,
                          timeout=timeout)


#: Real-time runs on a shared VM (stalls of 100 ms happen, far longer on a loaded 2-core machine)
#: where the test is not about the bounds: no stall may abort them.
VM_BOUNDS = ("--max-feedback-age", "2", "--max-loop-delay", "2", "--watchdog", "2")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def assert_one_line_error(done: subprocess.CompletedProcess[str], *needles: str) -> None:
    assert done.returncode == 2, done
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert "Traceback" not in done.stderr
    for needle in needles:
        assert needle in lines[0]


@pytest.mark.parametrize("args, needles", [
    (["--interface", "nosuchbus"], ["nosuchbus", "Unknown interface"]),
    (["--interface", "socketcand", "--channel", "can0", "--bus-kwargs", "host=127.0.0.1",
      "--bus-kwargs", "port={port}"], ["cannot reach a socketcand server", "127.0.0.1"]),
    (["--interface", "socketcand", "--channel", "can0"], ["socketcand needs", "host", "port"]),
    # bad bus settings: one line, exit 2, before any bus (here: a live-looking one) is opened
    (["--interface", "socketcand", "--channel", "can0", "--bitrate", "0"], ["--bitrate", "must be >= 1 bit/s"]),
    (["--interface", "socketcand", "--channel", "can0", "--bitrate", "-5"], ["--bitrate", "must be >= 1 bit/s"]),
    (["--bitrate", "fast"], ["--bitrate", "'fast' is not a bit rate"]),
    (["--duration", "nan"], ["--duration", "expected a finite time"]),
    (["--shaft-speed", "3 V"], ["--shaft-speed", "'3 V' is not an angular speed"]),
    (["--watchdog", "-2 ms"], ["--watchdog", "'-2 ms' must be > 0 s"]),
    (["--max-feedback-age", "0"], ["--max-feedback-age", "must be > 0"]),
])
def test_hil_bad_bus_configuration_is_one_line_and_exit_2(tmp_path: Path, args: list[str], needles: list[str],
                                                           fmu_build) -> None:
    controller = fmu_build("BrakeController")
    port = free_port()
    argv = ["hil", "-o", str(tmp_path), "--controller-fmu", str(controller), *(a.format(port=port) for a in args)]
    assert_one_line_error(smartbrake(*argv), *needles)
    assert not (tmp_path / "run.csv").exists()


def test_rig_bad_bus_configuration_and_bad_fault(fmu_build) -> None:
    plant = str(fmu_build("HydraulicBrake"))
    assert_one_line_error(smartbrake("rig", "--plant-fmu", plant, "--interface", "nosuchbus"), "nosuchbus")
    assert_one_line_error(smartbrake("rig", "--plant-fmu", plant, "--fault", "explode@1"), "unknown fault kind")


def test_hil_lockstep_run_over_socketcand_writes_everything(tmp_path: Path, fmu_build) -> None:
    plant, controller = fmu_build("HydraulicBrake"), fmu_build("BrakeController")
    done = smartbrake("hil", "--lockstep", "--duration", "0.6", "-o", str(tmp_path), "--plant-fmu", str(plant),
                      "--controller-fmu", str(controller), "--fault", "range:1@0.3+0.005/RigFeedback")
    assert done.returncode == 0, done.stderr
    assert "socketcand 127.0.0.1:" in done.stderr
    for key in ("lateness", "loop delay", "round trip", "link", "range 5"):
        assert key in done.stdout
    health = json.loads((tmp_path / "health.json").read_text())
    assert health["range_errors"] == 5 and health["rows"] == 601 and health["aborted"] is None
    assert health["verdict"] == "pass" and health["rig"]["states_seen"] == ["RUNNING"]
    assert f"rig         : state {NodeState(int(health['rig_state'])).name}  fault bits" in done.stdout  # by name
    assert (tmp_path / "hil.png").stat().st_size > 10_000
    assert len((tmp_path / "run.csv").read_text().splitlines()) == 602
    commands = valve_commands(tmp_path / "can.blf")
    assert sum(c["Enable"] for c in commands) == 600 and not commands[-1]["Enable"]


def test_an_emulator_subprocess_that_exits_before_it_listens_is_reported_as_such(fmu_build) -> None:
    """The rig subprocess exits on a value it refuses (u_v, which the master's commands drive; the command lines refuse it before
    they start a rig, so it comes through the options here): the master says it exited and why, at once, not
    that it did not listen within the spawn time-out (a wrong reason)."""
    options = RigOptions(lockstep=True, plant_fmu=fmu_build("HydraulicBrake"), plant_parameters={"u_v": 12.0})
    with pytest.raises(BusError) as caught:
        open_rig(options, 1e-3)
    assert str(caught.value).startswith("the rig emulator subprocess exited with code 2 before it listened")
    assert "plant.u_v is driven by a connection (from controller.u_v, every step)" in str(caught.value)


def test_hil_real_time_run_prints_timing(tmp_path: Path, fmu_build) -> None:
    plant, controller = fmu_build("HydraulicBrake"), fmu_build("BrakeController")
    done = smartbrake("hil", "--duration", "0.3", "--transport", "virtual", "-o", str(tmp_path),
                      "--plant-fmu", str(plant), "--controller-fmu", str(controller), *VM_BOUNDS)
    assert done.returncode == 0, done.stderr
    health = json.loads((tmp_path / "health.json").read_text())
    assert health["wakeups"] == 300 and health["lateness_max"] >= health["lateness_p50"] >= 0
    assert health["notes"] and "lateness    : p50" in done.stdout


def test_ctrl_c_stops_a_real_time_run_safely_and_keeps_the_outputs(tmp_path: Path, fmu_build) -> None:
    import signal
    import time

    plant, controller = fmu_build("HydraulicBrake"), fmu_build("BrakeController")
    # the child must take Ctrl-C as a terminal's process does, whatever this one inherited: a test run started in
    # the background of a non-interactive shell ignores SIGINT, its children inherit that, and the run then went
    # on to its end (exit 0). A handler here (not SIG_IGN) is reset to the default in the child at its exec.
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        proc = subprocess.Popen([sys.executable, "-m", "smartbrake", "hil", "--duration", "60", "--transport",
                                 "virtual", "-o", str(tmp_path), "--plant-fmu", str(plant), "--controller-fmu",
                                 str(controller), *VM_BOUNDS], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    finally:
        signal.signal(signal.SIGINT, inherited)
    csv = tmp_path / "run.csv"
    deadline = time.monotonic() + HANG  # with 60 s, a slow start-up ended the wait and the interrupt came too early
    while time.monotonic() < deadline and (not csv.exists() or len(csv.read_text().splitlines()) < 300):
        assert proc.poll() is None
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=HANG)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    health = json.loads((tmp_path / "health.json").read_text())
    assert "interrupted" in health["aborted"] and health["rows"] >= 300
    commands = valve_commands(tmp_path / "can.blf")
    assert [c["Enable"] for c in commands[-3:]] == [0, 0, 0]
    assert (tmp_path / "hil.png").exists()


def test_profile_values_are_read_as_in_a_scenario_file(tmp_path: Path) -> None:
    path = tmp_path / "profile.csv"
    path.write_text("time, p_ref\n# a comment\n0, 0\n500 ms, 0.4 MPa\n1.0, 6 bar\n")
    times, p_ref = load_profile(path, {})
    assert times.tolist() == [0.0, 0.5, 1.0] and p_ref.tolist() == [0.0, 4e5, 6e5]
    path.write_text("0 s, 0 Pa\n1 s, 0.2 MPa\n")
    assert load_profile(path, {})[1].tolist() == [0.0, 2e5]  # a first row with numbers is no header
    for text, message in (("0, 0\n1, 5 MPa\n", r": p_ref 5 MPa at 1 s is outside \[0, 1.05\] MPa"),
                          ("0, 0\n1, 3 V\n", r":2: '3 V' is not a pressure"),
                          ("0, 0\n1\n", r":2: expected two values"),
                          ("0, 0\n0, 1\n", ": needs rows .* increasing times")):
        path.write_text(text)
        with pytest.raises(InputError, match=re.escape(str(path)) + message):
            load_profile(path, {})
    # the bound follows the plant: a valve gain of twice the nominal doubles it
    path.write_text("0, 0\n1, 2 MPa\n")
    assert load_profile(path, {"k_dc": 2 * K_DC})[1][-1] == 2e6


def test_a_parameter_on_the_command_line_reads_as_in_a_file() -> None:
    # The truth: the variable tables' SI units (k_dc in Pa/V, dead_time and feedback_age_max in s).
    assert parse_start_value("plant.k_dc=0.35 MPa/V") == ("plant", "k_dc", pytest.approx(K_DC))
    assert parse_start_value(" plant.k_dc = 350000 ") == ("plant", "k_dc", 350000)
    assert parse_start_value("plant.dead_time=1.5e-2") == ("plant", "dead_time", 0.015)
    assert parse_start_value("plant.dead_time=20 ms") == ("plant", "dead_time", pytest.approx(0.02))
    assert parse_start_value("plant.dead_time_asymmetric=true") == ("plant", "dead_time_asymmetric", True)
    assert parse_start_value("controller.feedback_age_max=2.5 ms") == ("controller", "feedback_age_max",
                                                                        pytest.approx(2.5e-3))
    for text, message in [("plant.k_dc=0.35 MPa", "is not a pressure per voltage"),
                          ("plant.k_dc", "use plant.NAME=VALUE or controller.NAME=VALUE"),
                          ("k_dc=3", "use plant.NAME=VALUE or controller.NAME=VALUE"),
                          ("plant.no_such=3 ms", "HydraulicBrake has no variable 'no_such'"),
                          ("controller.no_such=3 ms", "BrakeController has no variable 'no_such'"),
                          ("plant.dead_time=fast", "cannot read 'fast' as a time")]:
        with pytest.raises(InputError, match=re.escape(f"--set {text!r}: ") + ".*" + re.escape(message)):
            parse_start_value(text)
    with pytest.raises(InputError, match=re.escape("--set 'controller.mode=1': no slot 'controller' here, "
                                                   "use plant.NAME=VALUE")):
        parse_start_value("controller.mode=1", ("plant",))


@pytest.mark.parametrize(("verb", "args", "message"), [
    ("hil", ["--set", "k_dc=3"], "smartbrake hil: --set 'k_dc=3': use plant.NAME=VALUE or controller.NAME=VALUE"),
    ("hil", ["--set", "controller.nope=1 ms"], "smartbrake hil: --set 'controller.nope=1 ms': BrakeController has "
                                               "no variable 'nope'"),
    ("hil", ["--interface", "virtual", "--set", "plant.k_dc=3"],
     "smartbrake hil: --set plant.NAME=VALUE: a start value of the built-in emulator's plant; a real rig"),
    ("rig", ["--set", "controller.mode=1"], "smartbrake rig: --set 'controller.mode=1': no slot 'controller' here, "
                                            "use plant.NAME=VALUE"),
    ("rig", ["--set", "plant.k_dc=3 V"], "smartbrake rig: --set 'plant.k_dc=3 V': "),
    ("rig", ["--param", "k_dc=3"], "smartbrake rig: unrecognized arguments: --param k_dc=3"),
    # out of the variable's range: refused by the variable table's range, before the rig or the bus starts
    ("hil", ["--lockstep", "--set", "plant.k_po=0"],
     "smartbrake hil: --set 'plant.k_po=0': plant.k_po = 0 1/s is outside HydraulicBrake's range [0.001, 100000]"),
    ("rig", ["--lockstep", "--set", "plant.k_po=0"],
     "smartbrake rig: --set 'plant.k_po=0': plant.k_po = 0 1/s is outside HydraulicBrake's range [0.001, 100000]"),
    # a connected input is refused as such, before its range
    ("rig", ["--lockstep", "--set", "plant.u_v=12"],
     "smartbrake rig: --set 'plant.u_v=12': plant.u_v is driven by a connection (from controller.u_v, every step)"),
    ("hil", ["--set", "plant.k_dc=-1 MPa/V"],
     "smartbrake hil: --set 'plant.k_dc=-1 MPa/V': plant.k_dc = -1e+06 Pa/V is outside HydraulicBrake's range"),
    ("hil", ["--set", "controller.mode=7"],
     "smartbrake hil: --set 'controller.mode=7': controller.mode = 7 is outside BrakeController's range [0, 2]"),
    # an input the loop drives (the rig's ValveCommands) takes no start value
    ("hil", ["--set", "plant.u_v=5"], "smartbrake hil: --set 'plant.u_v=5': plant.u_v is driven by a connection"),
])
def test_a_bad_start_value_is_one_line_and_exit_2(verb: str, args: list[str], message: str, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """Before anything starts (no rig, no output folder)."""
    out = tmp_path / "out"
    assert main([verb, "-o", str(out), *args] if verb == "hil" else [verb, *args]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(message), err
    assert not out.exists()


def test_the_emulator_subprocess_takes_its_sensor_noise_exactly(capsys: pytest.CaptureFixture[str]) -> None:
    """A scenario's ``[plant.noise]`` on the socketcand transport: ``smartbrake rig --noise SIGNAL=STD``, read
    back the same; a bad one is one line and exit 2."""
    noise = {"p_c": 1234.5678, "p_o": 0.1 + 0.2}
    cmd = rig_command(RigOptions(lockstep=True, plant_fmu=Path("HydraulicBrake.fmu"), noise_seed=3, noise=noise), 1e-3)
    assert dict(parse_noise(cmd[i + 1]) for i, arg in enumerate(cmd) if arg == "--noise") == noise
    assert parse_noise("p_o=1.5 kPa") == ("p_o", 1500.0)
    for bad, says in (("p_x=1", "SIGNAL one of p_c, p_o"), ("p_c=-1", "out of range"), ("p_c=1 V", "pressure")):
        assert main(["rig", "--noise", bad]) == 2
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 1 and err[0].startswith(f"smartbrake rig: --noise {bad!r}: ") and says in err[0], err


def test_the_emulator_subprocess_takes_its_plant_parameters_exactly() -> None:
    """``hil`` starts ``smartbrake rig`` with each plant parameter as ``--set plant.NAME=VALUE``: read back, the
    same values and types (a float's repr round-trips)."""
    plant = {"k_dc": 0.1 + 0.2, "dead_time": 0.021, "dead_time_asymmetric": True, "valve_order": 2}
    cmd = rig_command(RigOptions(lockstep=True, plant_fmu=Path("HydraulicBrake.fmu"), plant_parameters=plant), 1e-3)
    texts = [cmd[i + 1] for i, arg in enumerate(cmd) if arg == "--set"]
    got = start_values(texts, ("plant",))["plant"]
    assert got == plant and [type(v) for v in got.values()] == [type(v) for v in plant.values()]
