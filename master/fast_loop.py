"""The C step loop (``fast_loop.c``): compiled by the package build, bound through ctypes.

The package build (``setup.py``) compiles ``fast_loop.c`` into the extension module
``smartbrake.master._fast_loop``; :func:`library` loads that file with ctypes and declares
``sb_run``. Nothing is compiled at run time. The master uses the loop when every slot is an
FMU and nothing has to happen in Python between two steps (no pacer). A run is one call of
``sb_run``, split only at events; progress (and a streamed recording) is a callback every N
steps inside the loop. Where the extension is missing (a source tree that was never
installed), the master uses its Python loop, which computes the same values.
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.util
import sys
from functools import cache
from pathlib import Path

#: The extension module that the package build makes from fast_loop.c.
EXTENSION = "smartbrake.master._fast_loop"
#: The source, installed beside this module.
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


#: ``int progress(long steps_done)``: called every N steps inside the loop; non-zero stops it.
PROGRESS = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_long)


class Link(ctypes.Structure):
    _fields_ = [("kind", ctypes.c_int), ("src_slot", ctypes.c_int), ("src_index", ctypes.c_int),
                ("dst_slot", ctypes.c_int), ("dst_index", ctypes.c_int)]


@cache
def library() -> ctypes.CDLL | None:
    """The compiled loop, or None where the package was installed without it or before a
    change of ``fast_loop.c`` (an editable install not yet rebuilt: ``make`` rebuilds it)."""
    spec = importlib.util.find_spec(EXTENSION)
    if spec is None or spec.origin is None:
        return None
    dll = ctypes.CDLL(spec.origin)
    built_from = (ctypes.c_char * 65).in_dll(dll, "sb_fast_loop_sha256").value.decode()
    if SOURCE.is_file() and hashlib.sha256(SOURCE.read_bytes()).hexdigest() != built_from:
        print(f"smartbrake: {spec.origin} was compiled from another {SOURCE.name} than {SOURCE.resolve()}; "
              "using the Python loop until the package is rebuilt (make, or pip install)", file=sys.stderr)
        return None
    fn = dll.sb_run
    fn.restype = ctypes.c_int
    fn.argtypes = [ctypes.POINTER(LoopSlot), ctypes.c_int, ctypes.POINTER(Link), ctypes.c_int, ctypes.c_int,
                   ctypes.c_void_p, ctypes.c_int, ctypes.c_long, ctypes.c_longlong, ctypes.c_longlong,
                   ctypes.c_long, ctypes.c_long, ctypes.c_void_p, ctypes.c_int, PROGRESS, ctypes.c_long,
                   ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_long)]
    return dll
