"""Mode 2's guard on a loop that swings rail to rail (controller.cancellation, 7: ``LEVEL_RAILS``),
on the rig emulator as ``benchmarks/rig_to_design.py``'s table 2 runs it: the paper's shipped
design against hidden plants it was not designed for (lock-step, the rig's sensor noise)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from smartbrake.cli import main as cli_main
from smartbrake.controller.cancellation import GuardTrip
from smartbrake.fmu_src.controller_defaults import default_mode2_design

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import rig_to_design as r2d
from mode2_replay import replayed, timeseries


def _table2(tmp: Path, seed: int, mode: int, duration: float = r2d.PAPER_DURATION) -> dict[str, np.ndarray]:
    """Table 2's run of hidden plant ``seed`` (its noise seed too) with the paper's design, in ``mode``."""
    path = tmp / f"plant_{seed}_mode{mode}.toml"
    path.write_text(r2d.scenario_text(r2d.W2_TEMPLATE.read_text(), name=f"plant-{seed}-mode{mode}", seed=seed,
                                      description="test_mode2_guard_rails", mode=mode, design=None, mode2_design=None,
                                      check=r2d.RESIDUAL, bound=r2d.LOOSE_BOUND, duration=duration))
    out = tmp / path.stem
    assert cli_main(["run", str(path), "-o", str(out)]) == 0
    return timeseries(out)


def _residual(r: dict[str, np.ndarray], end: float | None = None) -> float:
    """p_c peak to peak (Pa) about its straight line over the second before ``end`` (s; None: the last
    second, table 2's measure)."""
    t = r["time"]
    end = t[-1] if end is None else end
    m = (t >= end - r2d.WINDOW) & (t <= end)
    e = r["plant.p_c"][m]
    return float(np.ptp(e - np.polyval(np.polyfit(t[m], e, 1), t[m])))


def test_a_loop_swinging_rail_to_rail_falls_back_to_mode_1(tmp_path: Path) -> None:
    # hidden plant 13: the paper's mode-1 loop is a limit cycle there (test_mode2_identification), its
    # valve command rail to rail. Mode 2's identification judged c by windows of that loop and held a
    # point 1.132 x mode 1 over 5-6 s, the level monitor never measuring mode 1 (its windows swing, no
    # three rises). Now the third window with the command at both u_v_min and u_v_max trips the guard
    # (measured at 2.038 s): mode 2 ends at 1.015 x mode 1 (1.056 with mode 1's own estimator once faded out).
    # A figure of two limit cycles, not of a canceller: this lock-step run is deterministic, but with noise seeds
    # 1-3 a fall-back at 1.5-2 s (by the level, before three such windows) ends at 0.98-1.17 x mode 1, and mode
    # 1's own last seconds here are 682-962 kPa (docs/mode2-record.md, 7, *Faded out*): mode 2's last second is judged
    # against mode 1's from second to second
    r1 = _table2(tmp_path, 13, 1)
    r2 = _table2(tmp_path, 13, 2)
    fb = r2["controller.w2_fallback"]
    assert fb[-1] == GuardTrip.RAILS and np.all(np.isin(fb, (GuardTrip.NONE, GuardTrip.RAILS)))
    assert _residual(r2) <= max(_residual(r1, end) for end in (4.0, 5.0, 6.0))
    # the windows that counted: the command reached both limits before the trip, as the FMU says
    t, u_v = r2["time"], r2["controller.u_v"]
    before = t < t[np.argmax(fb > 0)]
    d = default_mode2_design().base.inputs
    assert np.any(u_v[before] == d.u_v_min) and np.any(u_v[before] == d.u_v_max)
    # the FMU and the Python reference agree on every tick, through the trip
    replay = replayed(default_mode2_design(), r2, speed="plant.shaft_speed", feedback_age="plant.feedback_age")
    assert replay.ref.fallback == GuardTrip.RAILS
    assert np.max(np.abs(u_v[1:] - replay.u_v[:-1])) < 1e-8  # (the CSV's 10 digits)


def test_a_cancellation_that_helps_is_not_cut(tmp_path: Path) -> None:
    # hidden plant 10: mode 1's command is rail to rail too (w2 drives it there; no limit cycle), and
    # mode 2's first windows reach both limits twice while the cancellation comes in; then it cancels
    # (0.397 x mode 1 over 5-6 s in table 2) and the guard holds off
    r2 = _table2(tmp_path, 10, 2)
    assert np.all(r2["controller.w2_fallback"] == GuardTrip.NONE)
    r1 = _table2(tmp_path, 10, 1)
    assert _residual(r2) < 0.5 * _residual(r1)
