"""Identification on random plants: is every identifiable parameter within 3 % of the truth?

For each seed, the rig emulator (lock-step, the rig's sensor noise, over a virtual CAN bus)
runs ``scenarios/identify_excitation.toml`` on the hidden plant of that seed
(:func:`smartbrake.hil.hidden_plant.hidden_plant`: k_pc, k_po, k_dc within +-30 %, dead
times 15-30 ms, a second-order valve), and :func:`smartbrake.hil.identify.identify` fits
its ``timeseries.csv``. The table gives, per plant, the largest relative error over the
identifiable parameters, the dead-time errors and how many 95 % intervals cover the truth;
the last lines, the issue's goals (every parameter within 3 %, dead times within 1 ms,
coverage >= 90 %). Each plant costs about 25 s of CPU for the lock-step run and 15 s for
the fit; ``--logs DIR`` keeps the runs, and a second call with the same DIR only fits.

Measured (``--emulator --plants 20``, seeds 1-20): every identifiable parameter within 3 % on
20/20 plants (worst 0.210 %, valve_zeta_fall), dead times within 1 ms on 20/20 (worst
0.070 ms), the 95 % intervals cover the truth in 230/240 = 95.8 %; residual RMS 0.97-1.02 x
the noise; Ljung-Box p < 0.05 for p_c on 3 of 20 plants (a little colour the intervals,
from the white-noise Jacobian, still cover).

    .venv/bin/python benchmarks/identification.py --emulator --plants 20  # the goal (50 min on the shared VM)
    .venv/bin/python benchmarks/identification.py --short                 # 3 plants
    .venv/bin/python benchmarks/identification.py --simulated             # FMU logs with the same noise, no CAN
"""

from __future__ import annotations

import contextlib
import io
import sys
from pathlib import Path

import numpy as np

import smartbrake.scenarios
from smartbrake.arguments import Parser, WholeNumber
from smartbrake.cli import main as cli_main
from smartbrake.errors import InputError
from smartbrake.hil.emulator import DEFAULT_NOISE
from smartbrake.hil.hidden_plant import hidden_plant
from smartbrake.hil.identify import PlantModel, identify
from smartbrake.hil.identify_log import PlantLog, read_log
from smartbrake.scenarios.load import load_scenario
from smartbrake.tempdirs import TempFolder

EXCITATION = Path(smartbrake.scenarios.__file__).parent / "identify_excitation.toml"
#: The parameters compared with the truth (their true value when the hidden plant keeps the default).
RELATIVE = ("k_pc", "k_po", "k_dc", "u_zero", "valve_omega", "valve_zeta", "valve_zeta_fall", "w2_amplitude",
            "w2_order")
DEAD_TIMES = ("dead_time", "dead_time_fall")
DEFAULTS = {"u_zero": 7.0, "w2_order": 1.0, "w2_phase": 0.0}


def emulator_run(seed: int, folder: Path) -> Path:
    """The ``timeseries.csv`` of the emulator run of ``seed`` in ``folder`` (reused when it is already there)."""
    done = sorted((folder / f"run_{seed}").glob("*/timeseries.csv"))
    if done:
        return done[0]
    text = EXCITATION.read_text()
    block = text[text.index("\n[plant]\n") + 1:text.index("\n[controller]\n") + 1]
    rig = ('[plant]\nkind = "rig"\nemulator = true\nreal_time = false\ntransport = "virtual"\n'
           f"noise_seed = {seed}\nhidden_plant = {seed}\n\n")
    path = folder / f"excitation_{seed}.toml"
    path.write_text(text.replace(block, rig))
    with contextlib.redirect_stdout(io.StringIO()):
        code = cli_main(["run", str(path), "-o", str(folder / f"run_{seed}")])
    if code != 0:
        raise SystemExit(f"the excitation run of plant {seed} failed (exit {code})")
    (csv,) = (folder / f"run_{seed}").glob("*/timeseries.csv")
    return csv


def simulated_log(seed: int) -> PlantLog:
    scenario = load_scenario(EXCITATION)
    t = np.arange(scenario.steps() + 1) * scenario.communication_step
    u_v, speed = scenario.inputs.u_v.evaluate(t), scenario.inputs.shaft_speed_profile().evaluate(t)
    model = PlantModel(PlantLog("simulated", t, u_v, speed, 0 * t, 0 * t, 0))
    try:
        p_c, p_o = model.simulate(hidden_plant(seed))
    finally:
        model.close()
    rng = np.random.default_rng(seed)
    return PlantLog(f"simulated {seed}", t, u_v, speed, p_c + rng.normal(0, DEFAULT_NOISE["p_c"], len(t)),
                    p_o + rng.normal(0, DEFAULT_NOISE["p_o"], len(t)), 0)


def main(argv: list[str] | None = None) -> int:
    p = Parser(prog="identification.py", description=__doc__.splitlines()[0])
    p.add_argument("--plants", type=WholeNumber("a number of plants", 1), default=20, help="number of random plants (default 20)")
    p.add_argument("--short", action="store_true", help="3 plants")
    source = p.add_mutually_exclusive_group()
    source.add_argument("--emulator", action="store_true",
                        help="lock-step emulator runs of identify_excitation over a virtual CAN bus (the default)")
    source.add_argument("--simulated", action="store_true", help="FMU logs with the rig's noise instead of the emulator")
    p.add_argument("--logs", type=Path, default=None, metavar="DIR",
                   help="keep the emulator runs in DIR and reuse those already there (default: a temporary folder)")
    try:
        a = p.parse_args(argv)
    except InputError as e:
        print(f"identification.py: {e}", file=sys.stderr)
        return 2
    seeds = range(1, (3 if a.short else a.plants) + 1)
    rows, within, dead_ok, covered, compared, worst_dead = [], 0, 0, 0, 0, 0.0
    print(f"{'plant':>5} {'worst rel. error':>24} {'dead time err (ms)':>20} {'CI covers':>10} "
          f"{'resid/noise':>11} {'LB p':>6}  intervals missing the truth", flush=True)
    with TempFolder("identification") as tmp:
        folder = a.logs or tmp
        folder.mkdir(parents=True, exist_ok=True)
        for seed in seeds:
            truth = {**DEFAULTS, **hidden_plant(seed)}
            print(f"plant {seed} of {len(seeds)}: excitation run and fit ...", file=sys.stderr, flush=True)
            log = simulated_log(seed) if a.simulated else read_log(emulator_run(seed, folder))
            fit = identify(log)
            rel = {n: abs(fit.values[n] / float(truth[n]) - 1.0) for n in RELATIVE}
            dead = {n: abs(fit.values[n] - float(truth[n])) for n in DEAD_TIMES}
            names = [*RELATIVE, *DEAD_TIMES, "w2_phase"]
            cover = [fit.ci95[n][0] <= float(truth[n]) <= fit.ci95[n][1] for n in names]
            worst = max(rel, key=lambda n: rel[n])
            within += max(rel.values()) <= 0.03
            dead_ok += max(dead.values()) <= 1e-3
            worst_dead = max(worst_dead, *dead.values())
            covered += sum(cover)
            compared += len(cover)
            rows.append((seed, worst, rel[worst]))
            print(f"{seed:5d} {worst:>15} {100 * rel[worst]:7.3f} % "
                  f"{1e3 * dead['dead_time']:9.3f} {1e3 * dead['dead_time_fall']:9.3f} "
                  f"{sum(cover):5d}/{len(cover):<4d} {fit.rms['p_c'] / fit.noise['p_c']:11.3f} "
                  f"{fit.ljung_box['p_c'][1]:6.2f}  {' '.join(n for n, c in zip(names, cover, strict=True) if not c)}",
                  flush=True)
    n = len(rows)
    source = "FMU logs with the rig's noise" if a.simulated else "emulator logs (lock-step, the rig's noise)"
    print(f"identification on {n} random plants, {source}:")
    print(f"  every identifiable parameter within 3 %: {within}/{n} plants "
          f"(worst {100 * max(r[2] for r in rows):.3f} %, {max(rows, key=lambda r: r[2])[1]})")
    print(f"  dead times within 1 ms: {dead_ok}/{n} plants (worst {1e3 * worst_dead:.3f} ms)")
    print(f"  95 % intervals covering the truth: {covered}/{compared} = {100 * covered / compared:.1f} % (goal >= 90 %)")
    return 0 if within == n and dead_ok == n and covered >= 0.9 * compared else 1


if __name__ == "__main__":
    sys.exit(main())
