"""Real-time pacing of the co-simulation loop against an absolute monotonic clock.

:class:`RealTimePacer` implements the master's ``Pacer`` protocol
(``start(step_ns)``, ``wait(k)``, ``stop()``). Step k may start at
``t0 + (k + skipped) * step``:

* the pacer sleeps with ``clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`` (through
  ctypes, so the GIL is released and the wake-up time does not drift with the time the
  call takes) until ``busy_tail`` before the deadline, then spins on the same clock for
  the rest; it never spins a whole period;
* a step that is called after its deadline is an *overrun*; one called a whole period
  or more late has *missed periods*. Missed periods are skipped (the schedule moves on,
  the loop does not burst to catch up) unless ``catch_up`` is set;
* ``SCHED_FIFO`` and ``mlockall`` are requested where permitted, with a clean fallback;
  :attr:`RealTimePacer.notes` says what applied. ``stop`` restores the scheduling policy
  and unlocks memory;
* the garbage collector is frozen and disabled from ``start`` to ``stop``
  (:data:`COLLECTOR`); ``prepare`` collects before the run.

The lateness of every wake-up (the time past its deadline at which ``wait`` returned)
is recorded; :meth:`RealTimePacer.statistics` gives its distribution.

:class:`OverrunPolicy` says what to do about overruns and stale feedback: count them,
or abort the run with a :class:`DeadlineError` / :class:`FeedbackAgeError`; the master
then stops every slot (the rig slot commands the safe valve voltage) and raises
``RunAborted`` with the partial result.
"""

from __future__ import annotations

import array
import ctypes
import ctypes.util
import gc
import math
import os
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from smartbrake.errors import DeadlineError, InputError

CLOCK_MONOTONIC = 1
TIMER_ABSTIME = 1
EINTR = 4
_MCL_CURRENT, _MCL_FUTURE = 1, 2
NS = 1_000_000_000


#: Default data-age bound: this many periods, and never less than the rig's watchdog.
DEFAULT_AGE_PERIODS = 10
#: Default loop-delay bound, periods.
DEFAULT_DELAY_PERIODS = 5
#: Default number of failed sends in a row that abort the run.
DEFAULT_SEND_ERRORS = 3


@dataclass(frozen=True)
class OverrunPolicy:
    """What a HIL run does about late steps, stale feedback and a failing bus.

    The feedback bounds are never off: an unset one takes its default from the period
    and the rig's watchdog (:meth:`bounds`). Each applies in real time and in lock-step
    alike (lock-step counts simulated time).

    Attributes
    ----------
    max_consecutive_overruns
        Abort after this many overruns in a row (``None``: only count them).
    max_feedback_age
        Abort when the data in use is older than this, in s: now minus the send time of
        the command its RigFeedback echoes (``None``: :data:`DEFAULT_AGE_PERIODS`
        periods, at least the rig's watchdog).
    max_loop_delay
        A RigFeedback received later than this after the command it echoes is a late
        frame: not used, and the run aborts, in s (``None``:
        :data:`DEFAULT_DELAY_PERIODS` periods).
    max_send_errors
        Abort after this many failed sends in a row.
    """

    max_consecutive_overruns: int | None = None
    max_feedback_age: float | None = None
    max_loop_delay: float | None = None
    max_send_errors: int = DEFAULT_SEND_ERRORS

    def __post_init__(self) -> None:
        if self.max_consecutive_overruns is not None and self.max_consecutive_overruns < 1:
            raise InputError(f"max_consecutive_overruns must be >= 1, got {self.max_consecutive_overruns}")
        if self.max_send_errors < 1:
            raise InputError(f"max_send_errors must be >= 1, got {self.max_send_errors}")
        for name in ("max_feedback_age", "max_loop_delay"):
            v = getattr(self, name)
            if v is not None and not (v > 0 and math.isfinite(v)):
                raise InputError(f"{name} must be a finite number > 0 s, got {v}")

    def bounds(self, step: float, watchdog: float) -> tuple[float, float]:
        """``(max_feedback_age, max_loop_delay)`` in s for period ``step`` and rig watchdog ``watchdog`` (s)."""
        age = self.max_feedback_age if self.max_feedback_age is not None else max(DEFAULT_AGE_PERIODS * step, watchdog)
        delay = self.max_loop_delay if self.max_loop_delay is not None else DEFAULT_DELAY_PERIODS * step
        return age, delay


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


def _libc() -> ctypes.CDLL:
    return ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)


_LIBC = _libc()
_clock_nanosleep = _LIBC.clock_nanosleep
_clock_nanosleep.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(_Timespec), ctypes.c_void_p]
_clock_nanosleep.restype = ctypes.c_int


def sleep_until(deadline_ns: int) -> None:
    """Sleep until CLOCK_MONOTONIC reads ``deadline_ns`` (absolute; retried on EINTR).

    ``time.monotonic_ns()`` reads the same clock on Linux.
    """
    ts = _Timespec(deadline_ns // NS, deadline_ns % NS)
    while True:
        err = _clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, ctypes.byref(ts), None)
        if err != EINTR:
            return


class Samples:
    """Per-period samples in preallocated fixed-size chunks: appending never copies what is stored.

    ``array.array.append`` reallocates as it grows, and a reallocation copies the whole
    series (megabytes, inside one period, on a long run); here a full chunk is kept and a
    new one of :data:`CHUNK` samples is allocated, zero-filled at once (with ``mlockall``
    its pages are locked as it is made). ``np.asarray(samples)`` gives the values.

    Parameters
    ----------
    typecode
        ``array`` type code: ``"d"`` (float) or ``"q"`` (int64).
    """

    #: Samples per chunk (64 KiB of float64).
    CHUNK = 8192

    def __init__(self, typecode: str = "d") -> None:
        self.typecode = typecode
        self.clear()

    def clear(self) -> None:
        """Forget every sample; keep one empty chunk."""
        self._full: list[array.array[Any]] = []
        self._chunk: array.array[Any] = array.array(self.typecode, bytes(self.CHUNK * array.array(self.typecode).itemsize))
        self._n = 0

    def append(self, value: float) -> None:
        """Store one sample."""
        n = self._n
        if n == self.CHUNK:
            self._full.append(self._chunk)
            self._chunk = array.array(self.typecode, bytes(self.CHUNK * self._chunk.itemsize))
            n = 0
        self._chunk[n] = value
        self._n = n + 1

    def __len__(self) -> int:
        return len(self._full) * self.CHUNK + self._n

    def __array__(self, dtype: np.dtype | None = None, copy: bool | None = None) -> np.ndarray:
        parts = [np.frombuffer(c, dtype=np.dtype(self.typecode)) for c in self._full]
        parts.append(np.frombuffer(self._chunk, dtype=np.dtype(self.typecode))[:self._n])
        out = np.concatenate(parts)
        return out if dtype is None else out.astype(dtype)

    def __iter__(self) -> Iterator[float]:
        return iter(np.asarray(self).tolist())


def percentiles(values: np.ndarray | array.array | Samples, prefix: str, scale: float = 1.0) -> dict[str, float]:
    """``{prefix}_p50``, ``_p99``, ``_max`` (and ``_mean``) of ``values`` times ``scale``; NaN if empty."""
    a = np.asarray(values, dtype=float) * scale
    a = a[np.isfinite(a)]
    if a.size == 0:
        return {f"{prefix}_{s}": float("nan") for s in ("p50", "p99", "max", "mean")}
    p50, p99 = np.percentile(a, [50, 99])
    return {f"{prefix}_p50": float(p50), f"{prefix}_p99": float(p99), f"{prefix}_max": float(a.max()),
            f"{prefix}_mean": float(a.mean())}


@dataclass
class PacerStatistics:
    """What one paced run measured.

    Attributes
    ----------
    wakeups
        Steps paced.
    overruns
        Steps whose ``wait`` was called after their deadline.
    missed_periods
        Whole periods skipped (or, with ``catch_up``, run late in a burst).
    max_consecutive_overruns
        Longest run of overruns in a row.
    lateness
        Per wake-up, ns past the deadline (negative: returned early, should not happen).
    notes
        What real-time measures applied (``SCHED_FIFO 10``, ``mlockall``) or why not.
    """

    wakeups: int = 0
    overruns: int = 0
    missed_periods: int = 0
    max_consecutive_overruns: int = 0
    lateness: Samples = field(default_factory=lambda: Samples("q"))
    notes: list[str] = field(default_factory=list)

    def summary(self) -> dict[str, float | int]:
        """Counts and lateness percentiles in s, flat."""
        out: dict[str, float | int] = {"wakeups": self.wakeups, "overruns": self.overruns,
                                       "missed_periods": self.missed_periods,
                                       "max_consecutive_overruns": self.max_consecutive_overruns}
        out.update(percentiles(self.lateness, "lateness", 1e-9))
        return out


class _CollectorPause:
    """The garbage collector paused while any paced loop of the process runs (nested: counted).

    The first :meth:`pause` freezes every object alive (``gc.freeze``: a later collection
    does not walk the set-up's objects) and disables the collector, so no collection
    stalls a period; the last :meth:`resume` unfreezes and restores the collector's
    previous state. Collect between runs (:meth:`RealTimePacer.prepare`), not at their
    end: a collection before the safe-state commands would delay them.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._depth = 0
        self._was_enabled = True

    def pause(self) -> None:
        with self._lock:
            if self._depth == 0:
                self._was_enabled = gc.isenabled()
                gc.disable()
                gc.freeze()
            self._depth += 1

    def resume(self) -> None:
        with self._lock:
            self._depth -= 1
            if self._depth == 0:
                gc.unfreeze()
                if self._was_enabled:
                    gc.enable()


#: The process's one collector pause (the master's pacer and an in-process emulator's share it).
COLLECTOR = _CollectorPause()


class RealTimePacer:
    """Paces the master's steps to the monotonic clock (the master's ``Pacer`` protocol).

    Parameters
    ----------
    policy
        Abort after too many consecutive overruns (the feedback limits of the policy are
        applied by the rig slot).
    priority
        ``SCHED_FIFO`` priority to request for the calling thread (``None``: leave the
        scheduling alone).
    lock_memory
        Request ``mlockall(MCL_CURRENT | MCL_FUTURE)``.
    busy_tail
        Spin this long (s) before each deadline instead of sleeping.
    catch_up
        Run missed periods late, back to back (default: skip them).
    lead
        Time (s) from :meth:`start` to the deadline of step 0.
    clock, sleep
        The monotonic clock (ns) and a sleep until a time on it (:func:`sleep_until`); a
        test's fake clock with a sleep that moves it (then ``busy_tail = 0``: a spin on a
        clock that only a sleep moves never ends).
    """

    def __init__(self, policy: OverrunPolicy | None = None, *, priority: int | None = 10, lock_memory: bool = True,
                 busy_tail: float = 100e-6, catch_up: bool = False, lead: float | None = None,
                 clock: Callable[[], int] = time.monotonic_ns, sleep: Callable[[int], None] = sleep_until) -> None:
        self.policy = policy or OverrunPolicy()
        self.priority = priority
        self.lock_memory = lock_memory
        self.busy_tail_ns = int(busy_tail * NS)
        self.catch_up = catch_up
        self.lead = lead
        self._now, self._sleep = clock, sleep
        self.stats = PacerStatistics()
        self.last_lateness_ns = 0
        self._t0 = 0
        self._step = 0
        self._skipped = 0
        self._consecutive = 0
        self._saved_policy: tuple[int, os.sched_param] | None = None
        self._locked = False
        self._persistent = False
        self._lock_note = ""
        self._running = False
        self._gc_paused = False

    @property
    def notes(self) -> list[str]:
        """What real-time measures applied, or why not."""
        return self.stats.notes

    def start(self, step_ns: int) -> None:
        """Apply the real-time measures and anchor the schedule (step 0 one period from now)."""
        if step_ns <= 0:
            raise InputError(f"pacer step must be positive, got {step_ns} ns")
        self.stop()
        self.stats = PacerStatistics()
        self._step = step_ns
        self._skipped = 0
        self._consecutive = 0
        self.last_lateness_ns = 0
        self._apply_realtime()
        self._running = True
        COLLECTOR.pause()
        self._gc_paused = True
        lead = step_ns if self.lead is None else int(self.lead * NS)
        self._t0 = self._now() + lead

    def prepare(self) -> None:
        """Collect garbage and lock memory now, ahead of the run (``mlockall`` of a large
        process takes tens of ms, and so can a full collection).

        The lock is then kept over runs until :meth:`release`; without ``prepare``,
        :meth:`start` locks and :meth:`stop` unlocks.
        """
        gc.collect()
        self._lock(persistent=True)

    def release(self) -> None:
        """Undo :meth:`prepare`: unlock memory."""
        self._persistent = False
        self._unlock()

    def _lock(self, persistent: bool = False) -> None:
        self._persistent = self._persistent or persistent
        if not self.lock_memory or self._locked:
            return
        if _LIBC.mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0:
            self._locked = True
            self._lock_note = "mlockall"
        else:
            self._lock_note = f"memory not locked (mlockall: {os.strerror(ctypes.get_errno())})"

    def _unlock(self) -> None:
        if self._locked:
            _LIBC.munlockall()
            self._locked = False

    def _apply_realtime(self) -> None:
        notes = self.stats.notes
        if self.priority is not None:
            try:
                self._saved_policy = (os.sched_getscheduler(0), os.sched_getparam(0))
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.priority))
                notes.append(f"SCHED_FIFO {self.priority}")
            except (OSError, AttributeError) as exc:
                self._saved_policy = None
                notes.append(f"SCHED_OTHER (SCHED_FIFO refused: {getattr(exc, 'strerror', None) or exc})")
        else:
            notes.append("SCHED_OTHER (not requested)")
        if self.lock_memory:
            self._lock()
            notes.append(self._lock_note)

    def deadline_ns(self, k: int) -> int:
        """CLOCK_MONOTONIC time at which step ``k`` is due."""
        return self._t0 + (k + self._skipped) * self._step

    def wait(self, k: int) -> None:
        """Return when step ``k`` may start; count an overrun if it is already late.

        Raises
        ------
        DeadlineError
            After ``policy.max_consecutive_overruns`` overruns in a row.
        """
        deadline = due = self.deadline_ns(k)
        now = self._now()
        stats = self.stats
        if now > deadline:
            stats.overruns += 1
            self._consecutive += 1
            stats.max_consecutive_overruns = max(stats.max_consecutive_overruns, self._consecutive)
            missed = (now - deadline) // self._step
            if missed:
                stats.missed_periods += int(missed)
                if not self.catch_up:
                    self._skipped += int(missed)
                    deadline += int(missed) * self._step
            limit = self.policy.max_consecutive_overruns
            if limit is not None and self._consecutive >= limit:
                late = (now - due) * 1e-9  # past the step's own deadline, not the one the skip moved it to
                raise DeadlineError(f"{self._consecutive} consecutive overruns of the {self._step * 1e-6:g} ms period "
                                    f"at step {k} ({late * 1e3:.3f} ms late)", overruns=self._consecutive, step=k, late=late)
        else:
            self._consecutive = 0
            if deadline - now > self.busy_tail_ns:
                self._sleep(deadline - self.busy_tail_ns)
        while (now := self._now()) < deadline:
            pass
        late = now - deadline
        self.last_lateness_ns = late
        stats.lateness.append(late)
        stats.wakeups += 1

    def stop(self) -> None:
        """Restore the garbage collector and the scheduling policy, unlock memory. Safe to call twice."""
        if self._gc_paused:
            self._gc_paused = False
            COLLECTOR.resume()
        if self._saved_policy is not None:
            policy, param = self._saved_policy
            self._saved_policy = None
            try:
                os.sched_setscheduler(0, policy, param)
            except OSError:
                pass
        if not self._persistent:
            self._unlock()
        self._running = False

    def statistics(self) -> PacerStatistics:
        """The measurements of the current (or last) run."""
        return self.stats

    def summary(self) -> Mapping[str, float | int]:
        """Flat counts and lateness percentiles in s."""
        return self.stats.summary()
