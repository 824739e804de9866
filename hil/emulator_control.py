"""The rig emulator's test-only control message, ``EmulatorControl`` (0x7F0).

Real rigs do not implement it; it lives in its own database,
:data:`~smartbrake.hil.make_dbc.EMULATOR_DBC_PATH`. The master's rig interface sends it
to inject faults at scenario times and, in lock-step, to synchronise with (and reset) the
emulator before a run. It is E2E protected like every rig message.

Requests
--------
``Sync``
    answer with one RigStatus and one RigFeedback of the current (unstepped) values,
    the feedback echoing ``Sequence`` and the request's alive counter;
``Reset``
    restart the emulated plant at t = 0, clear faults and the watchdog, then as Sync;
``Inject``
    start a fault now (kind, target, value, duration);
``Clear``
    end every fault.

Lock-step answer
----------------
``EmulatorPeriodEnd`` (0x7F1, emulator -> master) closes the period of one ValveCommand:
every frame the emulator sent for that period (RigFeedback, RigStatus, RigHeartbeat, and
delayed frames released in it) precedes it on the bus. The master waits for it instead
of for a RigFeedback, so a dropped, corrupted or held reply is a fault of that period and
never a wall-clock wait. ``Dead = 1``: the emulator dies after this period (``die``).
"""

from __future__ import annotations

import enum
import functools
from dataclasses import dataclass

import can
import cantools
from cantools.database import Database, Message

from smartbrake.hil.codec import decode_numbers, read_e2e_config
from smartbrake.hil.e2e import E2EChecker, E2EProtector
from smartbrake.hil.faults import FRACTION_KINDS, TARGET_CODES, TARGETS, FaultKind, FaultSpec
from smartbrake.hil.make_dbc import EMULATOR_DBC_PATH

MESSAGE = "EmulatorControl"
PERIOD_END = "EmulatorPeriodEnd"


class Request(enum.IntEnum):
    """The ``Request`` signal."""

    SYNC = 0
    INJECT = 1
    CLEAR = 2
    RESET = 3


@dataclass(frozen=True)
class ControlRequest:
    """One decoded EmulatorControl frame.

    Attributes
    ----------
    request
        What to do.
    fault
        The fault to inject (``Inject`` only).
    sequence
        Echoed by the answer to Sync and Reset.
    counter
        The frame's alive counter (echoed too).
    """

    request: Request
    fault: FaultSpec | None = None
    sequence: int = 0
    counter: int = 0


@functools.cache
def load_database() -> Database:
    """The emulator's database, parsed once per process."""
    db = cantools.database.load_file(EMULATOR_DBC_PATH, strict=True)
    assert isinstance(db, Database)
    return db


def _message() -> Message:
    return load_database().get_message_by_name(MESSAGE)


def frame_id() -> int:
    """Arbitration id of EmulatorControl."""
    return int(_message().frame_id)


class ControlCodec:
    """Encoder (master side) and decoder (emulator side) of EmulatorControl, with E2E.

    Timeouts are not checked: the message is sent on demand, not cyclically.
    """

    def __init__(self) -> None:
        self._message = _message()
        config = read_e2e_config(self._message, 0.0, load_database())
        self._protector = E2EProtector(config)
        self._checker = E2EChecker(config, self._message.length)

    def encode(self, request: Request, fault: FaultSpec | None = None, sequence: int = 0) -> can.Message:
        """The frame for one request."""
        if fault is None:
            value = 0.0
        elif fault.kind in FRACTION_KINDS:
            value = fault.fraction
        else:
            value = fault.value or 0.0
        signals = {
            "Crc": 0, "AliveCounter": 0, "Request": int(request),
            "FaultKind": 0 if fault is None else int(fault.kind),
            "FaultTarget": TARGET_CODES[None if fault is None else fault.target],
            "FaultValue": value, "FaultDuration": 0.0 if fault is None else fault.duration,
            "Sequence": sequence % 256,
        }
        data = bytearray(self._message.encode(signals, scaling=True, padding=False, strict=True))
        self._protector.protect(data)
        return can.Message(arbitration_id=self._message.frame_id, is_extended_id=False, data=data, dlc=len(data))

    def decode(self, frame: can.Message, rx_ns: int) -> ControlRequest | None:
        """The request in ``frame``, or ``None`` if it fails E2E (counted) or is not EmulatorControl.

        A repeated alive counter is accepted: requests are idempotent only at the
        sender's discretion, and the emulator must not ignore a retransmitted reset.
        """
        if frame.arbitration_id != self._message.frame_id or frame.is_extended_id:
            return None
        data = bytes(frame.data[: frame.dlc])
        result = self._checker.check(data, rx_ns)
        if not (result.status.usable or result.status.name in ("REPEATED", "WRONG_SEQUENCE")):
            return None
        s = decode_numbers(self._message, data)
        request = Request(int(s["Request"]))
        fault = None
        if request == Request.INJECT:
            kind = FaultKind(int(s["FaultKind"]))
            value = float(s["FaultValue"])
            keep = kind in FRACTION_KINDS or kind == FaultKind.DELAY
            fault = FaultSpec(kind, value if keep else None, 0.0,
                              float(s["FaultDuration"]), TARGETS[int(s["FaultTarget"])])
        return ControlRequest(request, fault, int(s["Sequence"]), result.counter)


@dataclass(frozen=True)
class PeriodEnd:
    """One decoded EmulatorPeriodEnd frame: the command's ``sequence``, and whether the emulator died."""

    sequence: int
    dead: bool


def period_end_frame_id() -> int:
    """Arbitration id of EmulatorPeriodEnd."""
    return int(load_database().get_message_by_name(PERIOD_END).frame_id)


#: One marker a period, of 512 possible payloads (the shipped DBC's): each encoded (before E2E) and decoded by
#: cantools once per process, not once per codec (a lock-step run's first 256 periods otherwise).
_END_PAYLOADS: dict[tuple[int, bool], bytes] = {}
_END_VALUES: dict[bytes, PeriodEnd] = {}


class PeriodEndCodec:
    """Encoder (emulator side) and decoder (master side) of EmulatorPeriodEnd, with E2E."""

    def __init__(self) -> None:
        self._message = load_database().get_message_by_name(PERIOD_END)
        self.frame_id = int(self._message.frame_id)
        config = read_e2e_config(self._message, 0.0, load_database())
        self._protector = E2EProtector(config)
        self._checker = E2EChecker(config, self._message.length)

    def encode(self, sequence: int, dead: bool = False) -> can.Message:
        """The frame ending the period of ValveCommand ``sequence``."""
        key = (sequence % 256, bool(dead))
        payload = _END_PAYLOADS.get(key)
        if payload is None:
            signals = {"Crc": 0, "AliveCounter": 0, "Dead": int(dead), "Sequence": sequence % 256}
            payload = _END_PAYLOADS[key] = bytes(self._message.encode(signals, scaling=True, padding=False, strict=True))
        data = bytearray(payload)
        self._protector.protect(data)
        return can.Message(arbitration_id=self._message.frame_id, is_extended_id=False, data=data, dlc=len(data))

    def decode(self, frame: can.Message) -> PeriodEnd | None:
        """The marker in ``frame``, or ``None`` if it is another message or fails its CRC."""
        if frame.arbitration_id != self._message.frame_id or frame.is_extended_id:
            return None
        data = bytes(frame.data[: frame.dlc])
        result = self._checker.check(data, 0)
        if result.status.name in ("WRONG_CRC", "WRONG_LENGTH"):
            return None
        end = _END_VALUES.get(data)
        if end is None:
            s = decode_numbers(self._message, data)
            end = _END_VALUES[data] = PeriodEnd(int(s["Sequence"]), bool(s["Dead"]))
        return end
