"""SIGTERM as Ctrl-C for the length of a run, so both end it the same clean way.

The master turns a :class:`KeyboardInterrupt` raised inside a run into the safe state
(every slot stopped: the rig slot commands the safe valve voltage, enable off, and a
SAFE heartbeat) and a ``RunAborted`` whose result holds every row recorded so far; the
caller then writes its summary with the verdict ``interrupted``. SIGINT already raises
``KeyboardInterrupt``; :func:`terminate_as_interrupt` makes SIGTERM do the same.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived (a :class:`KeyboardInterrupt`, so every handler of Ctrl-C applies)."""


def _raise(signum: int, frame: FrameType | None) -> None:
    raise Terminated(f"signal {signal.Signals(signum).name}")


@contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated` (main thread only; elsewhere nothing changes)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def interrupted(exc: BaseException | None) -> bool:
    """Whether ``exc`` (or what caused it) is Ctrl-C or SIGTERM."""
    while exc is not None:
        if isinstance(exc, KeyboardInterrupt):
            return True
        exc = exc.__cause__
    return False
