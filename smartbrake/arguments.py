"""What every verb's argument parsing shares: a parser whose errors are InputErrors (one
line, exit code 2 through the dispatcher), a finite-number argument type, and
:class:`Quantity`, the argument type of every option that carries a unit."""

from __future__ import annotations

import argparse
import math
import re
from dataclasses import dataclass
from typing import Any, NoReturn

from smartbrake.errors import InputError
from smartbrake.units import Dimension, format_quantity, to_si


_ROLE = re.compile(r":[a-z]+:`~?([^`]*?)`")


def plain_text(text: str | None) -> str | None:
    """A docstring's reStructuredText inline markup as a terminal shows it: ````x```` as x,
    ``:mod:`~a.b``` as b, ``:func:`f``` as f."""
    if text is None:
        return None
    text = _ROLE.sub(lambda m: m.group(1).rsplit(".", 1)[-1] if "~" in m.group(0) else m.group(1), text)
    return text.replace("``", "")


class Parser(argparse.ArgumentParser):
    """argparse that raises InputError instead of printing usage and exiting; its description
    and epilog (often a module's docstring) show no reStructuredText markup."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.description, self.epilog = plain_text(self.description), plain_text(self.epilog)

    def error(self, message: str) -> NoReturn:
        raise InputError(message)


def finite(text: str) -> float:
    """An argparse type: a finite float (for numbers without a unit)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not finite")
    return value


def number_or_text(text: str) -> float | str:
    """A command-line value as a scenario file holds it: a number (SI) or a string with a unit."""
    text = text.strip()
    try:
        return float(text)
    except ValueError:
        return text


@dataclass(frozen=True)
class WholeNumber:
    """An argparse type for a whole number within ``[minimum, maximum]``: a count, a seed, a
    port, a bit rate. Its errors name ``what`` and the range: ``'x' is not a seed (a whole
    number >= 0)``, ``-1 is not a seed (must be >= 0)``.

    Parameters
    ----------
    what : str
        What the option holds, with its article (``"a seed"``).
    minimum, maximum : int or None
        Bounds (inclusive), none where None.
    unit : str
        The unit written after the bounds (``"bit/s"``), if any.
    """

    what: str
    minimum: int | None = None
    maximum: int | None = None
    unit: str = ""

    def _range(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        if self.minimum is not None and self.maximum is not None:
            return f"{self.minimum} to {self.maximum}{unit}"
        if self.minimum is not None:
            return f">= {self.minimum}{unit}"
        return "" if self.maximum is None else f"<= {self.maximum}{unit}"

    def __call__(self, text: str) -> int:
        bounds = self._range()
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {self.what} (a whole number{' ' * bool(bounds)}"
                                             f"{bounds})") from None
        if (self.minimum is not None and value < self.minimum) or (self.maximum is not None and value > self.maximum):
            raise argparse.ArgumentTypeError(f"{value} is not {self.what} (must be {bounds})")
        return value


@dataclass(frozen=True)
class Quantity:
    """An argparse type for a value with a unit, read as a scenario file reads it: a bare
    number in the SI unit of ``dimension`` or a number with a unit (``7bar``, ``'500 ms'``),
    through :func:`smartbrake.units.to_si`, then checked against the same bounds as in a file.

    Parameters
    ----------
    dimension : Dimension
        What the option holds.
    low, high : float or None
        Bounds in SI (inclusive), none where None.
    positive : bool
        The value must be > 0 (as a file's durations).
    """

    dimension: Dimension
    low: float | None = None
    high: float | None = None
    positive: bool = False

    def __call__(self, text: str) -> float:
        try:
            value = to_si(number_or_text(text), self.dimension)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        unit = self.dimension.si_unit
        if self.positive and not value > 0:
            raise argparse.ArgumentTypeError(f"{text!r} must be > 0 {self.dimension.symbol}")
        if (self.low is not None and value < self.low) or (self.high is not None and value > self.high):
            low = "-inf" if self.low is None else format_quantity(self.low, unit)
            high = "inf" if self.high is None else format_quantity(self.high, unit)
            raise argparse.ArgumentTypeError(f"{text!r} is out of range: {self.dimension.name} within [{low}, {high}]")
        return value

    def help(self, what: str, default: str | None = None) -> str:
        """Help text naming the unit: ``what``, in the SI unit or with one, and the default."""
        tail = f" (default {default})" if default is not None else ""
        return f"{what}: a number in {self.dimension.symbol} or with a unit, e.g. '{self.dimension.example}'{tail}"
