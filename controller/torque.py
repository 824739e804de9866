"""Brake torque control: the design of the smart brake, the layer above the pressure loop
that turns a stopping demand into a caliper-pressure reference.

The layer runs as the ``BrakeSupervisor`` FMU (``fmu_src/BrakeSupervisor/``, its equations
there), which also holds the classic strategies it is compared with (a full-pressure step
and a two-stage soft ramp). The smart brake controls the brake torque: a rise shaped over one
torsional period, active damping of the shaft mode from the twist rate (rotor speed minus
generator speed over the gear ratio, the two speeds a turbine measures), a landing in which
the torque falls as the square root of the speed to a floor, a shaped last half period (the
torque halved when the measured deceleration says the disc stops half a torsional period
later, so the shaft swings to no twist just as the disc stops, whatever the friction
coefficient), a low hold, and the full parking pressure once the rotor has settled.

:func:`design_smart_brake` takes the drivetrain's parameters and the brake's torque per
pressure; every field of :class:`SmartBrakeDesign` is a parameter of the FMU by that name.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass

from smartbrake.errors import InputError


@dataclass(frozen=True)
class SmartBrakeDesign:
    """The smart brake's gains and limits (all on the high-speed shaft): BrakeSupervisor's
    parameters of the same names."""

    torque_gain: float  # N.m/Pa, HydraulicBrake.torque_gain
    p_max: float  # Pa, full (parking) pressure
    stop_torque: float  # N.m, the braking torque while the disc runs down
    rise_time: float  # s, raised-cosine rise of the torque: one torsional period
    damping_gain: float  # N.m/(rad/s) of low-speed-shaft twist rate
    landing_speed: float  # rad/s of disc speed below which the torque falls with speed
    landing_floor: float  # 1, the fraction of stop_torque kept down to standstill
    shaper_ratio: float  # 1, the last half period's torque over the floor's
    shaper_half_period: float  # s, half the free-free torsional period
    shaper_delay: float  # s, the pressure loop's delay from p_ref to the brake torque
    hold_torque: float  # N.m, slipping hold after the stop: friction damps the rest
    settle_time: float  # s after the stop before the parking pressure
    park_ramp: float  # s, ramp to p_max

    def parameters(self) -> dict[str, float]:
        return asdict(self)


def design_smart_brake(drivetrain: Mapping[str, float], torque_gain: float, p_max: float, pressure_delay: float, *,
                       added_damping: float = 0.3, stop_fraction: float = 1.0, landing_speed: float | None = None,
                       landing_floor: float = 0.9, hold_fraction: float = 0.12,
                       shaper_ratio: float = 0.5) -> SmartBrakeDesign:
    """The smart brake for a drivetrain (Drivetrain's parameter names).

    Parameters
    ----------
    drivetrain
        ``rotor_inertia`` (kg.m2), ``hss_inertia`` (kg.m2), ``gear_ratio`` (1),
        ``lss_stiffness`` (N.m/rad), ``lss_damping`` (N.m.s/rad), ``rotor_speed_start`` (rad/s).
    torque_gain
        The brake's torque per caliper pressure, N.m/Pa.
    p_max
        The full pressure, Pa.
    pressure_delay
        The pressure loop's delay from the reference to the brake torque, s: the plant's dead
        time plus its two time constants, 1 / k_pc + 1 / k_po (the shaped step is taken that
        much early).
    added_damping
        The damping ratio the feedback adds to the free-free torsional mode.
    stop_fraction
        The braking torque as a fraction of the full brake's.
    landing_speed
        Disc speed below which the torque falls with speed, rad/s (default: a tenth of the start).
    landing_floor
        The fraction of the braking torque kept to standstill, L (0 would never stop). The
        last half period brakes at ``shaper_ratio`` L, which must stay above the pressure
        the loop cannot go below, what the valve offset w1 and the disc's w2 leave (about
        0.1 + 0.15 MPa of 0.9 here): there the pressure loop holds both levels in the ratio
        whatever the friction coefficient, so the shaft is untwisted when the disc stops.
    hold_fraction
        The hold after the stop, as a fraction of the braking torque: low, so that a shaft
        left twisted can slip the disc back and lose its energy in friction.
    shaper_ratio
        The last half period's torque over L: 1/2 swings the shaft, twisted by L, to no
        twist in half a free-free period (a posicast step); 1 turns the shaping off.
    """
    try:
        j_r, j_g, n = drivetrain["rotor_inertia"], drivetrain["hss_inertia"], drivetrain["gear_ratio"]
        k, c = drivetrain["lss_stiffness"], drivetrain["lss_damping"]
        w0 = drivetrain["rotor_speed_start"]
    except KeyError as exc:
        raise InputError(f"design_smart_brake: the drivetrain has no {exc.args[0]!r}") from None
    j_hss = j_g * n * n
    j_eq = j_r * j_hss / (j_r + j_hss)
    omega_n = math.sqrt(k / j_eq)
    omega_d = math.sqrt(max(omega_n ** 2 - (c / (2 * j_eq)) ** 2, 1e-12))
    # the twist obeys J_eq phi'' = ... + J_eq T_f / (J_g N): T_f = -D phi' adds D / (J_g N) = 2 zeta omega_n
    damping_gain = 2.0 * added_damping * omega_n * j_g * n
    stop_torque = stop_fraction * torque_gain * p_max
    return SmartBrakeDesign(
        torque_gain=torque_gain, p_max=p_max, stop_torque=stop_torque, rise_time=2 * math.pi / omega_d,
        damping_gain=damping_gain, landing_speed=landing_speed if landing_speed is not None else 0.1 * n * abs(w0),
        landing_floor=landing_floor, shaper_ratio=shaper_ratio, shaper_half_period=math.pi / omega_d,
        shaper_delay=pressure_delay, hold_torque=hold_fraction * stop_torque,
        settle_time=6 * 2 * math.pi / math.sqrt(k / j_r), park_ramp=1.0)
