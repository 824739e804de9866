"""Which plant instant each row of a rig log holds: the one alignment rule of ``smartbrake identify``.

A rig log (``timeseries.csv``, MF4 or BLF) pairs, per row, the valve command the master
sent with a RigFeedback. Two things say what instant of the plant that feedback is:

* **the echo**: the feedback echoes the sequence of the command the rig had applied
  (the DBC: "Sequence of the last ValveCommand the rig applied"). It need not be the
  row's own command: a rig on its own clock often answers after the master stopped
  waiting, and the row then holds the answer to the command before. The log records it
  (a CSV's ``plant.echo_step``, a BLF's ``EchoSequence``), so each row's feedback is put
  back on the row of the command it echoes (:func:`by_command`), whatever the timing was;
* **when the rig samples** (:data:`SAMPLED`), relative to the command it echoes, which no
  log records: the user states it (``smartbrake identify --sampled``), except in
  lock-step, which the log shows exactly and which samples ``after-period``:

  ``after-period``
      one period after the command took effect: the rig steps its period with the
      command, then samples and answers (lock-step, and the emulator's ``--answer
      schedule``); the row's feedback is the plant at the next row of a simulation that
      applies the command at its row (:attr:`~smartbrake.hil.identify_log.PlantLog.feedback_shift` 1);
  ``on-arrival``
      when the command arrives, before it acts: a rig triggered by the command frame
      ("one frame per ValveCommand received", the default of a real-time log, and the
      emulator's default ``--answer command``); the plant at the command's own row (shift 0).

A wrong statement moves the fitted dead times by one period (1 ms at 1 kHz) and leaves
the residual as it is (the dead time absorbs the shift): nothing in a real-time log can
catch it, so state what your rig does.
"""

from __future__ import annotations

from typing import Final, Literal

import numpy as np

#: When a rig samples the pressures it answers a command with.
Sampled = Literal["after-period", "on-arrival"]
#: Periods from the command's row to the plant instant its answer holds, per :data:`Sampled`.
SAMPLED: Final[dict[str, int]] = {"after-period": 1, "on-arrival": 0}
#: What a real-time log is taken to be when the user states nothing.
DEFAULT_SAMPLED: Final = "on-arrival"


def feedback_shift(lockstep: bool, sampled: Sampled | None) -> int:
    """The rows' :attr:`~smartbrake.hil.identify_log.PlantLog.feedback_shift` once :func:`by_command`
    has put each feedback on its command's row: lock-step samples after the period (a
    statement otherwise is refused by the caller), real time as stated (default :data:`DEFAULT_SAMPLED`)."""
    return SAMPLED["after-period" if lockstep else sampled or DEFAULT_SAMPLED]


def by_command(n: int, echo_rows: np.ndarray, p_c: np.ndarray, p_o: np.ndarray,
               own_p_c: np.ndarray, own_p_o: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """The feedback on the row of the command it echoes.

    ``echo_rows[i]`` is the row whose command feedback ``i`` (``p_c[i]``, ``p_o[i]``, in
    the order taken in) echoes, negative for none of the run's. Row ``r`` gets the first
    feedback echoing it; a row whose command no feedback echoes (the rig applied a newer
    one first, or the answer was lost) holds the row before's; rows before the first
    answered one keep their own values (``own_p_c``, ``own_p_o``: the link's start).

    Returns ``(p_c, p_o, rows)``: the rows up to the last answered command (later rows have
    no answer in the log).
    """
    out_c, out_o = np.array(own_p_c[:n], dtype=float), np.array(own_p_o[:n], dtype=float)
    answered = np.zeros(n, dtype=bool)
    rows = np.asarray(echo_rows, dtype=np.int64)
    ok = (rows >= 0) & (rows < n)
    idx = np.flatnonzero(ok)
    first_rows, first = np.unique(rows[idx], return_index=True)  # the first feedback echoing each row
    out_c[first_rows], out_o[first_rows] = p_c[idx[first]], p_o[idx[first]]
    answered[first_rows] = True
    if not answered.any():
        return out_c, out_o, 0
    start, end = int(np.argmax(answered)), n - int(np.argmax(answered[::-1]))
    hold = np.maximum.accumulate(np.where(answered, np.arange(n), start))  # the last answered row up to each
    out_c[start:], out_o[start:] = out_c[hold[start:]], out_o[hold[start:]]
    return out_c[:end], out_o[:end], end
