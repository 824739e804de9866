"""``benchmarks/w2_cancellation.py`` (and ``w2_voltage_bound.py``) measures the FMUs of the current sources by default: the FMU
cache's (what ``make fmus`` and the tests use), not ``build/fmu``, which a C change leaves stale."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from w2_cancellation import options
from w2_voltage_bound import parse

from smartbrake.fmu_src import fmu_cache


def test_the_default_fmu_folder_is_the_cache_of_the_current_sources() -> None:
    folder = options([]).fmu_dir
    for model in (fmu_cache.PLANT, fmu_cache.CONTROLLER):
        assert folder / f"{model}.fmu" == fmu_cache.fmu(model)
    assert options(["--fmu-dir", "elsewhere"]).fmu_dir == Path("elsewhere")
    assert parse([])[0] == folder  # w2_voltage_bound.py's, the same
