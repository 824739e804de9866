"""The shipped DBC: generated, loadable, complete, E2E layout, bus load."""

from __future__ import annotations

import itertools

import cantools
import pytest

from smartbrake.hil import make_dbc
from smartbrake.hil.bus_load import bus_load, frame_bits
from smartbrake.hil.codec import Codec, load_database, raw_limits

#: The unit every physical signal must carry (the FMU's units).
SI_UNITS = {
    "ValveVoltage": "V",
    "CaliperPressure": "Pa",
    "OutletPressure": "Pa",
    "ShaftSpeed": "rad/s",
    "ShaftSpeedSetpoint": "rad/s",
    "BrakeTorque": "N.m",
    "DiscTemperature": "degC",
    "Uptime": "s",
}

EXPECTED = {  # name: (frame id, DLC, cycle ms, sender)
    "ValveCommand": (0x100, 5, 1, "Master"),
    "RigFeedback": (0x101, 8, 1, "Rig"),
    "RigSetpoint": (0x110, 4, 10, "Master"),
    "RigStatus": (0x111, 8, 10, "Rig"),
    "MasterHeartbeat": (0x710, 6, 100, "Master"),
    "RigHeartbeat": (0x720, 6, 100, "Rig"),
}


def test_shipped_file_equals_generator_output() -> None:
    assert make_dbc.DBC_PATH.read_bytes() == make_dbc.render().encode()
    assert make_dbc.main(["--check"]) == 0


def test_loads_with_cantools_strict() -> None:
    db = cantools.database.load_file(make_dbc.DBC_PATH, strict=True)
    assert db.buses[0].baudrate == 1_000_000
    assert {m.name: (m.frame_id, m.length, m.cycle_time, m.senders[0]) for m in db.messages} == EXPECTED


@pytest.mark.parametrize("message", EXPECTED)
def test_every_message_and_signal_is_documented(message: str) -> None:
    m = load_database().get_message_by_name(message)
    assert m.comment
    assert not m.is_extended_frame
    for s in m.signals:
        assert s.unit, f"{message}.{s.name} has no unit"
        assert s.comment, f"{message}.{s.name} has no comment"
        assert s.minimum is not None and s.maximum is not None and s.minimum < s.maximum
        low, high = (s.conversion.raw_to_scaled(r, decode_choices=False) for r in raw_limits(s))
        assert low <= s.minimum and s.maximum <= high, f"{s.name}: valid range beyond the bits"
        assert s.byte_order == "little_endian"
        if s.name in SI_UNITS:
            assert s.unit == SI_UNITS[s.name]
        else:
            assert s.conversion.scale == 1 and s.conversion.offset == 0 and s.unit == "-"


@pytest.mark.parametrize("message", EXPECTED)
def test_e2e_header_layout(message: str) -> None:
    m = load_database().get_message_by_name(message)
    crc = m.get_signal_by_name("Crc")
    counter = m.get_signal_by_name("AliveCounter")
    assert (crc.start, crc.length) == (0, 8)
    assert (counter.start, counter.length) == (8, 4)
    used = [bit for s in m.signals for bit in range(s.start, s.start + s.length)]
    assert len(used) == len(set(used)) and max(used) < 8 * m.length


def test_data_ids_differ_between_messages_at_every_counter() -> None:
    codec = Codec()
    lists = {name: codec.e2e_config(name).data_id_list for name in EXPECTED}
    for (a, ids_a), (b, ids_b) in itertools.combinations(lists.items(), 2):
        assert all(x != y for x, y in zip(ids_a, ids_b, strict=True)), (a, b)
    # The attribute holds what the documented derivation gives (the firmware recomputes it).
    for name, (frame_id, *_rest) in EXPECTED.items():
        assert lists[name] == make_dbc.data_id_list(frame_id)


def test_frame_bits_textbook_values() -> None:
    # Classic 11-bit data frame with 8 bytes: 111 bits, 135 worst case (incl. 3-bit IFS).
    assert frame_bits(8, worst_case_stuffing=False) == 111
    assert frame_bits(8) == 135
    assert frame_bits(0, worst_case_stuffing=False) == 47
    assert frame_bits(8, extended=True, worst_case_stuffing=False) == 131
    assert frame_bits(8, extended=True) == 160


def test_bus_load_is_about_a_quarter() -> None:
    worst = bus_load(load_database())
    nominal = bus_load(load_database(), worst_case_stuffing=False)
    # By hand from the DLCs 5, 8 @ 1 kHz, 4, 8 @ 100 Hz, 6, 6 @ 10 Hz: (47 + 8 n) bits each,
    # plus floor((33 + 8 n) / 4) stuff bits worst case.
    assert nominal.total == pytest.approx(1000 * (87 + 111) + 100 * (79 + 111) + 10 * (95 + 95))
    assert worst.total == pytest.approx(1000 * (105 + 135) + 100 * (95 + 135) + 10 * (115 + 115))
    print(f"\nbus load at 1 Mbit/s: {nominal.fraction:.1%} nominal, {worst.fraction:.1%} worst case")
    assert 0.20 < nominal.fraction < worst.fraction < 0.30
