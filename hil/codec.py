"""The one place that turns brake-rig message dataclasses into CAN frames and back.

The DBC (:data:`DBC_PATH`) is loaded once per process (:func:`load_database`), and each
message's frame layout is compiled from it once per codec
(:class:`~smartbrake.hil.layout.FrameLayout`: masks and shifts, no cantools call per
frame). A
:class:`Codec` belongs to one node (the master's rig interface, or the rig emulator):
it owns an :class:`~smartbrake.hil.e2e.E2EProtector` per message it sends and an
:class:`~smartbrake.hil.e2e.E2EChecker` per message it receives, created on first use,
with the E2E parameters read from the DBC attributes.

Receiving never raises for a bad frame: :meth:`Codec.decode` classifies it and counts
it, and only a frame that passes E2E *and* the range check of every signal is delivered
as a value. Sending raises :class:`SignalRangeError`, naming the message and signal,
for a value the frame cannot carry (or, by default, outside the signal's valid range).
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field
from typing import Generic, cast

import can
import cantools
from cantools.database import Database, Message, Signal

from smartbrake.errors import InputError
from smartbrake.hil.e2e import E2EChecker, E2EConfig, E2ECounts, E2EProtector, E2EResult, E2EStatus
from smartbrake.hil.layout import FrameLayout, SignalLayout, raw_limits, signal_layout
from smartbrake.hil.make_dbc import DBC_PATH
from smartbrake.hil.messages import FAULT_SIGNALS, MESSAGE_TYPES, MessageT, RigFault, RigMessage

__all__ = ["Codec", "Reception", "ReceiveCounts", "decode_numbers", "describe_faults", "load_database", "quantize", "raw_limits",
           "read_e2e_config", "resolution", "scaled"]


@functools.cache
def load_database() -> Database:
    """The brake-rig database, parsed once per process."""
    db = cantools.database.load_file(DBC_PATH, strict=True)
    assert isinstance(db, Database)
    return db


def _layouts(database: Database) -> dict[str, FrameLayout]:
    """The compiled layout of every rig message, in its dataclass's signal order."""
    return {name: FrameLayout(database.get_message_by_name(name), kind.SIGNALS) for name, kind in MESSAGE_TYPES.items()}


@functools.cache
def _shipped_layouts() -> dict[str, FrameLayout]:
    """:func:`_layouts` of the shipped DBC, compiled once per process (layouts are immutable)."""
    return _layouts(load_database())


@functools.cache
def _signal(message_name: str, signal_name: str) -> tuple[Signal, SignalLayout]:
    """A shipped signal and its compiled layout, made once per process (:func:`quantize` runs every period)."""
    try:
        message = load_database().get_message_by_name(message_name)
        signal = message.get_signal_by_name(signal_name)
    except KeyError:
        raise InputError(f"no signal {message_name}.{signal_name} in {DBC_PATH.name}") from None
    return signal, signal_layout(message, signal)


def scaled(signal: Signal, raw: float) -> float:
    """The physical value of a raw value of ``signal`` (choices not decoded)."""
    # cantools types a scaled value as int | float | str | NamedSignalValue; without
    # decode_choices it is a number
    return cast(float, signal.conversion.raw_to_scaled(raw, decode_choices=False))


def decode_numbers(message: Message, data: bytes) -> dict[str, float]:
    """The physical values of the signals of ``message`` in ``data``, by name (choices not decoded)."""
    # cantools types decode() for container messages (a list) and named choices too;
    # a plain message decoded without choices gives a dict of numbers
    return cast("dict[str, float]", message.decode(data, decode_choices=False, scaling=True))


def quantize(message_name: str, signal_name: str, value: float) -> float:
    """The physical value a frame carries for ``value``: what the receiver decodes.

    Use it to compare a result through the CAN link with one without it, e.g. an FMU
    run against an emulated rig, "within the DBC quantization".

    Parameters
    ----------
    message_name, signal_name
        DBC names, e.g. ``("RigFeedback", "CaliperPressure")``.
    value
        Physical value.

    Returns
    -------
    float
        ``value`` rounded to the signal's resolution (scale and offset).

    Raises
    ------
    SignalRangeError
        If the signal's bits cannot carry ``value``.
    """
    layout = _signal(message_name, signal_name)[1]
    return float(layout.scaled(layout.to_raw(message_name, value)))


def resolution(message_name: str, signal_name: str) -> float:
    """The signal's quantization step (its DBC scale) in physical units."""
    return float(_signal(message_name, signal_name)[1].scale)


@dataclass(frozen=True)
class Reception(Generic[MessageT]):
    """One received frame of a known message, classified.

    Attributes
    ----------
    name
        DBC message name.
    e2e
        E2E status, alive counter and frames lost before this one.
    value
        The decoded message, or ``None`` if it must not be used (bad E2E status or a
        signal outside its valid range).
    out_of_range
        Names of the signals outside their valid range (then ``value`` is ``None``).
    """

    name: str
    e2e: E2EResult
    value: MessageT | None
    out_of_range: tuple[str, ...] = ()

    @property
    def valid(self) -> bool:
        """Whether :attr:`value` may be used."""
        return self.value is not None


@dataclass
class ReceiveCounts:
    """What a codec has seen of one received message."""

    e2e: E2ECounts
    #: Frames that passed E2E but carried a signal outside its valid range.
    out_of_range: int = 0
    #: The same, per signal.
    out_of_range_by_signal: dict[str, int] = field(default_factory=dict)


@dataclass
class _Entry:
    message: Message
    layout: FrameLayout
    kind: type[RigMessage]
    config: E2EConfig
    protector: E2EProtector | None = None
    checker: E2EChecker | None = None
    out_of_range: int = 0
    out_of_range_by_signal: dict[str, int] = field(default_factory=dict)



def describe_faults(faults: int) -> str:
    """The fault bits set in ``faults``, each with what it means (its comment in the DBC), or
    ``"no fault bits"``: e.g. ``"TIMEOUT: A master message (ValveCommand, RigSetpoint, heartbeat) timed out"``."""
    status = load_database().get_message_by_name("RigStatus")
    return "; ".join(f"{bit.name}: {str(status.get_signal_by_name(FAULT_SIGNALS[bit]).comment).rstrip('.')}"
                     for bit in RigFault if bit and bit in RigFault(faults)) or "no fault bits"


def read_e2e_config(message: Message, timeout_cycles: float, database: Database) -> E2EConfig:
    """A message's E2E parameters from its DBC attributes.

    Parameters
    ----------
    message
        The cantools message.
    timeout_cycles
        Timeout in multiples of the message's cycle time (0: no timeout).
    database
        The database holding the attribute defaults.
    """
    attributes = message.dbc.attributes if message.dbc else {}
    definitions = database.dbc.attribute_definitions if database.dbc else {}
    ids_text = attributes["E2EDataIDList"].value
    if "E2EMaxDeltaCounter" in attributes:
        max_delta = int(attributes["E2EMaxDeltaCounter"].value)
    else:
        default = definitions["E2EMaxDeltaCounter"].default_value
        if default is None:
            raise TypeError("E2EMaxDeltaCounter has neither a value nor a default")
        max_delta = int(default)
    cycle_ns = int(message.cycle_time or 0) * 1_000_000
    return E2EConfig(
        data_id_list=tuple(int(x, 16) for x in str(ids_text).split(",")),
        max_delta_counter=max_delta,
        timeout_ns=round(cycle_ns * timeout_cycles),
    )


class Codec:
    """Encoder and decoder of the brake-rig messages for one node, with E2E state.

    Parameters
    ----------
    timeout_cycles
        A received message times out after this many of its cycle times without a
        usable frame (see :meth:`check_timeouts`).
    database
        A cantools database to use instead of the shipped DBC (tests).

    Notes
    -----
    Not thread-safe: one codec per thread (the E2E counters are per node anyway).
    """

    def __init__(self, *, timeout_cycles: float = 3.0, database: Database | None = None) -> None:
        db = database or load_database()
        layouts = _shipped_layouts() if database is None else _layouts(db)
        self._by_name: dict[str, _Entry] = {}
        self._by_id: dict[int, _Entry] = {}
        self._checkers: list[tuple[str, E2EChecker]] = []  # created on a message's first reception or arm
        #: Grows whenever a count that :meth:`receive_counts` reports may have changed by other
        #: than a good frame (a bad E2E status, a range failure, a timeout): a caller that sums
        #: the counts each period compares it instead of summing.
        self.anomalies = 0
        for name, kind in MESSAGE_TYPES.items():
            message = db.get_message_by_name(name)
            entry = _Entry(message, layouts[name], kind,
                           read_e2e_config(message, timeout_cycles, db))
            self._by_name[name] = entry
            self._by_id[message.frame_id] = entry

    def e2e_config(self, message_name: str) -> E2EConfig:
        """The E2E parameters of a message."""
        return self._entry(message_name).config

    def frame_id(self, message_name: str) -> int:
        """The arbitration id of a message."""
        return int(self._entry(message_name).message.frame_id)

    def _entry(self, message_name: str) -> _Entry:
        try:
            return self._by_name[message_name]
        except KeyError:
            raise InputError(f"no message {message_name!r} in {DBC_PATH.name}") from None

    def encode(self, message: RigMessage, *, check_range: bool = True) -> can.Message:
        """The frame for ``message``, with the next alive counter and its CRC.

        Parameters
        ----------
        message
            A message dataclass.
        check_range
            Reject values outside the signals' valid ranges. ``False`` still rejects
            what the bits cannot carry; it exists to inject range faults.

        Returns
        -------
        can.Message
            Standard-id data frame, DLC as in the DBC.

        Raises
        ------
        SignalRangeError
            Naming the first offending signal. The alive counter does not advance.
        """
        entry = self._entry(message.MESSAGE)
        layout = entry.layout
        data = layout.encode(message.to_values(), check_range)
        if entry.protector is None:
            entry.protector = E2EProtector(entry.config)
        entry.protector.protect(data)
        return can.Message(arbitration_id=layout.frame_id, is_extended_id=False, data=data, dlc=layout.length)

    def decode(self, frame: can.Message, rx_ns: int | None = None) -> Reception[RigMessage] | None:
        """Classify and decode one received frame.

        Parameters
        ----------
        frame
            A received frame.
        rx_ns
            Reception time in ns (default: ``time.monotonic_ns()``), on the clock later
            given to :meth:`check_timeouts`.

        Returns
        -------
        Reception or None
            ``None`` for a frame that is not one of the brake-rig messages (other id,
            extended id, remote or error frame); otherwise the classified reception.
        """
        if frame.is_extended_id or frame.is_remote_frame or frame.is_error_frame:
            return None
        entry = self._by_id.get(frame.arbitration_id)
        if entry is None:
            return None
        data = bytes(frame.data[: frame.dlc])
        result = self._receiver(entry).check(data, time.monotonic_ns() if rx_ns is None else rx_ns)
        status = result.status
        if status is not E2EStatus.OK:
            self.anomalies += 1
            if not status.usable:
                return Reception(entry.message.name, result, None)
        layout = entry.layout
        physical = layout.decode(data)
        bad = layout.out_of_range(physical)
        if bad:
            self.anomalies += 1
            entry.out_of_range += 1
            for name in bad:
                entry.out_of_range_by_signal[name] = entry.out_of_range_by_signal.get(name, 0) + 1
            return Reception(layout.name, result, None, bad)
        return Reception(layout.name, result, entry.kind.from_values(physical))

    def arm_timeouts(self, now_ns: int, message_names: tuple[str, ...], *, restart: bool = False) -> None:
        """Start the timeout clock of messages expected from now on, before their first frame
        (``restart``: also of those received before, see :meth:`~smartbrake.hil.e2e.E2EChecker.arm`)."""
        for name in message_names:
            self._receiver(self._entry(name)).arm(now_ns, restart=restart)

    def _receiver(self, entry: _Entry) -> E2EChecker:
        """The message's checker, created on first use."""
        if entry.checker is None:
            entry.checker = E2EChecker(entry.config, entry.message.length)
            self._checkers.append((entry.message.name, entry.checker))
        return entry.checker

    def timed_out(self, message_name: str, now_ns: int, timeout_ns: int) -> bool:
        """Whether a received message's last usable frame is older than ``timeout_ns`` at ``now_ns``
        (never received, nor armed: no)."""
        checker = self._entry(message_name).checker
        return checker is not None and checker.check_timeout(now_ns, timeout_ns)

    def timeout_due(self, message_name: str, timeout_ns: int) -> int | None:
        """When a received (or armed) message times out if no usable frame comes before, ns (None: never)."""
        checker = self._entry(message_name).checker
        return None if checker is None else checker.timeout_due(timeout_ns)

    def check_timeouts(self, now_ns: int) -> tuple[str, ...]:
        """Names of the received (or armed) messages that are timed out at ``now_ns``."""
        timed_out: tuple[str, ...] = ()
        for name, checker in self._checkers:
            if checker.check_timeout(now_ns):
                timed_out += (name,)
        if timed_out:
            self.anomalies += 1
        return timed_out

    def receive_counts(self, message_name: str) -> ReceiveCounts:
        """Counts of E2E classifications, lost frames, timeouts and range failures."""
        entry = self._entry(message_name)
        return ReceiveCounts(
            self._receiver(entry).counts, entry.out_of_range, dict(entry.out_of_range_by_signal)
        )
