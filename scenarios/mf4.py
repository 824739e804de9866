"""A run's rows as an ASAM MDF 4.10 file: one data group, one channel group, float64 channels.

The layout is the smallest a reader needs (ASAM MDF 4.1.0, section 6): the identification
block, the header with one file-history entry, a data group holding one sorted channel
group whose first channel is the time master (``s``), one channel per further column with
its name and unit, and one data block of the rows. Written here rather than by asammdf,
because importing asammdf brings pandas, pyarrow and canmatrix into every ``smartbrake run``
(about 80 MB of its peak memory); asammdf reads the file back in the tests.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from smartbrake import __version__

__all__ = ["write_mf4"]

_HEADER = struct.Struct("<4s4xQQ")  # block id, reserved, length, link count
_CN_TYPE_VALUE, _CN_TYPE_MASTER = 0, 2
_SYNC_NONE, _SYNC_TIME = 0, 1
_FLOAT_LE = 4  # cn_data_type: IEEE 754 float, little endian


def _pad(data: bytes) -> bytes:
    return data + b"\0" * (-len(data) % 8)


class _Layout:
    """Blocks appended at 8-byte aligned addresses; links are addresses (0: none)."""

    def __init__(self, start: int) -> None:
        self.parts: list[bytes] = []
        self.end = start

    def address(self) -> int:
        return self.end

    def add(self, block_id: bytes, links: Sequence[int], data: bytes) -> int:
        at = self.end
        body = struct.pack(f"<{len(links)}Q", *links) + data
        block = _pad(_HEADER.pack(block_id, _HEADER.size + len(body), len(links)) + body)
        self.parts.append(block)
        self.end += len(block)
        return at

    def text(self, block_id: bytes, text: str) -> int:
        return self.add(block_id, (), _pad(text.encode("utf-8") + b"\0"))


def write_mf4(path: Path, columns: Sequence[str], units: Mapping[str, str], rows: np.ndarray,
              comment: str = "smartbrake scenario run") -> Path:
    """Write ``rows`` (one row per time point, ``columns[0]`` the time in s) as MDF 4.10.

    Parameters
    ----------
    path : Path
        The file, replaced if it exists.
    columns : sequence of str
        Channel names; the first is the time master channel.
    units : mapping
        Unit text per column (missing or empty: no unit).
    rows : ndarray, shape (n, len(columns))
        The values, written as little-endian float64.
    comment : str
        The header's comment.
    """
    matrix = np.ascontiguousarray(rows, dtype="<f8")
    if matrix.ndim != 2 or matrix.shape[1] != len(columns) or not columns:
        raise ValueError(f"rows of shape {matrix.shape} do not fit {len(columns)} columns")
    n_rows, n_cols = matrix.shape
    now_ns = time.time_ns()  # UTC
    layout = _Layout(64)
    hd_at = layout.address()
    # HD: dg_first, fh_first, ch_first, at_first, ev_first, md_comment are patched below
    layout.add(b"##HD", (0,) * 6, struct.pack("<QhhBBBxdd", now_ns, 0, 0, 0, 0, 0, 0.0, 0.0))
    fh_md = layout.text(b"##MD", "<FHcomment xmlns='http://www.asam.net/mdf/v4'><TX>created</TX>"
                                 f"<tool_id>smartbrake</tool_id><tool_vendor>smartbrake</tool_vendor>"
                                 f"<tool_version>{escape(__version__)}</tool_version></FHcomment>")
    fh = layout.add(b"##FH", (0, fh_md), struct.pack("<QhhB3x", now_ns, 0, 0, 0))
    hd_md = layout.text(b"##MD", f"<HDcomment xmlns='http://www.asam.net/mdf/v4'><TX>{escape(comment)}</TX>"
                                 "</HDcomment>")
    names = [layout.text(b"##TX", c) for c in columns]
    unit_of = [layout.text(b"##TX", units[c]) if units.get(c) else 0 for c in columns]
    record = 8 * n_cols
    dt = layout.add(b"##DT", (), matrix.tobytes())
    # channels last to first, each linking the next one
    cn_next = 0
    for i in reversed(range(n_cols)):
        kind, sync = (_CN_TYPE_MASTER, _SYNC_TIME) if i == 0 else (_CN_TYPE_VALUE, _SYNC_NONE)
        cn_next = layout.add(b"##CN", (cn_next, 0, names[i], 0, 0, 0, unit_of[i], 0),
                             struct.pack("<BBBBIIIIBBH6d", kind, sync, _FLOAT_LE, 0, 8 * i, 64, 0, 0, 0, 0, 0,
                                         0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    cg = layout.add(b"##CG", (0, cn_next, 0, 0, 0, 0), struct.pack("<QQHH4xII", 0, n_rows, 0, 0, record, 0))
    dg = layout.add(b"##DG", (0, cg, dt, 0), struct.pack("<B7x", 0))
    hd = bytearray(layout.parts[0])
    struct.pack_into("<6Q", hd, _HEADER.size, dg, fh, 0, 0, 0, hd_md)
    layout.parts[0] = bytes(hd)
    ident = struct.pack("<8s8s8s4xH30xHH", b"MDF     ", b"4.10    ", b"smartbrk", 410, 0, 0)
    assert hd_at == len(ident)
    path.write_bytes(ident + b"".join(layout.parts))
    return path
