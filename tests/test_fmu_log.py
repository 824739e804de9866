"""What the FMUs log at Warning or worse reaches ``smartbrake run``'s console and report, once per
message, with its count; the truth is the controller's own fall-back line (``model.c``'s text for
a bound trip) on a run made to trip it, and, for the bookkeeping, messages given by hand."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest

from smartbrake.cli import main
from smartbrake.controller.cancellation import GuardTrip
from smartbrake.controller.reference_mode2 import Mode2Reference
from smartbrake.fmu_src.controller_defaults import default_mode2_design
from smartbrake.master.fmu_log import LIMIT, Notices
from smartbrake.scenarios.plots import fallback_spans

#: Mode 2 per tick (no identification) with a bound on the correction c it reaches at once: the guard's
#: bound trip falls back to mode 1 and the controller FMU logs one warning per trip (0.7 MPa, then 0.5 MPa).
SCENARIO = """
name = "fmu-warning"
description = "mode 2 with a bound on c that it reaches at once: the guard falls back to mode 1, and says so"
duration = "3 s"
communication_step = "1 ms"

[plant]
kind = "fmu"

[plant.parameters]
w2_amplitude = "0.15 MPa"

[controller]
mode = 2

[controller.parameters]
adapt_c_max = 0.001
adapt_id_dwell = 0

[inputs.p_ref]
kind = "steps"
initial = "0.7 MPa"
steps = [["1 s", "0.5 MPa"]]

[inputs.shaft_speed]
kind = "constant"
value = "200 rpm"

[[checks]]
name = "p_c below 1 MPa"
metric = "max_value"
signal = "p_c"
max = "1 MPa"
"""
TRIP = ("controller: Warning at t = {:.6g} s: mode 2 fell back to mode 1 at 20.944 rad/s, {} MPa: the correction c "
        "reached its bound adapt_c_max; mode 1 holds until the w2 frequency or the reference moves by guard_rearm")


@pytest.fixture(scope="module")
def warning_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """``smartbrake run`` of :data:`SCENARIO` once for the module: its output folder and its console."""
    tmp = tmp_path_factory.mktemp("fmu_log")
    path = tmp / "warn.toml"
    path.write_text(SCENARIO)
    console = io.StringIO()
    with contextlib.redirect_stdout(console):
        assert main(["run", str(path), "-o", str(tmp / "out"), "--no-plots"]) == 0
    return tmp / "out" / "fmu-warning", console.getvalue()


def test_the_controllers_fall_back_warning_is_in_the_runs_console_and_report(warning_run: tuple[Path, str]) -> None:
    """Each trip's warning is shown once, at the model time of the step that raised it (the FMU's own, also
    inside the C step loop): truth, the CSV's w2_fallback column, whose row k holds tick k - 1's outputs, so a
    trip first seen in row k was raised by the step from row k - 1's time."""
    folder, console = warning_run
    data = np.loadtxt(folder / "timeseries.csv", delimiter=",", skiprows=1)
    header = (folder / "timeseries.csv").read_text().partition("\n")[0].split(",")
    fallback, t = data[:, header.index("controller.w2_fallback [1]")], data[:, header.index("time [s]")]
    trips = np.flatnonzero(np.diff(fallback) > 0) + 1
    assert len(trips) == 2
    expected = [TRIP.format(t[k - 1], p) for k, p in zip(trips, ("0.7", "0.5"), strict=True)]
    shown = [line.strip() for line in console.splitlines() if line.strip().startswith("fmu: ")]
    assert shown == [f"fmu: {line}" for line in expected]
    assert json.loads((folder / "summary.json").read_text())["fmu_log"] == expected
    report = (folder / "report.html").read_text()
    assert "<h2>FMU log</h2>" in report and all(line in report for line in expected)


def test_a_mode_2_runs_csv_records_when_and_why_the_guard_fell_back(warning_run: tuple[Path, str]) -> None:
    """The guard's outputs are columns of a mode-2 run's timeseries.csv, with units; truth: the Python
    reference of mode 2 (the scenario's settings on the FMU's built-in design) ticked through the CSV's own
    inputs trips where the column says, for the reason it says (row k holds the outputs of tick k - 1)."""
    csv = warning_run[0] / "timeseries.csv"
    header = csv.read_text().partition("\n")[0].split(",")
    for column in ("controller.w2_fallback [1]", "controller.w2_level [Pa]", "controller.w2_level_mode1 [Pa]"):
        assert column in header, header
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    col = {name.partition(" ")[0]: data[:, i] for i, name in enumerate(header)}
    ref = Mode2Reference(default_mode2_design().with_adaptation(adapt_c_max=0.001, adapt_id_dwell=0.0))
    why = []
    for p_ref, p_c, p_o, speed in zip(col["input.p_ref"], col["plant.p_c"], col["plant.p_o"],
                                      col["input.shaft_speed"], strict=True):
        ref.tick(p_ref / 1e6, p_c / 1e6, p_o / 1e6, speed)
        why.append(int(ref.fallback))
    fallback = col["controller.w2_fallback"]
    np.testing.assert_array_equal(fallback[1:], why[:-1])
    # the two trips of the FMU's log (0.7 MPa, then 0.5 MPa after the re-arm at the step at 1 s), both on the bound
    trips = np.flatnonzero(np.diff(fallback) > 0) + 1
    assert list(col["input.p_ref"][trips]) == [0.7e6, 0.5e6] and np.all(fallback[trips] == GuardTrip.BOUND)
    t = col["time"]
    assert t[trips[0]] < 1.0 < t[trips[1]] and np.all(fallback[(t > 1.0) & (t < t[trips[1]])] == GuardTrip.NONE)
    # the report's disturbance figure shades these spans: from each trip to the re-arm, and to the end
    rearm = np.flatnonzero(np.diff(fallback) < 0) + 1
    assert fallback_spans(t, fallback) == [(t[trips[0]], t[rearm[0]], GuardTrip.BOUND),
                                           (t[trips[1]], t[-1], GuardTrip.BOUND)]


def test_a_message_is_kept_once_with_its_count_and_first_time_and_the_rest_are_counted() -> None:
    notices = Notices()
    notices.add(0, "debug logging", 0)  # OK: not kept
    for k in range(3):
        notices.add(1, "the same warning", 1_500_000 + k * 1_000_000)
    notices.add(2, "a value out of range", None)
    assert notices.lines("plant") == ["plant: Warning at t = 0.0015 s: the same warning (3 times)",
                                      "plant: Discard: a value out of range"]
    # a smartbrake FMU's message begins with its model time: that time, and the same text counts once
    for t in ("0.25", "0.5"):
        notices.add(1, f"t = {t} s: a step's warning", None)
    notices.add(1, "t = 2e-05 s: early", 7_000_000)
    assert notices.lines("plant")[2:] == ["plant: Warning at t = 0.25 s: a step's warning (2 times)",
                                          "plant: Warning at t = 2e-05 s: early"]
    for k in range(LIMIT + 5):
        notices.add(1, f"warning {k}", None)
    lines = notices.lines("plant")
    assert len(lines) == LIMIT + 1 and lines[-1] == "plant: 9 more messages at Warning or worse, not shown"
    notices.clear()
    assert notices.lines("plant") == []
