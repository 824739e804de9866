"""A rig run's CAN log (BLF) as the log ``smartbrake identify`` fits, decoded through the DBC.

The frames the master sent and received, in the order the BLF holds them, give one row per
ValveCommand (the master's period):

* ``u_v``: the command's ``ValveVoltage`` (a send that failed is an error frame: the rig
  kept the previous command, so its row repeats it);
* ``shaft_speed``: the newest ``RigSetpoint.ShaftSpeedSetpoint`` sent before the
  ValveCommand :data:`SETPOINT_DELAY` rows earlier (the
  alignment :func:`~smartbrake.hil.identify_log.as_received` gives a ``timeseries.csv``);
* ``p_c``, ``p_o``: the newest ``RigFeedback`` received before the row's ValveCommand (what
  the master's ``plant.p_c`` and ``plant.p_o`` hold at that step);
* the loop delay: rows between a feedback's ``EchoSequence`` and its row, as
  ``plant.loop_delay`` in the CSV.

The period is the DBC's ``GenMsgCycleTime`` of ValveCommand: a lock-step run's frame times
are the wall clock of a paced-by-nothing loop and say nothing about it. The values are the
DBC's (its resolution), exactly as the master decoded them, so a lock-step run's BLF and its
``timeseries.csv`` give the same log.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import cast

import can
import cantools
import numpy as np
from cantools.database import Database, Message

from smartbrake.errors import InputError

#: The feedback that answers a command is the plant's state at the next sample of a
#: simulation that applies the command at its row: :attr:`PlantLog.feedback_shift` of a BLF log.
FEEDBACK_SHIFT = 1
#: The unit each signal must have in the log.
UNITS = {"u_v": "V", "shaft_speed": "rad/s", "p_c": "Pa", "p_o": "Pa", "loop_delay": "s"}
#: (message, signal, the unit it must have): what the BLF reader decodes.
NEEDED = {
    "u_v": ("ValveCommand", "ValveVoltage", UNITS["u_v"]),
    "sequence": ("ValveCommand", "Sequence", ""),
    "shaft_speed": ("RigSetpoint", "ShaftSpeedSetpoint", UNITS["shaft_speed"]),
    "p_c": ("RigFeedback", "CaliperPressure", UNITS["p_c"]),
    "p_o": ("RigFeedback", "OutletPressure", UNITS["p_o"]),
    "echo": ("RigFeedback", "EchoSequence", ""),
}
#: Rows a log needs (as for a CSV).
MIN_ROWS = 100


def load_dbc(path: Path) -> Database:
    """The DBC, with every message and signal the reader needs (one-line errors)."""
    if not path.is_file():
        raise InputError(f"--dbc: {path}: no such file")
    try:
        db = cantools.database.load_file(str(path), strict=True)
    except (OSError, cantools.database.UnsupportedDatabaseFormatError, ValueError) as exc:
        raise InputError(f"--dbc: {path}: not a DBC cantools can read ({str(exc).splitlines()[0]})") from None
    if not isinstance(db, Database):
        raise InputError(f"--dbc: {path}: not a CAN database")
    for message_name, signal_name, unit in NEEDED.values():
        try:
            signal = db.get_message_by_name(message_name).get_signal_by_name(signal_name)
        except KeyError:
            raise InputError(f"--dbc: {path}: no signal {message_name}.{signal_name}") from None
        if unit and (signal.unit or "") != unit:
            raise InputError(f"--dbc: {path}: {message_name}.{signal_name} is in {signal.unit!r}, expected {unit!r}")
    return db


def period(db: Database, path: Path) -> float:
    """The master's period, s: ValveCommand's ``GenMsgCycleTime`` (ms) in the DBC."""
    message = db.get_message_by_name("ValveCommand")
    cycle = message.cycle_time
    if not cycle or cycle <= 0:
        raise InputError(f"--dbc: {path}: ValveCommand has no GenMsgCycleTime (the master's period)")
    return float(cycle) * 1e-3


def _decode(message: Message, data: bytes) -> dict[str, float]:
    return {k: float(v) for k, v in cast("dict[str, float]", message.decode(data, decode_choices=False)).items()}


def read_blf(path: Path, dbc: Path) -> dict[str, tuple[np.ndarray, str]]:
    """The columns of a BLF log: ``time`` and the signals of :data:`NEEDED`, one row per command.

    Raises
    ------
    InputError
        An unreadable BLF or DBC, a DBC without a needed signal, a log without ValveCommand,
        RigSetpoint or RigFeedback frames, a rig in its safe state during the run, or fewer
        than :data:`MIN_ROWS` commands.
    """
    db = load_dbc(dbc)
    step = period(db, dbc)
    command, setpoint, feedback = (db.get_message_by_name(n) for n in ("ValveCommand", "RigSetpoint", "RigFeedback"))
    u_v: list[float] = []
    enabled: list[bool] = []
    sent_speed: list[float] = []  # the newest set point sent before each row's command
    answer: list[tuple[float, float] | None] = []  # the first feedback echoing each row's command
    row_of_sequence: dict[int, int] = {}
    speed = math.nan
    first_speed: float | None = None
    try:
        with can.BLFReader(str(path)) as reader:
            for frame in reader:
                fid, data = frame.arbitration_id, bytes(frame.data)
                if fid == command.frame_id and not frame.is_rx:
                    if frame.is_error_frame:  # not sent: the rig kept the previous command
                        u_v.append(u_v[-1] if u_v else math.nan)
                        enabled.append(enabled[-1] if enabled else False)
                    else:
                        values = _decode(command, data)
                        u_v.append(values[NEEDED["u_v"][1]])
                        enabled.append(bool(values.get("Enable", 1)))
                        row_of_sequence[int(values[NEEDED["sequence"][1]])] = len(answer)
                    sent_speed.append(speed)
                    answer.append(None)
                elif fid == setpoint.frame_id and not frame.is_rx and not frame.is_error_frame:
                    speed = _decode(setpoint, data)[NEEDED["shaft_speed"][1]]
                    first_speed = speed if first_speed is None else first_speed
                elif fid == feedback.frame_id and frame.is_rx and not frame.is_error_frame:
                    values = _decode(feedback, data)
                    row = row_of_sequence.pop(int(values[NEEDED["echo"][1]]), None)
                    if row is not None and answer[row] is None:
                        answer[row] = (values[NEEDED["p_c"][1]], values[NEEDED["p_o"][1]])
    except (OSError, ValueError, can.CanError) as exc:
        raise InputError(f"{path}: cannot read the BLF log ({exc})") from None
    on = np.flatnonzero(np.array(enabled, dtype=bool))
    if len(on) < MIN_ROWS:
        raise InputError(f"{path}: {len(on)} enabled ValveCommand frames (id {command.frame_id:#x}); the fit needs "
                         f"at least {MIN_ROWS}")
    run = slice(int(on[0]), int(on[-1]) + 1)  # the run: from the first enabled command to the last
    if not all(enabled[run]):
        safe = int(on[0]) + enabled[run].index(False)
        raise InputError(f"{path}: the rig was in its safe state (ValveCommand Enable = 0) at {safe * step:g} s "
                         "of the log, inside the run: not an open-loop excitation run")
    if first_speed is None:
        raise InputError(f"{path}: no RigSetpoint frame (id {setpoint.frame_id:#x}): no shaft speed in the log")
    answers = answer[run]
    if all(a is None for a in answers):
        raise InputError(f"{path}: no RigFeedback frame (id {feedback.frame_id:#x}) answers a ValveCommand: "
                         "no pressures in the log")
    # a command without an answer (a lost frame): the pressures of the one before, as the master held them
    held = next(a for a in answers if a is not None)
    pressures = np.empty((2, len(answers)))
    for k, a in enumerate(answers):
        held = a or held
        pressures[:, k] = held
    # the set point sent before a command acts with it
    acting = np.array(sent_speed[run])
    acting[np.isnan(acting)] = first_speed  # commands sent before the first set point
    return {"time": (np.arange(len(answers)) * step, "s"), "u_v": (np.array(u_v[run]), UNITS["u_v"]),
            "shaft_speed": (acting, UNITS["shaft_speed"]), "p_c": (pressures[0], UNITS["p_c"]),
            "p_o": (pressures[1], UNITS["p_o"])}
