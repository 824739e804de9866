"""Hardware in the loop over CAN: the brake rig's link layer.

Modules
-------
e2e
    AUTOSAR E2E profile 2: CRC8H2F, :class:`~smartbrake.hil.e2e.E2EProtector` (sender),
    :class:`~smartbrake.hil.e2e.E2EChecker` (receiver classification and timeouts).
make_dbc
    The message tables and the generator of the shipped ``brake_rig.dbc``.
messages
    One typed dataclass per DBC message, node states and fault bits.
codec
    The DBC loaded once; :class:`~smartbrake.hil.codec.Codec` between dataclasses and
    ``can.Message`` with E2E and range checks; :func:`~smartbrake.hil.codec.quantize`.
bus
    :func:`~smartbrake.hil.bus.open_bus` from python-can's configuration, errors as
    :class:`~smartbrake.errors.BusError`.
bus_load
    Frame lengths and the bus load of the DBC's cyclic messages.
socketcand_server
    A loopback socketcand-protocol server that exposes a python-can bus to another
    process.
faults
    Fault-injection vocabulary: kinds, targets, ``drop:0.3@2.0+1.0`` specs.
emulator_control
    The emulator's test-only EmulatorControl message (sync, reset, inject, clear).
realtime
    :class:`~smartbrake.hil.realtime.RealTimePacer` (the master's Pacer, absolute
    ``clock_nanosleep``) and :class:`~smartbrake.hil.realtime.OverrunPolicy`.
canlog
    The BLF log of a run, flushed as it goes.
rig_slot
    :class:`~smartbrake.hil.rig_slot.RigSlot`: a rig over CAN in the plant slot
    (real time or lock-step).
emulator
    :class:`~smartbrake.hil.emulator.RigEmulator`: the plant FMU behind a bus, with
    watchdog and fault injection.
session
    :func:`~smartbrake.hil.session.open_rig` and
    :class:`~smartbrake.hil.session.RigOptions`: what callers use.
plot, cli
    The figure of a run; ``smartbrake rig`` and ``smartbrake hil``.
"""
