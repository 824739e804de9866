"""HydraulicBrake's dead-time breakpoints land on communication points, not 1 ulp inside a step.

A valve command set at t takes effect at t + dead time; with t = k h as importers compute it,
t + 20 ms differs from the communication point (k + 20) h by a rounding error, which used to
cut a segment of a rounding error's length off many steps (10.197 RK4 steps per 1-ms step instead
of 10, issue 13). A test build (-DSMARTBRAKE_TEST_COUNTERS) counts the Co-Simulation step's
integration segments, linked statically into ``tests/harness/segment_count.c``: 10 s at 1 ms
with a command that changes at every step must be exactly 10,000 segments of 1 ms. The same
harness built with the rounding before the fix (SAME_INSTANT_REL=0) shows the extra segments,
so the count can tell the two apart."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import c_harness
import pytest
from smartbrake.fmu_src import build as fmu_build_module

STEPS = 10_000
H = 1e-3


def _segments(tmp: Path, extra: tuple[str, ...]) -> tuple[int, float]:
    objects = c_harness.static_objects("HydraulicBrake", tmp, ("-DSMARTBRAKE_TEST_COUNTERS", *extra))
    table = fmu_build_module.table_of("HydraulicBrake")
    vr = next(v.vr for v in table.variables if v.name == "u_v")
    exe = tmp / "segment_count"
    cmd = ["cc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-isystem", str(c_harness.FMI_HEADERS),
           f'-DHB_GUID="{table.guid}"', f"-DVR_U_V={vr}u", str(c_harness.HARNESS / "segment_count.c"),
           *map(str, objects), "-o", str(exe), "-lm"]
    proc = subprocess.run(cmd, check=False, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    run = subprocess.run([str(exe)], check=False, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    segments, shortest = run.stdout.split()
    return int(segments), float(shortest)


@pytest.fixture(scope="module")
def counted(tmp_path_factory) -> dict[str, tuple[int, float]]:
    if shutil.which("cc") is None:
        pytest.skip("no C compiler (cc)")
    return {name: _segments(tmp_path_factory.mktemp(name), extra)
            for name, extra in (("fixed", ()), ("old", ("-DSAME_INSTANT_REL=0",)))}


def test_ten_seconds_at_one_ms_are_ten_thousand_segments(counted):
    segments, shortest = counted["fixed"]
    assert segments == STEPS
    assert shortest == pytest.approx(H, rel=1e-9)  # no zero-length segment


def test_the_rounding_before_the_fix_cuts_extra_segments(counted):
    """The count tells the old rounding apart: here 1347 of the 10,000 steps gain a segment of
    a rounding error's length (3.5e-18 s)."""
    segments, shortest = counted["old"]
    assert 0.1 * STEPS < segments - STEPS < 0.3 * STEPS
    assert shortest < 1e-15
