"""``benchmarks/w2_replay_windows.py``: ``--trial``'s split of a window's ``p_c - r`` into its mean, the w2
frequency's 1x, twice it (2x) and the rest, on a synthetic window whose parts are known analytically, and
its bad arguments (one line on stderr, exit code 2)."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest

from smartbrake.controller.design import RPM_TO_RAD_S, load_default_design
from smartbrake.fmu_src.parameter_sets import load_parameter_set, parameter_set_text

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import w2_replay_windows as bench

OMEGA = 200 * RPM_TO_RAD_S  # one w2 period is 300 ms
TS = 1e-3
MEAN, FIRST, SECOND, NOISE = 4e-3, 6e-3, 3e-3, 0.5e-3  # MPa: the mean, the 1x's and 2x's amplitudes, the noise's RMS


def window(periods: int, noise: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``p_c - r`` (MPa) over ``periods`` whole w2 periods, white noise of RMS ``noise``, and the twin's phase
    ``z`` and ``z^2`` there (its own phase reference: 0.7 rad off the shaft's)."""
    t = np.arange(round(periods * 2 * np.pi / (OMEGA * TS))) * TS
    theta = OMEGA * t + 0.7
    y = MEAN + FIRST * np.cos(theta + 0.4) + SECOND * np.cos(2 * theta - 1.1)
    return y + noise * np.random.default_rng(7).standard_normal(t.size), np.exp(1j * theta), np.exp(2j * theta)


def kpa2(text: str) -> dict[str, float]:
    """The figures of a ``--trial`` line's split by name (kPa^2)."""
    return {k: float(v) for k, v in re.findall(r"(mean square|mean|1x|2x|rest) +(-?[0-9.]+)", text)}


def test_the_trial_split_of_a_known_mean_1x_2x_and_noise() -> None:
    # over whole periods the parts are orthogonal: mean square m^2, A^2 / 2 and B^2 / 2, 16 + 18 + 4.5 kPa^2,
    # to the line's 0.01 kPa^2
    y, z1, z2 = window(4, 0.0)
    assert kpa2(bench.trial_parts(y, z1, z2)) == pytest.approx(
        {"mean square": 38.5, "mean": 1e6 * MEAN**2, "1x": 1e6 * FIRST**2 / 2, "2x": 1e6 * SECOND**2 / 2, "rest": 0.0},
        abs=0.006)
    # with noise the rest is its sigma^2 (less the 5 of 1200 degrees of freedom the fit takes; the sample's
    # chi-square spread 4 %), and each part within 4 of its standard errors: m^2's 2 m sigma / sqrt(N), A^2 / 2's
    # A sigma sqrt(2 / N) (each of the phasor's two coefficients has the variance 2 sigma^2 / N)
    y, z1, z2 = window(4, NOISE)
    parts, n = kpa2(bench.trial_parts(y, z1, z2)), y.size
    assert parts["rest"] == pytest.approx(1e6 * NOISE**2 * (1 - 5 / n), rel=0.12)
    for name, truth, error in (("mean", MEAN**2, 2 * MEAN * NOISE / np.sqrt(n)),
                               ("1x", FIRST**2 / 2, FIRST * NOISE * np.sqrt(2 / n)),
                               ("2x", SECOND**2 / 2, SECOND * NOISE * np.sqrt(2 / n))):
        assert parts[name] == pytest.approx(1e6 * truth, abs=4e6 * error), name
    # the shared least squares that w2_residual_parts.py's windows use too: each harmonic's amplitude
    split = bench.fit(y, [z1, z2])
    assert split.amplitudes == pytest.approx([FIRST, SECOND], rel=0.02)
    assert np.allclose(split.level + sum(split.harmonics) + split.rest, y, rtol=0.0, atol=1e-15)


def test_bad_arguments_exit_2_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    flow = tmp_path / "flow_1"
    (flow / "mode2_fit").mkdir(parents=True)
    (flow / "mode2_fit" / "timeseries.csv").write_text("time [s],input.p_ref [Pa],plant.p_c [Pa]\n0,1,1\n")
    for argv, message in (([str(flow), "mode2_fit", "--bogus"], "unrecognized arguments: --bogus"),
                          ([str(flow), "mode2_fit", "--afc", "1"], "expected 2 arguments"),
                          ([str(flow)], "the following arguments are required: run"),
                          ([str(flow), "mode2_fit", "--trial"], "no fit.json and fit.toml")):
        assert bench.main(argv) == 2
        out, err = capsys.readouterr()
        assert out == "" and err.count("\n") == 1 and message in err, err
    load_default_design().to_json(flow / "fit.json")
    (flow / "fit.toml").write_text(parameter_set_text(load_parameter_set("rig-fit")))
    for run, message in (("mode2_fit", "no column 'plant.p_o'"), ("none", "no such file")):
        assert bench.main([str(flow), run, "--trial"]) == 2
        out, err = capsys.readouterr()
        assert out == "" and err.count("\n") == 1 and message in err, err
