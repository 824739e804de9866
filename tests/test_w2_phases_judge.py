"""``benchmarks/w2_phases.py``'s judgement lines: a phase is above mode 1 where ``w2_cancellation.above_mode1`` finds
mode 2 above on the last ``JUDGED`` (3) 1-s windows. Truth: made-up p_c series, a 10-Hz sine whose amplitude is
constant over each whole second (its peak to peak there known: twice it), so the judge's answer is worked out by
hand from the windows' means and mode 1's spread; and one run of the benchmark, its last judged window against the
convergence rule's final ratio."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import w2_cancellation as bench
from w2_phases import JUDGED, SCENARIOS, PhaseRun, judged, phase_run

#: 6 s at 1 ms; the sine's zeros fall on the whole seconds, where the windows meet.
T = np.linspace(0.0, 6.0, 6001)


def series(amplitudes: Sequence[float]) -> np.ndarray:
    """p_c (Pa): a 10-Hz sine of ``amplitudes[k]`` over second k (one per second of :data:`T`)."""
    k = np.minimum(T.astype(int), len(amplitudes) - 1)
    return 1e3 * np.asarray(amplitudes, dtype=float)[k] * np.sin(2.0 * np.pi * 10.0 * T)


FLAT = series([1.0] * 6)


def above(t1: np.ndarray, p_c1: np.ndarray, t2: np.ndarray, p_c2: np.ndarray, count: int = JUDGED) -> bool:
    """w2_phases.py's flag of a made-up mode-1 run (``t1``, ``p_c1``) and mode-2 run (``t2``, ``p_c2``); the
    convergence rule's figures, not judged here, made up."""
    return PhaseRun(bench.Settled(1.0, 1.0, 1.0, 0.2), judged(t2, p_c2, count), judged(t1, p_c1, count)).above


def test_the_judge_reads_the_last_three_seconds() -> None:
    assert JUDGED == 3
    # worse in the last second only (1.3 x), better before: the 3-s mean 0.77 x is not above (a 1-s judge says it is)
    late = series([0.5, 0.5, 0.5, 0.5, 0.5, 1.3])
    assert not above(T, FLAT, T, late)
    assert above(T, FLAT, T, late, count=1)
    # 1.2 x over the last 3 s, 0.5 x before: above (a judge of all 6 s, mean 0.85 x, says it is not)
    last3 = series([0.5, 0.5, 0.5, 1.2, 1.2, 1.2])
    assert above(T, FLAT, T, last3)
    assert not above(T, FLAT, T, last3, count=6)


def test_the_judge_is_mode_2_above_mode_1_not_the_other_way_round() -> None:
    worse = series([1.1] * 6)
    assert above(T, FLAT, T, worse)
    assert not above(T, worse, T, FLAT)
    # within 1.005 x of mode 1 is not above
    assert not above(T, FLAT, T, series([1.004] * 6))


def test_mode_1s_beat_is_no_excess() -> None:
    # mode 1 beats 0.8 / 1.2 / 0.8 over the last 3 s: mean 0.933, standard error 0.133, so above needs more than
    # 0.933 + 2 x 0.133 = 1.2; mode 2 at a steady 1.1 is 1.375 x mode 1's last second but not above
    beat = series([1.0, 1.0, 1.0, 0.8, 1.2, 0.8])
    assert not above(T, beat, T, series([1.1] * 6))
    assert above(T, beat, T, series([1.25] * 6))


def test_a_run_shorter_than_the_judged_windows_is_refused() -> None:
    with pytest.raises(ValueError, match="longer than the run"):
        judged(T[:2001], FLAT[:2001])


def test_the_mean_ratio_is_mode_2_over_mode_1() -> None:
    run = PhaseRun(bench.Settled(1.0, 1.0, 1.0, 0.2), judged(T, series([1.0, 1.0, 1.0, 1.0, 1.2, 1.4])), judged(T, FLAT))
    assert run.mean_ratio == pytest.approx(1.2, rel=1e-3)


def test_a_run_judges_mode_2_over_mode_1s_windows_that_end_it(fmu_dir: Path) -> None:
    # the goal table's rig-fit reference step at phase 0 (0.289 x mode 1 in its last second): the judged windows'
    # last is each run's final residual, mode 2's over mode 1's the convergence rule's ratio (a second computation)
    run = phase_run(fmu_dir, SCENARIOS["p_ref 0.7 -> 0.5 MPa"], 0.0)
    assert len(run.mode2) == len(run.mode1) == JUDGED
    assert run.mode2[-1] / run.mode1[-1] == pytest.approx(run.settled.ratio, rel=1e-12)
    assert run.settled.ratio == pytest.approx(0.289, abs=0.0005)
    assert run.mean_ratio < 1.0 and not run.above
