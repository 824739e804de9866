"""A small socketcand-protocol server that exposes one python-can bus on loopback TCP.

This machine has no SocketCAN, so two processes share a CAN bus through python-can's
``socketcand`` client interface: the rig emulator's process serves its bus (e.g. a
``virtual`` one) with :class:`SocketcandServer`, and the master opens
``interface="socketcand", host="127.0.0.1", port=N, channel="can0"``.

What python-can's client (``can/interfaces/socketcand/socketcand.py``) expects, and
what this server does:

* on connect the server sends ``< hi >``; the client answers ``< open can0 >`` and
  ``< rawmode >``, the server ``< ok >`` to each (``< error ... >`` for another channel,
  which makes the client raise ``CanError``). The client compares each whole
  ``recv()`` with the expected text, so nothing may follow an ``< ok >`` in the same TCP
  segment: frames for a new raw-mode client are held for ``handshake_grace_s`` after the
  last ``< ok >`` and then sent in order. This narrows, but cannot close, a race in the
  client (the real socketcand has it too): a client descheduled for longer than the
  grace between sending ``< rawmode >`` and reading the ``< ok >`` fails to connect;
* bus -> client: ``< frame ID SECONDS.USEC DATA >``, ID as 3 (standard) or 8 (extended)
  hex digits, DATA as contiguous hex, as socketcand does;
* client -> bus: ``< send ID DLC B0 B1 ... >``, with hex fields;
* ``< echo >`` is answered with ``< echo >``. Anything else in raw mode is logged and
  dropped: the client would raise on an unparsable reply.

The UDP discovery beacon is not served; clients connect by host and port. Remote and
error frames are not carried (the raw-mode text has no field for them).

Like a real bus, a frame sent by one client reaches the bridged bus and every other
client. The bridged bus must not echo the server's own sends (python-can's default,
``receive_own_messages=False``); echoed frames (``is_rx`` false) are skipped anyway.

Threads: :meth:`SocketcandServer.start` starts two, both stopped and joined by
:meth:`SocketcandServer.stop` (or leaving the ``with`` block): one selector loop for
the TCP side, one that receives from the bus and fans out to the clients.
"""

from __future__ import annotations

import argparse
import ipaddress
import logging
import selectors
import socket
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import Self

import can

from smartbrake.arguments import WholeNumber
from smartbrake.errors import BusError, InputError, SmartbrakeError
from smartbrake.hil.bus import open_bus

log = logging.getLogger(__name__)

#: Default TCP port (socketcand's own default).
DEFAULT_PORT = 29536
#: The argument type of a TCP port (0: a free one).
PORT = WholeNumber("a port", 0, 65535)


def format_frame(msg: can.Message) -> str:
    """The ``< frame ... >`` text socketcand sends for ``msg``."""
    can_id = f"{msg.arbitration_id:08X}" if msg.is_extended_id else f"{msg.arbitration_id:03X}"
    ts = msg.timestamp if msg.timestamp else time.time()
    return f"< frame {can_id} {ts:.6f} {bytes(msg.data[: msg.dlc]).hex().upper()} >"


def parse_send(command: str) -> can.Message:
    """The frame of a ``< send ID DLC B0 ... >`` command (the text between ``<`` and ``>``).

    Raises
    ------
    ValueError
        For a malformed command.
    """
    parts = command.split()
    if len(parts) < 3 or parts[0] != "send":
        raise ValueError(f"not a send command: {command!r}")
    id_text, dlc_text, byte_texts = parts[1], parts[2], parts[3:]
    extended = len(id_text) > 3
    can_id = int(id_text, 16)
    dlc = int(dlc_text, 16)
    data = bytes(int(b, 16) for b in byte_texts)
    if can_id >= (1 << 29 if extended else 1 << 11) or not 0 <= dlc <= 8 or len(data) != dlc:
        raise ValueError(f"bad frame in {command!r}")
    return can.Message(
        arbitration_id=can_id, is_extended_id=extended, data=data, dlc=dlc,
        timestamp=time.time(),
    )


@dataclass(eq=False)
class _Client:
    sock: socket.socket
    peer: str
    state: str = "hi"  # hi -> open -> raw
    buffer: str = ""
    raw_since_ns: int = 0
    pending: list[str] = field(default_factory=list)
    send_lock: threading.Lock = field(default_factory=threading.Lock)


class SocketcandServer:
    """Serve one python-can bus to socketcand clients on a loopback TCP port.

    Parameters
    ----------
    bus
        The bus to bridge (not shut down by the server).
    channel
        The channel name clients open (``< open NAME >``).
    host
        Listening address; must be a loopback address.
    port
        TCP port; 0 picks a free one (see :attr:`port` after :meth:`start`).
    handshake_grace_s
        How long frames for a client that just entered raw mode are held back.
    send_timeout_s
        A client that does not take a frame within this time is disconnected.
    """

    def __init__(
        self,
        bus: can.BusABC,
        channel: str = "can0",
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        *,
        handshake_grace_s: float = 0.05,
        send_timeout_s: float = 1.0,
    ) -> None:
        try:
            loopback = ipaddress.ip_address(socket.gethostbyname(host)).is_loopback
        except (OSError, ValueError):
            loopback = False
        if not loopback:
            raise InputError(f"socketcand server listens on loopback only, not {host!r}")
        self.bus = bus
        self.channel = channel
        self.host = host
        self._requested_port = port
        self._grace_ns = int(handshake_grace_s * 1e9)
        self._send_timeout_s = send_timeout_s
        self._listener: socket.socket | None = None
        self._clients: set[_Client] = set()
        self._clients_lock = threading.Lock()
        self._stop = threading.Event()
        self._wake_r, self._wake_w = socket.socketpair()
        self._threads: list[threading.Thread] = []
        #: Frames taken from the bus and from clients (for diagnostics).
        self.frames_from_bus = 0
        self.frames_from_clients = 0

    @property
    def port(self) -> int:
        """The TCP port listened on (valid after :meth:`start`)."""
        if self._listener is None:
            return self._requested_port
        return int(self._listener.getsockname()[1])

    def start(self) -> Self:
        """Bind, listen and start the two service threads.

        Raises
        ------
        BusError
            If the port cannot be bound.
        """
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            listener.bind((self.host, self._requested_port))
        except OSError as exc:
            listener.close()
            raise BusError(
                f"socketcand server cannot listen on {self.host}:{self._requested_port}: {exc}"
            ) from None
        listener.listen()
        listener.setblocking(False)
        self._listener = listener
        self._threads = [
            threading.Thread(target=self._serve_tcp, name="socketcand-tcp", daemon=True),
            threading.Thread(target=self._pump_bus, name="socketcand-bus", daemon=True),
        ]
        for thread in self._threads:
            thread.start()
        log.info("socketcand server on %s:%d channel %s", self.host, self.port, self.channel)
        return self

    def stop(self) -> None:
        """Stop the threads and close every socket. Safe to call twice."""
        self._stop.set()
        try:
            self._wake_w.send(b"x")
        except OSError:
            pass
        for thread in self._threads:
            thread.join(timeout=5.0)
        self._threads = []
        with self._clients_lock:
            clients, self._clients = self._clients, set()
        for client in clients:
            client.sock.close()
        if self._listener is not None:
            self._listener.close()
        for sock in (self._wake_r, self._wake_w):
            sock.close()

    def __enter__(self) -> Self:
        return self.start() if self._listener is None else self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    @property
    def client_count(self) -> int:
        """Clients connected now (any handshake state)."""
        with self._clients_lock:
            return len(self._clients)

    # -- TCP side -------------------------------------------------------------------

    def _serve_tcp(self) -> None:
        assert self._listener is not None
        selector = selectors.DefaultSelector()
        selector.register(self._listener, selectors.EVENT_READ, None)
        selector.register(self._wake_r, selectors.EVENT_READ, None)
        try:
            while not self._stop.is_set():
                for key, _ in selector.select():
                    if key.fileobj is self._wake_r:
                        return
                    if key.fileobj is self._listener:
                        self._accept(selector)
                    else:
                        self._read(selector, key.data)
        except Exception:  # keep the process alive; the clients see the socket close
            log.exception("socketcand server TCP loop failed")
        finally:
            selector.close()

    def _accept(self, selector: selectors.BaseSelector) -> None:
        assert self._listener is not None
        try:
            sock, address = self._listener.accept()
        except BlockingIOError:
            return
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(self._send_timeout_s)
        client = _Client(sock, f"{address[0]}:{address[1]}")
        with self._clients_lock:
            self._clients.add(client)
        selector.register(sock, selectors.EVENT_READ, client)
        log.debug("socketcand client %s connected", client.peer)
        self._send(client, "< hi >")

    def _read(self, selector: selectors.BaseSelector, client: _Client) -> None:
        try:
            chunk = client.sock.recv(4096)
        except OSError:
            chunk = b""
        if not chunk:
            selector.unregister(client.sock)
            self._drop(client, "disconnected")
            client.sock.close()
            return
        client.buffer += chunk.decode("ascii", errors="replace")
        while True:
            start = client.buffer.find("<")
            end = client.buffer.find(">", start + 1)
            if start == -1 or end == -1:
                if start == -1 or len(client.buffer) > 1024:  # no '<', or no '>' in a kilobyte: garbage
                    client.buffer = ""
                break
            command = client.buffer[start + 1 : end].strip()
            client.buffer = client.buffer[end + 1 :]
            self._command(client, command)

    def _command(self, client: _Client, command: str) -> None:
        if client.state == "raw":
            if command.startswith("send "):
                try:
                    msg = parse_send(command)
                except ValueError as exc:
                    log.warning("socketcand client %s: %s (dropped)", client.peer, exc)
                    return
                self.frames_from_clients += 1
                try:
                    self.bus.send(msg)
                except can.CanError as exc:
                    log.warning("bridged bus refused a frame: %s", exc)
                self._fan_out(format_frame(msg), exclude=client)
            elif command == "echo":
                self._send(client, "< echo >")
            else:
                log.warning("socketcand client %s: unsupported in raw mode: %r", client.peer, command)
            return
        if client.state == "hi":
            words = command.split()
            if words[:1] == ["open"] and len(words) == 2:
                if words[1] == self.channel:
                    client.state = "open"
                    self._send(client, "< ok >")
                else:
                    self._send(client, f"< error could not open bus {words[1]} >")
                return
        elif client.state == "open" and command == "rawmode":
            client.raw_since_ns = time.monotonic_ns()
            client.state = "raw"
            self._send(client, "< ok >")
            return
        self._send(client, f"< error unexpected {command!r} in state {client.state} >")

    def _send(self, client: _Client, text: str) -> bool:
        try:
            with client.send_lock:
                client.sock.sendall(text.encode("ascii"))
        except OSError as exc:  # includes the send timeout
            self._drop(client, f"send failed ({exc})")
            return False
        return True

    def _drop(self, client: _Client, why: str) -> None:
        """Forget a client and shut its socket down (any thread).

        The TCP thread then reads end-of-file, unregisters and closes the socket, so a
        file descriptor is never closed while the selector still holds it.
        """
        with self._clients_lock:
            known = client in self._clients
            self._clients.discard(client)
        if known:
            log.debug("socketcand client %s %s", client.peer, why)
            try:
                client.sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    # -- bus side ---------------------------------------------------------------------

    def _pump_bus(self) -> None:
        poll_s = 0.01  # also the latency of flushing frames held during a handshake grace
        while not self._stop.is_set():
            try:
                msg = self.bus.recv(timeout=poll_s)
            except can.CanError as exc:
                log.warning("bridged bus receive failed: %s", exc)
                time.sleep(poll_s)
                continue
            except Exception:  # the bus was shut down under us, or similar
                if self._stop.is_set():
                    return
                log.exception("bridged bus receive failed; no more frames to the clients")
                return
            if msg is None:
                self._fan_out(None)
                continue
            if msg.is_error_frame or msg.is_remote_frame or not msg.is_rx:
                continue
            self.frames_from_bus += 1
            self._fan_out(format_frame(msg))

    def _fan_out(self, text: str | None, exclude: _Client | None = None) -> None:
        """Send ``text`` to every raw-mode client; flush held frames whose grace is over."""
        now = time.monotonic_ns()
        with self._clients_lock:
            clients = [c for c in self._clients if c.state == "raw" and c is not exclude]
        for client in clients:
            with client.send_lock:
                if now - client.raw_since_ns < self._grace_ns:
                    if text is not None:
                        client.pending.append(text)
                    continue
                out = "".join(client.pending) + (text or "")
                client.pending.clear()
            if out:
                self._send(client, out)


def main(argv: Sequence[str] | None = None) -> int:
    """Serve a python-can bus on loopback until interrupted (``python -m ...``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=PORT, default=DEFAULT_PORT)
    parser.add_argument("--channel", default="can0", help="channel name the clients open")
    parser.add_argument("--bridge-interface", default="virtual",
                        help="python-can interface of the served bus")
    parser.add_argument("--bridge-channel", default="smartbrake",
                        help="python-can channel of the served bus")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        with open_bus(args.bridge_interface, args.bridge_channel) as bus, SocketcandServer(
            bus, args.channel, args.host, args.port
        ) as server:
            print(f"serving {args.bridge_interface}:{args.bridge_channel} as socketcand "
                  f"{args.channel} on {server.host}:{server.port}", flush=True)
            while True:
                time.sleep(3600)
    except SmartbrakeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
