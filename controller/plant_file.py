"""A plant parameter set as the controller design sees it: ``smartbrake design --plant FIT.toml``.

A parameter set (a named one, or a file such as ``smartbrake identify`` writes) holds
HydraulicBrake's parameters in SI units. The paper's controller design takes the linear
plant of it (k_pc, k_po, k_dc in MPa/V, u_zero, w2_order: :func:`design_keywords`); the
loop-aware mode-2 design takes the valve and dead time too (:func:`loop_plant`), with the
mean of the rising and falling values of an asymmetric valve: under the cancelling sine
the valve rises half the time and falls the other half.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from smartbrake.controller.cancellation import LoopPlant, ValveModel
from smartbrake.fmu_src.parameter_sets import load_parameter_set
from smartbrake.fmu_src.plant_defaults import PLANT_STARTS
from smartbrake.fmu_src.vartable import ParameterValue


def plant_parameters(name: str) -> dict[str, ParameterValue]:
    """Every HydraulicBrake parameter of a set (named, or a ``.toml`` file): the set over the FMU's start values."""
    return {**PLANT_STARTS, **load_parameter_set(name)}


def design_keywords(parameters: Mapping[str, ParameterValue]) -> dict[str, float]:
    """The :func:`~smartbrake.controller.design.design` keywords of a plant (k_dc in MPa/V)."""
    p = {**PLANT_STARTS, **parameters}
    u_zero = float(p["u_zero"])
    return {"k_pc": float(p["k_pc"]), "k_po": float(p["k_po"]), "k_dc": float(p["k_dc"]) * 1e-6,
            "u_zero": u_zero, "u_v_min": u_zero, "w2_order": float(p["w2_order"])}


def loop_plant(parameters: Mapping[str, Any]) -> LoopPlant:
    """The linear plant a loop-aware mode-2 design uses for a HydraulicBrake parameter set.

    Missing parameters take the FMU's start values (the paper's constants); an asymmetric
    valve gives the mean of its rising and falling damping and dead time.
    """
    p = {**PLANT_STARTS, **parameters}
    zeta = float(p["valve_zeta"])
    zeta = 0.5 * (zeta + float(p.get("valve_zeta_fall", zeta)))
    dead = float(p["dead_time"])
    if p["dead_time_asymmetric"]:
        dead = 0.5 * (dead + float(p.get("dead_time_fall", dead)))
    valve = ValveModel(float(p["valve_omega"]), zeta) if int(p["valve_order"]) == 2 else None
    return LoopPlant(float(p["k_pc"]), float(p["k_po"]), float(p["k_dc"]) / 1e6, valve, dead)
