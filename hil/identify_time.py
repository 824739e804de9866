"""The time axis the fit of ``smartbrake identify`` simulates the plant on.

A lock-step log (and a simulated run's) holds each command for exactly one period: the
fit simulates the plant on the log's own rows, one step per row, and row ``k``'s feedback
is the plant at row ``k + feedback_shift``.

A real-time log also says when each command was really sent
(:attr:`~smartbrake.hil.identify_log.PlantLog.sent`: a BLF's ValveCommand frame times, a
CSV's ``plant.command_sent``): a master that stalls holds one command for several periods
and then sends the next ones closer together, or skips periods. The rig is assumed to do
what the DBC lets one assume and no more: it **applies each command when it arrives**,
and the bus takes the same time for every frame (a constant latency is one more part of
the dead time, which the fit finds). So the valve voltage is piecewise constant on the
real time axis, each command held from its send time to the next one's, and a row's
feedback is the plant at its command's send time (``--sampled on-arrival``) or one period
after it (``after-period``). The plant is simulated on a grid of :data:`SUBSTEPS` steps a
period, each send time rounded to the nearest grid point (0.05 ms at most at 1 kHz).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np

from smartbrake.hil.identify_log import PlantLog

#: Grid steps per period on which a real-time log's plant is simulated.
SUBSTEPS: Final = 10


@dataclass(frozen=True)
class TimeAxis:
    """The grid the plant is simulated on, and where each log row's feedback is on it."""

    step: float  # s
    u_v: np.ndarray  # V, the command in force over each grid step
    shaft_speed: np.ndarray  # rad/s, over each grid step
    rows: np.ndarray  # the grid point of each row's feedback (int)

    def theta(self) -> np.ndarray:
        """The shaft angle at each grid point (rad), from 0: the speed held over each step."""
        return np.concatenate(([0.0], np.cumsum(self.shaft_speed[:-1]) * self.step))

    def points(self, n: int) -> int:
        """Grid points to simulate for the feedback of the first ``n`` rows."""
        return int(self.rows[n - 1]) + 1


def time_axis(log: PlantLog) -> TimeAxis:
    """The log's own rows (no send times) or the real time axis (see the module docstring)."""
    n = len(log.t) - log.feedback_shift  # rows whose feedback the log holds a whole period of input for
    if log.sent is None:
        return TimeAxis(log.step, log.u_v, log.shaft_speed, np.arange(n) + log.feedback_shift)
    q = log.step / SUBSTEPS
    start = np.maximum.accumulate(np.rint((log.sent - log.sent[0]) / q).astype(np.int64))  # arrival grid points
    rows = start[:n] + log.feedback_shift * SUBSTEPS
    in_force = np.searchsorted(start, np.arange(int(rows[-1]) + 1), side="right") - 1  # the command at each point
    return TimeAxis(q, log.u_v[in_force], log.shaft_speed[in_force], rows)
