"""The scenario file schema: pydantic models of a TOML scenario, every table strict.

Each table rejects unknown keys, every physical value is converted to an SI float at
load time (see :mod:`.units`), and per-field rules (a positive duration, a
communication step that is a whole multiple of the controller's Ts) are checked here.
Rules that relate several tables (a check window inside the duration, a pressure
reference the valve can reach) live in :mod:`.rules`; :func:`~.load.load_scenario`
applies both.

Relative paths (CSV profiles, FMUs, design files) are resolved against the directory
passed as ``base_dir`` in the validation context (the scenario file's directory).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from functools import cache, partial
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationInfo,
    create_model,
    field_validator,
    model_validator,
)

from smartbrake.errors import InputError
from smartbrake.fmu_src.parameter_sets import is_parameter_file, load_parameter_set
from smartbrake.hil.faults import FaultKind, FaultSpec
from smartbrake.units import (
    ANGULAR_SPEED,
    Dimension,
    Dimensionless,
    Duration,
    Pressure,
    quantity_type,
    to_si,
)

from . import profiles
from .checks import METRICS, bound_dimension
from .parameters import (
    CONTROLLER_PARAMETERS,
    CONTROLLER_TS,
    DESIGN_INPUTS,
    PARAMETER_SETS,
    PLANT_PARAMETERS,
    U_V_MAX,
    U_V_MIN,
    ControllerParameters,
    DesignTable,
    KeyedTable,
    ParameterTable,
    PlantParameters,
    keyed_table,
)
from .profiles import PressureProfile, SpeedProfile, VoltageProfile
from .signals import resolve_signal, signal_dimension

__all__ = [
    "Strict",
    "FmuPlant",
    "BusConfig",
    "SensorNoise",
    "RigPlant",
    "Plant",
    "Controller",
    "Inputs",
    "SetParameter",
    "RigFault",
    "DropFault",
    "DelayFault",
    "CrcFault",
    "CounterFault",
    "SilentFault",
    "RangeFault",
    "DieFault",
    "Event",
    "Check",
    "GridSweep",
    "MonteCarloSweep",
    "Uniform",
    "Normal",
    "Choice",
    "Sweep",
    "Scenario",
]

#: Relative tolerance for "a whole multiple of Ts".
STEP_TOLERANCE = 1e-9


class Strict(BaseModel):
    """Base of every scenario table: unknown keys are errors, values are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True, defer_build=True)


def _resolve_path(path: Path, info: ValidationInfo, what: str) -> Path:
    """Resolve ``path`` against the context's ``base_dir`` and check that it exists."""
    base = (info.context or {}).get("base_dir")
    resolved = (Path(base) / path if base is not None else path).resolve()
    if not resolved.is_file():
        raise ValueError(f"{what} {str(path)!r} not found (looked for {resolved})")
    return resolved


# -- plant ------------------------------------------------------------------------------


class FmuPlant(Strict):
    """``[plant] kind = "fmu"``: the ``HydraulicBrake`` FMU."""

    kind: Literal["fmu"]
    #: The FMU file; None means the one built from ``fmu_src``.
    fmu: Path | None = None
    #: A named parameter set applied first; ``parameters`` override it.
    parameter_set: str | None = None
    parameters: PlantParameters = Field(default_factory=KeyedTable)

    @field_validator("fmu")
    @classmethod
    def _fmu_exists(cls, path: Path | None, info: ValidationInfo) -> Path | None:
        return None if path is None else _resolve_path(path, info, "FMU")

    @field_validator("parameter_set")
    @classmethod
    def _known_set(cls, name: str | None, info: ValidationInfo) -> str | None:
        return _known_parameter_set(name, info)


def _known_parameter_set(name: str | None, info: ValidationInfo) -> str | None:
    """A named set, or a parameter-set file (``*.toml``, relative to the scenario) as its resolved path."""
    if name is not None and is_parameter_file(name):
        path = str(_resolve_path(Path(name), info, "parameter-set file"))
        try:
            load_parameter_set(path)
        except InputError as exc:
            raise ValueError(str(exc)) from None
        return path
    if name is not None and name not in PARAMETER_SETS:
        raise ValueError(f"unknown parameter set {name!r}; known: {', '.join(PARAMETER_SETS) or 'none'} "
                         "(or a .toml file)")
    return name


#: Keyword options passed through to ``can.Bus``.
BusOption = str | int | float | bool


class BusConfig(Strict):
    """``[plant.bus]``: how to open the CAN bus with python-can (``can.Bus(**...)``)."""

    interface: str
    channel: str | int
    bitrate: int | None = Field(default=None, gt=0)
    fd: bool = False
    data_bitrate: int | None = Field(default=None, gt=0)
    #: Any other keyword of ``can.Bus`` for this interface.
    options: dict[str, BusOption] = Field(default_factory=dict)

    @field_validator("interface")
    @classmethod
    def _known_interface(cls, interface: str) -> str:
        from can.interfaces import VALID_INTERFACES  # python-can's plug-in names

        if interface not in VALID_INTERFACES:
            known = ", ".join(sorted(VALID_INTERFACES))
            raise ValueError(f"unknown python-can interface {interface!r}; known: {known}")
        return interface

    def bus_kwargs(self) -> dict[str, BusOption]:
        """Keyword arguments for ``can.Bus``."""
        kwargs: dict[str, BusOption] = {"interface": self.interface, "channel": self.channel}
        if self.bitrate is not None:
            kwargs["bitrate"] = self.bitrate
        if self.fd:
            kwargs["fd"] = True
        if self.data_bitrate is not None:
            kwargs["data_bitrate"] = self.data_bitrate
        return {**kwargs, **self.options}


class SensorNoise(Strict):
    """``[plant.noise]``: the standard deviation of the emulator's pressure sensor noise (with a
    ``noise_seed``), e.g. the ``noise_p_c`` and ``noise_p_o`` that ``smartbrake identify`` reports;
    a signal not given keeps the emulator's default
    (:data:`~smartbrake.fmu_src.plant_defaults.PRESSURE_NOISE`, 2 kPa)."""

    p_c: Pressure | None = Field(default=None, ge=0)
    p_o: Pressure | None = Field(default=None, ge=0)

    def values(self) -> dict[str, float]:
        """The given standard deviations by signal, SI."""
        return {k: v for k, v in (("p_c", self.p_c), ("p_o", self.p_o)) if v is not None}


class RigPlant(Strict):
    """``[plant] kind = "rig"``: the CAN rig, on a real bus or its emulator.

    Exactly one of ``bus`` and ``emulator = true``; ``parameters``, ``parameter_set``,
    ``noise_seed`` and ``noise`` configure the emulator's plant model only. ``real_time = false`` runs the
    emulator in lock-step with the master (deterministic, as fast as the machine allows;
    a real rig always runs in real time). The master aborts into the safe state (valve
    at its safe voltage, enable off, SAFE heartbeat) when the data in use is older than
    ``max_feedback_age`` (age from the echoed sequence; default max(10 periods,
    ``watchdog``)) or a feedback's loop delay exceeds ``max_loop_delay`` (default 5
    periods); neither can be switched off. ``watchdog`` is the emulator's command
    watchdog (a real rig has its own).
    """

    kind: Literal["rig"]
    bus: BusConfig | None = None
    emulator: bool = False
    real_time: bool = True
    #: How the master reaches the emulator: a python-can virtual bus in this process (its own
    #: thread; ``"inline"``: the master's thread, lock-step only, the same results, faster), or
    #: a ``smartbrake rig`` subprocess over socketcand (loopback TCP).
    transport: Literal["virtual", "inline", "socketcand"] = "socketcand"
    noise_seed: int | None = None
    #: The sensor noise's standard deviations (with ``noise_seed``); default 2 kPa.
    noise: SensorNoise | None = None
    #: The real-time emulator answers each ValveCommand as it arrives (``"command"``) or on its
    #: own period (``"schedule"``), as ``smartbrake hil --answer``.
    answer: Literal["command", "schedule"] = "command"
    #: Abort the run (and command the safe state) when the data in use is older.
    max_feedback_age: Duration | None = Field(default=None, gt=0)
    #: Abort the run (and command the safe state) on a feedback later than this after its command.
    max_loop_delay: Duration | None = Field(default=None, gt=0)
    #: The emulator's command watchdog.
    watchdog: Duration = Field(default=0.01, gt=0)
    parameter_set: str | None = None
    parameters: PlantParameters = Field(default_factory=KeyedTable)
    #: The emulator's plant has hidden parameters drawn from this seed
    #: (:func:`smartbrake.hil.hidden_plant.hidden_plant`); ``parameters`` override them.
    hidden_plant: int | None = Field(default=None, ge=0)

    @field_validator("parameter_set")
    @classmethod
    def _known_set(cls, name: str | None, info: ValidationInfo) -> str | None:
        return _known_parameter_set(name, info)


Plant = Annotated[FmuPlant | RigPlant, Field(discriminator="kind")]


# -- controller -------------------------------------------------------------------------


def _design_kind(value: Any) -> str:
    return "<table>" if isinstance(value, dict | DesignTable) else "<file>"


#: The named mode-2 designs (``controller_defaults.MODE2_DESIGN_NAMES``, which imports the
#: design maths: not imported here, so that reading a scenario stays cheap; a test checks
#: that the two agree).
MODE2_DESIGN_NAMES: tuple[str, ...] = ("paper", "rig-fit")


class Controller(Strict):
    """``[controller]``: the ``BrakeController`` FMU.

    ``mode``: 0 open loop (``u_v`` follows ``inputs.u_v``), 1 the paper's LQR with w1
    rejection, 2 with w2 cancellation. ``design``: a design file (path, relative to
    the scenario) or a ``[controller.design]`` table of design inputs; none means the
    controller's shipped default design. ``mode2_design``: the named w2-cancellation
    design (``"paper"``, the default, or ``"rig-fit"`` for the rig-fit plant), or a
    parameter-set file (``*.toml``, relative to the scenario, e.g. from ``smartbrake
    identify``) to make it loop-aware for that plant; each is made for the scenario's
    ``design`` and applied as parameter values.
    """

    fmu: Path | None = None
    mode: Literal[0, 1, 2] = 1
    mode2_design: str | None = None
    design: (
        Annotated[
            Union[Annotated[Path, Tag("<file>")], Annotated[DesignTable, Tag("<table>")]],  # noqa: UP007
            Discriminator(_design_kind),
        ]
        | None
    ) = None
    parameters: ControllerParameters = Field(default_factory=KeyedTable)

    @field_validator("fmu")
    @classmethod
    def _fmu_exists(cls, path: Path | None, info: ValidationInfo) -> Path | None:
        return None if path is None else _resolve_path(path, info, "FMU")

    @field_validator("mode2_design")
    @classmethod
    def _known_mode2_design(cls, name: str | None, info: ValidationInfo) -> str | None:
        if name is None or name in MODE2_DESIGN_NAMES:
            return name
        if is_parameter_file(name):
            return _known_parameter_set(name, info)
        known = ", ".join(repr(n) for n in MODE2_DESIGN_NAMES)
        raise ValueError(f"unknown mode-2 design {name!r}: one of {known}, or a parameter-set file (.toml)")

    @field_validator("design")
    @classmethod
    def _design_exists(cls, design: Any, info: ValidationInfo) -> Any:
        if isinstance(design, Path):
            return _resolve_path(design, info, "design file")
        return design


# -- inputs -----------------------------------------------------------------------------



class Inputs(Strict):
    """``[inputs.*]``: the profiles driving the loop.

    ``p_ref`` (Pa) is needed in modes 1 and 2, ``u_v`` (V) in mode 0 only;
    ``shaft_speed`` (rad/s) defaults to standstill.
    """

    p_ref: PressureProfile | None = None
    shaft_speed: SpeedProfile | None = None
    u_v: VoltageProfile | None = None

    def shaft_speed_profile(self) -> Any:
        """The shaft speed profile, or a constant 0 rad/s if none is given."""
        if self.shaft_speed is not None:
            return self.shaft_speed
        return profiles.SpeedConstant(kind="constant", value=0.0)  # type: ignore[attr-defined]


# -- events -----------------------------------------------------------------------------


def _parameter_table(target: str) -> ParameterTable:
    return PLANT_PARAMETERS if target == "plant" else CONTROLLER_PARAMETERS


class SetParameter(Strict):
    """``action = "set_parameter"``: at time ``at``, set ``target``'s parameter ``name``."""

    action: Literal["set_parameter"]
    at: Duration = Field(ge=0)
    target: Literal["plant", "controller"]
    name: str
    value: float | int | bool

    @field_validator("name")
    @classmethod
    def _known_name(cls, name: str, info: ValidationInfo) -> str:
        target = info.data.get("target")
        if target is not None and name not in _parameter_table(target):
            # an array once, as NAME[...] (its elements listed one by one made a line of 40 kB)
            known = ", ".join(dict.fromkeys(n.partition("[")[0] + ("[...]" if "[" in n else "")
                                            for n in _parameter_table(target)))
            raise ValueError(f"{target} has no parameter {name!r}; known: {known}")
        return name

    @field_validator("value", mode="before")
    @classmethod
    def _convert(cls, value: Any, info: ValidationInfo) -> float | int | bool:
        target, name = info.data.get("target"), info.data.get("name")
        if target is None or name is None:
            return math.nan  # the target or name is reported already
        return _parameter_table(target)[name].convert(value)


#: Messages the rig sends, which a fault can hit (``"all"``: every one).
RIG_MESSAGES = ("all", "RigFeedback", "RigStatus", "RigHeartbeat")


class _FaultBase(Strict):
    """A fault the rig emulator injects into what it transmits (the master's view of a sick rig).

    The kinds and their meaning are the rig emulator's (:mod:`smartbrake.hil.faults`).
    """

    action: Literal["rig_fault"]
    at: Duration = Field(ge=0)
    #: Which of the rig's messages the fault hits.
    message: Literal["all", "RigFeedback", "RigStatus", "RigHeartbeat"] = "all"

    def fault(self) -> FaultSpec:
        """The rig slot's fault request (its time is the event's)."""
        return FaultSpec(FaultKind.parse(self.kind), self._value(), 0.0,  # type: ignore[attr-defined]
                         getattr(self, "duration", 0.0), None if self.message == "all" else self.message)

    def _value(self) -> float | None:
        return None


class _TimedFault(_FaultBase):
    duration: Duration = Field(gt=0)


class DropFault(_TimedFault):
    """Drop frames, each with ``probability``."""

    kind: Literal["drop"]
    probability: Dimensionless = Field(default=1.0, ge=0, le=1)

    def _value(self) -> float | None:
        return self.probability


class DelayFault(_TimedFault):
    """Hold every frame back by ``delay``."""

    kind: Literal["delay"]
    delay: Duration = Field(gt=0)

    def _value(self) -> float | None:
        return self.delay


class CrcFault(_TimedFault):
    """Corrupt the E2E CRC of frames, each with ``probability``."""

    kind: Literal["crc"]
    probability: Dimensionless = Field(default=1.0, ge=0, le=1)

    def _value(self) -> float | None:
        return self.probability


class CounterFault(_TimedFault):
    """Freeze the E2E alive counter (the master sees repeated frames)."""

    kind: Literal["counter"]


class SilentFault(_TimedFault):
    """Transmit nothing (the rig keeps running and applying commands)."""

    kind: Literal["silent"]


class RangeFault(_TimedFault):
    """Transmit out-of-range sensor values (with a correct CRC), each frame with ``probability``."""

    kind: Literal["range"]
    probability: Dimensionless = Field(default=1.0, ge=0, le=1)

    def _value(self) -> float | None:
        return self.probability


class DieFault(_FaultBase):
    """The rig stops for good (no ``duration``)."""

    kind: Literal["die"]


RigFault = Annotated[
    DropFault | DelayFault | CrcFault | CounterFault | SilentFault | RangeFault | DieFault,
    Field(discriminator="kind"),
]
Event = Annotated[SetParameter | RigFault, Field(discriminator="action")]


# -- checks -----------------------------------------------------------------------------


def _signal_so_far(info: ValidationInfo) -> str | None:
    """The check's signal (given or the metric's default); None if it is invalid."""
    if "signal" not in info.data or "metric" not in info.data:
        return None  # reported at its own key
    signal = info.data["signal"]
    return signal if signal is not None else METRICS[info.data["metric"]].default_signal


class Check(Strict):
    """``[[checks]]``: a metric of a signal over ``[t_start, t_end]`` with bounds.

    ``signal`` defaults to the metric's usual signal; ``reference`` (for error and
    step metrics) defaults to ``p_ref``. A step metric (overshoot, settling time)
    measures a step at ``t_start``: from ``initial`` (default: the reference just
    before ``t_start``) to ``final`` (default: the reference just before ``t_end``);
    ``reference = "none"`` takes them from the signal instead (its value before
    ``t_start``, and its mean over the last 10 % of the window). ``t_end`` defaults to the end of the
    run. ``max`` / ``min`` are in the metric's unit: the signal's (e.g. ``"20 kPa"``),
    seconds (``"300 ms"``), percent (``5`` or ``"5 %"``), or a count.
    """

    name: str = Field(min_length=1)
    metric: str
    signal: str | None = None
    reference: str | None = None
    t_start: Duration = Field(default=0.0, ge=0)
    t_end: Duration | None = None
    tolerance: Dimensionless = Field(default=0.02, gt=0, lt=1)
    order: Dimensionless = Field(default=1.0, gt=0)
    detrend: Literal["mean", "linear"] = "linear"
    lower: float = U_V_MIN
    upper: float = U_V_MAX
    initial: float | None = None
    final: float | None = None
    max: float | None = None
    min: float | None = None

    @field_validator("metric")
    @classmethod
    def _known_metric(cls, metric: str) -> str:
        if metric not in METRICS:
            raise ValueError(f"unknown metric {metric!r}; known: {', '.join(METRICS)}")
        return metric

    @field_validator("signal")
    @classmethod
    def _known_signal(cls, signal: str | None) -> str | None:
        return None if signal is None else resolve_signal(signal)

    @property
    def column(self) -> str:
        """The result column the metric reads: ``signal``, or the metric's default."""
        return self.signal if self.signal is not None else resolve_signal(METRICS[self.metric].default_signal)

    @field_validator("reference")
    @classmethod
    def _known_reference(cls, reference: str | None) -> str | None:
        if reference is None or reference == "none":
            return reference
        return resolve_signal(reference)

    @field_validator("t_end")
    @classmethod
    def _after_start(cls, t_end: float | None, info: ValidationInfo) -> float | None:
        t_start = info.data.get("t_start")
        if t_end is not None and t_start is not None and t_end <= t_start:
            raise ValueError(f"t_end ({t_end:g} s) must be after t_start ({t_start:g} s)")
        return t_end

    @field_validator("lower", "upper", "initial", "final", mode="before")
    @classmethod
    def _signal_value(cls, value: Any, info: ValidationInfo) -> float | None:
        if value is None:
            return None
        signal = _signal_so_far(info)
        return math.nan if signal is None else to_si(value, signal_dimension(signal))

    @field_validator("max", "min", mode="before")
    @classmethod
    def _bound_value(cls, value: Any, info: ValidationInfo) -> float | None:
        if value is None:
            return None
        metric, signal = info.data.get("metric"), _signal_so_far(info)
        if metric is None or signal is None:
            return math.nan  # reported at metric / signal already
        return to_si(value, bound_dimension(metric, signal))

    @model_validator(mode="after")
    def _bounded(self) -> Check:
        if self.max is None and self.min is None:
            raise ValueError("a check needs a bound: max, min or both")
        if self.max is not None and self.min is not None and self.min > self.max:
            raise ValueError(f"min ({self.min:g}) is above max ({self.max:g})")
        return self


# -- sweeps -----------------------------------------------------------------------------


class Uniform(Strict):
    """Uniform on ``[low, high]`` (values already in SI)."""

    distribution: Literal["uniform"]
    low: float
    high: float


class Normal(Strict):
    """Normal with ``mean`` and standard deviation ``std`` (SI)."""

    distribution: Literal["normal"]
    mean: float
    std: float = Field(gt=0)


class Choice(Strict):
    """One of ``values``, equally likely (SI)."""

    distribution: Literal["choice"]
    values: list[float] = Field(min_length=1)


def _registered(model: type[BaseModel]) -> Any:
    """Register a generated model in this module, so that it pickles."""
    model.__module__ = __name__
    model.__qualname__ = model.__name__
    globals().setdefault(model.__name__, model)
    return model


@cache
def _distribution_type(dimension: Dimension) -> Any:
    """Uniform / Normal / Choice whose values are of ``dimension``."""
    value = quantity_type(dimension)
    suffix = re.sub(r"\W", "_", dimension.name.title().replace(" ", ""))
    uniform = _registered(create_model(f"Uniform{suffix}", __base__=Uniform, low=(value, ...), high=(value, ...)))
    normal = _registered(
        create_model(
            f"Normal{suffix}",
            __base__=Normal,
            mean=(value, ...),
            std=(Annotated[value, Field(gt=0)], ...),
        )
    )
    choice = _registered(
        create_model(f"Choice{suffix}", __base__=Choice, values=(Annotated[list[value], Field(min_length=1)], ...))  # type: ignore[valid-type]
    )
    return Annotated[uniform | normal | choice, Field(discriminator="distribution")]


@cache
def _grid_axis_type(dimension: Dimension) -> Any:
    """A grid axis: a non-empty list of values of ``dimension``."""
    return Annotated[list[quantity_type(dimension)], Field(min_length=1)]  # type: ignore[misc]


def _axes_model(name: str, dimensions: Mapping[str, Dimension], kind: Literal["grid", "monte_carlo"]) -> Any:
    """A sweep's axes of one target: a :class:`KeyedTable` of lists (grid) or distributions."""
    axis = _grid_axis_type if kind == "grid" else _distribution_type
    for dimension in set(dimensions.values()):
        axis(dimension)  # the distribution models exist at import, so that a Dask worker unpickles them
    return keyed_table({key: partial(axis, dimension) for key, dimension in dimensions.items()}, f"{name}: sweep axes")


def _real(table: ParameterTable) -> dict[str, Dimension]:
    """The Real parameters of a table, the ones a sweep can vary."""
    return {name: parameter.dimension for name, parameter in table.items() if parameter.type == "Real"}


_DESIGN_AXES = {key: dimension for key, dimension in DESIGN_INPUTS.items() if key != "w1_filter_order"}
#: Inputs a sweep can set: a constant shaft speed in place of the scenario's profile.
_INPUT_AXES = {"shaft_speed": ANGULAR_SPEED}

PlantGrid = _axes_model("PlantGrid", _real(PLANT_PARAMETERS), "grid")
ControllerGrid = _axes_model("ControllerGrid", _real(CONTROLLER_PARAMETERS), "grid")
DesignGrid = _axes_model("DesignGrid", _DESIGN_AXES, "grid")
PlantDistributions = _axes_model("PlantDistributions", _real(PLANT_PARAMETERS), "monte_carlo")
ControllerDistributions = _axes_model("ControllerDistributions", _real(CONTROLLER_PARAMETERS), "monte_carlo")
DesignDistributions = _axes_model("DesignDistributions", _DESIGN_AXES, "monte_carlo")
InputsGrid = _axes_model("InputsGrid", _INPUT_AXES, "grid")
InputsDistributions = _axes_model("InputsDistributions", _INPUT_AXES, "monte_carlo")

#: What a sweep axis changes: a plant or controller FMU parameter, a design input (the
#: controller is redesigned for every run), or an input (``inputs.shaft_speed``: a
#: constant speed instead of the scenario's profile).
SweepTarget = Literal["plant", "controller", "design", "inputs"]


class GridSweep(Strict):
    """``[sweep] method = "grid"``: every combination of the listed values."""

    method: Literal["grid"]
    plant: PlantGrid = Field(default_factory=KeyedTable)  # type: ignore[valid-type]
    controller: ControllerGrid = Field(default_factory=KeyedTable)  # type: ignore[valid-type]
    design: DesignGrid = Field(default_factory=KeyedTable)  # type: ignore[valid-type]
    inputs: InputsGrid = Field(default_factory=KeyedTable)  # type: ignore[valid-type]

    def axes(self) -> dict[tuple[SweepTarget, str], list[float]]:
        """``{(target, name): values}`` of every swept parameter (plant, controller, design, inputs)."""
        return _set_axes(self.plant, self.controller, self.design, self.inputs)


class MonteCarloSweep(Strict):
    """``[sweep] method = "monte_carlo"``: ``samples`` draws from seeded distributions."""

    method: Literal["monte_carlo"]
    seed: int
    samples: int = Field(gt=0)
    plant: PlantDistributions = Field(default_factory=KeyedTable)  # type: ignore[valid-type]
    controller: ControllerDistributions = Field(default_factory=KeyedTable)  # type: ignore[valid-type]
    design: DesignDistributions = Field(default_factory=KeyedTable)  # type: ignore[valid-type]
    inputs: InputsDistributions = Field(default_factory=KeyedTable)  # type: ignore[valid-type]

    def axes(self) -> dict[tuple[SweepTarget, str], Any]:
        """``{(target, name): distribution}`` of every swept parameter."""
        return _set_axes(self.plant, self.controller, self.design, self.inputs)


def _set_axes(plant: KeyedTable, controller: KeyedTable, design: KeyedTable,
              inputs: KeyedTable) -> dict[tuple[SweepTarget, str], Any]:
    axes: dict[tuple[SweepTarget, str], Any] = {}
    targets: tuple[tuple[SweepTarget, KeyedTable], ...] = (
        ("plant", plant), ("controller", controller), ("design", design), ("inputs", inputs))
    for target, table in targets:
        for name, value in table.values().items():
            axes[(target, name)] = value
    return axes


Sweep = Annotated[GridSweep | MonteCarloSweep, Field(discriminator="method")]


# -- the scenario -----------------------------------------------------------------------


class Scenario(Strict):
    """A whole scenario file.

    Times are in s, pressures in Pa, speeds in rad/s, voltages in V.
    """

    name: str = Field(min_length=1)
    description: str = ""
    duration: Duration = Field(gt=0)
    #: Communication step of the master (s): a whole multiple of Ts = 1 ms.
    communication_step: Duration = Field(default=CONTROLLER_TS, gt=0)
    plant: Plant = Field(default_factory=lambda: FmuPlant(kind="fmu"))
    controller: Controller = Field(default_factory=Controller)
    inputs: Inputs
    events: list[Event] = Field(default_factory=list)
    #: The run must end early in the safe state (a rig fault the master detects): the
    #: abort is then a pass, reported as the check ``safe stop``, not an error.
    expect_safe_stop: bool = False
    checks: list[Check] = Field(default_factory=list)
    sweep: Sweep | None = None

    @model_validator(mode="before")
    @classmethod
    def _name_checks(cls, data: Any) -> Any:
        """Give unnamed checks the name ``<metric>_<index>``."""
        if isinstance(data, dict) and isinstance(data.get("checks"), list):
            checks = [
                {"name": f"{check.get('metric', 'check')}_{index}", **check}
                if isinstance(check, dict) and "name" not in check
                else check
                for index, check in enumerate(data["checks"])
            ]
            data = {**data, "checks": checks}
        return data

    @field_validator("communication_step")
    @classmethod
    def _multiple_of_ts(cls, step: float) -> float:
        ratio = step / CONTROLLER_TS
        if ratio < 1 - STEP_TOLERANCE or abs(ratio - round(ratio)) > STEP_TOLERANCE * max(1.0, ratio):
            raise ValueError(
                f"must be a whole multiple of the controller sample time Ts = {CONTROLLER_TS * 1e3:g} ms "
                f"(got {step * 1e3:g} ms)"
            )
        return round(ratio) * CONTROLLER_TS

    def steps(self) -> int:
        """Number of communication steps in the run (the last one ends at or after ``duration``)."""
        return math.ceil(self.duration / self.communication_step - STEP_TOLERANCE)



