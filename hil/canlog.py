"""The CAN log of a run: a BLF file written as the run goes, so a killed run keeps it.

python-can's :class:`can.BLFWriter` collects frames in memory and writes a compressed
container only when 128 KiB have accumulated, and fills in the file header on ``stop``.
:class:`CanLog` calls the writer inline (no listener thread) and flushes a container to
the operating system every ``flush_interval`` of frame time (default 100 ms; frame times
only, so a step of the wall clock neither stops nor floods the flushes), with the
file header rewritten to match. A process killed with SIGKILL therefore loses at most
that much; python-can's ``BLFReader`` (and
``can_logconvert``) read such a file up to its last whole container, since they read
containers until the end of the file and do not rely on the header's counts.
"""

from __future__ import annotations

import time
from pathlib import Path

import can

from smartbrake.hil.codec import decode_numbers, load_database


class CanLog:
    """Frames to a BLF file, flushed periodically.

    Parameters
    ----------
    path
        The BLF file (its folder is created).
    flush_interval
        Longest span of frame timestamps (s) kept in memory before a flush.
    """

    def __init__(self, path: Path, flush_interval: float = 0.1) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.flush_interval = flush_interval
        self.frames = 0
        self._start: float | None = None
        self._writer: can.BLFWriter | None = can.BLFWriter(str(path))
        self._last_flush: float | None = None  # frame time of the last flush (the first frame's before one)

    def log(self, msg: can.Message) -> None:
        """Append one frame (its ``timestamp`` must be set; 0 means now): one that was on the bus,
        or an error frame for one that could not be sent.

        Every frame goes to BLF channel 1: the frame's ``channel`` is cleared (python-can
        channel names such as a virtual bus's do not map to BLF channel numbers).
        """
        writer = self._writer
        if writer is None:
            return
        msg.channel = None
        if not msg.timestamp:
            msg.timestamp = time.time()
        if self._start is None:
            self._start = msg.timestamp
        elif msg.timestamp < self._start:  # a frame queued before the log began: BLF times are unsigned
            msg.timestamp = self._start
        writer.on_message_received(msg)
        self.frames += 1
        if self._last_flush is None:
            self._last_flush = msg.timestamp
        elif msg.timestamp - self._last_flush >= self.flush_interval:
            self.flush()
            self._last_flush = msg.timestamp

    def flush(self) -> None:
        """Write the frames collected so far as one container and hand them to the OS."""
        writer = self._writer
        if writer is None:
            return
        writer._flush()  # python-can has no public per-container flush (4.6)
        # keep the header (start time, size, object count) true as of this flush, so a
        # killed run's file has absolute timestamps too; stop() rewrites it at the end
        end = writer.file.tell()
        writer.file.seek(0)
        writer._write_header(end)
        writer.file.seek(end)
        writer.file.flush()

    def close(self) -> None:
        """Flush, write the BLF header, close. Safe to call twice."""
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.stop()


def read_log(path: Path) -> list[can.Message]:
    """Every frame of a BLF file, also of one whose writer was killed (up to its last container)."""
    with can.BLFReader(str(path)) as reader:
        return list(reader)


def valve_commands(path: Path) -> list[dict[str, float]]:
    """The ValveCommands the master sent, in order, decoded from its BLF log (physical values).

    A send that failed is in the log as an error frame and is not one of them.
    """
    message = load_database().get_message_by_name("ValveCommand")
    return [decode_numbers(message, bytes(m.data))
            for m in read_log(path) if m.arbitration_id == message.frame_id and not m.is_rx and not m.is_error_frame]
