"""The logged run that ``smartbrake identify`` fits: valve command, shaft speed, p_o and p_c.

A run's ``timeseries.csv`` (header ``name [unit]``, as :mod:`smartbrake.scenarios.report`
writes it) or ``timeseries.mf4`` (asammdf) holds, per communication step ``t_k``,

* ``controller.u_v`` [V]: the valve command the master sent at ``t_k``; on a row whose
  send failed (a rig run's ``plant.command_sent`` is NaN there) the rig kept the command
  before, which the rig slot's ``plant.u_v_sent`` [V] records, and which that row takes
  (a real-time log without ``plant.u_v_sent``, an older one, repeats the row before's);
* ``input.shaft_speed`` [rad/s]: the shaft speed set point (the rig's servo runs at it), or
  ``plant.shaft_speed``, the rig's measurement, when there is no set point column;
  from a rig run both inputs are taken as the rig receives them (:func:`as_received`:
  DBC-quantized, the set point sent every 10 ms and held);
* ``plant.p_c``, ``plant.p_o`` [Pa]: the newest feedback at ``t_k``;
* ``plant.echo_step`` (a rig run): the step of the command that feedback echoes, and
  ``plant.loop_delay`` [s], its age when it came;
* ``plant.command_sent`` [s] (a real-time rig run): when the row's command was sent, the
  real time axis the fit simulates on (:mod:`smartbrake.hil.identify_time`).

A rig run's feedback goes back on the row of the command it echoes, and the rows'
:attr:`PlantLog.feedback_shift` is when the rig samples (lock-step, which a CSV shows by a
loop delay of exactly one period on every row, or as stated): the one rule of
:mod:`smartbrake.hil.identify_align`, for a CSV, an MF4 and a BLF alike. The fit's dead
time is then the valve's, not the link's. A rig CSV without ``plant.echo_step`` (an older
log) is taken as each row's feedback answering its own command, as in lock-step.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smartbrake.errors import InputError
from smartbrake.hil.codec import quantize
from smartbrake.hil.identify_align import SAMPLED, Sampled, by_command, feedback_shift
from smartbrake.hil.identify_blf import SENT, UNITS, read_blf

#: The rig slot's record of the valve voltage that went out (``controller.u_v`` is the wish).
U_SENT = "plant.u_v_sent"
#: Column names tried for each signal, first match wins.
COLUMNS: dict[str, tuple[str, ...]] = {
    "u_v": ("controller.u_v", "plant.u_v", "u_v"),
    "shaft_speed": ("input.shaft_speed", "plant.shaft_speed", "shaft_speed"),
    "p_c": ("plant.p_c", "p_c"),
    "p_o": ("plant.p_o", "p_o"),
}
#: The rig slot sends RigSetpoint every 10 ms (ValveCommand every period), s.
SETPOINT_PERIOD = 0.01
#: Periods after the valve command of its row at which a shaft speed set point acts on the
#: emulator's plant: found by matching an emulator log with the FMU at its known (hidden)
#: parameters, which leaves the noise level (2 kPa) in every segment with 1 and about
#: 3 kPa at 200 and 400 rpm with 0 or 2.
SETPOINT_DELAY = 1
#: What the rig slot clips each input to before it sends it.
SIGNAL_LIMITS = {"ValveVoltage": (0.0, 10.0), "ShaftSpeedSetpoint": (-150.0, 150.0)}


@dataclass(frozen=True)
class PlantLog:
    """One run, on a uniform time grid (SI units)."""

    source: str
    t: np.ndarray  # s
    u_v: np.ndarray  # V, the command sent at t_k
    shaft_speed: np.ndarray  # rad/s
    p_c: np.ndarray  # Pa, measured
    p_o: np.ndarray  # Pa, measured
    feedback_shift: int  # the feedback at t_k is the plant's state at t_(k + feedback_shift)
    #: s, when each row's command was really sent, from the first row's (a real-time log);
    #: ``None``: each command held exactly one period (lock-step, a simulated run).
    #: :mod:`smartbrake.hil.identify_time` simulates the plant on these times.
    sent: np.ndarray | None = None

    @property
    def step(self) -> float:
        """The sample period, s."""
        return float(self.t[1] - self.t[0])

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def theta(self) -> np.ndarray:
        """The shaft angle at t_k (rad), from 0 at the start: the speed held over each step."""
        return np.concatenate(([0.0], np.cumsum(self.shaft_speed[:-1]) * self.step))


def _split_header(name: str) -> tuple[str, str]:
    if name.endswith("]") and " [" in name:
        base, unit = name[:-1].split(" [", 1)
        return base, unit
    return name, ""


def _read_csv(path: Path) -> dict[str, tuple[np.ndarray, str]]:
    """The log's columns by name, each with its unit; a bad row is named by its line."""
    rows: list[list[float]] = []
    try:
        with path.open(newline="") as f:
            reader = csv.reader(f)
            header = next(reader)
            for row in reader:
                if not row:
                    continue
                if len(row) != len(header):
                    raise InputError(f"{path}, line {reader.line_num}: {len(row)} cells, "
                                     f"the header has {len(header)} columns")
                try:
                    rows.append([float(cell) for cell in row])
                except ValueError:
                    column, cell = next((h, c) for h, c in zip(header, row) if not _is_number(c))
                    raise InputError(f"{path}, line {reader.line_num}: {column!r} is {cell!r}, "
                                     "not a number") from None
    except (OSError, StopIteration, csv.Error) as exc:
        raise InputError(f"{path}: cannot read the log ({str(exc) or 'the file is empty'})") from None
    if not rows:
        raise InputError(f"{path}: the log has a header and no rows")
    data = np.array(rows)
    return {base: (data[:, i], unit) for i, (base, unit) in enumerate(map(_split_header, header))}


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _read_mf4(path: Path) -> dict[str, tuple[np.ndarray, str]]:
    try:
        from asammdf import MDF  # optional, heavy
    except ImportError:
        raise InputError(f"{path}: reading MF4 needs asammdf (pip install asammdf), or give the run's timeseries.csv") from None
    columns: dict[str, tuple[np.ndarray, str]] = {}
    with MDF(str(path)) as mdf:
        for name in mdf.channels_db:
            signal = mdf.get(name)
            columns[name] = (np.asarray(signal.samples, dtype=float), str(signal.unit or ""))
            if "time" not in columns:
                columns["time"] = (np.asarray(signal.timestamps, dtype=float), "s")
    return columns


def _pick(columns: dict[str, tuple[np.ndarray, str]], what: str, path: Path) -> np.ndarray:
    for name in COLUMNS[what]:
        if name in columns:
            values, unit = columns[name]
            if unit and unit != UNITS[what]:
                raise InputError(f"{path}: column {name!r} is in {unit!r}, expected {UNITS[what]!r}")
            return values
    raise InputError(f"{path}: no {what} column (looked for {', '.join(COLUMNS[what])})")


def kept_on_failed_sends(wish: np.ndarray, kept: np.ndarray, sent: np.ndarray) -> np.ndarray:
    """The valve voltage the rig had on each row: the controller's (``wish``), except on a row
    whose send failed (``sent`` NaN after the first send time), which has the voltage the rig
    kept (``kept``: ``plant.u_v_sent``).

    (Elsewhere both carry the same command, but the CSV's six significant digits of
    ``controller.u_v`` round a value within 5 uV of half a DBC quantum to the wrong side: a
    quantum (0.2 mV) off on 151 of the 13001 rows of a lock-step excitation run. The shipped
    fits (``scenarios/identified/``) were made from ``controller.u_v``; reading
    ``plant.u_v_sent`` throughout moved hidden plant 1's fit by up to 0.09 %, its w2 harmonics.)
    """
    out = np.array(wish, dtype=float)
    known = np.flatnonzero(np.isfinite(sent))
    if known.size:
        failed = ~np.isfinite(sent)
        failed[:known[0]] = False  # the link's start row: before the first command
        out[failed] = kept[failed]
    return out


def as_received(values: np.ndarray, message: str, signal: str, every: int, delay: int) -> np.ndarray:
    """What the rig's plant gets of a logged input: sent every ``every`` periods and held,
    DBC-quantized, acting ``delay`` periods after the valve command of the same row."""
    acting = (np.maximum(np.arange(len(values)) - delay, 0) // every) * every  # the row whose value acts
    held = values[acting]
    levels, inverse = np.unique(np.clip(held, *SIGNAL_LIMITS[signal]), return_inverse=True)
    return np.array([quantize(message, signal, float(v)) for v in levels])[inverse]


def _rig_rows(columns: dict[str, tuple[np.ndarray, str]], step: float) -> tuple[np.ndarray, bool]:
    """A rig CSV's feedback echoes (the row of each row's echoed command, -1: none of the
    run's) and whether it is lock-step's (every loop delay exactly one period)."""
    n = len(columns["time"][0])
    delays = columns["plant.loop_delay"][0][1:]  # row 0: the link's start
    lockstep = bool(delays.size) and bool(np.all(np.abs(delays - step) <= 1e-9 * step))
    if "plant.echo_step" not in columns:
        return np.arange(n), lockstep
    echo = columns["plant.echo_step"][0]
    # row k + 1 holds the command of step k and the feedback in use after it
    return np.where(np.isfinite(echo) & (echo >= 0), np.nan_to_num(echo) + 1, -1).astype(np.int64), lockstep


def read_log(path: Path, dbc: Path | None = None, sampled: Sampled | None = None) -> PlantLog:
    """The log of one run, from its ``timeseries.csv``, ``timeseries.mf4`` or CAN log
    (``can.blf``, decoded through ``dbc``: :mod:`smartbrake.hil.identify_blf`).
    ``sampled``: when the rig samples the feedback of a real-time run
    (:data:`~smartbrake.hil.identify_align.SAMPLED`; default ``on-arrival``).

    Raises
    ------
    InputError
        Unreadable file, a missing column, a wrong unit, a non-uniform time grid or too
        short a log, a BLF without its DBC, ``sampled`` for a simulated run's log or
        against what a lock-step log shows (named in the message).
    """
    if sampled is not None and sampled not in SAMPLED:
        raise InputError(f"--sampled {sampled}: use {' or '.join(SAMPLED)}")
    if not path.is_file():
        raise InputError(f"{path}: no such log file")
    suffix = path.suffix.lower()
    lockstep = False
    if suffix == ".blf":
        if dbc is None:
            raise InputError(f"{path}: a BLF log is decoded through the rig's DBC: give --dbc FILE "
                             "(the shipped one is hil/brake_rig.dbc)")
        columns, lockstep = read_blf(path, dbc)
    elif dbc is not None:
        raise InputError(f"--dbc: only a BLF log is decoded through a DBC, not {path.name}")
    else:
        columns = _read_mf4(path) if suffix == ".mf4" else _read_csv(path)
    if "time" not in columns:
        raise InputError(f"{path}: no time column")
    t = columns["time"][0]
    if len(t) < 100:
        raise InputError(f"{path}: {len(t)} samples; the fit needs at least 100")
    h = np.diff(t)
    if not np.all(np.isfinite(t)) or np.any(np.abs(h - h[0]) > 1e-6 * h[0]) or h[0] <= 0:
        raise InputError(f"{path}: the time column is not a uniform grid")
    signals = {what: _pick(columns, what, path) for what in COLUMNS}
    if U_SENT in columns and SENT in columns:
        signals["u_v"] = kept_on_failed_sends(signals["u_v"], columns[U_SENT][0], columns[SENT][0])
    for what, values in signals.items():
        if not np.all(np.isfinite(values)):
            raise InputError(f"{path}: column {what} has values that are not finite")
    rig = suffix == ".blf" or "plant.loop_delay" in columns
    if not rig:
        if sampled is not None:
            raise InputError(f"--sampled: {path} is a simulated run's log (no rig feedback): its p_c and p_o are "
                             "the plant's at each row")
        shift = 0
    if "plant.loop_delay" in columns:
        echo_rows, lockstep = _rig_rows(columns, float(h[0]))
        n = len(t)
        p_c, p_o, n = by_command(n, echo_rows, signals["p_c"], signals["p_o"], signals["p_c"], signals["p_o"])
        if n < 100:
            raise InputError(f"{path}: {n} rows answered by the rig's feedback; the fit needs at least 100")
        t = t[:n]
        signals = {what: values[:n] for what, values in signals.items()} | {"p_c": p_c, "p_o": p_o}
        signals["u_v"] = as_received(signals["u_v"], "ValveCommand", "ValveVoltage", 1, 0)
        signals["shaft_speed"] = as_received(signals["shaft_speed"], "RigSetpoint", "ShaftSpeedSetpoint",
                                             round(SETPOINT_PERIOD / float(h[0])), SETPOINT_DELAY)
    if rig:
        if lockstep and sampled not in (None, "after-period"):
            raise InputError(f"--sampled {sampled}: {path} is a lock-step run's log, whose emulator samples one "
                             "period after each command (after-period)")
        shift = feedback_shift(lockstep, sampled)
    sent = None
    if rig and not lockstep and SENT in columns:  # a real-time log that holds when each command went out
        times, unit = columns[SENT]
        if unit and unit != "s":
            raise InputError(f"{path}: column {SENT!r} is in {unit!r}, expected 's'")
        sent, signals["u_v"] = send_times(times[:len(t)], signals["u_v"], float(h[0]), path)
    return PlantLog(str(path), t - t[0], signals["u_v"], signals["shaft_speed"], signals["p_c"], signals["p_o"],
                    shift, sent)


def send_times(sent: np.ndarray, u_v: np.ndarray, step: float, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Each row's send time (s, from the first row's) and the voltage the rig held from then.

    A row without a send time before the first one (the link's start) is taken as one period
    before the next; a later one is a send that failed: the rig kept the row before's
    command (the voltage repeats), and its time is between its neighbours'.
    """
    times, u = np.array(sent, dtype=float), np.array(u_v, dtype=float)
    known = np.flatnonzero(np.isfinite(times))
    if not known.size:
        raise InputError(f"{path}: column {SENT!r} holds no send time")
    first = int(known[0])
    times[:first] = times[first] - step * np.arange(first, 0, -1)
    for i in np.flatnonzero(~np.isfinite(times)):
        u[i] = u[i - 1]
    times = np.interp(np.arange(len(times)), np.flatnonzero(np.isfinite(times)), times[np.isfinite(times)])
    span, paced = times[-1] - times[0], (len(times) - 1) * step
    if not span >= 0.5 * paced:  # a paced master sends command k no earlier than k periods after the first
        raise InputError(f"{path}: the {len(times)} commands' send times ({SENT}) span {span:g} s, not the "
                         f"{paced:g} s of their periods at least: not the times they were sent at")
    return times - times[0], u
