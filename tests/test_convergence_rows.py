"""The goal table's convergence rows (``benchmarks/w2_cancellation.py --adaptive``): their verdict is a
pass only where the residual settles within 1 s to a final value that meets the ratio goal of its
plant's rows (a residual at once within 2x a final value that misses it is no pass), and they run
the table's variants and each with the adaptive feed-forward ``design --plant`` ships. Fixed numbers:
the rows' runs are the benchmark's."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from w2_cancellation import (ADAPTIVE_GOALS, ADAPTIVE_VARIANTS, CHANGE_AT, CONVERGENCE_CHANGES, CONVERGENCE_RUN, ConvergenceRow,
                             after_change, convergence_plants, convergence_variants)

from smartbrake.scenarios.predict import CANDIDATES


def row(settle: float, final: float, goal: float = 0.2, mean: float = 0.7e6, res1: float = 200e3) -> ConvergenceRow:
    return ConvergenceRow("corner", "speed 200 -> 400 rpm", "default", settle, final, res1, goal, mean, 0.7e6)


def test_a_row_passes_only_settled_within_1_s_to_a_final_value_within_its_goal() -> None:
    assert row(0.55, 30e3).verdict() == "pass" and row(1.0, 40e3).verdict() == "pass"  # both goals are <=
    assert row(1.05, 30e3).verdict() == "FAIL, settles in 1.05 s"
    # the corner's row on main: within 2x its final value at once, but that value is 0.884 x mode 1
    assert row(0.0, 0.884 * 205.8e3, res1=205.8e3).verdict() == "FAIL, final 0.884 x mode 1 above its goal 0.2"
    assert row(0.0, 1.03 * 200e3).verdict() == "FAIL, settles above mode 1"
    assert row(0.0, 1.004 * 200e3, goal=1.005).verdict() == "pass"  # within never-worse's 0.5 % noise
    assert row(0.3, 1e3, mean=0.68e6).verdict() == "FAIL, mean p_c 0.680 MPa, not the reference's 0.7 MPa"
    assert row(1.6, 60e3).verdict() == "FAIL, settles in 1.60 s, final 0.300 x mode 1 above its goal 0.2"


def test_the_rows_run_the_tables_variants_and_each_with_the_shipped_afc() -> None:
    afc = dict(dict(CANDIDATES)["afc"])
    assert afc == {"w2_afc": 2}
    variants = convergence_variants()
    assert len(variants) == 2 * len(ADAPTIVE_VARIANTS)
    for name, settings in ADAPTIVE_VARIANTS.items():
        assert variants[name] == settings and variants[f"{name} + afc (w2_afc 2)"] == {**settings, **afc}
    # --set on top of every variant; one that sets w2_afc itself leaves the table's variants alone
    assert all(v["adapt_gain"] == 0.002 for v in convergence_variants({"adapt_gain": 0.002}).values())
    assert convergence_variants({"w2_afc": 1}) == {name: {**s, "w2_afc": 1} for name, s in ADAPTIVE_VARIANTS.items()}


def test_each_plants_goal_is_its_rows_in_the_table() -> None:
    goals = {name: ADAPTIVE_GOALS[group] for name, (_, group) in convergence_plants().items()}
    assert goals == {"nominal": 0.01, "corner 0.7/0.7/0.7": 0.2, "rig-fit": 0.2}
    assert convergence_plants()["rig-fit"][0]["valve_order"] == pytest.approx(2)


def test_beside_its_verdict_a_row_says_whether_its_final_is_the_cold_starts_level_there() -> None:
    # the goal table's rig-fit reference step (phase 0): final 0.289 x mode 1, from cold at 0.5 MPa 0.248
    at = ConvergenceRow("rig-fit", "p_ref 0.7 -> 0.5 MPa", "default", 0.35, 0.289 * 490e3, 490e3, 0.2, 0.5e6, 0.5e6, 0.248)
    assert at.cold_level() == "at it" and at.verdict() == "FAIL, final 0.289 x mode 1 above its goal 0.2"
    assert replace(at, cold=0.2).cold_level() == "above it"  # 0.089 above the cold start's level
    assert replace(at, final=0.298 * 490e3).cold_level() == "at it"  # within BOUND_MARGIN of it
    assert row(0.5, 30e3).cold_level() == "-"  # not measured


def test_the_changes_lead_to_400_rpm_at_the_reference_of_after_the_step() -> None:
    there = [after_change(kw, CHANGE_AT + CONVERGENCE_RUN) for kw in CONVERGENCE_CHANGES.values()]
    assert there == [{"rpm": 400.0}, {"rpm": 400.0, "p_ref": 0.5}]
    assert after_change(next(iter(CONVERGENCE_CHANGES.values())), CHANGE_AT - 0.1) == {"rpm": 200.0}
