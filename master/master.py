"""The co-simulation master: slots stepped at a fixed communication step.

Data flow: external signals and slot outputs -> slot inputs -> step -> recorder.

- **Clock.** Time is an integer count of nanoseconds; t_k = start + k * step exactly.
- **Algorithm.** ``"gauss-seidel"`` (default) steps the slots in order, each reading the
  outputs that the slots before it produced for the same instant: the controller samples
  the plant at t_k and the plant then runs over [t_k, t_k+1] with that command (a
  zero-order hold, no extra delay). ``"jacobi"`` steps every slot on the outputs of the
  previous communication point, so a connected value arrives one step late: the
  semantics of libcosim's fixed-step algorithm and of fmpy.ssp.
- **Events** change slot parameters (or inject rig faults) at given times, before the
  step that starts there.
- **Pacing.** An optional pacer is called before every step (real-time HIL); without one
  the master runs as fast as it can.
- **Abort.** Any failure or Ctrl-C stops every slot (a rig slot commands the safe valve
  voltage in ``stop``), closes the recorder and raises :class:`RunAborted`, which carries
  the result recorded so far.
"""

from __future__ import annotations

import ctypes
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Protocol

import numpy as np

from smartbrake.errors import InputError, SmartbrakeError
from smartbrake.master import fast_loop
from smartbrake.master.recorder import Recorder, Result
from smartbrake.master.slot import EventValue, ParameterValue, Slot

Algorithm = Literal["gauss-seidel", "jacobi"]
Signal = np.ndarray | Callable[[np.ndarray], np.ndarray]
NS = 1_000_000_000


class RunAborted(SmartbrakeError):
    """A run that stopped early; ``result`` holds every row recorded before it stopped."""

    def __init__(self, message: str, result: Result) -> None:
        super().__init__(message)
        self.result = result


@dataclass(frozen=True)
class Event:
    """At ``time`` (s), call ``set_parameters(values)`` on the slot ``target``."""

    time: float
    target: str
    values: Mapping[str, EventValue]


class Pacer(Protocol):
    """Paces the loop: ``wait(k)`` returns when step k may start."""

    def start(self, step_ns: int) -> None: ...

    def wait(self, k: int) -> None: ...

    def stop(self) -> None: ...


@dataclass
class _Wiring:
    slot: Slot
    # per source slot index: (destination input indices, source output indices)
    from_slots: list[tuple[int, np.ndarray, np.ndarray]] = field(default_factory=list)
    # (destination input index, external signal index)
    from_signals: list[tuple[int, int]] = field(default_factory=list)


def _timing(pacer: Pacer) -> dict[str, object]:
    """The pacer's statistics (lateness, overruns, missed periods), where it keeps them."""
    summary = getattr(pacer, "summary", None)
    return dict(summary()) if callable(summary) else {}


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
            events: Sequence[Event] = (), *, start: float = 0.0, stream: Path | None = None,
            pacer: Pacer | None = None, progress: Callable[[int, int], None] | None = None) -> Result:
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
            Timed parameter changes.
        stream
            Also write the rows to this CSV file as the run goes.
        pacer
            Real-time pacing (HIL); None runs as fast as possible.
        progress
            Called as ``progress(k, n)`` about a hundred times per run.

        Returns
        -------
        Result
            Columns ``time``, ``input.<signal>``, ``<slot>.<output>``.

        Raises
        ------
        RunAborted
            On any failure or interrupt, with the rows recorded so far.
        """
        signals = dict(signals or {})
        parameters = dict(parameters or {})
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
        for e in events:
            self._slot(e.target)
        wiring = self._wiring(names)
        pending = sorted(events, key=lambda e: e.time)
        event_ns = [to_ns(e.time) for e in pending]

        columns = ["time", *(f"input.{s}" for s in names)]
        units = {"time": "s"}
        for signal, d_slot, d_var in self._feeds:  # a signal has the unit of the input it drives
            units.setdefault(f"input.{signal}", getattr(self._slot(d_slot), "input_units", {}).get(d_var, ""))
        for s in self.slots:
            slot_units = getattr(s, "units", {})
            for o in s.output_names:
                columns.append(f"{s.name}.{o}")
                units[f"{s.name}.{o}"] = slot_units.get(o, "")
        recorder = Recorder(columns, units, n + 1, stream=stream)
        outputs = [np.zeros(len(s.output_names)) for s in self.slots]
        inputs = [np.zeros(len(s.input_names)) for s in self.slots]
        row = np.empty(len(columns))
        n_sig = len(names)
        metadata: dict[str, object] = {"algorithm": self.algorithm, "step": self.step_ns * 1e-9,
                                       "start": start_ns * 1e-9, "duration": duration_ns * 1e-9}

        def snapshot(k: int) -> None:
            row[0] = time[k]
            row[1:1 + n_sig] = values[:, k]
            pos = 1 + n_sig
            for out in outputs:
                row[pos:pos + len(out)] = out
                pos += len(out)
            recorder.record(row)

        def gather(i: int, w: _Wiring, k: int, source: list[np.ndarray]) -> np.ndarray:
            buf = inputs[i]
            for j, d, s in w.from_slots:
                buf[d] = source[j][s]
            for index, sig in w.from_signals:
                buf[index] = values[sig, k]
            return buf

        started: list[Slot] = []
        every = max(1, n // 100)
        k = 0
        try:
            for i, s in enumerate(self.slots):
                # initial inputs from the signals; connected inputs start at their start values
                s.start(start_ns, self.step_ns, parameters.get(s.name, {}))
                started.append(s)
            for i, s in enumerate(self.slots):
                outputs[i] = np.array(s.get_outputs(), dtype=float)
            snapshot(0)
            if pacer is not None:
                pacer.start(self.step_ns)
            ev = 0
            jacobi = self.algorithm == "jacobi"
            fast = None if pacer is not None or os.environ.get("SMARTBRAKE_PYTHON_LOOP") else fast_loop.library()
            if fast is not None and all(hasattr(s, "loop_slot") for s in self.slots):
                k = self._run_fast(fast, wiring, values, start_ns, n, recorder, pending, event_ns, progress)
                n = 0  # done: skip the Python loop
            for k in range(n):
                t_ns = start_ns + k * self.step_ns
                while ev < len(pending) and event_ns[ev] <= t_ns:
                    self._slot(pending[ev].target).set_parameters(pending[ev].values)
                    ev += 1
                if pacer is not None:
                    pacer.wait(k)
                if jacobi:
                    previous = [o.copy() for o in outputs]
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
                snapshot(k + 1)
                if progress is not None and (k + 1) % every == 0:
                    progress(k + 1, n)
        except BaseException as exc:
            for s in reversed(started):
                try:
                    s.stop()
                except Exception:  # noqa: BLE001 - keep stopping the others
                    pass
            if pacer is not None:
                pacer.stop()
                metadata["timing"] = _timing(pacer)
            recorder.close()
            # the step that failed starts at the last recorded row (the C loop does not update k)
            t_fail = (start_ns + max(recorder.rows - 1, 0) * self.step_ns) * 1e-9
            metadata["aborted"] = f"at t = {t_fail:.6f} s: {exc}"
            reason = "interrupted" if isinstance(exc, KeyboardInterrupt) else str(exc)
            raise RunAborted(f"run aborted at t = {t_fail:.6f} s: {reason}",
                             recorder.result(metadata)) from exc
        if pacer is not None:
            pacer.stop()
            metadata["timing"] = _timing(pacer)
        for s in reversed(started):
            s.stop()
        recorder.close()
        return recorder.result(metadata)

    def _run_fast(self, lib: ctypes.CDLL, wiring: list[_Wiring], values: np.ndarray, start_ns: int, n: int,
                  recorder: Recorder, pending: list[Event], event_ns: list[int],
                  progress: Callable[[int, int], None] | None) -> int:
        """Steps 0..n-1 in the C loop, in segments split at events and progress points."""
        slots = (fast_loop.LoopSlot * len(self.slots))(*(s.loop_slot() for s in self.slots))  # type: ignore[attr-defined]
        links = []
        for i, w in enumerate(wiring):
            for j, d, s in w.from_slots:
                links += [fast_loop.Link(0, j, int(si), i, int(di)) for di, si in zip(d, s)]
            links += [fast_loop.Link(1, 0, sig, i, d) for d, sig in w.from_signals]
        c_links = (fast_loop.Link * max(1, len(links)))(*links)
        signals = np.ascontiguousarray(values)
        matrix = recorder.matrix
        failed_slot, failed_call, failed_k = ctypes.c_int(), ctypes.c_int(), ctypes.c_long()
        step_of_event = [max(0, -(-(t - start_ns) // self.step_ns)) for t in event_ns]
        every = max(1, n // 100)
        cuts = sorted({0, n, *(k for k in step_of_event if k < n), *range(every, n, every)})
        ev = 0
        for a, b in zip(cuts[:-1], cuts[1:]):
            while ev < len(pending) and step_of_event[ev] <= a:
                self._slot(pending[ev].target).set_parameters(pending[ev].values)
                ev += 1
            status = lib.sb_run(slots, len(self.slots), c_links, len(links), int(self.algorithm == "jacobi"),
                                signals.ctypes.data, signals.shape[0], signals.shape[1], start_ns, self.step_ns,
                                a, b, matrix.ctypes.data, matrix.shape[1],
                                ctypes.byref(failed_slot), ctypes.byref(failed_call), ctypes.byref(failed_k))
            if status:
                recorder.rows = int(failed_k.value) + 1
                slot = self.slots[failed_slot.value]
                call = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")[failed_call.value]
                raise slot.describe_failure(call, start_ns + failed_k.value * self.step_ns, status)  # type: ignore[attr-defined]
            recorder.rows = b + 1
            recorder.flush()
            if progress is not None:
                progress(b, n)
        return n
