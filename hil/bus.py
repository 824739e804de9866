"""Open the brake-rig CAN bus from python-can's own configuration.

:func:`open_bus` hands its arguments to ``can.Bus``, which merges them over python-can's
configuration sources (``can.rc``, the ``CAN_INTERFACE`` / ``CAN_CHANNEL`` /
``CAN_BITRATE`` / ``CAN_CONFIG`` environment, ``~/.canrc`` and friends, with an
optional section via ``context``). So socketcan, pcan, kvaser, socketcand or any other
python-can interface is chosen by configuration, with no code change; explicit
arguments win over the configuration.

Two things are added on top:

* the bit rate defaults to the DBC's (1 Mbit/s) when no source sets one;
* for ``socketcand`` the TCP port is probed once with a short timeout before
  python-can connects, because python-can's client retries a refused connection for
  10 s and then raises a bare ``TimeoutError``; and ``tcp_tune`` (TCP_NODELAY) is on
  unless configured, since Nagle's algorithm delays back-to-back 1 kHz frames;
* the socketcand client is python-can's with a handshake that takes frames arriving in
  the same read as the last ``< ok >`` (:class:`SocketcandClient`): python-can's own
  fails to connect when it reads that ``< ok >`` later than the server's grace, e.g. on a
  loaded machine that descheduled it, whenever the bus carries frames;
* the ``virtual`` interface is python-can's (:class:`VirtualClient`: same channels, shared
  with plain ``can.Bus(interface="virtual")`` instances) with a send that copies a frame by
  its fields instead of ``copy.deepcopy`` (2.7 instead of 14 us per frame) and an
  unbounded reception queue in C (``queue.SimpleQueue``: no Python-level locking on put
  and get); both sit twice on the way from a command to an in-process emulator's answer.

Every failure becomes a :class:`~smartbrake.errors.BusError` whose message is one line
naming the interface and channel.
"""

from __future__ import annotations

import logging
import queue
import socket
import time
from typing import Any

import can
from can.interfaces.socketcand.socketcand import SocketCanDaemonBus, convert_ascii_message_to_can_message
from can.interfaces.virtual import VirtualBus, channels_lock

from smartbrake.errors import BusError
from smartbrake.hil.make_dbc import BITRATE
from smartbrake.logs import one_line

#: python-can's bus logger (``VirtualClient.recv`` logs what ``BusABC.recv`` logs).
_CAN_LOG = logging.getLogger("can.bus")
#: How long the socketcand port probe waits for the server to accept [s].
PROBE_TIMEOUT_S = 1.0


class SocketcandClient(SocketCanDaemonBus):
    """python-can's socketcand client; its handshake reads until the whole reply it expects.

    Whatever follows that reply in the same read (the frames a server sends once raw mode
    is on) is kept for :meth:`recv`, in order, instead of failing the handshake.
    """

    def _expect_msg(self, msg: str) -> None:
        state = vars(self)  # python-can's private socket and frame queue (name-mangled)
        sock: socket.socket = state["_SocketCanDaemonBus__socket"]
        queue = state["_SocketCanDaemonBus__message_buffer"]
        got = ""
        while len(got) < len(msg) or ("<" in got[len(msg):] and not got.endswith(">")):
            chunk = sock.recv(256).decode("ascii")
            if not chunk:
                raise can.CanError(f"Expected '{msg}', the server closed the connection after '{got}'")
            got += chunk
        if not got.startswith(msg):
            raise can.CanError(f"Expected '{msg}' got: '{got}'")
        rest = got[len(msg):]
        while (start := rest.find("<")) != -1 and (end := rest.find(">", start)) != -1:
            frame = convert_ascii_message_to_can_message(rest[start:end + 1])
            if frame is not None:
                frame.channel = self.channel
                queue.append(frame)
            rest = rest[end + 1:]


class VirtualClient(VirtualBus):
    """python-can's virtual bus (same channels, same behaviour), copying each frame sent by
    its fields rather than by ``copy.deepcopy``, and receiving through a ``queue.SimpleQueue``
    (unless ``rx_queue_size`` bounds the queue)."""

    def __init__(self, channel: Any = "channel-0", receive_own_messages: bool = False, rx_queue_size: int = 0,
                 **kwargs: Any) -> None:
        super().__init__(channel, receive_own_messages, rx_queue_size, **kwargs)
        if rx_queue_size == 0:
            with channels_lock:
                fast: queue.SimpleQueue[can.Message] = queue.SimpleQueue()
                self.channel[self.channel.index(self.queue)] = fast  # type: ignore[call-overload]
                self.queue = fast  # type: ignore[assignment]  # the same put/get interface

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """python-can's ``recv``, taking a frame already queued straight from the queue when no filter is set
        (the lock-step path's every call): the same frame, and the same debug record, as ``BusABC.recv``
        would give; an empty queue with a timeout other than 0 waits in ``BusABC.recv``."""
        if self._filters is None:
            self._check_if_open()
            try:
                msg = self.queue.get_nowait()
            except queue.Empty:
                if timeout == 0:
                    return None
            else:
                _CAN_LOG.log(self.RECV_LOGGING_LEVEL, "Received: %s", msg)
                return msg
        return super().recv(timeout)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        all_sent = True
        for bus_queue in self.channel:
            if bus_queue is self.queue and not self.receive_own_messages:
                continue
            copy = can.Message(timestamp=timestamp, arbitration_id=msg.arbitration_id,
                               is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                               is_error_frame=msg.is_error_frame, channel=self.channel_id, dlc=msg.dlc,
                               data=bytearray(msg.data), is_fd=msg.is_fd, is_rx=bus_queue is not self.queue,
                               bitrate_switch=msg.bitrate_switch, error_state_indicator=msg.error_state_indicator,
                               check=False)
            try:
                bus_queue.put(copy, block=True, timeout=timeout)
            except queue.Full:
                all_sent = False
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")


def error_text(exc: BaseException, limit: int = 200) -> str:
    """An exception as one line of at most ``limit`` characters, for a user's message.

    python-can's socketcand interface puts the formatted traceback of the socket error into its
    exception's text; that part is cut off (the user gets the error, not our stack).
    """
    return one_line(str(exc), limit) or type(exc).__name__


def describe(config: dict[str, Any]) -> str:
    """``interface 'x' channel 'y'`` (plus ``at host:port`` for network interfaces)."""
    text = f"interface {config.get('interface')!r} channel {config.get('channel')!r}"
    if config.get("host") is not None or config.get("port") is not None:
        text += f" at {config.get('host')}:{config.get('port')}"
    return text


def resolve_config(
    interface: str | None = None,
    channel: str | int | None = None,
    bitrate: int | None = None,
    *,
    context: str | None = None,
    **kwargs: Any,
) -> dict[str, Any]:
    """The bus configuration :func:`open_bus` would use, without opening anything.

    Parameters
    ----------
    interface, channel, bitrate
        Overrides; ``None`` leaves the value to python-can's configuration.
    context
        Section of the python-can configuration file to read.
    **kwargs
        Further interface-specific overrides (``host``, ``port``, ``receive_own_messages``...).

    Raises
    ------
    BusError
        For an unknown interface or a malformed configuration value.
    """
    given = {k: v for k, v in kwargs.items() if v is not None}
    for key, value in (("interface", interface), ("channel", channel), ("bitrate", bitrate)):
        if value is not None:
            given[key] = value
    try:
        config = dict(can.util.load_config(config=given, context=context))
    except (can.CanError, ValueError, TypeError) as exc:
        if "interface" not in given and '"None"' in str(exc):  # no source names one
            raise BusError(
                "no CAN interface configured: pass interface=..., set CAN_INTERFACE, "
                "or write a python-can config file (~/.canrc)"
            ) from None
        raise BusError(f"bad CAN bus configuration ({describe(given)}): {error_text(exc)}") from None
    if config.get("bitrate") is None:
        config["bitrate"] = BITRATE
    if config["interface"] == "socketcand":
        config.setdefault("tcp_tune", True)
    return config


def _probe_socketcand(config: dict[str, Any]) -> None:
    missing = [key for key in ("channel", "host", "port") if config.get(key) is None]
    if missing:
        raise BusError(f"socketcand needs {', '.join(missing)} ({describe(config)})")
    try:
        with socket.create_connection((config["host"], int(config["port"])), PROBE_TIMEOUT_S):
            pass
    except OSError as exc:
        raise BusError(
            f"cannot reach a socketcand server ({describe(config)}): {error_text(exc)}"
        ) from None


def open_bus(
    interface: str | None = None,
    channel: str | int | None = None,
    bitrate: int | None = None,
    *,
    context: str | None = None,
    **kwargs: Any,
) -> can.BusABC:
    """Open a python-can bus from its configuration plus explicit overrides.

    Parameters
    ----------
    interface, channel, bitrate, context, **kwargs
        As for :func:`resolve_config`.

    Returns
    -------
    can.BusABC
        The open bus; the caller shuts it down (it is a context manager).

    Raises
    ------
    BusError
        If the interface is unknown or cannot be loaded, the channel is missing, or the
        bus cannot be opened; the message is one line naming interface and channel.

    Examples
    --------
    >>> bus = open_bus("socketcand", "can0", host="127.0.0.1", port=29536)  # doctest: +SKIP
    """
    config = resolve_config(interface, channel, bitrate, context=context, **kwargs)
    if config["interface"] == "socketcand":
        _probe_socketcand(config)
    try:
        if config["interface"] == "socketcand":  # what can.Bus(ignore_config=True) does, with our client
            options = {k: v for k, v in config.items() if k not in ("interface", "channel")}
            return SocketcandClient(config["channel"], **options)
        if config["interface"] == "virtual":
            options = {k: v for k, v in config.items() if k not in ("interface", "channel")}
            return VirtualClient(config["channel"], **options)
        return can.Bus(ignore_config=True, **config)
    except Exception as exc:  # an interface plug-in may raise anything (kvaser: NameError)
        raise BusError(
            f"cannot open CAN bus ({describe(config)}): {type(exc).__name__}: {error_text(exc)}"
        ) from None
