"""The paper's identified plant, read from HydraulicBrake's variable table.

``fmu_src/HydraulicBrake/variables.toml`` is the single source of the plant's constants:
it generates the FMU, and every other module that needs the paper's values (the
controller design's defaults, the rig's safe voltage, the scenario runner's idle input)
takes them from here instead of writing the number again.

Units are the table's, SI: ``K_DC`` is in Pa/V (the controller design works in MPa/V,
``K_DC * 1e-6``).
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Final

from smartbrake.fmu_src.vartable import ParameterValue, load_table, table_path

__all__ = ["PLANT_STARTS", "K_PC", "K_PO", "K_DC", "U_ZERO", "DEAD_TIME", "U_V_MIN", "U_V_MAX",
           "max_reference_pressure"]

_TABLE = load_table(table_path("HydraulicBrake"))

#: Every parameter of HydraulicBrake -> its start value (SI), the paper's linear model.
PLANT_STARTS: Final[Mapping[str, ParameterValue]] = MappingProxyType({
    v.name: v.start for v in _TABLE.variables if v.causality == "parameter" and v.start is not None
})


def _real(name: str) -> float:
    return float(PLANT_STARTS[name])


#: Hydraulic line and caliper constant [1/s] (paper: 40 1/s).
K_PC: Final = _real("k_pc")
#: Speed of the valve's internal regulation [1/s] (paper: 70 1/s).
K_PO: Final = _real("k_po")
#: Steady-state gain of the valve [Pa/V] (paper: 0.35 MPa/V).
K_DC: Final = _real("k_dc")
#: The valve's virtual zero [V]: commands at or below it give no pressure (paper: 7 V).
#: It is also the safe valve voltage of the rig and the controller's idle open-loop input.
U_ZERO: Final = _real("u_zero")
#: Valve dead time [s] (paper: 0.02 s).
DEAD_TIME: Final = _real("dead_time")
#: The rig's pressure sensors' noise, standard deviation [Pa] of p_c and p_o: the rig emulator's
#: default (``smartbrake.hil.emulator.DEFAULT_NOISE``), where no fit says what a rig's is.
PRESSURE_NOISE: Final = 2.0e3



def _bound(name: str, which: str) -> float:
    value = getattr(next(v for v in _TABLE.variables if v.name == name), which)
    if value is None:
        raise ValueError(f"HydraulicBrake's variable table gives {name} no {which}")
    return float(value)


#: The valve's input range [V]: the table's min and max of ``u_v`` (the FMU refuses a command outside it).
U_V_MIN: Final = _bound("u_v", "min")
U_V_MAX: Final = _bound("u_v", "max")


def max_reference_pressure(plant: Mapping[str, ParameterValue]) -> float:
    """Highest caliper pressure the valve can hold in steady state: k_dc * (10 V - u_zero).

    Parameters
    ----------
    plant : mapping of str to value
        Plant parameter values that are set (SI); missing ones take the FMU's start values.

    Returns
    -------
    float
        Pressure in Pa (1.05 MPa for the nominal plant).
    """
    k_dc = float(plant.get("k_dc", K_DC))
    u_zero = float(plant.get("u_zero", U_ZERO))
    return k_dc * (U_V_MAX - u_zero)
