"""Mode 2's Python reference replayed through a closed-loop run's recorded inputs, for the tests
that check the C FMU against it tick for tick (row k of a record holds the outputs of the
reference's tick k - 1)."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smartbrake.controller.cancellation import Mode2Design
from smartbrake.controller.reference_mode2 import Mode2Reference

MPA = 1e6


@dataclass(frozen=True)
class Replay:
    """The reference after the last tick, and per tick its correction c, the AFC's U_1 and u_v."""

    ref: Mode2Reference
    c: np.ndarray
    u1: np.ndarray
    u_v: np.ndarray


def replayed(m2: Mode2Design, r, speed: str = "input.shaft_speed", feedback_age: str | None = None) -> Replay:
    """The Python reference ticked through a run's recorded inputs (the shaft speed the controller
    got from column ``speed``, the feedback age from column ``feedback_age``, else 0)."""
    ref = Mode2Reference(m2)
    age = r[feedback_age] if feedback_age else np.zeros(len(r["plant.p_c"]))
    c, u1, u_v = [], [], []
    for p_ref, p_c, p_o, w, a in zip(r["input.p_ref"], r["plant.p_c"], r["plant.p_o"], r[speed], age, strict=True):
        u_v.append(ref.tick(p_ref / MPA, p_c / MPA, p_o / MPA, w, a))
        c.append(ref.correction)
        u1.append(ref.afc)
    return Replay(ref, np.array(c), np.array(u1), np.array(u_v))


def assert_ticks_as(r, column: str, reference: np.ndarray, u_v: np.ndarray) -> None:
    """The FMU's complex output ``column`` (``controller.{column}_re``/``_im``) and u_v equal the
    reference's on every tick, to 1e-9."""
    fmu = r[f"controller.{column}_re"] + 1j * r[f"controller.{column}_im"]
    assert np.max(np.abs(fmu[1:] - reference[:-1])) < 1e-9
    assert np.max(np.abs(r["controller.u_v"][1:] - u_v[:-1])) < 1e-9


def timeseries(folder: Path) -> dict[str, np.ndarray]:
    """A run's ``timeseries.csv`` (in a folder below ``folder``) by column name (units dropped)."""
    path = next(folder.glob("*/timeseries.csv"))
    with path.open() as f:
        header = next(csv.reader(f))
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return {name.split(" [")[0]: data[:, i] for i, name in enumerate(header)}
