"""End-to-end (E2E) protection of CAN payloads in the style of AUTOSAR E2E profile 2.

Layout of every protected payload (the DBC of the rig follows it):

* byte 0: CRC-8 (AUTOSAR CRC8H2F: polynomial 0x2F, init 0xFF, xor-out 0xFF, not
  reflected);
* byte 1, bits 0-3: 4-bit alive counter, incremented by one (mod 16) per frame sent;
* the rest: data.

The CRC runs over bytes 1 .. N-1 followed by one data-ID byte, taken from a per-message
list of 16 data IDs indexed by the frame's alive counter (profile 2's ``DataIDList``).
The data ID is never transmitted; it makes a frame of another message, or of the same
message with a counter the receiver does not expect, fail the CRC (masquerade
protection).

The receiver side classifies every frame (:class:`E2EStatus`) and counts each kind.
A frame that never arrives cannot be classified by looking at frames, so timeouts are
a separate age check, :meth:`E2EChecker.check_timeout`, that the caller runs on its own
clock.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass, field

from smartbrake.errors import InputError

CRC8H2F_POLYNOMIAL = 0x2F
CRC8H2F_INIT = 0xFF
CRC8H2F_XOR_OUT = 0xFF

#: Modulus of the alive counter (4 bits).
COUNTER_MODULUS = 16
#: Byte positions of the E2E header.
CRC_BYTE = 0
COUNTER_BYTE = 1
COUNTER_MASK = 0x0F
#: Shortest payload that can carry the header.
MIN_LENGTH = 2


def _crc8h2f_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ CRC8H2F_POLYNOMIAL) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


#: CRC8H2F of every byte value from a zero register: the CRC takes one lookup per byte.
CRC8H2F_TABLE = _crc8h2f_table()


def crc8h2f(data: bytes | bytearray | memoryview) -> int:
    """AUTOSAR CRC8H2F of ``data``.

    Parameters
    ----------
    data
        The bytes to protect.

    Returns
    -------
    int
        The CRC, 0..255. ``crc8h2f(b"123456789") == 0xDF`` (the published check value).
    """
    table = CRC8H2F_TABLE
    crc = CRC8H2F_INIT
    for byte in data:
        crc = table[crc ^ byte]
    return crc ^ CRC8H2F_XOR_OUT


@dataclass(frozen=True)
class E2EConfig:
    """E2E parameters of one message, shared by its sender and its receivers.

    Parameters
    ----------
    data_id_list
        16 data IDs (0..255); the one at index ``counter`` enters the CRC.
    max_delta_counter
        Largest counter step (1..14) still accepted as "some frames lost"; a larger step
        is a wrong sequence. 1 means every lost frame is a wrong sequence.
    timeout_ns
        Longest time without a valid frame before :meth:`E2EChecker.check_timeout`
        reports a timeout, in ns.
    """

    data_id_list: tuple[int, ...]
    max_delta_counter: int = 1
    timeout_ns: int = 0

    def __post_init__(self) -> None:
        if len(self.data_id_list) != COUNTER_MODULUS or not all(
            0 <= d <= 0xFF for d in self.data_id_list
        ):
            raise InputError(f"E2E data_id_list must hold 16 bytes, got {self.data_id_list!r}")
        if not 1 <= self.max_delta_counter < COUNTER_MODULUS - 1:
            raise InputError(f"E2E max_delta_counter must be 1..14, got {self.max_delta_counter}")
        if self.timeout_ns < 0:
            raise InputError(f"E2E timeout_ns must be >= 0, got {self.timeout_ns}")


def compute_crc(payload: bytes | bytearray, counter: int, config: E2EConfig) -> int:
    """The profile-2 CRC of ``payload`` (its byte 0 is ignored) for alive counter ``counter``.

    The same as ``crc8h2f(payload[1:] + data_id)``, without building that string.
    """
    table = CRC8H2F_TABLE
    crc = CRC8H2F_INIT
    for i in range(1, len(payload)):
        crc = table[crc ^ payload[i]]
    return table[crc ^ config.data_id_list[counter]] ^ CRC8H2F_XOR_OUT


class E2EProtector:
    """Sender side: writes the alive counter and the CRC into each outgoing payload.

    Parameters
    ----------
    config
        The message's E2E parameters.
    first_counter
        Alive counter of the first frame sent.
    """

    def __init__(self, config: E2EConfig, first_counter: int = 0) -> None:
        self.config = config
        self._counter = first_counter % COUNTER_MODULUS

    @property
    def next_counter(self) -> int:
        """The alive counter the next :meth:`protect` call will write."""
        return self._counter

    def protect(self, payload: bytearray) -> int:
        """Fill counter and CRC of ``payload`` in place and advance the counter.

        Parameters
        ----------
        payload
            The frame's data, at least 2 bytes; bits 4-7 of byte 1 are left as they are.

        Returns
        -------
        int
            The alive counter written.
        """
        if len(payload) < MIN_LENGTH:
            raise InputError(f"E2E payload needs >= {MIN_LENGTH} bytes, got {len(payload)}")
        counter = self._counter
        payload[COUNTER_BYTE] = (payload[COUNTER_BYTE] & ~COUNTER_MASK & 0xFF) | counter
        payload[CRC_BYTE] = compute_crc(payload, counter, self.config)
        self._counter = (counter + 1) % COUNTER_MODULUS
        return counter


class E2EStatus(enum.Enum):
    """Classification of one received frame."""

    #: First valid frame: nothing to compare the counter with.
    INITIAL = "initial"
    #: Counter advanced by exactly one.
    OK = "ok"
    #: Counter advanced by 2..max_delta_counter: ``lost`` frames missing, data usable.
    OK_SOME_LOST = "ok_some_lost"
    #: Same counter as the last accepted frame: stale data, not used.
    REPEATED = "repeated"
    #: Counter advanced by more than max_delta_counter; the checker resynchronises on it.
    WRONG_SEQUENCE = "wrong_sequence"
    #: CRC mismatch (corruption, wrong data ID): nothing in the frame is trusted.
    WRONG_CRC = "wrong_crc"
    #: Payload too short to hold the header, or of a length the message does not have.
    WRONG_LENGTH = "wrong_length"

    # members are singletons compared by identity: hash them by identity too, in C (Enum's own hashes the name
    # in Python, and every received frame is counted in a dict keyed by its status)
    __hash__ = object.__hash__

    @property
    def usable(self) -> bool:
        """Whether the frame's data may be used."""
        return self in _USABLE


_USABLE = frozenset({E2EStatus.INITIAL, E2EStatus.OK, E2EStatus.OK_SOME_LOST})


@dataclass(frozen=True)
class E2EResult:
    """What :meth:`E2EChecker.check` found in one frame.

    Attributes
    ----------
    status
        The classification.
    counter
        The frame's alive counter (-1 if the frame was too short to carry one).
    lost
        Frames missing before this one, judged from the counter step (0 unless
        OK_SOME_LOST or WRONG_SEQUENCE; a step of 16 or more is invisible to a 4-bit
        counter and is left to the timeout check).
    """

    status: E2EStatus
    counter: int
    lost: int = 0


#: The results with no lost frames, shared (they are frozen): none is built per frame.
_PLAIN: dict[E2EStatus, tuple[E2EResult, ...]] = {
    status: tuple(E2EResult(status, counter) for counter in range(COUNTER_MODULUS))
    for status in (E2EStatus.INITIAL, E2EStatus.OK, E2EStatus.REPEATED, E2EStatus.WRONG_CRC)
}
_WRONG_LENGTH = E2EResult(E2EStatus.WRONG_LENGTH, -1)
_INITIAL, _OK, _REPEATED, _WRONG_CRC = (_PLAIN[s] for s in (E2EStatus.INITIAL, E2EStatus.OK, E2EStatus.REPEATED,
                                                            E2EStatus.WRONG_CRC))


@dataclass
class E2ECounts:
    """Running totals of a checker."""

    by_status: dict[E2EStatus, int] = field(default_factory=lambda: dict.fromkeys(E2EStatus, 0))
    lost_frames: int = 0
    timeouts: int = 0


class E2EChecker:
    """Receiver side: classifies frames of one message and counts each kind.

    Parameters
    ----------
    config
        The message's E2E parameters (the same as the sender's).
    length
        Expected payload length in bytes, or ``None`` to accept any length >= 2.
    """

    def __init__(self, config: E2EConfig, length: int | None = None) -> None:
        self.config = config
        self.length = length
        self.counts = E2ECounts()
        self._last_counter: int | None = None
        self._last_valid_ns: int | None = None
        self._timed_out = False

    def check(self, payload: bytes | bytearray | Sequence[int], rx_ns: int) -> E2EResult:
        """Classify one received payload.

        Parameters
        ----------
        payload
            The frame's data bytes.
        rx_ns
            Reception time in ns on the caller's clock (the same clock as
            :meth:`check_timeout`).

        Returns
        -------
        E2EResult
            Status, counter and number of frames lost before it.
        """
        data = payload if isinstance(payload, (bytes, bytearray)) else bytes(payload)
        if len(data) < MIN_LENGTH or (self.length is not None and len(data) != self.length):
            return self._count(_WRONG_LENGTH)
        counter = data[COUNTER_BYTE] & COUNTER_MASK
        if data[CRC_BYTE] != compute_crc(data, counter, self.config):
            return self._count(_WRONG_CRC[counter])
        last = self._last_counter
        if last is None:
            result = _INITIAL[counter]
        else:
            delta = (counter - last) % COUNTER_MODULUS
            if delta == 0:
                return self._count(_REPEATED[counter])
            if delta == 1:
                result = _OK[counter]
            else:
                ok = delta <= self.config.max_delta_counter
                result = E2EResult(E2EStatus.OK_SOME_LOST if ok else E2EStatus.WRONG_SEQUENCE, counter, delta - 1)
                self.counts.lost_frames += delta - 1
                if not ok:
                    self._last_counter = counter
                    return self._count(result)
        self._last_counter = counter
        self._last_valid_ns = rx_ns
        self._timed_out = False
        return self._count(result)

    def _count(self, result: E2EResult) -> E2EResult:
        self.counts.by_status[result.status] += 1
        return result

    def check_timeout(self, now_ns: int, timeout_ns: int | None = None) -> bool:
        """Whether the last usable frame is older than the configured timeout (or ``timeout_ns``).

        A timeout is counted once per episode: from the first call that finds it until a
        usable frame arrives again. Before any usable frame the age is measured from
        :meth:`arm` (not armed: no timeout). ``timeout_ns == 0`` disables the check.

        Parameters
        ----------
        now_ns
            The current time in ns, on the clock used for ``rx_ns``.

        Returns
        -------
        bool
            ``True`` while the message is timed out.
        """
        timeout = self.config.timeout_ns if timeout_ns is None else timeout_ns
        if timeout == 0 or self._last_valid_ns is None:
            return False
        if now_ns - self._last_valid_ns <= timeout:
            return False
        if not self._timed_out:
            self._timed_out = True
            self.counts.timeouts += 1
        return True

    def timeout_due(self, timeout_ns: int | None = None) -> int | None:
        """The first time (ns, the clock of ``rx_ns``) at which :meth:`check_timeout` will find the
        message timed out, if no usable frame comes before; ``None``: never (not armed, or disabled)."""
        timeout = self.config.timeout_ns if timeout_ns is None else timeout_ns
        if timeout == 0 or self._last_valid_ns is None:
            return None
        return self._last_valid_ns + timeout + 1

    def arm(self, now_ns: int, *, restart: bool = False) -> None:
        """Start the timeout clock before the first frame (e.g. when the link starts); ``restart``: also
        after frames, as if the last usable one came at ``now_ns`` (a receiver that restarts)."""
        if restart or self._last_valid_ns is None:
            self._last_valid_ns = now_ns
            self._timed_out = False

    def reset(self) -> None:
        """Forget the last counter and the timeout clock (after a deliberate restart)."""
        self._last_counter = None
        self._last_valid_ns = None
        self._timed_out = False
