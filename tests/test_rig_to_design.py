"""``benchmarks/rig_to_design.py``'s own logic, without a run: the ratios and verdicts of its
tables on fixed numbers, the valve's class of a plant, the scenarios it makes from the shipped
templates, ``--mode2-only`` on kept files, and its argument errors (exit 2, one line). The
end-to-end flow itself is ``test_identify_e2e.py``'s."""

from __future__ import annotations

import importlib
import json
import math
import sys
import tomllib
from dataclasses import replace
from pathlib import Path
from collections.abc import Callable, Sequence
from types import ModuleType

import numpy as np
import pytest

from smartbrake.controller.design import RPM_TO_RAD_S
from smartbrake.controller.mode2_choice import Mode2Choice
from smartbrake.hil.hidden_plant import hidden_plant
from smartbrake.scenarios.load import load_scenario
from smartbrake.scenarios.valve_bound import Needed, Voltage, plant_voltage

ROOT = Path(__file__).resolve().parents[1]


def _bench() -> ModuleType:
    # the benchmark imports its sibling identification.py by name, as it does run as a script
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        return importlib.import_module("rig_to_design")
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))


bench = _bench()
#: The shipped w2 template's operating point (0.7 MPa, 400 rpm, 3 s).
POINT = bench.OperatingPoint(0.7, 400.0, 3.0)


def ratio(run: float, reference: float, goal: float, failed: tuple[str, ...] = (), reference_failed: tuple[str, ...] = ()):
    check = "residual within the goal"
    return bench.Ratio(bench.Outcome(run, failed), bench.Outcome(reference, reference_failed), goal, check)


def test_a_ratio_passes_within_its_goal_and_only_with_every_other_check() -> None:
    assert ratio(60e3, 50e3, 1.2).ratio == 1.2 and ratio(60e3, 50e3, 1.2).verdict() == "pass"  # the goal is <=
    assert ratio(60.1e3, 50e3, 1.2).verdict() == "FAIL"
    assert ratio(14e3, 100e3, 0.15).passed and not ratio(16e3, 100e3, 0.15).passed
    # the goal's own check failing is the ratio's verdict, not another reason
    assert ratio(16e3, 100e3, 0.15, failed=("residual within the goal",)).failed_checks() == []
    # a pass for another reason is no pass: any other failed check, of the run or its reference
    other = ratio(10e3, 100e3, 0.15, failed=("no rig fault bits",))
    assert other.verdict() == "FAIL" and other.failed_checks() == ["no rig fault bits"]
    ref = ratio(10e3, 100e3, 0.15, reference_failed=("steady state at 0.4 MPa",))
    assert ref.verdict() == "FAIL" and ref.failed_checks() == ["reference: steady state at 0.4 MPa"]


#: What design --plant ships where the prediction keeps the loop-aware mode 2.
MODEL_BASED = Mode2Choice("model-based", {}, {"model-based": {"200 rpm": 0.1, "400 rpm": 0.2}})


def plant(seed: int, tracking: float, mode2: float, default: float, per_tick: float,
          raw: float | None = None, choice: Mode2Choice = MODEL_BASED, predicted: float = 0.2):
    """A plant's row; ``raw``: mode 2 as designed, where the choice changed it (default: ``mode2``)."""
    shipped = ratio(mode2 * 500e3, 500e3, 0.15)
    return bench.PlantResult(seed, ratio(tracking * 50e3, 50e3, 1.2), shipped,
                             {"default": ratio(default * 400e3, 400e3, 0.2), "per tick": ratio(per_tick * 400e3, 400e3, 0.2)},
                             shipped if raw is None else ratio(raw * 500e3, 500e3, 0.15), choice, predicted,
                             bench.shipped_prediction(choice, "400 rpm"))


def voltage(high: float, floor: float = 0.0):
    """A plant's valve figures: exact cancellation up to ``high`` V (limited above 10 V)."""
    return Voltage(Needed(8.0, high, (7.0, 10.0)), high - 0.2, high + 0.3, floor)


#: Plants 1 and 3 reachable, 2 voltage-limited (its bound 20 kPa).
VOLTAGES = {1: voltage(9.5), 2: voltage(10.6, 20e3), 3: voltage(9.9)}


def report(rows, voltages=VOLTAGES, plan=None) -> str:
    return bench.report(rows, voltages, plan or bench.Plan(Path("."), POINT))


def test_the_tables_rows_summary_and_verdict() -> None:
    rows = [plant(1, 1.0, 0.08, 1.0, 0.15), plant(2, 1.25, 0.28, 0.9, 0.1), plant(3, 0.99, 0.04, 1.0, 0.3)]
    text = report(rows)
    lines = text.splitlines()
    (row2,) = [line for line in lines if line.startswith("    2 |") and "62.50" in line]
    assert "62.50 /         50.00  1.250" in row2 and row2.count("FAIL") == 2  # tracking and mode 2
    assert "voltage-limited" in row2
    assert "tracking fit design / true design: worst 1.250 (plant 2), 2/3 pass (goal <= 1.2)" in text
    assert "mode 2 / mode 1 with the fit's design: worst 0.280 (plant 2), 2/3 pass (goal <= 0.15)" in text
    assert "both goals: 2/3 plants" in text
    assert "mode 2 default / mode 1: worst 1.000 (plant 1), 0/3 pass (goal <= 0.2)" in text
    assert "mode 2 per tick / mode 1: worst 0.300 (plant 3), 2/3 pass (goal <= 0.2)" in text
    assert "per tick: adapt_id_dwell = 0.0, adapt_harmonics = 1" in text and "default: mode 2's defaults" in text
    assert "0.7 MPa, w2 0.15 MPa, 400 rpm, last 1 s of 3 s" in text and "last 1 s of 6 s" in text
    # the exit verdict: table 1 and the default column of table 2; the per-tick column is a figure only
    assert bench.passed([plant(1, 1.0, 0.08, 0.15, 1.0)])
    assert not bench.passed([plant(1, 1.0, 0.08, 0.25, 0.1)])
    assert not bench.passed([plant(1, 1.21, 0.08, 0.1, 0.1)])


def test_table_2_flags_a_column_above_mode_1_and_it_fails_the_exit_code() -> None:
    # issue 15's "never worse than mode 1" on table 2, by the goal table's one rule (Settled.worse): the
    # per-tick column is a figure against its goal 0.2, but ending above mode 1 beyond 1.005 x fails the run
    import w2_cancellation as goal_table  # on sys.path through _bench's import of rig_to_design

    for r in (1.005, 1.0051, 1.02):
        assert ratio(r * 400e3, 400e3, 0.2).worse == goal_table.Settled(0.5, r * 400e3, 400e3, 0.2).worse
    assert not ratio(1.005 * 400e3, 400e3, 0.2).worse and ratio(1.0051 * 400e3, 400e3, 0.2).worse
    rows = [plant(1, 1.0, 0.08, 0.15, 0.976), plant(2, 1.0, 0.08, 0.15, 1.016), plant(3, 1.0, 0.08, 1.012, 0.5)]
    lines = report(rows).splitlines()
    table2 = {seed: next(line for line in lines if line.startswith(f"    {seed} ") and "|" in line and
                         line.count("|") == 3) for seed in (1, 2, 3)}
    assert "0.976 FAIL" in table2[1] and "1.016 WORSE" in table2[2] and "1.012 WORSE" in table2[3]
    assert table2[1].count("WORSE") == 0 and "0.150 pass" in table2[2]
    text = "\n".join(lines)
    judge = "above mode 1 (mean of the last 3 s beyond 1.005 x and 2 s.e.)"
    assert f"mode 2 per tick / mode 1: worst 1.016 (plant 2), 0/3 pass (goal <= 0.2), {judge}: 2" in text
    assert f"mode 2 default / mode 1: worst 1.012 (plant 3), 2/3 pass (goal <= 0.2), {judge}: 3" in text
    assert bench.passed([rows[0]]) and not bench.passed([rows[1]]) and not bench.passed([rows[2]])


def per_second(path: Path, amplitudes: Sequence[float]) -> Path:
    """A kept run's ``timeseries.csv`` of ``len(amplitudes)`` s: p_c about 0.7 MPa and, in each whole second k,
    a cosine of ``amplitudes[k]`` (Pa) at 5.5 Hz even about the second's middle and 0 at its ends (no tilt, no
    step between seconds): every 1-s window from a whole second has the residual p-p 2 x its amplitude."""
    t = np.round(np.arange(1000 * len(amplitudes) + 1) * 1e-3, 3)
    k = np.minimum(np.floor(t + 1e-9).astype(int), len(amplitudes) - 1)
    p_c = 0.7e6 + np.asarray(amplitudes)[k] * np.cos(2 * np.pi * 5.5 * (t - k - 0.5))
    path.mkdir(parents=True)
    series = path / "timeseries.csv"
    series.write_text("time [s],plant.p_c [Pa],controller.u_v [V]\n" + "".join(f"{x:.3f},{p:.6f},8.0\n" for x, p in zip(t, p_c)))
    return series


def test_the_1s_windows_table_2_judges(tmp_path: Path) -> None:
    import w2_cancellation as goal_table  # on sys.path through _bench's import of rig_to_design

    amplitudes = [400e3, 190e3, 170e3, 187e3, 185e3, 172e3]
    t, p_c = bench.series(per_second(tmp_path / "run", amplitudes), "time [s]", "plant.p_c [Pa]")
    windows = goal_table.window_residuals(t, p_c, 6)
    assert windows == pytest.approx(2 * np.array(amplitudes), rel=1e-4)  # the analytic p-p, second by second
    assert windows[-1] == goal_table.final_residual(t, p_c)  # the last is the final residual
    with pytest.raises(ValueError, match="longer than the run"):
        goal_table.window_residuals(t, p_c, 7)
    kept = bench.judged(bench.Outcome(2 * 172e3, (), series=tmp_path / "run" / "timeseries.csv"), 3)
    assert kept.residuals == pytest.approx((374e3, 370e3, 344e3), rel=1e-4)  # the last 3 s
    assert bench.Outcome(5.0, ()).residuals == (5.0,) and bench.judged(bench.Outcome(5.0, ()), 3).windows == ()
    # table 2 judges the last half of its runs: 3 of 6 s, 8 of 16 s
    assert bench.Plan(Path("."), POINT).paper_judged == 3 and bench.Plan(Path("."), POINT, w2_duration=16.0).paper_judged == 8


def test_table_2_is_worse_on_the_mean_beyond_mode_1s_spread_not_in_single_seconds(tmp_path: Path) -> None:
    # issue 15's "never worse than mode 1" where mode 1 itself beats from second to second (table 2's plant 3 with
    # the paper's design: 341-375 kPa per second): mode 2 the same seconds in another order is above mode 1 in
    # its last second (1.087 x) but not on average; mode 2 10 % above in every second is, beyond mode 1's spread
    # (2 s.e. of its mean over the last 3 s: 5.2 %); above a steady mode 1 by more than 0.5 % (NEVER_WORSE) it is too
    def row(name: str, mode1: Sequence[float], mode2: Sequence[float]) -> bench.Ratio:
        one, two = (bench.judged(bench.Outcome(2 * a[-1], (), series=per_second(tmp_path / f"{name}_{k}", a)), 3)
                    for k, a in ((1, mode1), (2, mode2)))
        return bench.Ratio(two, one, 0.2, "residual")

    beat = [400e3, 190e3, 170e3, 187e3, 185e3, 172e3]
    shuffled = row("shuffled", beat, [400e3, 190e3, 170e3, 185e3, 172e3, 187e3])
    above = row("above", beat, [400e3, 190e3, 170e3, *(1.1 * a for a in beat[3:])])
    assert shuffled.ratio == pytest.approx(187 / 172, rel=1e-4) and shuffled.mean_ratio == pytest.approx(1.0, rel=1e-4)
    assert not shuffled.worse and above.worse and above.mean_ratio == pytest.approx(1.1, rel=1e-4)
    # 3 % above on average is within that spread: 3 s of this beat do not tell it from mode 1 (plant 13's default,
    # fallen back to mode 1's loop, ends 1.036 x mode 1 in the last second of 16 s, 0.991 x on the last 8 s' mean)
    within = row("within", beat, [400e3, 190e3, 170e3, *(1.03 * a for a in beat[3:])])
    assert not within.worse and within.mean_ratio == pytest.approx(1.03, rel=1e-4)
    steady = [180e3] * 6
    assert row("steady_above", steady, [180e3] * 3 + [1.006 * 180e3] * 3).worse
    assert not row("steady_within", steady, [180e3] * 3 + [1.004 * 180e3] * 3).worse
    # the verdict and the exit code follow it; the row prints mode 1's judged mean, range and 2 s.e. (kPa)
    result = bench.PaperResult(3, {"default": shuffled, "per tick": shuffled})
    assert bench.paper_verdict(shuffled) == "FAIL" and bench.paper_verdict(above) == "WORSE"
    assert not bench.passed([result])  # the goal 0.2 fails, not "never worse"
    good = bench.Ratio(bench.judged(bench.Outcome(2 * 17e3, (), series=per_second(tmp_path / "good", [40e3] * 3 + [17e3] * 3)), 3),
                       shuffled.reference, 0.2, "residual")
    assert bench.passed([bench.PaperResult(3, {"default": good, "per tick": shuffled})])
    assert not bench.passed([bench.PaperResult(3, {"default": good, "per tick": above})])
    text = report([result], {3: voltage(9.9)}, bench.Plan(Path("."), POINT, table2=True))
    (line,) = [x for x in text.splitlines() if x.startswith("    3 ")]
    assert "    362.7     344.0-374.0       18.8 " in line and "1.087  1.000 FAIL" in line and "WORSE" not in line
    assert "the last 3 s (the 3 windows of 1 s that end the run)" in text


def test_table_2s_runs_keep_their_judged_windows(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # paper_flow gives mode 1 and each variant of mode 2 the 1-s residuals of their runs' last half
    def measured(seed, work, log, stem, setup, check, bound):
        seconds = int(setup.duration)
        return bench.Outcome(1.0, (), series=per_second(work / stem, [100e3 + 1e3 * k for k in range(seconds)]))

    monkeypatch.setattr(bench, "measure", measured)
    for duration, judged in ((None, (206e3, 208e3, 210e3)), (16.0, tuple(2e3 * k + 200e3 for k in range(8, 16)))):
        plan = bench.Plan(tmp_path / f"{duration}", POINT, w2_duration=duration, table2=True)
        papers = bench.paper_flow(3, plan, tmp_path / f"{duration}", tmp_path / "log")
        for x in papers.values():
            assert x.run.residuals == pytest.approx(judged, rel=1e-4) and x.reference.residuals == pytest.approx(judged, rel=1e-4)
            assert not x.worse and x.mean_ratio == pytest.approx(1.0)


def test_the_prediction_columns_and_what_the_choice_did() -> None:
    as_mode_1 = Mode2Choice("mode 1", {"mode": 1}, {"model-based": {"200 rpm": 1.4, "400 rpm": 1.05}})
    afc = Mode2Choice("afc", {"w2_afc": 2}, {"model-based": {"200 rpm": 0.3, "400 rpm": 0.45},
                                             "afc": {"200 rpm": 0.2, "400 rpm": 0.125}})
    rows = [plant(1, 1.0, 0.08, 1.0, 0.15, predicted=0.1),
            plant(2, 1.0, 1.0, 0.9, 0.1, raw=1.147, choice=as_mode_1, predicted=1.05),  # better
            plant(3, 1.0, 1.0, 1.0, 0.3, raw=0.98, choice=as_mode_1, predicted=1.4),    # worse
            plant(4, 1.0, 0.11, 1.0, 0.3, raw=0.441, choice=afc, predicted=0.45)]       # better
    text = report(rows, {**VOLTAGES, 4: voltage(9.0)})
    (row2,) = [line for line in text.splitlines() if line.startswith("    2 |") and "1.147" in line]  # table 1's
    # as designed, its prediction, what ships and the prediction for that (mode 1: 1), what the choice did
    assert "1.147     1.050 mode 1            1.000 better" in row2
    (row4,) = [line for line in text.splitlines() if line.startswith("    4 |") and "0.441" in line]
    assert "0.441     0.450 afc               0.125 better" in row4  # the afc's own prediction at 400 rpm
    assert [r.changed() for r in rows] == ["same", "better", "worse", "better"]
    assert "worst |predicted - measured| 0.420 (plant 3); measured > 1 on 2, predicted > 1 on 2, 3" in text
    # what ships against its own prediction: plant 1 0.08 against MODEL_BASED's 0.2 at 400 rpm, 2 and 3 mode 1
    # (1 against 1), 4 0.11 against the afc's 0.125
    assert 'mode 2 as shipped against the prediction for what ships ("pred. ships"): worst |predicted - measured| ' \
           "0.120 (plant 1)" in text
    assert "ships mode 1 on 2, 3; table 1's mode 2 better on 2 (2, 4), worse on 1 (3), same on 1" in text


def test_the_valve_table_and_the_mode2_goal_over_the_reachable_plants() -> None:
    rows = [plant(1, 1.0, 0.10, 0.15, 0.5), plant(2, 1.0, 0.30, 0.5, 0.1), plant(3, 1.0, 0.12, 0.3, 0.1)]
    text = report(rows)
    lines = text.splitlines()
    (valve2,) = [line for line in lines if line.startswith("    2 |") and "10.60" in line]
    # the range needed, the rising / falling peaks, the class, the bound in kPa and over both mode 1s
    assert "8.00-10.60" in valve2 and "10.40/10.90" in valve2 and "voltage-limited" in valve2
    assert "20.00" in valve2 and f"{20e3 / 500e3:.3f} / {20e3 / 400e3:.3f}" in valve2
    (valve1,) = [line for line in lines if line.startswith("    1 |") and "9.50" in line]
    assert "reachable" in valve1 and valve1.rstrip().endswith("0.00")  # no bound where exact cancellation fits
    assert "2/3 reachable; voltage-limited: 2; of which the bound is above table 1's goal (0.15 x mode 1): none" in text
    beyond = report(rows, {**VOLTAGES, 2: voltage(10.6, 80e3)})  # 0.16 x its mode 1
    assert "voltage-limited: 2; of which the bound is above table 1's goal (0.15 x mode 1): 2" in beyond
    assert "of which the 2 reachable: worst 0.120 (plant 3), 2/2 pass (goal <= 0.15)" in text
    assert "of which the 1 voltage-limited: worst 0.300 (plant 2), 0/1 pass (goal <= 0.15)" in text
    assert "of which the 2 reachable: worst 0.300 (plant 3), 1/2 pass (goal <= 0.2)" in text  # table 2, default
    # a failed flow still has its class, and counts as not passing within it
    failed = report([plant(1, 1.0, 0.10, 0.15, 0.5), bench.Failed(3, "x")])
    assert "of which the 2 reachable: worst 0.100 (plant 1), 1/2 pass (goal <= 0.15)" in failed


def converging(seed: int, mode2: float, mode1: float, final2: float = 20e3, final1: float = 400e3):
    """A plant's row whose w2 runs settle in ``mode2`` and ``mode1`` s at the final residuals given (Pa)."""
    return replace(plant(seed, 1.0, 0.05, 0.1, 0.1),
                   convergence=bench.Convergence(bench.Settling(mode2, final2), bench.Settling(mode1, final1)))


def test_table_1s_convergence_column_and_its_summary_over_the_reachable_plants() -> None:
    rows = [converging(1, 0.55, 0.40), converging(2, 1.85, 0.45), converging(3, 0.90, 0.35, final2=403e3),
            bench.Failed(4, "x")]
    voltages = {**VOLTAGES, 4: voltage(9.0)}
    text = report(rows, voltages)
    lines = text.splitlines()
    row = {seed: next(line for line in lines if line.startswith(f"    {seed} |") and "converged" not in line
                      and " | " in line and "held" not in line and line.count("|") >= 4) for seed in (1, 2, 3)}
    assert "    0.55/0.40     pass |" in row[1] and "    1.85/0.45     FAIL |" in row[2]
    # settling within the goal, but above mode 1's final residual (more than 0.5 % above), is no convergence
    assert "    0.90/0.35     FAIL (settles above mode 1) |" in row[3]
    assert ("mode 2 convergence after the scenario's start at 0 s (residual within 2x its final value, sliding "
            "windows, w2_cancellation.settling_time): slowest 1.85 s (plant 2), 1/4 within 1 s (mode 1 on the same "
            "runs: 3)") in text
    assert "of which the 3 reachable: slowest 0.90 s (plant 3), 1/3 within 1 s (mode 1 on the same runs: 2)" in text
    assert "of which the 1 voltage-limited: slowest 1.85 s (plant 2), 0/1 within 1 s" in text
    # the template's 3 s is too short a run for a final value: the column is marked and the table says so
    assert "converged 2/1 (s)*" in text and "(*) the final value is the last 1 s of 3 s" in text
    long = report(rows, voltages, bench.Plan(Path("."), POINT, w2_duration=6.0))
    assert "converged 2/1 (s) " in long and "(*)" not in long
    assert bench.Convergence(bench.Settling(1.0, 401e3), bench.Settling(0.2, 400e3)).passed  # 1.0 s, 0.25 % above
    assert not bench.Convergence().passed  # not measured


def test_the_convergence_of_a_kept_run_from_its_time_series(tmp_path: Path) -> None:
    # the final oscillation 10 kPa about 0.7 MPa (a 5-Hz cosine), a residual of +-200 kPa tick to tick
    # before 1.52 s: the last 0.3-s window that holds a tick of it ends at 1.8 s (tests/test_settling_time.py)
    t = [round(k * 1e-3, 3) for k in range(6001)]
    p_c = [0.7e6 + (200e3 * (-1) ** (k + 1) if x < 1.52 - 1e-9 else 10e3 * math.cos(2 * math.pi * 5 * x))
           for k, x in enumerate(t)]
    series = tmp_path / "timeseries.csv"
    series.write_text("time [s],plant.p_c [Pa],controller.u_v [V]\n"
                      + "".join(f"{x:.3f},{p:.6f},8.0\n" for x, p in zip(t, p_c)))
    mode1 = bench.Outcome(300e3, ())
    settled = bench.settling(bench.Outcome(20e3, (), series=series), mode1)
    assert settled.time == pytest.approx(1.8) and settled.final == pytest.approx(20e3, rel=1e-3)
    # a final value under 2 % of mode 1's counts as 2 %: 2x 6 kPa of a 1-MPa mode 1's is within 2x 20 kPa's bound
    assert bench.settling(bench.Outcome(20e3, (), series=series), bench.Outcome(1e6, ())).time == pytest.approx(1.8)
    assert bench.settling(bench.Outcome(20e3, (), series=series), bench.Outcome(21e6, ())).time == 0.0
    assert math.isnan(bench.settling(bench.Outcome(20e3, ()), mode1).time)  # no series kept


def kept_series(path: Path, amplitude: Callable[[float], float], bursts: Sequence[tuple[float, float]] = ()) -> Path:
    """A kept run's ``timeseries.csv`` over 7 s: p_c about 0.7 MPa, a 5-Hz cosine of ``amplitude(t)`` (Pa;
    whole periods in every 1-s window from a whole second, no tilt), and +-200 kPa tick to tick over each
    ``[start, end)`` of ``bursts`` (s)."""
    t = [round(k * 1e-3, 3) for k in range(7001)]
    p_c = [0.7e6 + (200e3 * (-1) ** k if any(a - 1e-9 <= x < b - 1e-9 for a, b in bursts)
                    else amplitude(x) * math.cos(2 * math.pi * 5 * x)) for k, x in enumerate(t)]
    path.mkdir(parents=True)
    series = path / "timeseries.csv"
    series.write_text("time [s],plant.p_c [Pa],controller.u_v [V]\n"
                      + "".join(f"{x:.3f},{p:.6f},8.0\n" for x, p in zip(t, p_c)))
    return series


def stepped(tmp_path: Path, name: str, after: float, bursts: Sequence[tuple[float, float]] = (), failed=()):
    """Table 3's figures of a change at 4 s: mode 1 a 100-kPa cosine throughout (200 kPa p-p), mode 2 one
    of 5 kPa before the change and of ``after`` (Pa) after it, with ``bursts``; both runs' first checks'
    values their last second's p-p, as ``smartbrake run`` measures them."""
    mode1 = bench.Outcome(200e3, (), series=kept_series(tmp_path / f"{name}_1", lambda x: 100e3))
    mode2 = bench.Outcome(2 * after, tuple(failed), series=kept_series(
        tmp_path / f"{name}_2", lambda x: 5e3 if x <= bench.STEP_AT else after, bursts))
    return bench.step(bench.Ratio(mode2, mode1, bench.MODE2_GOAL, "residual"), bench.STEP_AT)


def test_table_3s_figures_of_a_change_from_the_kept_runs(tmp_path: Path) -> None:
    # a burst over [4.001, 4.62) s after the change at 4 s: the last 0.3-s window holding it ends at 4.9 s
    settled = stepped(tmp_path, "settled", 10e3, [(4.001, 4.62)])
    assert settled.before == pytest.approx(10e3 / 200e3, rel=1e-3)  # mode 2 had adapted: 0.05 x mode 1
    assert settled.final.ratio == pytest.approx(0.1)
    assert settled.convergence.mode2.time == pytest.approx(0.9) and settled.convergence.mode1.time == 0.0
    assert settled.convergence.mode2.final == pytest.approx(20e3, rel=1e-3) and settled.convergence.passed
    slow = stepped(tmp_path, "slow", 10e3, [(4.001, 4.82)])  # the window [4.8, 5.1]: 1.1 s
    assert slow.convergence.mode2.time == pytest.approx(1.1) and not slow.convergence.passed
    # at once within 2x a final value of 0.2 x mode 1: settled in 0 s, yet its final value misses
    # table 1's 0.15, so no pass
    missed = stepped(tmp_path, "missed", 20e3)
    assert missed.convergence.mode2.time == 0.0 and not missed.convergence.worse
    assert not missed.final.passed and not missed.convergence.passed
    # nor where its final run fails another check
    faulted = stepped(tmp_path, "faulted", 10e3, failed=("no rig fault bits",))
    assert faulted.convergence.mode2.time == 0.0 and not faulted.convergence.passed


def test_table_3_its_rows_and_summary(tmp_path: Path) -> None:
    steps = {"speed 200 -> 400 rpm": stepped(tmp_path, "a", 10e3, [(4.001, 4.62)]),
             "p_ref 0.7 -> 0.5 MPa": stepped(tmp_path, "b", 20e3)}
    slow = {"speed 200 -> 400 rpm": stepped(tmp_path, "c", 10e3, [(4.001, 4.82)]),
            "p_ref 0.7 -> 0.5 MPa": stepped(tmp_path, "d", 10e3)}
    rows = [replace(plant(1, 1.0, 0.05, 0.1, 0.1), steps=steps), replace(plant(2, 1.0, 0.05, 0.1, 0.1), steps=slow),
            plant(3, 1.0, 0.05, 0.1, 0.1)]  # 3: not measured
    text = report(rows)
    assert "table 3: convergence after a change at 4 s" in text and "runs of 7 s" in text
    lines = text.splitlines()
    (row1,) = [line for line in lines if line.startswith("    1 reachable")]
    assert ("0.050     20.00/200.00     0.100     0.90/0.00     pass |" in row1
            and "0.050     40.00/200.00     0.200     0.00/0.00     FAIL |" in row1)
    assert row1.endswith("| p_ref: final 0.200 x mode 1 above its goal 0.15")  # the goal table's words
    (row2,) = [line for line in lines if line.startswith("    2 voltage-limited")]
    assert row2.endswith("| speed: settles in 1.10 s")
    (row3,) = [line for line in lines if line.startswith("    3 reachable")]
    assert row3.count("not measured") == 2
    assert "mode 2 after the speed 200 -> 400 rpm: slowest 1.10 s (plant 2), 1/3 within 1 s (mode 1 on the same runs: 2)" in text
    assert "mode 2 after the p_ref 0.7 -> 0.5 MPa: slowest 0.00 s (plant 1), 1/3 within 1 s" in text
    assert "of which the 2 reachable: slowest 0.90 s (plant 1), 1/2 within 1 s" in text


def test_a_failing_change_of_table_3_fails_the_exit_code(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    settled = {"speed 200 -> 400 rpm": stepped(tmp_path, "a", 10e3, [(4.001, 4.62)]),
               "p_ref 0.7 -> 0.5 MPa": stepped(tmp_path, "b", 10e3)}
    good = replace(plant(1, 1.0, 0.05, 0.1, 1.0), steps=settled)
    assert bench.passed([good])
    # tables 1 and 2 pass; table 3's speed step settles in 1.10 s, its reference step's final value
    # misses table 1's goal, and a third run of it fails another check: each alone fails the benchmark
    for name, change, bursts, after, failed in (("c", "speed 200 -> 400 rpm", [(4.001, 4.82)], 10e3, ()),
                                                ("d", "p_ref 0.7 -> 0.5 MPa", [], 20e3, ()),
                                                ("e", "p_ref 0.7 -> 0.5 MPa", [], 10e3, ("no rig fault bits",))):
        bad = replace(good, steps={**settled, change: stepped(tmp_path, name, after, bursts, failed)})
        assert not bench.passed([bad])
    monkeypatch.setattr(bench, "plant_flow", lambda seed, plan: bad)
    assert bench.main(["--plants", "1"]) == 1
    assert "p_ref: no rig fault bits" in capsys.readouterr().out
    monkeypatch.setattr(bench, "plant_flow", lambda seed, plan: good)
    assert bench.main(["--plants", "1"]) == 0


def test_table_3s_scenarios_step_at_the_change(tmp_path: Path) -> None:
    speed, reference = bench.changes(400.0, 0.7)
    assert (speed.label, reference.label) == ("speed 200 -> 400 rpm", "p_ref 0.7 -> 0.5 MPa")
    for change in (speed, reference):
        text = bench.scenario_text(bench.W2_TEMPLATE.read_text(), name="step", description="d", seed=3, mode=2,
                                   design=None, mode2_design=None, check="residual", bound="1 MPa", duration=7.0,
                                   inputs=change.inputs)
        (tmp_path / f"{change.stem}.toml").write_text(text)
        scenario = load_scenario(tmp_path / f"{change.stem}.toml")
        t = np.array([0.0, 3.999, 4.0, 7.0])
        rpm = scenario.inputs.shaft_speed_profile().evaluate(t) / RPM_TO_RAD_S
        p_ref = scenario.inputs.p_ref.evaluate(t) / 1e6
        if change is speed:
            assert rpm == pytest.approx([200.0, 200.0, 400.0, 400.0]) and p_ref == pytest.approx([0.7] * 4)
        else:
            assert rpm == pytest.approx([400.0] * 4) and p_ref == pytest.approx([0.7, 0.7, 0.5, 0.5])
    with pytest.raises(ValueError, match="no 'u_v' in \\[inputs\\]"):
        bench.scenario_text(bench.W2_TEMPLATE.read_text(), name="x", description="d", seed=3, mode=1, design=None,
                            mode2_design=None, check="c", bound="1 MPa", inputs={"u_v": {"kind": "constant", "value": "8 V"}})


def test_table_1s_convergence_fails_where_its_final_residual_misses_the_goal() -> None:
    settled = bench.Convergence(bench.Settling(0.0, 100e3), bench.Settling(0.0, 400e3), goal=0.15)
    assert not settled.passed and not settled.worse
    row = replace(plant(1, 1.0, 0.25, 0.1, 0.1), convergence=settled)
    (line,) = [x for x in report([row]).splitlines() if x.startswith("    1 |") and "0.250" in x]
    assert "    0.00/0.00     FAIL (final 0.250 x mode 1 above its goal 0.15) |" in line
    # within its goal, but its run failed another check: no pass, the check named in the row's last column
    faulted = bench.Convergence(bench.Settling(0.0, 40e3), bench.Settling(0.0, 400e3), 0.15, ("no rig fault bits",))
    assert not faulted.passed and faulted.failures() == ["no rig fault bits"]


def test_the_valve_of_a_hidden_plant() -> None:
    # hidden plant 7 reaches exact cancellation at 0.7 MPa and 400 rpm; 15 needs 11.0 V (k_dc 0.77 x)
    at = (POINT.rpm, POINT.p_ref, POINT.duration, bench.WINDOW)
    seven, fifteen = (plant_voltage(hidden_plant(seed), *at) for seed in (7, 15))
    assert seven.needed.reachable and seven.floor == 0.0
    assert not fifteen.needed.reachable and fifteen.floor > 0.0
    # its rising valve (damping 0.3-0.7) needs less than the mean of both, the falling one (0.8-1.3) more
    assert fifteen.rising < fifteen.needed.high < fifteen.falling
    paper = plant_voltage({}, *at)  # the first-order valve has one model
    assert paper.rising == paper.needed.high == paper.falling
    assert bench.operating_point(bench.W2_TEMPLATE) == POINT


def test_a_plant_whose_flow_failed_is_a_failing_row(tmp_path: Path) -> None:
    rows = [plant(1, 1.0, 0.08, 1.0, 0.15), bench.Failed(2, "mode2_fit.toml: the run failed (exit 2): no FMU")]
    text = report(rows)
    assert "    2 | the flow failed: mode2_fit.toml: the run failed (exit 2): no FMU" in text
    assert "worst 1.000 (plant 1), 1/2 pass (goal <= 1.2)" in text and "both goals: 1/2 plants" in text
    assert not bench.passed(rows)
    assert "no plant measured, 0/1 pass" in report([bench.Failed(3, "x")])
    figure = bench.plot(rows, VOLTAGES, tmp_path / "ratios.png")
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # a mode 2 that settles above mode 1 at once is no 0-s convergence in the figure: no time, a mark
    above = bench.Convergence(bench.Settling(0.0, 410e3), bench.Settling(0.3, 400e3))
    kind, time = bench.plotted_time(above)
    assert above.worse and kind == bench.ABOVE and math.isnan(time)
    assert bench.plotted_time(bench.Convergence(bench.Settling(0.6, 20e3), bench.Settling(0.3, 400e3))) == (bench.TIMED, 0.6)
    worse = replace(rows[0], convergence=above)
    assert bench.plot([worse], VOLTAGES, tmp_path / "above.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_convergence_panel_marks_a_final_that_misses_its_goal(tmp_path: Path) -> None:
    # plant 15's speed step on main: within 2x of its final value from the change (0.00 s), that final
    # 0.767 x mode 1 against the goal 0.15: no convergence in 0 s, its own (hollow) point, as the table's
    # verdict says (Settled); table 1's points and table 3's alike
    def converged(time: float, final: float, goal: float = bench.MODE2_GOAL):
        return bench.Convergence(bench.Settling(time, final * 400e3), bench.Settling(0.2, 400e3), goal)

    def speed_step(c):
        return {"speed 200 -> 400 rpm": bench.Step(ratio(c.mode2.final, c.mode1.final, c.goal), 0.05, c)}

    missed, passing, at_goal, above = converged(0.0, 0.767), converged(0.55, 0.10), converged(0.4, 0.15), converged(0.0, 1.01)
    rows = [replace(plant(1, 1.0, 0.10, 0.1, 0.1), convergence=passing, steps=speed_step(missed)),
            replace(plant(2, 1.0, 0.767, 0.1, 0.1), convergence=missed, steps=speed_step(at_goal)),
            replace(plant(3, 1.0, 0.15, 0.1, 0.1), convergence=at_goal, steps=speed_step(above))]
    assert [c.passed for c in (missed, passing, at_goal, above)] == [False, True, True, False]
    assert missed.failures() == ["final 0.767 x mode 1 above its goal 0.15"]  # the table's words for it
    points = bench.convergence_points(rows)
    assert list(points) == ["mode 2 as shipped", "mode 2 after the speed 200 -> 400 rpm (table 3)"]
    assert points["mode 2 as shipped"] == [(bench.TIMED, 0.55), (bench.MISSES, 0.0), (bench.TIMED, 0.4)]
    (k1, t1), (k2, t2), (k3, t3) = points["mode 2 after the speed 200 -> 400 rpm (table 3)"]
    assert (k1, t1, k2, t2, k3) == (bench.MISSES, 0.0, bench.TIMED, 0.4, bench.ABOVE) and math.isnan(t3)
    # without a goal (inf) a 0-s time is a time; not measured stays no point
    assert bench.plotted_time(converged(0.0, 0.767, math.inf)) == (bench.TIMED, 0.0)
    kind, time = bench.plotted_time(bench.Convergence())
    assert kind == bench.TIMED and math.isnan(time)
    assert bench.plot(rows, VOLTAGES, tmp_path / "misses.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_scenarios_made_from_the_shipped_templates(tmp_path: Path) -> None:
    template = bench.W2_TEMPLATE.read_text()
    text = bench.scenario_text(template, name="mode2-paper-adaptive", description="made", seed=12, mode=2, design=None,
                               mode2_design=None, check="residual within 0.2x", bound="106.6 kPa",
                               parameters={"adapt_id_dwell": "0.5 s"}, duration=6.0)
    data = tomllib.loads(text)
    assert data["plant"]["hidden_plant"] == data["plant"]["noise_seed"] == 12
    assert data["controller"] == {"mode": 2, "parameters": {"adapt_id_dwell": "0.5 s"}}  # the shipped design, paper's mode 2
    assert data["duration"] == "6 s" and not text.startswith("#") and data["description"] == "made"
    first, *others = data["checks"]
    assert (first["name"], first["max"], first["t_start"], first["t_end"]) == ("residual within 0.2x", "106.6 kPa", "5 s", "6 s")
    assert others == tomllib.loads(template)["checks"][1:]  # the other checks as shipped
    (tmp_path / "s.toml").write_text(text)
    scenario = load_scenario(tmp_path / "s.toml")  # a valid scenario
    assert scenario.controller.mode == 2 and scenario.controller.design is None

    fit = bench.scenario_text(template, name="mode1-fit", description="made", seed=3, mode=1, design="fit.json",
                              mode2_design=None, check="residual", bound="10 MPa")
    data = tomllib.loads(fit)
    assert data["controller"] == {"mode": 1, "design": "fit.json"} and data["duration"] == "3 s"
    tracking = tomllib.loads(bench.scenario_text(bench.TRACKING_TEMPLATE.read_text(), name="t", description="d", seed=3,
                                                 mode=1, design="truth.json", mode2_design=None, check="rms",
                                                 bound="63 kPa"))
    assert tracking["checks"][0]["metric"] == "rms_error" and tracking["checks"][0]["max"] == "63 kPa"
    assert [c["name"] for c in tracking["checks"]][1:] == ["steady state at 0.4 MPa", bench.LIMIT_CYCLE, "no rig fault bits"]
    with pytest.raises(ValueError, match="no 'hidden_plant' in \\[plant\\]"):
        bench.scenario_text(template.replace("hidden_plant = 7\n", ""), name="x", description="d", seed=3, mode=1,
                            design=None, mode2_design=None, check="c", bound="1 MPa")


def kept_run(folder: Path, checks: list[tuple[str, float]]) -> None:
    """A kept run's summary and time series, as ``smartbrake run`` leaves them."""
    run = folder / "run"
    run.mkdir(parents=True)
    (run / "summary.json").write_text(json.dumps({
        "checks": [{"name": name, "value": value, "passed": True, "window": [0.5, 2.5]} for name, value in checks],
        "design": {"inputs": {"u_v_min": 7.0, "u_v_max": 10.0}}}))
    (run / "timeseries.csv").write_text("time [s],controller.u_v [V]\n" + "".join(f"{k / 10},8.0\n" for k in range(31)))


def test_mode2_only_reruns_the_w2_scenarios_on_the_kept_fit(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    work = tmp_path / "flow_4"
    work.mkdir()
    (work / "fit.toml").write_text("")
    (work / "fit.json").write_text("")
    tracking = "tracking RMS within 1.2x the reference's"
    kept_run(work / "tracking_truth", [(bench.TRACKING_RMS, 50e3), (bench.LIMIT_CYCLE, 14e3)])
    kept_run(work / "tracking_fit", [(tracking, 55e3), (bench.LIMIT_CYCLE, 15e3)])

    def nothing_else(*args: object) -> None:
        raise AssertionError(f"--mode2-only ran {args}")

    monkeypatch.setattr(bench, "emulator_run", nothing_else)
    designed: list[list[str]] = []
    choice = {"candidate": "model-based", "parameters": {}, "predicted": {"model-based": {"400 rpm": 0.125}}}

    def design(args: list[str], log: Path) -> None:  # design --plant for the fit, anew: its choice
        designed.append(list(args))
        (work / "fit.json").write_text(json.dumps({"format": "x", "mode2": choice}))

    monkeypatch.setattr(bench, "cli", design)
    ran: dict[str, dict] = {}

    def run(path: Path, check: str, log: Path):
        ran[path.stem] = tomllib.loads(path.read_text())
        return bench.Outcome(400e3 if path.stem.startswith("mode1") else 40e3, ())

    monkeypatch.setattr(bench, "run_scenario", run)
    result = bench.plant_flow(4, bench.Plan(tmp_path, POINT, mode2_only=True, w2_duration=8.0))
    assert designed == [["design", "--plant", str(work / "fit.toml"), "-o", str(work / "fit.json")]]
    # the choice keeps mode 2 as designed: one run of it, in the design file without the choice
    assert list(ran) == ["mode1_fit", "mode2_fit_raw", "mode1_paper", "mode2_paper_default", "mode2_paper_per_tick",
                         "mode1_fit_speed_step", "mode2_fit_speed_step", "mode1_fit_p_ref_step", "mode2_fit_p_ref_step"]
    assert json.loads((work / "fit_raw.json").read_text()) == {"format": "x"}
    assert result.mode2 is result.raw and result.predicted == result.predicted_shipped == 0.125
    assert result.choice.candidate == "model-based"
    # the kept tracking runs' figures, and the w2 runs the longer run length with the last second measured
    assert (result.tracking.run.value, result.tracking.reference.value, result.tracking.run.held) == (55e3, 50e3, 15e3)
    assert result.mode2.ratio == 0.1 and result.paper["per tick"].ratio == 0.1
    stepped = {stem: data for stem, data in ran.items() if stem.endswith("_step")}
    for data in (data for stem, data in ran.items() if stem not in stepped):
        assert (data["duration"], data["checks"][0]["t_start"], data["checks"][0]["t_end"]) == ("8 s", "7 s", "8 s")
    # table 3's runs: the w2 scenario with a step at 4 s, 3 s after it whatever --mode2-duration, the last
    # second measured; mode 1 and mode 2 as design --plant ships it, the other input as the template has it
    for stem, data in stepped.items():
        assert (data["duration"], data["checks"][0]["t_start"], data["checks"][0]["t_end"]) == ("7 s", "6 s", "7 s")
        assert data["controller"] == ({"mode": 1, "design": "fit.json"} if stem.startswith("mode1") else
                                      {"mode": 2, "design": "fit.json", "mode2_design": "fit.toml"})
    speed = {"kind": "steps", "initial": "200 rpm", "steps": [["4 s", "400 rpm"]]}
    assert stepped["mode2_fit_speed_step"]["inputs"] == {"p_ref": {"kind": "constant", "value": "0.7 MPa"},
                                                         "shaft_speed": speed}
    reference = {"kind": "steps", "initial": "0.7 MPa", "steps": [["4 s", "0.5 MPa"]]}
    assert stepped["mode1_fit_p_ref_step"]["inputs"] == {"p_ref": reference,
                                                         "shaft_speed": {"kind": "constant", "value": "400 rpm"}}
    assert [x.final.ratio for x in result.steps.values()] == [0.1, 0.1]
    assert list(result.steps) == ["speed 200 -> 400 rpm", "p_ref 0.7 -> 0.5 MPa"]
    assert ran["mode2_fit_raw"]["controller"] == {"mode": 2, "design": "fit_raw.json", "mode2_design": "fit.toml"}
    assert ran["mode2_paper_per_tick"]["controller"]["parameters"] == bench.PER_TICK
    # without --mode2-duration table 1 keeps the template's 3 s and table 2 its 6 s; a choice that
    # changes mode 2 (mode 1 here) runs the shipped mode 2 as well, with the design file that has it
    ran.clear()
    choice.update(candidate="mode 1", parameters={"mode": 1})
    result = bench.plant_flow(4, bench.Plan(tmp_path, POINT, mode2_only=True))
    assert ran["mode2_fit"]["duration"] == "3 s" and ran["mode1_paper"]["duration"] == "6 s"
    assert ran["mode2_fit"]["controller"] == {"mode": 2, "design": "fit.json", "mode2_design": "fit.toml"}
    assert result.mode2 is not result.raw and result.choice.as_mode_1
    # --set: on every mode-2 run, on top of the paper variant's settings, and on no mode-1 run
    ran.clear()
    bench.plant_flow(4, bench.Plan(tmp_path, POINT, mode2_only=True, mode2_set={"w2_afc": 1}))
    assert ran["mode2_fit"]["controller"]["parameters"] == ran["mode2_fit_raw"]["controller"]["parameters"] == {"w2_afc": 1}
    assert ran["mode2_fit_speed_step"]["controller"]["parameters"] == {"w2_afc": 1}
    assert ran["mode2_paper_per_tick"]["controller"]["parameters"] == {**bench.PER_TICK, "w2_afc": 1}
    assert ran["mode2_paper_default"]["controller"]["parameters"] == {"w2_afc": 1}
    assert all("parameters" not in data["controller"] for stem, data in ran.items() if stem.startswith("mode1"))
    # --step-at: table 3's changes later, its runs 3 s on after them
    ran.clear()
    later = bench.plant_flow(4, bench.Plan(tmp_path, POINT, mode2_only=True, step_at=6.0))
    assert ran["mode1_fit_p_ref_step"]["inputs"]["p_ref"]["steps"] == [["6 s", "0.5 MPa"]]
    assert ran["mode2_fit_speed_step"]["duration"] == "9 s" and len(later.steps) == 2
    # what was not kept is a failed row that names it
    (work / "fit.json").unlink()
    row = bench._flow((4, bench.Plan(tmp_path, POINT, mode2_only=True)))
    assert isinstance(row, bench.Failed) and row.error == f"{work / 'fit.json'}: not kept (run without --mode2-only first)"
    (work / "fit.json").write_text("")
    for run_folder in (work / "tracking_fit").rglob("summary.json"):
        run_folder.unlink()
    row = bench._flow((4, bench.Plan(tmp_path, POINT, mode2_only=True)))
    assert isinstance(row, bench.Failed) and "tracking_fit: no kept run" in row.error


@pytest.mark.parametrize("argv, message", [
    (["--plants", "0"], "argument --plants: 0 is not a number of plants (must be >= 1)"),
    (["--jobs", "0"], "argument --jobs: 0 is not a number of processes (must be >= 1)"),
    (["--plants", "two"], "'two' is not a number of plants (a whole number >= 1)"),
    (["--logs", "{file}"], "not a folder"),
    (["--seeds", "3"], "unrecognized arguments: --seeds 3"),
    (["--plot", "ratios.pdf"], "the figure is a .png file"),
    (["--mode2-only"], "--mode2-only needs --logs DIR, the folder of an earlier run"),
    (["--mode2-only", "--logs", "{missing}"], "is none"),
    (["--mode2-duration", "1 s"], "must be longer than the residual's 1 s window"),
    (["--mode2-duration", "6 V"], "--mode2-duration"),
    (["--step-at", "0.5 s"], "--step-at 0.5 s: must be at least the residual's 1 s window"),
    (["--plants", "5", "--only", "13,16"], "--only 13,16: each plant must be within 1..5 (--plants)"),
    (["--only", "13;16"], "--only 13;16: not a comma-separated list of whole numbers"),
    (["--set", "plant.k_pc=3"], "--set 'plant.k_pc=3': only controller parameters of the mode-2 runs"),
    (["--set", "controller.w2_afc=3"], "controller.w2_afc = 3 is outside BrakeController.fmu's range [0, 2]"),
    (["--table2", "--plot", "ratios.png"], "--plot: the figure is of tables 1 and 3, which --table2 does not run"),
])
def test_bad_arguments_exit_2_in_one_line(argv: list[str], message: str, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "file").write_text("")
    assert bench.main([a.format(file=tmp_path / "file", missing=tmp_path / "missing") for a in argv]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and err.startswith("rig_to_design.py: ") and message in err


def test_main_prints_the_tables_and_a_failed_flow_exits_1(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    def flow(seed: int, plan):
        if seed == 2:
            raise RuntimeError("smartbrake identify failed (exit 2): too short a log")
        return plant(seed, 1.0, 0.05, 0.1, 1.0)

    monkeypatch.setattr(bench, "plant_flow", flow)
    assert bench.main(["--plants", "2", "--logs", str(tmp_path)]) == 1
    out, err = capsys.readouterr()
    assert "    1 |" in out and "    2 | the flow failed: smartbrake identify failed (exit 2): too short a log" in out
    assert "plant 2: failed: smartbrake identify failed" in err
    monkeypatch.setattr(bench, "plant_flow", lambda seed, plan: plant(seed, 1.0, 0.05, 0.1, 1.0))
    assert bench.main(["--plants", "2"]) == 0


def test_only_runs_the_plants_it_names(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    seeds: list[int] = []

    def flow(seed: int, plan):
        seeds.append(seed)
        return plant(seed, 1.0, 0.05, 0.1, 1.0)

    monkeypatch.setattr(bench, "plant_flow", flow)
    assert bench.main(["--plants", "20", "--only", "17,13,17", "--logs", str(tmp_path)]) == 0
    assert seeds == [13, 17]
    out, _ = capsys.readouterr()
    assert "   13 |" in out and "   17 |" in out and "    1 |" not in out


def test_table2_runs_and_prints_table_2_alone(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    # --table2: each plant's paper_flow alone (the same runs as table 2 of a whole run: no fit, no table 1 or 3),
    # its rows as a whole run prints them, the exit code by table 2's rule
    seeds: list[int] = []

    def papers(seed: int, plan, work: Path, log: Path) -> dict:
        seeds.append(seed)
        assert plan.table2 and work == plan.folder / f"flow_{seed}" and work.is_dir()
        whole = plant(seed, 1.0, 0.05, 0.1, 0.5 if seed == 3 else 1.01)
        return whole.paper

    monkeypatch.setattr(bench, "paper_flow", papers)
    monkeypatch.setattr(bench, "plant_flow", lambda seed, plan: pytest.fail("table 1's flow ran"))
    assert bench.main(["--plants", "20", "--only", "5,3", "--table2"]) == 1  # plant 5 per tick above mode 1
    out, _ = capsys.readouterr()
    assert seeds == [3, 5] and "end to end" not in out and "table 3" not in out
    rows = [line for line in out.splitlines() if line.startswith(("    3 ", "    5 "))]
    assert len(rows) == 2 and "0.500 FAIL" in rows[0] and "1.010 WORSE" in rows[1]
    judge = "above mode 1 (mean of the last 3 s beyond 1.005 x and 2 s.e.)"
    assert f"mode 2 per tick / mode 1: worst 1.010 (plant 5), 0/2 pass (goal <= 0.2), {judge}: 5" in out
    assert bench.passed([bench.PaperResult(3, plant(3, 9.9, 9.9, 0.1, 0.9).paper)])  # table 1's figures do not count


def test_the_share_of_the_window_at_the_valves_limits(tmp_path: Path) -> None:
    t = [i * 1e-3 for i in range(1001)]
    # 10 V over [0.5, 0.75), the design's lower limit over [0.8, 0.9), inside the range elsewhere
    u = [10.0 if 0.5 <= x < 0.75 - 1e-9 else 6.9999 if 0.8 <= x < 0.9 - 1e-9 else 8.5 for x in t]
    lines = ["time [s],plant.p_c [Pa],controller.u_v [V]", *(f"{x:.3f},0.0,{v}" for x, v in zip(t, u))]
    (tmp_path / "timeseries.csv").write_text("\n".join(lines) + "\n")
    share = bench.valve_at_limits(tmp_path / "timeseries.csv", {"u_v_min": 6.9999, "u_v_max": 10.0}, (0.4, 1.0))
    assert share == pytest.approx((0.25 + 0.1) / 0.6, abs=2e-3)
    assert bench.limits(bench.Outcome(1.0, (), share), bench.Outcome(1.0, (), 0.0)) == "58%/0%"
