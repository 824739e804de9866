"""The paced loop's garbage-collector pause and its per-period sample buffers.

The collector is frozen and disabled from the pacer's start to its stop, nested pacers
(the master's and an in-process emulator's) share one pause, and every exit restores
the collector's previous state, an aborted run included. Nothing here depends on timing.
"""

from __future__ import annotations

import gc
from collections.abc import Iterator, Mapping, Sequence

import numpy as np
import pytest

from smartbrake.errors import BusError, RunAborted
from smartbrake.hil.realtime import RealTimePacer, Samples
from smartbrake.master.master import Master
from smartbrake.master.slot import ParameterValue, Slot

STEP_NS = 1_000_000


def pacer() -> RealTimePacer:
    return RealTimePacer(priority=None, lock_memory=False)


@pytest.fixture(autouse=True)
def collector_restored() -> Iterator[None]:
    """Each test starts with the collector on and nothing frozen, and leaves it so."""
    gc.enable()
    gc.unfreeze()
    yield
    assert gc.isenabled() and gc.get_freeze_count() == 0
    gc.enable()


def test_start_freezes_and_disables_stop_restores() -> None:
    p = pacer()
    p.start(STEP_NS)
    assert not gc.isenabled() and gc.get_freeze_count() > 0
    p.stop()
    assert gc.isenabled() and gc.get_freeze_count() == 0
    p.stop()  # a second stop does not resume someone else's pause
    assert gc.isenabled()


def test_nested_pacers_share_one_pause() -> None:
    emulator, master = pacer(), pacer()
    emulator.start(STEP_NS)
    master.start(STEP_NS)
    master.stop()
    assert not gc.isenabled(), "the emulator's loop still runs"
    master.start(STEP_NS)  # a second run in the same session
    emulator.stop()
    assert not gc.isenabled(), "the master's loop still runs"
    master.stop()
    assert gc.isenabled() and gc.get_freeze_count() == 0


def test_a_collector_that_was_off_stays_off() -> None:
    gc.disable()
    p = pacer()
    p.start(STEP_NS)
    p.stop()
    assert not gc.isenabled()
    gc.enable()


class FailsAtStep(Slot):
    """Raises in step ``fail_at`` (a broken bus), like a rig slot that aborts."""

    def __init__(self, fail_at: int) -> None:
        super().__init__("plant", ("x",), ("y",), {"x": "V"}, {"y": "Pa"})
        self.fail_at = fail_at
        self.steps = 0
        self.collector_on_in_run: list[bool] = []
        self.y = np.zeros(1)

    def _start(self, start_ns: int, step_ns: int, parameters: Mapping[str, ParameterValue]) -> None:
        pass

    def _stop(self) -> None:
        pass

    def set_inputs(self, values: Sequence[float] | np.ndarray) -> None:
        self.y[0] = values[0]

    def do_step(self, t_ns: int, step_ns: int) -> None:
        self.collector_on_in_run.append(gc.isenabled())
        self.steps += 1
        if self.steps == self.fail_at:
            raise BusError("bus gone")

    def get_outputs(self) -> np.ndarray:
        return self.y


@pytest.mark.parametrize("fail_at", [3, 0])
def test_a_run_restores_the_collector_on_every_exit(fail_at: int) -> None:
    """Paced in the loop, restored after a normal end and after an abort (RunAborted)."""
    slot = FailsAtStep(fail_at)
    master = Master([slot], STEP_NS * 1e-9)
    signals = {"x": np.zeros(6)}
    if fail_at:
        with pytest.raises(RunAborted, match="bus gone"):
            master.run(5 * STEP_NS * 1e-9, signals, pacer=pacer())
    else:
        master.run(5 * STEP_NS * 1e-9, signals, pacer=pacer())
    assert slot.steps == (fail_at or 5)
    assert slot.collector_on_in_run == [False] * slot.steps
    assert gc.isenabled() and gc.get_freeze_count() == 0


def test_samples_keep_every_value_across_chunks() -> None:
    s = Samples()
    values = np.random.default_rng(1).normal(size=2 * Samples.CHUNK + 17)
    for v in values:
        s.append(float(v))
    assert len(s) == values.size
    np.testing.assert_array_equal(np.asarray(s), values)
    assert list(s)[-3:] == values[-3:].tolist()
    ints = Samples("q")
    for v in range(Samples.CHUNK + 1):
        ints.append(-v)
    assert np.asarray(ints, dtype=float)[-1] == -Samples.CHUNK and np.asarray(ints).dtype == np.int64
    s.clear()
    assert len(s) == 0 and np.asarray(s).size == 0
