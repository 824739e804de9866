"""``benchmarks/w2_phase_why.py``'s verdict on a search's windows. Truth: the identification's rule
(model.c ``id_point``): after ``ID_FAILS`` failed steps in a row ``x`` stays at the best point, so a search
whose windows hold ``x`` with the failed steps used up is stalled there, and one that moves ``x`` (or holds
it with steps left: a re-measurement) is still searching."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import w2_phase_why
from smartbrake.controller.cancellation import ID_FAILS
from w2_phase_why import STALL_WINDOWS, Point, verdict

BEST = 0.5 + 1.1j


def held(t: float, limited: bool, fails: int = ID_FAILS) -> Point:
    return Point(t, BEST, 0.63, limited, BEST, fails, 0.52)


def test_held_at_the_best_point_with_the_steps_used_up_is_a_stall() -> None:
    moved = Point(3.19, 0.4 + 1.0j, 0.53, False, BEST, ID_FAILS, 0.52)
    tail = [held(3.44 + 0.25 * i, limited=True) for i in range(STALL_WINDOWS + 2)]
    assert verdict([moved, *tail]) == "stalled since 3.19 s, every window there limited"
    tail[1] = held(3.69, limited=False)
    assert verdict([moved, *tail]) == "stalled since 3.19 s"


def test_a_move_or_steps_left_is_still_a_search() -> None:
    moved = Point(3.19, 0.4 + 1.0j, 0.53, False, BEST, ID_FAILS, 0.52)
    tail = [held(3.44 + 0.25 * i, limited=False) for i in range(STALL_WINDOWS)]
    assert verdict([moved, *tail[:-1]]) == "searching, last move at 3.19 s"  # too few held windows
    assert verdict([moved, *tail[:-1], held(4.19, False, fails=ID_FAILS - 1)]) == "searching, last move at 3.19 s"
    assert verdict([*tail, Point(4.44, BEST, 0.6, False, 0.3 + 1.2j, 2, 0.52)]) == "searching, last move at 4.44 s"


def test_bad_phases_are_one_line_and_exit_2(fmu_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert w2_phase_why.main(["--fmu-dir", str(fmu_dir), "--phases", "1,x"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and "--phases 1,x: not a comma-separated list" in err
