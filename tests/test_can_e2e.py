"""E2E profile 2: CRC8H2F against published values, checker against crafted frames."""

from __future__ import annotations

import pytest

from smartbrake.errors import InputError
from smartbrake.hil.e2e import E2EChecker, E2EConfig, E2EProtector, E2EStatus, crc8h2f

DATA_IDS = tuple(range(0x40, 0x50))
OTHER_IDS = tuple(range(0x80, 0x90))


def crc8h2f_bitwise(data: bytes) -> int:
    """Textbook MSB-first long division, written independently of the table version."""
    reg = 0xFF
    for byte in data:
        for bit in range(7, -1, -1):
            top = (reg >> 7) & 1
            reg = (reg << 1) & 0xFF
            if top ^ ((byte >> bit) & 1):
                reg ^= 0x2F
    return reg ^ 0xFF


def test_crc_check_value() -> None:
    assert crc8h2f(b"123456789") == 0xDF


# The CRC8H2F result table of the AUTOSAR "Specification of CRC Routines".
@pytest.mark.parametrize(
    ("data", "crc"),
    [
        ("00000000", 0x12),
        ("F20183", 0xC2),
        ("0FAA0055", 0xC6),
        ("00FF5511", 0x77),
        ("332255AABBCCDDEEFF", 0x11),
        ("926B55", 0x33),
        ("FFFFFFFF", 0x6C),
    ],
)
def test_crc_autosar_table(data: str, crc: int) -> None:
    assert crc8h2f(bytes.fromhex(data)) == crc


@pytest.mark.parametrize("data", [b"", b"\x00", b"\x80", b"\x10\x12\xa8\x61\x98", bytes(range(256))])
def test_crc_matches_bitwise_division(data: bytes) -> None:
    assert crc8h2f(data) == crc8h2f_bitwise(data)


def test_crc_of_one_byte_by_hand() -> None:
    # 0x01 xor init 0xFF = 0xFE; shift 8 times (x = xor with 0x2F after a shift out of 1):
    # FE->FC^2F=D3->A6^2F=89->12^2F=3D->7A->F4->E8^2F=C7->8E^2F=A1->42^2F=6D;
    # xor-out: 0x6D ^ 0xFF = 0x92.
    assert crc8h2f(b"\x01") == 0x92


def frame(counter: int, data: bytes = b"\xab\xcd", ids: tuple[int, ...] = DATA_IDS, high: int = 0) -> bytes:
    """Build a protected payload by hand from the documented layout."""
    body = bytes(((high << 4) | counter,)) + data
    return bytes((crc8h2f_bitwise(body + bytes((ids[counter],))),)) + body


def test_protector_writes_the_documented_layout() -> None:
    protector = E2EProtector(E2EConfig(DATA_IDS))
    for counter in [*range(16), 0, 1]:
        payload = bytearray(b"\x00\x50\xab\xcd")  # upper nibble of byte 1 is data
        assert protector.protect(payload) == counter
        assert bytes(payload) == frame(counter, high=5)


def check_all(checker: E2EChecker, counters: list[int]) -> list[tuple[E2EStatus, int]]:
    results = [checker.check(frame(c), rx_ns=i) for i, c in enumerate(counters)]
    return [(r.status, r.lost) for r in results]


def test_checker_classifies_a_crafted_sequence() -> None:
    checker = E2EChecker(E2EConfig(DATA_IDS, max_delta_counter=1))
    got = check_all(checker, [14, 15, 0, 0, 1, 4, 5])
    assert got == [
        (E2EStatus.INITIAL, 0),
        (E2EStatus.OK, 0),
        (E2EStatus.OK, 0),  # wraparound 15 -> 0
        (E2EStatus.REPEATED, 0),
        (E2EStatus.OK, 0),
        (E2EStatus.WRONG_SEQUENCE, 2),  # jump by 3: two frames lost
        (E2EStatus.OK, 0),  # resynchronised on the new counter
    ]
    counts = checker.counts
    assert counts.by_status[E2EStatus.OK] == 4
    assert counts.by_status[E2EStatus.REPEATED] == 1
    assert counts.by_status[E2EStatus.WRONG_SEQUENCE] == 1
    assert counts.lost_frames == 2


def test_jump_within_max_delta_is_usable_with_lost_count() -> None:
    checker = E2EChecker(E2EConfig(DATA_IDS, max_delta_counter=3))
    assert check_all(checker, [7, 10, 15, 1]) == [
        (E2EStatus.INITIAL, 0),
        (E2EStatus.OK_SOME_LOST, 2),
        (E2EStatus.WRONG_SEQUENCE, 4),
        (E2EStatus.OK_SOME_LOST, 1),  # 15 -> 1 across the wrap
    ]
    assert E2EStatus.OK_SOME_LOST.usable and not E2EStatus.WRONG_SEQUENCE.usable


def test_bad_crc_and_foreign_data_id_are_wrong_crc() -> None:
    checker = E2EChecker(E2EConfig(DATA_IDS))
    assert checker.check(frame(0), 0).status is E2EStatus.INITIAL
    corrupted = bytearray(frame(1))
    corrupted[3] ^= 0x04
    assert checker.check(bytes(corrupted), 1).status is E2EStatus.WRONG_CRC
    # Another message's frame (same bytes, other data ID list): masquerade detected.
    assert checker.check(frame(1, ids=OTHER_IDS), 2).status is E2EStatus.WRONG_CRC
    # A wrong CRC does not move the reference counter: counter 1 is still the next one.
    assert checker.check(frame(1), 3).status is E2EStatus.OK
    assert checker.counts.by_status[E2EStatus.WRONG_CRC] == 2


def test_wrong_length() -> None:
    checker = E2EChecker(E2EConfig(DATA_IDS), length=4)
    assert checker.check(frame(0, b"\x01"), 0).status is E2EStatus.WRONG_LENGTH
    assert checker.check(b"\x00", 0).status is E2EStatus.WRONG_LENGTH
    assert checker.check(frame(0), 0).status is E2EStatus.INITIAL


def test_timeout_is_an_age_check_counted_once_per_episode() -> None:
    checker = E2EChecker(E2EConfig(DATA_IDS, timeout_ns=3_000_000))
    assert not checker.check_timeout(10**9)  # nothing received, not armed
    checker.arm(0)
    assert not checker.check_timeout(3_000_000)
    assert checker.check_timeout(3_000_001)
    assert checker.check_timeout(5_000_000)
    assert checker.counts.timeouts == 1
    checker.check(frame(0), rx_ns=6_000_000)
    assert not checker.check_timeout(8_000_000)
    # A repeated frame is not fresh data: it does not reset the age.
    checker.check(frame(0), rx_ns=8_500_000)
    assert checker.check_timeout(9_000_001)
    assert checker.counts.timeouts == 2


@pytest.mark.parametrize(
    "kwargs",
    [{"data_id_list": (1,) * 15}, {"data_id_list": (256,) * 16}, {"data_id_list": DATA_IDS, "max_delta_counter": 0},
     {"data_id_list": DATA_IDS, "max_delta_counter": 15}, {"data_id_list": DATA_IDS, "timeout_ns": -1}],
)
def test_bad_config_is_input_error(kwargs: dict) -> None:
    with pytest.raises(InputError):
        E2EConfig(**kwargs)
