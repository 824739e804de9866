"""The smart brake over uncertainty, on Dask: every corner (and the centre) of friction
coefficient +-30 %, shaft stiffness +-20 % and rotor inertia +-10 %, each point run with the
full, the soft and the smart brake (all designed for the nominal turbine).

:func:`sweep_points` lists the points (client side, fixed order); :func:`run_sweep` runs
them on a Dask cluster (a loopback ``LocalCluster`` by default, as the scenario sweeps do)
and returns one :class:`PointResult` per point; :func:`worst_case_plot` draws the smart
brake's worst point against the full and soft brakes there, and :func:`goals_held` says
whether the reference turbine's goals held at every point.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from smartbrake.scenarios import emergency
from smartbrake.scenarios.sweep import local_cluster
from smartbrake.tempdirs import TempFolder

#: The uncertain parameters: (name, relative spread, model, variable).
AXES: tuple[tuple[str, float, str, str], ...] = (
    ("friction", 0.30, "HydraulicBrake", "friction_coefficient"),
    ("stiffness", 0.20, "Drivetrain", "lss_stiffness"),
    ("rotor_inertia", 0.10, "Drivetrain", "rotor_inertia"),
)


@dataclass(frozen=True)
class PointResult:
    """One point of the sweep: its relative deviations and the metrics of each strategy."""

    deviations: Mapping[str, float]  # axis name -> relative deviation, 1
    metrics: Mapping[str, emergency.Metrics]  # strategy -> metrics


def sweep_points() -> list[dict[str, float]]:
    """The centre, then every corner (the first axis slowest)."""
    corners = [dict(zip([a[0] for a in AXES], signs))
               for signs in itertools.product(*[(-a[1], a[1]) for a in AXES])]
    return [{a[0]: 0.0 for a in AXES}, *corners]


def interior_points(count: int, seed: int) -> list[dict[str, float]]:
    """``count`` points drawn uniformly inside the box (reproducible from ``seed``)."""
    rng = np.random.default_rng(seed)
    return [{name: float(rng.uniform(-spread, spread)) for name, spread, _, _ in AXES} for _ in range(count)]


def perturbed(turbine: emergency.Turbine, deviations: Mapping[str, float]) -> emergency.Turbine:
    """The turbine with each axis' parameter scaled by 1 + its deviation."""
    drivetrain, brake = dict(turbine.drivetrain), dict(turbine.brake)
    for name, _, model, variable in AXES:
        target: dict[str, Any] = drivetrain if model == "Drivetrain" else brake
        target[variable] = float(target[variable]) * (1.0 + deviations.get(name, 0.0))
    return replace(turbine, drivetrain=drivetrain, brake=brake)


def run_point(fmus: Mapping[str, Path], set_name: str, deviations: Mapping[str, float]) -> PointResult:
    """Every strategy at one point (on a worker)."""
    nominal = emergency.turbines()[set_name]
    turbine = perturbed(nominal, deviations)
    return PointResult(dict(deviations), {kind: emergency.metrics(emergency.run(fmus, turbine, kind, nominal), turbine)
                                          for kind in emergency.STRATEGIES})


def run_sweep(fmus: Mapping[str, Path], set_name: str = "nrel-5mw", *, client: Any = None,
              workers: int | None = None, points: Sequence[Mapping[str, float]] | None = None) -> list[PointResult]:
    """Run the sweep on Dask; results in point order whatever the workers' order.

    ``fmus`` are paths every worker can read (a local cluster shares the file system).
    """
    from distributed import Client

    todo = list(points) if points is not None else sweep_points()
    if client is not None:
        return _gather(client, fmus, set_name, todo)
    with TempFolder("dask") as scratch:  # the cluster's files: removed when it has closed
        cluster = local_cluster(workers, scratch)
        try:
            with Client(cluster) as own:
                return _gather(own, fmus, set_name, todo)
        finally:
            cluster.close()


def _gather(client: Any, fmus: Mapping[str, Path], set_name: str,
            todo: Sequence[Mapping[str, float]]) -> list[PointResult]:
    futures = client.map(run_point, [dict(fmus)] * len(todo), [set_name] * len(todo), todo, pure=False)
    results: list[PointResult] = client.gather(futures)
    return results


def goals_held(results: Sequence[PointResult]) -> list[tuple[str, bool]]:
    """The reference turbine's goals at every point (smart against soft at the same point)."""
    worst_peak = max(r.metrics["smart"].peak_lss_over_nominal for r in results)
    worst_residual = max(r.metrics["smart"].residual_over_nominal / r.metrics["soft"].residual_over_nominal
                         for r in results)
    worst_time = max(r.metrics["smart"].stopping_time / r.metrics["soft"].stopping_time for r in results)
    return [
        (f"worst peak LSS torque {worst_peak:.3f} x nominal <= 1.2", worst_peak <= 1.2),
        (f"worst residual oscillation {worst_residual:.1%} of the soft brake's <= 25 %", worst_residual <= 0.25),
        (f"worst stopping time {worst_time - 1:+.1%} against the soft brake's <= +15 %", worst_time <= 1.15),
    ]


def worst_point(results: Sequence[PointResult]) -> PointResult:
    """The point where the smart brake's residual oscillation is largest against the soft brake's."""
    return max(results, key=lambda r: r.metrics["smart"].residual_over_nominal / r.metrics["soft"].residual_over_nominal)


def worst_case_plot(fmus: Mapping[str, Path], results: Sequence[PointResult], path: Path,
                    set_name: str = "nrel-5mw") -> Path:
    """Full, soft and smart at the smart brake's worst point, on the same axes."""
    nominal = emergency.turbines()[set_name]
    worst = worst_point(results)
    turbine = perturbed(nominal, worst.deviations)
    runs = {kind: emergency.run(fmus, turbine, kind, nominal) for kind in emergency.STRATEGIES}
    label = ", ".join(f"{k} {v:+.0%}" for k, v in worst.deviations.items())
    return emergency.plot(runs, replace(turbine, name=f"{set_name} worst case ({label})"), path)


def describe(results: Sequence[PointResult]) -> str:
    """One line per point: deviations and each strategy's peak, residual and stopping time."""
    lines = []
    for r in results:
        dev = " ".join(f"{k} {v:+5.0%}" for k, v in r.deviations.items())
        cells = "  ".join(f"{kind}: {m.peak_lss_over_nominal:.3f} {m.residual_over_nominal:.3f} "
                          f"{m.stopping_time:6.2f} s" for kind, m in r.metrics.items())
        lines.append(f"{dev}  |  {cells}")
    return "\n".join(lines)

