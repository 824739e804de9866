"""The variable table: one TOML file per FMU, the single source of every variable.

Both ``modelDescription.xml`` and the C value-reference header are generated from it
(:mod:`smartbrake.fmu_src.generate`), so the two can never drift apart.

A table looks like::

    [model]
    identifier = "HydraulicBrake"
    description = "..."
    interfaces = ["ModelExchange", "CoSimulation"]
    default_experiment = { start = 0.0, stop = 2.0, step = 1e-3, tolerance = 1e-6 }

    [[variable]]
    name = "p_c"
    type = "Real"                  # Real | Integer | Boolean
    causality = "output"           # parameter | input | output | local | calculatedParameter
    variability = "continuous"     # constant | fixed | tunable | discrete | continuous
    unit = "Pa"
    display_unit = "MPa"
    state = true                   # a continuous state: a der(p_c) variable is generated
    depends = ["p_c"]              # ModelStructure dependencies of an output
    der_depends = ["p_c", "p_o"]   # dependencies of der(p_c)
    init_depends = ["p_c_start"]   # InitialUnknowns dependencies: the inputs and initial="exact"
    der_init_depends = ["k_pc"]    # variables (parameters) its initial value is computed from
    description = "caliper pressure"

An array variable has ``dims = [5, 5]`` and expands to ``Phi[1,1]`` ... ``Phi[5,5]``
(structured naming, row-major). Its start values come from ``start`` (a nested list) or
from ``start_from = "Phi"``, a key of the defaults mapping handed to :func:`load_table`.
``unit`` of an array may be a nested list of per-element units.

An initial unknown without ``init_depends`` (``der_init_depends`` for the derivative of a
state) gets no ``dependencies`` attribute: FMI's "depends on every known", safe but coarse.

Value references are global and grouped by type: Reals first, then Integers, then
Booleans, each in table order, so every type's values sit in one contiguous C array.
"""

from __future__ import annotations

import hashlib
import itertools
from collections import Counter
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from smartbrake.errors import InputError

#: ``fmu_src/``: one folder per model, each with its ``variables.toml``.
SRC = Path(__file__).resolve().parent

#: A value of an FMU parameter or start value: a Real, an Integer or a Boolean.
ParameterValue = float | int | bool

TYPES = ("Real", "Integer", "Boolean")
CAUSALITIES = ("parameter", "calculatedParameter", "input", "output", "local")
VARIABILITIES = ("constant", "fixed", "tunable", "discrete", "continuous")
INTERFACES = ("ModelExchange", "CoSimulation")


@dataclass(frozen=True)
class Variable:
    """One scalar variable of an FMU, after array expansion."""

    name: str
    type: str
    causality: str
    variability: str
    description: str
    vr: int
    start: ParameterValue | None = None
    unit: str | None = None
    display_unit: str | None = None
    min: float | int | None = None
    max: float | int | None = None
    state: bool = False
    derivative_of: str | None = None
    depends: tuple[str, ...] | None = None
    init_depends: tuple[str, ...] | None = None
    c_name: str = ""
    array: str | None = None

    @property
    def initial(self) -> str | None:
        """The FMI ``initial`` attribute, derived from causality and start."""
        if self.causality in ("parameter",):
            return "exact"
        if self.causality == "calculatedParameter":
            return "calculated"
        if self.causality == "input":
            return None
        if self.derivative_of is not None:
            return "calculated"
        if self.causality == "output":
            return "calculated"
        if self.causality == "local":
            return "calculated" if self.start is None else None
        return None


@dataclass(frozen=True)
class Table:
    """Every variable of one FMU, in value-reference order."""

    identifier: str
    description: str
    interfaces: tuple[str, ...]
    default_experiment: Mapping[str, float]
    variables: tuple[Variable, ...]
    source_files: tuple[str, ...]
    capabilities: Mapping[str, Any] = field(default_factory=dict)

    @property
    def event_indicators(self) -> int:
        """How many ME event indicators the model has (``[model] capabilities.event_indicators``)."""
        return int(self.capabilities.get("event_indicators", 0))

    def of_type(self, type_: str) -> list[Variable]:
        return [v for v in self.variables if v.type == type_]

    @property
    def states(self) -> list[Variable]:
        return [v for v in self.variables if v.state]

    def by_name(self, name: str) -> Variable:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(name)

    @property
    def guid(self) -> str:
        """A GUID that changes whenever anything in the table changes."""
        text = repr((self.identifier, self.interfaces, self.variables))
        h = hashlib.sha256(text.encode()).hexdigest()
        return f"{{{h[:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:32]}}}"


def _expand_names(name: str, dims: Sequence[int]) -> list[tuple[str, tuple[int, ...]]]:
    ranges = [range(1, d + 1) for d in dims]
    return [(f"{name}[{','.join(map(str, idx))}]", idx) for idx in itertools.product(*ranges)]


def _element(value: Any, idx: tuple[int, ...]) -> Any:
    for i in idx:
        value = value[i - 1]
    return value


def _c_name(name: str) -> str:
    out = name.replace("(", "_").replace(")", "").replace("[", "_").replace("]", "").replace(",", "_")
    return out


def _per_second(unit: str | None) -> str:
    """The unit of a time derivative: ``Pa`` -> ``Pa/s``, ``Pa/s`` -> ``Pa/s2``."""
    if not unit or unit == "1":
        return "1/s"
    num, _, den = unit.partition("/")
    if not den:
        return f"{num}/s"
    return f"{num}/s2" if den == "s" else f"{num}/({den.strip('()')}.s)"


def table_path(identifier: str) -> Path:
    """The variable table of one model: ``fmu_src/<identifier>/variables.toml``."""
    return SRC / identifier / "variables.toml"


def load_table(path: Path, defaults: Mapping[str, Any] | None = None, *, require_starts: bool = True) -> Table:
    """Read a variable table and expand it into scalar variables with value references.

    Parameters
    ----------
    path
        The TOML table.
    defaults
        Start values for array variables that say ``start_from = KEY``.
    require_starts
        False: a ``start_from`` key missing from ``defaults`` leaves the start value None
        (for tools that need names, types, units and ranges, not the start values).

    Raises
    ------
    InputError
        On an unknown type, causality or variability, a duplicate name, or a missing start.
    """
    defaults = defaults or {}
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: {exc}") from None
    model = data["model"]
    raw = data.get("variable", [])
    scalars: list[dict[str, Any]] = []
    for entry in raw:
        where = f"{path}: variable {entry.get('name', '?')!r}"
        for key, allowed in (("type", TYPES), ("causality", CAUSALITIES), ("variability", VARIABILITIES)):
            if entry.get(key) not in allowed:
                raise InputError(f"{where}: {key} must be one of {', '.join(allowed)}")
        if "description" not in entry:
            raise InputError(f"{where}: every variable needs a description")
        start = entry.get("start")
        if "start_from" in entry:
            if entry["start_from"] not in defaults and require_starts:
                raise InputError(f"{where}: start_from {entry['start_from']!r} is not in the defaults")
            start = defaults.get(entry["start_from"])
        dims = entry.get("dims")
        base = {k: v for k, v in entry.items() if k not in ("dims", "start", "start_from", "unit", "der_init_depends")}
        if dims:
            for name, idx in _expand_names(entry["name"], dims):
                unit = entry.get("unit")
                item = dict(base, name=name, start=_element(start, idx) if start is not None else None,
                            unit=_element(unit, idx) if isinstance(unit, list) else unit,
                            array=entry["name"])
                scalars.append(item)
        else:
            scalars.append(dict(base, start=start, unit=entry.get("unit")))
        if entry.get("state"):
            scalars.append({
                "name": f"der({entry['name']})", "type": "Real", "causality": "local",
                "variability": "continuous", "unit": _per_second(entry.get("unit")),
                "description": f"time derivative of {entry['name']}", "derivative_of": entry["name"],
                "depends": entry.get("der_depends"), "init_depends": entry.get("der_init_depends"),
            })
    names = [s["name"] for s in scalars]
    duplicates = {n for n, count in Counter(names).items() if count > 1}
    if duplicates:
        raise InputError(f"{path}: duplicate variable names {sorted(duplicates)}")
    ordered = [s for t in TYPES for s in scalars if s["type"] == t]
    variables = []
    for vr, s in enumerate(ordered):
        if s["causality"] in ("parameter", "input") and s.get("start") is None and require_starts:
            raise InputError(f"{path}: variable {s['name']!r} needs a start value")
        start = s.get("start")
        if start is not None:
            start = {"Real": float, "Integer": int, "Boolean": bool}[s["type"]](start)
        depends = s.get("depends")
        init_depends = s.get("init_depends")
        variables.append(Variable(
            name=s["name"], type=s["type"], causality=s["causality"], variability=s["variability"],
            description=s["description"], vr=vr, start=start, unit=s.get("unit"),
            display_unit=s.get("display_unit"), min=s.get("min"), max=s.get("max"),
            state=bool(s.get("state", False)), derivative_of=s.get("derivative_of"),
            depends=tuple(depends) if depends is not None else None,
            init_depends=tuple(init_depends) if init_depends is not None else None, c_name=_c_name(s["name"]),
            array=s.get("array"),
        ))
    # sets, once: the controller's table has over a thousand variables (a scan per variable
    # made reading it quadratic, a second at every import of the scenario schema)
    name_set = set(names)
    known = {w.name for w in variables if w.causality == "input" or w.initial == "exact"}
    for v in variables:
        for dep in v.depends or ():
            if dep not in name_set:
                raise InputError(f"{path}: {v.name} depends on unknown variable {dep!r}")
        for dep in v.init_depends or ():
            if dep not in known:
                raise InputError(f"{path}: the initial value of {v.name} depends on {dep!r}, "
                                 "which is not an input or a variable with initial=\"exact\"")
    interfaces = tuple(model["interfaces"])
    for i in interfaces:
        if i not in INTERFACES:
            raise InputError(f"{path}: unknown interface {i!r}")
    return Table(
        identifier=model["identifier"], description=model["description"], interfaces=interfaces,
        default_experiment=model.get("default_experiment", {}), variables=tuple(variables),
        source_files=tuple(model.get("source_files", ["fmi_layer.c", "model.c"])),
        capabilities=model.get("capabilities", {}),
    )
