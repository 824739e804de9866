"""``benchmarks/w2_residual_parts.py``: a run's residual taken apart per window, on a synthetic signal
whose parts are known (a mean level that settles, the w2 harmonics at 1x and 2x, nothing else)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import w2_residual_parts as bench

from smartbrake.controller.design import RPM_TO_RAD_S
from smartbrake.scenarios import metrics

OMEGA = 400 * RPM_TO_RAD_S  # one period is 150 ms: the moving mean removes the harmonics exactly


def test_the_parts_of_a_settling_mean_under_two_harmonics(tmp_path: Path) -> None:
    t = np.round(np.arange(0.0, 3.0 + 5e-4, 1e-3), 9)
    level = 0.7e6 - 40e3 * np.exp(-t / 0.4)  # the mean settles from 0.66 MPa
    p_c = level + 8e3 * np.cos(OMEGA * t + 0.3) + 3e3 * np.sin(2 * OMEGA * t)
    csv = tmp_path / "run" / "timeseries.csv"
    csv.parent.mkdir()
    columns = np.column_stack([t, np.full_like(t, 0.7e6), np.full_like(t, OMEGA), p_c])
    csv.write_text("time [s],input.p_ref [Pa],input.shaft_speed [rad/s],plant.p_c [Pa]\n"
                   + "".join(",".join(f"{v:.9g}" for v in row) + "\n" for row in columns))
    assert bench.timeseries(tmp_path / "run") == csv
    data = bench.read(csv)
    rows = bench.parts(data[bench.TIME], data[bench.P_C], data[bench.P_REF], OMEGA)
    assert [r.end for r in rows][:3] == pytest.approx([0.3, 0.55, 0.8])
    late = rows[-1]  # 2.7-3.0 s: the mean settled to within 40 kPa e^-6.75, under 50 Pa
    assert late.first == pytest.approx(8e3, rel=1e-3) and late.second == pytest.approx(3e3, rel=1e-3)
    assert late.mean_peak_to_peak < 10.0 and abs(late.mean_offset) < 60.0 and late.rest < 20.0
    for r in rows[2:]:  # the moving mean's windows begin 75 ms in: from 0.5 s on
        m = metrics.window_mask(t, r.start, r.end)
        truth = metrics.peak_to_peak(t[m], level[m])  # the mean level's own p-p about its line
        assert r.mean_peak_to_peak == pytest.approx(truth, rel=0.02, abs=5.0)
        assert r.mean_offset == pytest.approx(float(np.mean(level[m] - 0.7e6)), abs=50.0)  # 301 samples: 1 over 2 periods


def test_bad_arguments_exit_2_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "timeseries.csv").write_text("time [s],plant.p_c [Pa]\n0,1\n")
    for argv, message in (([str(tmp_path / "none")], "no such file"),
                          ([str(tmp_path / "timeseries.csv")], "no column 'input.p_ref [Pa]'"),
                          ([str(tmp_path), "--window", "0"], "must be > 0"),
                          ([str(tmp_path), "--bogus"], "unrecognized arguments: --bogus"),
                          ([str(tmp_path), "--step", "x"], "invalid float value: 'x'")):
        assert bench.main(argv) == 2
        out, err = capsys.readouterr()
        assert out == "" and err.count("\n") == 1 and message in err


def test_the_guard_and_how_far_apart_from_another_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # mode 2 whose guard falls back (w2_fallback 4, RAILS) at 1.2 s, off mode 1's p_c by 5 kPa until 1.5 s and on
    # it after: per 0.5-s window the guard at its end and the largest difference
    t = np.round(np.arange(0.0, 2.0 + 5e-4, 1e-3), 9)
    p_c = 0.7e6 + 8e3 * np.cos(OMEGA * t)
    off = np.where((t > 1.0 + 1e-9) & (t < 1.5 - 1e-9), 5e3 * np.sin(20 * t) ** 2 + 1e3, 0.0)  # largest 6 kPa at 1.178 s
    for name, p, guard in (("mode1", p_c, np.zeros_like(t)), ("mode2", p_c + off, np.where(t >= 1.2, 4.0, 0.0))):
        path = tmp_path / name / "timeseries.csv"
        path.parent.mkdir()
        columns = np.column_stack([t, np.full_like(t, 0.7e6), np.full_like(t, OMEGA), p, guard])
        path.write_text(f"time [s],input.p_ref [Pa],input.shaft_speed [rad/s],plant.p_c [Pa],{bench.FALLBACK}\n"
                        + "".join(",".join(f"{v:.9g}" for v in row) + "\n" for row in columns))
    data, other = bench.read(tmp_path / "mode2" / "timeseries.csv"), bench.read(tmp_path / "mode1" / "timeseries.csv")
    rows = bench.parts(data[bench.TIME], data[bench.P_C], data[bench.P_REF], OMEGA, 0.5, 0.5, data[bench.FALLBACK],
                       other[bench.P_C])
    assert [r.guard for r in rows] == [0.0, 0.0, 4.0, 4.0]
    assert [r.apart for r in rows] == pytest.approx([0.0, 0.0, float(np.max(off)), 0.0], abs=1e-3)
    assert float(np.max(off)) == pytest.approx(6e3, abs=1.0)
    assert math.isnan(bench.parts(data[bench.TIME], data[bench.P_C], data[bench.P_REF], OMEGA)[0].apart)
    assert bench.main([str(tmp_path / "mode2"), "--window", "0.5", "--step", "0.5", "--against", str(tmp_path / "mode1")]) == 0
    out, _ = capsys.readouterr()
    assert out.splitlines()[-2].endswith("    4    6.000") and out.splitlines()[-1].endswith("    4    0.000")
    (tmp_path / "short").mkdir()
    (tmp_path / "short" / "timeseries.csv").write_text(
        "time [s],input.p_ref [Pa],input.shaft_speed [rad/s],plant.p_c [Pa]\n0,0,1,0\n0.001,0,1,0\n")
    assert bench.main([str(tmp_path / "mode2"), "--against", str(tmp_path / "short")]) == 2
    _, err = capsys.readouterr()
    assert "not the same ticks" in err and err.count("\n") == 1


def test_the_peak_to_peak_less_each_harmonic(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # a line, the 1x and the 2x, and a rest at 3.3x the w2 frequency: per window, p-p less the 1x is the p-p of the
    # known line + 2x + rest, less the 2x that of line + 1x + rest, less both that of line + rest
    t = np.round(np.arange(0.0, 2.0 + 5e-4, 1e-3), 9)
    line, rest = 0.7e6 + 5e3 * t, 2e3 * np.cos(3.3 * OMEGA * t)
    first, second = 12e3 * np.cos(OMEGA * t + 0.7), 5e3 * np.sin(2 * OMEGA * t + 0.2)
    p_c = line + first + second + rest
    rows = bench.parts(t, p_c, np.full_like(t, 0.7e6), OMEGA, window=0.3, step=0.1)
    for r in rows:
        m = metrics.window_mask(t, r.start, r.end)
        assert r.less_first == pytest.approx(metrics.peak_to_peak(t[m], (line + second + rest)[m]), rel=0.03)
        assert r.less_second == pytest.approx(metrics.peak_to_peak(t[m], (line + first + rest)[m]), rel=0.03)
        assert r.less_both == pytest.approx(metrics.peak_to_peak(t[m], (line + rest)[m]), rel=0.1)
        assert r.less_first < 0.7 * r.peak_to_peak  # the 1x is the largest part here
    csv = tmp_path / "timeseries.csv"
    columns = np.column_stack([t, np.full_like(t, 0.7e6), np.full_like(t, OMEGA), p_c])
    csv.write_text("time [s],input.p_ref [Pa],input.shaft_speed [rad/s],plant.p_c [Pa]\n"
                   + "".join(",".join(f"{v:.9g}" for v in row) + "\n" for row in columns))
    assert bench.main([str(csv), "--step", "0.1"]) == 0
    plain = capsys.readouterr().out
    assert "less 1x" not in plain  # the columns only with --less
    assert bench.main([str(csv), "--step", "0.1", "--less"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].split()[-6:] == ["less", "1x", "less", "2x", "less", "both"]
    assert [float(v) for v in lines[-1].split()[-3:]] == pytest.approx(
        [rows[-1].less_first / 1e3, rows[-1].less_second / 1e3, rows[-1].less_both / 1e3], abs=0.006)
