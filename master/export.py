"""``smartbrake export``: the closed loop as an SSP archive and as an OSP system structure.

Both files describe the same system as :func:`smartbrake.master.closed_loop.closed_loop`:
the two FMUs, the three connections ``plant.p_c -> controller.p_c``,
``plant.p_o -> controller.p_o`` and ``controller.u_v -> plant.u_v``, and the start
values of every parameter that was set. Another wiring of checked FMUs is a
:class:`System` of components (:class:`Component`), written by the same functions (the emergency
stop's four FMUs: :func:`smartbrake.scenarios.emergency.export_system`).

External signals
----------------
The closed loop has three external signals (``p_ref``, ``shaft_speed``,
``u_v_open_loop``). An SSP or OSP system has no time-varying sources, so in the
exported system they are **constant start values of the unconnected inputs**:
``controller.p_ref``, ``controller.shaft_speed``, ``controller.u_v_open_loop`` and
``plant.shaft_speed``. FMI 2.0 keeps an input at its last set value, so a start value is
a constant signal. A time-varying reference needs the engine's own mechanism (libcosim
scenarios or override manipulators, Ecos scenarios, fmpy.ssp's ``input``), which is not
part of either file format.

What each engine makes of it
----------------------------
libcosim (SSP and OSP), Ecos (SSP) and fmpy.ssp all step every FMU on the values of the
previous communication point: a connected value arrives one step late. That is the
project master's ``algorithm="jacobi"``, and the exported system reproduces a Jacobi run
of the master, not a Gauss-Seidel one.

The SSP archive is written so that all three readers accept it unchanged:

- the usual prefixes ``ssd:``, ``ssc:``, ``ssv:`` literally (libcosim and Ecos match
  element names, not namespaces);
- component connectors for the connected inputs and for every output, but *not* for the
  unconnected inputs (fmpy.ssp sets every declared input connector before each step,
  to 0.0 when nothing drives it, which would override the start values);
- parameter values in one ``.ssv`` file per component, bound on the component (names
  relative to the component), in a parameter set named :data:`PARAMETER_SET`
  (libcosim applies the first set of each component by default; Ecos applies the set
  named in ``init``; fmpy.ssp ignores bindings and takes a ``parameter_set`` argument
  whose names are prefixed with the component name: :func:`fmpy_parameter_set`);
- the step size in the OSP annotation of ``ssd:DefaultExperiment``, which libcosim reads.
"""

from __future__ import annotations

import argparse
import itertools
import math
import shutil
import sys
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol
from xml.sax.saxutils import quoteattr

from smartbrake.arguments import Parser, Quantity, WholeNumber, number_or_text
from smartbrake.controller.design import Design, load_default_design
from smartbrake.errors import InputError
from smartbrake.fmu_src import fmu_cache
from smartbrake.fmu_src.controller_defaults import applied_mode2, design_parameters
from smartbrake.fmu_src.parameter_sets import load_parameter_set
from smartbrake.fmu_src.plant_defaults import U_V_MAX, U_V_MIN, U_ZERO, max_reference_pressure
from smartbrake.master.closed_loop import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS
from smartbrake.master.fmu_check import CONTROLLER_CONTRACT, PLANT_CONTRACT, CheckedFMU, check_fmu
from smartbrake.master.slot import PLANT_INPUTS, PLANT_OUTPUTS, ParameterValue
from smartbrake.units import ANGULAR_SPEED, DURATION, PRESSURE, VOLTAGE, dimension_for, to_si

#: Name of the parameter set in the SSP archive (one per component, same name).
PARAMETER_SET = "smartbrake"
#: Component / simulator names, as in the project's master.
PLANT, CONTROLLER = "plant", "controller"
#: A connection: (source slot, output, destination slot, input).
Connection = tuple[str, str, str, str]
#: The connections of the closed loop.
CONNECTIONS: tuple[Connection, ...] = (
    (PLANT, "p_c", CONTROLLER, "p_c"),
    (PLANT, "p_o", CONTROLLER, "p_o"),
    (CONTROLLER, "u_v", PLANT, "u_v"),
)
#: Inputs no connection drives: the external signals, exported as start values.
UNCONNECTED_INPUTS: Mapping[str, tuple[str, ...]] = {
    PLANT: tuple(n for n in PLANT_INPUTS if (PLANT, n) not in {(c[2], c[3]) for c in CONNECTIONS}),
    CONTROLLER: tuple(n for n in CONTROLLER_INPUTS if (CONTROLLER, n) not in {(c[2], c[3]) for c in CONNECTIONS}),
}
#: The external signals as the master feeds them every step (``input.NAME``, as the recorded columns), for
#: :func:`start_value` in a run (``smartbrake simulate``); an exported system takes them as start values.
SIGNAL_FEEDS: tuple[Connection, ...] = tuple(("input", n, slot, n) for slot, names in UNCONNECTED_INPUTS.items()
                                             for n in names)
_OUTPUTS = {PLANT: PLANT_OUTPUTS, CONTROLLER: CONTROLLER_OUTPUTS}
#: The option of each external signal: export writes the signals as start values, so a ``--set`` of one
#: would be a second way in.
SIGNAL_OPTIONS = {"p_ref": "--p-ref", "shaft_speed": "--shaft-speed", "u_v_open_loop": "--u-v-open-loop"}

MPA = 1e6
#: The controller's modes (BrakeController's ``mode``, min to max), as ``--mode`` lists them.
CONTROLLER_MODES = {0: "open loop", 1: "the paper's controller", 2: "the paper's controller with w2 cancellation"}


@dataclass(frozen=True)
class ClosedLoopSystem:
    """The closed loop with constant external signals, ready to be written out.

    Parameters
    ----------
    plant_fmu, controller_fmu
        The two FMUs.
    step
        Communication step in s.
    p_ref
        Constant caliper-pressure reference in Pa.
    shaft_speed
        Constant shaft speed in rad/s (drives both the plant and the controller input).
    u_v_open_loop
        Constant open-loop valve voltage in V (used by controller mode 0).
    parameters
        Start values by slot name (``"plant"``, ``"controller"``) and variable name.
    stop_time
        Stop time of the default experiment in s.
    """

    plant_fmu: Path
    controller_fmu: Path
    step: float = 1e-3
    p_ref: float = 0.0
    shaft_speed: float = 0.0
    u_v_open_loop: float = U_ZERO
    parameters: Mapping[str, Mapping[str, ParameterValue]] = field(default_factory=dict)
    stop_time: float = 2.0

    def signals(self) -> dict[str, float]:
        """The external signals of :data:`smartbrake.master.closed_loop.SIGNALS` as constants."""
        return {"p_ref": self.p_ref, "shaft_speed": self.shaft_speed, "u_v_open_loop": self.u_v_open_loop}


@dataclass(frozen=True)
class Component:
    """One FMU of an exported system: its slot name, the checked FMU, its typed start values
    (:func:`typed_value`) and the outputs it offers as connectors."""

    name: str
    fmu: CheckedFMU
    start_values: dict[str, ParameterValue]
    outputs: tuple[str, ...]

    @property
    def resource(self) -> str:
        return f"resources/{self.fmu.path.name}"


@dataclass(frozen=True)
class System:
    """What the files describe: components wired by connections, a step and a stop time.
    :class:`ClosedLoopSystem` makes the closed loop's; any other wiring of checked FMUs
    (the emergency stop's four) is written the same way."""

    name: str  # the ssd:System's name
    description: str
    components: tuple[Component, ...]
    connections: tuple[Connection, ...]
    step: float
    stop_time: float

    @staticmethod
    def check_times(step: float, stop_time: float) -> None:
        if not (math.isfinite(step) and step > 0):
            raise InputError(f"step {step} s must be a positive number")
        if not (math.isfinite(stop_time) and stop_time > 0):
            raise InputError(f"stop time {stop_time} s must be a positive number")

    def __post_init__(self) -> None:
        self.check_times(self.step, self.stop_time)
        files = [c.fmu.path.name for c in self.components]
        if len(set(files)) != len(files):
            raise InputError(f"two components have the same FMU file name ({', '.join(files)})")


def _components(system: ClosedLoopSystem) -> list[Component]:
    """Check both FMUs (before anything reads a binary) and type every start value."""
    System.check_times(system.step, system.stop_time)
    for name, value in system.signals().items():
        if not math.isfinite(value):
            raise InputError(f"{name} = {value} is not finite")
    unknown = set(system.parameters) - {PLANT, CONTROLLER}
    if unknown:
        raise InputError(f"parameters for unknown slot(s) {', '.join(sorted(unknown))}: use plant or controller")
    checked = {PLANT: check_fmu(system.plant_fmu, PLANT_CONTRACT, PLANT),
               CONTROLLER: check_fmu(system.controller_fmu, CONTROLLER_CONTRACT, CONTROLLER)}
    if checked[PLANT].path.name == checked[CONTROLLER].path.name:
        raise InputError(f"the plant and the controller FMU have the same file name {checked[PLANT].path.name!r}")
    signals = system.signals()
    external: dict[str, dict[str, ParameterValue]] = {
        PLANT: {"shaft_speed": signals["shaft_speed"]},
        CONTROLLER: {n: signals[n] for n in UNCONNECTED_INPUTS[CONTROLLER]},
    }
    components = []
    for name in (CONTROLLER, PLANT):
        fmu = checked[name]
        values: dict[str, ParameterValue] = dict(external[name])
        for var, value in system.parameters.get(name, {}).items():
            values[var] = typed_value(fmu, name, var, value)
        components.append(Component(name, fmu, values, _OUTPUTS[name]))
    return components


def _resolved(system: ClosedLoopSystem | System) -> System:
    if isinstance(system, System):
        return system
    return System("closed_loop", "BrakeController and HydraulicBrake in closed loop", tuple(_components(system)),
                  CONNECTIONS, system.step, system.stop_time)


#: What --p-ref takes (simulate: a staircase too; export: one value).
REFERENCE_HELP = ("pressure reference as in a scenario file: a bare number in Pa or a number with a unit "
                  "('0.5 MPa', '5 bar'), or (simulate) a staircase T:P,T:P,... ('0:0.2 MPa,500 ms:0.6 MPa'); "
                  "within [0, k_dc * (10 V - u_zero)], 1.05 MPa for the nominal plant")


def parse_reference(text: str, plant: Mapping[str, ParameterValue] | None = None) -> list[tuple[float, float]]:
    """``--p-ref``: one pressure, or a staircase ``T:P,T:P,...`` (each P from its time T on).

    Values as in a scenario file, through the one unit module: a bare number is SI (s, Pa),
    a string has a unit (``"0.7 MPa"``, ``"7bar"``, ``"500 ms"``). The same range check as a
    file's ``inputs.p_ref``: within [0, :func:`~smartbrake.fmu_src.plant_defaults.max_reference_pressure`]
    for the plant parameters ``plant`` (SI; the FMU's start values where missing).

    Returns
    -------
    list of (time in s, pressure in Pa)
        Sorted by time; the first step is at 0 s.

    Raises
    ------
    InputError
        Not a pressure or a staircase, times not increasing from 0, or a value out of range.
    """
    text = text.strip()
    parts = [part.partition(":") for part in text.split(",")] if ":" in text else [("0", ":", text)]
    try:
        steps = [(to_si(number_or_text(t), DURATION), to_si(number_or_text(v), PRESSURE)) for t, _, v in parts]
    except ValueError as exc:
        raise InputError(f"--p-ref {text!r}: {exc}") from None
    times = [t for t, _ in steps]
    if times[0] != 0.0 or any(b <= a for a, b in itertools.pairwise(times)):
        raise InputError(f"--p-ref {text!r}: the staircase must start at 0 s and its times must increase")
    p_max = max_reference_pressure(plant or {})
    for _, value in steps:
        if not 0.0 <= value <= p_max * (1 + 1e-9):
            raise InputError(f"--p-ref {text!r}: the pressure reference reaches {value / MPA:g} MPa, "
                             f"outside [0, {p_max / MPA:g}] MPa")
    return steps


class StartVariable(Protocol):
    """What types a start value: a modelDescription's variable, or the variable table's
    (:class:`smartbrake.fmu_src.vartable.Variable`, from which the modelDescription is generated)."""

    @property
    def type(self) -> str: ...
    @property
    def causality(self) -> str: ...
    @property
    def variability(self) -> str: ...
    @property
    def unit(self) -> str | None: ...
    @property
    def min(self) -> float | int | str | None: ...
    @property
    def max(self) -> float | int | str | None: ...


def typed_value(fmu: CheckedFMU, slot: str, name: str, value: ParameterValue | str,
                connections: Sequence[Connection] = CONNECTIONS) -> ParameterValue:
    """``value`` as the type of variable ``name`` of the FMU's modelDescription (:func:`start_value`)."""
    return start_value(fmu.variables.get(name), slot, name, value, fmu.path.name, connections)


def start_value(v: StartVariable | None, slot: str, name: str, value: ParameterValue | str, source: str,
                connections: Sequence[Connection] = CONNECTIONS) -> ParameterValue:
    """``value`` as the type of variable ``v`` (``slot.name`` of ``source``, None: no such variable),
    within its range; refuse variables that cannot take a start value (``connections``: the
    system's, the closed loop's by default; a run's also holds :data:`SIGNAL_FEEDS`), a connected
    input first. The one typing of every ``--set`` and file value.

    Raises
    ------
    InputError
        The variable does not exist, the value does not fit its type or range, or the variable
        is an output, a connected input or a local.
    """
    if v is None:
        raise InputError(f"{slot}.{name}: {source} has no variable {name!r}")
    for c in connections:
        if (c[2], c[3]) == (slot, name):
            raise InputError(f"{slot}.{name} is driven by a connection (from {c[0]}.{c[1]}, every step); it cannot be set")
    symbol = ""  # the unit the range is reported in
    try:
        if v.type == "Real":
            # as in a scenario file: a bare number in the variable's SI unit, or a number with a unit
            dimension = dimension_for(v.unit or getattr(getattr(v, "declaredType", None), "unit", None))
            try:
                out: ParameterValue = to_si(number_or_text(value) if isinstance(value, str) else float(value),
                                            dimension)
            except ValueError as exc:
                raise InputError(f"{slot}.{name} = {value!r}: {exc}") from None
            symbol = f" {dimension.symbol}" if dimension.symbol else ""
        elif v.type == "Integer":
            if isinstance(value, float) and not value.is_integer():
                raise ValueError
            out = int(value) if not isinstance(value, str) else int(value, 10)
        elif v.type == "Boolean":
            if isinstance(value, str):
                if value.lower() not in ("true", "false", "1", "0"):
                    raise ValueError
                out = value.lower() in ("true", "1")
            else:
                out = bool(value)
        else:
            raise InputError(f"{slot}.{name} has type {v.type}; only Real, Integer and Boolean can be set")
    except InputError:
        raise
    except (TypeError, ValueError):
        raise InputError(f"{slot}.{name} = {value!r} is not a valid {v.type}") from None
    low, high = (float(b) if b is not None else None for b in (v.min, v.max))
    if not isinstance(out, bool) and ((low is not None and out < low) or (high is not None and out > high)):
        raise InputError(f"{slot}.{name} = {out:g}{symbol} is outside {source}'s range "
                         f"[{'-inf' if low is None else f'{low:g}'}, {'inf' if high is None else f'{high:g}'}]")
    if v.causality not in ("parameter", "input"):
        raise InputError(f"{slot}.{name} is {v.causality}; only parameters and inputs take a start value")
    if v.variability == "constant":
        raise InputError(f"{slot}.{name} is a constant")
    return out


# ---------------------------------------------------------------------------- XML helpers

def _xml_value(value: ParameterValue) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))  # shortest round-trip form


def _type_name(value: ParameterValue) -> str:
    return "Boolean" if isinstance(value, bool) else "Integer" if isinstance(value, int) else "Real"


def _ssv(component: Component) -> str:
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
             f' version="1.0" name={quoteattr(PARAMETER_SET)}>',
             "  <ssv:Parameters>"]
    for name, value in component.start_values.items():
        lines.append(f"    <ssv:Parameter name={quoteattr(name)}>"
                     f"<ssv:{_type_name(value)} value={quoteattr(_xml_value(value))}/></ssv:Parameter>")
    lines += ["  </ssv:Parameters>", "</ssv:ParameterSet>", ""]
    return "\n".join(lines)


def _connector_lines(component: Component, connections: Sequence[Connection]) -> list[str]:
    lines = ["        <ssd:Connectors>"]
    inputs = [c[3] for c in connections if c[2] == component.name]
    for name in inputs:
        lines.append(f'          <ssd:Connector name={quoteattr(name)} kind="input"><ssc:Real/></ssd:Connector>')
    for name in component.outputs:
        lines.append(f'          <ssd:Connector name={quoteattr(name)} kind="output"><ssc:Real/></ssd:Connector>')
    lines.append("        </ssd:Connectors>")
    return lines


def ssd_text(system: ClosedLoopSystem | System) -> str:
    """The ``SystemStructure.ssd`` of the system (SSP 1.0)."""
    system = _resolved(system)
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<!-- The smartbrake closed loop (written by smartbrake export). Connected values are exchanged",
        "     at communication points: every engine that reads this steps the FMUs on the values of the",
        "     previous point (the master's algorithm 'jacobi'). The external signals p_ref, shaft_speed",
        "     and u_v_open_loop are constant start values of the unconnected inputs. -->",
        '<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"'
        ' xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"'
        ' xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
        ' xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"'
        ' name="smartbrake" version="1.0" generationTool="smartbrake export">',
        f"  <ssd:System name={quoteattr(system.name)} description={quoteattr(system.description)}>",
        "    <ssd:Elements>",
    ]
    for c in system.components:
        lines.append(f"      <ssd:Component name={quoteattr(c.name)} type=\"application/x-fmu-sharedlibrary\""
                     f" source={quoteattr(c.resource)}>")
        lines += _connector_lines(c, system.connections)
        lines += ["        <ssd:ParameterBindings>",
                  f"          <ssd:ParameterBinding source={quoteattr(f'resources/{c.name}.ssv')}/>",
                  "        </ssd:ParameterBindings>",
                  "      </ssd:Component>"]
    lines += ["    </ssd:Elements>", "    <ssd:Connections>"]
    for s_slot, s_var, d_slot, d_var in system.connections:
        lines.append(f"      <ssd:Connection startElement={quoteattr(s_slot)} startConnector={quoteattr(s_var)}"
                     f" endElement={quoteattr(d_slot)} endConnector={quoteattr(d_var)}/>")
    lines += [
        "    </ssd:Connections>",
        "  </ssd:System>",
        f'  <ssd:DefaultExperiment startTime="0.0" stopTime={quoteattr(repr(float(system.stop_time)))}>',
        "    <ssd:Annotations>",
        '      <ssc:Annotation type="com.opensimulationplatform">',
        "        <osp:Algorithm>",
        f"          <osp:FixedStepAlgorithm baseStepSize={quoteattr(repr(float(system.step)))}/>",
        "        </osp:Algorithm>",
        "      </ssc:Annotation>",
        "    </ssd:Annotations>",
        "  </ssd:DefaultExperiment>",
        "</ssd:SystemStructureDescription>",
        "",
    ]
    return "\n".join(lines)


def write_ssp(system: ClosedLoopSystem | System, path: Path) -> Path:
    """Write the system as an SSP 1.0 archive at ``path`` (``.ssp``).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    FMUError
        An FMU does not fit its slot.
    InputError
        A parameter does not exist or does not fit its variable.
    """
    system = _resolved(system)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd_text(system))
        for c in system.components:
            z.write(c.fmu.path, c.resource)
            z.writestr(f"resources/{c.name}.ssv", _ssv(c))
    tmp.replace(path)
    return path


def osp_text(system: ClosedLoopSystem | System) -> str:
    """The ``OspSystemStructure.xml`` of the system (libcosim's format, FMUs beside it)."""
    system = _resolved(system)
    step = repr(float(system.step))
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<!-- The smartbrake closed loop (written by smartbrake export): libcosim's fixed-step algorithm",
        "     delivers a connected value one step late (the master's algorithm 'jacobi'). The external",
        "     signals are constant initial values of the unconnected inputs. -->",
        '<OspSystemStructure xmlns="http://opensimulationplatform.com/MSMI/OSPSystemStructure" version="0.1">',
        "  <StartTime>0.0</StartTime>",
        f"  <BaseStepSize>{step}</BaseStepSize>",
        "  <Algorithm>fixedStep</Algorithm>",
        "  <Simulators>",
    ]
    for c in system.components:
        lines.append(f"    <Simulator name={quoteattr(c.name)} source={quoteattr(c.fmu.path.name)}"
                     f" stepSize={quoteattr(step)}>")
        lines.append("      <InitialValues>")
        for name, value in c.start_values.items():
            lines.append(f"        <InitialValue variable={quoteattr(name)}>"
                         f"<{_type_name(value)} value={quoteattr(_xml_value(value))}/></InitialValue>")
        lines += ["      </InitialValues>", "    </Simulator>"]
    lines += ["  </Simulators>", "  <Connections>"]
    for s_slot, s_var, d_slot, d_var in system.connections:
        lines += ["    <VariableConnection>",
                  f"      <Variable simulator={quoteattr(s_slot)} name={quoteattr(s_var)}/>",
                  f"      <Variable simulator={quoteattr(d_slot)} name={quoteattr(d_var)}/>",
                  "    </VariableConnection>"]
    lines += ["  </Connections>", "</OspSystemStructure>", ""]
    return "\n".join(lines)


def write_osp(system: ClosedLoopSystem | System, folder: Path) -> Path:
    """Write ``folder/OspSystemStructure.xml`` and copies of the FMUs beside it.

    Returns
    -------
    Path
        The path of ``OspSystemStructure.xml``.
    """
    system = _resolved(system)
    folder.mkdir(parents=True, exist_ok=True)
    for c in system.components:
        target = folder / c.fmu.path.name
        if target.resolve() != c.fmu.path.resolve():
            shutil.copyfile(c.fmu.path, target)
    out = folder / "OspSystemStructure.xml"
    out.write_text(osp_text(system))
    return out


def fmpy_parameter_set(ssp: Path) -> object:
    """The archive's parameter values as the one ``parameter_set`` fmpy.ssp takes.

    fmpy.ssp does not apply the ``ssd:ParameterBinding`` of a component; it applies one
    parameter set whose names start with the component's name (``controller.mode``).
    This reads every component's ``.ssv`` from the archive and prefixes the names.
    """
    from fmpy.ssp.ssd import ParameterSet, read_ssd, read_ssv

    ssd = read_ssd(str(ssp))
    merged = ParameterSet(name=PARAMETER_SET)
    for component in ssd.system.elements:
        for binding in getattr(component, "parameterBindings", []):
            if binding.source is None:
                continue
            for p in read_ssv(str(ssp), resource=binding.source).parameters:
                p.name = f"{component.name}.{p.name}"
                merged.parameters.append(p)
    return merged


# ---------------------------------------------------------------------------- command line

def parse_assignment(text: str) -> tuple[str, str, str]:
    """``"plant.k_pc=45"`` -> ``("plant", "k_pc", "45")``.

    Raises
    ------
    InputError
        Not of the form ``plant.NAME=VALUE`` or ``controller.NAME=VALUE``.
    """
    target, sep, value = text.partition("=")
    slot, dot, name = target.strip().partition(".")
    if not sep or not dot or not name or not value.strip():
        raise InputError(f"--set {text!r}: use plant.NAME=VALUE or controller.NAME=VALUE")
    if slot not in (PLANT, CONTROLLER):
        raise InputError(f"--set {text!r}: unknown slot {slot!r}, use plant or controller")
    return slot, name.strip(), value.strip()


def assignments(texts: Sequence[str], mode: int | None = None) -> dict[str, dict[str, ParameterValue | str]]:
    """``--set`` options (and ``--mode``) as parameters by slot; values stay text until typed.

    Raises
    ------
    InputError
        ``--mode`` and a ``--set controller.mode`` both given: one line naming both.
    """
    out: dict[str, dict[str, ParameterValue | str]] = {}
    if mode is not None:
        out.setdefault(CONTROLLER, {})["mode"] = mode
    for text in texts:
        slot, name, value = parse_assignment(text)
        if mode is not None and (slot, name) == (CONTROLLER, "mode"):
            raise InputError(f"--mode {mode} and --set {text} both set controller.mode: give one of them")
        out.setdefault(slot, {})[name] = value
    return out


def refuse_signal_sets(params: Mapping[str, Mapping[str, ParameterValue | str]]) -> None:
    """Refuse a ``--set`` of an external signal in an export (each has its own option, with a default).

    Raises
    ------
    InputError
        One line naming the ``--set`` and the signal's option.
    """
    for _, signal, slot, name in SIGNAL_FEEDS:
        if name in params.get(slot, {}):
            option = SIGNAL_OPTIONS[signal]
            raise InputError(f"--set {slot}.{name}={params[slot][name]} and {option} both give {slot}.{name} "
                             f"(an external signal, exported as its start value): give it with {option} only")


def plant_parameters(params: Mapping[str, Mapping[str, ParameterValue | str]],
                     parameter_set: str | None) -> dict[str, ParameterValue | str]:
    """The plant's parameters of an export or a simulation with ``--plant``: the values of the parameter
    set (a file or a named set, as a scenario's ``[plant] parameter_set``), under those of ``params``
    (``--set plant.NAME=VALUE``).

    Raises
    ------
    InputError
        An unknown set, or an unreadable or malformed file: one line naming ``--plant``.
    """
    given = dict(params.get(PLANT, {}))
    if parameter_set is None:
        return given
    try:
        values = load_parameter_set(parameter_set)
    except InputError as exc:
        raise InputError(f"--plant {parameter_set}: {exc}") from None
    return {**values, **given}


def controller_design(params: Mapping[str, Mapping[str, ParameterValue | str]], controller: CheckedFMU,
                      design: Path | None, mode2_design: str | None) -> tuple[dict[str, ParameterValue | str], list[str]]:
    """The controller's parameters of an export or a simulation with ``--design`` and ``--mode2-design``: the values a run
    of a scenario with ``design`` and ``mode2_design`` in its ``[controller]`` sets, under those of
    ``params`` (``--set``, ``--mode``), and the run's notes.

    As the scenario runner: the design's parameters (:func:`~smartbrake.fmu_src.controller_defaults.design_parameters`),
    then mode 2's schedule and the design's choice of canceller
    (:func:`~smartbrake.fmu_src.controller_defaults.applied_mode2`, on ``design`` or the shipped one),
    then ``params``; where mode 2 is asked for and the design ships it as mode 1, ``mode = 1``.

    Raises
    ------
    InputError
        An unreadable design file, an unknown mode-2 design, or a choice predicted on another plant.
    """
    given = dict(params.get(CONTROLLER, {}))
    if design is None and mode2_design is None:
        return given, []
    base = Design.from_json(design) if design is not None else load_default_design()
    values: dict[str, ParameterValue | str] = dict(design_parameters(base)) if design is not None else {}
    if mode2_design is None:
        return {**values, **given}, []
    mode = (int(typed_value(controller, CONTROLLER, "mode", given["mode"])) if "mode" in given
            else int(controller.variables["mode"].start))  # the FMU's start value, as a run without a mode
    try:
        applied = applied_mode2(mode2_design, base, mode, str(design or "default (controller/default_design.json)"))
    except InputError as exc:
        raise InputError(f"--mode2-design {mode2_design}: {exc}") from None
    values = {**values, **applied.parameters, **given}
    if applied.mode != mode:
        values["mode"] = applied.mode
    return values, list(applied.notes)


def common_options(parser: argparse.ArgumentParser) -> None:
    """The options ``export`` and ``simulate`` share; ``--plant`` becomes the plant's parameters through
    :func:`plant_parameters`, ``--design`` and ``--mode2-design`` the controller's through :func:`controller_design`."""
    parser.add_argument("--plant-fmu", type=Path, default=None,
                        help="plant FMU, as hil's and rig's (default: built from fmu_src/ once, into the FMU cache)")
    parser.add_argument("--controller-fmu", type=Path, default=None,
                        help="controller FMU, as hil's (default: built from fmu_src/ once, into the FMU cache)")
    step, duration = Quantity(DURATION, positive=True), Quantity(DURATION, positive=True)
    parser.add_argument("--step", type=step, default=1e-3, help=step.help("communication step", "1 ms"))
    parser.add_argument("--duration", type=duration, default=2.0, help=duration.help("duration", "2 s"))
    speed = Quantity(ANGULAR_SPEED)
    parser.add_argument("--shaft-speed", type=speed, default=0.0, help=speed.help("constant shaft speed", "0, standstill"))
    parser.add_argument("--mode", type=WholeNumber("a controller mode"), choices=CONTROLLER_MODES, default=None,
                        help="controller mode: " + ", ".join(f"{m} {text}" for m, text in CONTROLLER_MODES.items())
                        + " (default: the FMU's start value)")
    u_v = Quantity(VOLTAGE, U_V_MIN, U_V_MAX)
    parser.add_argument("--u-v-open-loop", type=u_v, default=U_ZERO,
                        help=u_v.help("valve voltage of mode 0", f"{U_ZERO:g} V, the valve's zero"))
    parser.add_argument("--set", action="append", default=[], metavar="SLOT.NAME=VALUE",
                        help="a parameter start value as in a scenario file: a bare number in the variable's SI "
                        "unit or a number with a unit, e.g. plant.k_pc=45, plant.w2_amplitude='0.2 MPa', "
                        "controller.mode=1 (repeatable)")
    parser.add_argument("--plant", default=None, metavar="FIT.toml",
                        help="the plant's parameter set, as a scenario's [plant] parameter_set: a parameter-set file "
                        "(smartbrake identify -o FIT.toml) or a named set (rig-fit); --set plant.NAME=VALUE overrides "
                        "its values")
    parser.add_argument("--design", type=Path, default=None,
                        help="a design file (smartbrake design -o FILE): its controller parameters, as a scenario's "
                        "[controller] design (default: the FMU's start values, the shipped design)")
    parser.add_argument("--mode2-design", default=None, metavar="NAME",
                        help="mode 2's design, as a scenario's [controller] mode2_design: 'paper', 'rig-fit' or a "
                        "parameter-set file (FIT.toml), on --design; with the canceller design --plant chose")


def fmu_paths(args: argparse.Namespace) -> tuple[Path, Path]:
    """The plant and controller FMUs of :func:`common_options`: as given, else from the FMU cache."""
    return (args.plant_fmu or fmu_cache.fmu(fmu_cache.PLANT), args.controller_fmu or fmu_cache.fmu(fmu_cache.CONTROLLER))


def main(argv: list[str] | None = None) -> int:
    """``smartbrake export``: write DIR/smartbrake.ssp and DIR/osp/OspSystemStructure.xml."""
    parser = Parser(prog="smartbrake export", description=__doc__.split("\n\n")[0],
                     formatter_class=argparse.RawDescriptionHelpFormatter,
                     epilog="External signals are constant start values of the unconnected inputs; "
                            "every engine reading these files exchanges values one step late (jacobi).")
    parser.add_argument("-o", "--output", type=Path, default=Path("out/export"), help="output folder")
    parser.add_argument("--p-ref", default="0.5 MPa", help=REFERENCE_HELP + " (default 0.5 MPa)")
    common_options(parser)
    args = parser.parse_args(argv)
    params = assignments(args.set, args.mode)
    refuse_signal_sets(params)
    params[PLANT] = plant_parameters(params, args.plant)
    plant_fmu, controller_fmu = fmu_paths(args)
    plant = check_fmu(plant_fmu, PLANT_CONTRACT, "plant")
    params[CONTROLLER], notes = controller_design(params, check_fmu(controller_fmu, CONTROLLER_CONTRACT, CONTROLLER),
                                                  args.design, args.mode2_design)
    steps = parse_reference(args.p_ref, {name: typed_value(plant, PLANT, name, value)
                                         for name, value in params.get(PLANT, {}).items()})
    if len(steps) > 1:
        raise InputError(f"--p-ref {args.p_ref!r}: export takes one constant reference, not a staircase")
    system = ClosedLoopSystem(plant_fmu, controller_fmu, step=args.step, p_ref=steps[0][1],
                              shaft_speed=args.shaft_speed, u_v_open_loop=args.u_v_open_loop,
                              parameters=params, stop_time=args.duration)  # type: ignore[arg-type]
    ssp = write_ssp(system, args.output / "smartbrake.ssp")
    osp = write_osp(system, args.output / "osp")
    print(f"SSP: {ssp}")
    print(f"OSP: {osp}")
    for line in notes:
        print(f"note: {line}", file=sys.stderr)
    print("note: p_ref, shaft_speed and u_v_open_loop are constant start values; engines exchange "
          "connected values one step late (the master's jacobi)", file=sys.stderr)
    return 0
