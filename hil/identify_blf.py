"""A rig run's CAN log (BLF) as the log ``smartbrake identify`` fits, decoded through the DBC.

The master logs every frame as it sends it and every received frame as it takes it in
(:class:`~smartbrake.hil.canlog.CanLog`), so the BLF's order is the order in which the
master saw them. Replayed in that order, the log gives one row per ValveCommand (the
master's period), the same row as the run's ``timeseries.csv`` one step later, in
lock-step and in real time alike, whatever the timing was:

* ``u_v``: the command's ``ValveVoltage`` (a send that failed is an error frame: the rig
  kept the previous command, so its row repeats it);
* ``shaft_speed``: the newest ``RigSetpoint.ShaftSpeedSetpoint`` sent before the
  ValveCommand :data:`SETPOINT_DELAY` rows earlier (the
  alignment :func:`~smartbrake.hil.identify_log.as_received` gives a ``timeseries.csv``);
* ``p_c``, ``p_o``: the first RigFeedback echoing the row's command (its answer) that the
  master accepts, judged as the master judges it (:class:`~smartbrake.hil.codec.Codec`:
  E2E and range checks, in the log's order; an echo of a sequence no logged command or
  emulator Reset carried, or of an older command than the one in use, is not used), put
  on its command's row by :func:`~smartbrake.hil.identify_align.by_command`, the rule a
  ``timeseries.csv`` follows with its ``plant.echo_step``: in lock-step and in real time
  alike, whenever the answer came. (A late frame, one past the run's loop-delay bound,
  is not used by the master either, and aborts the run: its row is the last.)
* lock-step or not: a lock-step run's log holds the emulator's EmulatorPeriodEnd frames.
* in real time, when each row's command went out: its frame's time (an error frame's:
  the rig kept the previous command from then on, the same voltage), the real time axis
  of :mod:`~smartbrake.hil.identify_time`.

The period is the DBC's ``GenMsgCycleTime`` of ValveCommand: a lock-step run's frame times
are the wall clock of a paced-by-nothing loop and say nothing about it. The values are the
DBC's (its resolution), exactly as the master decoded them.
"""

from __future__ import annotations

import math
from pathlib import Path

import can
import cantools
import numpy as np
from cantools.database import Database

from smartbrake.errors import InputError
from smartbrake.hil import emulator_control
from smartbrake.hil.codec import Codec, decode_numbers
from smartbrake.hil.identify_align import by_command
from smartbrake.hil.messages import RigFeedback
from smartbrake.logs import one_line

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
#: The column of each row's send time (s; a real-time log's), as a CSV names it.
SENT = "plant.command_sent"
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


def rig_codec(db: Database, path: Path) -> Codec:
    """The master's codec on the given DBC (its E2E attributes), to judge the feedback as the master did."""
    try:
        return Codec(database=db)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"--dbc: {path}: not the rig's DBC (no E2E layout of every rig message: {exc})") from None


def read_blf(path: Path, dbc: Path) -> tuple[dict[str, tuple[np.ndarray, str]], bool]:
    """The columns of a BLF log (``time`` and the signals of :data:`NEEDED`, one row per
    command) and whether it is a lock-step run's.

    Raises
    ------
    InputError
        An unreadable BLF or DBC, a DBC without a needed signal, a log without ValveCommand,
        RigSetpoint or RigFeedback frames, a rig in its safe state during the run, or fewer
        than :data:`MIN_ROWS` commands.
    """
    db = load_dbc(dbc)
    step = period(db, dbc)
    codec = rig_codec(db, dbc)
    command, setpoint, feedback = (db.get_message_by_name(n) for n in ("ValveCommand", "RigSetpoint", "RigFeedback"))
    reset = emulator_control.load_database().get_message_by_name(emulator_control.MESSAGE)
    reset_id, period_end_id = reset.frame_id, emulator_control.period_end_frame_id()
    lockstep = False
    u_v: list[float] = []
    sent: list[float] = []  # s, when each row's command went out (the frame's time)
    enabled: list[bool] = []
    sent_speed: list[float] = []  # the newest set point sent before each row's command
    answers: list[tuple[int, float, float]] = []  # (row of the command echoed, p_c, p_o) of each feedback used
    sent_order: dict[int, int] = {}  # sequence -> when its latest command (or Reset) went out, in send order
    sent_row: dict[int, int] = {}  # send order -> the row of that command (a Reset: none)
    in_use_order = -1  # send order of the command the feedback in use echoes
    sends = 0
    speed = math.nan
    first_speed: float | None = None
    try:
        with can.BLFReader(str(path)) as reader:
            for frame in reader:
                fid, data = frame.arbitration_id, bytes(frame.data)
                if frame.is_rx:
                    lockstep = lockstep or fid == period_end_id
                    rec = codec.decode(frame, 0)
                    value = None if rec is None else rec.value
                    if isinstance(value, RigFeedback):
                        order = sent_order.get(value.echo_sequence)
                        if order is not None and order >= in_use_order:
                            in_use_order = order
                            answers.append((sent_row.get(order, -1), value.caliper_pressure, value.outlet_pressure))
                elif fid == command.frame_id:
                    # a failed send's error frame holds its data: the master took its sequence as sent
                    values = decode_numbers(command, data)
                    sent_order[int(values[NEEDED["sequence"][1]])] = sends
                    sent_row[sends] = len(u_v)
                    sends += 1
                    sent.append(float(frame.timestamp))
                    if frame.is_error_frame:  # not sent: the rig kept the previous command
                        u_v.append(u_v[-1] if u_v else math.nan)
                        enabled.append(enabled[-1] if enabled else False)
                    else:
                        u_v.append(float(values[NEEDED["u_v"][1]]))
                        enabled.append(bool(values.get("Enable", 1)))
                    sent_speed.append(speed)
                elif fid == reset_id:
                    request = decode_numbers(reset, data)
                    if int(request["Request"]) == emulator_control.Request.RESET:  # lock-step's start: echoed
                        sent_order[int(request["Sequence"])] = sends
                        sends += 1
                elif fid == setpoint.frame_id and not frame.is_error_frame:
                    speed = float(decode_numbers(setpoint, data)[NEEDED["shaft_speed"][1]])
                    first_speed = speed if first_speed is None else first_speed
    except (OSError, ValueError, can.CanError, cantools.database.DecodeError) as exc:
        raise InputError(f"{path}: cannot read the BLF log ({one_line(str(exc))})") from None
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
    echoed = np.array([a[0] for a in answers], dtype=np.int64) - run.start
    p_c, p_o = (np.array([a[i] for a in answers], dtype=float).reshape(-1) for i in (1, 2))
    n = run.stop - run.start
    inside = (echoed >= 0) & (echoed < n)
    if not inside.any():
        raise InputError(f"{path}: no RigFeedback frame (id {feedback.frame_id:#x}) answers a ValveCommand: "
                         "no pressures in the log")
    # rows before the first answered command: its answer (the master had none of the run's in use)
    first = int(np.flatnonzero(inside)[0])
    p_c, p_o, rows = by_command(n, echoed, p_c, p_o, np.full(n, p_c[first]), np.full(n, p_o[first]))
    # the set point sent before a command acts with it
    acting = np.array(sent_speed[run])[:rows]
    acting[np.isnan(acting)] = first_speed  # commands sent before the first set point
    columns = {"time": (np.arange(rows) * step, "s"), "u_v": (np.array(u_v[run])[:rows], UNITS["u_v"]),
               "shaft_speed": (acting, UNITS["shaft_speed"]), "p_c": (p_c, UNITS["p_c"]), "p_o": (p_o, UNITS["p_o"])}
    if not lockstep:  # lock-step frame times are a paced-by-nothing loop's
        columns[SENT] = (np.array(sent[run])[:rows], "s")
    return columns, lockstep
