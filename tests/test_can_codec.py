"""The codec: bit layout by hand, round trips within half a step, range rejection."""

from __future__ import annotations

import can
import pytest
from hypothesis import given
from hypothesis import strategies as st

from smartbrake.errors import InputError, SignalRangeError
from smartbrake.hil.codec import Codec, quantize, resolution
from smartbrake.hil.e2e import E2EStatus, compute_crc, crc8h2f
from smartbrake.hil.messages import (
    MasterHeartbeat,
    NodeState,
    RigFault,
    RigFeedback,
    RigHeartbeat,
    RigSetpoint,
    RigStatus,
    ValveCommand,
)


def round_trip(message: object) -> object:
    reception = Codec().decode(Codec().encode(message))  # type: ignore[arg-type]
    assert reception is not None and reception.valid, reception
    return reception.value


def test_valve_command_bits_by_hand() -> None:
    frame = Codec().encode(ValveCommand(voltage=5.0, enable=True, sequence=0x12))
    # 5 V / 0.2 mV = 25000 = 0x61A8, little endian at byte 3; enable = bit 12; counter 0.
    body = bytes([0x10, 0x12, 0xA8, 0x61])
    data_id = crc8h2f(bytes([0x01, 0x00, 0x00]))  # data ID of 0x100 at counter 0
    assert frame.arbitration_id == 0x100 and not frame.is_extended_id and frame.dlc == 5
    assert bytes(frame.data) == bytes([crc8h2f(body + bytes([data_id]))]) + body


def test_rig_feedback_bits_by_hand() -> None:
    codec = Codec()
    codec.encode(RigFeedback(0.0, 0.0))  # counter 0 used, next is 1
    frame = codec.encode(RigFeedback(caliper_pressure=1.0e6, outlet_pressure=0.0,
                                     echo_counter=0xA, echo_sequence=0x34))
    # raw = (p + 1 MPa) / 25 Pa: 80000 = 0x13880 at bit 24, 40000 = 0x09C40 at bit 44.
    bits = 0x13880 << 24 | 0x09C40 << 44 | 0x34 << 16 | 0xA << 12 | 1 << 8
    assert bytes(frame.data)[1:] == bits.to_bytes(8, "little")[1:]


@given(
    voltage=st.floats(0.0, 10.0),
    enable=st.booleans(),
    sequence=st.integers(0, 255),
)
def test_valve_command_round_trip(voltage: float, enable: bool, sequence: int) -> None:
    got = round_trip(ValveCommand(voltage, enable, sequence))
    assert isinstance(got, ValveCommand)
    assert abs(got.voltage - voltage) <= 0.5 * 0.0002 + 1e-12
    assert (got.enable, got.sequence) == (enable, sequence)
    assert got.voltage == quantize("ValveCommand", "ValveVoltage", voltage)


@given(p_c=st.floats(-0.5e6, 25e6), p_o=st.floats(-0.5e6, 25e6),
       counter=st.integers(0, 15), seq=st.integers(0, 255))
def test_rig_feedback_round_trip(p_c: float, p_o: float, counter: int, seq: int) -> None:
    got = round_trip(RigFeedback(p_c, p_o, counter, seq))
    assert isinstance(got, RigFeedback)
    assert abs(got.caliper_pressure - p_c) <= 12.5 + 1e-6
    assert abs(got.outlet_pressure - p_o) <= 12.5 + 1e-6
    assert (got.echo_counter, got.echo_sequence) == (counter, seq)


@given(
    speed=st.floats(-150.0, 150.0),
    torque=st.floats(-300.0, 300.0),
    temperature=st.floats(-20.0, 350.0),
    state=st.sampled_from(NodeState),
    faults=st.sets(st.sampled_from([f for f in RigFault if f])),
)
def test_rig_status_round_trip(
    speed: float, torque: float, temperature: float, state: NodeState, faults: set[RigFault]
) -> None:
    flags = RigFault.NONE
    for f in faults:
        flags |= f
    got = round_trip(RigStatus(speed, torque, temperature, state, flags))
    assert isinstance(got, RigStatus)
    assert abs(got.shaft_speed - speed) <= 0.005 + 1e-9
    assert abs(got.brake_torque - torque) <= 0.005 + 1e-9
    assert abs(got.disc_temperature - temperature) <= 0.05 + 1e-9
    assert (got.state, got.faults) == (state, flags)


@given(speed=st.floats(-150.0, 150.0), enable=st.booleans(),
       state=st.sampled_from(NodeState), uptime=st.floats(0.0, 4.0e8))
def test_setpoint_and_heartbeats_round_trip(
    speed: float, enable: bool, state: NodeState, uptime: float
) -> None:
    got = round_trip(RigSetpoint(speed, enable))
    assert isinstance(got, RigSetpoint) and got.motor_enable == enable
    assert abs(got.shaft_speed - speed) <= 0.005 + 1e-9
    for kind in (MasterHeartbeat, RigHeartbeat):
        hb = round_trip(kind(state, uptime))
        assert isinstance(hb, kind) and hb.state == state
        assert abs(hb.uptime - uptime) <= 0.05 + 1e-6


def test_resolution_and_quantize() -> None:
    assert resolution("RigFeedback", "CaliperPressure") == 25.0
    assert quantize("RigFeedback", "CaliperPressure", 1_000_012.0) == 1_000_000.0
    assert quantize("RigFeedback", "CaliperPressure", 1_000_013.0) == 1_000_025.0
    assert quantize("RigStatus", "DiscTemperature", 21.04) == pytest.approx(21.0)
    with pytest.raises(InputError, match="NoSuchSignal"):
        quantize("RigStatus", "NoSuchSignal", 1.0)


@pytest.mark.parametrize(
    ("message", "signal"),
    [
        (ValveCommand(10.5), "ValveVoltage"),
        (ValveCommand(-0.1), "ValveVoltage"),
        (ValveCommand(5.0, sequence=256), "Sequence"),
        (RigFeedback(26e6, 0.0), "CaliperPressure"),
        (RigFeedback(0.0, float("nan")), "OutletPressure"),
        (RigStatus(0.0, 0.0, 400.0), "DiscTemperature"),
        (RigSetpoint(151.0), "ShaftSpeedSetpoint"),
    ],
)
def test_encode_rejects_out_of_range_naming_the_signal(message: object, signal: str) -> None:
    codec = Codec()
    with pytest.raises(SignalRangeError, match=signal) as info:
        codec.encode(message)  # type: ignore[arg-type]
    assert info.value.signal == signal
    assert isinstance(info.value, InputError)


def test_unrepresentable_is_rejected_even_without_range_check() -> None:
    with pytest.raises(SignalRangeError, match=r"ValveVoltage.*representable"):
        Codec().encode(ValveCommand(13.2), check_range=False)


def test_out_of_range_frame_is_counted_never_delivered() -> None:
    tx, rx = Codec(), Codec()
    bad = tx.encode(ValveCommand(12.0), check_range=False)  # fits 16 bits, above 10 V
    reception = rx.decode(bad)
    assert reception is not None
    assert reception.e2e.status is E2EStatus.INITIAL
    assert reception.value is None and not reception.valid
    assert reception.out_of_range == ("ValveVoltage",)
    good = rx.decode(tx.encode(ValveCommand(9.0)))
    assert good is not None and good.valid and good.e2e.status is E2EStatus.OK
    counts = rx.receive_counts("ValveCommand")
    assert counts.out_of_range == 1 and counts.out_of_range_by_signal == {"ValveVoltage": 1}
    # A status state beyond the enum (3 bits carry 7) is a range failure too.
    status = bytearray(tx.encode(RigStatus(0.0, 0.0, 20.0)).data)
    status[1] |= 0x70
    status[0] = compute_crc(status, status[1] & 0xF, tx.e2e_config("RigStatus"))
    forged = rx.decode(can.Message(arbitration_id=0x111, is_extended_id=False, data=status))
    assert forged is not None and forged.out_of_range == ("RigState",)


def test_counter_advances_and_receiver_sees_repeats_and_losses() -> None:
    tx, rx = Codec(), Codec()
    frames = [tx.encode(RigSetpoint(float(i))) for i in range(5)]
    assert [f.data[1] & 0xF for f in frames] == [0, 1, 2, 3, 4]
    statuses = [rx.decode(f, rx_ns=0).e2e.status for f in (frames[0], frames[1], frames[1], frames[4])]
    assert statuses == [E2EStatus.INITIAL, E2EStatus.OK, E2EStatus.REPEATED, E2EStatus.WRONG_SEQUENCE]
    assert rx.receive_counts("RigSetpoint").e2e.lost_frames == 2


def test_timeouts_from_cycle_time() -> None:
    rx = Codec(timeout_cycles=3)
    assert rx.e2e_config("ValveCommand").timeout_ns == 3_000_000
    assert rx.e2e_config("RigHeartbeat").timeout_ns == 300_000_000
    rx.arm_timeouts(0, ("ValveCommand", "RigStatus"))
    assert rx.check_timeouts(3_000_000) == ()
    assert rx.check_timeouts(3_000_001) == ("ValveCommand",)
    assert rx.check_timeouts(31_000_000) == ("ValveCommand", "RigStatus")
    assert rx.receive_counts("ValveCommand").e2e.timeouts == 1


def test_foreign_frames_are_not_ours_and_bad_ones_are_classified() -> None:
    rx = Codec()
    assert rx.decode(can.Message(arbitration_id=0x7FF, is_extended_id=False, data=b"")) is None
    assert rx.decode(can.Message(arbitration_id=0x100, is_extended_id=True, data=bytes(5))) is None
    short = rx.decode(can.Message(arbitration_id=0x100, is_extended_id=False, data=bytes(4)))
    assert short is not None and short.e2e.status is E2EStatus.WRONG_LENGTH
    zeros = rx.decode(can.Message(arbitration_id=0x100, is_extended_id=False, data=bytes(5)))
    assert zeros is not None and zeros.e2e.status is E2EStatus.WRONG_CRC and zeros.value is None
