"""Fault injection vocabulary of the rig emulator: kinds, targets and timed specs.

A fault acts on what the emulated rig *transmits* (the master's view of a sick rig):

``drop``
    drop a fraction ``value`` (default 1) of the frames;
``delay``
    hold every frame back by ``value`` seconds;
``crc``
    corrupt the E2E CRC of a fraction ``value`` (default 1) of the frames;
``counter``
    freeze the E2E alive counter (the receiver sees repeated frames);
``silent``
    transmit nothing (the rig keeps running and applying commands);
``range``
    transmit out-of-range sensor values (a fraction ``value``, default 1), with a
    correct CRC, so only the range check can catch them;
``die``
    the emulator stops: its thread ends, or its process exits.

The text form (command line, scenario files) is ``KIND[:VALUE][@TIME][+DURATION][/TARGET]``,
e.g. ``drop:0.3@2.0+1.0`` (drop 30 % of all frames from t = 2 s for 1 s) or
``crc@0.5+0.02/RigFeedback``. TIME is the emulator's run time in s (0 = its first valid
ValveCommand), DURATION 0 or absent means until cleared, TARGET a message the rig sends
(default: all of them).
"""

from __future__ import annotations

import enum
import math
import re
from dataclasses import dataclass
from smartbrake.errors import InputError


class FaultKind(enum.IntEnum):
    """What a fault does; the value is its code in the EmulatorControl message."""

    DROP = 1
    DELAY = 2
    CRC = 3
    COUNTER = 4
    SILENT = 5
    RANGE = 6
    DIE = 7

    @classmethod
    def parse(cls, text: str) -> FaultKind:
        """The kind named ``text`` (case-insensitive), or :class:`InputError` listing the kinds."""
        try:
            return cls[text.strip().upper()]
        except KeyError:
            raise InputError(f"unknown fault kind {text!r}: one of {', '.join(k.name.lower() for k in cls)}") from None


#: Messages a fault can target (0: every message the rig sends); code in EmulatorControl.
TARGETS: dict[int, str | None] = {0: None, 1: "RigFeedback", 2: "RigStatus", 3: "RigHeartbeat"}
TARGET_CODES: dict[str | None, int] = {name: code for code, name in TARGETS.items()}

#: Kinds whose ``value`` is a fraction of frames (default 1).
FRACTION_KINDS = frozenset({FaultKind.DROP, FaultKind.CRC, FaultKind.RANGE})

_SPEC = re.compile(
    r"^(?P<kind>[a-z]+)(?::(?P<value>[^@+/]+))?(?:@(?P<time>[^+/]+))?(?:\+(?P<duration>[^/]+))?(?:/(?P<target>\w+))?$",
    re.IGNORECASE,
)


@dataclass(frozen=True)
class FaultSpec:
    """One fault: what, how much, when and for how long.

    Attributes
    ----------
    kind
        What the fault does.
    value
        Fraction of frames (drop, crc, range) or delay in s; ``None`` for the default
        (fraction 1; a delay needs a value).
    time
        Start in s of run time (scheduled faults); ignored for faults injected "now".
    duration
        Length in s; 0 means until cleared.
    target
        Name of the rig message affected, or ``None`` for all of them.
    """

    kind: FaultKind
    value: float | None = None
    time: float = 0.0
    duration: float = 0.0
    target: str | None = None

    def __post_init__(self) -> None:
        if self.target not in TARGET_CODES:
            raise InputError(f"fault target {self.target!r}: one of {', '.join(str(t) for t in TARGET_CODES if t)}")
        for name in ("time", "duration"):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                raise InputError(f"fault {name} must be a finite number >= 0 s, got {v!r}")
        if self.kind in FRACTION_KINDS and self.value is not None and not 0.0 <= self.value <= 1.0:
            raise InputError(f"fault {self.kind.name.lower()}: fraction must be in [0, 1], got {self.value!r}")
        if self.kind == FaultKind.DELAY and (self.value is None or not 0.0 < self.value <= 6.5):
            raise InputError(f"fault delay needs a delay in (0, 6.5] s, got {self.value!r}")

    @property
    def fraction(self) -> float:
        """The fraction of frames affected (1 unless a fraction kind says otherwise)."""
        return 1.0 if self.value is None or self.kind not in FRACTION_KINDS else float(self.value)

    def text(self) -> str:
        """The text form, parseable by :func:`parse_fault`."""
        out = self.kind.name.lower()
        if self.value is not None:
            out += f":{self.value:g}"
        out += f"@{self.time:g}"
        if self.duration:
            out += f"+{self.duration:g}"
        if self.target:
            out += f"/{self.target}"
        return out


def parse_fault(text: str) -> FaultSpec:
    """A :class:`FaultSpec` from ``KIND[:VALUE][@TIME][+DURATION][/TARGET]``.

    Raises
    ------
    InputError
        Naming the malformed part.
    """
    m = _SPEC.match(text.strip())
    if m is None:
        raise InputError(f"fault {text!r}: expected KIND[:VALUE][@TIME][+DURATION][/TARGET], e.g. drop:0.3@2.0+1.0")

    def number(part: str) -> float | None:
        raw = m.group(part)
        if raw is None:
            return None
        try:
            return float(raw)
        except ValueError:
            raise InputError(f"fault {text!r}: {part} {raw!r} is not a number") from None

    return FaultSpec(FaultKind.parse(m.group("kind")), number("value"), number("time") or 0.0,
                     number("duration") or 0.0, m.group("target"))
