"""What every verb's argument parsing shares: a parser whose errors are InputErrors (one
line, exit code 2 through the dispatcher) and a finite-number argument type."""

from __future__ import annotations

import argparse
import math
from typing import NoReturn

from smartbrake.errors import InputError


class Parser(argparse.ArgumentParser):
    """argparse that raises InputError instead of printing usage and exiting."""

    def error(self, message: str) -> NoReturn:
        raise InputError(message)


def finite(text: str) -> float:
    """An argparse type: a finite float."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not finite")
    return value
