"""A fuzz driver for the FMI 3.0 builds: seeded random call sequences with random values.

    python fmi3_fuzz.py FMU --count N --seed S    # prints "sequences N calls C refused R"

Run it in a subprocess with fmu_harness.sanitizer_env on the sanitizer build
(tests/test_fmi3_sanitized.py). Calls go through fmpy's typed FMI 3 wrappers with valid
pointers only: the FMU must survive bad values and bad call order, not bad pointers. Every
status is accepted; a problem is a crash, a sanitizer report or a Python error here.
"""

from __future__ import annotations

import argparse
import math
import random
import sys
from collections.abc import Callable
from ctypes import c_double
from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from fmi3_harness import Instance3  # the script's folder (tests/) is on sys.path

SPECIAL = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e308, 5e-324, -1.0, 1e9, 7.0, 9.0, 2e6]
STEPS = [1e-3] * 6 + [1e-4, 0.5, 2.1938e-13, 0.0, -1e-3, math.nan, math.inf, 1e12]


def _value(rng: random.Random) -> float:
    return rng.choice(SPECIAL) if rng.random() < 0.5 else rng.uniform(-20.0, 20.0)


def _ops(inst: Instance3, rng: random.Random) -> list[Callable[[], object]]:
    fmu = inst.fmu
    floats = [vr for vr, t in inst.vrs.values() if t == "Float64"]
    ints = [vr for vr, t in inst.vrs.values() if t == "Int32"]
    bools = [vr for vr, t in inst.vrs.values() if t == "Boolean"]
    any_vr = [*floats, *ints, *bools, 10_000, 2**31]
    saved: list[object] = []

    def vrs(pool: list[int]) -> list[int]:
        return [rng.choice(pool or any_vr) for _ in range(rng.randint(1, 4))]

    def step() -> object:
        t = inst.fmu.getFloat64([inst.vrs["time"][0]])[0] if rng.random() < 0.8 else _value(rng)
        return fmu.doStep(t, rng.choice(STEPS))

    def get_state() -> None:
        saved.append(fmu.getFMUState())

    def set_state() -> None:
        if saved:
            fmu.setFMUState(rng.choice(saved))

    def serialize_round_trip() -> None:
        if not saved:
            return
        blob = bytearray(fmu.serializeFMUState(rng.choice(saved)))
        if rng.random() < 0.5:  # corrupt it
            blob[rng.randrange(len(blob))] ^= 1 << rng.randrange(8)
        if rng.random() < 0.2:
            blob = blob[: rng.randrange(len(blob))]
        saved.append(fmu.deserializeFMUState(bytes(blob)))

    def derivative(call: Callable[..., object], adjoint: bool) -> None:
        unknowns, knowns = vrs(floats), vrs(floats)
        n_seed, n_sens = (len(unknowns), len(knowns)) if adjoint else (len(knowns), len(unknowns))
        n_seed += rng.choice([0, 0, 0, 1, -1]) if n_seed > 1 else 0  # sometimes a wrong length
        call(unknowns, knowns, [_value(rng) for _ in range(n_seed)], n_sens)

    def states(get: bool) -> None:
        n = inst.nx + (rng.choice([0, 0, 0, 1, -1]) if inst.nx else 0)
        buf = (c_double * max(n, 1))(*[_value(rng) for _ in range(max(n, 1))])
        if inst.kind != "ME":
            return
        if get:
            fmu.getContinuousStateDerivatives(buf, max(n, 0))
        else:
            fmu.setContinuousStates(buf, max(n, 0))

    ops: list[Callable[[], object]] = [
        lambda: fmu.enterInitializationMode(startTime=rng.choice([0.0, 0.25, math.nan]),
                                            stopTime=rng.choice([None, 2.0, -1.0])),
        fmu.exitInitializationMode,
        fmu.terminate,
        fmu.reset,
        fmu.enterEventMode,
        get_state, set_state, serialize_round_trip,
        lambda: fmu.getFloat64(vrs(floats)),
        lambda: fmu.getInt32(vrs(ints)),
        lambda: fmu.getBoolean(vrs(bools)),
        lambda: [fmu.setFloat64([vr], [_value(rng)]) for vr in vrs(floats)],
        lambda: [fmu.setInt32([vr], [rng.choice([-1, 0, 1, 2, 3, 2**31 - 1])]) for vr in vrs(ints)],
        lambda: [fmu.setBoolean([vr], [rng.random() < 0.5]) for vr in vrs(bools)],
        lambda: derivative(fmu.getDirectionalDerivative, adjoint=False),
        lambda: derivative(fmu.getAdjointDerivative, adjoint=True),
        lambda: states(True),
        lambda: states(False),
        lambda: fmu.setDebugLogging(rng.random() < 0.5, rng.sample(["logStatusError", "logStatusDiscard", "logEvents",
                                                                     "logCalls", "nonsense"], rng.randint(0, 2))),
    ]
    if inst.kind == "CS":
        ops += [step, step, step]
    else:
        ops += [fmu.enterContinuousTimeMode, fmu.updateDiscreteStates, lambda: fmu.setTime(_value(rng)),
                fmu.completedIntegratorStep]
    return ops


def run(fmu: Path, count: int, seed: int, length: int = 40) -> tuple[int, int]:
    """Execute ``count`` sequences; the number of calls made and of calls refused."""
    calls = refused = 0
    kinds = ["CS", "ME"] if read_model_description(str(fmu)).modelExchange else ["CS"]
    for k in range(count):
        rng = random.Random(seed * 1_000_003 + k)
        with Instance3(fmu, rng.choice(kinds), f"fuzz{k}") as inst:
            ops = _ops(inst, rng)
            for _ in range(rng.randint(1, length)):
                calls += 1
                try:
                    rng.choice(ops)()
                except FMICallException:
                    refused += 1
    return calls, refused


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("fmu", type=Path)
    parser.add_argument("--count", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    calls, refused = run(args.fmu, args.count, args.seed)
    print(f"sequences {args.count} calls {calls} refused {refused}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
