"""The rig emulator on its own: driven frame by frame from the test, watchdog, fault text."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import can
import pytest

from smartbrake.errors import InputError
from smartbrake.hil.codec import Codec
from smartbrake.hil.emulator import RigEmulator
from smartbrake.hil.emulator_control import ControlCodec, Request
from smartbrake.hil.faults import FaultKind, FaultSpec, parse_fault
from smartbrake.hil.messages import (MasterHeartbeat, NodeState, RigFault, RigFeedback, RigSetpoint, RigStatus,
                                     ValveCommand)


@pytest.fixture(scope="module")
def plant(fmu_build) -> Path:
    return fmu_build("HydraulicBrake")


@pytest.fixture
def master_bus() -> Iterator[tuple[can.BusABC, dict]]:
    config = {"interface": "virtual", "channel": f"emu-test-{time.monotonic_ns()}"}
    with can.Bus(**config) as bus:
        yield bus, config


def answers(bus: can.BusABC, codec: Codec, until: str = "RigFeedback", timeout: float = 60.0) -> list:
    """Frames received up to and including the next ``until`` message, decoded (``timeout`` only bounds a hang:
    a loaded machine may deschedule the emulator's thread for seconds, and lock-step must not care)."""
    out = []
    while True:
        msg = bus.recv(timeout)
        assert msg is not None, "the emulator did not answer"
        rec = codec.decode(msg)
        if rec is None:
            continue
        out.append(rec)
        if rec.name == until:
            return out


def test_lockstep_watchdog_counts_periods_without_a_valid_command(plant: Path, master_bus) -> None:
    bus, config = master_bus
    codec, control = Codec(), ControlCodec()
    with RigEmulator(plant, config, lockstep=True, watchdog=0.01) as rig:
        bus.send(control.encode(Request.RESET, sequence=255))
        answers(bus, codec)
        for k in range(20):
            bus.send(codec.encode(ValveCommand(9.0, True, k)))
            answers(bus, codec)
        statuses = []
        for k in range(20, 40):
            frame = codec.encode(ValveCommand(9.0, True, k))
            frame.data[0] ^= 0x55  # the master "goes silent": nothing valid arrives
            bus.send(frame)
            statuses += [r.value for r in answers(bus, codec) if r.name == "RigStatus"]
    u = rig.trace.u_applied
    # 10 periods (10 ms) without a valid command are tolerated, the 11th goes safe
    assert u[:30] == [9.0] * 30 and u[30:] == [7.0] * 10
    assert rig.counts.watchdog_trips == 1 and rig.counts.commands_invalid == 20
    assert statuses[-1].state == NodeState.SAFE and RigFault.WATCHDOG in statuses[-1].faults
    assert RigFault.CRC in statuses[-1].faults


def test_realtime_watchdog_trips_when_the_master_goes_silent(plant: Path, master_bus) -> None:
    bus, config = master_bus
    codec = Codec()
    with RigEmulator(plant, config, watchdog=0.01) as rig:
        for k in range(30):
            # a master's set point and heartbeat with each command: without them the rig goes SAFE by the set
            # point's timeout 100 ms after its start, whatever the commands do, and a loaded machine can take
            # that long to send these 30 (then the watchdog never trips: the rig is already SAFE)
            bus.send(codec.encode(RigSetpoint(0.0, True)))
            bus.send(codec.encode(MasterHeartbeat(NodeState.READY, 0.0)))
            bus.send(codec.encode(ValveCommand(9.0, True, k)))
            time.sleep(0.001)
        silent_since = time.monotonic()
        statuses: list[RigStatus] = []

        def tripped() -> bool:
            return any(s.state == NodeState.SAFE and RigFault.WATCHDOG in s.faults for s in statuses)

        # until the trip is reported: how soon is the scheduler's business; 60 s only bounds a hang
        while not tripped() and time.monotonic() - silent_since < 60.0:
            msg = bus.recv(0.05)
            rec = codec.decode(msg) if msg is not None else None
            if rec is not None and isinstance(rec.value, RigStatus):
                statuses.append(rec.value)
        assert rig.alive
    assert tripped()
    assert rig.counts.watchdog_trips >= 1
    assert 9.0 in rig.trace.u_applied  # the command was applied while it came
    assert rig.trace.u_applied[-1] == 7.0 and rig.trace.safe[-1]


def test_sync_answers_with_current_values_without_stepping(plant: Path, master_bus) -> None:
    bus, config = master_bus
    codec, control = Codec(), ControlCodec()
    with RigEmulator(plant, config, lockstep=True, plant_parameters={"p_c_start": 1.0e6}) as rig:
        bus.send(control.encode(Request.SYNC, sequence=77))
        got = answers(bus, codec)
    feedback = got[-1].value
    assert isinstance(feedback, RigFeedback) and feedback.echo_sequence == 77
    assert feedback.caliper_pressure == 1.0e6
    assert rig.counts.steps == 0


def test_noise_is_seeded(plant: Path, master_bus) -> None:
    bus, config = master_bus

    def pressures(seed: int) -> list[float]:
        codec, control = Codec(), ControlCodec()
        with RigEmulator(plant, config, lockstep=True, noise_seed=seed):
            bus.send(control.encode(Request.RESET, sequence=255))
            answers(bus, codec)
            out = []
            for k in range(5):
                bus.send(codec.encode(ValveCommand(7.0, True, k)))
                out.append(answers(bus, codec)[-1].value.caliper_pressure)
            return out

    a, b, c = pressures(1), pressures(1), pressures(2)
    assert a == b and a != c and any(abs(x) > 100 for x in a)  # 2 kPa standard deviation


def test_fault_text() -> None:
    f = parse_fault("drop:0.3@2.0+1.0")
    assert f == FaultSpec(FaultKind.DROP, 0.3, 2.0, 1.0, None)
    assert parse_fault(f.text()) == f
    assert parse_fault("crc@0.5+0.02/RigFeedback").target == "RigFeedback"
    assert parse_fault("die@3").fraction == 1.0
    for bad in ("explode@1", "drop:2", "delay@1", "drop@x", "crc/Nothing"):
        with pytest.raises(InputError):
            parse_fault(bad)
    request = ControlCodec().decode(ControlCodec().encode(Request.INJECT, f), 0)
    assert request is not None and request.fault == FaultSpec(FaultKind.DROP, 0.3, 0.0, 1.0, None)
