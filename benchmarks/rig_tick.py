"""Per-tick cost of the lock-step rig path (master's rig slot + inline rig emulator), against a baseline revision.

One tick is one ``RigSlot.do_step`` in lock-step through the built-in emulator inline in the same thread
(transport ``"inline"``, as ``smartbrake design --plant``'s prediction runs it): the master's frames
encoded and sent, the emulator's period (the plant FMU stepped, its frames encoded and sent), the answer
and the period's end received, decoded and judged. No controller FMU: the valve command and set point
follow a fixed pattern. Each path runs in a fresh subprocess, in turns, ``--runs`` times: *after* is this
tree, *before* the package as of ``--baseline`` (default 37e5b35, before the per-tick speed-up), laid out
from ``git archive`` as setup.py lays it out and put first on ``PYTHONPATH``; both step this build's
plant FMU. Printed: the median and the least CPU microseconds per tick of each path (process time over ``--ticks``
ticks after one warm-up run), the ratio before / after (measured in the same run, on the same machine
under the same load), and whether the CAN logs of the two paths (every frame's id, direction, flags and
data; heartbeats' wall-clock uptime left out) are the same.

    .venv/bin/python benchmarks/rig_tick.py [--ticks 3000] [--runs 3] [--baseline 37e5b35] [--top 25]

Then a cProfile of one more run of the after path: the top functions by own time, per tick.

Figures, not assertions: a loaded machine moves them, the ratio less so.

What is left per tick is spread thin (the profile): about 270 Python calls, none above ~6 % of the time,
across the E2E protection and check of each frame, the message dataclasses, the codec's classification,
the virtual bus's copy of each frame, the emulator's period (fault schedule, watchdog, noise) and the slot's
judging of the link (data age, loop delay, counts). cantools is no longer called per tick (the layouts
and the CRC table were already compiled before this speed-up); the EmulatorPeriodEnd payloads are now made
by cantools once per process rather than once per run (256 encodes and decodes). Not done, for small
gains on code a real brake runs behind: building ``can.Message`` objects through their slots instead of
their constructor (python-can's internals), drawing the sensor noise in blocks.
"""

from __future__ import annotations

import hashlib
import os
import pstats
import re
import shutil
import statistics
import subprocess
import sys
import tarfile
from pathlib import Path

import smartbrake.master as master
from smartbrake.arguments import Parser, WholeNumber
from smartbrake.errors import InputError
from smartbrake.fmu_src import fmu_cache
from smartbrake.tempdirs import TempFolder

ROOT = Path(__file__).resolve().parents[1]
BASELINE = "37e5b35"
PATHS = ("before", "after")
#: The package's subpackages, each from the repository folder of its name (setup.py's ``FOLDERS``).
SUBPACKAGES = ("fmu_src", "controller", "master", "hil", "scenarios")

#: The subprocess: argv = plant FMU, ticks, CAN log. Prints where the package is, the CPU us per tick and the
#: digest of the CAN log.
CHILD = """
import cProfile, hashlib, sys, time
from pathlib import Path
import smartbrake.hil.layout
from smartbrake.hil.canlog import read_log
from smartbrake.hil.session import RigOptions, open_rig
plant, ticks, log, profile = Path(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3]), sys.argv[4]
STEP = 1_000_000
def run(can_log):
    options = RigOptions(transport="inline", lockstep=True, noise_seed=3, plant_fmu=plant, can_log=can_log)
    with open_rig(options, STEP / 1e9) as rig:
        slot = rig.slot
        slot.start(0, STEP, {})
        started = time.process_time()
        profiler = cProfile.Profile() if profile and can_log is None else None
        if profiler is not None:
            profiler.enable()
        for k in range(ticks):
            slot.set_inputs((4.0 + 0.0137 * (k % 97), 10.0 + 0.05 * (k % 31)))
            slot.do_step(k * STEP, STEP)
        if profiler is not None:
            profiler.disable()
            profiler.dump_stats(profile)
        cpu = time.process_time() - started
        slot.stop()
    return cpu
run(None)
cpu = run(None)  # profiled if asked: then its time is cProfile's
run(log)
digest = hashlib.sha256()
for m in read_log(log):
    data = bytes(m.data[1:2]) if m.arbitration_id in (0x710, 0x720) else bytes(m.data)  # heartbeats: no uptime
    digest.update(repr((m.arbitration_id, m.is_rx, m.is_error_frame, m.dlc, data)).encode())
print(smartbrake.hil.layout.__file__, cpu / ticks * 1e6, digest.hexdigest())
"""


def export(revision: str, folder: Path) -> Path:
    """The package as of ``revision`` under ``folder`` (the folder to put on PYTHONPATH), with this build's
    compiled extension modules."""
    tree = folder / "tree"
    tree.mkdir(parents=True)
    archive = folder / "baseline.tar"
    subprocess.run(["git", "-C", str(ROOT), "archive", "-o", str(archive), revision], check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(tree, filter="data")
    package = folder / "smartbrake"
    shutil.copytree(tree / "smartbrake", package)
    for sub in SUBPACKAGES:
        (package / sub).symlink_to(tree / sub, target_is_directory=True)
    for module in Path(master.__file__).parent.glob("*.so"):  # the master's C step loop
        shutil.copy(module, tree / "master" / module.name)
    return folder


def run(path: str, plant: Path, ticks: int, log: Path, baseline: Path, profile: Path | None = None) -> tuple[float, str]:
    """One run of ``path``: CPU us per tick and the digest of its CAN log (``profile``: a cProfile of its ticks)."""
    env = dict(os.environ)
    if path == "before":
        env["PYTHONPATH"] = os.pathsep.join([str(baseline), *filter(None, [env.get("PYTHONPATH")])])
    proc = subprocess.run([sys.executable, "-c", CHILD, str(plant), str(ticks), str(log), str(profile or "")],
                          capture_output=True, text=True, env=env, cwd=log.parent)
    if proc.returncode != 0:
        raise SystemExit(f"the {path} path exited {proc.returncode}:\n{proc.stdout}{proc.stderr}")
    where, us, digest = proc.stdout.split()[-3:]
    if (path == "before") != where.startswith(str(baseline)):
        raise SystemExit(f"the {path} path ran the package in {where}")
    return float(us), digest


def top_entries(profile: Path, top: int, ticks: int) -> str:
    """The profile's top functions by own time: calls, own and cumulative microseconds per tick, share."""
    stats = pstats.Stats(str(profile))
    entries = stats.stats  # type: ignore[attr-defined]  # pstats keeps its table in an undocumented dict
    total = sum(own for _, _, own, _, _ in entries.values()) or 1.0
    rows = sorted(entries.items(), key=lambda item: -item[1][2])[:top]
    lines = [f"  {'calls/tick':>10} {'own us':>8} {'cum us':>8} {'share':>6}  function"]
    for (file, line, name), (_, calls, own, cumulative, _) in rows:
        where = re.sub(r".*/(smartbrake|site-packages|python3\.\d+)/", r"\1/", file)
        lines.append(f"  {calls / ticks:10.2f} {own / ticks * 1e6:8.2f} {cumulative / ticks * 1e6:8.2f} "
                     f"{own / total:6.1%}  {where}:{line}({name})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = Parser(prog="rig_tick.py", description=__doc__.splitlines()[0])
    p.add_argument("--ticks", type=WholeNumber("a count", 1), default=3000, help="ticks per run (default 3000)")
    p.add_argument("--runs", type=WholeNumber("a count", 1), default=3, help="runs of each path (default 3)")
    p.add_argument("--baseline", default=BASELINE, help=f"the revision of the before path (default {BASELINE})")
    p.add_argument("--top", type=WholeNumber("a count", 0), default=25,
                   help="entries of the after path's profile shown (default 25; 0: no profile)")
    try:
        a = p.parse_args(argv)
    except InputError as e:
        print(f"rig_tick.py: {e}", file=sys.stderr)
        return 2
    plant = fmu_cache.fmu(fmu_cache.PLANT)
    us: dict[str, list[float]] = {path: [] for path in PATHS}
    digests: set[str] = set()
    with TempFolder("rig_tick") as folder:
        baseline = export(a.baseline, folder / "baseline")
        for k in range(a.runs):
            for path in PATHS:
                tick, digest = run(path, plant, a.ticks, folder / f"{path}-{k}.blf", baseline)
                us[path].append(tick)
                digests.add(digest)
                print(f"  run {k + 1} {path:<6}: {tick:6.1f} us/tick", file=sys.stderr, flush=True)
        profiled = ""
        if a.top:
            profile = folder / "after.prof"
            run("after", plant, a.ticks, folder / "profiled.blf", baseline, profile)
            profiled = top_entries(profile, a.top, a.ticks)
    median = {path: statistics.median(us[path]) for path in PATHS}
    least = {path: min(us[path]) for path in PATHS}
    print(f"lock-step rig path (inline emulator, plant FMU, no controller): {a.ticks} ticks, "
          f"median of {a.runs} run(s) each, fresh processes")
    for path in PATHS:
        label = f"{path} ({a.baseline})" if path == "before" else f"{path} (this tree)"
        print(f"  {label:<22} {median[path]:7.1f} us CPU per tick (median), {least[path]:7.1f} (least)")
    print(f"  before / after: {median['before'] / median['after']:.2f} x (medians), "
          f"{least['before'] / least['after']:.2f} x (least: the run least disturbed by other load)")
    same = len(digests) == 1
    print(f"  CAN logs (ids, directions, flags, data) the same on both paths and every run: {'yes' if same else 'NO'}"
          f" (digest {hashlib.sha256(''.join(sorted(digests)).encode()).hexdigest()[:12]})")
    if profiled:
        print(f"\nwhere a tick's time goes on the after path (cProfile of one more run: its overhead inflates "
              f"every call, so the shares matter more than the microseconds):\n{profiled}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
