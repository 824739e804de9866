"""Rules that relate several parts of a scenario, checked after the schema accepted it.

Each rule yields ``(key path, message)`` pairs; :func:`~.load.validate` turns them into
problems with file and line. The rules:

- the communication step fits in the duration; check windows, event times and
  sweep-free rig settings are consistent with the plant and the duration;
- the inputs match the controller mode: ``u_v`` in mode 0 only, ``p_ref`` required in
  modes 1 and 2;
- the valve voltage profile stays in [0, 10] V, the pressure reference in
  [0, k_dc * (10 V - u_zero)] (1.05 MPa with the nominal plant);
- a rig plant is either a bus or the emulator; fault events need a rig;
  ``rig.*`` signals exist only on a rig;
- checks use only the keys their metric reads, have a reference where they need one,
  and have unique names; a sweep sweeps something;
- a design file's mode-2 choice (``design --plant``'s) was predicted on the plant that
  ``mode2_design`` names.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from smartbrake.controller.mode2_choice import design_file_choice
from smartbrake.fmu_src.parameter_sets import load_parameter_set

from .checks import METRICS, NO_REFERENCE
from .parameters import U_V_MAX, U_V_MIN, max_reference_pressure
from .profiles import KeyPath, Profile
from .schema import RigPlant, Scenario, SetParameter
from .signals import RIG_COLUMNS

__all__ = ["cross_field_problems"]

Finding = tuple[KeyPath, str]

#: Optional check keys that only some metrics read.
_OPTIONS = ("tolerance", "order", "detrend", "lower", "upper", "initial", "final")
#: Relative slack on range limits (float round-off of unit conversions).
_SLACK = 1e-9


def cross_field_problems(scenario: Scenario) -> list[Finding]:
    """Every cross-field problem of a schema-valid scenario.

    Parameters
    ----------
    scenario : Scenario
        A scenario the schema accepted.

    Returns
    -------
    list of (tuple, str)
        Key path and message per problem, in file order as far as possible.
    """
    return [
        *_timing(scenario),
        *_plant(scenario),
        *_inputs(scenario),
        *_events(scenario),
        *_checks(scenario),
        *_sweep(scenario),
        *_mode2_choice(scenario),
    ]


def _timing(scenario: Scenario) -> Iterator[Finding]:
    if scenario.communication_step > scenario.duration:
        yield (
            ("communication_step",),
            f"the communication step ({scenario.communication_step:g} s) is longer than "
            f"the duration ({scenario.duration:g} s)",
        )


def _plant(scenario: Scenario) -> Iterator[Finding]:
    plant = scenario.plant
    if scenario.expect_safe_stop and not isinstance(plant, RigPlant):
        yield (("expect_safe_stop",), 'a safe stop needs a rig plant (plant.kind = "rig")')
    if not isinstance(plant, RigPlant):
        return
    if plant.bus is None and not plant.emulator:
        yield (("plant",), "a rig plant needs a [plant.bus] table or emulator = true")
    if plant.bus is not None and plant.emulator:
        yield (("plant", "emulator"), "give either [plant.bus] or emulator = true, not both")
    if plant.bus is not None and not plant.real_time:
        yield (("plant", "real_time"), "a real rig runs in real time only (real_time = false is for the emulator)")
    if plant.bus is not None and not plant.emulator:
        for key in ("parameters", "parameter_set", "noise_seed", "noise", "transport", "watchdog", "hidden_plant"):
            if key in plant.model_fields_set:
                yield (("plant", key), "plant parameters apply to the rig emulator only, not to a real rig")
    elif plant.noise is not None and plant.noise_seed is None:
        yield (("plant", "noise"), "the emulator adds sensor noise only with a noise_seed: give one, or leave out [plant.noise]")


def _range(profile: Profile, path: KeyPath, low: float, high: float, what: str, unit: str, scale: float) -> Iterator[Finding]:
    for relative, value in profile.extremes():
        if value < low - _SLACK * max(1.0, abs(low)) or value > high + _SLACK * max(1.0, abs(high)):
            yield (
                (*path, *relative),
                f"{what} reaches {value / scale:g} {unit}, outside [{low / scale:g}, {high / scale:g}] {unit}",
            )
            return  # one problem per profile


def _inputs(scenario: Scenario) -> Iterator[Finding]:
    inputs, mode = scenario.inputs, scenario.controller.mode
    if mode == 0 and inputs.u_v is None:
        yield (("inputs", "u_v"), "open loop (controller.mode = 0) needs an [inputs.u_v] profile")
    if mode != 0 and inputs.u_v is not None:
        yield (("inputs", "u_v"), f"inputs.u_v is used in open loop only (controller.mode = 0), not mode {mode}")
    if mode != 0 and inputs.p_ref is None:
        yield (("inputs", "p_ref"), f"controller.mode = {mode} needs an [inputs.p_ref] profile")
    if inputs.u_v is not None:
        yield from _range(inputs.u_v, ("inputs", "u_v"), U_V_MIN, U_V_MAX, "the valve voltage", "V", 1.0)
    if inputs.p_ref is not None:
        p_max = max_reference_pressure(scenario.plant.parameters.values())
        yield from _range(inputs.p_ref, ("inputs", "p_ref"), 0.0, p_max, "the pressure reference", "MPa", 1e6)


def _events(scenario: Scenario) -> Iterator[Finding]:
    plant = scenario.plant
    on_rig = isinstance(plant, RigPlant)
    real_rig = isinstance(plant, RigPlant) and not plant.emulator
    for index, event in enumerate(scenario.events):
        path: KeyPath = ("events", index)
        if event.at > scenario.duration:
            yield ((*path, "at"), f"the event at {event.at:g} s is after the end of the run ({scenario.duration:g} s)")
        if isinstance(event, SetParameter):
            if event.target == "plant" and real_rig:
                yield ((*path, "target"), "cannot set plant parameters on a real rig")
        elif not on_rig:
            yield ((*path, "action"), 'rig faults need a rig plant (plant.kind = "rig")')


def _checks(scenario: Scenario) -> Iterator[Finding]:
    on_rig = isinstance(scenario.plant, RigPlant)
    has_p_ref = scenario.inputs.p_ref is not None
    seen: dict[str, int] = {}
    for index, check in enumerate(scenario.checks):
        path: KeyPath = ("checks", index)
        spec = METRICS[check.metric]
        if check.name in seen:
            yield ((*path, "name"), f"check name {check.name!r} is used by checks[{seen[check.name]}] already")
        seen.setdefault(check.name, index)
        if check.t_start >= scenario.duration:
            yield ((*path, "t_start"), f"t_start ({check.t_start:g} s) is not before the end of the run ({scenario.duration:g} s)")
        if check.t_end is not None and check.t_end > scenario.duration:
            yield ((*path, "t_end"), f"t_end ({check.t_end:g} s) is after the end of the run ({scenario.duration:g} s)")
        for option in _OPTIONS:
            if option in check.model_fields_set and option not in spec.options:
                yield ((*path, option), f"metric {check.metric!r} does not use {option!r}")
        if "reference" in check.model_fields_set and spec.reference == "none":
            yield ((*path, "reference"), f"metric {check.metric!r} does not use a reference")
        signal_key = "signal" if check.signal is not None else "metric"  # the metric's default
        for key, column in ((signal_key, check.column), ("reference", check.reference)):
            if column in RIG_COLUMNS and not on_rig:
                yield ((*path, key), f"{column!r} is recorded on a rig only (plant.kind = \"rig\")")
        uses_p_ref = spec.reference == "error" or (
            spec.reference == "step" and not {"initial", "final"} <= check.model_fields_set
        )
        if uses_p_ref and check.reference in (None, "input.p_ref") and not has_p_ref:
            hint = "" if spec.reference == "error" else ', or give initial and final, or reference = "none"'
            yield ((*path, "metric"), f"metric {check.metric!r} compares with p_ref, but the scenario has no [inputs.p_ref]{hint}")
        if spec.reference == "error" and check.reference == NO_REFERENCE:
            yield ((*path, "reference"), f"metric {check.metric!r} needs a reference signal")


def _sweep(scenario: Scenario) -> Iterator[Finding]:
    sweep = scenario.sweep
    if sweep is None:
        return
    axes = sweep.axes()
    if not axes:
        yield (("sweep",), "the sweep lists no parameter (add [sweep.plant] or [sweep.controller] entries)")
    plant = scenario.plant
    if isinstance(plant, RigPlant) and not plant.emulator and any(target == "plant" for target, _ in axes):
        yield (("sweep", "plant"), "cannot sweep plant parameters on a real rig")
    for (target, name), axis in axes.items():
        low, high = getattr(axis, "low", None), getattr(axis, "high", None)
        if low is not None and high is not None and high <= low:
            yield (("sweep", target, name, "high"), f"high ({high:g}) must be above low ({low:g})")


def _mode2_choice(scenario: Scenario) -> Iterator[Finding]:
    design, name = scenario.controller.design, scenario.controller.mode2_design
    if not isinstance(design, Path) or name is None or name == "paper":
        return
    choice = design_file_choice(design)
    mismatch = choice and choice.plant_mismatch(name, load_parameter_set(name), f"the design {design.name}")
    if mismatch:
        yield (("controller", "mode2_design"), mismatch)
