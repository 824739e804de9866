"""The one place that turns brake-rig message dataclasses into CAN frames and back.

The DBC (:data:`DBC_PATH`) is loaded once per process (:func:`load_database`). A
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
import math
import time
from dataclasses import dataclass, field
from typing import Generic, cast

import can
import cantools
from cantools.database import Database, Message, Signal

from smartbrake.errors import InputError, SignalRangeError
from smartbrake.hil.e2e import E2EChecker, E2EConfig, E2ECounts, E2EProtector, E2EResult
from smartbrake.hil.make_dbc import DBC_PATH
from smartbrake.hil.messages import MESSAGE_TYPES, MessageT, RigMessage

#: Signals of the E2E header, filled by the codec, not by the dataclasses.
E2E_SIGNALS = ("Crc", "AliveCounter")


@functools.cache
def load_database() -> Database:
    """The brake-rig database, parsed once per process."""
    db = cantools.database.load_file(DBC_PATH, strict=True)
    assert isinstance(db, Database)
    return db


def _signal(message_name: str, signal_name: str) -> Signal:
    try:
        return load_database().get_message_by_name(message_name).get_signal_by_name(signal_name)
    except KeyError:
        raise InputError(f"no signal {message_name}.{signal_name} in {DBC_PATH.name}") from None


def raw_limits(signal: Signal) -> tuple[int, int]:
    """Smallest and largest raw value the signal's bits can hold."""
    if signal.is_signed:
        return -(1 << (signal.length - 1)), (1 << (signal.length - 1)) - 1
    return 0, (1 << signal.length) - 1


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


def _to_raw(message: str, signal: Signal, value: float) -> int:
    if not math.isfinite(value):
        raise SignalRangeError(message, signal.name, value, "not a finite number")
    raw = signal.conversion.numeric_scaled_to_raw(value)
    low, high = raw_limits(signal)
    if not low <= raw <= high:
        lo = signal.conversion.raw_to_scaled(low, decode_choices=False)
        hi = signal.conversion.raw_to_scaled(high, decode_choices=False)
        raise SignalRangeError(message, signal.name, value, f"not representable in [{lo}, {hi}]")
    return int(raw)


def _outside_valid_range(signal: Signal, value: float) -> bool:
    return (signal.minimum is not None and value < signal.minimum) or (
        signal.maximum is not None and value > signal.maximum
    )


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
    signal = _signal(message_name, signal_name)
    return float(scaled(signal, _to_raw(message_name, signal, value)))


def resolution(message_name: str, signal_name: str) -> float:
    """The signal's quantization step (its DBC scale) in physical units."""
    return float(_signal(message_name, signal_name).conversion.scale)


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
    kind: type[RigMessage]
    config: E2EConfig
    protector: E2EProtector | None = None
    checker: E2EChecker | None = None
    out_of_range: int = 0
    out_of_range_by_signal: dict[str, int] = field(default_factory=dict)

    def receiver(self) -> E2EChecker:
        """The message's checker, created on first use."""
        if self.checker is None:
            self.checker = E2EChecker(self.config, self.message.length)
        return self.checker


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
        self._by_name: dict[str, _Entry] = {}
        self._by_id: dict[int, _Entry] = {}
        for name, kind in MESSAGE_TYPES.items():
            message = db.get_message_by_name(name)
            entry = _Entry(message, kind, read_e2e_config(message, timeout_cycles, db))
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
        raw = self._raw_signals(entry, message, check_range)
        data = bytearray(entry.message.encode(raw, scaling=False, padding=False, strict=False))
        if entry.protector is None:
            entry.protector = E2EProtector(entry.config)
        entry.protector.protect(data)
        return can.Message(
            arbitration_id=entry.message.frame_id, is_extended_id=False, data=data,
            dlc=len(data),
        )

    @staticmethod
    def _raw_signals(entry: _Entry, message: RigMessage, check_range: bool) -> dict[str, int]:
        name = entry.message.name
        physical = message.to_signals()
        raw = dict.fromkeys(E2E_SIGNALS, 0)
        for signal_name, value in physical.items():
            signal = entry.message.get_signal_by_name(signal_name)
            if check_range and _outside_valid_range(signal, value):
                raise SignalRangeError(
                    name, signal_name, value,
                    f"outside the valid range [{signal.minimum}, {signal.maximum}] {signal.unit}",
                )
            raw[signal_name] = _to_raw(name, signal, value)
        return raw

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
        result = entry.receiver().check(data, time.monotonic_ns() if rx_ns is None else rx_ns)
        if not result.status.usable:
            return Reception(entry.message.name, result, None)
        physical = decode_numbers(entry.message, data)
        bad = tuple(
            signal.name
            for signal in entry.message.signals
            if _outside_valid_range(signal, float(physical[signal.name]))
        )
        if bad:
            entry.out_of_range += 1
            for name in bad:
                entry.out_of_range_by_signal[name] = entry.out_of_range_by_signal.get(name, 0) + 1
            return Reception(entry.message.name, result, None, bad)
        value = entry.kind.from_signals(physical)
        return Reception(entry.message.name, result, value)

    def arm_timeouts(self, now_ns: int, message_names: tuple[str, ...]) -> None:
        """Start the timeout clock of messages expected from now on, before their first frame."""
        for name in message_names:
            self._entry(name).receiver().arm(now_ns)

    def check_timeouts(self, now_ns: int) -> tuple[str, ...]:
        """Names of the received (or armed) messages that are timed out at ``now_ns``."""
        return tuple(
            name
            for name, entry in self._by_name.items()
            if entry.checker is not None and entry.checker.check_timeout(now_ns)
        )

    def receive_counts(self, message_name: str) -> ReceiveCounts:
        """Counts of E2E classifications, lost frames, timeouts and range failures."""
        entry = self._entry(message_name)
        return ReceiveCounts(
            entry.receiver().counts, entry.out_of_range, dict(entry.out_of_range_by_signal)
        )
