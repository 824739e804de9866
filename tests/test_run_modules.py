"""What a simulation run imports: `smartbrake run` without plots loads no plotting, design or
MF4 library (their imports are most of a run's peak memory, issue 13; the figures are in
benchmarks/bench_memory.py). A module-set check, not a memory figure. ``--mf4`` without
asammdf installed is one line and exit 2, before anything is written."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "open_loop_step_9v.toml"
HEAVY = ("matplotlib", "control", "scipy.signal", "scipy.optimize", "asammdf", "pandas", "pyarrow", "can")
CODE = (
    "import json, sys\n"
    "from smartbrake.cli import main\n"
    "code = main(['run', *sys.argv[1:]])\n"
    f"print(json.dumps([code, sorted(m for m in {HEAVY!r} if m in sys.modules)]))\n"
)


def _run(*args: str) -> tuple[int, list[str]]:
    proc = subprocess.run([sys.executable, "-c", CODE, *args], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    code, loaded = json.loads(proc.stdout.strip().splitlines()[-1])
    return code, loaded


def test_a_simulation_run_without_plots_imports_no_heavy_library(tmp_path: Path) -> None:
    code, loaded = _run(str(SCENARIO), "-o", str(tmp_path / "bare"), "--no-plots")
    assert code == 0
    assert loaded == []
    folder = tmp_path / "bare" / "open-loop-step-9V"
    assert (folder / "timeseries.csv").is_file()
    assert not (folder / "timeseries.mf4").exists()  # MF4 on request only


@pytest.mark.parametrize("verb", ["run", "sweep"])
def test_mf4_without_asammdf_is_one_line_and_exit_2_before_anything_is_written(verb: str, tmp_path: Path) -> None:
    blocked = ("import sys; sys.modules['asammdf'] = None; from smartbrake.cli import main; "
               f"sys.exit(main([{verb!r}, *sys.argv[1:]]))")
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-c", blocked, str(SCENARIO), "-o", str(out), "--mf4"],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [f"smartbrake {verb}: --mf4: needs asammdf; pip install 'smartbrake[mf4]'"]
    assert not out.exists()


def test_the_check_sees_the_plots_import_matplotlib(tmp_path: Path) -> None:
    """The same run with its plots does load matplotlib (and only for them)."""
    code, loaded = _run(str(SCENARIO), "-o", str(tmp_path / "plots"))
    assert code == 0
    assert loaded == ["matplotlib"]
