"""Bus load of the brake-rig messages, computed from the frames in the DBC.

Classic CAN frame length in bits (ISO 11898-1), including the 3-bit interframe space:

* standard id: 47 + 8 n, of which the 34 + 8 n bits from SOF to the end of the CRC are
  subject to bit stuffing;
* extended id: 67 + 8 n, stuffable 54 + 8 n;
* worst-case stuff bits: floor((stuffable - 1) / 4) (Davis et al., "Controller Area
  Network (CAN) schedulability analysis", 2007). An 8-byte standard frame is thus
  111 bits without stuffing and at most 135 with it.

For ``brake_rig.dbc`` at 1 Mbit/s this gives 218.9 kbit/s without stuffing and
265.3 kbit/s worst case: 22 % to 27 % of the bus, dominated by the 1 kHz
ValveCommand (5 bytes) and RigFeedback (8 bytes) pair.
"""

from __future__ import annotations

from dataclasses import dataclass

from cantools.database import Database


def frame_bits(length: int, *, extended: bool = False, worst_case_stuffing: bool = True) -> int:
    """Bits one classic CAN data frame occupies on the bus, interframe space included.

    Parameters
    ----------
    length
        Data bytes, 0..8.
    extended
        29-bit identifier.
    worst_case_stuffing
        Add the largest possible number of stuff bits.
    """
    if not 0 <= length <= 8:
        raise ValueError(f"classic CAN carries 0..8 data bytes, got {length}")
    stuffable = (54 if extended else 34) + 8 * length
    bits = stuffable + 13  # CRC delimiter, ACK slot and delimiter, EOF (7), IFS (3)
    if worst_case_stuffing:
        bits += (stuffable - 1) // 4
    return bits


@dataclass(frozen=True)
class BusLoad:
    """Load of the cyclic messages of a database.

    Attributes
    ----------
    bitrate
        Bus bit rate [bit/s].
    bits_per_second
        Occupied bits per second, by message name.
    """

    bitrate: int
    bits_per_second: dict[str, float]

    @property
    def total(self) -> float:
        """Occupied bits per second, all messages."""
        return sum(self.bits_per_second.values())

    @property
    def fraction(self) -> float:
        """Share of the bus, 0..1."""
        return self.total / self.bitrate


def bus_load(database: Database, *, worst_case_stuffing: bool = True) -> BusLoad:
    """Load of every message with a cycle time, at the database's bit rate.

    Parameters
    ----------
    database
        A cantools database with one bus that has a baud rate.
    worst_case_stuffing
        Count the largest possible number of stuff bits in every frame.
    """
    bitrate = database.buses[0].baudrate if database.buses else None
    if not bitrate:
        raise ValueError("the database does not define a bit rate")
    per_message = {
        m.name: frame_bits(m.length, extended=m.is_extended_frame,
                           worst_case_stuffing=worst_case_stuffing) * 1000.0 / m.cycle_time
        for m in database.messages
        if m.cycle_time
    }
    return BusLoad(int(bitrate), per_message)
