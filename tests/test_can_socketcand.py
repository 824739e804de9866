"""The socketcand server: protocol text, python-can's client, and two processes."""

from __future__ import annotations

import re
import socket
import statistics
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Iterator

import can
import pytest
from can.interfaces.socketcand.socketcand import SocketCanDaemonBus, convert_ascii_message_to_can_message

from smartbrake.hil.bus import SocketcandClient, open_bus
from smartbrake.hil.codec import Codec
from smartbrake.hil.e2e import E2EStatus
from smartbrake.hil.messages import RigFeedback, ValveCommand
from smartbrake.hil.socketcand_server import SocketcandServer, parse_send

#: s: waits for a frame or an event end as soon as it comes; this long only bounds a hang (a loaded VM stalls).
HANG = 60.0


@pytest.fixture
def served() -> Iterator[tuple[SocketcandServer, can.BusABC]]:
    """A server bridging virtual channel 'rig', and the rig's own bus on that channel."""
    channel = f"rig-{time.monotonic_ns()}"
    with can.Bus(interface="virtual", channel=channel) as server_bus, can.Bus(
        interface="virtual", channel=channel
    ) as rig, SocketcandServer(server_bus, "can0", port=0) as server:
        yield server, rig


def raw_client(port: int) -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", port), timeout=HANG)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return sock


def expect(sock: socket.socket, text: str) -> None:
    got = b""
    while len(got) < len(text):
        got += sock.recv(len(text) - len(got))
    assert got.decode() == text


def read_until(sock: socket.socket, count: int) -> list[str]:
    """``count`` complete ``< ... >`` messages from the socket."""
    buffer = ""
    while buffer.count(">") < count:
        buffer += sock.recv(4096).decode()
    return re.findall(r"<[^>]*>", buffer)


def handshake(sock: socket.socket) -> None:
    expect(sock, "< hi >")
    sock.sendall(b"< open can0 >")
    expect(sock, "< ok >")
    sock.sendall(b"< rawmode >")
    expect(sock, "< ok >")


def test_handshake_text_and_wrong_channel(served: tuple[SocketcandServer, can.BusABC]) -> None:
    server, _ = served
    with raw_client(server.port) as sock:
        expect(sock, "< hi >")
        sock.sendall(b"< open vcan7 >")
        assert read_until(sock, 1)[0].startswith("< error")
        sock.sendall(b"< open can0 >< rawmode >< echo >")  # one segment, three commands
        assert read_until(sock, 3) == ["< ok >", "< ok >", "< echo >"]


def test_send_commands_reach_the_bus_intact(served: tuple[SocketcandServer, can.BusABC]) -> None:
    server, rig = served
    with raw_client(server.port) as sock:
        handshake(sock)
        sock.sendall(b"< send 123 0 >< send 7FF 8 0 1 a b c d ee ff >< send 1ABCDEF0 3 de ad 1 >")
        frames = [rig.recv(HANG) for _ in range(3)]
    assert [(f.arbitration_id, f.is_extended_id, f.dlc, bytes(f.data)) for f in frames] == [
        (0x123, False, 0, b""),
        (0x7FF, False, 8, bytes([0, 1, 0xA, 0xB, 0xC, 0xD, 0xEE, 0xFF])),
        (0x1ABCDEF0, True, 3, b"\xde\xad\x01"),
    ]


def test_malformed_sends_are_dropped_and_the_link_lives(
    served: tuple[SocketcandServer, can.BusABC],
) -> None:
    server, rig = served
    with raw_client(server.port) as sock:
        handshake(sock)
        sock.sendall(b"< send 123 2 1 >< send 800 0 >< send zz 0 >< bcmmode >< send 321 1 55 >")
        got = rig.recv(HANG)
        sock.sendall(b"< echo >")
        assert read_until(sock, 1) == ["< echo >"]
    assert got is not None and (got.arbitration_id, bytes(got.data)) == (0x321, b"\x55")
    assert rig.recv(0.05) is None


def test_bus_frames_use_socketcand_text(served: tuple[SocketcandServer, can.BusABC]) -> None:
    server, rig = served
    with raw_client(server.port) as sock:
        handshake(sock)
        time.sleep(0.05)  # past the handshake grace
        rig.send(can.Message(arbitration_id=0x0AB, is_extended_id=False, data=b"\x01\xfe"))
        rig.send(can.Message(arbitration_id=0x12345, is_extended_id=True, data=b""))
        texts = read_until(sock, 2)
    assert re.fullmatch(r"< frame 0AB \d+\.\d{6} 01FE >", texts[0]), texts[0]
    assert re.fullmatch(r"< frame 00012345 \d+\.\d{6}  >", texts[1]), texts[1]
    # python-can's own client parser reads them back exactly.
    parsed = [convert_ascii_message_to_can_message(t) for t in texts]
    assert [(m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in parsed] == [
        (0x0AB, False, b"\x01\xfe"),
        (0x12345, True, b""),
    ]


def test_parse_send_rejects_bad_frames() -> None:
    assert parse_send("send 00000001 1 ff").is_extended_id
    for bad in ("send 123 9 1 2 3 4 5 6 7 8 9", "send 123 2 1", "send 800 0", "frame 1 0"):
        with pytest.raises(ValueError):
            parse_send(bad)


def test_python_can_client_connects_during_a_frame_storm(
    served: tuple[SocketcandServer, can.BusABC],
) -> None:
    """Frames flowing while clients connect never break python-can's handshake."""
    server, rig = served
    stop = threading.Event()

    def storm() -> None:
        while not stop.is_set():
            rig.send(can.Message(arbitration_id=0x101, is_extended_id=False, data=bytes(8)))
            time.sleep(0.0002)

    thread = threading.Thread(target=storm)
    thread.start()
    try:
        for _ in range(20):
            with open_bus("socketcand", "can0", host="127.0.0.1", port=server.port) as bus:
                assert bus.recv(HANG) is not None
    finally:
        stop.set()
        thread.join()


def test_client_handshake_takes_frames_in_the_same_read_as_its_last_ok() -> None:
    """A client descheduled past the server's grace reads ``< ok >`` and frames at once (a loaded
    machine): python-can's own client fails to connect; ours connects and hands the frames out."""
    with socket.create_server(("127.0.0.1", 0)) as listener:
        port = listener.getsockname()[1]

        def serve_late_reader() -> None:
            while True:
                conn, _ = listener.accept()
                with conn:
                    try:
                        conn.sendall(b"< hi >")
                        if not conn.recv(1, socket.MSG_PEEK):
                            continue  # open_bus's port probe, which closes at once
                    except OSError:
                        continue
                    expect(conn, "< open can0 >")
                    conn.sendall(b"< ok >")
                    expect(conn, "< rawmode >")
                    # the reply and two frames, as one segment, split inside the second frame
                    conn.sendall(b"< ok >< frame 0AB 1.000000 01FE >< frame 000")
                    time.sleep(0.01)
                    conn.sendall(b"12345 2.000000  >")
                    return

        for client, connects in ((SocketCanDaemonBus, False), (None, True)):
            server = threading.Thread(target=serve_late_reader)
            server.start()
            try:
                if connects:
                    with open_bus("socketcand", "can0", host="127.0.0.1", port=port) as bus:
                        frames = [bus.recv(HANG), bus.recv(HANG)]
                        assert isinstance(bus, SocketcandClient)
                else:
                    with pytest.raises(can.CanError, match="Expected '< ok >'"):
                        assert client is not None
                        client("can0", "127.0.0.1", port).shutdown()
            finally:
                server.join(HANG)
    assert [(f.arbitration_id, f.is_extended_id, bytes(f.data), f.timestamp) for f in frames if f] == [
        (0x0AB, False, b"\x01\xfe", 1.0), (0x12345, True, b"", 2.0)]


def test_frames_between_clients_like_a_bus(served: tuple[SocketcandServer, can.BusABC]) -> None:
    server, rig = served
    with open_bus("socketcand", "can0", host="127.0.0.1", port=server.port) as a, open_bus(
        "socketcand", "can0", host="127.0.0.1", port=server.port
    ) as b:
        time.sleep(0.05)
        a.send(can.Message(arbitration_id=0x55, is_extended_id=False, data=b"\x07"))
        at_b, at_rig = b.recv(HANG), rig.recv(HANG)
        assert a.recv(0.05) is None  # no echo to the sender
    for got in (at_b, at_rig):
        assert got is not None and (got.arbitration_id, bytes(got.data)) == (0x55, b"\x07")


def test_disconnects_leave_the_server_serving(served: tuple[SocketcandServer, can.BusABC]) -> None:
    server, rig = served
    for _ in range(3):
        with raw_client(server.port) as sock:
            expect(sock, "< hi >")  # and go away mid-handshake
    with open_bus("socketcand", "can0", host="127.0.0.1", port=server.port) as bus:
        bus.send(can.Message(arbitration_id=0x1, is_extended_id=False, data=b""))
        assert rig.recv(HANG) is not None
    deadline = time.monotonic() + HANG
    while server.client_count and time.monotonic() < deadline:
        time.sleep(0.01)
    assert server.client_count == 0


# -- two processes ---------------------------------------------------------------------

#: The rig process: serves its virtual bus and answers each frame.
RIG_PROCESS = textwrap.dedent(
    """
    import sys, can
    from smartbrake.hil.codec import Codec
    from smartbrake.hil.messages import RigFeedback, ValveCommand
    from smartbrake.hil.socketcand_server import SocketcandServer

    codec = Codec()
    with can.Bus(interface="virtual", channel="p") as served, \\
            can.Bus(interface="virtual", channel="p") as rig, \\
            SocketcandServer(served, "can0", port=0) as server:
        print(server.port, flush=True)
        while True:
            frame = rig.recv(60.0)
            if frame is None or frame.arbitration_id == 0x7FF:
                break
            reception = codec.decode(frame)
            if reception is None:  # not a brake-rig frame: echo it with data inverted
                rig.send(can.Message(arbitration_id=frame.arbitration_id,
                                     is_extended_id=frame.is_extended_id,
                                     data=bytes(b ^ 0xFF for b in frame.data)))
            elif reception.valid:
                command = reception.value
                rig.send(codec.encode(RigFeedback(
                    caliper_pressure=1e5 * command.voltage, outlet_pressure=2e5,
                    echo_counter=reception.e2e.counter, echo_sequence=command.sequence)))
    """
)


@pytest.fixture
def rig_process() -> Iterator[int]:
    process = subprocess.Popen(
        [sys.executable, "-c", RIG_PROCESS], stdout=subprocess.PIPE, text=True
    )
    try:
        assert process.stdout is not None
        yield int(process.stdout.readline())
    finally:
        process.terminate()
        process.wait(timeout=HANG)


def test_frames_round_trip_between_processes(rig_process: int) -> None:
    frames = [
        can.Message(arbitration_id=0x7E0, is_extended_id=False, data=b""),
        can.Message(arbitration_id=0x001, is_extended_id=False, data=bytes(range(8))),
        can.Message(arbitration_id=0x1FFFFFFF, is_extended_id=True, data=b"\x00\x80\xff"),
        can.Message(arbitration_id=0x0, is_extended_id=True, data=b"\x5a" * 5),
    ]
    with open_bus("socketcand", "can0", host="127.0.0.1", port=rig_process) as bus:
        for sent in frames:
            bus.send(sent)
            got = bus.recv(HANG)
            assert got is not None
            assert (got.arbitration_id, got.is_extended_id, got.dlc) == (
                sent.arbitration_id, sent.is_extended_id, sent.dlc)
            assert bytes(got.data) == bytes(b ^ 0xFF for b in sent.data)


def test_command_reply_round_trip_between_processes(rig_process: int) -> None:
    codec = Codec()
    round_trips_ns = []
    with open_bus("socketcand", "can0", host="127.0.0.1", port=rig_process) as bus:
        for step in range(500):
            command = ValveCommand(voltage=7.0 + (step % 30) / 10, sequence=step % 256)
            start = time.perf_counter_ns()
            frame = codec.encode(command)
            bus.send(frame)
            reply = bus.recv(HANG)
            assert reply is not None
            reception = codec.decode(reply)
            round_trips_ns.append(time.perf_counter_ns() - start)
            assert reception is not None and reception.valid
            feedback = reception.value
            assert isinstance(feedback, RigFeedback)
            assert feedback.echo_sequence == command.sequence
            assert feedback.echo_counter == frame.data[1] & 0x0F
            assert abs(feedback.caliper_pressure - 1e5 * command.voltage) <= 12.5 + 1e-6
        bus.send(can.Message(arbitration_id=0x7FF, is_extended_id=False, data=b""))
    counts = codec.receive_counts("RigFeedback").e2e.by_status
    assert counts[E2EStatus.INITIAL] == 1 and counts[E2EStatus.OK] == 499
    median_us = statistics.median(round_trips_ns) / 1000
    p99_us = sorted(round_trips_ns)[int(0.99 * len(round_trips_ns))] / 1000
    print(f"\nValveCommand -> RigFeedback over socketcand, two processes: "
          f"median {median_us:.0f} us, p99 {p99_us:.0f} us ({len(round_trips_ns)} round trips)")
