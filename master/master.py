"""The co-simulation master: slots stepped at a fixed communication step.

Data flow: external signals and slot outputs -> slot inputs -> step -> recorder.

- **Clock.** Time is an integer count of nanoseconds; t_k = start + k * step exactly.
- **Algorithm.** ``"gauss-seidel"`` (default) steps the slots in order, each reading the
  outputs that the slots before it produced for the same instant: the controller samples
  the plant at t_k and the plant then runs over [t_k, t_k+1] with that command (a
  zero-order hold, no extra delay). ``"jacobi"`` steps every slot on the outputs of the
  previous communication point, so a connected value arrives one step late: the
  semantics of libcosim's fixed-step algorithm and of fmpy.ssp.
- **Events** change slot parameters (:class:`Event`) or inject faults (:class:`FaultEvent`,
  into a slot with :attr:`~smartbrake.master.slot.Capability.FAULTS`) at given times,
  before the step that starts there.
- **Loops.** A run is prepared (signals, wiring, columns and units, events on the step
  grid), its slots are started, then it steps in the C loop (:mod:`.fast_loop`, when every
  slot has :attr:`~smartbrake.master.slot.Capability.FAST_LOOP` and nothing paces it) or
  in the Python loop; both compute the same values bit for bit. Any number of slots.
- **Pacing.** An optional pacer is called before every step (real-time HIL); without one
  the master runs as fast as it can.
- **Abort.** Any failure or Ctrl-C stops every slot (a rig slot commands the safe valve
  voltage in ``stop``), closes the recorder and raises :class:`RunAborted`, which carries
  the result recorded so far.
"""

from __future__ import annotations

import ctypes
import itertools
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Protocol

import numpy as np

from smartbrake.errors import InputError, RunAborted
from smartbrake.master import fast_loop
from smartbrake.master.recorder import Recorder, Result
from smartbrake.master.slot import Capability, Fault, ParameterValue, Slot

Algorithm = Literal["gauss-seidel", "jacobi"]
Signal = np.ndarray | Callable[[np.ndarray], np.ndarray]
Progress = Callable[[int, int], None]
NS = 1_000_000_000
#: The C loop's names of the FMI calls it reports failed (``SB_CALL_*`` in fast_loop.c).
_C_CALLS = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")


@dataclass(frozen=True)
class Event:
    """At ``time`` (s), call ``set_parameters(values)`` on the slot ``target``."""

    time: float
    target: str
    values: Mapping[str, ParameterValue]


@dataclass(frozen=True)
class FaultEvent:
    """At ``time`` (s), inject ``fault`` into the slot ``target`` (``None`` clears every fault).

    The slot must declare :attr:`~smartbrake.master.slot.Capability.FAULTS`; the run refuses
    the event before it starts otherwise.
    """

    time: float
    target: str
    fault: Fault | None


AnyEvent = Event | FaultEvent


class Pacer(Protocol):
    """Paces the loop: ``wait(k)`` returns when step k may start."""

    def start(self, step_ns: int) -> None: ...

    def wait(self, k: int) -> None: ...

    def stop(self) -> None: ...

    def summary(self) -> Mapping[str, float | int]:
        """Statistics of the run (lateness, overruns, missed periods), for the metadata."""
        ...


@dataclass
class _Wiring:
    slot: Slot
    # per source slot index: (destination input indices, source output indices)
    from_slots: list[tuple[int, np.ndarray, np.ndarray]] = field(default_factory=list)
    # (destination input index, external signal index)
    from_signals: list[tuple[int, int]] = field(default_factory=list)


@dataclass
class _Plan:
    """One run, worked out before any slot starts."""

    n: int
    start_ns: int
    time: np.ndarray  # s, n + 1 communication points
    values: np.ndarray  # external signals, one row per signal, n + 1 columns
    wiring: list[_Wiring]
    #: (step from which on it applies, event), in time order
    events: list[tuple[int, AnyEvent]]
    recorder: Recorder
    metadata: dict[str, object]
    #: progress every this many steps (about a hundred times per run)
    progress_every: int
    #: each slot's outputs at the newest communication point
    outputs: list[np.ndarray] = field(default_factory=list)
    #: each slot's output columns in the recorder, every row (views: a row is written in place)
    blocks: list[np.ndarray] = field(default_factory=list)


def to_ns(seconds: float) -> int:
    """Seconds to integer nanoseconds, rounded to the nearest nanosecond.

    Raises
    ------
    InputError
        ``seconds`` is not a finite number.
    """
    try:
        value = float(seconds)
    except (TypeError, ValueError):
        raise InputError(f"time {seconds!r} is not a number") from None
    if not math.isfinite(value):
        raise InputError(f"time {seconds!r} s is not finite")
    return int(round(value * NS))


class Master:
    """Steps slots at a fixed communication step and records every output.

    Parameters
    ----------
    slots
        The simulators, in Gauss-Seidel order (for the closed loop: controller, plant).
    step
        Communication step in s.
    algorithm
        ``"gauss-seidel"`` or ``"jacobi"``.
    """

    def __init__(self, slots: Sequence[Slot], step: float, algorithm: Algorithm = "gauss-seidel") -> None:
        if algorithm not in ("gauss-seidel", "jacobi"):
            raise InputError(f"unknown algorithm {algorithm!r}: use gauss-seidel or jacobi")
        self.step_ns = to_ns(step)
        if self.step_ns <= 0:
            raise InputError(f"communication step {step} s must be positive")
        for s in slots:
            if not isinstance(s, Slot):
                raise TypeError(f"{s!r} is not a smartbrake.master.slot.Slot")
        names = [s.name for s in slots]
        if len(set(names)) != len(names) or "input" in names or "time" in names:
            raise InputError(f"slot names must be unique and not 'input' or 'time': {names}")
        self.slots = list(slots)
        self.algorithm: Algorithm = algorithm
        self._connections: list[tuple[str, str, str, str]] = []
        self._feeds: list[tuple[str, str, str]] = []

    def _slot(self, name: str) -> Slot:
        for s in self.slots:
            if s.name == name:
                return s
        raise InputError(f"no slot {name!r} (have {', '.join(s.name for s in self.slots)})")

    @staticmethod
    def _split(ref: str) -> tuple[str, str]:
        slot, _, var = ref.partition(".")
        if not var:
            raise InputError(f"{ref!r} is not 'slot.variable'")
        return slot, var

    def connect(self, source: str, destination: str) -> None:
        """Connect an output to an input: ``connect("plant.p_c", "controller.p_c")``."""
        s_slot, s_var = self._split(source)
        d_slot, d_var = self._split(destination)
        if s_var not in self._slot(s_slot).output_names:
            raise InputError(f"{source}: {s_slot} has no output {s_var!r}")
        if d_var not in self._slot(d_slot).input_names:
            raise InputError(f"{destination}: {d_slot} has no input {d_var!r}")
        self._connections.append((s_slot, s_var, d_slot, d_var))

    def feed(self, signal: str, destination: str) -> None:
        """Drive an input with an external signal given to :meth:`run`: ``feed("p_ref", "controller.p_ref")``."""
        d_slot, d_var = self._split(destination)
        if d_var not in self._slot(d_slot).input_names:
            raise InputError(f"{destination}: {d_slot} has no input {d_var!r}")
        self._feeds.append((signal, d_slot, d_var))

    def _wiring(self, signal_names: Sequence[str]) -> list[_Wiring]:
        index = {s.name: i for i, s in enumerate(self.slots)}
        wiring = [_Wiring(s) for s in self.slots]
        driven: dict[tuple[str, str], str] = {}
        for s_slot, s_var, d_slot, d_var in self._connections:
            if (d_slot, d_var) in driven:
                raise InputError(f"{d_slot}.{d_var} is driven twice ({driven[(d_slot, d_var)]} and {s_slot}.{s_var})")
            driven[(d_slot, d_var)] = f"{s_slot}.{s_var}"
        for signal, d_slot, d_var in self._feeds:
            if (d_slot, d_var) in driven:
                raise InputError(f"{d_slot}.{d_var} is driven twice ({driven[(d_slot, d_var)]} and signal {signal})")
            driven[(d_slot, d_var)] = signal
        for w in wiring:
            groups: dict[int, tuple[list[int], list[int]]] = {}
            for s_slot, s_var, d_slot, d_var in self._connections:
                if d_slot == w.slot.name:
                    src = self.slots[index[s_slot]]
                    g = groups.setdefault(index[s_slot], ([], []))
                    g[0].append(w.slot.input_names.index(d_var))
                    g[1].append(src.output_names.index(s_var))
            w.from_slots = [(i, np.array(d), np.array(s)) for i, (d, s) in groups.items()]
            for signal, d_slot, d_var in self._feeds:
                if d_slot == w.slot.name:
                    if signal not in signal_names:
                        raise InputError(f"signal {signal!r} for {d_slot}.{d_var} was not given")
                    w.from_signals.append((w.slot.input_names.index(d_var), list(signal_names).index(signal)))
        return wiring

    def run(self, duration: float, signals: Mapping[str, Signal] | None = None,
            parameters: Mapping[str, Mapping[str, ParameterValue]] | None = None,
            events: Sequence[AnyEvent] = (), *, start: float = 0.0, stream: Path | None = None,
            pacer: Pacer | None = None, progress: Progress | None = None) -> Result:
        """Run from ``start`` for ``duration`` seconds.

        Parameters
        ----------
        duration
            Must be a whole number of communication steps.
        signals
            External signals by name: arrays of one value per communication point
            (``n_steps + 1``), or vectorized functions of the time array in s.
        parameters
            Start values per slot name, applied during initialization.
        events
            Timed parameter changes and fault injections.
        stream
            Also write the rows to this CSV file as the run goes.
        pacer
            Real-time pacing (HIL); None runs as fast as possible.
        progress
            Called as ``progress(k, n)`` about a hundred times per run, and at its end.

        Returns
        -------
        Result
            Columns ``time``, ``input.<signal>``, ``<slot>.<output>``, each with its unit.

        Raises
        ------
        InputError
            Bad arguments, found before any slot starts.
        RunAborted
            On any failure or interrupt once the slots start, with the rows recorded so far.
        """
        parameters = dict(parameters or {})
        plan = self._prepare(duration, start, dict(signals or {}), parameters, events, stream)
        try:
            self._start_slots(plan, parameters)
            if pacer is not None:
                pacer.start(self.step_ns)
            lib = self._c_loop_library(pacer)
            if lib is not None:
                self._c_loop(lib, plan, progress)
            else:
                self._python_loop(plan, pacer, progress)
            if pacer is not None:
                pacer.stop()
                plan.metadata["timing"] = dict(pacer.summary())
            for s in reversed(self.slots):
                s.stop()
        except BaseException as exc:
            raise self._abort(plan, exc, pacer) from exc
        plan.recorder.close()
        return plan.recorder.result(plan.metadata)

    # ------------------------------------------------------------------ preparing
    def _prepare(self, duration: float, start: float, signals: Mapping[str, Signal],
                 parameters: Mapping[str, Mapping[str, ParameterValue]], events: Sequence[AnyEvent],
                 stream: Path | None) -> _Plan:
        """Check every argument and lay out the run; starts nothing."""
        duration_ns, start_ns = to_ns(duration), to_ns(start)
        if duration_ns <= 0 or duration_ns % self.step_ns:
            raise InputError(f"duration {duration} s is not a positive whole number of {self.step_ns * 1e-9:g} s steps")
        n = duration_ns // self.step_ns
        time = (start_ns + self.step_ns * np.arange(n + 1, dtype=np.int64)) * 1e-9
        names = list(signals)
        values = np.empty((len(names), n + 1))
        for i, name in enumerate(names):
            sig = signals[name]
            arr = np.asarray(sig(time) if callable(sig) else sig, dtype=float)
            if arr.shape != (n + 1,):
                raise InputError(f"signal {name!r} has {arr.shape} values, expected {n + 1}")
            if not np.all(np.isfinite(arr)):
                raise InputError(f"signal {name!r} has values that are not finite")
            values[i] = arr
        for target in parameters:
            self._slot(target)
        on_grid: list[tuple[int, AnyEvent]] = []
        for e in sorted(events, key=lambda e: e.time):
            slot = self._slot(e.target)
            if isinstance(e, FaultEvent) and Capability.FAULTS not in slot.capabilities:
                raise InputError(f"fault event at {e.time:g} s: the {e.target} slot ({type(slot).__name__}) "
                                 "cannot inject faults")
            # the first step that starts at or after the event
            on_grid.append((max(0, -(-(to_ns(e.time) - start_ns) // self.step_ns)), e))
        wiring = self._wiring(names)
        columns, units = self._columns(names)
        metadata: dict[str, object] = {"algorithm": self.algorithm, "step": self.step_ns * 1e-9,
                                       "start": start_ns * 1e-9, "duration": duration_ns * 1e-9}
        # a streamed file is flushed every 100 ms of run time (a killed run loses no more)
        recorder = Recorder(columns, units, n + 1, stream=stream, flush_every=max(1, int(0.1 * NS // self.step_ns)))
        # time and the external signals are known for every row before the run: written once here
        known = recorder.column_block(0, 1 + len(names))
        known[:, 0] = time
        known[:, 1:] = values.T
        return _Plan(n, start_ns, time, values, wiring, on_grid, recorder, metadata, max(1, n // 100))

    def _columns(self, signal_names: Sequence[str]) -> tuple[list[str], dict[str, str]]:
        """The result's columns and their units: a signal has the unit of the inputs it drives."""
        columns = ["time", *(f"input.{s}" for s in signal_names)]
        units = {"time": "s"}
        driven: dict[str, tuple[str, str]] = {}
        for signal, d_slot, d_var in self._feeds:
            unit = self._slot(d_slot).input_units[d_var]
            if signal in driven and driven[signal][1] != unit:
                raise InputError(f"signal {signal!r} drives {driven[signal][0]} [{driven[signal][1]}] "
                                 f"and {d_slot}.{d_var} [{unit}]: one signal has one unit")
            driven.setdefault(signal, (f"{d_slot}.{d_var}", unit))
        for signal in signal_names:
            units[f"input.{signal}"] = driven[signal][1] if signal in driven else ""
        for s in self.slots:
            for o in s.output_names:
                columns.append(f"{s.name}.{o}")
                units[f"{s.name}.{o}"] = s.output_units[o]
        return columns, units

    def _start_slots(self, plan: _Plan, parameters: Mapping[str, Mapping[str, ParameterValue]]) -> None:
        """Start every slot (connected inputs begin at their start values) and record row 0."""
        for s in self.slots:
            s.start(plan.start_ns, self.step_ns, parameters.get(s.name, {}))
        plan.outputs = [np.array(s.get_outputs(), dtype=float) for s in self.slots]
        pos = 1 + len(plan.values)
        for out in plan.outputs:
            plan.blocks.append(plan.recorder.column_block(pos, pos + len(out)))
            pos += len(out)
        self._record(plan, 0)

    @staticmethod
    def _record(plan: _Plan, k: int) -> None:
        """Row ``k`` (time and signals are already there): each slot's outputs, in place."""
        for block, out in zip(plan.blocks, plan.outputs, strict=True):
            block[k] = out
        plan.recorder.commit(1)

    def _apply_events(self, plan: _Plan, ev: int, k: int) -> int:
        """Apply the events due at the start of step ``k`` from index ``ev`` on; the next index."""
        while ev < len(plan.events) and plan.events[ev][0] <= k:
            event = plan.events[ev][1]
            slot = self._slot(event.target)
            slot.now_ns = plan.start_ns + k * self.step_ns
            try:
                if isinstance(event, FaultEvent):
                    slot.inject_fault(event.fault)
                else:
                    slot.set_parameters(event.values)
            finally:
                slot.now_ns = None  # the C loop steps on: it does not say when
            ev += 1
        return ev

    # ------------------------------------------------------------------ the Python loop
    def _python_loop(self, plan: _Plan, pacer: Pacer | None, progress: Progress | None) -> None:
        """Steps 0..n-1 in Python: any slot, paced or not."""
        outputs, wiring, values = plan.outputs, plan.wiring, plan.values
        inputs = [np.zeros(len(s.input_names)) for s in self.slots]

        def gather(i: int, w: _Wiring, k: int, source: list[np.ndarray]) -> np.ndarray:
            buf = inputs[i]
            for j, d, s in w.from_slots:
                buf[d] = source[j][s]
            for index, sig in w.from_signals:
                buf[index] = values[sig, k]
            return buf

        ev = 0
        jacobi = self.algorithm == "jacobi"
        previous = [np.empty(len(s.output_names)) for s in self.slots]  # Jacobi: the last point's outputs
        for k in range(plan.n):
            t_ns = plan.start_ns + k * self.step_ns
            ev = self._apply_events(plan, ev, k)
            if pacer is not None:
                pacer.wait(k)
            if jacobi:
                for held, out in zip(previous, outputs, strict=True):
                    held[:] = out
                for i, w in enumerate(wiring):
                    w.slot.set_inputs(gather(i, w, k, previous))
                    w.slot.do_step(t_ns, self.step_ns)
                for i, w in enumerate(wiring):
                    outputs[i] = w.slot.get_outputs()
            else:
                for i, w in enumerate(wiring):
                    w.slot.set_inputs(gather(i, w, k, outputs))
                    w.slot.do_step(t_ns, self.step_ns)
                    outputs[i] = w.slot.get_outputs()
            self._record(plan, k + 1)
            if progress is not None and ((k + 1) % plan.progress_every == 0 or k + 1 == plan.n):
                progress(k + 1, plan.n)

    # ------------------------------------------------------------------ the C loop
    def _c_loop_library(self, pacer: Pacer | None) -> ctypes.CDLL | None:
        """The C loop, where it applies: no pacer, every slot capable, and it compiled."""
        if pacer is not None or os.environ.get("SMARTBRAKE_PYTHON_LOOP"):
            return None
        if not all(Capability.FAST_LOOP in s.capabilities for s in self.slots):
            return None
        return fast_loop.library()

    def _c_links(self, wiring: list[_Wiring]) -> tuple[ctypes.Array[fast_loop.Link], int]:
        """Every connection as a C link, sorted by destination slot (the order fast_loop.c needs)."""
        links = []
        for i, w in enumerate(wiring):
            for j, d, s in w.from_slots:
                links += [fast_loop.Link(0, j, int(si), i, int(di)) for di, si in zip(d, s)]
            links += [fast_loop.Link(1, 0, sig, i, d) for d, sig in w.from_signals]
        return (fast_loop.Link * max(1, len(links)))(*links), len(links)

    def _c_loop(self, lib: ctypes.CDLL, plan: _Plan, progress: Progress | None) -> None:
        """Steps 0..n-1 in the C loop: one call, split only at events.

        Progress and a streamed recording are a callback every N steps inside the loop; an
        exception in it (an interrupt) stops the loop and is raised here.
        """
        n, recorder = plan.n, plan.recorder
        slots = (fast_loop.LoopSlot * len(self.slots))(*(s.loop_slot() for s in self.slots))
        links, n_links = self._c_links(plan.wiring)
        signals = np.ascontiguousarray(plan.values)
        every_progress = plan.progress_every if progress is not None else 0
        every = math.gcd(every_progress, recorder.flush_every or 0)
        raised: list[BaseException] = []

        def on_progress(done: int) -> int:
            try:
                recorder.commit(done + 1 - recorder.rows)
                if progress is not None and done % every_progress == 0:
                    progress(done, n)
            except BaseException as exc:  # a ctypes callback cannot raise: hand it over to the loop
                raised.append(exc)
                return 1
            return 0

        callback = fast_loop.PROGRESS(on_progress) if every else fast_loop.PROGRESS()
        failed_slot, failed_call, failed_k = ctypes.c_int(), ctypes.c_int(), ctypes.c_long()
        cuts = sorted({0, n, *(k for k, _ in plan.events if k < n)})
        ev = 0
        for a, b in itertools.pairwise(cuts):
            ev = self._apply_events(plan, ev, a)
            block = recorder.reserve(b - a)
            status = lib.sb_run(slots, len(self.slots), links, n_links, int(self.algorithm == "jacobi"),
                                signals.ctypes.data, signals.shape[0], signals.shape[1], plan.start_ns, self.step_ns,
                                a, b, block.ctypes.data, block.shape[1], callback, every,
                                ctypes.byref(failed_slot), ctypes.byref(failed_call), ctypes.byref(failed_k))
            if status:
                k = int(failed_k.value)
                if raised:  # step k and its row are done
                    recorder.commit(max(0, k + 2 - recorder.rows))
                    raise raised[0]
                recorder.commit(k + 1 - recorder.rows)  # rows 0..k: step k failed
                slot = self.slots[failed_slot.value]
                raise slot.loop_failure(_C_CALLS[failed_call.value], plan.start_ns + k * self.step_ns, status)
            recorder.commit(b + 1 - recorder.rows)
        if progress is not None and n % every_progress:
            progress(n, n)

    # ------------------------------------------------------------------ the abort path
    def _abort(self, plan: _Plan, exc: BaseException, pacer: Pacer | None) -> RunAborted:
        """Stop every slot (a rig slot commands its safe state) and the pacer, keep the rows."""
        problems = []
        for s in reversed(self.slots):
            try:
                s.stop()
            except Exception as stop_exc:  # keep stopping the others; say what went wrong
                problems.append(f"stopping {s.name} failed too: {stop_exc}")
        if pacer is not None:
            pacer.stop()
            plan.metadata["timing"] = dict(pacer.summary())
        recorder = plan.recorder
        recorder.close()
        # the step that failed starts at the last recorded row
        t_fail = (plan.start_ns + max(recorder.rows - 1, 0) * self.step_ns) * 1e-9
        plan.metadata["aborted"] = f"at t = {t_fail:.6f} s: {exc}"
        reason = "interrupted" if isinstance(exc, KeyboardInterrupt) else str(exc)
        aborted = RunAborted(f"run aborted at t = {t_fail:.6f} s: {reason}", recorder.result(plan.metadata),
                             time=t_fail, reason=reason)
        for problem in problems:
            aborted.add_note(problem)
        return aborted
