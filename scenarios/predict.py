"""What mode 2 will do on a plant, predicted by simulating it, and the mode 2 ``design --plant`` ships.

A fit from ``smartbrake identify`` is within a fraction of a percent of the rig, so a closed-loop
simulation of the fit predicts the rig's mode-2 residual. :func:`predict` runs, on the
HydraulicBrake FMU with the plant's parameter set (its w2 as fitted), the scenarios a user's
``design = D.json`` and ``mode2_design = FIT.toml`` would run: mode 1, and mode 2 for each
candidate, at :data:`SPEEDS_RPM` and :data:`P_REF` for :data:`DURATION`, through the scenario
runner; the residual is p_c peak to peak in the last :data:`WINDOW` (``benchmarks/rig_to_design.py``'s
table 1), and a mode-2 run whose guard fell back (``w2_fallback`` above 0) says so.

The plant FMU runs behind the rig emulator in lock-step, with the rig's sensor noise: the
guard's windows judge noisy residuals on a rig, and without the noise the prediction misses where
that makes mode 2 fall back (hidden plant 16 of ``rig_to_design.py``: 0.549 x mode 1 predicted
without noise, 0.97-0.99 with it for three seeds, 0.988 measured). One noise realisation is not
enough either: on plant 18's fit mode 2 gives 1.614, 0.245 and 0.523 x mode 1 with seeds 1, 2
and 3 (0.268 measured with the rig's seed), so each point runs with each of :data:`NOISE_SEEDS`
and the prediction is the median ratio, a fall-back one with more than half of the seeds.
The noise's level is the one the fit measured (its ``[identify]`` table's ``noise_p_c`` and
``noise_p_o``, :func:`~smartbrake.fmu_src.parameter_sets.parameter_set_noise`: the emulator's
``[plant.noise]``), the emulator's default 2 kPa where the plant file carries none (a named set).
Deterministic: lock-step, fixed seeds. The runs' emulator is inline, in the run's own thread
(:data:`TRANSPORT`): the same prediction as with the emulator on its thread (``benchmarks/design_speed.py``
times both).

:func:`choose` keeps the candidate with the lowest predicted worst-speed ratio (mode 2 / mode 1),
and ships mode 2 as mode 1 where even that one is worse than mode 1 (a ratio above 1, or a
fall-back): :class:`~smartbrake.controller.mode2_choice.Mode2Choice`, which the design file keeps
and a scenario applies. The ``smartbrake design`` verb is :func:`design_main`: the controller's
``design`` command (:mod:`smartbrake.controller.cli`, a layer below, which cannot run scenarios)
with :func:`choose_mode2` as its prediction step.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import tomli_w

from smartbrake.controller.cli import design_command
from smartbrake.controller.design import Design
from smartbrake.controller.mode2_choice import AS_MODE_1, Mode2Choice, plant_digest
from smartbrake.errors import InputError
from smartbrake.fmu_src.parameter_sets import NOISE_KEYS, is_parameter_file, load_parameter_set, parameter_set_noise
from smartbrake.fmu_src.plant_defaults import PRESSURE_NOISE
from smartbrake.tempdirs import TempFolder

from .load import validate_text
from .parameters import CONTROLLER_PARAMETERS
from .runner import Runner
from .schema import Scenario

__all__ = ["SPEEDS_RPM", "P_REF", "DURATION", "WINDOW", "NOISE_SEEDS", "CANDIDATES", "Candidate", "Prediction",
           "candidates", "parse_candidate", "predict", "choose", "choose_mode2", "design_main"]

#: The operating points of the prediction: shaft speeds (rpm) at the reference (Pa), each run
#: this long (s), the residual over its last WINDOW (s): rig_to_design.py's table 1.
SPEEDS_RPM: tuple[float, ...] = (200.0, 400.0)
P_REF = 0.7e6
DURATION, WINDOW = 3.0, 1.0
#: The seeds of the emulator's sensor noise: each operating point runs once with each, and the
#: prediction is the median ratio (a fall-back: with more than half of them).
NOISE_SEEDS: tuple[int, ...] = (1, 2, 3)
#: The candidates by default: (name, BrakeController parameters on top of the loop-aware
#: mode-2 design); one whose parameters the controller FMU lacks is left out (:func:`candidates`).
#: The adaptive feed-forward is its variant on the integrated w2 frequency (``w2_afc = 2``,
#: controller.cancellation, 8): the one with the estimated w2's phase (1) was 2.2 x mode 1 on
#: hidden plant 13 where 2 cancels (0.113); ``--mode2-candidate "afc1:w2_afc=1"`` tries it.
CANDIDATES: tuple[tuple[str, Mapping[str, float]], ...] = (("model-based", {}), ("afc", {"w2_afc": 2}))

Candidate = tuple[str, Mapping[str, float]]

#: How a prediction's run reaches the rig emulator: in lock-step in this thread (``"inline"``; the
#: same runs as on ``"virtual"``, the emulator's own thread, with 1.2 x less CPU and 1.35 x less wall
#: time, no hand-off between two threads per period: ``benchmarks/design_speed.py``).
TRANSPORT = "inline"


def candidates(texts: Sequence[str] | None = None) -> list[Candidate]:
    """The candidates of a prediction: ``--mode2-candidate`` texts (:func:`parse_candidate`), or
    :data:`CANDIDATES` that the controller FMU has the parameters of."""
    if texts:
        found = [parse_candidate(text) for text in texts]
        names = [name for name, _ in found]
        twice = sorted({name for name in names if names.count(name) > 1})
        if twice:
            raise InputError(f"--mode2-candidate: {', '.join(map(repr, twice))} given more than once")
        return found
    return [(name, dict(values)) for name, values in CANDIDATES if all(k in CONTROLLER_PARAMETERS for k in values)]


def parse_candidate(text: str) -> Candidate:
    """``NAME`` or ``NAME:PARAM=VALUE,...`` -> (name, parameters); the parameters must be the
    BrakeController's (the scenario's ``[controller.parameters]`` then checks their ranges).

    Raises
    ------
    InputError
        An empty or reserved name, a malformed override, or a parameter the FMU does not have.
    """
    name, _, rest = text.partition(":")
    name = name.strip()
    where = f"--mode2-candidate {text!r}"
    if not name or name == AS_MODE_1:
        raise InputError(f"{where}: a candidate needs a name (not {AS_MODE_1!r}), as NAME or NAME:PARAM=VALUE,...")
    values: dict[str, float] = {}
    for item in filter(None, (part.strip() for part in rest.split(","))):
        key, eq, value = (s.strip() for s in item.partition("="))
        if not eq or not key:
            raise InputError(f"{where}: {item!r} is not PARAM=VALUE")
        if key not in CONTROLLER_PARAMETERS:
            raise InputError(f"{where}: the controller FMU has no parameter {key!r}")
        try:  # a whole number stays an int (an Integer parameter)
            values[key] = int(value) if value.lstrip("+-").isdigit() else float(value)
        except ValueError:
            raise InputError(f"{where}: {key} = {value!r} is not a number") from None
        if not math.isfinite(values[key]):
            raise InputError(f"{where}: {key} = {value!r} is not finite")
    return name, values


def _label(rpm: float) -> str:
    return f"{rpm:g} rpm"


def noise_text(noise: Mapping[str, float]) -> str:
    """What the prediction's sensor noise is and where it comes from, for its printout."""
    default = f"{PRESSURE_NOISE / 1e3:g} kPa"
    if not noise:
        return f"{default} (the emulator's default: the plant file reports no noise_p_c, noise_p_o)"
    levels = ", ".join(f"{signal} {std / 1e3:.3g} kPa" for signal, std in noise.items())
    missing = [signal for signal in NOISE_KEYS if signal not in noise]
    return (f"{levels} (the fit's [identify] noise estimate"
            + (f"; {', '.join(missing)} {default}, the emulator's default" if missing else "") + ")")


@dataclass(frozen=True)
class Prediction:
    """The prediction's runs: the residual (p_c peak to peak, Pa) of each (candidate, or
    :data:`AS_MODE_1` for mode 1; noise seed; operating point such as ``"400 rpm"``), the runs whose
    guard fell back, and each candidate's parameters."""

    plant: str
    seeds: tuple[int, ...]
    residuals: Mapping[tuple[str, int, str], float]
    fell_back: frozenset[tuple[str, int, str]]
    parameters: Mapping[str, Mapping[str, float]]

    @property
    def points(self) -> list[str]:
        return list(dict.fromkeys(point for name, _, point in self.residuals if name == AS_MODE_1))

    def ratio(self, name: str, seed: int, point: str) -> float:
        """Mode 2 / mode 1 of one seed's runs."""
        return self.residuals[(name, seed, point)] / self.residuals[(AS_MODE_1, seed, point)]

    def ratios(self, name: str) -> dict[str, float]:
        """A candidate's mode 2 / mode 1 per operating point, the median over the noise seeds."""
        return {point: float(np.median([self.ratio(name, seed, point) for seed in self.seeds])) for point in self.points}

    def fallbacks(self, name: str) -> tuple[str, ...]:
        """The operating points where a candidate's guard fell back with more than half of the seeds."""
        return tuple(point for point in self.points
                     if 2 * sum((name, seed, point) in self.fell_back for seed in self.seeds) > len(self.seeds))


def _scenario(name: str, plant: str, design: Path, mode: int, rpm: float, parameters: Mapping[str, float],
              seed: int, noise: Mapping[str, float], folder: Path) -> Scenario:
    """The run a user's scenario with ``design`` and ``mode2_design = plant`` makes at ``rpm``, on the
    emulator with sensor noise from ``seed`` of standard deviations ``noise`` (Pa by signal; none given:
    the emulator's default) (``name``: the candidate, for an error)."""
    controller: dict[str, object] = {"mode": mode, "design": str(design)}
    if mode == 2:
        controller["mode2_design"] = plant
    if parameters:
        controller["parameters"] = dict(parameters)
    rig: dict[str, object] = {"kind": "rig", "emulator": True, "real_time": False, "transport": TRANSPORT,
                              "noise_seed": seed, "parameter_set": plant}
    if noise:
        rig["noise"] = dict(noise)  # Pa
    text = tomli_w.dumps({
        "name": f"predict-mode{mode}-{rpm:g}rpm-seed{seed}", "duration": f"{DURATION:g} s", "communication_step": "1 ms",
        "plant": rig,
        "controller": controller,
        "inputs": {"p_ref": {"kind": "constant", "value": f"{P_REF / 1e6:g} MPa"},
                   "shaft_speed": {"kind": "constant", "value": f"{rpm:g} rpm"}},
        "checks": [{"name": "residual", "metric": "peak_to_peak", "signal": "p_c",
                    "t_start": f"{DURATION - WINDOW:g} s", "t_end": f"{DURATION:g} s", "max": "100 MPa"}],
    })
    scenario, problems = validate_text(text, "the prediction", folder)
    if scenario is None:  # a candidate's value the FMU refuses, named at its key
        raise InputError(f"--mode2-candidate {name!r}: " + "; ".join(f"{p.key or 'scenario'}: {p.message}" for p in problems))
    return scenario


def _run(runner: Runner, scenario: Scenario) -> tuple[float, bool]:
    """A prediction run's residual (Pa) and whether mode 2's guard fell back in it."""
    outcome = runner.run(scenario)
    if outcome.error or outcome.result is None:
        raise InputError(f"the prediction's run {scenario.name} failed: {outcome.error or 'no result'}")
    data = outcome.result.data
    fallback = "controller.w2_fallback"
    fell_back = fallback in data.dtype.names and bool((data[fallback] > 0).any())
    return float(outcome.checks[0].value), fell_back


def predict(plant: str, design: Design, chosen: Sequence[Candidate], seeds: Sequence[int] = NOISE_SEEDS) -> Prediction:
    """Simulate mode 1 and each candidate's mode 2 on ``plant`` with ``design`` (progress on stderr).

    Parameters
    ----------
    plant : str
        A parameter-set file (``FIT.toml``) or a named set: the emulated plant's parameters, and
        the mode-2 design's plant.
    design : Design
        The mode-1 design (its own ``mode2`` choice is not applied: the candidates are).
    chosen : sequence of (name, parameters)
        The candidates (:func:`candidates`).
    seeds : sequence of int
        The noise seeds (:data:`NOISE_SEEDS`).

    Returns
    -------
    Prediction
    """
    resolved = str(Path(plant).resolve()) if is_parameter_file(plant) else plant
    noise = parameter_set_noise(resolved)
    runner = Runner(keep_loaded=True)
    runs: list[tuple[str, Mapping[str, float], int]] = [(AS_MODE_1, {}, 1), *((name, values, 2) for name, values in chosen)]
    residuals: dict[tuple[str, int, str], float] = {}
    fell_back: set[tuple[str, int, str]] = set()
    with TempFolder("predict") as folder:
        path = folder / "design.json"
        replace(design, mode2=None).to_json(path)
        # every run's scenario first: a value the FMU refuses stops the prediction before any run
        scenarios = [((name, seed, _label(rpm)), _scenario(name, resolved, path, mode, rpm, values, seed, noise, folder))
                     for name, values, mode in runs for seed in seeds for rpm in SPEEDS_RPM]
        print(f"predicting mode 2 on {plant}: mode 1 and {len(chosen)} candidate(s) at {len(SPEEDS_RPM)} speeds, "
              f"{P_REF / 1e6:g} MPa, {DURATION:g} s each, with {len(seeds)} noise seeds (lock-step rig emulator) ...",
              file=sys.stderr, flush=True)
        print(f"  sensor noise: {noise_text(noise)}", file=sys.stderr, flush=True)
        for k, (key, scenario) in enumerate(scenarios):
            name, seed, point = key
            print(f"  predicting {k + 1}/{len(scenarios)}: {name} at {point}, noise seed {seed} ...",
                  file=sys.stderr, flush=True)
            residuals[key], back = _run(runner, scenario)
            if back:
                fell_back.add(key)
    return Prediction(plant, tuple(seeds), residuals, frozenset(fell_back), {name: dict(values) for name, values in chosen})


def choose(prediction: Prediction, plant: str = "") -> Mode2Choice:
    """The candidate with the lowest predicted worst-speed ratio, or mode 1 where even it is worse
    than mode 1 (a ratio above 1, or its guard fell back)."""
    ratios = {name: prediction.ratios(name) for name in prediction.parameters}
    fell_back = {name: prediction.fallbacks(name) for name in prediction.parameters}
    draft = Mode2Choice(AS_MODE_1, {"mode": 1}, ratios, fell_back, plant or prediction.plant)
    best = min(ratios, key=draft.score)
    if draft.score(best) > 1.0:
        return draft
    return Mode2Choice(best, dict(prediction.parameters[best]), ratios, draft.fell_back, draft.plant)


def choose_mode2(plant: str, design: Design, texts: list[str] | None) -> Design:
    """``design --plant``'s prediction step: ``design`` with the mode 2 :func:`choose` keeps, tied to
    ``plant`` by the digest of its parameter values (a scenario that names another plant is refused)."""
    chosen = candidates(texts)
    choice = choose(predict(plant, design, chosen), plant)
    return replace(design, mode2=replace(choice, plant_sha256=plant_digest(load_parameter_set(plant))))


def design_main(args: list[str]) -> int:
    """``smartbrake design``: :func:`smartbrake.controller.cli.design_command` with the prediction."""
    return design_command(args, choose_mode2)
