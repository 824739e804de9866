"""``--hidden-plant SEED`` on the command lines that start the emulator (``smartbrake hil``,
``smartbrake rig``): the plant a scenario's ``[plant] hidden_plant = SEED`` gives.

Lock-step runs on the virtual bus, so the comparisons are exact and timing-free.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from smartbrake.cli import main
from smartbrake.fmu_src.plant_defaults import K_DC
from smartbrake.hil.hidden_plant import hidden_plant

SEED = 3


def caliper_pressure(folder: Path) -> np.ndarray:
    with (folder / "run.csv").open(newline="") as f:
        rows = list(csv.reader(f))
    column = rows[0].index("plant.p_c [Pa]")
    return np.array([float(r[column]) for r in rows[1:]])


def hil(out: Path, *args: str) -> np.ndarray:
    assert main(["hil", "--lockstep", "--transport", "virtual", "--duration", "0.6", "-o", str(out), *args]) == 0
    return caliper_pressure(out)


def test_hil_hidden_plant_is_the_plant_of_its_seed(tmp_path: Path) -> None:
    """The same run as with every hidden value given by --set plant.NAME=VALUE, and not the paper's plant."""
    hidden = hil(tmp_path / "hidden", "--hidden-plant", str(SEED))
    explicit = [a for name, value in hidden_plant(SEED).items() for a in ("--set", f"plant.{name}={value}")]
    assert np.array_equal(hidden, hil(tmp_path / "explicit", *explicit))
    nominal = hil(tmp_path / "nominal")
    assert np.max(np.abs(hidden - nominal)) > 10e3  # Pa: the hidden k_dc is 7 % above the paper's, k_pc 17 % below
    # --set overrides one value of the hidden plant
    overridden = hil(tmp_path / "overridden", "--hidden-plant", str(SEED), "--set", f"plant.k_dc={K_DC}")
    assert not np.array_equal(overridden, hidden) and not np.array_equal(overridden, nominal)


@pytest.mark.parametrize("verb", ["hil", "rig"])
def test_hidden_plant_option_is_in_the_help_with_its_meaning(verb: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main([verb, "--help"])
    assert done.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--hidden-plant SEED" in text
    assert "[plant] hidden_plant = SEED" in text and "within +-30 %" in text


@pytest.mark.parametrize(("verb", "args", "message"), [
    ("hil", ["--hidden-plant", "-1"], "--hidden-plant: -1 is not a seed (must be >= 0)"),
    ("rig", ["--hidden-plant", "seven"], "--hidden-plant: 'seven' is not a seed"),
    ("hil", ["--interface", "virtual", "--hidden-plant", "2"], "--hidden-plant: a plant of the built-in emulator"),
])
def test_a_bad_hidden_plant_is_one_line_and_exit_2(verb: str, args: list[str], message: str, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    assert main([verb, "-o", str(tmp_path), *args] if verb == "hil" else [verb, *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
