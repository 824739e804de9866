"""``benchmarks/w2_readapt.py --cold-p-ref P --phases ...`` and ``benchmarks/w2_phases.py``: mode 2 (the
default, the paper's design) on the rig-fit plant from a cold start at a constant reference and at the plant's
w2 phases, over mode 1 at the same operating point and phase. Truth: the plant's w2 phase is an angle (2 pi is
0), the cold start at 0.7 MPa is w2_readapt's table's own cold column and phase 0 the goal table's rows (second
computations of them), and the search's outcome depends on the phase the start meets (docs/mode2-record.md,
8, *The reference step's level*)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import w2_phases
import w2_readapt
from w2_phases import SCENARIOS, final_ratio
from w2_readapt import cold_at, table


def test_a_cold_start_at_0_7_mpa_is_the_tables_cold_column(fmu_dir: Path) -> None:
    assert cold_at(fmu_dir, 0.7) == pytest.approx([c for c, _ in table(fmu_dir)], rel=1e-12)


def test_the_w2_phase_is_an_angle_and_the_search_at_0_5_mpa_depends_on_it(fmu_dir: Path) -> None:
    zero = cold_at(fmu_dir, 0.5)
    assert cold_at(fmu_dir, 0.5, 2.0 * math.pi) == pytest.approx(zero, rel=1e-6)
    # from cold at 0.5 MPa the search ends at 0.248 x mode 1 at phase 0, fallen back to mode 1 at 1.5 rad
    assert zero[-1] == pytest.approx(0.248, abs=0.0005)
    assert cold_at(fmu_dir, 0.5, 1.5)[-1] == pytest.approx(1.0, abs=0.005)


def test_the_phase_sweep_at_phase_0_is_the_goal_tables_rows(fmu_dir: Path) -> None:
    # w2_phases.py at phase 0 against the goal table's own figures for the paper's design on the rig-fit
    # plant (the adaptive table's 400-rpm row 0.111, the reference step's convergence row 0.289 x mode 1)
    assert final_ratio(fmu_dir, SCENARIOS["cold, 0.7 MPa"], 0.0) == pytest.approx(0.111, abs=0.0005)
    assert final_ratio(fmu_dir, SCENARIOS["p_ref 0.7 -> 0.5 MPa"], 0.0) == pytest.approx(0.289, abs=0.0005)


@pytest.mark.parametrize("main", [w2_phases.main, w2_readapt.main])
@pytest.mark.parametrize("phases", ["1,x", "", "nan"])
def test_bad_phases_are_one_line_and_exit_2(main, phases: str, fmu_dir: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--fmu-dir", str(fmu_dir), "--phases", phases]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and f"--phases {phases}: not a comma-separated list" in err
