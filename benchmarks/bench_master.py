"""Steps per second of the closed loop in the project's master and in three other engines.

The same closed loop (BrakeController + HydraulicBrake, p_ref = 0.5 MPa, 400 rpm, mode 1),
10 s at 1 ms (10,000 communication steps), in one run:

- the project's master: the C step loop (Gauss-Seidel and Jacobi) and the Python loop;
- a C-loop run in one call, with the progress callback, and cut into 100 calls (CPU time);
- fmpy.ssp, libcosimpy (SSP and OSP) and ecospy, each loading ``smartbrake export``'s files.

Only the stepping is timed (the FMUs are loaded and initialized first), in CPU time of
this process (the machine is shared: wall time is printed too); every engine records (the
master its result table, libcosim through its observer, Ecos and fmpy.ssp their results).
Then, in this same process on the same binaries, the bare closed loop of ``fmu_cost.c``:
the two FMUs called directly from C, recording into a preallocated array. The master's
overhead is its CPU per step above that, and the ratios are against the master's C loop.
Then the cost of single FMU calls, measured in the C step loop with one slot.

Run: ``.venv/bin/python benchmarks/bench_master.py [--steps N] [--repeat R]``. It prints
figures; it asserts nothing.
"""

from __future__ import annotations

import ctypes
import math
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import fmpy
import numpy as np

from smartbrake.arguments import Parser, WholeNumber
from smartbrake.errors import InputError
from smartbrake.fmu_src.build import build
from smartbrake.fmu_src.plant_defaults import U_ZERO
from smartbrake.master import fast_loop
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot, plant_fmu_slot
from smartbrake.master.export import ClosedLoopSystem, fmpy_parameter_set, write_osp, write_ssp
from smartbrake.master.fmu_check import CONTROLLER_CONTRACT, PLANT_CONTRACT, check_fmu
from smartbrake.master.master import Event, Master
from smartbrake.tempdirs import TempFolder

STEP = 1e-3
OLD_RECORD = "master, Python loop, old row copy"
P_REF = 0.5e6
SPEED = 400 * 2 * math.pi / 60


def _signals(n: int) -> dict[str, np.ndarray]:
    return {"p_ref": np.full(n + 1, P_REF), "shaft_speed": np.full(n + 1, SPEED), "u_v_open_loop": np.full(n + 1, U_ZERO)}


def _copying_record(plan: Any, k: int) -> None:
    """The Python loop's record path before it wrote in place (the baseline, kept here only): a
    reused row filled from numpy slices per period, then copied into the recorder."""
    matrix = plan.recorder.matrix
    row = plan.__dict__.setdefault("row", np.empty(matrix.shape[1]))
    row[0] = plan.time[k]
    pos = 1 + len(plan.values)
    row[1:pos] = plan.values[:, k]
    for out in plan.outputs:
        row[pos:pos + len(out)] = out
        pos += len(out)
    matrix[plan.recorder.rows] = row
    plan.recorder.commit(1)


def master_run(fmus: tuple[Path, Path], n: int, algorithm: str, python_loop: bool,
               copying_record: bool = False) -> tuple[float, float, float]:
    """(stepping CPU time, stepping wall time, whole run) in s, between the first and last progress call.
    ``copying_record``: the Python loop records through the old copying path (baseline)."""
    if python_loop:
        os.environ["SMARTBRAKE_PYTHON_LOOP"] = "1"
    else:
        os.environ.pop("SMARTBRAKE_PYTHON_LOOP", None)
    marks: list[tuple[int, float, float]] = []
    m = closed_loop(plant_fmu_slot(fmus[0]), controller_fmu_slot(fmus[1]), STEP, algorithm)  # type: ignore[arg-type]
    if copying_record:
        m._record = _copying_record  # type: ignore[method-assign]
    t0 = time.perf_counter()
    m.run(n * STEP, _signals(n), {"controller": {"mode": 1}},
          progress=lambda k, _: marks.append((k, time.process_time(), time.perf_counter())))
    total = time.perf_counter() - t0
    os.environ.pop("SMARTBRAKE_PYTHON_LOOP", None)
    (k0, c0, w0), (k1, c1, w1) = marks[0], marks[-1]
    return (c1 - c0) * n / (k1 - k0), (w1 - w0) * n / (k1 - k0), total


def libcosim_run(config: Path, n: int, kind: str) -> tuple[float, float, float]:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    t0 = time.perf_counter()
    ex = CosimExecution.from_ssp_file(str(config), int(STEP * 1e9)) if kind == "ssp" \
        else CosimExecution.from_osp_config_file(str(config))
    ex.step(1)  # initialization happens in the first step
    observer = CosimObserver.create_last_value()  # recording on: an observer of every value
    ex.add_observer(observer)
    c, a = time.process_time(), time.perf_counter()
    ex.step(n - 1)
    c, b = time.process_time() - c, time.perf_counter()
    del ex
    return c * n / (n - 1), (b - a) * n / (n - 1), b - t0


def ecos_run(ssp: Path, n: int) -> tuple[float, float, float]:
    from ecospy import EcosSimulation

    os.environ["TMPDIR"] = str(ssp.parent)  # Ecos unpacks the archive into the temporary folder and leaves it
    t0 = time.perf_counter()
    sim = EcosSimulation(ssp_path=str(ssp), step_size=STEP)
    sim.init(parameter_set="smartbrake")
    c, a = time.process_time(), time.perf_counter()
    sim.step(n)
    c, b = time.process_time() - c, time.perf_counter()
    sim.terminate()
    sim.free()
    return c, b - a, b - t0


def fmpy_ssp_run(ssp: Path, n: int) -> tuple[float, float, float]:
    from fmpy.ssp.simulation import simulate_ssp

    parameters = fmpy_parameter_set(ssp)
    c, t0 = time.process_time(), time.perf_counter()
    simulate_ssp(str(ssp), stop_time=n * STEP, step_size=STEP, parameter_set=parameters)
    c, total = time.process_time() - c, time.perf_counter() - t0
    return c, total, total  # no hook between loading and stepping: timed with its loading


# ---------------------------------------------------------------------------- the bare loop in C

HARNESS = Path(__file__).with_name("fmu_cost.c")


def harness(work: Path) -> ctypes.CDLL:
    """``fmu_cost.c`` compiled into a shared library in ``work``."""
    lib = work / "fmu_cost.so"
    subprocess.run([os.environ.get("CC", "cc"), "-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror",
                    str(HARNESS), "-o", str(lib), "-ldl"], check=True)
    dll = ctypes.CDLL(str(lib))
    dll.sb_fmu_cost.restype = ctypes.c_int
    dll.sb_fmu_cost.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p,
                                ctypes.POINTER(ctypes.c_uint), ctypes.c_int, ctypes.c_long, ctypes.c_double,
                                ctypes.c_double, ctypes.c_double, ctypes.c_void_p, ctypes.POINTER(ctypes.c_double)]
    dll.sb_drivetrain_cost.restype = ctypes.c_int
    dll.sb_drivetrain_cost.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.POINTER(ctypes.c_uint), ctypes.c_long,
                                       ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_void_p,
                                       ctypes.POINTER(ctypes.c_double)]
    return dll


def bare_loop(dll: ctypes.CDLL, fmus: tuple[Path, Path], work: Path, n: int, which: int) -> tuple[float, np.ndarray]:
    """(CPU seconds per step, record) of the bare loop: 0 closed loop, 1 plant alone, 2 controller alone."""
    plant, controller = (check_fmu(fmus[0], PLANT_CONTRACT, "plant"), check_fmu(fmus[1], CONTROLLER_CONTRACT, "controller"))
    names = [(plant, ("u_v", "shaft_speed", "p_c", "p_o", "brake_torque", "w2")),
             (controller, ("p_ref", "p_c", "p_o", "shaft_speed", "u_v_open_loop", "u_v", "p_c_hat", "p_o_hat",
                           "w1_hat", "w1_filtered", "w2_hat", "w2_dot_hat", "mode"))]
    vrs = [f.variables[name].valueReference for f, group in names for name in group]
    libs = []
    for f in (plant, controller):
        folder = work / f"unpacked-{f.path.stem}"
        if not folder.is_dir():
            fmpy.extract(str(f.path), str(folder))
        ident = f.model_description.coSimulation.modelIdentifier
        libs.append((str(folder / "binaries" / "linux64" / f"{ident}.so").encode(), f.model_description.guid.encode()))
    record = np.zeros((n, 11))
    cpu = ctypes.c_double()
    rc = dll.sb_fmu_cost(which, libs[0][0], libs[0][1], libs[1][0], libs[1][1], (ctypes.c_uint * len(vrs))(*vrs), 1,
                         n, STEP, P_REF, SPEED, record.ctypes.data, ctypes.byref(cpu))
    if rc != 0:
        raise RuntimeError(f"fmu_cost.c: sb_fmu_cost returned {rc}")
    return cpu.value / n, record


def segment_costs(fmus: tuple[Path, Path], n: int, repeat: int) -> dict[str, float]:
    """CPU seconds per step of whole C-loop runs (loading included, the same in each): one
    ``sb_run`` call, one call with the progress callback every n/100 steps, and 100 calls
    (split by a no-op event every n/100 steps, as the loop was segmented before)."""
    os.environ.pop("SMARTBRAKE_PYTHON_LOOP", None)
    every = max(1, n // 100)
    no_op = [Event(k * STEP, "controller", {"mode": 1}) for k in range(every, n, every)]
    variants: dict[str, dict[str, Any]] = {
        "one call": {},
        "one call, progress callback every n/100": {"progress": lambda k, total: None},
        "100 calls (split every n/100 steps)": {"events": no_op},
    }
    out: dict[str, float] = {}
    for label, kwargs in variants.items():
        best = math.inf
        for _ in range(repeat):
            m = closed_loop(plant_fmu_slot(fmus[0]), controller_fmu_slot(fmus[1]), STEP)
            t0 = time.process_time()
            m.run(n * STEP, _signals(n), {"controller": {"mode": 1}}, **kwargs)
            best = min(best, time.process_time() - t0)
        out[label] = best / n
    return out


# ---------------------------------------------------------------------------- single FMU calls

def call_cost(fmu: Path, name: str, inputs: tuple[str, ...], outputs: tuple[str, ...],
              contract: dict[str, str], n: int, signal: Callable[[np.ndarray], np.ndarray] | None = None,
              parameters: dict | None = None, io: bool = True) -> float:
    """Seconds per step of one FMU alone in the C step loop.

    With ``io=False`` the slot sets and reads nothing: the cost of fmi2DoStep (plus one
    empty fmi2GetReal call). With ``signal``, the first input follows it (e.g. a command
    that changes every step, as in the closed loop).
    """
    from smartbrake.master.fmu_slot import FMUSlot

    slot = FMUSlot(check_fmu(fmu, contract, name), name, inputs if io else (), outputs if io else ())
    m = Master([slot], STEP)
    t = np.arange(n + 1) * STEP
    names = []
    if io:
        for var in inputs:
            m.feed(var, f"{name}.{var}")
            names.append(var)
    sig = {var: (signal(t) if (signal is not None and i == 0) else np.full(n + 1, SPEED if var == "shaft_speed" else 0.0))
           for i, var in enumerate(names)}
    marks: list[tuple[int, float]] = []
    m.run(n * STEP, sig, {name: parameters or {}}, progress=lambda k, _: marks.append((k, time.perf_counter())))
    (k0, a), (k1, b) = marks[0], marks[-1]
    return (b - a) / (k1 - k0)


def ctypes_call_cost(n: int = 200_000) -> float:
    """Seconds per call of a trivial C function through ctypes (libc ``labs``): the floor of
    any per-step FMI call made from Python."""
    labs = ctypes.CDLL(None).labs
    labs.argtypes, labs.restype = [ctypes.c_long], ctypes.c_long
    t0 = time.perf_counter()
    for _ in range(n):
        labs(-1)
    return (time.perf_counter() - t0) / n


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="bench_master.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=WholeNumber("a number of steps", 1), default=10_000, help="communication steps (default 10,000 = 10 s)")
    parser.add_argument("--repeat", type=WholeNumber("a number of runs", 1), default=3, help="runs per engine; the best is reported")
    try:
        args = parser.parse_args(argv)
    except InputError as e:
        print(f"bench_master.py: {e}", file=sys.stderr)
        return 2
    n, repeat = args.steps, args.repeat
    if fast_loop.library() is None:
        print("warning: the C step loop is not available; the master's C rows use the Python loop", file=sys.stderr)

    scratch = TempFolder("bench")  # removed when main returns (or at exit)
    work = scratch.path
    plant = build("HydraulicBrake", work / "fmu").path
    controller = build("BrakeController", work / "fmu").path
    check_fmu(plant, PLANT_CONTRACT, "plant")
    check_fmu(controller, CONTROLLER_CONTRACT, "controller")
    system = ClosedLoopSystem(plant, controller, step=STEP, p_ref=P_REF, shaft_speed=SPEED,
                              parameters={"controller": {"mode": 1}}, stop_time=n * STEP)
    ssp = write_ssp(system, work / "smartbrake.ssp")
    osp = write_osp(system, work / "osp")
    fmus = (plant, controller)

    engines: list[tuple[str, Callable[[], tuple[float, float, float]]]] = [
        ("master, C loop, gauss-seidel", lambda: master_run(fmus, n, "gauss-seidel", False)),
        ("master, C loop, jacobi", lambda: master_run(fmus, n, "jacobi", False)),
        ("master, Python loop, gauss-seidel", lambda: master_run(fmus, n, "gauss-seidel", True)),
        ("master, Python loop, jacobi", lambda: master_run(fmus, n, "jacobi", True)),
        (OLD_RECORD, lambda: master_run(fmus, n, "gauss-seidel", True, copying_record=True)),
    ]
    try:
        import libcosimpy  # noqa: F401

        engines += [("libcosim 0.0.6, SSP", lambda: libcosim_run(ssp, n, "ssp")),
                    ("libcosim 0.0.6, OSP", lambda: libcosim_run(osp.parent, n, "osp"))]
    except ImportError as exc:
        print(f"libcosimpy not available: {exc}", file=sys.stderr)
    try:
        import ecospy  # noqa: F401

        engines.append(("ecos 0.7.2, SSP", lambda: ecos_run(ssp, n)))
    except (ImportError, OSError) as exc:
        print(f"ecospy not available: {exc}", file=sys.stderr)
    engines.append(("fmpy.ssp", lambda: fmpy_ssp_run(ssp, n)))

    print(f"closed loop, {n} steps of {STEP * 1e3:g} ms ({n * STEP:g} s simulated), recording on, best of {repeat}\n")
    results: dict[str, tuple[float, float, float]] = {}
    for label, fn in engines:
        best = min((fn() for _ in range(repeat if label != "fmpy.ssp" else 1)), key=lambda r: r[0])
        results[label] = best
    base = results["master, C loop, gauss-seidel"][0]
    print(f"{'engine':<36}{'steps/s CPU':>12}{'us/step CPU':>12}{'vs master C':>13}{'steps/s wall':>13}"
          f"{'whole run [s]':>15}")
    for label, (cpu, wall, total) in results.items():
        print(f"{label:<36}{n / cpu:>12.3g}{cpu / n * 1e6:>12.3f}{base / cpu:>12.3g}x{n / wall:>13.3g}{total:>15.3f}")
    print("(vs master C: the engine's CPU steps/s divided by the master's C loop, gauss-seidel; "
          "fmpy.ssp is timed with its loading)")
    new, old = results["master, Python loop, gauss-seidel"][0], results[OLD_RECORD][0]
    print(f"Python loop, record in place vs the old row copy: {new / n * 1e6:.3f} / {old / n * 1e6:.3f} us/step "
          f"of CPU, ratio {new / old:.3f}\n")

    # the bare loop, in this process: the FMUs' own cost and the master's overhead above it
    dll = harness(work)
    bare = min(bare_loop(dll, fmus, work, n, 0)[0] for _ in range(repeat))
    plant_alone = min(bare_loop(dll, fmus, work, n, 1)[0] for _ in range(repeat))
    ctrl_alone = min(bare_loop(dll, fmus, work, n, 2)[0] for _ in range(repeat))
    master_cpu = base / n
    print(f"{'bare loop in C (fmu_cost.c), CPU per step':<58}{'us':>8}")
    print(f"{'closed loop: controller + plant, set/step/get, recorded':<58}{bare * 1e6:>8.3f}")
    print(f"{'HydraulicBrake alone (set 2, step, get 4), u_v = 8 V':<58}{plant_alone * 1e6:>8.3f}")
    print(f"{'BrakeController alone (set 5, step, get 7)':<58}{ctrl_alone * 1e6:>8.3f}")
    print(f"bare closed loop: {1 / bare:.3g} steps/s of CPU; the master's C loop: {1 / master_cpu:.3g} steps/s, "
          f"{master_cpu / bare:.2f}x the bare loop's CPU per step; overhead {(master_cpu - bare) * 1e6:.3f} us/step")
    for label in ("libcosim 0.0.6, SSP", "ecos 0.7.2, SSP", "fmpy.ssp"):
        if label in results:
            print(f"master C loop vs {label}: {results[label][0] / base:.3g}x the steps/s of CPU")
    print()

    # how a C-loop run is cut
    costs = segment_costs(fmus, n, repeat)
    one = costs["one call"]
    print(f"{'C loop run, whole run incl. loading (CPU)':<46}{'us/step':>9}{'vs one call':>13}")
    for label, seconds in costs.items():
        print(f"{label:<46}{seconds * 1e6:>9.3f}{seconds / one:>12.3f}x")
    print()

    # where the time goes
    m_calls = 50_000
    plant_in, plant_out = ("u_v", "shaft_speed"), ("p_c", "p_o", "brake_torque", "w2")
    ctrl_in = ("p_ref", "p_c", "p_o", "shaft_speed", "u_v_open_loop")
    ctrl_out = ("u_v", "p_c_hat", "p_o_hat", "w1_hat", "w1_filtered", "w2_hat", "w2_dot_hat")
    rows = [
        ("BrakeController fmi2DoStep (1 tick)", call_cost(controller, "controller", ctrl_in, ctrl_out,
                                                          dict(CONTROLLER_CONTRACT), m_calls, io=False,
                                                          parameters={"p_ref": P_REF})),
        ("BrakeController set 5 + doStep + get 7", call_cost(controller, "controller", ctrl_in, ctrl_out,
                                                             dict(CONTROLLER_CONTRACT), m_calls)),
        ("HydraulicBrake fmi2DoStep, constant u_v", call_cost(plant, "plant", plant_in, plant_out,
                                                              dict(PLANT_CONTRACT), m_calls, io=False,
                                                              parameters={"u_v": 8.0, "shaft_speed": SPEED})),
        ("HydraulicBrake set 2 + doStep + get 4, constant u_v",
         call_cost(plant, "plant", plant_in, plant_out, dict(PLANT_CONTRACT), m_calls,
                   signal=lambda t: np.full(t.shape, 8.0))),
        ("HydraulicBrake set 2 + doStep + get 4, u_v new every step",
         call_cost(plant, "plant", plant_in, plant_out, dict(PLANT_CONTRACT), m_calls,
                   signal=lambda t: 8.0 + 0.5 * np.sin(2 * np.pi * 5 * t))),
        ("HydraulicBrake same, dead_time = 0", call_cost(plant, "plant", plant_in, plant_out, dict(PLANT_CONTRACT),
                                                          m_calls, signal=lambda t: 8.0 + 0.5 * np.sin(2 * np.pi * 5 * t),
                                                          parameters={"dead_time": 0.0})),
        ("one ctypes call from Python (floor per FMI call)", ctypes_call_cost()),
    ]
    print(f"{'single FMU in the master, C step loop, per step':<58}{'us':>8}")
    for label, seconds in rows:
        print(f"{label:<58}{seconds * 1e6:>8.3f}")
    print("(each row includes the master's C loop around one slot; the bare figures above do not)")
    scratch.remove()
    return 0


if __name__ == "__main__":
    sys.exit(main())
