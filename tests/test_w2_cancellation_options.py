"""``benchmarks/w2_cancellation.py`` (and ``w2_voltage_bound.py``) measures the FMUs of the current sources by default: the FMU
cache's (what ``make fmus`` and the tests use), not ``build/fmu``, which a C change leaves stale; its ``--set``
of controller parameters (e.g. the AFC, ``controller.w2_afc=1``) is typed as smartbrake's."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from w2_cancellation import controller_settings, main, options
from w2_voltage_bound import parse

from smartbrake.fmu_src import fmu_cache


def test_the_default_fmu_folder_is_the_cache_of_the_current_sources() -> None:
    folder = options([]).fmu_dir
    for model in (fmu_cache.PLANT, fmu_cache.CONTROLLER):
        assert folder / f"{model}.fmu" == fmu_cache.fmu(model)
    assert options(["--fmu-dir", "elsewhere"]).fmu_dir == Path("elsewhere")
    assert parse([])[0] == folder  # w2_voltage_bound.py's, the same


def test_set_types_controller_parameters_of_the_mode_2_runs() -> None:
    controller = options([]).fmu_dir / "BrakeController.fmu"
    assert controller_settings(["controller.w2_afc=1", "controller.adapt_gain=0.002"], controller) == {
        "w2_afc": 1, "adapt_gain": 0.002}


@pytest.mark.parametrize(("argv", "message"), [
    (["--adaptive", "--set", "plant.k_pc=3"], "--set 'plant.k_pc=3': only controller parameters of the mode-2 runs"),
    (["--adaptive", "--set", "controller.w2_afc=3"], "controller.w2_afc = 3 is outside BrakeController.fmu's range [0, 2]"),
    (["--adaptive", "--set", "controller.w2_afx=1"], "BrakeController.fmu has no variable 'w2_afx'"),
    (["--set", "controller.w2_afc=1"], "--set: only with --adaptive"),
])
def test_bad_settings_exit_2_in_one_line(argv: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and err.startswith("w2_cancellation.py: ") and message in err
