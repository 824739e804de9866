"""Scenario files the tests write: one open-loop step of the plant with two checks.

The plant FMU's start values give p_c = k_dc (u_v - 7 V) = 0.7 MPa at the end of the
9 V step, so "final pressure" passes and "stays below LIMIT MPa" passes for a limit
above 0.7 MPa and fails below it.
"""

from __future__ import annotations

STEP = """\
name = "{name}"
duration = "1 s"

[plant]
kind = "fmu"

[controller]
mode = 0

[inputs.u_v]
kind = "steps"
initial = "7 V"
steps = [["0.2 s", "9 V"]]

[[checks]]
name = "final pressure"
metric = "mean_value"
signal = "p_c"
t_start = "0.8 s"
min = "0.69 MPa"
max = "0.71 MPa"

[[checks]]
name = "stays below {limit} MPa"
metric = "max_value"
signal = "p_c"
max = "{limit} MPa"
"""


def scenario_text(name: str = "step", limit: float = 0.8) -> str:
    """The step scenario named ``name``, its second check at ``limit`` MPa."""
    return STEP.format(name=name, limit=limit)

#: The inputs of a w2 scenario: 0.7 MPa at a constant 400 rpm.
W2_INPUTS = """[inputs.p_ref]
kind = "constant"
value = "0.7 MPa"

[inputs.shaft_speed]
kind = "constant"
value = "400 rpm"
"""

#: A w2 scenario at 0.7 MPa and 400 rpm, its first check the residual p_c peak to peak in the last
#: second of 3 s; ``{rig}`` is the whole ``[plant]`` table, ``{mode2}`` a ``mode2_design`` line or nothing.
W2 = """name = "{name}"
duration = "3 s"
communication_step = "1 ms"
{rig}
[controller]
mode = {mode}
design = "{design}"
{mode2}
""" + W2_INPUTS + """
[[checks]]
name = "residual at 400 rpm"
metric = "peak_to_peak"
signal = "p_c"
t_start = "2 s"
t_end = "3 s"
max = "{bound}"
"""
