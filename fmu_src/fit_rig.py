"""Fit the second-order valve of HydraulicBrake to the rig's step responses (paper III.A).

The paper reports, for the outlet pressure p_o on rising valve steps 7 -> 8/9/10 V: rise
time about 0.05 s, settling 0.2-0.3 s, overshoot about 0.04 MPa, dead time 0.01-0.02 s;
falling steps back to 7 V settle in about 0.2 s without overshoot. This script simulates
the FMU itself (Co-Simulation, through fmpy) and fits

* ``valve_omega``, ``valve_zeta`` to the rise time and overshoot of the 9 V step (with a
  light weight on the settling time, aimed at the middle of 0.2-0.3 s),
* ``valve_zeta_fall`` (at least 1: no overshoot) to a 0.2 s settling of the falling step,

and prints the ``[rig-fit]`` table of ``fmu_src/HydraulicBrake/parameter_sets.toml``.

    .venv/bin/python -m smartbrake.fmu_src.fit_rig [--plant-fmu FMU]
"""

from __future__ import annotations

import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Mapping

import numpy as np
from scipy.optimize import least_squares

from smartbrake.arguments import Parser
from smartbrake.errors import InputError
from smartbrake.fmu_src import fmu_cache
from smartbrake.fmu_src.parameter_sets import parameter_set_text
from smartbrake.fmu_src.plant_defaults import DEAD_TIME, K_DC, U_ZERO
from smartbrake.tempdirs import TempFolder

#: how the script names itself in an error line
PROG = "fit_rig"
MPa = 1e6
T_STEP = 0.1
H = 1e-3

#: the rig's figures (paper III.A) that the fit aims at
TARGET_RISE = 0.05  # s, 10-90 % of p_o
TARGET_OVERSHOOT = 0.04e6  # Pa, p_o above its final value
TARGET_SETTLE = 0.25  # s, within 2 % of the step, from the command (middle of 0.2-0.3 s)
TARGET_SETTLE_FALL = 0.2  # s

#: fixed choices of the set (not fitted): the paper's model dead time for rising steps,
#: the short end of the observed 0.01-0.02 s for falling ones
FIXED: dict[str, float | int | bool] = {
    "valve_order": 2, "dead_time": DEAD_TIME, "dead_time_asymmetric": True, "dead_time_fall": 0.01,
}

#: The plant FMU's variables the fit sets or reads, with their causality.
VARIABLES = {"u_v": "input", "p_o": "output", "p_c_start": "parameter", "p_o_start": "parameter",
             "valve_omega": "parameter", "valve_zeta": "parameter", "valve_zeta_fall": "parameter",
             **{name: "parameter" for name in FIXED}}


@dataclass(frozen=True)
class StepMetrics:
    """Of p_o after a valve step commanded at T_STEP."""

    rise: float  # 10-90 % of the step, s
    overshoot: float  # beyond the final value in the direction of the step, Pa (>= 0)
    settle: float  # from the command until p_o stays within 2 % of the step, s


def metrics(t: np.ndarray, p: np.ndarray, p0: float, p1: float) -> StepMetrics:
    z = (p - p0) / (p1 - p0)

    def crossing(level: float) -> float:  # first time z reaches level, linearly interpolated
        k = int(np.argmax(z >= level))
        return float(t[k - 1] + (level - z[k - 1]) / (z[k] - z[k - 1]) * (t[k] - t[k - 1]))

    overshoot = max(float(np.max(z)) - 1.0, 0.0) * abs(p1 - p0)
    err = np.abs(z - 1.0) - 0.02
    outside = np.nonzero(err > 0)[0]
    if len(outside) == 0:
        settle = 0.0
    else:
        k = outside[-1]  # the last exit from the band, interpolated
        settle = float(t[k] + err[k] / (err[k] - err[k + 1]) * (t[k + 1] - t[k]) - T_STEP)
    return StepMetrics(crossing(0.9) - crossing(0.1), overshoot, settle)


class Rig:
    """Valve steps on the FMU (Co-Simulation through fmpy)."""

    def __init__(self, fmu: Path):
        """Unpack ``fmu``; an InputError (one line naming it) if it is not an FMU of HydraulicBrake's variables."""
        from fmpy import read_model_description

        self.fmu = fmu
        if not fmu.is_file():
            raise InputError(f"{fmu}: no such file")
        try:
            self.md = read_model_description(str(fmu), validate=False)
        except Exception as exc:  # fmpy raises bare Exceptions for malformed XML; BadZipFile, KeyError
            raise InputError(f"{fmu}: not an FMU ({type(exc).__name__}: {exc})") from None
        causality = {v.name: v.causality for v in self.md.modelVariables}
        for name, needed in VARIABLES.items():
            if name not in causality:
                raise InputError(f"{fmu}: not a plant FMU: it has no variable {name!r}")
            if causality[name] != needed:
                raise InputError(f"{fmu}: not a plant FMU: its {name!r} is {causality[name]}, not {needed}")
        self._unzipped = TempFolder("fitrig")  # removed with the rig
        self.dir = str(self._unzipped.path)
        with zipfile.ZipFile(fmu) as z:
            z.extractall(self.dir)
        self.vr = {v.name: (v.valueReference, v.type) for v in self.md.modelVariables}

    def step(self, params: Mapping[str, float | int | bool], u0: float, u1: float,
             t_end: float = 0.8) -> tuple[np.ndarray, np.ndarray]:
        """p_o(t) for a step u0 -> u1 at T_STEP, starting at rest."""
        from fmpy.fmi2 import FMU2Slave

        p_rest = K_DC * max(u0 - U_ZERO, 0.0)
        values = {**params, "u_v": u0, "p_c_start": p_rest, "p_o_start": p_rest}
        fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                        modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="rig")
        fmu.instantiate()
        try:
            fmu.setupExperiment(startTime=0.0)
            for name, value in values.items():
                vr, type_ = self.vr[name]
                if type_ == "Integer":
                    fmu.setInteger([vr], [int(value)])
                elif type_ == "Boolean":
                    fmu.setBoolean([vr], [bool(value)])
                else:
                    fmu.setReal([vr], [float(value)])
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            n = int(round(t_end / H))
            out = np.empty(n + 1)
            p_o = [self.vr["p_o"][0]]
            for k in range(n + 1):
                if k == int(round(T_STEP / H)):
                    fmu.setReal([self.vr["u_v"][0]], [u1])
                out[k] = fmu.getReal(p_o)[0]
                if k < n:
                    fmu.doStep(k * H, H)
            fmu.terminate()
        finally:
            fmu.freeInstance()
        return np.arange(n + 1) * H, out


def fit(rig: Rig) -> dict[str, float | int | bool]:
    """The fitted parameter set."""
    base = dict(FIXED)

    def rising(x):
        t, p = rig.step({**base, "valve_omega": x[0], "valve_zeta": x[1]}, U_ZERO, 9.0)
        m = metrics(t, p, 0.0, 0.7e6)
        return [(m.rise - TARGET_RISE) / 0.005, (m.overshoot - TARGET_OVERSHOOT) / 0.004e6,
                0.2 * (m.settle - TARGET_SETTLE) / 0.05]

    r = least_squares(rising, x0=[60.0, 0.3], bounds=([10.0, 0.05], [500.0, 1.0]), diff_step=[1e-3, 1e-3])
    omega, zeta = (float(v) for v in r.x)
    base.update(valve_omega=round(omega, 2), valve_zeta=round(zeta, 4))

    def falling(x):
        t, p = rig.step({**base, "valve_zeta_fall": x[0]}, 9.0, U_ZERO)
        return [(metrics(t, p, 0.7e6, 0.0).settle - TARGET_SETTLE_FALL) / 0.02]

    rf = least_squares(falling, x0=[1.2], bounds=([1.0], [5.0]), diff_step=[1e-2])
    base["valve_zeta_fall"] = round(float(rf.x[0]), 4)
    return base


def report(rig: Rig, params: Mapping[str, float | int | bool]) -> str:
    lines = []
    for u in (8.0, 9.0, 10.0):
        t, p = rig.step(params, U_ZERO, u)
        m = metrics(t, p, 0.0, K_DC * (u - U_ZERO))
        tf, pf = rig.step(params, u, U_ZERO)
        mf = metrics(tf, pf, K_DC * (u - U_ZERO), 0.0)
        lines.append(f"7->{u:g} V: rise {m.rise:.3f} s, overshoot {m.overshoot / MPa:.4f} MPa, settle {m.settle:.3f} s;"
                     f"  {u:g}->7 V: overshoot {mf.overshoot / MPa:.4f} MPa, settle {mf.settle:.3f} s")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Fit and print the ``[rig-fit]`` table; 0. Bad input (an option, an FMU that is not a plant): one line on
    stderr (``fit_rig: ...``), exit 2."""
    p = Parser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument("--plant-fmu", type=Path, default=None, help="the plant FMU, as the verbs' (default: from the FMU cache)")
    try:
        a = p.parse_args(argv)
        rig = Rig(a.plant_fmu or fmu_cache.fmu(fmu_cache.PLANT))
    except InputError as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    params = fit(rig)
    print(report(rig, params))
    print(parameter_set_text(params, "rig-fit"), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
