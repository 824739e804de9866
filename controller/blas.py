"""One BLAS thread for the controller design's small matrices: :func:`one_blas_thread`.

The design's matrices are at most 20 x 20 (the loop of :mod:`~smartbrake.controller.loop_margin`),
far too small for OpenBLAS to share out between threads, yet with its default of one thread per
core its idle threads are woken and waited for all the same. On this project's 2-core machine under
load, scipy's ``expm`` of a 5 x 5 matrix then took 1-8 ms instead of 0.01 ms, most of it CPU, and
``smartbrake design --plant`` spent 6.7 of its 42 s in the 940 ``expm`` of a design
(``benchmarks/design_speed.py`` prints the design with and without the limit). One thread gives
the same numbers, bit for bit: no routine here splits a matrix between threads.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import ParamSpec, TypeVar

import numpy  # noqa: F401  (loads numpy's OpenBLAS, which the limit must see)
import scipy.linalg  # noqa: F401  (and scipy's own)
from threadpoolctl import ThreadpoolController

P = ParamSpec("P")
R = TypeVar("R")

#: The BLAS threads a design runs with (None: no limit, OpenBLAS's own number, the path before it;
#: ``benchmarks/design_speed.py`` times both).
BLAS_THREADS: int | None = 1

@functools.cache
def _blas() -> ThreadpoolController:
    """Made once: finding the loaded libraries takes ~2 ms, a limit then 0.01 ms."""
    return ThreadpoolController()


def one_blas_thread(function: Callable[P, R]) -> Callable[P, R]:
    """``function`` run with :data:`BLAS_THREADS` BLAS threads (the number before restored after)."""

    @functools.wraps(function)
    def limited(*args: P.args, **kwargs: P.kwargs) -> R:
        with _blas().limit(limits=BLAS_THREADS, user_api="blas"):
            return function(*args, **kwargs)

    return limited
