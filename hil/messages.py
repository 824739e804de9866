"""Typed contents of the brake-rig CAN messages (one dataclass per DBC message).

The dataclasses hold physical values in SI units (V, Pa, rad/s, N.m; temperatures in
degC) and know nothing about bits: :class:`smartbrake.hil.codec.Codec` turns them into
frames. Each names its DBC signals once (``SIGNALS``) and gives and takes their values
as a tuple in that order, so the per-frame path builds no dict. The E2E header (CRC and alive counter) is not part of them; the codec fills it
when sending and reports it when receiving.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar, Protocol, Self, TypeVar

SignalValues = Sequence[float]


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
    #: DBC names of the data signals, in the order of :meth:`to_values`.
    SIGNALS: ClassVar[tuple[str, ...]]

    def to_values(self) -> tuple[float, ...]:
        """Physical value of every data signal, in :attr:`SIGNALS` order."""
        ...

    @classmethod
    def from_values(cls, values: SignalValues) -> Self:
        """Build from decoded physical values in :attr:`SIGNALS` order (values after them ignored)."""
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
    SIGNALS: ClassVar[tuple[str, ...]] = ("ValveVoltage", "Enable", "Sequence")
    voltage: float
    enable: bool = True
    sequence: int = 0

    def to_values(self) -> tuple[float, ...]:
        return self.voltage, int(self.enable), self.sequence

    @classmethod
    def from_values(cls, values: SignalValues) -> Self:
        return cls(float(values[0]), bool(values[1]), int(values[2]))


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
    SIGNALS: ClassVar[tuple[str, ...]] = ("CaliperPressure", "OutletPressure", "EchoAliveCounter", "EchoSequence")
    caliper_pressure: float
    outlet_pressure: float
    echo_counter: int = 0
    echo_sequence: int = 0

    def to_values(self) -> tuple[float, ...]:
        return self.caliper_pressure, self.outlet_pressure, self.echo_counter, self.echo_sequence

    @classmethod
    def from_values(cls, values: SignalValues) -> Self:
        return cls(float(values[0]), float(values[1]), int(values[2]), int(values[3]))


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
    SIGNALS: ClassVar[tuple[str, ...]] = ("ShaftSpeed", "BrakeTorque", "DiscTemperature", "RigState",
                                          *FAULT_SIGNALS.values())
    shaft_speed: float
    brake_torque: float
    disc_temperature: float
    state: NodeState = NodeState.INIT
    faults: RigFault = RigFault.NONE

    def to_values(self) -> tuple[float, ...]:
        bits = int(self.faults)
        return (self.shaft_speed, self.brake_torque, self.disc_temperature, int(self.state),
                *(int(bits & bit != 0) for bit in FAULT_SIGNALS))

    @classmethod
    def from_values(cls, values: SignalValues) -> Self:
        faults = 0
        for i, bit in enumerate(FAULT_SIGNALS, 4):
            if values[i]:
                faults |= bit
        return cls(float(values[0]), float(values[1]), float(values[2]), NodeState(int(values[3])), RigFault(faults))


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
    SIGNALS: ClassVar[tuple[str, ...]] = ("ShaftSpeedSetpoint", "MotorEnable")
    shaft_speed: float
    motor_enable: bool = True

    def to_values(self) -> tuple[float, ...]:
        return self.shaft_speed, int(self.motor_enable)

    @classmethod
    def from_values(cls, values: SignalValues) -> Self:
        return cls(float(values[0]), bool(values[1]))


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

    SIGNALS: ClassVar[tuple[str, ...]] = ("NodeState", "Uptime")
    state: NodeState
    uptime: float

    def to_values(self) -> tuple[float, ...]:
        return int(self.state), self.uptime

    @classmethod
    def from_values(cls, values: SignalValues) -> Self:
        return cls(NodeState(int(values[0])), float(values[1]))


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
