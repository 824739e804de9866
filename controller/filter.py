"""The low-pass filter on the w1 estimate (section V): Butterworth, second-order sections.

Sections are rows ``[b0, b1, b2, a0, a1, a2]`` with ``a0 == 1`` (scipy's normalisation),
run in order, each in Direct Form II transposed. :class:`SosFilter` is the exact
float64 reference of that arithmetic (identical to ``scipy.signal.sosfilt``)::

    y  = b0*x + z0
    z0 = (b1*x - a1*y) + z1
    z1 =  b2*x - a2*y

evaluated left to right, the output of one section being the input of the next.
"""

from __future__ import annotations

import math

import numpy as np

from smartbrake.errors import InputError


def butterworth_sos(order: int, cutoff_hz: float, Ts: float) -> np.ndarray:
    """Digital Butterworth low-pass as second-order sections.

    Parameters
    ----------
    order : int
        Filter order (paper: 4).
    cutoff_hz : float
        -3 dB frequency in Hz (paper: 3); must be below the Nyquist frequency 1/(2 Ts).
    Ts : float
        Sample time in s.

    Returns
    -------
    sos : ndarray, shape (ceil(order/2), 6)
        ``scipy.signal.butter(order, cutoff_hz, fs=1/Ts, output="sos")`` (bilinear
        transform with pre-warping, so the -3 dB point is exactly at ``cutoff_hz``).
    """
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise InputError(f"filter_order must be a positive integer (got {order!r})")
    Ts = float(Ts)
    if not math.isfinite(Ts) or Ts <= 0.0:
        raise InputError(f"Ts must be a positive finite number (got {Ts!r})")
    cutoff_hz = float(cutoff_hz)
    if not math.isfinite(cutoff_hz) or not 0.0 < cutoff_hz < 0.5 / Ts:
        raise InputError(f"filter_cutoff_hz must be in (0, {0.5 / Ts:g}) Hz (got {cutoff_hz!r})")
    import scipy.signal  # heavy (1-2 s, 60 MB): only where a filter is designed

    return np.asarray(scipy.signal.butter(int(order), cutoff_hz, btype="low", fs=1.0 / Ts, output="sos"))


class SosFilter:
    """Cascade of second-order sections in Direct Form II transposed, float64.

    Parameters
    ----------
    sos : array_like, shape (n_sections, 6)
        Rows ``[b0, b1, b2, a0, a1, a2]`` with ``a0 == 1``.
    """

    def __init__(self, sos: np.ndarray | list[list[float]]) -> None:
        rows = np.asarray(sos, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != 6 or rows.shape[0] < 1:
            raise InputError(f"filter_sos must have shape (n, 6) (got {rows.shape})")
        if not np.all(rows[:, 3] == 1.0):
            raise InputError("filter_sos: every section must be normalised to a0 == 1")
        self._sections: list[tuple[float, float, float, float, float]] = [
            (float(r[0]), float(r[1]), float(r[2]), float(r[4]), float(r[5])) for r in rows
        ]
        self._state: list[list[float]] = [[0.0, 0.0] for _ in self._sections]

    def reset(self) -> None:
        """Set every section's state to zero."""
        for z in self._state:
            z[0] = 0.0
            z[1] = 0.0

    @property
    def state(self) -> np.ndarray:
        """Copy of the state, shape (n_sections, 2): ``[z0, z1]`` per section."""
        return np.array(self._state, dtype=float)

    def step(self, x: float) -> float:
        """Filter one sample.

        Parameters
        ----------
        x : float

        Returns
        -------
        float
        """
        value = float(x)
        for (b0, b1, b2, a1, a2), z in zip(self._sections, self._state):
            y = b0 * value + z[0]
            z[0] = b1 * value - a1 * y + z[1]
            z[1] = b2 * value - a2 * y
            value = y
        return value
