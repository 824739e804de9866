"""Bus configuration: python-can's sources, overrides, and one-line BusErrors."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import can
import pytest

from smartbrake.errors import BusError
from smartbrake.hil import bus as bus_module
from smartbrake.hil.bus import error_text, open_bus, resolve_config
from smartbrake.hil.socketcand_server import SocketcandServer


@pytest.fixture(autouse=True)
def isolated_config(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Iterator[Path]:
    """No CAN_* variables and a fresh HOME, so only what a test sets is configured."""
    for key in list(os.environ):
        if key.startswith("CAN_"):
            monkeypatch.delenv(key)
    monkeypatch.setenv("HOME", str(tmp_path))
    yield tmp_path


def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def exchange(bus: can.BusABC, channel: str) -> None:
    """``bus`` really is the virtual channel ``channel``: a frame reaches a second bus on it."""
    with can.Bus(interface="virtual", channel=channel) as peer:
        bus.send(can.Message(arbitration_id=0x42, is_extended_id=False, data=b"\x01"))
        got = peer.recv(1.0)
    assert got is not None and got.arbitration_id == 0x42


def test_environment_chooses_the_interface(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "from-env")
    with open_bus() as bus:
        exchange(bus, "from-env")


def test_config_file_and_context(isolated_config: Path) -> None:
    (isolated_config / ".canrc").write_text(
        "[default]\ninterface = virtual\nchannel = from-file\n"
        "[rig]\ninterface = virtual\nchannel = rig-section\nbitrate = 500000\n"
    )
    with open_bus() as bus:
        exchange(bus, "from-file")
    assert resolve_config(context="rig")["channel"] == "rig-section"
    assert resolve_config(context="rig")["bitrate"] == 500000


def test_explicit_arguments_win(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "from-env")
    monkeypatch.setenv("CAN_BITRATE", "250000")
    config = resolve_config(channel="explicit", bitrate=125000)
    assert (config["interface"], config["channel"], config["bitrate"]) == ("virtual", "explicit", 125000)
    with open_bus(channel="explicit") as bus:
        exchange(bus, "explicit")


def test_bitrate_defaults_to_the_dbc(monkeypatch: pytest.MonkeyPatch) -> None:
    assert resolve_config("virtual", "x")["bitrate"] == 1_000_000
    monkeypatch.setenv("CAN_BITRATE", "500000")
    assert resolve_config("virtual", "x")["bitrate"] == 500000


def test_socketcand_gets_tcp_nodelay_unless_configured() -> None:
    assert resolve_config("socketcand", "can0", host="127.0.0.1", port=1)["tcp_tune"] is True
    assert resolve_config("socketcand", "can0", host="h", port=1, tcp_tune=False)["tcp_tune"] is False


def assert_one_line(exc: BusError, *needles: str) -> None:
    text = str(exc)
    assert "\n" not in text
    for needle in needles:
        assert needle in text, text


def test_unknown_interface() -> None:
    with pytest.raises(BusError) as info:
        open_bus("no-such-interface", "can0")
    assert_one_line(info.value, "no-such-interface")


def test_no_interface_configured() -> None:
    with pytest.raises(BusError, match="no CAN interface configured"):
        open_bus()


def test_interface_whose_driver_is_missing() -> None:
    # A known python-can interface without its vendor library on this machine.
    with pytest.raises(BusError) as info:
        open_bus("kvaser", 0)
    assert_one_line(info.value, "kvaser")


def test_socketcand_port_where_nothing_listens_fails_fast(monkeypatch: pytest.MonkeyPatch) -> None:
    port = closed_port()
    asked: list[dict] = []

    def python_can_bus(*args: object, **config: object) -> None:  # python-can's client would retry for 10 s
        asked.append(config)
        raise AssertionError("python-can was asked to connect")

    monkeypatch.setattr(can, "Bus", python_can_bus)
    monkeypatch.setattr(bus_module, "SocketcandClient", python_can_bus)
    with pytest.raises(BusError) as info:
        open_bus("socketcand", "can0", host="127.0.0.1", port=port)
    assert asked == []  # refused by the one probe, before python-can's retrying client (no clock read)
    assert_one_line(info.value, "socketcand", f"127.0.0.1:{port}")


@pytest.mark.parametrize(
    ("kwargs", "missing"),
    [({"host": "127.0.0.1", "port": 29536}, "channel"), ({"channel": "can0", "port": 1}, "host")],
)
def test_socketcand_missing_settings(kwargs: dict, missing: str) -> None:
    with pytest.raises(BusError) as info:
        open_bus("socketcand", **kwargs)
    assert_one_line(info.value, missing)


def test_socketcand_unknown_channel_on_a_live_server() -> None:
    with can.Bus(interface="virtual", channel="srv") as served, SocketcandServer(
        served, "can0", port=0
    ) as server, pytest.raises(BusError) as info:
        open_bus("socketcand", "vcan9", host="127.0.0.1", port=server.port)
    assert_one_line(info.value, "vcan9")


def run_server_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "smartbrake.hil.socketcand_server", *args],
        capture_output=True, text=True, timeout=300,  # bounds a hang only
    )


def test_cli_reports_a_bad_bridge_bus_in_one_line() -> None:
    done = run_server_cli("--port", "0", "--bridge-interface", "no-such-interface")
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert done.stderr.count("\n") == 1 and "no-such-interface" in done.stderr


def test_cli_reports_a_busy_port_in_one_line() -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        done = run_server_cli("--port", str(port))
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert done.stderr.count("\n") == 1 and f"127.0.0.1:{port}" in done.stderr


def test_cli_refuses_a_non_loopback_address() -> None:
    done = run_server_cli("--host", "0.0.0.0", "--port", "0")
    assert done.returncode == 2 and "loopback" in done.stderr and "Traceback" not in done.stderr


def test_an_error_from_the_bus_reads_as_one_line_without_the_interfaces_traceback() -> None:
    # python-can's socketcand interface appends the formatted traceback of the socket error.
    exc = can.CanOperationError("Failed to receive: [Errno 104] Connection reset by peer  Traceback "
                                "(most recent call last):\n  File \"socketcand.py\", line 285, in _recv_internal\n")
    assert error_text(exc) == "Failed to receive: [Errno 104] Connection reset by peer"
    assert error_text(OSError("a\n b " * 100), limit=9) == "a b a b a"
    assert error_text(ConnectionResetError()) == "ConnectionResetError"


def test_virtual_client_carries_every_field_to_plain_virtual_buses_and_back() -> None:
    channel = f"client-{os.getpid()}-{id(object())}"
    frames = [can.Message(arbitration_id=0x101, is_extended_id=False, data=bytearray(b"\x01\x02\x03"), dlc=3),
              can.Message(arbitration_id=0x1ABCDE, is_extended_id=True, data=bytearray(range(8)), dlc=8),
              can.Message(arbitration_id=0x7FF, is_extended_id=False, is_remote_frame=True, dlc=4),
              can.Message(arbitration_id=0x123, is_extended_id=False, is_fd=True, bitrate_switch=True,
                          error_state_indicator=True, data=bytearray(range(64)), dlc=64)]
    with open_bus("virtual", channel) as client, can.Bus(interface="virtual", channel=channel) as plain:
        assert isinstance(client, bus_module.VirtualClient)
        for frame in frames:
            for sender, receiver in ((client, plain), (plain, client)):
                sender.send(frame)
                got = receiver.recv(5.0)
                assert got is not None and got.equals(frame, timestamp_delta=None, check_channel=False)
                assert got.is_rx and got.channel == channel and got.timestamp > 0
        frame = frames[1]
        client.send(frame)
        frame.data[0] ^= 0xFF  # the receiver got a copy, not the sender's buffer
        got = plain.recv(5.0)
        assert got is not None and got.data[0] == 0
        assert client.recv(0.0) is None and plain.recv(0.0) is None  # nothing sent to itself
