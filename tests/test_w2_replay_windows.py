"""``benchmarks/w2_replay_windows.py``: ``--trial``'s split of a window's ``p_c - r`` into its mean, the w2
frequency's 1x, twice it (2x) and the rest, on a synthetic window whose parts are known analytically and on
a closed-loop run's trial windows against the twin's own window measure and a split on the shaft's phase,
and its bad arguments (one line on stderr, exit code 2)."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest

from smartbrake.controller.design import RPM_TO_RAD_S, load_default_design
from smartbrake.fmu_src.controller_defaults import default_mode2_design
from smartbrake.fmu_src.parameter_sets import load_parameter_set, parameter_set_text
from smartbrake.scenarios import metrics

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import w2_cancellation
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
    print(bench.trial_parts(y, z1, z2))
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


def test_the_trial_windows_of_a_closed_loop_run(fmu_dir: Path) -> None:
    # the goal table's paper design on the rig-fit plant at 200 rpm with the AFC (w2_afc = 2): the asymmetric valve
    # makes a 2x of about 29 kPa, whose U_2 goes on trial. The window that measures p0 has the mean square the twin
    # measured as p0; each window's verdict follows its mean square (off: above ID_MARGIN^2 p0); and until a window
    # fails, its 2x on the twin's phase is the 2x of p_c on the shaft's (least squares with a line over the window's
    # 300 ms: 29.76 and 30.34 kPa against 29.09 and 29.92), which no other harmonic's column would give
    settings = {**w2_cancellation.ADAPTIVE_VARIANTS["identification + 2x harmonic (adapt_harmonics 2; the default)"], "w2_afc": 2}
    r = w2_cancellation.simulate(fmu_dir, 2, w2_cancellation.rig_fit_parameters(), rpm=200.0,
                                 duration=w2_cancellation.ADAPTIVE_DURATION, controller=settings)
    t = r["time"]
    columns = {c: r[c] for c in ("time", "input.p_ref", "plant.p_c", "plant.p_o", "controller.u_v")}
    columns |= {"plant.shaft_speed": r["input.shaft_speed"], "plant.feedback_age": np.zeros_like(t)}  # as the FMU got them
    lines = bench.trial_points(default_mode2_design().with_adaptation(**settings), columns)
    states = [line.split()[line.split().index("p0") + 2] for line in lines]
    assert states[:2] == ["p0", "on"], lines
    for line, state in zip(lines, states, strict=True):
        parts, p0 = kpa2(line), float(line.split()[line.split().index("p0") + 1])
        if state == "p0":
            assert parts["mean square"] == pytest.approx(p0, abs=0.011)
        else:
            assert (state == "off") == (parts["mean square"] > 1.1**2 * p0)
        if state != "off":
            end = float(line.split()[0])
            m = metrics.window_mask(t, end - 0.3, end)
            shaft = bench.fit(r["plant.p_c"][m], [np.exp(1j * k * OMEGA * t[m]) for k in (1, 2)], [t[m] - t[m].mean()])
            print(f"{line}\n  2x {np.sqrt(2 * parts['2x']):.2f} kPa; on the shaft's phase {shaft.amplitudes[1] / 1e3:.2f} kPa")
            assert np.sqrt(2 * parts["2x"]) == pytest.approx(shaft.amplitudes[1] / 1e3, rel=0.05)
            assert shaft.amplitudes[1] > 25e3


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
