"""The command line's logging set-up: a library's record is at most one line on stderr, never a traceback.

python-can's socketcand client logs its receive error with a formatted traceback in the text, right
before it raises the same error (which the rig slot reports in one line): its records are dropped;
any other library's (cantools', the rest of python-can's) becomes one line, also with exception
information attached. matplotlib's font manager's ``findfont`` notes are dropped too.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator

import pytest

from smartbrake import logs
from smartbrake.cli import main

SOCKET_ERROR = ("Failed to receive: [Errno 104] Connection reset by peer  Traceback (most recent call last):\n"
                "  File \"socketcand.py\", line 285, in _recv_internal\n    raise\nConnectionResetError: reset\n")


@pytest.fixture
def restored() -> Iterator[None]:
    """Whatever a test sets up is undone afterwards (the root logger's handlers, the dropped ones' levels)."""
    root, dropped = logging.getLogger(), [logging.getLogger(name) for name in logs.DROPPED]
    handlers, levels = list(root.handlers), [logger.level for logger in dropped]
    yield
    root.handlers[:] = handlers
    for logger, level in zip(dropped, levels, strict=True):
        logger.setLevel(level)


@pytest.fixture
def configured(restored: None) -> None:
    """The CLI's set-up."""
    logs.configure()


def raise_and_log(logger: logging.Logger) -> None:
    try:
        raise ValueError("a parse error\nover two lines")
    except ValueError:
        logger.warning("Ignoring signal %s:\n  it overlaps", "X", exc_info=True, stack_info=True)


def test_a_library_record_is_one_line_and_socketcands_are_dropped(configured: None,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    logging.getLogger("can.interfaces.socketcand.socketcand").error(SOCKET_ERROR)
    logging.getLogger("can.interfaces.socketcand.socketcand").warning("Got incomplete message => waiting")
    assert capsys.readouterr().err == ""
    raise_and_log(logging.getLogger("cantools.database.can.formats.dbc"))
    logs.configure()  # once more (every in-process main() call): still one handler
    logging.getLogger("cantools").error(SOCKET_ERROR.replace("Failed to receive", "Bad frame"))
    logging.getLogger("cantools").info("not shown")
    logging.getLogger("can.interfaces.pcan.pcan").warning("channel %s:\n bit rate ignored", "PCAN_USBBUS1")
    assert capsys.readouterr().err.splitlines() == [
        "smartbrake: cantools.database.can.formats.dbc: Ignoring signal X: it overlaps",
        "smartbrake: cantools: Bad frame: [Errno 104] Connection reset by peer",
        "smartbrake: can.interfaces.pcan.pcan: channel PCAN_USBBUS1: bit rate ignored"]


def test_matplotlibs_font_notes_are_dropped_and_smartbrakes_records_still_shown(
        configured: None, capsys: pytest.CaptureFixture[str]) -> None:
    """The record ``make demo`` printed 16 times, logged by matplotlib itself for a family it lacks."""
    from matplotlib import font_manager  # heavy: only this test needs it
    font_manager.findfont(font_manager.FontProperties(family="No Such Family For smartbrake"))
    logging.getLogger("smartbrake.hil.rig").warning("bus %s:\n closed", "vcan0")
    assert capsys.readouterr().err.splitlines() == ["smartbrake: smartbrake.hil.rig: bus vcan0: closed"]


def test_the_cli_entry_sets_it_up(restored: None, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--version"]) == 0
    logging.getLogger("can.interfaces.socketcand.socketcand").error(SOCKET_ERROR)
    raise_and_log(logging.getLogger("cantools"))
    err = capsys.readouterr().err
    assert err == "smartbrake: cantools: Ignoring signal X: it overlaps\n", err


def test_one_line_cuts_a_formatted_traceback_and_folds_whitespace() -> None:
    assert logs.one_line(SOCKET_ERROR) == "Failed to receive: [Errno 104] Connection reset by peer"
    assert logs.one_line("a\n b " * 100, limit=9) == "a b a b a"
