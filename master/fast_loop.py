"""The C step loop (``fast_loop.c``): compiled once per machine, bound through ctypes.

The master uses it when every slot is an FMU and nothing has to happen in Python between
two steps (no pacer); events and progress split the run into segments. Where no C
compiler is available the master falls back to its Python loop, which computes the same
values.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import sys
import tempfile
from functools import cache
from pathlib import Path

SOURCE = Path(__file__).with_name("fast_loop.c")


class LoopSlot(ctypes.Structure):
    _fields_ = [
        ("component", ctypes.c_void_p),
        ("set_real", ctypes.c_void_p),
        ("get_real", ctypes.c_void_p),
        ("do_step", ctypes.c_void_p),
        ("n_in", ctypes.c_size_t),
        ("in_vr", ctypes.c_void_p),
        ("in_buf", ctypes.c_void_p),
        ("n_out", ctypes.c_size_t),
        ("out_vr", ctypes.c_void_p),
        ("out_buf", ctypes.c_void_p),
        ("prev_buf", ctypes.c_void_p),
    ]


class Link(ctypes.Structure):
    _fields_ = [("kind", ctypes.c_int), ("src_slot", ctypes.c_int), ("src_index", ctypes.c_int),
                ("dst_slot", ctypes.c_int), ("dst_index", ctypes.c_int)]


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "smartbrake"


@cache
def library() -> ctypes.CDLL | None:
    """The compiled loop, or None where it cannot be built (no C compiler)."""
    text = SOURCE.read_bytes()
    digest = hashlib.sha256(text).hexdigest()[:16]
    for folder in (_cache_dir(), Path(tempfile.gettempdir()) / f"smartbrake-{os.getuid()}"):
        lib = folder / f"fast_loop-{digest}.so"
        if not lib.is_file():
            try:
                folder.mkdir(parents=True, exist_ok=True)
                tmp = lib.with_suffix(f".{os.getpid()}.tmp")
                cc = os.environ.get("CC", "cc")
                proc = subprocess.run([cc, "-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror",
                                       str(SOURCE), "-o", str(tmp)], capture_output=True, text=True)
                if proc.returncode != 0:
                    print(f"smartbrake: the C step loop did not compile, using the Python loop:\n{proc.stderr}",
                          file=sys.stderr)
                    return None
                tmp.replace(lib)
            except OSError:
                continue
        dll = ctypes.CDLL(str(lib))
        fn = dll.sb_run
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.POINTER(LoopSlot), ctypes.c_int, ctypes.POINTER(Link), ctypes.c_int, ctypes.c_int,
                       ctypes.c_void_p, ctypes.c_int, ctypes.c_long, ctypes.c_longlong, ctypes.c_longlong,
                       ctypes.c_long, ctypes.c_long, ctypes.c_void_p, ctypes.c_int,
                       ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_long)]
        return dll
    return None
