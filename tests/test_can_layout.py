"""The compiled frame layouts against cantools' own encode and decode (the independent truth).

For every message and signal of the rig's DBC, and for a second DBC with Motorola,
signed, offset and fractional-scale signals: random and edge values encode to the bits
cantools gives (``Message.encode``, scaling on, no padding) and decode to the values
cantools gives (``Message.decode``, no choices). The codec's value checks (finite,
representable, valid range) fire exactly where cantools' raw limits and the DBC ranges say.
"""

from __future__ import annotations

import math
import random

import cantools
import pytest
from cantools.database import Database, Message, Signal

from smartbrake.errors import SignalRangeError
from smartbrake.hil.codec import Codec, load_database
from smartbrake.hil.layout import FrameLayout, raw_limits
from smartbrake.hil.messages import MESSAGE_TYPES

#: Motorola and Intel signals side by side, signed, with offsets and fractional scales.
MIXED_DBC = """VERSION ""
BS_:
BU_: A
BO_ 100 Mixed: 8 A
 SG_ BigSigned : 7|12@0- (0.05,-3.5) [-100|100] "V" A
 SG_ BigUnsigned : 11|9@0+ (3,1000) [1000|2000] "Pa" A
 SG_ LittleSigned : 32|13@1- (0.001,0.25) [-4|4] "m" A
 SG_ Flag : 45|1@1+ (1,0) [0|1] "" A
 SG_ BigTail : 55|16@0+ (0.1,0) [0|6553.5] "s" A
"""


def mixed_database() -> Database:
    db = cantools.database.load_string(MIXED_DBC, database_format="dbc", strict=True)
    assert isinstance(db, Database)
    return db


def messages() -> list[Message]:
    return [*load_database().messages, *mixed_database().messages]


def raw_samples(signal: Signal, rng: random.Random, n: int = 60) -> list[int]:
    low, high = raw_limits(signal)
    edges = [low, low + 1, high - 1, high, 0, -1, 1]
    return [r for r in edges if low <= r <= high] + [rng.randint(low, high) for _ in range(n)]


def physical_samples(signal: Signal, rng: random.Random) -> list[float]:
    """Values on and between the quantization grid, half steps (rounding), the carrier's ends."""
    out = []
    for raw in raw_samples(signal, rng):
        x = float(signal.conversion.raw_to_scaled(raw, decode_choices=False))
        step = abs(signal.conversion.scale)
        out += [x, x + 0.5 * step, x - 0.5 * step, x + rng.uniform(-0.5, 0.5) * step]
    return out


@pytest.mark.parametrize("message", messages(), ids=lambda m: m.name)
def test_decode_matches_cantools(message: Message) -> None:
    """Random payloads (and all-zero, all-one) decode to cantools' values, signal by signal."""
    rng = random.Random(message.frame_id)
    layout = FrameLayout(message, [s.name for s in message.signals])
    payloads = [bytes(message.length), b"\xff" * message.length]
    payloads += [bytes(rng.getrandbits(8) for _ in range(message.length)) for _ in range(300)]
    for data in payloads:
        truth = message.decode(data, decode_choices=False, scaling=True)
        got = layout.decode(data)
        assert dict(zip((s.name for s in layout.signals), got, strict=True)) == truth, data.hex()


@pytest.mark.parametrize("message", messages(), ids=lambda m: m.name)
def test_encode_matches_cantools(message: Message) -> None:
    """Each signal over its edge and random values (others random) encodes to cantools' bits."""
    rng = random.Random(~message.frame_id)
    names = [s.name for s in message.signals]
    layout = FrameLayout(message, names)
    for signal in message.signals:
        for value in physical_samples(signal, rng):
            values = {s.name: float(s.conversion.raw_to_scaled(rng.choice(raw_samples(s, rng, 3)),
                                                               decode_choices=False))
                      for s in message.signals}
            values[signal.name] = value
            raw = signal.conversion.numeric_scaled_to_raw(value)
            low, high = raw_limits(signal)
            if not low <= raw <= high:
                with pytest.raises(SignalRangeError, match=f"{message.name}.*{signal.name}.*not representable"):
                    layout.encode([values[n] for n in names], check_range=False)
                continue
            truth = message.encode(values, scaling=True, padding=False, strict=False)
            assert bytes(layout.encode([values[n] for n in names], check_range=False)) == truth, (signal.name, value)


@pytest.mark.parametrize("message", messages(), ids=lambda m: m.name)
def test_valid_range_and_finite_checks(message: Message) -> None:
    """Outside [minimum, maximum] is refused on encode and reported on decode; NaN and inf never pass."""
    names = [s.name for s in message.signals]
    layout = FrameLayout(message, names)
    base = [max(float(s.minimum or 0.0), min(float(s.maximum or 0.0), 0.0)) for s in message.signals]
    for i, signal in enumerate(message.signals):
        low, high = (float(signal.conversion.raw_to_scaled(r, decode_choices=False)) for r in raw_limits(signal))
        low, high = min(low, high), max(low, high)
        step = abs(signal.conversion.scale)
        for value, bad in ((signal.minimum, False), (signal.maximum, False),
                           ((signal.minimum or low) - step, signal.minimum is not None and signal.minimum - step >= low),
                           ((signal.maximum or high) + step, signal.maximum is not None and signal.maximum + step <= high)):
            if value is None or not low <= value <= high:
                continue
            values = [*base[:i], value, *base[i + 1:]]
            if bad:
                with pytest.raises(SignalRangeError, match="outside the valid range"):
                    layout.encode(values)
                data = layout.encode(values, check_range=False)
                assert signal.name in layout.out_of_range(layout.decode(data))
            else:
                assert layout.out_of_range(layout.decode(layout.encode(values))) == ()
        for value in (math.nan, math.inf, -math.inf):
            with pytest.raises(SignalRangeError):
                layout.encode([*base[:i], value, *base[i + 1:]], check_range=False)


@pytest.mark.parametrize("name", list(MESSAGE_TYPES))
def test_codec_frames_are_cantools_frames(name: str) -> None:
    """The codec's frames (dataclass order, E2E header filled) decode in cantools to the dataclass's values."""
    rng = random.Random(name)
    message = load_database().get_message_by_name(name)
    kind = MESSAGE_TYPES[name]
    codec, other = Codec(), Codec()
    for _ in range(50):
        values = []
        for signal_name in kind.SIGNALS:
            s = message.get_signal_by_name(signal_name)
            low, high = (r for r in raw_limits(s))
            lo_ok = math.ceil(s.conversion.numeric_scaled_to_raw(s.minimum)) if s.minimum is not None else low
            hi_ok = math.floor(s.conversion.numeric_scaled_to_raw(s.maximum)) if s.maximum is not None else high
            values.append(float(s.conversion.raw_to_scaled(rng.randint(max(low, lo_ok), min(high, hi_ok)),
                                                           decode_choices=False)))
        value = kind.from_values(values)
        frame = codec.encode(value)
        truth = message.decode(bytes(frame.data), decode_choices=False, scaling=True)
        assert tuple(truth[s] for s in kind.SIGNALS) == tuple(float(v) for v in value.to_values())
        reception = other.decode(frame, 0)
        assert reception is not None and reception.value == value
