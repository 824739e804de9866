"""What library log records show on the user's terminal: one line each, never a traceback.

The ``smartbrake`` command configures this once, at its entry (:func:`configure`):

* every record of level WARNING or above reaches stderr as one line,
  ``smartbrake: LOGGER: MESSAGE``, with its text cut before any formatted traceback in it,
  its whitespace folded, and no exception or stack text (:func:`one_line`);
* the records of python-can's socketcand client are dropped: they repeat an error that is
  raised right after them (its receive error, with a formatted traceback in its text), which
  the rig slot and :func:`~smartbrake.hil.bus.open_bus` report in one line on their way into
  the safe state (a :class:`~smartbrake.errors.BusError`), or note transport events that lose
  nothing (a frame split across two TCP reads; a frame lost in transit shows in the link's E2E
  counts). The rest of python-can (a real rig's interface: its configuration notes) is shown
  like any library's, one line each;
* the records of matplotlib's font manager are dropped: a figure that names a font family the
  machine lacks logs ``findfont: Font family ... not found`` for each text it draws (16 lines
  at the top of ``make demo``) and then draws with matplotlib's own DejaVu Sans, which loses
  nothing a person needs.

Without it (the package used as a library) records go where the application sends them.
"""

from __future__ import annotations

import logging
import sys

#: Loggers whose records are dropped (see the module's notes).
DROPPED = ("can.interfaces.socketcand", "matplotlib.font_manager")
#: A formatted traceback inside a message's text starts here.
TRACEBACK = "Traceback (most recent call last)"


def one_line(text: str, limit: int = 200) -> str:
    """``text`` as one line of at most ``limit`` characters, cut before a formatted traceback."""
    return " ".join(text.split(TRACEBACK, 1)[0].split())[:limit]


class _OneLine(logging.Handler):
    """Each record as one line on the current ``sys.stderr`` (looked up per record, as logging's
    last-resort handler does, so a replaced stderr is followed)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            text = one_line(record.getMessage()) or record.levelname
            print(f"smartbrake: {record.name}: {text}", file=sys.stderr)
        except Exception:  # logging's contract: a failing handler reports, never raises
            self.handleError(record)


def configure() -> None:
    """Route library log records to stderr, one line each; drop :data:`DROPPED`'s. Idempotent."""
    root = logging.getLogger()
    for handler in [h for h in root.handlers if isinstance(h, _OneLine)]:
        root.removeHandler(handler)
    root.addHandler(_OneLine(logging.WARNING))
    for name in DROPPED:
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)
