"""Frame layouts compiled once from the DBC: integer masks and shifts per signal.

cantools' generic ``Message.encode``/``decode`` builds dicts, walks format strings and
dispatches per conversion on every frame (15-20 us each here). A :class:`FrameLayout`
is made once per message from cantools' own signal definitions (start bit, length, byte
order, sign, scale, offset, valid range) and then packs and unpacks a frame with one
``int.from_bytes``/``to_bytes`` and a shift and a mask per signal, in a fixed signal
order (the message dataclass's :attr:`~smartbrake.hil.messages.RigMessage.SIGNALS`).

The arithmetic is cantools' own, so the bits are the same (``tests/test_can_layout.py``
checks that against cantools over random and edge values of every signal):

* physical -> raw: ``round((value - offset) / scale)`` (cantools' linear conversion; its
  integer conversion's ``divmod`` path gives the same integer for every finite value);
* raw -> physical: ``raw * scale + offset`` with cantools' scale and offset objects
  (ints stay ints, as cantools returns them);
* Intel signals at ``start`` of the little-endian payload integer, Motorola signals at
  ``8 * length - (network start bit + length)`` of the big-endian one, two's complement
  for signed signals; unused bits are 0 (no padding).

Floating-point signals and multiplexed messages are not supported (the rig's DBC has
none): :func:`compile_layout` refuses them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from cantools.database import Message, Signal

from smartbrake.errors import InputError, SignalRangeError


def raw_limits(signal: Signal) -> tuple[int, int]:
    """Smallest and largest raw value the signal's bits can hold."""
    if signal.is_signed:
        return -(1 << (signal.length - 1)), (1 << (signal.length - 1)) - 1
    return 0, (1 << signal.length) - 1


@dataclass(frozen=True)
class SignalLayout:
    """Where one signal sits in the payload integer and how its value scales.

    Attributes
    ----------
    name, unit
        DBC name and unit.
    big_endian
        Motorola byte order (the field is in the big-endian payload integer).
    shift, mask
        The field is ``(payload_int >> shift) & mask``.
    sign_bit
        ``1 << (length - 1)`` for a signed signal, 0 for an unsigned one.
    scale, offset
        cantools' conversion (physical = raw * scale + offset).
    raw_low, raw_high
        Raw range the bits can hold.
    minimum, maximum
        Valid physical range (``-inf``/``inf`` where the DBC gives none).
    """

    name: str
    unit: str
    big_endian: bool
    shift: int
    mask: int
    sign_bit: int
    scale: float
    offset: float
    raw_low: int
    raw_high: int
    minimum: float
    maximum: float

    def scaled(self, raw: int) -> float:
        """The physical value of a raw value."""
        return raw * self.scale + self.offset

    def to_raw(self, message: str, value: float) -> int:
        """The raw value for a physical one (no valid-range check).

        Raises
        ------
        SignalRangeError
            ``value`` is not finite, or the bits cannot carry it.
        """
        if not math.isfinite(value):
            raise self.not_carried(message, value)
        raw = round((value - self.offset) / self.scale)
        if not self.raw_low <= raw <= self.raw_high:
            raise self.not_carried(message, value)
        return raw

    def not_carried(self, message: str, value: float) -> SignalRangeError:
        """The error for a value the bits cannot carry (not finite, or not representable)."""
        if not math.isfinite(value):
            return SignalRangeError(message, self.name, value, "not a finite number")
        return SignalRangeError(message, self.name, value,
                                f"not representable in [{self.scaled(self.raw_low)}, {self.scaled(self.raw_high)}]")

    def range_error(self, message: str, value: float) -> SignalRangeError:
        """The error for a value outside the valid range."""
        low = None if self.minimum == -math.inf else self.minimum
        high = None if self.maximum == math.inf else self.maximum
        return SignalRangeError(message, self.name, value, f"outside the valid range [{low}, {high}] {self.unit}")


def signal_layout(message: Message, signal: Signal) -> SignalLayout:
    """The compiled layout of one signal of ``message``."""
    conversion = signal.conversion
    if conversion.is_float or conversion.scale == 0:
        raise InputError(f"{message.name}.{signal.name}: floating-point or zero-scale signals have no frame layout")
    low, high = raw_limits(signal)
    big = signal.byte_order == "big_endian"
    if big:
        network_start = 8 * (signal.start // 8) + (7 - signal.start % 8)
        shift = 8 * message.length - (network_start + signal.length)
    else:
        shift = signal.start
    if shift < 0 or shift + signal.length > 8 * message.length:
        raise InputError(f"{message.name}.{signal.name}: bits {shift}..{shift + signal.length - 1} "
                         f"outside the {message.length}-byte payload")
    return SignalLayout(
        signal.name, signal.unit or "", big, shift, (1 << signal.length) - 1,
        (1 << (signal.length - 1)) if signal.is_signed else 0, conversion.scale, conversion.offset, low, high,
        -math.inf if signal.minimum is None else signal.minimum, math.inf if signal.maximum is None else signal.maximum,
    )


def _narrower(signal: SignalLayout) -> bool:
    """Whether the signal's valid range leaves out values its bits can carry."""
    ends = (signal.scaled(signal.raw_low), signal.scaled(signal.raw_high))
    return signal.minimum > min(ends) or signal.maximum < max(ends)


class FrameLayout:
    """The compiled layout of one message, for values in a fixed signal order.

    Parameters
    ----------
    message
        The cantools message.
    order
        Names of the signals :meth:`encode` takes and :meth:`decode` returns first, in
        this order. Signals of the message not named are encoded as 0; :meth:`decode`
        returns those with a narrower valid range than their bits after the named ones
        (their range is checked too).
    """

    def __init__(self, message: Message, order: Sequence[str]) -> None:
        if message.is_multiplexed() or message.is_container:
            raise InputError(f"{message.name}: multiplexed and container messages have no frame layout")
        by_name = {s.name: s for s in message.signals}
        missing = [name for name in order if name not in by_name]
        if missing:
            raise InputError(f"no signal {', '.join(missing)} in message {message.name}")
        self.name: str = message.name
        self.frame_id: int = message.frame_id
        self.length: int = message.length
        layouts = {s.name: signal_layout(message, s) for s in message.signals}
        checked = [s.name for s in message.signals if _narrower(layouts[s.name])]
        extra = [name for name in checked if name not in order]
        #: Every decoded signal: the named ones, then the unnamed ones with a range to check.
        self.signals: tuple[SignalLayout, ...] = tuple(layouts[n] for n in (*order, *extra))
        self._encoded = self.signals[:len(order)]
        self._any_big = any(s.big_endian for s in layouts.values())
        self._unpack = tuple((s.big_endian, s.shift, s.mask, s.sign_bit, s.scale, s.offset) for s in self.signals)
        #: What :meth:`encode` needs of each encoded signal, unpacked once (no attribute look-up per frame).
        self._pack = tuple((s, s.minimum, s.maximum, s.mask, s.shift, s.big_endian) for s in self._encoded)
        position = {s.name: i for i, s in enumerate(self.signals)}
        #: (index in :attr:`signals`, minimum, maximum, name) of every signal whose valid range is
        #: narrower than its bits, in the message's signal order (the order of ``out_of_range``).
        self._checked: tuple[tuple[int, float, float, str], ...] = tuple(
            (position[n], layouts[n].minimum, layouts[n].maximum, n) for n in checked
        )

    def encode(self, values: Sequence[float], check_range: bool = True) -> bytearray:
        """The payload carrying ``values`` (in the layout's order), unused bits 0.

        Raises
        ------
        SignalRangeError
            For the first value outside its valid range (``check_range``), not finite,
            or not representable.
        """
        name = self.name
        little = big = 0
        for (signal, low, high, mask, shift, big_endian), value in zip(self._pack, values, strict=True):
            if check_range and (value < low or value > high):
                raise signal.range_error(name, value)
            raw = signal.to_raw(name, value)  # a call per signal: 0-2 % of a lock-step tick (rig_tick.py)
            if big_endian:
                big |= (raw & mask) << shift
            else:
                little |= (raw & mask) << shift
        data = bytearray(little.to_bytes(self.length, "little"))
        if big:
            merged = int.from_bytes(data, "big") | big
            data[:] = merged.to_bytes(self.length, "big")
        return data

    def decode(self, data: bytes | bytearray) -> list[float]:
        """The physical values of :attr:`signals` in ``data`` (exactly :attr:`length` bytes)."""
        little = int.from_bytes(data, "little")
        big = int.from_bytes(data, "big") if self._any_big else 0
        out = []
        for big_endian, shift, mask, sign_bit, scale, offset in self._unpack:
            raw = ((big if big_endian else little) >> shift) & mask
            if raw & sign_bit:
                raw -= sign_bit << 1
            out.append(raw * scale + offset)
        return out

    def out_of_range(self, values: Sequence[float]) -> tuple[str, ...]:
        """Names of the decoded ``values`` outside their valid range, in the message's order."""
        return tuple(name for i, low, high, name in self._checked if values[i] < low or values[i] > high)
