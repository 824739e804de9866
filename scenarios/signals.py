"""Names and units of the columns of a simulation result, and their short aliases.

A result is a numpy structured array with a ``time`` column (s, float64) and one
column per recorded variable, named ``<slot>.<variable>``. Checks name their signal
with these names, or with a short alias: ``p_c`` means ``plant.p_c``, ``p_ref`` means
``input.p_ref``, ``u_v`` means ``controller.u_v`` (the valve voltage the controller
commands, in every mode; on a rig ``plant.u_v_sent`` is the one that went out, which
differs after a failed send), ``w1_hat`` means ``controller.w1_hat``, and so on; see
:data:`ALIASES`. Rig columns also answer to ``rig.<name>`` (``rig.overruns``), and the
rig's measured shaft speed ``plant.shaft_speed`` to ``measured_shaft_speed``.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Final

from smartbrake.errors import InputError
from smartbrake.units import (
    ANGULAR_SPEED,
    COUNT,
    DURATION,
    PRESSURE,
    TORQUE,
    VOLTAGE,
    Dimension,
)

__all__ = [
    "TIME",
    "SIMULATION_COLUMNS",
    "RIG_COLUMNS",
    "COLUMNS",
    "ALIASES",
    "resolve_signal",
    "signal_dimension",
]

#: Name of the time column (s).
TIME: Final = "time"

#: Columns present in every result (FMU and rig runs).
SIMULATION_COLUMNS: Final = MappingProxyType(
    {
        "input.p_ref": PRESSURE,
        "input.shaft_speed": ANGULAR_SPEED,
        "input.u_v_open_loop": VOLTAGE,
        "plant.p_c": PRESSURE,
        "plant.p_o": PRESSURE,
        "plant.brake_torque": TORQUE,
        "plant.w2": PRESSURE,
        "controller.u_v": VOLTAGE,
        "controller.p_c_hat": PRESSURE,
        "controller.p_o_hat": PRESSURE,
        "controller.w1_hat": VOLTAGE,
        "controller.w1_filtered": VOLTAGE,
        "controller.w2_hat": PRESSURE,
        "controller.w2_dot_hat": Dimension("pressure rate", "Pa/s", 0, "1 MPa/s"),
    }
)

#: Columns of HIL runs only (``kind = "rig"``): the rig slot (named ``plant``) reports the
#: measured shaft speed, the timing of the loop (``feedback_age`` is the age of the data in
#: use, from the echoed sequence) and cumulative error counters; ``watchdog_trips`` counts
#: the rig's watchdog trips seen in RigStatus, ``rig_faults_seen`` ORs every fault bit seen.
#: ``w2`` is NaN on a rig (not measurable). ``command_sent`` is when each period's command
#: went out (NaN: its send failed), ``u_v_sent`` the voltage of the newest that did.
RIG_COLUMNS: Final = MappingProxyType(
    {
        "plant.shaft_speed": ANGULAR_SPEED,
        "plant.feedback_age": DURATION,
        "plant.loop_delay": DURATION,
        "plant.crc_errors": COUNT,
        "plant.counter_errors": COUNT,
        "plant.repeated": COUNT,
        "plant.timeouts": COUNT,
        "plant.range_errors": COUNT,
        "plant.rig_state": COUNT,
        "plant.rig_faults": COUNT,
        "plant.overruns": COUNT,
        "plant.lateness": DURATION,
        "plant.late_frames": COUNT,
        "plant.send_errors": COUNT,
        "plant.stale_steps": COUNT,
        "plant.watchdog_trips": COUNT,
        "plant.rig_faults_seen": COUNT,
        "plant.echo_step": COUNT,
        "plant.command_sent": DURATION,
        "plant.u_v_sent": VOLTAGE,
    }
)

#: Every column a check may name, with what it holds.
COLUMNS: Final = MappingProxyType({**SIMULATION_COLUMNS, **RIG_COLUMNS})

#: Short names accepted for columns: the variable name without its slot.
ALIASES: Final = MappingProxyType(
    {
        "p_ref": "input.p_ref",
        "shaft_speed": "input.shaft_speed",
        "u_v_open_loop": "input.u_v_open_loop",
        "p_c": "plant.p_c",
        "p_o": "plant.p_o",
        "brake_torque": "plant.brake_torque",
        "w2": "plant.w2",
        "u_v": "controller.u_v",
        "p_c_hat": "controller.p_c_hat",
        "p_o_hat": "controller.p_o_hat",
        "w1_hat": "controller.w1_hat",
        "w1_filtered": "controller.w1_filtered",
        "w2_hat": "controller.w2_hat",
        "w2_dot_hat": "controller.w2_dot_hat",
        "measured_shaft_speed": "plant.shaft_speed",
        **{name.removeprefix("plant."): name for name in RIG_COLUMNS if name != "plant.shaft_speed"},
        **{"rig." + name.removeprefix("plant."): name for name in RIG_COLUMNS},
    }
)


def resolve_signal(name: str) -> str:
    """Return the full column name for a column name or alias.

    Parameters
    ----------
    name : str
        ``"plant.p_c"`` or an alias such as ``"p_c"``.

    Returns
    -------
    str
        The column name, e.g. ``"plant.p_c"``.

    Raises
    ------
    InputError
        If ``name`` is neither a known column nor an alias.
    """
    if name in COLUMNS:
        return name
    if name in ALIASES:
        return ALIASES[name]
    known = ", ".join(sorted(ALIASES))
    raise InputError(f"unknown signal {name!r}; use a column name like 'plant.p_c' or one of: {known}")


def signal_dimension(name: str) -> Dimension:
    """Return what a column (or alias) holds, e.g. :data:`~.units.PRESSURE`."""
    return COLUMNS[resolve_signal(name)]
