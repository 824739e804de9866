"""The rig interface: a CAN-connected brake rig (or its emulator) in the master's plant slot.

:class:`RigSlot` implements the master's ``Slot`` protocol. Every period (``do_step``) it
sends a ValveCommand (voltage, enable, sequence = step index mod 256), every 10 ms a
RigSetpoint (the shaft speed set point, its ``shaft_speed`` input) and every 100 ms a
MasterHeartbeat, and it takes in everything the rig sent, decoded by the
:class:`~smartbrake.hil.codec.Codec`: a frame that fails E2E or a range check is counted
and never reaches the outputs.

Modes
-----
real time (default)
    ``do_step`` never waits for the rig: it sends, then polls the bus without blocking.
    The outputs are the newest valid feedback, normally the answer to the previous
    period's command. The loop delay is measured from the echoed sequence: the time from
    sending a command to receiving the RigFeedback that echoes it (frame timestamps).
lock-step (deterministic, for tests against the emulator)
    ``do_step`` sends command k and blocks until the RigFeedback answering it arrives
    (``reply_timeout`` -> :class:`~smartbrake.errors.BusError`); the emulator steps its
    plant one period per command. Ages and E2E timeouts are counted in simulated time,
    so the result does not depend on the wall clock. An answer that fails E2E or the
    range check is counted and the outputs hold the last valid values.

Outputs are ``p_c, p_o, brake_torque, w2`` (the plant contract; ``w2`` is NaN: a rig
cannot measure it), the measured ``shaft_speed``, and the link's health as cumulative
counts and seconds (see :data:`OUTPUT_NAMES` and :data:`UNITS`). ``brake_torque`` and
``shaft_speed`` come with RigStatus every 10 ms and are held in between.

Faults are injected into the emulator through its test-only EmulatorControl message:
``set_parameters({"fault": "crc", "value": 1.0, "duration": 0.05})`` (see
:func:`~smartbrake.hil.faults.fault_from_parameters`), or scheduled with ``faults=``.

``stop`` commands the safe valve voltage (enable off) a few times, sends a SAFE
heartbeat, closes the bus and the CAN log; it is safe to call twice.
"""

from __future__ import annotations

import array
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import can
import numpy as np

from smartbrake.errors import BusError, InputError
from smartbrake.hil.bus import describe, open_bus
from smartbrake.hil.canlog import CanLog
from smartbrake.hil.codec import Codec, SignalRangeError
from smartbrake.hil.e2e import E2EStatus
from smartbrake.hil.emulator_control import ControlCodec, Request, frame_id as control_frame_id
from smartbrake.hil.faults import FaultSpec, fault_from_parameters
from smartbrake.hil.messages import (MasterHeartbeat, NodeState, RigFault, RigFeedback, RigHeartbeat,
                                     RigSetpoint, RigStatus, ValveCommand)
from smartbrake.hil.realtime import FeedbackAgeError, OverrunPolicy, RealTimePacer, percentiles
from smartbrake.master.slot import EventValue, ParameterValue

NS = 1_000_000_000

INPUT_NAMES: tuple[str, ...] = ("u_v", "shaft_speed")
OUTPUT_NAMES: tuple[str, ...] = (
    "p_c", "p_o", "brake_torque", "w2", "shaft_speed", "feedback_age", "loop_delay", "crc_errors",
    "counter_errors", "repeated", "timeouts", "range_errors", "rig_state", "rig_faults", "overruns", "lateness",
)
#: Unit of every output ("1": a count or a code).
UNITS: dict[str, str] = {
    "p_c": "Pa", "p_o": "Pa", "brake_torque": "N.m", "w2": "Pa", "shaft_speed": "rad/s",
    "feedback_age": "s", "loop_delay": "s", "crc_errors": "1", "counter_errors": "1", "repeated": "1",
    "timeouts": "1", "range_errors": "1", "rig_state": "1", "rig_faults": "1", "overruns": "1", "lateness": "s",
}
#: What the rig sends.
RIG_MESSAGES: tuple[str, ...] = ("RigFeedback", "RigStatus", "RigHeartbeat")

_O = {name: i for i, name in enumerate(OUTPUT_NAMES)}
#: Sequence of the Sync/Reset request that precedes command 0 (its answer is not command 0's).
SYNC_SEQUENCE = 255


class RigSlot:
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
        Abort limits on feedback age and loop delay.
    can_log
        BLF file of every frame sent and received, flushed every 100 ms.
    faults
        Faults to inject at their times (s from the start of the run).
    timeout_cycles
        A rig message times out after this many of its cycle times without a valid
        frame (10: 10 ms for RigFeedback; a non-real-time host stalls for milliseconds).
    connect_timeout
        How long :meth:`start` waits for the rig's first feedback and status, in s.
    reply_timeout
        Lock-step: how long ``do_step`` waits for the answer to its command, in s.
    safe_voltage
        Valve voltage commanded (with enable off) by :meth:`stop` and before the run.
    name
        Slot name.
    """

    input_names = INPUT_NAMES
    output_names = OUTPUT_NAMES

    def __init__(self, bus: Mapping[str, Any], *, lockstep: bool = False, pacer: RealTimePacer | None = None,
                 policy: OverrunPolicy | None = None, can_log: Path | None = None, faults: Sequence[FaultSpec] = (),
                 timeout_cycles: float = 10.0, connect_timeout: float = 2.0, reply_timeout: float = 1.0,
                 safe_voltage: float = 7.0, name: str = "plant") -> None:
        self.name = name
        self.units = dict(UNITS)
        self.bus_config = dict(bus)
        self.lockstep = lockstep
        self.pacer = pacer
        self.policy = policy or OverrunPolicy()
        self.can_log_path = can_log
        self.faults = sorted(faults, key=lambda f: f.time)
        self.timeout_cycles = timeout_cycles
        self.connect_timeout = connect_timeout
        self.reply_timeout = reply_timeout
        self.safe_voltage = safe_voltage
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
        self._tx_wall = np.full(256, np.nan)
        self._loop_delays = array.array("d")
        self._round_trips = array.array("d")
        self._ages = array.array("d")
        self._fb_time_ns = 0  # reception of the newest valid feedback (monotonic, or simulated in lock-step)
        self._loop_delay = float("nan")
        self._pending_faults = list(self.faults)
        self._start_ns = 0
        self._step_ns = 1
        self._started_wall = time.time()
        self._mono_minus_wall = time.monotonic_ns() - time.time_ns()
        self.commands_sent = 0
        self.send_errors = 0
        self.stale_answers = 0
        self.fresh_feedback = 0
        self.rig_restarts = 0
        self.faults_requested = 0
        self._rig_uptime = -1.0
        self._fresh_echo = -1
        self.rig_status: RigStatus | None = None
        self._out[:] = np.nan
        self._out[_O["feedback_age"]] = 0.0
        for name in ("crc_errors", "counter_errors", "repeated", "timeouts", "range_errors", "overruns", "lateness"):
            self._out[_O[name]] = 0

    # ------------------------------------------------------------------ bus
    def _send(self, msg: can.Message) -> bool:
        assert self._bus is not None
        msg.timestamp = time.time()
        try:
            self._bus.send(msg)
        except (OSError, can.CanError):  # socketcand client: BrokenPipeError once the server is gone
            self.send_errors += 1
            return False
        finally:
            if self._log is not None:
                msg.is_rx = False
                self._log.log(msg)
        return True

    def _send_command(self, voltage: float, enable: bool, sequence: int) -> bool:
        ok = self._send(self.codec.encode(ValveCommand(voltage, enable, sequence % 256)))
        self._tx_wall[sequence % 256] = time.time()
        self.commands_sent += 1
        return ok

    def _uptime(self) -> float:
        return min(max(0.0, time.time() - self._started_wall), 4.0e8)

    def _receive(self, timeout: float) -> can.Message | None:
        assert self._bus is not None
        try:
            msg = self._bus.recv(timeout=timeout)
        except (OSError, can.CanError) as exc:
            raise BusError(f"receiving from the rig failed ({describe(self.bus_config)}): "
                           f"{' '.join(str(exc).split())[:200]}") from None
        if msg is not None and self._log is not None:
            msg.is_rx = True
            self._log.log(msg)
        return msg

    def _rx_ns(self, msg: can.Message, now_ns: int) -> int:
        """The frame's reception time on the monotonic clock (its timestamp, if plausible)."""
        if msg.timestamp:
            t = int(msg.timestamp * NS) + self._mono_minus_wall
            if now_ns - 10 * NS < t <= now_ns + 1_000_000:
                return min(t, now_ns)
        return now_ns

    def _handle(self, msg: can.Message, rx_ns: int) -> str | None:
        """Decode one received frame into the state; the DBC name of a rig message, else None."""
        if msg.arbitration_id == control_frame_id():
            return None
        rec = self.codec.decode(msg, rx_ns)
        if rec is None:
            return None
        value = rec.value
        if isinstance(value, RigFeedback):
            self._out[_O["p_c"]] = value.caliper_pressure
            self._out[_O["p_o"]] = value.outlet_pressure
            self._fb_time_ns = rx_ns
            self._fresh_echo = value.echo_sequence
            tx = self._tx_wall[value.echo_sequence]
            if math.isfinite(tx) and not self.lockstep:
                rx_wall = msg.timestamp or time.time()
                delay = rx_wall - tx
                now_wall = time.time()
                if not 0.0 <= delay <= now_wall - tx + 1e-3:
                    delay = now_wall - tx
                self._loop_delay = delay
                self._loop_delays.append(delay)
        elif isinstance(value, RigStatus):
            self._out[_O["shaft_speed"]] = value.shaft_speed
            self._out[_O["brake_torque"]] = value.brake_torque
            self._out[_O["rig_state"]] = int(value.state)
            self._out[_O["rig_faults"]] = int(value.faults)
            self.rig_status = value
        elif isinstance(value, RigHeartbeat):
            if value.uptime < self._rig_uptime - 0.05:
                self.rig_restarts += 1
            self._rig_uptime = value.uptime
        return rec.name

    # ------------------------------------------------------------------ lifecycle
    def start(self, start_ns: int, step_ns: int, parameters: Mapping[str, ParameterValue]) -> None:
        """Open the bus and establish the link: the rig's first valid feedback and status.

        Lock-step resets the emulator (EmulatorControl Reset) and takes its answer as the
        values at ``start_ns``; real time sends safe commands (enable off) each period
        until the rig answers.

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
        self.stop()
        self._reset_state()
        self._start_ns, self._step_ns = start_ns, step_ns
        self._bus = open_bus(**self.bus_config)
        if self.can_log_path is not None:
            self._log = CanLog(self.can_log_path)
        self._send(self.codec.encode(MasterHeartbeat(NodeState.READY, 0.0)))
        deadline = time.monotonic() + self.connect_timeout
        if self.lockstep:
            self._send(self.control.encode(Request.RESET, sequence=SYNC_SEQUENCE))
            while time.monotonic() < deadline:
                msg = self._receive(max(0.0, deadline - time.monotonic()))
                if msg is not None and self._handle(msg, start_ns) == "RigFeedback" \
                        and self._fresh_echo == SYNC_SEQUENCE:
                    break
            else:
                self._no_answer()
            self._fb_time_ns = start_ns
            self.codec.arm_timeouts(start_ns, RIG_MESSAGES)
        else:
            seq = SYNC_SEQUENCE
            next_send = time.monotonic()
            while self._fresh_echo < 0 or self.rig_status is None:
                now = time.monotonic()
                if now > deadline:
                    self._no_answer()
                if now >= next_send:
                    self._send_command(self.safe_voltage, False, seq)
                    seq = (seq - 1) % 256
                    next_send = now + step_ns / NS
                msg = self._receive(max(0.0, min(next_send, deadline) - time.monotonic()))
                if msg is not None:
                    self._handle(msg, self._rx_ns(msg, time.monotonic_ns()))
            self.codec.arm_timeouts(time.monotonic_ns(), RIG_MESSAGES)
        self._out[_O["feedback_age"]] = 0.0
        self._update_counts()

    def _no_answer(self) -> None:
        got = "a status but no feedback" if self.rig_status is not None else "nothing valid"
        config = describe(self.bus_config)
        self.stop()
        raise BusError(f"no rig answered on {config} within {self.connect_timeout:g} s ({got})")

    def set_inputs(self, values: Sequence[float] | np.ndarray) -> None:
        """``u_v`` (valve voltage, V) and ``shaft_speed`` (servo set point, rad/s)."""
        self._u = float(values[0])
        self._speed = float(values[1])

    def do_step(self, t_ns: int, step_ns: int) -> None:
        """Send this period's frames, then take in the rig's (lock-step: wait for its answer).

        Raises
        ------
        BusError
            Lock-step: no answer within ``reply_timeout``, or the bus failed.
        FeedbackAgeError
            The policy's feedback-age or loop-delay limit was exceeded.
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
        if k % max(1, round(10_000_000 / step_ns)) == 0:
            speed = min(max(self._speed, -150.0), 150.0) if math.isfinite(self._speed) else 0.0
            self._send(self.codec.encode(RigSetpoint(speed, True)))
        if k % max(1, round(100_000_000 / step_ns)) == 0:
            self._send(self.codec.encode(MasterHeartbeat(NodeState.RUNNING, self._uptime())))
        sent_at = time.monotonic()
        ok = self._send_command(min(max(self._u, 0.0), 10.0), True, k)
        if self.lockstep:
            if not ok:
                raise BusError(f"cannot send to the rig ({describe(self.bus_config)}) at t = {t_ns / NS:.6f} s")
            self._await_answer(k, t_ns + step_ns, sent_at)
            age = (t_ns + step_ns - self._fb_time_ns) / NS
        else:
            while (msg := self._receive(0.0)) is not None:
                self._handle(msg, self._rx_ns(msg, time.monotonic_ns()))
            now = time.monotonic_ns()
            self.codec.check_timeouts(now)
            age = max(0.0, (now - self._fb_time_ns) / NS)
        self._out[_O["feedback_age"]] = age
        self._ages.append(age)
        self._out[_O["loop_delay"]] = 0.0 if self.lockstep else self._loop_delay
        self._update_counts()
        limit = self.policy.max_feedback_age
        if limit is not None and age > limit:
            raise FeedbackAgeError(f"rig feedback is {age * 1e3:.1f} ms old at t = {(t_ns + step_ns) / NS:.6f} s "
                                   f"(limit {limit * 1e3:g} ms)")
        limit = self.policy.max_loop_delay
        if limit is not None and self._loop_delay > limit:
            raise FeedbackAgeError(f"loop delay {self._loop_delay * 1e3:.1f} ms at t = {(t_ns + step_ns) / NS:.6f} s "
                                   f"(limit {limit * 1e3:g} ms)")

    def _await_answer(self, k: int, sim_ns: int, sent_at: float) -> None:
        """Lock-step: take frames until the RigFeedback answering command k (valid or not)."""
        deadline = sent_at + self.reply_timeout
        self._fresh_echo = -1
        while True:
            remaining = deadline - time.monotonic()
            msg = self._receive(max(0.0, remaining)) if remaining > 0 else None
            if msg is None:
                raise BusError(f"lock-step: no RigFeedback answered ValveCommand {k} (t = {(sim_ns - self._step_ns) / NS:.6f} s) "
                               f"within {self.reply_timeout:g} s ({describe(self.bus_config)})")
            if msg.arbitration_id == self.codec.frame_id("RigFeedback"):
                self._round_trips.append(time.monotonic() - sent_at)
                self._handle(msg, sim_ns)
                if self._fresh_echo == k % 256:
                    self.fresh_feedback += 1
                elif self._fresh_echo >= 0:  # valid values, but echoing another command
                    self.stale_answers += 1
                self.codec.check_timeouts(sim_ns)
                return
            self._handle(msg, sim_ns)

    def _update_counts(self) -> None:
        out = self._out
        crc = counter = repeated = timeouts = out_of_range = 0
        for name in RIG_MESSAGES:
            counts = self.codec.receive_counts(name)
            by = counts.e2e.by_status
            crc += by[E2EStatus.WRONG_CRC] + by[E2EStatus.WRONG_LENGTH]
            counter += by[E2EStatus.WRONG_SEQUENCE] + by[E2EStatus.OK_SOME_LOST]
            repeated += by[E2EStatus.REPEATED]
            timeouts += counts.e2e.timeouts
            out_of_range += counts.out_of_range
        out[_O["crc_errors"]] = crc
        out[_O["counter_errors"]] = counter
        out[_O["repeated"]] = repeated
        out[_O["timeouts"]] = timeouts
        out[_O["range_errors"]] = out_of_range
        pacer = self.pacer
        if pacer is not None and not self.lockstep:
            out[_O["overruns"]] = pacer.stats.overruns
            out[_O["lateness"]] = pacer.last_lateness_ns / NS

    def get_outputs(self) -> np.ndarray:
        """Every output, in :data:`OUTPUT_NAMES` order. The array is reused: copy it to keep it."""
        return self._out

    # ------------------------------------------------------------------ faults
    def set_parameters(self, parameters: Mapping[str, EventValue]) -> None:
        """Forward a fault-injection request to the emulator: ``{"fault": kind | "clear", ...}``.

        Raises
        ------
        InputError
            For anything but a fault request, or before :meth:`start`.
        """
        if "fault" not in parameters:
            raise InputError(f"the rig slot takes only fault requests {{'fault': kind, ...}}, got {dict(parameters)!r}")
        if self._bus is None:
            raise InputError("fault request before the rig slot was started")
        self._request_fault(fault_from_parameters(parameters))

    def _request_fault(self, fault: FaultSpec | None) -> None:
        self.faults_requested += 1
        frame = self.control.encode(Request.CLEAR) if fault is None else self.control.encode(Request.INJECT, fault)
        self._send(frame)

    # ------------------------------------------------------------------ end
    def stop(self) -> None:
        """Command the safe valve voltage, send a SAFE heartbeat, close bus and log. Safe to call twice."""
        bus, self._bus = self._bus, None
        if bus is not None:
            self._bus = bus
            try:
                for i in range(3):
                    self._send_command(self.safe_voltage, False, self.commands_sent)
                    if not self.lockstep and i < 2:
                        time.sleep(self._step_ns / NS)
                self._send(self.codec.encode(MasterHeartbeat(NodeState.SAFE, self._uptime())))
            except (SignalRangeError, OSError, can.CanError):
                pass
            finally:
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
                   send_errors=self.send_errors, stale_answers=self.stale_answers, rig_restarts=self.rig_restarts,
                   faults_requested=self.faults_requested,
                   rig_state=int(self._out[_O["rig_state"]]) if math.isfinite(self._out[_O["rig_state"]]) else -1,
                   rig_faults=int(self._out[_O["rig_faults"]]) if math.isfinite(self._out[_O["rig_faults"]]) else 0)
        out.update(percentiles(self._loop_delays, "loop_delay"))
        out.update(percentiles(self._round_trips, "round_trip"))
        out.update(percentiles(self._ages, "feedback_age"))
        return out

    def rig_fault_names(self) -> list[str]:
        """The fault bits of the newest valid RigStatus, by name."""
        bits = RigFault(int(self._out[_O["rig_faults"]])) if math.isfinite(self._out[_O["rig_faults"]]) else RigFault.NONE
        return [b.name or "" for b in RigFault if b and b in bits]
