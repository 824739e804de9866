"""Input profiles: the time courses of p_ref, shaft_speed and u_v in a scenario.

Each profile is a small pydantic model (the ``[inputs.<name>]`` table, chosen by
``kind``) that evaluates vectorized on a time array::

    profile.evaluate(t: np.ndarray) -> np.ndarray

Profiles are generic over the quantity they carry (``Steps[Pressure]``,
``Steps[AngularSpeed]``), so a value of the wrong dimension is reported at its key.
All values are SI floats once validated.

Kinds
-----
``constant``
    ``value``.
``steps``
    ``initial`` (default 0) before the first step, then a zero-order hold through
    ``steps = [[time, value], ...]`` (times strictly increasing); at exactly a step
    time the value is already the new one.
``ramp``
    ``initial`` until ``t_start``, linear to ``final`` at ``t_end``, held after.
``piecewise_linear``
    ``points = [[time, value], ...]`` (times strictly increasing), linear between
    points, held before the first and after the last.
``sine``
    ``offset + amplitude * sin(2 pi frequency t + phase)``.
``chirp``
    ``offset + amplitude * cos(theta(t - t0) + phase)`` on ``[t0, t1]``, where theta
    is the phase of a linear frequency sweep from ``f0`` at ``t0`` to ``f1`` at ``t1``
    (equal to ``scipy.signal.chirp(t - t0, f0, t1 - t0, f1, method="linear",
    phi=degrees(phase))``, computed here in closed form so that loading a scenario does
    not import scipy.signal); ``offset`` outside ``[t0, t1]``. Use
    ``phase = "-90 deg"`` for a sweep that starts at the offset.
``csv``
    ``path`` to a two-column CSV file (time, value; relative to the scenario file; an
    optional header line; ``#`` comments), with ``time_unit`` (default ``"s"``) and
    ``value_unit`` (default: SI). Linear interpolation, held at the ends.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, ClassVar, Generic, Literal, TypeVar, Union, cast

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationInfo,
    field_validator,
    model_validator,
)

from smartbrake.units import DURATION, Angle, AngularSpeed, Dimension, Duration, Frequency, Pressure, Voltage, dimension_of, to_si

__all__ = [
    "KeyPath",
    "Profile",
    "Constant",
    "Steps",
    "Ramp",
    "PiecewiseLinear",
    "Sine",
    "Chirp",
    "CsvProfile",
    "profile_type",
    "read_two_column_csv",
    "PressureProfile",
    "SpeedProfile",
    "VoltageProfile",
]

#: A path of keys and list indices inside a TOML table, e.g. ``("steps", 2, 1)``.
KeyPath = tuple[str | int, ...]

#: The quantity a profile carries: a float type made by :func:`~.units.quantity_type`.
V = TypeVar("V", bound=float)


class Profile(BaseModel):
    """Base of every profile: unknown keys rejected, immutable once validated."""

    model_config = ConfigDict(extra="forbid", frozen=True, defer_build=True)

    #: What the values are; set on the concrete classes made by :func:`profile_type`.
    dimension: ClassVar[Dimension]

    kind: str

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        """Return the profile's value at each time of ``t`` (s), as float64."""
        raise NotImplementedError

    def extremes(self) -> list[tuple[KeyPath, float]]:
        """Values that bound the profile, each with the key that sets it.

        The profile's range over all time lies within ``[min, max]`` of these values,
        so a range check can name the offending key.
        """
        raise NotImplementedError

    def value_dimension(self) -> Dimension:
        """What the profile's values are (pressure, angular speed, voltage)."""
        return type(self).dimension


def _strictly_increasing(pairs: list[tuple[float, float]], what: str) -> list[tuple[float, float]]:
    times = [time for time, _ in pairs]
    for index in range(1, len(times)):
        if times[index] <= times[index - 1]:
            raise ValueError(
                f"{what} times must be strictly increasing: entry {index} is at "
                f"{times[index]:g} s after {times[index - 1]:g} s"
            )
    if times and times[0] < 0:
        raise ValueError(f"{what} times must not be negative (first is {times[0]:g} s)")
    return pairs


def _after(value: float, info: ValidationInfo, name: str, earlier: str) -> float:
    """Check ``value`` (field ``name``) is later than the already validated ``earlier``."""
    start = info.data.get(earlier)
    if start is not None and value <= start:
        raise ValueError(f"{name} ({value:g} s) must be after {earlier} ({start:g} s)")
    return value


class Constant(Profile, Generic[V]):
    """A constant value."""

    kind: Literal["constant"]
    value: V

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        return np.full(np.shape(t), self.value, dtype=np.float64)

    def extremes(self) -> list[tuple[KeyPath, float]]:
        return [(("value",), float(self.value))]


class Steps(Profile, Generic[V]):
    """Zero-order hold through ``[time, value]`` pairs, ``initial`` before the first."""

    kind: Literal["steps"]
    initial: V = 0.0  # type: ignore[assignment]
    steps: list[tuple[Duration, V]] = Field(min_length=1)

    @field_validator("steps")
    @classmethod
    def _check_times(cls, steps: list[tuple[float, float]]) -> list[tuple[float, float]]:
        return _strictly_increasing(steps, "step")

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        times = np.array([time for time, _ in self.steps], dtype=np.float64)
        values = np.array([self.initial] + [value for _, value in self.steps], dtype=np.float64)
        return values[np.searchsorted(times, np.asarray(t, dtype=np.float64), side="right")]

    def extremes(self) -> list[tuple[KeyPath, float]]:
        points: list[tuple[KeyPath, float]] = [(("initial",), float(self.initial))]
        points += [(("steps", i, 1), float(value)) for i, (_, value) in enumerate(self.steps)]
        return points


class Ramp(Profile, Generic[V]):
    """``initial`` until ``t_start``, linear to ``final`` at ``t_end``, held after."""

    kind: Literal["ramp"]
    t_start: Duration = 0.0
    t_end: Duration
    initial: V
    final: V

    @field_validator("t_end")
    @classmethod
    def _check_order(cls, t_end: float, info: ValidationInfo) -> float:
        return _after(t_end, info, "t_end", "t_start")

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        return np.interp(
            np.asarray(t, dtype=np.float64), [self.t_start, self.t_end], [self.initial, self.final]
        )

    def extremes(self) -> list[tuple[KeyPath, float]]:
        return [(("initial",), float(self.initial)), (("final",), float(self.final))]


class PiecewiseLinear(Profile, Generic[V]):
    """Linear through ``[time, value]`` points, held before the first and after the last."""

    kind: Literal["piecewise_linear"]
    points: list[tuple[Duration, V]] = Field(min_length=1)

    @field_validator("points")
    @classmethod
    def _check_times(cls, points: list[tuple[float, float]]) -> list[tuple[float, float]]:
        return _strictly_increasing(points, "point")

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        times = [time for time, _ in self.points]
        values = [value for _, value in self.points]
        return np.interp(np.asarray(t, dtype=np.float64), times, values)

    def extremes(self) -> list[tuple[KeyPath, float]]:
        return [(("points", i, 1), float(value)) for i, (_, value) in enumerate(self.points)]


class Sine(Profile, Generic[V]):
    """``offset + amplitude * sin(2 pi frequency t + phase)``."""

    kind: Literal["sine"]
    offset: V = 0.0  # type: ignore[assignment]
    amplitude: V
    frequency: Frequency = Field(gt=0)
    phase: Angle = 0.0

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)
        return self.offset + self.amplitude * np.sin(2 * math.pi * self.frequency * t + self.phase)

    def extremes(self) -> list[tuple[KeyPath, float]]:
        half = abs(float(self.amplitude))
        return [(("amplitude",), self.offset - half), (("amplitude",), self.offset + half)]


class Chirp(Profile, Generic[V]):
    """Linear frequency sweep ``f0 -> f1`` over ``[t0, t1]`` around ``offset``."""

    kind: Literal["chirp"]
    offset: V = 0.0  # type: ignore[assignment]
    amplitude: V
    f0: Frequency = Field(ge=0)
    f1: Frequency = Field(ge=0)
    t0: Duration = Field(default=0.0, ge=0)
    t1: Duration
    phase: Angle = 0.0

    @field_validator("t1")
    @classmethod
    def _check_order(cls, t1: float, info: ValidationInfo) -> float:
        return _after(t1, info, "t1", "t0")

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)
        inside = (t >= self.t0) & (t <= self.t1)
        tau = t - self.t0
        theta = 2.0 * math.pi * (self.f0 * tau + (self.f1 - self.f0) * tau**2 / (2.0 * (self.t1 - self.t0)))
        sweep = np.cos(theta + self.phase)
        return np.where(inside, self.offset + self.amplitude * sweep, self.offset)

    def extremes(self) -> list[tuple[KeyPath, float]]:
        half = abs(float(self.amplitude))
        return [(("amplitude",), self.offset - half), (("amplitude",), self.offset + half)]


class CsvProfile(Profile, Generic[V]):
    """Linear interpolation through a two-column CSV file, held at the ends."""

    kind: Literal["csv"]
    time_unit: str = "s"
    value_unit: str | None = None
    path: Path

    _time: np.ndarray = PrivateAttr(default_factory=lambda: np.zeros(0))
    _value: np.ndarray = PrivateAttr(default_factory=lambda: np.zeros(0))

    @field_validator("time_unit")
    @classmethod
    def _check_time_unit(cls, unit: str) -> str:
        to_si(f"1 {unit}", DURATION)
        return unit

    @field_validator("value_unit")
    @classmethod
    def _check_value_unit(cls, unit: str | None) -> str | None:
        if unit is not None:
            to_si(f"1 {unit}", cls.dimension)
        return unit

    @field_validator("path")
    @classmethod
    def _resolve(cls, path: Path, info: ValidationInfo) -> Path:
        base = (info.context or {}).get("base_dir")
        resolved = (Path(base) / path if base is not None else path).resolve()
        if not resolved.is_file():
            raise ValueError(f"CSV file {str(path)!r} not found (looked for {resolved})")
        return resolved

    @model_validator(mode="after")
    def _read(self) -> CsvProfile[V]:
        time, value = read_two_column_csv(self.path)
        time_factor = to_si(f"1 {self.time_unit}", DURATION)
        dimension = self.value_dimension()
        value_factor = 1.0 if self.value_unit is None else to_si(f"1 {self.value_unit}", dimension)
        self._time = time * time_factor
        self._value = value * value_factor
        return self

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        return np.interp(np.asarray(t, dtype=np.float64), self._time, self._value)

    def extremes(self) -> list[tuple[KeyPath, float]]:
        return [(("path",), float(self._value.min())), (("path",), float(self._value.max()))]


def read_two_column_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a ``time, value`` CSV file: optional header line, ``#`` comments.

    Parameters
    ----------
    path : pathlib.Path
        The file.

    Returns
    -------
    tuple of numpy.ndarray
        Times and values as float64 in the file's units; times strictly increasing.

    Raises
    ------
    ValueError
        If a row does not hold exactly two numbers, there are no rows, or the times
        do not increase strictly. The message gives the file's line number.
    """
    rows: list[tuple[float, float]] = []
    header_seen = False
    with path.open(encoding="utf-8") as handle:
        for number, raw in enumerate(handle, start=1):
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            cells = [cell.strip() for cell in line.split(",")]
            try:
                values = [float(cell) for cell in cells]
            except ValueError:
                if not rows and not header_seen:
                    header_seen = True
                    continue
                raise ValueError(f"{path.name} line {number}: not a number in {line!r}") from None
            if len(values) != 2:
                raise ValueError(f"{path.name} line {number}: expected 2 columns (time, value), got {len(values)}")
            if not all(math.isfinite(v) for v in values):
                raise ValueError(f"{path.name} line {number}: values must be finite")
            if rows and values[0] <= rows[-1][0]:
                raise ValueError(f"{path.name} line {number}: times must be strictly increasing")
            rows.append((values[0], values[1]))
    if not rows:
        raise ValueError(f"{path.name} holds no data rows")
    data = np.array(rows, dtype=np.float64)
    return data[:, 0].copy(), data[:, 1].copy()


_KINDS = (Constant, Steps, Ramp, PiecewiseLinear, Sine, Chirp, CsvProfile)


def profile_type(quantity: Any, prefix: str) -> Any:
    """Make the profile classes carrying ``quantity`` and their discriminated union.

    The classes are named ``<prefix><Kind>`` (``PressureSteps``) and registered in
    this module, so that scenarios pickle (for Dask workers).

    Parameters
    ----------
    quantity : typing.Annotated
        A type made by :func:`~.units.quantity_type`, e.g. :data:`~.units.Pressure`.
    prefix : str
        Name prefix of the classes, unique per quantity.

    Returns
    -------
    typing.Annotated
        A pydantic field type that picks the profile class by ``kind``.
    """
    dimension = dimension_of(quantity)
    classes = []
    for kind in _KINDS:
        name = f"{prefix}{kind.__name__.removesuffix('Profile')}"
        if name in globals():
            raise ValueError(f"profile classes with prefix {prefix!r} exist already")
        # pydantic parametrizes a generic model to a subclass, not to a typing alias
        base = cast("type[Profile]", kind[quantity])
        cls = type(name, (base,), {"__module__": __name__, "__qualname__": name, "dimension": dimension})
        globals()[name] = cls
        classes.append(cls)
    return Annotated[Union[tuple(classes)], Field(discriminator="kind")]  # noqa: UP007


#: Profiles of the pressure reference p_ref (Pa).
PressureProfile = profile_type(Pressure, "Pressure")
#: Profiles of the shaft speed (rad/s).
SpeedProfile = profile_type(AngularSpeed, "Speed")
#: Profiles of the valve voltage u_v (V).
VoltageProfile = profile_type(Voltage, "Voltage")
