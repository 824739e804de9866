"""``benchmarks/w2_afc_newton.py``: its settling lines on a synthetic speed-step residual whose settling time is
known in closed form (a 1x whose amplitude drops to its final one at a known tick), and its bad arguments."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import w2_afc_newton as bench

from smartbrake.controller.design import RPM_TO_RAD_S

OMEGA = 400 * RPM_TO_RAD_S  # extremes of cos(OMEGA t) every 75 ms
A, B = 100e3, 10e3  # the 1x's amplitude before the drop and after it (Pa)


def test_settling_lines_against_the_closed_form() -> None:
    # the amplitude A until 4.52 s, B after: the last extreme at A is at 60 pi / OMEGA = 4.5 s, so the last
    # 0.3-s window above 2x the final (2 B p-p) ends 0.3 s after it: settled 0.80 s after the change at 4 s
    t = np.round(np.arange(0.0, 7.0 + 5e-4, 1e-3), 9)
    last = 60 * math.pi / OMEGA
    assert last == pytest.approx(4.5) and 61 * math.pi / OMEGA > 4.52
    mode2 = {"time": t, "plant.p_c": 0.7e6 + np.where(t < 4.52, A, B) * np.cos(OMEGA * t)}
    mode1 = {"time": t, "plant.p_c": 0.7e6 + 20 * B * np.cos(OMEGA * t)}
    lines = bench.settling(mode2, mode1, 4.0, 5.3)
    settle = float(lines[0].split("settles in ")[1].split(" s")[0])
    assert settle == pytest.approx(last + 0.3 - 4.0, abs=0.051)
    # the same cosine over the last 1 s at B and at 20 B: p-p about the line scales with the amplitude
    final = float(lines[0].split("final ")[1].split(" kPa")[0])
    bound = float(lines[0].split("bound ")[1].split(" kPa")[0])
    assert "= 0.050 x mode 1" in lines[0] and bound == pytest.approx(2 * final, abs=0.11)
    cells = " ".join(lines[2:]).split()
    # the first window (4.0-4.3 s) at A, the last (5.0-5.3 s) at B: twice the amplitude, a little more
    # about the line of a cosine over two periods not started at an extreme
    assert cells[0] == "0.30:" and 200 <= int(cells[1]) <= 225 and cells[-2] == "1.30:" and 20 <= int(cells[-1]) <= 23


def test_bad_arguments_exit_2_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for argv, message in (([str(tmp_path), "none"], "no such file"),
                          ([str(tmp_path), "run", "--t0", "5", "--t1", "4"], "--t0 must be below --t1")):
        assert bench.main(argv) == 2
        out, err = capsys.readouterr()
        assert out == "" and err.count("\n") == 1 and message in err
