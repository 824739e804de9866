"""Emergency stops after a grid loss: HydraulicBrake, Drivetrain and BrakeController in one
loop through the master, under BrakeSupervisor with a full, a soft or a smart brake, and
their comparison.

Wiring (Gauss-Seidel order: supervisor "brake", controller, plant, drivetrain)::

    drivetrain.disc_speed, rotor_speed --> brake, controller.shaft_speed (disc only), plant.shaft_speed
    plant.p_c, plant.p_o --------------> controller.p_c, controller.p_o
    brake.p_ref -----------------------> controller.p_ref
    controller.u_v --------------------> plant.u_v
    plant.brake_torque ----------------> drivetrain.brake_torque
    aero_torque, generator_torque -----> drivetrain (signals: the grid loss and the pitch-out)

The valve offset w1 and the disc disturbance w2 are on in the plant; the controller runs in
mode 1 (it rejects w1; w2 drives the pressure as it did on the paper's rig).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from smartbrake.controller.torque import design_smart_brake
from smartbrake.errors import InputError
from smartbrake.fmu_src.parameter_sets import load_parameter_set
from smartbrake.fmu_src.plant_defaults import DEAD_TIME, K_PC, K_PO, U_ZERO
from smartbrake.master.closed_loop import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS
from smartbrake.master.export import Component, System, typed_value
from smartbrake.master.fmu_check import check_fmu
from smartbrake.master.fmu_slot import FMUSlot
from smartbrake.master.master import Algorithm, Master
from smartbrake.master.recorder import Result
from smartbrake.master.slot import ParameterValue

STRATEGIES: tuple[str, ...] = ("full", "soft", "smart")
DRIVETRAIN_OUTPUTS: tuple[str, ...] = ("rotor_speed", "disc_speed", "lss_torque", "rotor_angle", "disc_angle",
                                       "disc_energy", "disc_power", "disc_temperature", "friction_torque")
PLANT_OUTPUTS: tuple[str, ...] = ("p_c", "p_o", "brake_torque", "w2")


@dataclass(frozen=True)
class Turbine:
    """One parameter set and its emergency stop."""

    name: str
    drivetrain: Mapping[str, float]  # Drivetrain parameters
    brake: Mapping[str, float | int]  # HydraulicBrake parameters (torque per pressure, w1, w2)
    nominal_torque: float  # N.m, low-speed shaft at the rated operating point
    driving_torque: float  # N.m, aerodynamic (rig: motor) torque before the grid loss
    generator_torque: float  # N.m, high-speed shaft before the grid loss
    aero_time_constant: float  # s, the aerodynamic torque's decay as the blades pitch out
    p_max: float  # Pa, full brake pressure
    grid_loss: float  # s
    duration: float  # s
    step: float = 1e-3  # s, communication step
    soft: Mapping[str, float] = field(default_factory=dict)  # SoftBrake stage settings

    @property
    def torque_gain(self) -> float:
        b = self.brake
        return 2.0 * float(b["calipers"]) * float(b["friction_coefficient"]) * float(b["piston_area"]) * float(
            b["effective_radius"])

    def aero_torque(self, t: np.ndarray) -> np.ndarray:
        decay = np.exp(-np.clip(t - self.grid_loss, 0.0, None) / self.aero_time_constant)
        return self.driving_torque * decay

    def generator_torque_signal(self, t: np.ndarray) -> np.ndarray:
        return np.where(t < self.grid_loss, self.generator_torque, 0.0)


def _drivetrain_set(name: str) -> dict[str, float]:
    return {k: float(v) for k, v in load_parameter_set(name, "Drivetrain").items()}


_W_ON = dict(w1=0.3, w2_amplitude=0.15e6, w2_order=1.0)


def turbines() -> dict[str, Turbine]:
    """The two parameter sets: the NREL 5-MW reference turbine and the paper's lab rig."""
    nrel = _drivetrain_set("nrel-5mw")
    rig = _drivetrain_set("lab-rig")
    rated_gen = 43093.55  # N.m, NREL 5-MW rated generator torque (ServoDyn VS_RtGnTq)
    return {
        # ServoDyn's HSSBrTqF = 28,116.2 N m at 0.9 MPa: four calipers, mu 0.4, r 0.55 m (assumed)
        "nrel-5mw": Turbine(
            "nrel-5mw", nrel,
            dict(calipers=4, friction_coefficient=0.4, effective_radius=0.55,
                 piston_area=28116.2 / (0.9e6 * 2 * 4 * 0.4 * 0.55), **_W_ON),
            nominal_torque=rated_gen * nrel["gear_ratio"], driving_torque=rated_gen * nrel["gear_ratio"],
            generator_torque=rated_gen, aero_time_constant=2.0,
            p_max=0.9e6, grid_loss=0.5, duration=60.0),
        # the rig: its motor (up to 147 N m, the nominal) spins the disc at 400 rpm unloaded and is
        # switched off at the trip
        "lab-rig": Turbine(
            "lab-rig", rig, dict(calipers=1, friction_coefficient=0.4, effective_radius=0.15, piston_area=1.1083e-3,
                                 **_W_ON),
            nominal_torque=147.0, driving_torque=0.0, generator_torque=0.0, aero_time_constant=0.05, p_max=0.9e6, grid_loss=0.1,
            duration=1.5, soft=dict(first_ramp=0.05, hold=0.05, second_ramp=0.2)),
    }


STRATEGY_NUMBER: Mapping[str, int] = {"full": 1, "soft": 2, "smart": 3}
#: s, the pressure loop's delay from p_ref to the brake torque: the dead time and the plant's two time constants
PRESSURE_DELAY: float = DEAD_TIME + 1.0 / K_PC + 1.0 / K_PO


def strategy(turbine: Turbine, kind: str) -> dict[str, ParameterValue]:
    """BrakeSupervisor's parameters for one kind of brake on one turbine (the smart brake's
    gains from :func:`design_smart_brake`)."""
    if kind not in STRATEGY_NUMBER:
        raise InputError(f"unknown brake strategy {kind!r} (known: {', '.join(STRATEGIES)})")
    parameters: dict[str, ParameterValue] = {
        "strategy": STRATEGY_NUMBER[kind], "trip_time": turbine.grid_loss, "torque_gain": turbine.torque_gain,
        "p_max": turbine.p_max, "gear_ratio": turbine.drivetrain["gear_ratio"],
        **{f"soft_{k}": v for k, v in turbine.soft.items()}}
    if kind == "smart":
        parameters.update(design_smart_brake(turbine.drivetrain, turbine.torque_gain, turbine.p_max,
                                             PRESSURE_DELAY).parameters())
    return parameters


#: The slots: name -> (model identifier, inputs, outputs), in the loop's Gauss-Seidel order.
SLOTS: Mapping[str, tuple[str, tuple[str, ...], tuple[str, ...]]] = {
    "brake": ("BrakeSupervisor", ("disc_speed", "rotor_speed", "p_c"), ("p_ref", "torque_command")),
    "controller": ("BrakeController", CONTROLLER_INPUTS, CONTROLLER_OUTPUTS),
    "plant": ("HydraulicBrake", ("u_v", "shaft_speed"), PLANT_OUTPUTS),
    "drivetrain": ("Drivetrain", ("aero_torque", "generator_torque", "brake_torque"), DRIVETRAIN_OUTPUTS),
}
#: The wiring of the module docstring: (source slot, output, destination slot, input).
CONNECTIONS: tuple[tuple[str, str, str, str], ...] = (
    ("drivetrain", "disc_speed", "brake", "disc_speed"),
    ("drivetrain", "rotor_speed", "brake", "rotor_speed"),
    ("plant", "p_c", "brake", "p_c"),
    ("brake", "p_ref", "controller", "p_ref"),
    ("plant", "p_c", "controller", "p_c"),
    ("plant", "p_o", "controller", "p_o"),
    ("drivetrain", "disc_speed", "controller", "shaft_speed"),
    ("controller", "u_v", "plant", "u_v"),
    ("drivetrain", "disc_speed", "plant", "shaft_speed"),
    ("plant", "brake_torque", "drivetrain", "brake_torque"),
)
#: The external signals: name -> (slot, input).
FEEDS: Mapping[str, tuple[str, str]] = {
    "u_v_open_loop": ("controller", "u_v_open_loop"),
    "aero_torque": ("drivetrain", "aero_torque"),
    "generator_torque": ("drivetrain", "generator_torque"),
}


def loop(fmus: Mapping[str, Path], step: float, algorithm: Algorithm = "gauss-seidel") -> Master:
    """The four FMUs wired as in the module docstring."""
    slots = [FMUSlot(fmus[identifier], name, inputs, outputs) for name, (identifier, inputs, outputs) in SLOTS.items()]
    m = Master(slots, step, algorithm)
    for source, output, destination, name in CONNECTIONS:
        m.connect(f"{source}.{output}", f"{destination}.{name}")
    for signal, (slot, name) in FEEDS.items():
        m.feed(signal, f"{slot}.{name}")
    return m


def _parameters(turbine: Turbine, kind: str, designed_for: Turbine | None = None,
                brake: Mapping[str, ParameterValue] | None = None) -> dict[str, dict[str, ParameterValue]]:
    return {
        "drivetrain": {**turbine.drivetrain, "aero_torque": turbine.driving_torque,
                       "generator_torque": turbine.generator_torque},
        "plant": dict(turbine.brake),
        "controller": {"mode": 1},
        "brake": {**strategy(designed_for or turbine, kind), **(brake or {})},
    }


def export_system(fmus: Mapping[str, Path], turbine: Turbine, kind: str, duration: float) -> System:
    """The emergency stop as an SSP/OSP system (:func:`smartbrake.master.export.write_ssp`,
    ``write_osp``): the four FMUs wired as in :func:`loop`, every parameter of :func:`run` as a
    start value. A file has no time-varying source, so the external signals are constant: the
    grid is lost and the blades pitched out from the start (generator and aerodynamic torque
    0), and the valve's open-loop voltage is its zero; the trip is BrakeSupervisor's own
    ``trip_time``. A master run of :func:`loop` with those constants is the same system."""
    parameters = export_parameters(turbine, kind)
    components = []
    for name, (identifier, inputs, outputs) in SLOTS.items():
        contract = {**{n: "input" for n in inputs}, **{n: "output" for n in outputs}}
        fmu = check_fmu(fmus[identifier], contract, name)  # before anything reads a binary
        values = {var: typed_value(fmu, name, var, value, CONNECTIONS) for var, value in parameters[name].items()}
        components.append(Component(name, fmu, values, outputs))
    return System("emergency_stop", f"An emergency stop of {turbine.name}: {kind} brake", tuple(components),
                  CONNECTIONS, turbine.step, duration)


def export_parameters(turbine: Turbine, kind: str) -> dict[str, dict[str, ParameterValue]]:
    """The start values of :func:`export_system`: :func:`run`'s, the external signals as the
    constants there (so a master run with these parameters and signals is the exported system)."""
    parameters = _parameters(turbine, kind)
    parameters["drivetrain"].update(aero_torque=0.0, generator_torque=0.0)
    parameters["controller"]["u_v_open_loop"] = U_ZERO
    return parameters


def run(fmus: Mapping[str, Path], turbine: Turbine, kind: str, designed_for: Turbine | None = None,
        brake: Mapping[str, ParameterValue] | None = None) -> Result:
    """One emergency stop; the brake is designed for ``designed_for`` (default: the turbine
    itself), so a sweep runs the nominal design on a turbine that differs from it; ``brake``
    overrides BrakeSupervisor parameters of the design."""
    m = loop(fmus, turbine.step)
    signals: dict[str, Callable[[np.ndarray], np.ndarray]] = {
        "aero_torque": turbine.aero_torque,
        "generator_torque": turbine.generator_torque_signal,
        "u_v_open_loop": lambda t: np.full_like(t, U_ZERO),
    }
    return m.run(turbine.duration, signals, _parameters(turbine, kind, designed_for, brake))


#: rad/s, the speed-loop bandwidth assumed for the rig's servo motor (the paper gives none):
#: 50 Hz, well above the disc disturbance (6.7 Hz at 400 rpm), so the shaft carries it
RIG_SERVO_BANDWIDTH: float = 2 * math.pi * 50.0
#: Pa, the caliper pressure of the rig's disturbance test (the paper's tracking level)
RIG_HOLD_PRESSURE: float = 0.7e6


def rig_hold(fmus: Mapping[str, Path], speed: float, mode: int, duration: float = 2.0) -> Result:
    """The paper's disturbance test on the lab rig: its servo motor holds the disc at
    ``speed`` (rad/s) while, from the trip, the smart brake asks for the torque of
    :data:`RIG_HOLD_PRESSURE` (the servo's feed-forward), w1 and w2 on; BrakeController in
    ``mode`` 1 (w2 passes to the pressure) or 2 (w2 cancelled), set by its parameter only."""
    rig = turbines()["lab-rig"]
    d = rig.drivetrain
    torque = rig.torque_gain * RIG_HOLD_PRESSURE
    m = loop(fmus, rig.step)
    signals: dict[str, Callable[[np.ndarray], np.ndarray]] = {
        "aero_torque": lambda t: np.where(t >= rig.grid_loss, torque, 0.0),
        "generator_torque": lambda t: np.zeros_like(t),
        "u_v_open_loop": lambda t: np.full_like(t, U_ZERO),
    }
    parameters: dict[str, dict[str, ParameterValue]] = {
        "drivetrain": {**d, "rotor_speed_start": speed / d["gear_ratio"], "aero_torque": 0.0,
                       "speed_hold_gain": RIG_SERVO_BANDWIDTH * (d["rotor_inertia"] + d["hss_inertia"])},
        "plant": dict(rig.brake),
        "controller": {"mode": mode},
        "brake": {**strategy(rig, "smart"), "stop_torque": torque},
    }
    return m.run(duration, signals, parameters)


def shaft_oscillation(result: Result, last: float = 1.0) -> float:
    """Half the peak-to-peak shaft torque over the last ``last`` seconds, N.m."""
    t, lss = result["time"], result["drivetrain.lss_torque"]
    tail = lss[t >= t[-1] - last]
    return float(0.5 * (np.max(tail) - np.min(tail)))


@dataclass(frozen=True)
class Metrics:
    """What an emergency stop did to the drivetrain."""

    peak_lss_over_nominal: float  # 1, max |T_lss| after the grid loss over the nominal torque
    residual_over_nominal: float  # 1, half the peak-to-peak LSS torque after standstill, over nominal
    stopping_time: float  # s, from the grid loss to the disc's standstill
    stop_angle: float  # rad, rotor angle from the grid loss to standstill
    peak_disc_temperature: float  # K


def metrics(result: Result, turbine: Turbine) -> Metrics:
    """The checks' figures of one run (the disc is at standstill when its speed is exactly 0)."""
    t = result["time"]
    after = t >= turbine.grid_loss
    lss = result["drivetrain.lss_torque"]
    w_g = result["drivetrain.disc_speed"]
    stopped = np.nonzero(after & (w_g == 0.0))[0]
    if len(stopped) == 0:
        raise InputError(f"{turbine.name}: the disc did not stop within {turbine.duration:g} s")
    k = stopped[0]
    # after standstill: from the stop to the end (what the shaft is left to ring with)
    tail = lss[k:] - turbine.aero_torque(t[k:])
    angle = result["drivetrain.rotor_angle"]
    k0 = int(np.searchsorted(t, turbine.grid_loss))
    return Metrics(
        peak_lss_over_nominal=float(np.max(np.abs(lss[after])) / turbine.nominal_torque),
        residual_over_nominal=float(0.5 * (np.max(tail) - np.min(tail)) / turbine.nominal_torque),
        stopping_time=float(t[k] - turbine.grid_loss),
        stop_angle=float(angle[k] - angle[k0]),
        peak_disc_temperature=float(np.max(result["drivetrain.disc_temperature"])))


def table(rows: Mapping[tuple[str, str], Metrics]) -> str:
    """The comparison as a plain-text table, one line per turbine and strategy."""
    head = (f"{'set':<10} {'brake':<6} {'peak LSS/nom':>12} {'residual/nom':>12} {'stop time s':>11} "
            f"{'stop angle rad':>14} {'peak disc degC':>14}")
    lines = [head, "-" * len(head)]
    for (name, kind), mt in rows.items():
        lines.append(f"{name:<10} {kind:<6} {mt.peak_lss_over_nominal:12.3f} {mt.residual_over_nominal:12.3f} "
                     f"{mt.stopping_time:11.3f} {mt.stop_angle:14.3f} {mt.peak_disc_temperature - 273.15:14.1f}")
    return "\n".join(lines)


def plot(results: Mapping[str, Result], turbine: Turbine, path: Path) -> Path:
    """Full, soft and smart on the same axes: LSS torque over nominal, disc speed, p_c."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for kind, r in results.items():
        t = r["time"] - turbine.grid_loss
        axes[0].plot(t, r["drivetrain.lss_torque"] / turbine.nominal_torque, label=kind, lw=1)
        axes[1].plot(t, r["drivetrain.disc_speed"] * 30 / math.pi, label=kind, lw=1)
        axes[2].plot(t, r["plant.p_c"] * 1e-6, label=kind, lw=1)
    axes[0].set_ylabel("LSS torque / nominal")
    axes[1].set_ylabel("generator speed, rpm")
    axes[2].set_ylabel("caliper pressure, MPa")
    axes[2].set_xlabel("time after the grid loss, s")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend()
    axes[0].set_title(f"Emergency stop after a grid loss, {turbine.name}: full, soft and smart braking", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
