"""The rig emulator: the plant FMU behind a CAN bus, as the rig's own controller runs it.

:class:`RigEmulator` owns one bus (any python-can configuration; in one process the
``virtual`` interface, between processes a ``virtual`` bus that a
:class:`~smartbrake.hil.socketcand_server.SocketcandServer` bridges to loopback TCP) and
one instance of the plant FMU in Co-Simulation. Per period (lock-step, own schedule; see
Modes for answering each command as it arrives) it

* applies the newest valid ValveCommand (enable off, or the watchdog tripped: the safe
  voltage u_zero) and the newest RigSetpoint (an ideal servo: the shaft runs at the set
  point; with the motor disabled it coasts down);
* steps the plant one period;
* sends RigFeedback (p_c, p_o, echoing the applied command's alive counter and
  sequence), every 10 ms RigStatus (shaft speed, brake torque, disc temperature, state,
  fault bits) and every 100 ms RigHeartbeat. Values are quantized by the DBC; optional
  Gaussian sensor noise comes from ``noise_seed``.

Modes
-----
real time, answering each command (``answer="command"``, the default)
    as a rig controller triggered by the command frame: the loop blocks on the bus until
    the next of its own deadlines (RigStatus every 10 ms, RigHeartbeat every 100 ms, the
    watchdog's expiry, a set point's or heartbeat's timeout, a held frame's release, a
    scheduled fault, the stop check every 100 ms). When a ValveCommand arrives it steps the plant from its last step to now
    with the voltage that was in force over that time (the previous command, held: a
    zero-order hold on the wall clock), applies the new command, and sends RigFeedback
    at once, with the state sampled at the command's arrival. That is the physics of a
    real rig: the plant moves with the wall clock whether commands come or not, a
    sample cannot show a command that has only just arrived, and a master that stalls
    leaves the plant running on its last command (stepping each command by one period
    instead would stop the plant's time while the master stalls and send states from
    a period ahead). Own deadlines step the plant to now as well. Plant time is kept
    in whole microseconds (:data:`EVENT_TICK_NS`) from the loop's start; the plant
    FMU's Co-Simulation step takes any length (exact step; RK4 below 0.1 ms on the
    pressure-bound and second-order paths). The run step of a fault's time and of
    ``trace.n`` is the period the plant time is in. Told to stop, it first applies (and
    answers) the frames already received, then steps the plant to now: the trace ends
    with what was in force at the end.
real time on the rig's own schedule (``answer="schedule"``)
    the loop is paced by its own :class:`~smartbrake.hil.realtime.RealTimePacer` (a
    period late is caught up: the plant's time follows the wall clock), reads every
    frame that came since its last period, steps the plant one period with the newest
    command and answers: a command waits a random phase of up to one period for its
    answer, as on a rig that runs its own clock.

    In both real-time modes the watchdog is wall-clock: no valid command for
    ``watchdog`` s -> valve at the safe voltage, state SAFE, fault bit WATCHDOG. The trip *latches*: the rig stays SAFE (and reports the
    bit in every RigStatus) until the master re-enables it explicitly with a valid
    ValveCommand whose Enable is 0; a SAFE MasterHeartbeat latches the same way. The
    loop gets the master's real-time treatment (SCHED_FIFO ``priority``, memory locked,
    where permitted); a wake-up a whole period or more late is one of its own *stalls*
    (``counts.stalls``), reported apart from the master's overruns.
lock-step
    one period per ValveCommand frame received (a frame that fails E2E is counted and
    the previous command held), its answer right after, then an EmulatorPeriodEnd
    marker that closes the period (:mod:`~smartbrake.hil.emulator_control`); the watchdog
    counts periods without a valid command and a ``delay`` fault holds frames for whole
    periods of simulated time. Nothing depends on the wall clock.

In every mode the RigSetpoint and the MasterHeartbeat time out as the DBC's FaultTimeout bit
says a rig's do: no valid frame of one for :data:`TIMEOUT_CYCLES` of its cycle times since its
last (since the emulator started or was reset, if none came), or ``watchdog`` if longer (100 ms and 1 s by default: a watchdog set long to ride out a
host's stalls lengthens them too; in lock-step on simulated time, the periods stepped) -> valve at the safe
voltage, state SAFE, fault bit TIMEOUT, latched as the watchdog's trip; an Enable-0 command
re-enables only while neither is timed out. A stale set point goes SAFE rather than keeping the
shaft on its last speed: the DBC names the set point with the command and the heartbeat as the
messages whose timeout is a fault, and no stale value reaches the rig's controller as valid. A
refused frame of any master message (E2E or range) sets its CRC, COUNTER or RANGE bit in the
next RigStatus and is counted in ``counts.refused``.

Held (delayed) frames leave in the order they were sent, also when the delay ends: a
fresh frame waits behind the held ones.

Fault injection (:mod:`smartbrake.hil.faults`) acts on the frames the rig sends, on the
emulator's own schedule (``faults=``, times from its first valid command) or on request
over the test-only EmulatorControl message (:mod:`smartbrake.hil.emulator_control`).

Threads: :meth:`RigEmulator.start` runs the loop in one thread, joined by
:meth:`RigEmulator.stop`; :meth:`RigEmulator.run` runs it in the calling thread. An ``inline``
emulator (lock-step) has no loop: the master's rig slot calls :meth:`RigEmulator.pump` before each
receive, which takes what was sent and answers it, in the master's thread.
"""

from __future__ import annotations

import heapq
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Literal, Self

import can
import numpy as np

from smartbrake.errors import InputError
from smartbrake.fmu_src.plant_defaults import PRESSURE_NOISE, U_ZERO
from smartbrake.hil.bus import open_bus
from smartbrake.hil.codec import Codec, load_database, raw_limits, scaled
from smartbrake.hil.e2e import COUNTER_MASK, compute_crc
from smartbrake.hil.emulator_control import (ControlCodec, ControlRequest, PeriodEndCodec, Request,
                                             frame_id as control_frame_id)
from smartbrake.hil.faults import FaultKind, FaultSpec
from smartbrake.hil.messages import (MasterHeartbeat, NodeState, RigFault, RigFeedback, RigHeartbeat, RigSetpoint,
                                     RigStatus, ValveCommand)
from smartbrake.hil.realtime import RealTimePacer
from smartbrake.master.closed_loop import plant_fmu_slot
from smartbrake.master.slot import ParameterValue

NS = 1_000_000_000
#: Resolution of the plant's time when each command is answered as it arrives, ns.
EVENT_TICK_NS = 1_000
#: How often the real-time loops ask ``should_stop``, ns.
STOP_CHECK_NS = 100_000_000
#: How the real-time emulator answers: each command as it arrives, or on its own schedule.
Answer = Literal["command", "schedule"]
#: Name under which the lock-step marker is counted in ``counts.sent``.
PERIOD_END_NAME = "EmulatorPeriodEnd"
#: A received message times out after this many of its DBC cycle times (``GenMsgCycleTime``) without a
#: valid frame, or the watchdog's time if longer: ValveCommand 10 ms (the watchdog's default), RigSetpoint
#: 100 ms, MasterHeartbeat 1 s.
TIMEOUT_CYCLES = 10.0
#: The master's messages whose timeout (:data:`TIMEOUT_CYCLES`) sends the rig SAFE with the TIMEOUT fault bit
#: (the ValveCommand's is the watchdog, whose time is set apart).
TIMED_MESSAGES = ("RigSetpoint", "MasterHeartbeat")

#: Standard deviation of the sensor noise (with a ``noise_seed``), SI units.
DEFAULT_NOISE: dict[str, float] = {"p_c": PRESSURE_NOISE, "p_o": PRESSURE_NOISE, "shaft_speed": 0.02, "brake_torque": 0.1,
                                   "disc_temperature": 0.2}
#: Out-of-range values sent by the ``range`` fault: inside what the bits carry, outside the valid range.
RANGE_FAULT_VALUES: dict[str, float] = {"p_c": 25.1e6, "p_o": 25.1e6, "shaft_speed": 155.0}

#: Thermal model of the disc: heat capacity [J/K], cooling time constant [s], ambient [degC].
DISC_HEAT_CAPACITY = 4.0e3
DISC_COOLING_TIME = 300.0
AMBIENT = 25.0


@dataclass
class EmulatorCounts:
    """What the emulator did: the independent truth for the master's counts.

    Every dict is keyed by DBC message name.
    """

    steps: int = 0
    commands_valid: int = 0
    commands_invalid: int = 0
    controls: int = 0
    watchdog_trips: int = 0
    #: Real-time loop wake-ups a whole period or more late (the emulator's own stalls).
    stalls: int = 0
    #: Per watchdog trip: (run time it tripped, run time the master re-enabled it or None), s.
    trips: list[tuple[float, float | None]] = field(default_factory=list)
    #: Per timeout of a :data:`TIMED_MESSAGES` message: (run time it timed out, s; the message).
    timeout_trips: list[tuple[float, str]] = field(default_factory=list)
    #: Received frames refused (E2E or range), by message (ValveCommand's also in ``commands_invalid``).
    refused: dict[str, int] = field(default_factory=dict)
    sent: dict[str, int] = field(default_factory=dict)
    #: Frames the bus refused to send (``OSError`` or ``CanError``): never in ``sent``.
    send_failed: dict[str, int] = field(default_factory=dict)
    dropped: dict[str, int] = field(default_factory=dict)
    delayed: dict[str, int] = field(default_factory=dict)
    corrupted: dict[str, int] = field(default_factory=dict)
    frozen: dict[str, int] = field(default_factory=dict)
    out_of_range: dict[str, int] = field(default_factory=dict)
    silenced: dict[str, int] = field(default_factory=dict)

    def bump(self, table: str, message: str) -> None:
        d: dict[str, int] = getattr(self, table)
        d[message] = d.get(message, 0) + 1


@dataclass
class _Active:
    spec: FaultSpec
    start: int  # run step
    end: int | None

    def covers(self, message: str, n: int) -> bool:
        return self.start <= n and (self.end is None or n < self.end) and self.spec.target in (None, message)


@dataclass
class EmulatorTrace:
    """Per plant step: run step, applied valve voltage, safe flag, the true pressures, and the
    plant's time at the step's end (s)."""

    n: list[int] = field(default_factory=list)
    u_applied: list[float] = field(default_factory=list)
    safe: list[bool] = field(default_factory=list)
    p_c: list[float] = field(default_factory=list)
    p_o: list[float] = field(default_factory=list)
    t: list[float] = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.__dict__.items()}


class RigEmulator:
    """The plant FMU behind a CAN bus.

    Parameters
    ----------
    plant_fmu
        The plant (HydraulicBrake or any FMU with the plant's variables).
    bus
        python-can configuration of the emulator's side of the bus, or an open bus (then
        the emulator's: it shuts it down when it stops).
    step
        The rig controller's period in s.
    lockstep
        One period per ValveCommand received, no wall clock.
    answer
        Real time: ``"command"`` answers each ValveCommand as it arrives, ``"schedule"``
        on the emulator's own 1-period clock (see the module's Modes).
    plant_parameters
        Start values of the plant FMU's parameters.
    noise_seed
        Seed of Gaussian sensor noise (:data:`DEFAULT_NOISE`, or ``noise``); ``None``: none.
    noise
        Noise standard deviations overriding :data:`DEFAULT_NOISE`.
    watchdog
        Longest time without a valid ValveCommand before the valve goes safe, in s.
    faults
        Scheduled faults.
    fault_seed
        Seed of the random choices of fractional faults.
    safe_voltage
        Valve voltage of the safe state (u_zero: no pressure).
    priority
        SCHED_FIFO priority of the real-time loop (``None``: normal scheduling).
    lock_memory
        ``mlockall`` for the real-time loop (where permitted).
    should_stop
        Called about every 100 ms by the loop; ``True`` ends it (e.g. the parent died).
    clock
        The real-time loops' monotonic clock in ns (``time.monotonic_ns``; a test's fake
        clock with a bus whose ``recv`` advances it).
    sleep
        The own schedule's sleep until a time on ``clock`` (``None``: the real one,
        :func:`~smartbrake.hil.realtime.sleep_until`; a test's fake moves its clock there).
    """

    def __init__(self, plant_fmu: Path | str, bus: Mapping[str, Any] | can.BusABC, *, step: float = 1e-3,
                 lockstep: bool = False, answer: Answer = "command",
                 plant_parameters: Mapping[str, ParameterValue] | None = None, noise_seed: int | None = None,
                 noise: Mapping[str, float] | None = None, watchdog: float = 0.01, faults: Sequence[FaultSpec] = (),
                 fault_seed: int = 0, safe_voltage: float = U_ZERO, priority: int | None = None,
                 lock_memory: bool = False, should_stop: Callable[[], bool] | None = None,
                 clock: Callable[[], int] = time.monotonic_ns, sleep: Callable[[int], None] | None = None,
                 inline: bool = False) -> None:
        if not step > 0:
            raise InputError(f"emulator step must be positive, got {step}")
        if answer not in ("command", "schedule"):
            raise InputError(f"emulator answer {answer!r}: use command or schedule")
        if not watchdog > 0:
            raise InputError(f"watchdog must be positive, got {watchdog}")
        if inline and not lockstep:
            raise InputError("an inline rig emulator runs in lock-step only")
        self.plant = plant_fmu_slot(plant_fmu, name="rig")
        self._given_bus = bus if isinstance(bus, can.BusABC) else None
        self.bus_config = {} if isinstance(bus, can.BusABC) else dict(bus)
        self.step_ns = round(step * NS)
        self.lockstep = lockstep
        self.answer = answer
        self._now = clock
        self._sleep = sleep
        self.plant_parameters = dict(plant_parameters or {})
        self.noise_std = {**DEFAULT_NOISE, **(noise or {})}
        self.noise_seed = noise_seed
        self.watchdog_ns = round(watchdog * NS)
        self.schedule = sorted(faults, key=lambda f: f.time)
        self.fault_seed = fault_seed
        self.safe_voltage = safe_voltage
        self.priority = priority
        self.lock_memory = lock_memory
        self.should_stop = should_stop
        self.counts = EmulatorCounts()
        self.trace = EmulatorTrace()
        self.ended: str | None = None
        self._bus: can.BusABC | None = None
        self._thread: threading.Thread | None = None
        #: Lock-step in the caller's thread: :meth:`start` starts no thread, :meth:`pump` runs the periods.
        self._inline = inline
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._status_every = max(1, round(10_000_000 / self.step_ns))
        self._heartbeat_every = max(1, round(100_000_000 / self.step_ns))
        self._pacer: RealTimePacer | None = None

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()

    def open(self) -> None:
        """Open the bus and start the plant (done by :meth:`start` and :meth:`run` if needed)."""
        if self._bus is None:
            given, self._given_bus = self._given_bus, None
            self._bus = given if given is not None else open_bus(**self.bus_config)
            self._codec = Codec(timeout_cycles=TIMEOUT_CYCLES)
            #: Each TIMED_MESSAGES message's timeout, ns: its cycle times, or the watchdog if longer.
            self._timeouts = {name: max(self._codec.e2e_config(name).timeout_ns, self.watchdog_ns)
                              for name in TIMED_MESSAGES}
            self._control = ControlCodec()
            self._period_end = PeriodEndCodec()
            self._reset()

    def start(self) -> Self:
        """Open the bus and run the loop in a new thread (joined by :meth:`stop`).

        An ``inline`` emulator (lock-step only) starts no thread: the master's thread runs each period
        with :meth:`pump`, the same frames through the same bus, so a run gives the same result with
        no hand-off between two threads per period (``smartbrake design --plant``'s prediction,
        ``benchmarks/design_speed.py``).
        """
        self.open()
        self._stop.clear()
        if self._inline:
            self._ready.set()
            return self
        self._thread = threading.Thread(target=self._thread_main, name="rig-emulator", daemon=True)
        self._thread.start()
        self._ready.wait(5.0)
        return self

    def _thread_main(self) -> None:
        try:
            self.run()
        except BaseException as exc:  # reported by stop()
            self._error = exc

    def stop(self) -> None:
        """End the loop, join its thread, free the plant and close the bus. Safe to call twice.

        Raises
        ------
        SmartbrakeError
            What ended the loop's thread, if it failed.
        """
        self._stop.set()
        if self._inline and self._bus is not None:  # what came last (the master's safe commands), then the end
            self.pump()
            self.ended = self.ended or "stopped"
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(10.0)
        self._close()
        error, self._error = self._error, None
        if error is not None:
            raise error

    def _close(self) -> None:
        self.plant.stop()
        bus, self._bus = self._bus, None
        if bus is not None:
            try:
                bus.shutdown()
            except (OSError, can.CanError):
                pass

    @property
    def alive(self) -> bool:
        """Whether the loop's thread is running (inline: whether it runs periods)."""
        if self._inline:
            return self._bus is not None
        return self._thread is not None and self._thread.is_alive()

    def pump(self) -> None:
        """Inline lock-step (:meth:`start`): take every frame that has come, as the thread's loop does.

        A ValveCommand closes its period (the plant steps, the answer and EmulatorPeriodEnd go out);
        after a ``die`` fault the emulator ends, as its thread would.
        """
        bus = self._bus
        if bus is None:
            return
        while (msg := bus.recv(timeout=0.0)) is not None:
            if self._lockstep_frame(msg):
                self.ended = "died"
                self._close()
                return

    # ------------------------------------------------------------------ state
    def _reset(self) -> None:
        """Fresh plant at t = 0, no faults, no command, watchdog clear, the timeouts' clocks started now."""
        self.plant.start(0, self.step_ns, self.plant_parameters)
        self._n = 0  # periods stepped since the reset (answering on arrival: the period the plant time is in)
        self._plant_ns = 0  # the plant's time
        self._t0 = self._now()  # answering on arrival: the clock at plant time 0
        self._origin: int | None = 0 if self.lockstep else None  # period of the first valid command
        self._cmd: ValveCommand | None = None
        self._cmd_counter = 0
        self._last_valid_cmd = 0  # monotonic ns (real time) or period (lock-step)
        self._speed_sp, self._motor = 0.0, False
        self._speed = 0.0
        self._temperature = AMBIENT
        self._safe = False
        self._safe_bits = RigFault.NONE  # why the rig is SAFE (WATCHDOG, TIMEOUT), reported while it is
        self._timed_out: tuple[str, ...] = ()  # the TIMED_MESSAGES timed out now
        self._master_safe = False
        self._sticky = RigFault.NONE
        self._active: list[_Active] = []
        self._pending = list(self.schedule)
        self._delayed: list[tuple[int, int, str, can.Message]] = []
        self._delay_seq = 0
        self._frozen: dict[str, int] = {}
        self._last_counter: dict[str, int] = {}
        self._rng_noise = np.random.default_rng(self.noise_seed) if self.noise_seed is not None else None
        self._rng_fault = np.random.default_rng(self.fault_seed)
        self._started_wall = time.time()
        self._outputs: list[float] = self.plant.get_outputs().tolist()
        self._die = False
        self._tx_step = 0
        # a rig that has never heard the master (or has just been reset) times out from now, as after a last frame
        self._codec.arm_timeouts(self._clock(), TIMED_MESSAGES, restart=True)

    @property
    def state(self) -> NodeState:
        """The rig's state now."""
        if self._safe or self._master_safe:
            return NodeState.SAFE
        return NodeState.RUNNING if self._cmd is not None else NodeState.READY

    def _run_step(self) -> int:
        return -1 if self._origin is None else self._n - self._origin

    # ------------------------------------------------------------------ receive
    def _receive(self, msg: can.Message, now: int) -> bool:
        """Take one frame; ``True`` if it was a ValveCommand frame (valid or not)."""
        if msg.arbitration_id == control_frame_id():
            request = self._control.decode(msg, now)
            if request is not None:
                self.counts.controls += 1
                self._request(request)
            return False
        rec = self._codec.decode(msg, now)
        if rec is None:
            return False
        if rec.value is None:  # refused, of any master message: counted and reported in the next RigStatus
            self.counts.bump("refused", rec.name)
            self._sticky |= RigFault.RANGE if rec.out_of_range else (
                RigFault.CRC if rec.e2e.status.name in ("WRONG_CRC", "WRONG_LENGTH") else RigFault.COUNTER)
        if rec.name == "ValveCommand":
            if rec.value is None:
                self.counts.commands_invalid += 1
                return True
            assert isinstance(rec.value, ValveCommand)
            self.counts.commands_valid += 1
            self._cmd, self._cmd_counter = rec.value, rec.e2e.counter
            self._last_valid_cmd = self._n if self.lockstep else now
            if not rec.value.enable and not self._timed_out:  # the explicit re-enable of a latched safe state
                if self._safe and self.counts.trips and self.counts.trips[-1][1] is None:
                    self.counts.trips[-1] = (self.counts.trips[-1][0], self._run_time())
                self._safe = False
                self._safe_bits = RigFault.NONE
                self._master_safe = False
            if self._origin is None:
                self._origin = self._n
            return True
        if isinstance(rec.value, RigSetpoint):
            self._speed_sp, self._motor = rec.value.shaft_speed, rec.value.motor_enable
        elif isinstance(rec.value, MasterHeartbeat):
            self._master_safe = rec.value.state == NodeState.SAFE
        return False

    def _request(self, request: ControlRequest) -> None:
        self._tx_step = max(0, self._run_step())
        if request.request in (Request.SYNC, Request.RESET):
            if request.request == Request.RESET:
                self.plant.stop()
                self._reset()
            self._send_status()
            self._send_feedback(request.counter, request.sequence)
        elif request.request == Request.CLEAR:
            self._active.clear()
            self._frozen.clear()
        elif request.fault is not None:
            self._activate(request.fault, max(0, self._run_step()))

    def _activate(self, spec: FaultSpec, start: int) -> None:
        end = None if not spec.duration else start + max(1, round(spec.duration * NS / self.step_ns))
        self._active.append(_Active(spec, start, end))

    # ------------------------------------------------------------------ one period
    def _period(self, now: int) -> None:
        """Lock-step and the own schedule: step the plant one period with the newest command, answer."""
        if self._update_faults(self._run_step()):
            return
        self._watch(now)
        self._step_plant(self.step_ns)
        k = self._n - 1
        if k % self._status_every == 0:
            self._send_status()
        if k % self._heartbeat_every == 0:
            self._send_heartbeat()
        self._answer()

    def _update_faults(self, n_run: int) -> bool:
        """Start the scheduled faults due by run step ``n_run``, end the expired ones; ``True``: died."""
        self._tx_step = n_run
        if not self._pending and not self._active and not self._frozen:
            return self._die
        if n_run >= 0:
            while self._pending and round(self._pending[0].time * NS / self.step_ns) <= n_run:
                self._activate(self._pending.pop(0), n_run)
        self._active = [a for a in self._active if a.end is None or n_run < a.end]
        if self._frozen and not any(a.spec.kind == FaultKind.COUNTER and a.start <= n_run for a in self._active):
            self._frozen.clear()
        if any(a.spec.kind == FaultKind.DIE and a.start <= n_run for a in self._active):
            self._die = True
        return self._die

    def _watch(self, now: int) -> None:
        """The command watchdog (no valid command for longer than ``watchdog``) and the timeouts of
        :data:`TIMED_MESSAGES` (no valid frame for :data:`TIMEOUT_CYCLES` cycle times, or ``watchdog`` if
        longer, since the last one or, if none came, since the start or reset, on the clock their frames were received
        on: simulated in lock-step) -> SAFE, latched
        until a valid Enable-0 command while none is timed out."""
        if self._cmd is not None and not self._safe:
            elapsed = (self._n - self._last_valid_cmd) * self.step_ns if self.lockstep else now - self._last_valid_cmd
            if elapsed > self.watchdog_ns:
                self._trip(RigFault.WATCHDOG)
                self.counts.watchdog_trips += 1
                self.counts.trips.append((self._run_time(), None))
        timed_out = tuple(name for name, timeout in self._timeouts.items() if self._codec.timed_out(name, now, timeout))
        for name in timed_out:
            if name not in self._timed_out:
                self.counts.timeout_trips.append((self._run_time(), name))
                self._trip(RigFault.TIMEOUT)
        self._timed_out = timed_out

    def _trip(self, why: RigFault) -> None:
        """Go SAFE (latched) for ``why``, reported in every RigStatus while SAFE."""
        self._safe = True
        self._safe_bits |= why
        self._sticky |= why

    def _step_plant(self, h_ns: int) -> None:
        """Step the plant ``h_ns`` with the voltage and speed in force now; trace the step."""
        cmd = self._cmd
        drive = cmd is not None and cmd.enable and not self._safe and not self._master_safe
        u = cmd.voltage if drive and cmd is not None else self.safe_voltage
        h = h_ns / NS
        self._speed = self._speed_sp if self._motor else self._speed * max(0.0, 1.0 - h / 2.0)
        self.plant.set_inputs((u, self._speed))
        self.plant.do_step(self._plant_ns, h_ns)
        self._plant_ns += h_ns
        self._outputs = out = self.plant.get_outputs().tolist()
        torque = out[2]
        self._temperature += h * (abs(torque * self._speed) / DISC_HEAT_CAPACITY
                                  - (self._temperature - AMBIENT) / DISC_COOLING_TIME)
        self._n = self._plant_ns // self.step_ns
        self.counts.steps += 1
        tr = self.trace
        tr.n.append(self._run_step())
        tr.u_applied.append(u)
        tr.safe.append(not drive)
        tr.p_c.append(out[0])
        tr.p_o.append(out[1])
        tr.t.append(self._plant_ns / NS)

    def _advance(self, now: int) -> bool:
        """Answering on arrival: step the plant to ``now`` (whole :data:`EVENT_TICK_NS`) with what
        was in force, then faults and watchdog at ``now``; ``True``: died."""
        h_ns = (now - self._t0) // EVENT_TICK_NS * EVENT_TICK_NS - self._plant_ns
        if h_ns > 0:
            self._step_plant(h_ns)
        if self._update_faults(self._run_step()):
            return True
        self._watch(now)
        return False

    def _answer(self) -> None:
        """RigFeedback now, echoing the command in force (nothing valid yet: 0, 0)."""
        cmd = self._cmd
        counter, sequence = (self._cmd_counter, cmd.sequence) if cmd is not None else (0, 0)
        self._send_feedback(counter, sequence)

    def _send_heartbeat(self) -> None:
        self._emit("RigHeartbeat", self._codec.encode(RigHeartbeat(self.state, self._uptime())))

    def _uptime(self) -> float:
        return min(time.time() - self._started_wall, 4.0e8)

    def _run_time(self) -> float:
        """Run time now, s (0 at the first valid command)."""
        return max(0, self._run_step()) * self.step_ns / NS

    def _clock(self) -> int:
        """Now, ns: simulated in lock-step (periods stepped), monotonic in real time."""
        return self._n * self.step_ns if self.lockstep else self._now()

    def _noisy(self, name: str, value: float) -> float:
        if self._rng_noise is None:
            return value
        return value + float(self._rng_noise.normal(0.0, self.noise_std[name]))

    def _range_fault(self, message: str) -> bool:
        n = self._tx_step
        for a in self._active:
            if a.spec.kind == FaultKind.RANGE and a.covers(message, n) and self._rng_fault.random() < a.spec.fraction:
                self.counts.bump("out_of_range", message)
                return True
        return False

    def _send_feedback(self, counter: int, sequence: int) -> None:
        p_c, p_o = self._noisy("p_c", self._outputs[0]), self._noisy("p_o", self._outputs[1])
        if self._range_fault("RigFeedback"):
            p_c, p_o = RANGE_FAULT_VALUES["p_c"], RANGE_FAULT_VALUES["p_o"]
        fb = RigFeedback(_carry("RigFeedback", "CaliperPressure", p_c), _carry("RigFeedback", "OutletPressure", p_o),
                         counter, sequence)
        self._emit("RigFeedback", self._codec.encode(fb, check_range=False))

    def _send_status(self) -> None:
        speed = self._noisy("shaft_speed", self._speed)
        if self._range_fault("RigStatus"):
            speed = RANGE_FAULT_VALUES["shaft_speed"]
        bits = self._sticky | (self._safe_bits if self._safe else RigFault.NONE)
        status = RigStatus(_carry("RigStatus", "ShaftSpeed", speed),
                           _carry("RigStatus", "BrakeTorque", self._noisy("brake_torque", self._outputs[2])),
                           _carry("RigStatus", "DiscTemperature", self._noisy("disc_temperature", self._temperature)),
                           self.state, bits)
        self._sticky = RigFault.NONE
        self._emit("RigStatus", self._codec.encode(status, check_range=False))

    # ------------------------------------------------------------------ transmit, with faults
    def _emit(self, message: str, frame: can.Message) -> None:
        assert self._bus is not None
        if not self._active and not self._delayed:  # no fault acts and nothing is held
            self._last_counter[message] = frame.data[1] & COUNTER_MASK
            self._transmit(message, frame)
            return
        n = self._tx_step
        self._last_counter.setdefault(message, frame.data[1] & COUNTER_MASK)
        delay = 0.0
        for a in self._active:
            if not a.covers(message, n):
                continue
            kind = a.spec.kind
            if kind == FaultKind.SILENT:
                self.counts.bump("silenced", message)
                return
            if kind == FaultKind.DROP and self._rng_fault.random() < a.spec.fraction:
                self.counts.bump("dropped", message)
                return
            if kind == FaultKind.CRC and self._rng_fault.random() < a.spec.fraction:
                frame.data[0] ^= 0xFF
                self.counts.bump("corrupted", message)
            elif kind == FaultKind.COUNTER:
                frozen = self._frozen.setdefault(message, self._last_counter[message])
                frame.data[1] = (frame.data[1] & ~COUNTER_MASK & 0xFF) | frozen
                frame.data[0] = compute_crc(frame.data, frozen, self._codec.e2e_config(message))
                self.counts.bump("frozen", message)
            elif kind == FaultKind.DELAY and a.spec.value:
                delay = max(delay, a.spec.value)
        self._last_counter[message] = frame.data[1] & COUNTER_MASK
        if delay > 0 or self._delayed:
            # behind every held frame: a delay that ends must not let fresh frames overtake
            due = self._clock() + round(delay * NS)
            if self._delayed:
                due = max(due, max(entry[0] for entry in self._delayed))
            if delay > 0:
                self.counts.bump("delayed", message)
            self._delay_seq += 1
            heapq.heappush(self._delayed, (due, self._delay_seq, message, frame))
            return
        self._transmit(message, frame)

    def _transmit(self, message: str, frame: can.Message) -> None:
        assert self._bus is not None
        try:
            self._bus.send(frame)
        except (OSError, can.CanError):
            self.counts.bump("send_failed", message)
            return
        self.counts.bump("sent", message)

    def _release(self, now: int) -> None:
        while self._delayed and self._delayed[0][0] <= now:
            _, _, message, frame = heapq.heappop(self._delayed)
            self._transmit(message, frame)

    # ------------------------------------------------------------------ loops
    def run(self) -> str:
        """Run the loop in the calling thread until stopped, told to stop, or a ``die`` fault.

        Returns
        -------
        str
            ``"stopped"`` or ``"died"``.
        """
        self.open()
        try:
            if self.lockstep:
                self.ended = self._lockstep_loop()
            else:
                self.ended = self._event_loop() if self.answer == "command" else self._scheduled_loop()
        finally:
            self._close()
        return self.ended

    def _told_to_stop(self) -> bool:
        return self._stop.is_set() or (self.should_stop is not None and self.should_stop())

    def _lockstep_loop(self) -> str:
        assert self._bus is not None
        self._ready.set()
        last_check = time.monotonic()
        while True:
            now_wall = time.monotonic()
            if now_wall - last_check > 0.1:
                last_check = now_wall
                if self._told_to_stop():
                    return "stopped"
            try:
                msg = self._bus.recv(timeout=0.05)
            except (OSError, can.CanError):
                return "stopped"
            if msg is None:
                if self._stop.is_set():
                    return "stopped"
                continue
            if self._lockstep_frame(msg):
                return "died"

    def _lockstep_frame(self, msg: can.Message) -> bool:
        """Lock-step: take one frame; a ValveCommand closes its period. True: the rig died (a ``die`` fault)."""
        if not self._receive(msg, self._n * self.step_ns):
            return False
        sequence = self._cmd.sequence if self._cmd is not None else 0
        self._period(self._n * self.step_ns)
        self._release(self._clock())
        self._transmit(PERIOD_END_NAME, self._period_end.encode(sequence, dead=self._die))
        return self._die

    def _scheduled_loop(self) -> str:
        assert self._bus is not None
        timing: dict[str, Any] = {} if self._sleep is None else {"clock": self._now, "sleep": self._sleep, "busy_tail": 0.0}
        pacer = RealTimePacer(priority=self.priority, lock_memory=self.lock_memory, catch_up=True, lead=0.0, **timing)
        self._pacer = pacer
        pacer.start(self.step_ns)
        self._ready.set()
        k = 0
        try:
            while True:
                missed = pacer.stats.missed_periods
                pacer.wait(k)
                if pacer.stats.missed_periods > missed:
                    self.counts.stalls += 1
                k += 1
                if k % 100 == 0 and self._told_to_stop():
                    return "stopped"
                now = self._now()
                while True:
                    try:
                        msg = self._bus.recv(timeout=0.0)
                    except (OSError, can.CanError):
                        return "stopped"
                    if msg is None:
                        break
                    self._receive(msg, now)
                self._period(now)
                self._release(self._now())
                if self._die:
                    return "died"
        finally:
            pacer.stop()

    def _event_loop(self) -> str:
        """Real time, each command answered as it arrives; the bus is read until the next own deadline."""
        bus = self._bus
        assert bus is not None
        # for SCHED_FIFO, mlockall and the paused collector; its schedule is not used
        measures = RealTimePacer(priority=self.priority, lock_memory=self.lock_memory)
        self._pacer = measures
        measures.start(self.step_ns)
        now = self._now()
        self._t0 = now - self._plant_ns
        status_every, heartbeat_every = self._status_every * self.step_ns, self._heartbeat_every * self.step_ns
        status_at, heartbeat_at, check_at = now, now, now + STOP_CHECK_NS
        self._ready.set()
        try:
            while True:
                due = min(status_at, heartbeat_at, check_at, self._own_deadline())
                now = self._now()
                if now >= due:  # the own schedule
                    if now - due >= self.step_ns:
                        self.counts.stalls += 1
                    if self._advance(now):
                        return "died"
                    if now >= status_at:
                        self._send_status()
                        status_at = _next(status_at, status_every, now)
                    if now >= heartbeat_at:
                        self._send_heartbeat()
                        heartbeat_at = _next(heartbeat_at, heartbeat_every, now)
                    if now >= check_at:
                        check_at = _next(check_at, STOP_CHECK_NS, now)
                        if self._told_to_stop():
                            return self._finish(bus)
                    self._release(now)
                    continue
                try:
                    msg = bus.recv(timeout=(due - now) / NS)
                except (OSError, can.CanError):
                    return "stopped"
                if msg is None:
                    if self._stop.is_set():
                        return self._finish(bus)
                    continue
                if self._on_arrival(msg):
                    return "died"
        finally:
            measures.stop()

    def _on_arrival(self, msg: can.Message) -> bool:
        """One frame received: the plant stepped to now, the frame applied, a command answered; ``True``: died."""
        now = self._now()
        if self._advance(now):
            return True
        if self._receive(msg, now):
            self._answer()
        self._release(now)
        return False

    def _finish(self, bus: can.BusABC) -> str:
        """Told to stop: apply (and answer) what has already arrived, step the plant to now."""
        try:
            while (msg := bus.recv(timeout=0.0)) is not None:
                if self._on_arrival(msg):
                    return "died"
        except (OSError, can.CanError):
            return "stopped"
        return "died" if self._advance(self._now()) else "stopped"

    def _own_deadline(self) -> int:
        """Clock time of the next watchdog expiry, timeout of a :data:`TIMED_MESSAGES` message, held frame's
        release or scheduled fault (far off: none)."""
        due = 1 << 62
        if self._cmd is not None and not self._safe:
            due = self._last_valid_cmd + self.watchdog_ns + 1
        for name, timeout in self._timeouts.items():
            if name not in self._timed_out and (at := self._codec.timeout_due(name, timeout)) is not None:
                due = min(due, at)
        if self._delayed:
            due = min(due, self._delayed[0][0])
        if self._pending and self._origin is not None:
            n = self._origin + round(self._pending[0].time * NS / self.step_ns)
            due = min(due, self._t0 + n * self.step_ns)
        return due

    def pacer_summary(self) -> dict[str, float | int]:
        """Lateness statistics of the real-time loop (empty in lock-step)."""
        return dict(self._pacer.summary()) if self._pacer is not None else {}


def _next(at: int, every: int, now: int) -> int:
    """The first time of the schedule ``at + j * every`` after ``now`` (missed ones are skipped)."""
    return at + ((now - at) // every + 1) * every


def _carry(message: str, signal: str, value: float) -> float:
    """``value`` clipped to what the signal's bits carry (a sensor saturates; NaN -> 0)."""
    if not math.isfinite(value):
        value = 0.0
    lo, hi = _carrier(message, signal)
    return min(max(value, lo), hi)


_CARRIER: dict[tuple[str, str], tuple[float, float]] = {}


def _carrier(message: str, signal: str) -> tuple[float, float]:
    key = (message, signal)
    if key not in _CARRIER:
        s = load_database().get_message_by_name(message).get_signal_by_name(signal)
        lo, hi = (float(scaled(s, r)) for r in raw_limits(s))
        _CARRIER[key] = (lo, hi)
    return _CARRIER[key]
