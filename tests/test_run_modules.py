"""What a simulation run imports: `smartbrake run` without plots loads no plotting, design or
MF4 library (their imports are most of a run's peak memory, issue 13; the figures are in
benchmarks/bench_memory.py). A module-set check, not a memory figure."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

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
    assert (tmp_path / "bare" / "open-loop-step-9V" / "timeseries.mf4").is_file()


def test_the_check_sees_the_plots_import_matplotlib(tmp_path: Path) -> None:
    """The same run with its plots does load matplotlib (and only for them)."""
    code, loaded = _run(str(SCENARIO), "-o", str(tmp_path / "plots"))
    assert code == 0
    assert loaded == ["matplotlib"]
