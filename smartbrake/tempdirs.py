"""The package's temporary folders: named after their process, removed on every way out.

A folder is ``smartbrake-KIND-HOST-PID-XXXXXXXX`` in the system's temporary folder
(``TMPDIR``, else ``/tmp``). It is removed when its owner is collected or, at the latest,
when the interpreter exits: after a normal end, an error, Ctrl-C, or a SIGTERM that the
command turns into an interrupt. A process killed by SIGKILL cannot clean up; so each
new folder first reaps the folders that a dead process left behind: the current user's,
named after this host, whose PID no longer exists. That is safe: the owner cannot come
back. A PID reused by another process, or a zombie, keeps its folder (never wrong, at
worst late); folders of other hosts sharing the temporary folder are never touched.
"""

from __future__ import annotations

import os
import re
import shutil
import socket
import tempfile
import weakref
from pathlib import Path

__all__ = ["PREFIX", "TempFolder", "reap_stale"]

#: What every temporary folder of the package is named by.
PREFIX = "smartbrake-"


def _host() -> str:
    """This host's name as it may stand in a file name."""
    return re.sub(r"[^A-Za-z0-9.]", "_", socket.gethostname()) or "localhost"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def reap_stale(root: str | Path | None = None) -> list[Path]:
    """Remove the temporary folders of dead processes of this user on this host; the removed."""
    root = Path(root or tempfile.gettempdir())
    mine = re.compile(rf"{re.escape(PREFIX)}[a-z0-9_]+-{re.escape(_host())}-(\d+)-[a-z0-9_]+")
    removed = []
    try:
        entries = list(root.iterdir())
    except OSError:
        return []
    for entry in entries:
        match = mine.fullmatch(entry.name)
        if match is None or int(match[1]) == os.getpid() or _alive(int(match[1])):
            continue
        try:
            if entry.is_symlink() or not entry.is_dir() or entry.stat().st_uid != os.getuid():
                continue
        except OSError:
            continue
        shutil.rmtree(entry, ignore_errors=True)
        removed.append(entry)
    return removed


class TempFolder:
    """A private temporary folder of ``kind`` (lower-case letters and digits), removed with this object.

    Creating one reaps the stale folders of dead processes first (:func:`reap_stale`).
    :meth:`remove` removes it at once; otherwise it goes when the object is collected or
    the interpreter exits. ``root`` is where it is made (default: the system's temporary
    folder), e.g. beside a file that is to be moved into place atomically (same file system).
    """

    def __init__(self, kind: str, root: str | Path | None = None) -> None:
        if not re.fullmatch(r"[a-z0-9_]+", kind):
            raise ValueError(f"a temporary folder's kind is lower-case letters, digits and _: {kind!r}")
        reap_stale(root)
        self.path = Path(tempfile.mkdtemp(prefix=f"{PREFIX}{kind}-{_host()}-{os.getpid()}-", dir=root))
        self._finalizer = weakref.finalize(self, shutil.rmtree, str(self.path), True)

    def remove(self) -> None:
        """Remove the folder and everything in it now (idempotent)."""
        self._finalizer()

    def __enter__(self) -> Path:
        return self.path

    def __exit__(self, *exc: object) -> None:
        self.remove()
