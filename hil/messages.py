"""Typed contents of the brake-rig CAN messages (one dataclass per DBC message).

The dataclasses hold physical values in SI units (V, Pa, rad/s, N.m; temperatures in
degC) and know nothing about bits: :class:`smartbrake.hil.codec.Codec` turns them into
frames. The E2E header (CRC and alive counter) is not part of them; the codec fills it
when sending and reports it when receiving.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar, Protocol, Self, TypeVar

SignalValues = Mapping[str, float]


class NodeState(enum.IntEnum):
    """State of a node: ``RigState`` in RigStatus, ``NodeState`` in the heartbeats."""

    INIT = 0
    READY = 1
    RUNNING = 2
    SAFE = 3
    FAULT = 4


class RigFault(enum.IntFlag):
    """Fault bits of RigStatus (one 1-bit DBC signal each, see :data:`FAULT_SIGNALS`)."""

    NONE = 0
    WATCHDOG = enum.auto()
    CRC = enum.auto()
    COUNTER = enum.auto()
    TIMEOUT = enum.auto()
    RANGE = enum.auto()
    SUPPLY = enum.auto()


#: DBC signal carrying each fault bit.
FAULT_SIGNALS: dict[RigFault, str] = {
    RigFault.WATCHDOG: "FaultWatchdog",
    RigFault.CRC: "FaultCrc",
    RigFault.COUNTER: "FaultCounter",
    RigFault.TIMEOUT: "FaultTimeout",
    RigFault.RANGE: "FaultRange",
    RigFault.SUPPLY: "FaultSupply",
}


class RigMessage(Protocol):
    """What the codec needs from a message dataclass."""

    #: Name of the DBC message.
    MESSAGE: ClassVar[str]

    def to_signals(self) -> dict[str, float]:
        """Physical value of every data signal, by DBC signal name."""
        ...

    @classmethod
    def from_signals(cls, signals: SignalValues) -> Self:
        """Build from decoded physical values (extra keys, e.g. the E2E header, ignored)."""
        ...


MessageT = TypeVar("MessageT", bound=RigMessage)


@dataclass(frozen=True)
class ValveCommand:
    """Master -> rig, every control period: the proportional valve command.

    Attributes
    ----------
    voltage
        Valve input voltage u_v [V], 0..10.
    enable
        Drive the valve (``False``: the rig holds it at 0 V).
    sequence
        Control step index mod 256, echoed in :class:`RigFeedback`.
    """

    MESSAGE: ClassVar[str] = "ValveCommand"
    voltage: float
    enable: bool = True
    sequence: int = 0

    def to_signals(self) -> dict[str, float]:
        return {"ValveVoltage": self.voltage, "Enable": int(self.enable), "Sequence": self.sequence}

    @classmethod
    def from_signals(cls, signals: SignalValues) -> Self:
        return cls(float(signals["ValveVoltage"]), bool(signals["Enable"]), int(signals["Sequence"]))


@dataclass(frozen=True)
class RigFeedback:
    """Rig -> master, once per ValveCommand: the two pressures.

    Attributes
    ----------
    caliper_pressure, outlet_pressure
        p_c and p_o [Pa].
    echo_counter, echo_sequence
        Alive counter and sequence of the last ValveCommand the rig applied.
    """

    MESSAGE: ClassVar[str] = "RigFeedback"
    caliper_pressure: float
    outlet_pressure: float
    echo_counter: int = 0
    echo_sequence: int = 0

    def to_signals(self) -> dict[str, float]:
        return {
            "CaliperPressure": self.caliper_pressure,
            "OutletPressure": self.outlet_pressure,
            "EchoAliveCounter": self.echo_counter,
            "EchoSequence": self.echo_sequence,
        }

    @classmethod
    def from_signals(cls, signals: SignalValues) -> Self:
        return cls(
            float(signals["CaliperPressure"]),
            float(signals["OutletPressure"]),
            int(signals["EchoAliveCounter"]),
            int(signals["EchoSequence"]),
        )


@dataclass(frozen=True)
class RigStatus:
    """Rig -> master, every 10 ms: slow measurements, state and faults.

    Attributes
    ----------
    shaft_speed
        Tachometer [rad/s].
    brake_torque
        Strain-gauge shaft torque [N.m].
    disc_temperature
        IR disc temperature [degC].
    state
        The rig's state.
    faults
        Active fault bits.
    """

    MESSAGE: ClassVar[str] = "RigStatus"
    shaft_speed: float
    brake_torque: float
    disc_temperature: float
    state: NodeState = NodeState.INIT
    faults: RigFault = RigFault.NONE

    def to_signals(self) -> dict[str, float]:
        signals: dict[str, float] = {
            "ShaftSpeed": self.shaft_speed,
            "BrakeTorque": self.brake_torque,
            "DiscTemperature": self.disc_temperature,
            "RigState": int(self.state),
        }
        for bit, name in FAULT_SIGNALS.items():
            signals[name] = int(bit in self.faults)
        return signals

    @classmethod
    def from_signals(cls, signals: SignalValues) -> Self:
        faults = RigFault.NONE
        for bit, name in FAULT_SIGNALS.items():
            if signals[name]:
                faults |= bit
        return cls(
            float(signals["ShaftSpeed"]),
            float(signals["BrakeTorque"]),
            float(signals["DiscTemperature"]),
            NodeState(int(signals["RigState"])),
            faults,
        )


@dataclass(frozen=True)
class RigSetpoint:
    """Master -> rig, every 10 ms: the servo motor's shaft speed setpoint.

    Attributes
    ----------
    shaft_speed
        Setpoint [rad/s].
    motor_enable
        Servo follows the setpoint (``False``: coast).
    """

    MESSAGE: ClassVar[str] = "RigSetpoint"
    shaft_speed: float
    motor_enable: bool = True

    def to_signals(self) -> dict[str, float]:
        return {"ShaftSpeedSetpoint": self.shaft_speed, "MotorEnable": int(self.motor_enable)}

    @classmethod
    def from_signals(cls, signals: SignalValues) -> Self:
        return cls(float(signals["ShaftSpeedSetpoint"]), bool(signals["MotorEnable"]))


@dataclass(frozen=True)
class _Heartbeat:
    """Liveness of a node, every 100 ms.

    Attributes
    ----------
    state
        The node's state.
    uptime
        Time since the node started [s] (0.1 s resolution; a decrease means a restart).
    """

    state: NodeState
    uptime: float

    def to_signals(self) -> dict[str, float]:
        return {"NodeState": int(self.state), "Uptime": self.uptime}

    @classmethod
    def from_signals(cls, signals: SignalValues) -> Self:
        return cls(NodeState(int(signals["NodeState"])), float(signals["Uptime"]))


@dataclass(frozen=True)
class MasterHeartbeat(_Heartbeat):
    """Master -> rig heartbeat (see :class:`_Heartbeat`)."""

    MESSAGE: ClassVar[str] = "MasterHeartbeat"


@dataclass(frozen=True)
class RigHeartbeat(_Heartbeat):
    """Rig -> master heartbeat (see :class:`_Heartbeat`)."""

    MESSAGE: ClassVar[str] = "RigHeartbeat"


#: Every message dataclass, by DBC message name.
MESSAGE_TYPES: dict[str, type[RigMessage]] = {
    cls.MESSAGE: cls
    for cls in (ValveCommand, RigFeedback, RigStatus, RigSetpoint, MasterHeartbeat, RigHeartbeat)
}
