"""Generate ``brake_rig.dbc``, the CAN database of the brake rig, with cantools objects.

The DBC is the interface contract with the rig firmware, so it is generated from the
tables below and shipped; a test checks that the shipped file equals this output.
Regenerate after changing a table::

    python -m smartbrake.hil.make_dbc            # writes hil/brake_rig.dbc and hil/emulator_control.dbc
    python -m smartbrake.hil.make_dbc --check    # exit 1 if the shipped file is stale

The rig emulator's test-only ``EmulatorControl`` message (fault injection, sync, reset)
lives in a database of its own, ``emulator_control.dbc`` (:data:`EMULATOR_MESSAGES`), so
the contract with real rigs holds only what real rigs implement.

Bus: classic CAN, 11-bit identifiers, 1 Mbit/s, nodes ``Master`` and ``Rig``. Lower
identifiers win arbitration, so the 1 kHz loop pair comes first, the 10 ms pair next,
the heartbeats last. The bus load is computed from these frames in
:mod:`smartbrake.hil.bus_load` (about 27 % worst case with bit stuffing).

Every message is E2E protected (AUTOSAR profile 2, see :mod:`smartbrake.hil.e2e`): byte 0
is the CRC8H2F, bits 0-3 of byte 1 the alive counter. The data-ID list of each message
is stored in the message attribute ``E2EDataIDList`` and the largest tolerated counter
step in ``E2EMaxDeltaCounter``.

Resolutions (each finer than the sensor or actuator behind it, so the link never limits
the loop):

* valve voltage 0.2 mV over 0-10 V: a 12-bit DAC has a 2.44 mV step, a 16-bit one
  0.153 mV; with the valve's static gain (0.35 MPa/V in the reference paper) 0.2 mV is
  70 Pa of outlet pressure, far below the +-0.15 MPa disc disturbance;
* pressures 25 Pa over -1 .. 25.2 MPa (20 bits): a 0-25 MPa transducer read by a 16-bit
  ADC resolves 381 Pa, and its accuracy (0.25 % FS) is about 60 kPa; the carrier
  range is wider than the valid range (-0.5 .. 25 MPa) so an over-range reading is
  transmitted and flagged instead of clipped;
* shaft speed 0.01 rad/s (0.1 rpm) over +-163 rad/s (15 bits; the rig runs up to
  400 rpm = 42 rad/s, valid range +-150 rad/s);
* brake torque 0.01 N.m over +-327 N.m (16 bits; the motor delivers at most 147 N.m);
* disc temperature 0.1 degC over -40 .. 369.5 degC (12 bits).
"""

from __future__ import annotations

import argparse
import sys
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import cantools
from cantools.database import Database, Message, Node, Signal
from cantools.database.can import Bus
from cantools.database.conversion import BaseConversion
from cantools.database.can.formats.dbc import DbcSpecifics
from cantools.database.can.formats.dbc.dbc_attribute import DbcAttribute
from cantools.database.can.formats.dbc.dbc_attribute_definition import DbcAttributeDefinition

from smartbrake.hil.e2e import COUNTER_MODULUS, crc8h2f

#: Where the generated database is shipped (package data of ``smartbrake.hil``).
DBC_PATH = Path(__file__).with_name("brake_rig.dbc")

BUS_NAME = "BrakeRig"
BITRATE = 1_000_000
MASTER = "Master"
RIG = "Rig"

#: Unit of counters, flags, states and the CRC (every signal carries a unit).
DIMENSIONLESS = "-"

#: Largest tolerated counter step: one lost frame is reported and its successor used.
MAX_DELTA_COUNTER = 2

#: States of a node (rig state in RigStatus, node state in the heartbeats).
NODE_STATES = {0: "Init", 1: "Ready", 2: "Running", 3: "Safe", 4: "Fault"}

#: Fault bits of RigStatus: signal name -> comment (bit order = start bit order).
FAULT_BITS = {
    "FaultWatchdog": "The rig's command watchdog expired (no valid ValveCommand in time).",
    "FaultCrc": "The rig received frames with a wrong E2E CRC.",
    "FaultCounter": "The rig saw a wrong alive-counter sequence.",
    "FaultTimeout": "A master message (ValveCommand, RigSetpoint, heartbeat) timed out.",
    "FaultRange": "A command or a sensor reading was outside its valid range.",
    "FaultSupply": "Hydraulic supply pressure or electrical supply out of range.",
}


@dataclass(frozen=True)
class SignalSpec:
    """One signal; ``minimum``/``maximum`` are the valid physical range."""

    name: str
    start: int
    length: int
    comment: str
    unit: str | None = None
    scale: float = 1.0
    offset: float = 0.0
    minimum: float | None = None
    maximum: float | None = None
    signed: bool = False
    choices: dict[int, str] | None = None


@dataclass(frozen=True)
class MessageSpec:
    """One message with its sender, period and signals after the E2E header."""

    name: str
    frame_id: int
    length: int
    sender: str
    cycle_ms: int
    comment: str
    signals: tuple[SignalSpec, ...]


def _e2e_header() -> tuple[SignalSpec, ...]:
    return (
        SignalSpec("Crc", 0, 8, "E2E profile 2 CRC8H2F over bytes 1..N-1 and the data ID.",
                   unit=DIMENSIONLESS, minimum=0, maximum=255),
        SignalSpec("AliveCounter", 8, 4, "E2E alive counter, +1 mod 16 per frame.",
                   unit=DIMENSIONLESS, minimum=0, maximum=15),
    )


def _flag(name: str, start: int, comment: str) -> SignalSpec:
    return SignalSpec(name, start, 1, comment, unit=DIMENSIONLESS, minimum=0, maximum=1)


def _state(name: str, start: int, length: int, comment: str) -> SignalSpec:
    return SignalSpec(name, start, length, comment, unit=DIMENSIONLESS, minimum=0,
                      maximum=max(NODE_STATES), choices=dict(NODE_STATES))


def _pressure(name: str, start: int, comment: str) -> SignalSpec:
    return SignalSpec(name, start, 20, comment, unit="Pa", scale=25.0, offset=-1.0e6,
                      minimum=-0.5e6, maximum=25.0e6)


MESSAGES: tuple[MessageSpec, ...] = (
    MessageSpec(
        "ValveCommand", 0x100, 5, MASTER, 1,
        "Proportional valve command, sent by the master every control period (1 kHz).",
        _e2e_header() + (
            _flag("Enable", 12, "1: drive the valve with ValveVoltage; 0: valve at its safe voltage (u_zero, no pressure)."),
            SignalSpec("Sequence", 16, 8, "Control step index mod 256, echoed in RigFeedback.",
                       unit=DIMENSIONLESS, minimum=0, maximum=255),
            SignalSpec("ValveVoltage", 24, 16, "Proportional valve input voltage u_v.",
                       unit="V", scale=0.0002, minimum=0.0, maximum=10.0),
        ),
    ),
    MessageSpec(
        "RigFeedback", 0x101, 8, RIG, 1,
        "Pressures sampled by the rig, one frame per ValveCommand received (1 kHz).",
        _e2e_header() + (
            SignalSpec("EchoAliveCounter", 12, 4,
                       "AliveCounter of the last ValveCommand the rig applied.",
                       unit=DIMENSIONLESS, minimum=0, maximum=15),
            SignalSpec("EchoSequence", 16, 8,
                       "Sequence of the last ValveCommand the rig applied (loop delay).",
                       unit=DIMENSIONLESS, minimum=0, maximum=255),
            _pressure("CaliperPressure", 24, "Caliper pressure p_c (transducer 0-25 MPa)."),
            _pressure("OutletPressure", 44, "Valve outlet pressure p_o (transducer 0-25 MPa)."),
        ),
    ),
    MessageSpec(
        "RigSetpoint", 0x110, 4, MASTER, 10,
        "Shaft speed setpoint of the rig's servo motor, from the scenario (100 Hz).",
        _e2e_header() + (
            _flag("MotorEnable", 12, "1: servo motor follows ShaftSpeedSetpoint; 0: coast."),
            SignalSpec("ShaftSpeedSetpoint", 16, 16, "Shaft speed setpoint.",
                       unit="rad/s", scale=0.01, minimum=-150.0, maximum=150.0, signed=True),
        ),
    ),
    MessageSpec(
        "RigStatus", 0x111, 8, RIG, 10,
        "Slow measurements, rig state and fault bits (100 Hz).",
        _e2e_header()
        + (_state("RigState", 12, 3, "State of the rig."),)
        + tuple(_flag(name, 15 + i, comment) for i, (name, comment) in enumerate(FAULT_BITS.items()))
        + (
            SignalSpec("ShaftSpeed", 21, 15, "Shaft speed from the tachometer.",
                       unit="rad/s", scale=0.01, minimum=-150.0, maximum=150.0, signed=True),
            SignalSpec("BrakeTorque", 36, 16, "Brake torque from the shaft strain gauges.",
                       unit="N.m", scale=0.01, minimum=-300.0, maximum=300.0, signed=True),
            SignalSpec("DiscTemperature", 52, 12, "Brake disc temperature (IR sensor).",
                       unit="degC", scale=0.1, offset=-40.0, minimum=-20.0, maximum=350.0),
        ),
    ),
    MessageSpec(
        "MasterHeartbeat", 0x710, 6, MASTER, 100,
        "Liveness of the co-simulation master (10 Hz).",
        _e2e_header() + (
            _state("NodeState", 12, 4, "State of the master."),
            SignalSpec("Uptime", 16, 32, "Time since the master started.",
                       unit="s", scale=0.1, minimum=0.0, maximum=429496729.5),
        ),
    ),
    MessageSpec(
        "RigHeartbeat", 0x720, 6, RIG, 100,
        "Liveness of the rig controller (10 Hz).",
        _e2e_header() + (
            _state("NodeState", 12, 4, "State of the rig."),
            SignalSpec("Uptime", 16, 32, "Time since the rig controller started.",
                       unit="s", scale=0.1, minimum=0.0, maximum=429496729.5),
        ),
    ),
)


#: Test-only messages of the rig emulator, in their own database (``emulator_control.dbc``):
#: real rigs do not implement them, and the rig's contract (``brake_rig.dbc``) stays free of
#: them. 0x7F0 is above every rig message (lowest priority) and outside the OBD range.
EMULATOR_MESSAGES: tuple[MessageSpec, ...] = (
    MessageSpec(
        "EmulatorControl", 0x7F0, 8, MASTER, 0,
        "Test-only request to the rig emulator: synchronise, reset, inject or clear a fault.",
        _e2e_header() + (
            SignalSpec("Request", 12, 4, "What to do.", unit=DIMENSIONLESS, minimum=0, maximum=3,
                       choices={0: "Sync", 1: "Inject", 2: "Clear", 3: "Reset"}),
            SignalSpec("FaultKind", 16, 4, "Fault to inject (Inject).", unit=DIMENSIONLESS, minimum=0,
                       maximum=7, choices={0: "None", 1: "Drop", 2: "Delay", 3: "Crc", 4: "Counter",
                                           5: "Silent", 6: "Range", 7: "Die"}),
            SignalSpec("FaultTarget", 20, 4, "Rig message affected (0: all).", unit=DIMENSIONLESS,
                       minimum=0, maximum=3,
                       choices={0: "All", 1: "RigFeedback", 2: "RigStatus", 3: "RigHeartbeat"}),
            SignalSpec("FaultValue", 24, 16, "Fraction of frames (drop, crc, range) or delay in s.",
                       unit=DIMENSIONLESS, scale=0.0001, minimum=0.0, maximum=6.5535),
            SignalSpec("FaultDuration", 40, 16, "How long the fault lasts (0: until cleared).",
                       unit="s", scale=0.001, minimum=0.0, maximum=65.535),
            SignalSpec("Sequence", 56, 8, "Echoed as EchoSequence in the RigFeedback answering a Sync or Reset.",
                       unit=DIMENSIONLESS, minimum=0, maximum=255),
        ),
    ),
    MessageSpec(
        "EmulatorPeriodEnd", 0x7F1, 4, RIG, 0,
        "Test-only, lock-step: the emulator finished the period of one ValveCommand; every frame "
        "it sent for that period came before this one.",
        _e2e_header() + (
            _flag("Dead", 12, "1: the emulator dies after this period (die fault): nothing follows."),
            SignalSpec("Sequence", 16, 8, "Sequence of the ValveCommand whose period ended.",
                       unit=DIMENSIONLESS, minimum=0, maximum=255),
        ),
    ),
)

#: Where the emulator's database is shipped.
EMULATOR_DBC_PATH = Path(__file__).with_name("emulator_control.dbc")


def data_id_list(frame_id: int) -> tuple[int, ...]:
    """The 16 E2E data IDs of a message, derived from its frame id.

    ``crc8h2f(frame_id as 2 big-endian bytes + counter)`` for counter 0..15: reproducible
    by the rig firmware, and distinct between the messages of this database at every
    counter value (checked in the tests).
    """
    return tuple(crc8h2f(frame_id.to_bytes(2, "big") + bytes((k,))) for k in range(COUNTER_MODULUS))


def format_data_id_list(ids: tuple[int, ...]) -> str:
    """``"0x1A,0x2B,..."``: the text of the ``E2EDataIDList`` attribute."""
    return ",".join(f"0x{d:02X}" for d in ids)


_DATA_ID_DEF = DbcAttributeDefinition[str](
    "E2EDataIDList", default_value="", kind="BO_", type_name="STRING")
_MAX_DELTA_DEF = DbcAttributeDefinition[int](
    "E2EMaxDeltaCounter", default_value=MAX_DELTA_COUNTER, kind="BO_", type_name="INT",
    minimum=1, maximum=14)


def _signal(spec: SignalSpec, receiver: str) -> Signal:
    return Signal(
        name=spec.name, start=spec.start, length=spec.length, byte_order="little_endian",
        is_signed=spec.signed,
        # cantools annotates choices as an OrderedDict of str | NamedSignalValue; a dict of str is what it reads
        conversion=BaseConversion.factory(spec.scale, spec.offset, spec.choices),  # type: ignore[arg-type]
        minimum=spec.minimum,
        maximum=spec.maximum, unit=spec.unit, comment=spec.comment,
        receivers=[receiver],
    )


def _message(spec: MessageSpec) -> Message:
    attributes: OrderedDict = OrderedDict(
        E2EDataIDList=DbcAttribute(format_data_id_list(data_id_list(spec.frame_id)), _DATA_ID_DEF),
    )
    receiver = RIG if spec.sender == MASTER else MASTER
    signals = [_signal(s, receiver) for s in spec.signals]
    return Message(
        frame_id=spec.frame_id, name=spec.name, length=spec.length, signals=signals,
        comment=spec.comment, senders=[spec.sender], cycle_time=spec.cycle_ms,
        bus_name=BUS_NAME, dbc_specifics=DbcSpecifics(attributes=attributes), strict=True,
    )


def build_database(messages: tuple[MessageSpec, ...] = MESSAGES) -> Database:
    """The brake-rig database (or, with ``EMULATOR_MESSAGES``, the emulator's) as cantools objects."""
    definitions: OrderedDict = OrderedDict(
        E2EDataIDList=_DATA_ID_DEF, E2EMaxDeltaCounter=_MAX_DELTA_DEF)
    return Database(
        messages=[_message(m) for m in messages],
        nodes=[Node(MASTER, comment="Co-simulation master (HIL host)."),
               Node(RIG, comment="Brake test rig controller (or its emulator).")],
        buses=[Bus(BUS_NAME, comment="Brake rig CAN, classic frames", baudrate=BITRATE)],
        version="1",
        dbc_specifics=DbcSpecifics(attribute_definitions=definitions),
    )


def render(messages: tuple[MessageSpec, ...] = MESSAGES) -> str:
    """The DBC text that :data:`DBC_PATH` (or, for ``EMULATOR_MESSAGES``, :data:`EMULATOR_DBC_PATH`) must hold."""
    return build_database(messages).as_dbc_string()


def _write_or_check(path: Path, text: str, check: bool) -> int:
    if check:
        stale = not path.exists() or path.read_bytes() != text.encode()
        if stale:
            print(f"{path} is stale: run python -m smartbrake.hil.make_dbc", file=sys.stderr)
        return int(stale)
    path.write_bytes(text.encode())
    cantools.database.load_file(path)  # the written file must load back
    return 0


def main(argv: list[str] | None = None) -> int:
    """Write (or with ``--check``, compare) the shipped DBC."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare instead of writing")
    parser.add_argument("--output", type=Path, default=DBC_PATH)
    parser.add_argument("--emulator-output", type=Path, default=EMULATOR_DBC_PATH)
    args = parser.parse_args(argv)
    return (_write_or_check(args.output, render(), args.check)
            | _write_or_check(args.emulator_output, render(EMULATOR_MESSAGES), args.check))


if __name__ == "__main__":
    raise SystemExit(main())
