"""The run's MF4 file (scenarios/mf4.py) read back by asammdf, and against asammdf's own file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from asammdf import MDF, Signal

from smartbrake.scenarios.mf4 import write_mf4

COLUMNS = ["time", "plant.p_c", "controller.u_v", "input.flag"]
UNITS = {"time": "s", "plant.p_c": "Pa", "controller.u_v": "V"}


def _rows(n: int = 1001) -> np.ndarray:
    t = np.arange(n) * 1e-3
    rng = np.random.default_rng(7)
    return np.column_stack([t, 0.7e6 * np.sin(40 * t) + rng.normal(size=n), rng.uniform(0, 10, n),
                            np.where(t > 0.5, np.nan, -0.0)])


def _read(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray, str]]:
    with MDF(str(path)) as mdf:
        return {name: (s.samples.copy(), s.timestamps.copy(), str(s.unit or ""))
                for name in mdf.channels_db for s in [mdf.get(name)]}


def test_asammdf_reads_every_channel_bit_for_bit_with_its_unit(tmp_path: Path) -> None:
    rows = _rows()
    path = write_mf4(tmp_path / "run.mf4", COLUMNS, UNITS, rows)
    with MDF(str(path)) as mdf:
        assert mdf.version == "4.10"
        assert list(mdf.channels_db) == COLUMNS
        assert mdf.get_master(0).tobytes() == rows[:, 0].tobytes()
    for i, (name, (samples, timestamps, unit)) in enumerate(_read(path).items()):
        assert samples.dtype == np.float64
        assert samples.tobytes() == rows[:, i].tobytes(), name  # NaN and -0.0 included
        assert timestamps.tobytes() == rows[:, 0].tobytes(), name
        assert unit == UNITS.get(name, ""), name


def test_the_file_reads_as_asammdf_own_file_of_the_same_rows(tmp_path: Path) -> None:
    """An independent writer: asammdf's file of the same signals reads back the same."""
    rows = _rows(257)
    ours = _read(write_mf4(tmp_path / "ours.mf4", COLUMNS, UNITS, rows))
    theirs_path = tmp_path / "theirs.mf4"
    mdf = MDF(version="4.10")
    mdf.append([Signal(samples=rows[:, i], timestamps=rows[:, 0], name=c, unit=UNITS.get(c, ""))
                for i, c in enumerate(COLUMNS) if c != "time"])
    mdf.save(theirs_path, overwrite=True)
    mdf.close()
    theirs = _read(theirs_path)
    assert ours.keys() == theirs.keys()
    for name in COLUMNS:
        for a, b in zip(ours[name][:2], theirs[name][:2], strict=True):
            np.testing.assert_array_equal(a, b, err_msg=name)
        assert ours[name][2] == theirs[name][2], name


def test_rows_that_do_not_fit_the_columns_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="do not fit 4 columns"):
        write_mf4(tmp_path / "bad.mf4", COLUMNS, UNITS, np.zeros((3, 3)))
