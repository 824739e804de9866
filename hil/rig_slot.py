"""The rig interface: a CAN-connected brake rig (or its emulator) in the master's plant slot.

:class:`RigSlot` is a master :class:`~smartbrake.master.slot.Slot` with
:attr:`~smartbrake.master.slot.Capability.FAULTS`. Every period (``do_step``) it
sends a ValveCommand (voltage, enable, sequence = step index mod 256), every 10 ms a
RigSetpoint (the shaft speed set point, its ``shaft_speed`` input) and every 100 ms a
MasterHeartbeat, and it takes in everything the rig sent, decoded by the
:class:`~smartbrake.hil.codec.Codec`: a frame that fails E2E or a range check is counted
and never reaches the outputs.

Modes
-----
real time (default)
    ``do_step`` sends, then waits on the bus for the answer to this command, at most
    ``answer_wait`` (30 % of the period by default; blocking, not spinning: an emulator
    in this process needs the interpreter to answer), and takes in whatever else came.
    The outputs are the newest valid feedback: the answer to this period's command from
    a rig that answers each command as it arrives (the built-in emulator's default),
    else the newest one that came in time (from a rig on its own clock, normally the
    answer to the previous period's command). With ``answer_wait=0`` it only polls.
lock-step (deterministic, for tests against the emulator)
    ``do_step`` sends command k and takes frames until the emulator's EmulatorPeriodEnd
    marker for k: whatever the rig sent for that period is in, nothing else is waited
    for. A dropped, corrupted, held or out-of-range answer is a fault of that period,
    counted and judged by the same policy as in real time; only an emulator that does
    not close the period within ``reply_timeout`` (wall clock: not in lock-step, or
    gone) is a :class:`~smartbrake.errors.BusError`. Times are simulated: command k is
    sent at its step's start, everything the rig sent for it arrives at the step's end.

Data age and loop delay
-----------------------
The master knows when it sent each sequence number, and every RigFeedback echoes the
sequence of the command the rig had applied. The *loop delay* of a feedback is its
reception time minus the send time of the command it echoes; the *data age*
(``feedback_age``) of the values in use is now minus that send time: how old the
information the controller acts on really is (an upper bound: the rig sampled after
applying the command). A feedback that echoes an older command than the one in use
(reordered) is not used (``stale_answers``); one whose loop delay exceeds the policy's
bound is a *late frame* (``late_frames``), not used, and aborts the run.

Fail safe (every mode, every entry point)
-----------------------------------------
``do_step`` raises, and the master then stops every slot (``stop``: the safe state),
when the data age exceeds ``max_feedback_age``, a loop delay exceeds ``max_loop_delay``
(defaults: :meth:`~smartbrake.hil.realtime.OverrunPolicy.bounds`, from the period and the
rig's watchdog; never off), ``max_send_errors`` sends in a row failed, so many sends of one
of the master's frames (:data:`MASTER_MESSAGES`) failed in a row that the rig would refuse
the next one, or the rig reports SAFE by itself (its watchdog tripped or a RigSetpoint or
heartbeat timed out: the trip latches until re-enabled; the reason names the fault bits).
Every frame the master sends carries an E2E alive counter that counts send requests, as
AUTOSAR E2E profile 2's, so a failed send is a gap in it, which the rig
tolerates up to the DBC's ``E2EMaxDeltaCounter`` (2 for each: one failed send). Two failed
sends in a row of the same frame therefore end the run at once, whichever it is: the
ValveCommand (the valve's drive; the rig's 10 ms command watchdog comes later), the
RigSetpoint (the servo's shaft speed: the rig would keep an old one) or the MasterHeartbeat
(the master's liveness: the rig would see no valid one). Each frame's rig-side timeout is
several of its cycle times (FaultTimeout), so that counter gap comes first. In lock-step a
command the emulator refused ends its period on the command before, which aborts at once.

Outputs are ``p_c, p_o, brake_torque, w2`` (the plant contract; ``w2`` is NaN: a rig
cannot measure it), the measured ``shaft_speed``, and the link's health as cumulative
counts and seconds (see :data:`OUTPUT_NAMES` and :data:`UNITS`), and ``echo_step``: the step
index of the command the feedback in use echoes (-1: none of the run's), which tells
``smartbrake identify`` what command each row's p_c and p_o answer, and ``command_sent``:
when this period's command went to the bus, s from the run's first command (the clock of
``feedback_age``: monotonic, or simulated in lock-step; NaN: the send failed), which gives
``smartbrake identify`` how long each command was really held, and ``u_v_sent``: the valve
voltage of the newest ValveCommand that went to the bus, V, as the DBC carries it (clipped
to the valve's 0-10 V, to 0.2 mV): the command the rig applies. On a failed send it keeps
the voltage sent before, since the rig keeps that command, while the controller's
``u_v`` (its wish) moves on. It is NaN until the run's first command went out.
``brake_torque`` and ``shaft_speed`` come with RigStatus every 10 ms and are held in
between.

Faults are injected into the emulator through its test-only EmulatorControl message: a
:class:`~smartbrake.master.master.FaultEvent` with a :class:`~smartbrake.hil.faults.FaultSpec`
(``inject_fault``), or scheduled with ``faults=``. A request whose send fails aborts the run
(``fault_requests_failed``): the rig would run on without that fault, and the run would show
another run's outcome. The rig has no parameters to set.

``stop`` commands the safe valve voltage (enable off) a few times, sends a SAFE
heartbeat (twice after heartbeats failed so often that the rig refuses the first), closes
the bus and the CAN log; it is safe to call twice.

The CAN log holds what was on the bus: a frame whose send failed is logged as an error
frame (same id and data; python-can's BLF reader returns it with ``is_error_frame``),
never as a sent frame.

One clock
---------
Every time of the run is on the monotonic clock: send times (``command_sent``), reception
times, data ages and loop delays. The CAN log's frame times are that clock too, as wall
time: the wall clock is read once, when the slot starts (the anchor, so the BLF says when
the run was), and each frame's time is the anchor plus the monotonic time since. A step of
the wall clock during a run (NTP, a user setting the time) therefore moves neither the
BLF's times nor the CSV's, and a ValveCommand's BLF time is its ``command_sent`` (the one
reading of the clock both come from) to the resolution of an epoch time in a double,
0.24 us. A received frame is logged at its reception time on the same clock (its bus
timestamp, where plausible, else when it was taken in).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import can
import numpy as np

from smartbrake.errors import BusError, FeedbackAgeError, InputError, SignalRangeError
from smartbrake.fmu_src.plant_defaults import U_ZERO
from smartbrake.hil.bus import describe, error_text, open_bus
from smartbrake.hil.canlog import CanLog
from smartbrake.hil.codec import Codec, describe_faults, quantize
from smartbrake.hil.e2e import E2EStatus
from smartbrake.hil.emulator_control import (ControlCodec, PeriodEndCodec, Request, frame_id as control_frame_id,
                                             period_end_frame_id)
from smartbrake.hil.faults import FaultSpec
from smartbrake.hil.messages import (MasterHeartbeat, NodeState, RigFault, RigFeedback, RigHeartbeat,
                                     RigSetpoint, RigStatus, ValveCommand)
from smartbrake.hil.realtime import OverrunPolicy, RealTimePacer, Samples, percentiles
from smartbrake.master.slot import Capability, Fault, ParameterValue, Slot

NS = 1_000_000_000

INPUT_NAMES: tuple[str, ...] = ("u_v", "shaft_speed")
INPUT_UNITS: dict[str, str] = {"u_v": "V", "shaft_speed": "rad/s"}
OUTPUT_NAMES: tuple[str, ...] = (
    "p_c", "p_o", "brake_torque", "w2", "shaft_speed", "feedback_age", "loop_delay", "crc_errors",
    "counter_errors", "repeated", "timeouts", "range_errors", "rig_state", "rig_faults", "overruns", "lateness",
    "late_frames", "send_errors", "stale_steps", "watchdog_trips", "rig_faults_seen", "echo_step",
    "command_sent", "u_v_sent",
)
#: Unit of every output ("1": a count or a code).
UNITS: dict[str, str] = {
    "p_c": "Pa", "p_o": "Pa", "brake_torque": "N.m", "w2": "Pa", "shaft_speed": "rad/s",
    "feedback_age": "s", "loop_delay": "s", "crc_errors": "1", "counter_errors": "1", "repeated": "1",
    "timeouts": "1", "range_errors": "1", "rig_state": "1", "rig_faults": "1", "overruns": "1", "lateness": "s",
    "late_frames": "1", "send_errors": "1", "stale_steps": "1", "watchdog_trips": "1", "rig_faults_seen": "1",
    "echo_step": "1", "command_sent": "s", "u_v_sent": "V",
}
#: What the rig sends.
RIG_MESSAGES: tuple[str, ...] = ("RigFeedback", "RigStatus", "RigHeartbeat")
#: What the master sends, each with an E2E alive counter the rig checks.
MASTER_MESSAGES: tuple[str, ...] = ("ValveCommand", "RigSetpoint", "MasterHeartbeat")

_O = {name: i for i, name in enumerate(OUTPUT_NAMES)}
# indices of the outputs written per frame or per period (no dict lookup there)
_P_C, _P_O, _SPEED, _TORQUE, _STATE, _FAULTS, _AGE, _DELAY = (
    _O[n] for n in ("p_c", "p_o", "shaft_speed", "brake_torque", "rig_state", "rig_faults", "feedback_age", "loop_delay"))
_ECHO, _SENT, _U_SENT = _O["echo_step"], _O["command_sent"], _O["u_v_sent"]
_COUNTS = tuple(_O[n] for n in ("crc_errors", "counter_errors", "repeated", "timeouts", "range_errors"))
_OWN_COUNTS = tuple(_O[n] for n in ("late_frames", "send_errors", "stale_steps", "watchdog_trips", "rig_faults_seen"))
#: Sequence of the Sync/Reset request that precedes command 0 (its answer is not command 0's).
SYNC_SEQUENCE = 255
#: Step index of a sequence never sent.
_NEVER = -(1 << 40)


#: Readings of the wall clock :func:`clock_pair` brackets, of which it keeps the tightest.
PAIR_READINGS = 3


def clock_pair() -> tuple[int, float]:
    """The monotonic clock (ns) and the wall clock (s) at one instant, for the anchor of the one clock.

    Each reading of the wall clock sits between two of the monotonic one; of :data:`PAIR_READINGS`, the one they
    bracket closest is kept, at its bracket's middle. Two plain reads in a row pair times as far apart as the
    thread was descheduled between them (milliseconds on a loaded machine), and every frame time through the
    anchor would then be off by that much: a received answer could even be logged before its command.
    """
    best: tuple[int, int, float] | None = None
    for _ in range(PAIR_READINGS):
        before, wall, after = time.monotonic_ns(), time.time(), time.monotonic_ns()
        if best is None or after - before < best[0]:
            best = (after - before, (before + after) // 2, wall)
    assert best is not None
    return best[1], best[2]


class RigSlot(Slot):
    """A brake rig over CAN in the plant slot.

    Parameters
    ----------
    bus
        python-can configuration of the rig's bus (``interface``, ``channel``,
        ``bitrate``, interface options, ``context``), given to
        :func:`~smartbrake.hil.bus.open_bus` at :meth:`start`.
    lockstep
        Lock-step mode (emulator only): wait for the answer to every command.
    pacer
        The real-time pacer of the run, for the ``overruns`` and ``lateness`` outputs.
    policy
        Abort limits on data age, loop delay and send errors (unset limits take their
        defaults from the period and ``rig_watchdog``).
    can_log
        BLF file of every frame sent and received, flushed every 100 ms.
    faults
        Faults to inject at their times (s from the start of the run).
    timeout_cycles
        A rig message times out after this many of its cycle times without a valid
        frame (10: 10 ms for RigFeedback; a non-real-time host stalls for milliseconds).
    connect_timeout
        How long :meth:`start` waits for the rig's first feedback and status, in s.
    answer_wait
        Real time: how long ``do_step`` waits at most for the answer to its command, in s
        (``None``: 30 % of the period; 0: poll only).
    reply_timeout
        Lock-step: how long ``do_step`` waits for the answer to its command, in s. It only
        bounds a hang (an emulator not in lock-step, or gone): a loaded machine may
        deschedule the emulator for far longer than a period, and lock-step must not care.
    safe_voltage
        Valve voltage commanded (with enable off) by :meth:`stop` and before the run.
    rig_watchdog
        The rig's command watchdog, s (for the default data-age bound).
    name
        Slot name.
    """

    capabilities = Capability.FAULTS

    def __init__(self, bus: Mapping[str, Any], *, lockstep: bool = False, pacer: RealTimePacer | None = None,
                 policy: OverrunPolicy | None = None, can_log: Path | None = None, faults: Sequence[FaultSpec] = (),
                 timeout_cycles: float = 10.0, connect_timeout: float = 10.0, answer_wait: float | None = None,
                 reply_timeout: float = 30.0, safe_voltage: float = U_ZERO, rig_watchdog: float = 0.01, name: str = "plant",
                 pump: Callable[[], None] | None = None) -> None:
        super().__init__(name, INPUT_NAMES, OUTPUT_NAMES, INPUT_UNITS, UNITS)
        self.bus_config = dict(bus)
        #: An inline lock-step emulator's :meth:`~smartbrake.hil.emulator.RigEmulator.pump`, called before
        #: each receive and before the bus closes: it answers in this thread what was sent.
        self.pump = pump
        self.lockstep = lockstep
        self.pacer = pacer
        self.policy = policy or OverrunPolicy()
        self.can_log_path = can_log
        self.faults = sorted(faults, key=lambda f: f.time)
        self.timeout_cycles = timeout_cycles
        self.connect_timeout = connect_timeout
        if answer_wait is not None and not (answer_wait >= 0 and math.isfinite(answer_wait)):
            raise InputError(f"answer_wait must be a finite number >= 0 s, got {answer_wait}")
        self.answer_wait = answer_wait
        self.reply_timeout = reply_timeout
        self.safe_voltage = safe_voltage
        self.rig_watchdog = rig_watchdog
        self._bus: can.BusABC | None = None
        self._log: CanLog | None = None
        self._out = np.full(len(OUTPUT_NAMES), np.nan)
        self._u = safe_voltage
        self._speed = 0.0
        self._reset_state()

    # ------------------------------------------------------------------ state
    def _reset_state(self) -> None:
        self.codec = Codec(timeout_cycles=self.timeout_cycles)
        self.control = ControlCodec()
        self.period_end = PeriodEndCodec()
        self._tx_ns = [0] * 256  # send time of each sequence (monotonic, or simulated)
        self._tx_step = [_NEVER] * 256  # step index of each sequence's last send
        self._not_rig = (control_frame_id(), period_end_frame_id())
        self._anomalies = -1  # the codec's anomaly count when the E2E counts were last summed
        self._fresh_step = _NEVER  # step of the command echoed by the feedback in use
        self._fresh_sent_ns = 0  # its send time, kept: the 8-bit sequence's slot is reused 256 sends later
        self._data_age = 0.0
        self._first_step_ns: int | None = None
        self._late = 0.0  # loop delay of a late frame in this step (0: none)
        self.late_frames = 0
        self.stale_steps = 0  # steps that ended without new usable feedback
        self.safe_commands_sent = 0
        self._send_errors_in_row = 0
        # frame id -> (master frame, the rig's E2EMaxDeltaCounter for it), and its failed sends in a row (each
        # is a gap in its E2E alive counter)
        self._e2e_bounds = {self.codec.frame_id(name): (name, self.codec.e2e_config(name).max_delta_counter)
                            for name in MASTER_MESSAGES}
        self._failed_in_row = dict.fromkeys(self._e2e_bounds, 0)
        self._last_send_error = ""
        self.rig_dead = False
        self.states_seen: set[str] = set()
        self.fault_bits_seen = 0
        #: Rig watchdog trips seen in RigStatus: [start s, end s or None] of run time.
        self.watchdog_trips: list[tuple[float, float | None]] = []
        self._age_limit, self._delay_limit = self.policy.bounds(1e-3, self.rig_watchdog)
        self._loop_delays = Samples()
        self._round_trips = Samples()
        self._ages = Samples()
        self._setpoint_every = self._heartbeat_every = 1
        self._loop_delay = float("nan")
        self._pending_faults = list(self.faults)
        self._start_ns = 0
        self._sent0_ns = 0  # when the run's first command (step 0) was sent
        self._origin_ns = 0  # run time 0 on the clock of the received frames
        self._step_ns = 1
        self._answer_wait_ns = 0
        # the one clock (see the module's "One clock"): the wall clock read once, here
        self._anchor_mono, self._anchor_wall = clock_pair()
        self.commands_sent = 0
        self.send_errors = 0
        self.stale_answers = 0
        self.fresh_feedback = 0
        self.rig_restarts = 0
        self.faults_requested = 0
        #: Fault requests (EmulatorControl Inject or Clear) whose send failed: each aborts the run.
        self.fault_requests_failed = 0
        self._next_t_ns = 0  # the time of the step to come (when a fault request goes out)
        self._rig_uptime = -1.0
        self._fresh_echo = -1
        self.rig_status: RigStatus | None = None
        self._out[:] = np.nan
        self._out[_O["feedback_age"]] = 0.0
        self._out[_ECHO] = -1
        self._out[_U_SENT] = math.nan
        for name in ("crc_errors", "counter_errors", "repeated", "timeouts", "range_errors", "overruns", "lateness"):
            self._out[_O[name]] = 0

    # ------------------------------------------------------------------ bus
    def _log_time(self, mono_ns: int) -> float:
        """A monotonic time (ns) as the CAN log's frame time: the anchor's wall time plus the time since."""
        return self._anchor_wall + (mono_ns - self._anchor_mono) / NS

    def _send(self, msg: can.Message, mono_ns: int | None = None) -> bool:
        """Send one frame; log it as sent only if it was, else as an error frame (counted), at
        ``mono_ns`` (``None``: the monotonic clock now) on the log's clock."""
        assert self._bus is not None
        msg.timestamp = self._log_time(time.monotonic_ns() if mono_ns is None else mono_ns)
        msg.is_rx = False
        try:
            self._bus.send(msg)
        except (OSError, can.CanError) as exc:  # socketcand client: BrokenPipeError once the server is gone
            self.send_errors += 1
            self._send_errors_in_row += 1
            self._last_send_error = error_text(exc, 120)
            if msg.arbitration_id in self._failed_in_row:
                self._failed_in_row[msg.arbitration_id] += 1
            if self._log is not None:
                self._log.log(can.Message(timestamp=msg.timestamp, arbitration_id=msg.arbitration_id,
                                          is_extended_id=msg.is_extended_id, is_error_frame=True, is_rx=False,
                                          data=msg.data, dlc=msg.dlc))
            return False
        self._send_errors_in_row = 0
        if msg.arbitration_id in self._failed_in_row:
            self._failed_in_row[msg.arbitration_id] = 0
        if self._log is not None:
            self._log.log(msg)
        return True

    def _send_command(self, voltage: float, enable: bool, sequence: int, step: int, sent_ns: int | None = None) -> bool:
        """Send one ValveCommand; remember when (``sent_ns``; ``None``: the monotonic clock just
        before the frame goes to the bus) and for which ``step`` its sequence went out."""
        seq = sequence % 256
        frame = self.codec.encode(ValveCommand(voltage, enable, seq))
        mono = time.monotonic_ns()
        self._tx_ns[seq] = mono if sent_ns is None else sent_ns
        self._tx_step[seq] = step
        ok = self._send(frame, mono)
        self.commands_sent += 1
        return ok

    def _uptime(self) -> float:
        return min(max(0.0, (time.monotonic_ns() - self._anchor_mono) / NS), 4.0e8)

    def _receive(self, timeout: float) -> can.Message | None:
        assert self._bus is not None
        if self.pump is not None:
            self.pump()
        try:
            msg = self._bus.recv(timeout=timeout)
        except (OSError, can.CanError) as exc:
            raise BusError(f"receiving from the rig failed ({describe(self.bus_config)}): "
                           f"{error_text(exc)}") from None
        if msg is not None and self._log is not None:
            msg.is_rx = True
            msg.timestamp = self._log_time(self._rx_ns(msg, time.monotonic_ns()))  # the one clock
            self._log.log(msg)
        return msg

    def _rx_ns(self, msg: can.Message, now_ns: int) -> int:
        """The frame's reception time on the monotonic clock: its timestamp (the bus's wall time,
        through the anchor) if plausible, else ``now_ns``."""
        if msg.timestamp:
            t = round((msg.timestamp - self._anchor_wall) * NS) + self._anchor_mono
            if now_ns - 10 * NS < t <= now_ns + 1_000_000:
                return min(t, now_ns)
        return now_ns

    def _handle(self, msg: can.Message, rx_ns: int) -> str | None:
        """Decode one received frame into the state; the DBC name of a rig message, else None."""
        if msg.arbitration_id in self._not_rig:
            return None
        rec = self.codec.decode(msg, rx_ns)
        if rec is None:
            return None
        value = rec.value
        if isinstance(value, RigFeedback):
            seq = value.echo_sequence
            step = self._tx_step[seq]
            if step == _NEVER:  # echoes nothing this master sent (a rig that has no command yet)
                return rec.name
            if step < self._fresh_step:  # echoes an older command than the values in use: reordered
                self.stale_answers += 1
                return rec.name
            delay = max(0.0, (rx_ns - self._tx_ns[seq]) / NS)
            self._loop_delay = delay
            self._loop_delays.append(delay)
            if delay > self._delay_limit and step >= 0:  # answers to start()'s commands are not run data
                self.late_frames += 1
                self._late = max(self._late, delay)
                return rec.name
            self._out[_P_C] = value.caliper_pressure
            self._out[_P_O] = value.outlet_pressure
            self._fresh_step = step
            self._fresh_echo = seq
            self._fresh_sent_ns = self._tx_ns[seq]
        elif isinstance(value, RigStatus):
            self._out[_SPEED] = value.shaft_speed
            self._out[_TORQUE] = value.brake_torque
            self._out[_STATE] = int(value.state)
            self._out[_FAULTS] = int(value.faults)
            self.rig_status = value
            self._note_status(value, rx_ns)
        elif isinstance(value, RigHeartbeat):
            if value.uptime < self._rig_uptime - 0.05:
                self.rig_restarts += 1
            self._rig_uptime = value.uptime
        return rec.name

    def _note_status(self, status: RigStatus, rx_ns: int) -> None:
        """Rig health from one RigStatus: states visited, fault bits seen, watchdog trips (run time)."""
        self.states_seen.add(status.state.name)
        self.fault_bits_seen |= int(status.faults)
        t = max(0.0, (rx_ns - self._origin_ns) / NS)
        tripped = bool(RigFault(int(status.faults)) & RigFault.WATCHDOG)
        open_trip = bool(self.watchdog_trips) and self.watchdog_trips[-1][1] is None
        if tripped and not open_trip:
            self.watchdog_trips.append((t, None))
        elif not tripped and open_trip:
            self.watchdog_trips[-1] = (self.watchdog_trips[-1][0], t)

    # ------------------------------------------------------------------ lifecycle
    def _start(self, start_ns: int, step_ns: int, parameters: Mapping[str, ParameterValue]) -> None:
        """Open the bus and establish the link: the rig's first valid feedback and status.

        Lock-step resets the emulator (EmulatorControl Reset) and takes its answer as the
        values at ``start_ns``; real time sends safe commands (enable off, which also
        re-enables a rig whose safe state latched), READY heartbeats and coasting set points
        (the first of each at once) until the rig answers and then reports a state other
        than SAFE.

        Raises
        ------
        InputError
            For any parameter: a rig's physics cannot be set (set the emulator's plant
            parameters in :class:`~smartbrake.hil.session.RigOptions`).
        BusError
            If the bus cannot be opened or the rig does not answer within
            ``connect_timeout``.
        """
        if parameters:
            raise InputError(f"the rig slot takes no start parameters (got {', '.join(parameters)}): "
                             "a rig's physics cannot be set; give the emulator's plant_parameters instead")
        self._reset_state()
        self._start_ns, self._step_ns = start_ns, step_ns
        self._next_t_ns = start_ns
        self._answer_wait_ns = round(0.3 * step_ns if self.answer_wait is None else self.answer_wait * NS)
        self._setpoint_every = max(1, round(10_000_000 / step_ns))
        self._heartbeat_every = max(1, round(100_000_000 / step_ns))
        self._age_limit, self._delay_limit = self.policy.bounds(step_ns / NS, self.rig_watchdog)
        self._bus = open_bus(**self.bus_config)
        if self.can_log_path is not None:
            self._log = CanLog(self.can_log_path)
        self._send(self.codec.encode(MasterHeartbeat(NodeState.READY, 0.0)))
        deadline = time.monotonic() + self.connect_timeout
        if self.lockstep:
            self._tx_ns[SYNC_SEQUENCE], self._tx_step[SYNC_SEQUENCE] = start_ns - step_ns, -1
            self._send(self.control.encode(Request.RESET, sequence=SYNC_SEQUENCE))
            while time.monotonic() < deadline:
                msg = self._receive(max(0.0, deadline - time.monotonic()))
                if msg is not None and self._handle(msg, start_ns) == "RigFeedback" \
                        and self._fresh_echo == SYNC_SEQUENCE:
                    break
            else:
                self._no_answer()
            self.codec.arm_timeouts(start_ns, RIG_MESSAGES)
            self._origin_ns = start_ns
        else:
            seq, step = SYNC_SEQUENCE, -(1 << 20)  # steps before the run, increasing in time like the run's
            next_send = time.monotonic()
            next_heartbeat = next_send + self._heartbeat_every * step_ns / NS
            next_setpoint = next_send  # at once: a rig times its set point out from its own start too
            # up once a RigStatus that the rig sent after answering this master says it is not SAFE: a status
            # from before (a rig whose set point timed out before this master's first came) may be stale
            settled = False
            while not settled:
                now = time.monotonic()
                if now > deadline:
                    self._no_answer()
                # a rig whose heartbeat or set point timed out (a master before this one stopped) re-enables only
                # once both are fresh: READY, and the motor coasting until the run sets its speed
                if now >= next_heartbeat:
                    self._send(self.codec.encode(MasterHeartbeat(NodeState.READY, self._uptime())))
                    next_heartbeat = now + self._heartbeat_every * step_ns / NS
                if now >= next_setpoint:
                    self._send(self.codec.encode(RigSetpoint(0.0, False)))
                    next_setpoint = now + self._setpoint_every * step_ns / NS
                if now >= next_send:
                    self._send_command(self.safe_voltage, False, seq, step)
                    seq, step = (seq - 1) % 256, step + 1
                    next_send = now + step_ns / NS
                msg = self._receive(max(0.0, min(next_send, deadline) - time.monotonic()))
                if msg is not None and self._handle(msg, self._rx_ns(msg, time.monotonic_ns())) == "RigStatus":
                    settled = self._fresh_echo >= 0 and self.rig_status is not None \
                        and self.rig_status.state != NodeState.SAFE
            self._origin_ns = time.monotonic_ns()
            self.codec.arm_timeouts(self._origin_ns, RIG_MESSAGES)
        self.states_seen.clear()
        self.fault_bits_seen = 0
        self.watchdog_trips.clear()
        self._out[_O["feedback_age"]] = 0.0
        self._update_counts()

    def _no_answer(self) -> None:
        if self.rig_status is not None and self.rig_status.state == NodeState.SAFE and self._fresh_echo >= 0:
            got = "it stays SAFE"
        else:
            got = "a status but no feedback" if self.rig_status is not None else "nothing valid"
        config = describe(self.bus_config)
        self.stop()
        raise BusError(f"no rig answered on {config} within {self.connect_timeout:g} s ({got})")

    def set_inputs(self, values: Sequence[float] | np.ndarray) -> None:
        """``u_v`` (valve voltage, V) and ``shaft_speed`` (servo set point, rad/s)."""
        self._u = float(values[0])
        self._speed = float(values[1])

    def do_step(self, t_ns: int, step_ns: int) -> None:
        """Send this period's frames, take in the rig's (lock-step: its whole period), judge the link.

        Raises
        ------
        FeedbackAgeError
            The data age or a loop delay exceeded the policy's bound.
        BusError
            ``max_send_errors`` sends in a row failed, the rig reports SAFE by itself,
            the bus failed, or (lock-step) the emulator did not close the period.
        InputError
            The valve command is not a number.
        """
        if self._bus is None:
            raise BusError("the rig slot is not started")
        k = (t_ns - self._start_ns) // step_ns
        while self._pending_faults and round(self._pending_faults[0].time * NS) <= t_ns - self._start_ns:
            self._request_fault(self._pending_faults.pop(0))
        if not math.isfinite(self._u):
            raise InputError(f"valve command u_v = {self._u} at t = {t_ns / NS:.6f} s is not a number")
        if k % self._setpoint_every == 0:
            speed = min(max(self._speed, -150.0), 150.0) if math.isfinite(self._speed) else 0.0
            self._send(self.codec.encode(RigSetpoint(speed, True)))
        if k % self._heartbeat_every == 0:
            self._send(self.codec.encode(MasterHeartbeat(NodeState.RUNNING, self._uptime())))
        self._late = 0.0
        used_before = self._fresh_step
        sent_at = time.monotonic()
        voltage = min(max(self._u, 0.0), 10.0)
        ok = self._send_command(voltage, True, k, k, t_ns if self.lockstep else None)
        if self.lockstep:
            now = t_ns + step_ns
            if ok and not self.rig_dead:
                self._await_period_end(k, now, sent_at)
            self.codec.check_timeouts(now)
        else:
            self._await_answer(k, time.monotonic_ns() + self._answer_wait_ns if ok else 0)
            now = time.monotonic_ns()
            self.codec.check_timeouts(now)
        if self._first_step_ns is None:
            self._first_step_ns = now - step_ns if self.lockstep else now
        # counted from the run's first step at most: start() answers were not to run commands
        sent = max(self._fresh_sent_ns, self._first_step_ns) if self._fresh_echo >= 0 else self._first_step_ns
        age = max(0.0, (now - sent) / NS)
        self._data_age = age
        if self._fresh_step == used_before:
            self.stale_steps += 1
        out = self._out
        out[_AGE] = age
        self._ages.append(age)
        out[_DELAY] = self._loop_delay
        out[_ECHO] = self._fresh_step if self._fresh_step >= 0 else -1
        if k == 0:
            self._sent0_ns = self._tx_ns[0]
        out[_SENT] = (self._tx_ns[k % 256] - self._sent0_ns) / NS if ok else math.nan
        if ok:  # what the rig applies: the command sent (a failed one leaves the one before in force)
            out[_U_SENT] = quantize("ValveCommand", "ValveVoltage", voltage)
        self._update_counts()
        self._next_t_ns = t_ns + step_ns
        self._judge(k, (t_ns + step_ns) / NS)

    def _judge(self, k: int, t: float) -> None:
        """Abort (raise) where the policy says so; the master then commands the safe state."""
        if self._send_errors_in_row >= self.policy.max_send_errors:
            raise BusError(f"{self._send_errors_in_row} sends to the rig failed in a row at t = {t:.6f} s "
                           f"({describe(self.bus_config)}: {self._last_send_error})")
        for frame_id, failed in self._failed_in_row.items():
            (name, bound), gap = self._e2e_bounds[frame_id], failed + 1
            if gap > bound:  # the rig's E2E check would refuse the next one: stop before sending one it cannot use
                raise BusError(f"{failed} {name} sends failed in a row at t = {t:.6f} s "
                               f"({describe(self.bus_config)}: {self._last_send_error}): the next one's E2E alive "
                               f"counter would step by {gap}, beyond the rig's E2EMaxDeltaCounter {bound}, and the "
                               "rig would refuse it as a wrong sequence")
        if self._late:
            raise FeedbackAgeError(f"late rig feedback at t = {t:.6f} s: loop delay {self._late * 1e3:.1f} ms "
                                   f"(limit {self._delay_limit * 1e3:g} ms)",
                                   what="loop delay", age=self._late, limit=self._delay_limit, time=t)
        if self._data_age > self._age_limit:
            raise FeedbackAgeError(f"rig feedback data is {self._data_age * 1e3:.1f} ms old at t = {t:.6f} s "
                                   f"(limit {self._age_limit * 1e3:g} ms)",
                                   what="feedback", age=self._data_age, limit=self._age_limit, time=t)
        status = self.rig_status
        if status is not None and status.state in (NodeState.SAFE, NodeState.FAULT):
            raise BusError(f"the rig went to its {status.state.name} state by itself at t = {t:.6f} s "
                           f"({describe_faults(int(status.faults))})")

    def _await_answer(self, k: int, until_ns: int) -> None:
        """Real time: take frames until the feedback of command ``k`` is in use or ``until_ns``
        passed, then whatever else has come."""
        while True:
            now = time.monotonic_ns()
            wait = 0.0 if self._fresh_step == k else max(0, until_ns - now) / NS
            msg = self._receive(wait)
            if msg is None:
                return
            self._handle(msg, self._rx_ns(msg, time.monotonic_ns()))

    def _await_period_end(self, k: int, sim_ns: int, sent_at: float) -> None:
        """Lock-step: take frames (as received at ``sim_ns``) until the emulator closes period k."""
        deadline = sent_at + self.reply_timeout
        marker = self.period_end.frame_id
        while True:
            remaining = deadline - time.monotonic()
            msg = self._receive(max(0.0, remaining)) if remaining > 0 else None
            if msg is None:
                raise BusError(f"lock-step: the emulator did not end the period of ValveCommand {k} "
                               f"(t = {(sim_ns - self._step_ns) / NS:.6f} s) within {self.reply_timeout:g} s "
                               f"({describe(self.bus_config)}; is it in lock-step?)")
            if msg.arbitration_id == marker:
                end = self.period_end.decode(msg)
                if end is None:
                    continue
                if end.sequence != k % 256:  # one period per ValveCommand it got: it got this one, and refused it
                    raise BusError(f"lock-step: the emulator ended the period of ValveCommand {k} "
                                   f"(t = {(sim_ns - self._step_ns) / NS:.6f} s) on the command with sequence "
                                   f"{end.sequence}: it refused ValveCommand {k} ({describe(self.bus_config)})")
                self.rig_dead = end.dead
                self._round_trips.append(time.monotonic() - sent_at)
                if self._fresh_echo == k % 256 and self._fresh_step == k:
                    self.fresh_feedback += 1
                return
            self._handle(msg, sim_ns)

    def _update_counts(self) -> None:
        out = self._out
        if self.codec.anomalies != self._anomalies:  # the E2E and range counts changed: sum them again
            self._anomalies = self.codec.anomalies
            crc = counter = repeated = timeouts = out_of_range = 0
            for name in RIG_MESSAGES:
                counts = self.codec.receive_counts(name)
                by = counts.e2e.by_status
                crc += by[E2EStatus.WRONG_CRC] + by[E2EStatus.WRONG_LENGTH]
                counter += by[E2EStatus.WRONG_SEQUENCE] + by[E2EStatus.OK_SOME_LOST]
                repeated += by[E2EStatus.REPEATED]
                timeouts += counts.e2e.timeouts
                out_of_range += counts.out_of_range
            for i, v in zip(_COUNTS, (crc, counter, repeated, timeouts, out_of_range), strict=True):
                out[i] = v
        for i, v in zip(_OWN_COUNTS, (self.late_frames, self.send_errors, self.stale_steps, len(self.watchdog_trips),
                                      self.fault_bits_seen), strict=True):
            out[i] = v
        pacer = self.pacer
        if pacer is not None and not self.lockstep:
            out[_O["overruns"]] = pacer.stats.overruns
            out[_O["lateness"]] = pacer.last_lateness_ns / NS

    def get_outputs(self) -> np.ndarray:
        """Every output, in :data:`OUTPUT_NAMES` order. The array is reused: copy it to keep it."""
        return self._out

    # ------------------------------------------------------------------ faults
    def _inject_fault(self, fault: Fault | None) -> None:
        """Forward a fault request (or ``None``: clear every fault) to the emulator.

        Raises
        ------
        InputError
            ``fault`` is not a :class:`~smartbrake.hil.faults.FaultSpec`.
        """
        if fault is not None and not isinstance(fault, FaultSpec):
            raise InputError(f"the rig slot injects FaultSpec faults, got {fault!r}")
        self._request_fault(fault)

    def _request_fault(self, fault: FaultSpec | None) -> None:
        """Send one fault request; one that does not go out aborts the run (counted in ``fault_requests_failed``).

        Raises
        ------
        BusError
            The request's send failed: the rig would run on without the fault (or with the faults it was to
            clear), and whatever the run then showed would be another run's outcome.
        """
        self.faults_requested += 1
        frame = self.control.encode(Request.CLEAR) if fault is None else self.control.encode(Request.INJECT, fault)
        if not self._send(frame):
            self.fault_requests_failed += 1
            what = "clear every fault" if fault is None else f"inject {fault.text()}"
            raise BusError(f"the request to {what} did not go out to the rig at t = {self._next_t_ns / NS:.6f} s "
                           f"({describe(self.bus_config)}: {self._last_send_error}): the run would go on without it")

    # ------------------------------------------------------------------ end
    def _stop(self) -> None:
        """Command the safe valve voltage, send a SAFE heartbeat, close bus and log (``stop``)."""
        bus, self._bus = self._bus, None
        if bus is not None:
            self._bus = bus
            try:
                for i in range(3):
                    self.safe_commands_sent += self._send_command(self.safe_voltage, False, self.commands_sent,
                                                                  self.commands_sent, time.monotonic_ns())
                    if not self.lockstep and i < 2:
                        time.sleep(self._step_ns / NS)
                # after so many failed heartbeats that the rig refuses the next one (it resynchronises on it), twice
                heartbeat = self.codec.frame_id("MasterHeartbeat")
                again = self._failed_in_row[heartbeat] >= self._e2e_bounds[heartbeat][1]
                for _ in range(1 + again):
                    self._send(self.codec.encode(MasterHeartbeat(NodeState.SAFE, self._uptime())))
            except (SignalRangeError, OSError, can.CanError):
                pass
            finally:
                if self.pump is not None:
                    self.pump()
                self._bus = None
                try:
                    bus.shutdown()
                except (OSError, can.CanError):
                    pass
        log, self._log = self._log, None
        if log is not None:
            log.close()

    # ------------------------------------------------------------------ report
    def health(self) -> dict[str, float | int]:
        """Counts and loop-delay statistics of the link so far (flat; seconds and counts)."""
        out: dict[str, float | int] = {name: int(self._out[_O[name]]) for name in
                                       ("crc_errors", "counter_errors", "repeated", "timeouts", "range_errors")}
        lost = wrong_sequence = 0
        for name in RIG_MESSAGES:
            e2e = self.codec.receive_counts(name).e2e
            lost += e2e.lost_frames
            wrong_sequence += e2e.by_status[E2EStatus.WRONG_SEQUENCE]
            out[f"{name}_valid"] = sum(e2e.by_status[s] for s in (E2EStatus.INITIAL, E2EStatus.OK, E2EStatus.OK_SOME_LOST))
        out.update(lost_frames=lost, wrong_sequence=wrong_sequence, commands_sent=self.commands_sent,
                   send_errors=self.send_errors, late_frames=self.late_frames, stale_steps=self.stale_steps,
                   watchdog_trips=len(self.watchdog_trips), stale_answers=self.stale_answers,
                   rig_restarts=self.rig_restarts, faults_requested=self.faults_requested,
                   fault_requests_failed=self.fault_requests_failed,
                   rig_state=int(self._out[_O["rig_state"]]) if math.isfinite(self._out[_O["rig_state"]]) else -1,
                   rig_faults=int(self._out[_O["rig_faults"]]) if math.isfinite(self._out[_O["rig_faults"]]) else 0)
        out.update(percentiles(self._loop_delays, "loop_delay"))
        out.update(percentiles(self._round_trips, "round_trip"))
        out.update(percentiles(self._ages, "feedback_age"))
        out["feedback_age_limit"] = self._age_limit
        out["loop_delay_limit"] = self._delay_limit
        return out

    def rig_health(self) -> dict[str, Any]:
        """What the master saw of the rig: states visited, fault bits seen, watchdog trips, worst data age.

        Trips are ``{"start": s, "end": s or None, "duration": s or None}`` in run time
        (the master's clock, from RigStatus every 10 ms: resolution 10 ms).
        """
        ages = np.asarray(self._ages, dtype=float)
        finite = ages[np.isfinite(ages)]
        trips = [{"start": a, "end": b, "duration": None if b is None else b - a} for a, b in self.watchdog_trips]
        return {
            "states_seen": sorted(self.states_seen),
            "fault_bits_seen": [b.name or "" for b in RigFault if b and b in RigFault(self.fault_bits_seen)],
            "watchdog_trips": trips,
            "worst_data_age": float(finite.max()) if finite.size else None,
            "died": self.rig_dead,
            "safe_commands_sent": self.safe_commands_sent,
        }

    def rig_fault_names(self) -> list[str]:
        """The fault bits of the newest valid RigStatus, by name."""
        bits = RigFault(int(self._out[_O["rig_faults"]])) if math.isfinite(self._out[_O["rig_faults"]]) else RigFault.NONE
        return [b.name or "" for b in RigFault if b and b in bits]
