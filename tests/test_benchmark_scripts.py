"""Every script in ``benchmarks/`` (a glob: a new one is covered) answers ``--help`` with exit code 0 and its
docstring's first line, and a bad option with exit code 2 and one line on stderr that names the script, no
traceback (:class:`smartbrake.arguments.Parser`). Run in this process through the script's ``main(argv)``; a
script without one runs as a subprocess. These catch a renamed import or a broken option, which otherwise
shows only when someone runs the script the docs point to."""

from __future__ import annotations

import importlib
import inspect
import os
import re
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from smartbrake.arguments import Parser, plain_text
from smartbrake.fmu_src.plant_defaults import K_DC, K_PC, K_PO

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
SCRIPTS = sorted(BENCHMARKS.glob("*.py"))
BAD = "--no-such-option"

sys.path.insert(0, str(BENCHMARKS))


def module(script: Path) -> ModuleType:
    """The script imported by its name, as the scripts import each other."""
    return importlib.import_module(script.stem)


def run(script: Path, argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of the script with ``argv``: its ``main(argv)`` in this process, else a
    subprocess."""
    main = getattr(module(script), "main", None)
    if main is None or not inspect.signature(main).parameters:
        env = {**os.environ, "COLUMNS": "10000"}
        proc = subprocess.run([sys.executable, str(script), *argv], capture_output=True, text=True, env=env,
                              cwd=BENCHMARKS.parent, timeout=120)
        return proc.returncode, proc.stdout, proc.stderr
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's --help
        code = exc.code if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    return int(code), out, err


def words(text: str) -> str:
    """``text`` with its whitespace as single blanks (a wrapped line read as one)."""
    return " ".join(text.split())


def test_every_script_is_found() -> None:
    names = {s.stem for s in SCRIPTS}
    assert {"w2_guard_timeline", "w2_mean", "rig_tick", "bench_master", "paper_figures"} <= names
    assert len(names) >= 25


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda s: s.stem)
def test_help_exits_0_with_the_first_docstring_line(script: Path, capsys: pytest.CaptureFixture[str],
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "10000")  # argparse wraps the description to the terminal's width
    doc = module(script).__doc__
    assert doc, f"{script.name}: no module docstring"
    code, out, err = run(script, ["--help"], capsys)
    assert code == 0, err
    assert words(plain_text(doc.strip().splitlines()[0]) or "") in words(out)
    assert f"usage: {script.name}" in out  # the prog a user types, also when run from pytest


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda s: s.stem)
def test_a_bad_option_exits_2_in_one_line_naming_the_script(script: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(script, [BAD], capsys)
    assert (code, out) == (2, ""), err
    assert err.count("\n") == 1 and err.startswith(f"{script.name}: "), err
    assert BAD in err or "required" in err  # a script with positionals asks for them first


def detrended_peak_to_peak(t: np.ndarray, y: np.ndarray) -> float:
    """max - min of ``y`` less its least-squares line over ``t`` (numpy's polyfit: a second way to the
    residual's peak to peak)."""
    line = np.polyval(np.polyfit(t - t[0], y, 1), t - t[0])
    return float(np.ptp(y - line))


TIMELINE_LINE = re.compile(r"^ *([0-9.]+)-([0-9.]+) s  p-p +([0-9.]+) / +([0-9.]+) kPa  guard ([0-9.]+)  fallback (\d+)  "
                           r"c .*  level +([0-9.]+) / mode 1's +([0-9.]+) kPa RMS$")


def test_guard_timeline_figures_from_the_runs_own_data(fmu_dir: Path, capsys: pytest.CaptureFixture[str],
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    # a short row (4.5 s, the change at 3 s) at w2 phase 0.3 rad: every line's p-p of mode 2 and mode 1, the
    # guard and the level, and the final ratio, again from the two runs the script made (numpy, not metrics)
    timeline = module(BENCHMARKS / "w2_guard_timeline.py")
    runs: dict[int, Any] = {}
    phases: list[float] = []
    simulate = timeline.simulate

    def recording(fmu_dir: Path, mode: int, params: dict[str, Any], **kw: Any) -> Any:
        phases.append(params["w2_phase"])
        runs[mode] = simulate(fmu_dir, mode, params, **kw)
        return runs[mode]

    monkeypatch.setattr(timeline, "simulate", recording)
    monkeypatch.setattr(timeline, "current_fmu_dir", lambda: fmu_dir)
    code, out, err = run(BENCHMARKS / "w2_guard_timeline.py", ["--duration", "4.5", "--step", "0.5", "--phase", "0.3"],
                         capsys)
    assert (code, err) == (0, "")
    print(out)
    assert phases == [0.3, 0.3] and sorted(runs) == [1, 2]
    lines = out.splitlines()
    rows = [TIMELINE_LINE.match(line) for line in lines[:-2]]
    assert len(rows) == 9 and all(rows)
    t1, t2 = runs[1]["time"], runs[2]["time"]
    assert t2[-1] == pytest.approx(4.5)
    for k, row in enumerate(rows):
        assert row is not None
        a, b = float(row[1]), float(row[2])
        assert (a, b) == pytest.approx((0.5 * k, 0.5 * k + 0.5))
        m1, m2 = (t1 >= a) & (t1 < b), (t2 >= a) & (t2 < b)
        i = int(np.nonzero(m2)[0][-1])
        assert float(row[3]) == pytest.approx(detrended_peak_to_peak(t2[m2], runs[2]["plant.p_c"][m2]) / 1e3, abs=0.051)
        assert float(row[4]) == pytest.approx(detrended_peak_to_peak(t1[m1], runs[1]["plant.p_c"][m1]) / 1e3, abs=0.051)
        assert float(row[5]) == pytest.approx(runs[2]["controller.w2_guard"][i], abs=0.0051)
        assert int(row[6]) == int(runs[2]["controller.w2_fallback"][i])
        assert float(row[7]) == pytest.approx(runs[2]["controller.w2_level"][i] / 1e3, abs=0.051)
    last1, last2 = t1 >= t1[-1] - 1.0 - 1e-9, t2 >= t2[-1] - 1.0 - 1e-9
    ratio = (detrended_peak_to_peak(t2[last2], runs[2]["plant.p_c"][last2])
             / detrended_peak_to_peak(t1[last1], runs[1]["plant.p_c"][last1]))
    assert lines[-1] == f"final (last 1 s) mode 2 / mode 1: {ratio:.3f}"
    pair = re.fullmatch(r"the last 1 1-s windows, p-p mode 2 / mode 1 \(kPa\): ([0-9.]+)/([0-9.]+)", lines[-2])
    assert pair is not None and float(pair[1]) / float(pair[2]) == pytest.approx(ratio, rel=2e-3)


MEAN_LINE = re.compile(r"^(\d\.\d)/(\d\.\d)/0\.7 +(\d+) rpm mode ([12]): mean p_c ([0-9.]+) MPa (held|LOW |HIGH) u_v mean +"
                       r"([0-9.]+) V, +([0-9.]+)- *([0-9.]+) V, at 10 V ([0-9.]+), w1_filtered +(-?[0-9.]+) V, u_ff mean +"
                       r"(-?[0-9.]+) V, half range +([0-9.]+) V$")


def test_w2_mean_figures_from_the_runs_own_data(fmu_dir: Path, capsys: pytest.CaptureFixture[str],
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    # the 16 runs (4 corners x 200/400 rpm x modes 1, 2; 6 s): each printed figure again from the run's
    # last 1 s with numpy, the verdict from the goal table's 2 % of 0.7 MPa, and mode 1's u_ff exactly 0
    mean = module(BENCHMARKS / "w2_mean.py")
    bench = mean.bench
    runs: list[tuple[dict[str, float], float, int, Any]] = []
    simulate = bench.simulate

    def recording(fmu_dir: Path, mode: int, plant: dict[str, float], **kw: Any) -> Any:
        assert kw["duration"] == 6.0 and (kw["controller"] is None) == (mode == 1)
        runs.append((plant, kw["rpm"], mode, simulate(fmu_dir, mode, plant, **kw)))
        return runs[-1][3]

    monkeypatch.setattr(bench, "simulate", recording)
    code, out, err = run(BENCHMARKS / "w2_mean.py", ["--fmu-dir", str(fmu_dir)], capsys)
    assert (code, err) == (0, "")
    print(out)
    lines = out.splitlines()
    assert len(lines) == len(runs) == 16
    for line, (plant, rpm, mode, result) in zip(lines, runs, strict=True):
        row = MEAN_LINE.match(line)
        assert row is not None, line
        s_pc, s_po = float(row[1]), float(row[2])
        assert plant == pytest.approx({"k_pc": K_PC * s_pc, "k_po": K_PO * s_po, "k_dc": K_DC * 0.7})
        assert (float(row[3]), int(row[4])) == (rpm, mode)
        t = result["time"]
        last = t >= t[-1] - 1.0 - 1e-9
        p_c, u_v, u_ff = (result[name][last] for name in ("plant.p_c", "controller.u_v", "controller.u_ff"))
        p = float(np.mean(p_c))
        assert float(row[5]) == pytest.approx(p / 1e6, abs=5.1e-5)
        assert row[6].strip() == ("held" if abs(p - 0.7e6) <= 0.02 * 0.7e6 else "LOW" if p < 0.7e6 else "HIGH")
        assert float(row[7]) == pytest.approx(np.mean(u_v), abs=5.1e-4)
        assert (float(row[8]), float(row[9])) == pytest.approx((u_v.min(), u_v.max()), abs=5.1e-3)
        assert float(row[10]) == pytest.approx(np.count_nonzero(u_v >= 10.0) / u_v.size, abs=5.1e-4)
        assert float(row[11]) == pytest.approx(np.mean(result["controller.w1_filtered"][last]), abs=5.1e-5)
        assert (float(row[12]), float(row[13])) == pytest.approx((np.mean(u_ff), (u_ff.max() - u_ff.min()) / 2),
                                                                 abs=5.1e-4)
        if mode == 1:
            assert not np.any(u_ff) and row[12] == "0.0000"
    # the k_dc x 0.7 corners of +-30 % (the docstring), at both speeds
    corners = sorted((K_PC * a, K_PO * b) for a in (0.7, 1.3) for b in (0.7, 1.3))
    assert sorted({(p["k_pc"], p["k_po"]) for p, *_ in runs}) == corners
    assert sorted({rpm for _, rpm, *_ in runs}) == [200.0, 400.0]


def test_rig_tick_ratio_and_frames_against_the_baseline(capsys: pytest.CaptureFixture[str]) -> None:
    # 20 ticks, one run of each path and a profile of 3 entries: the ratio printed is that of the medians
    # printed (never a timing), and the frames of this tree are the baseline revision's (the script's own
    # second implementation: the package as of 37e5b35)
    tick = module(BENCHMARKS / "rig_tick.py")
    known = subprocess.run(["git", "-C", str(BENCHMARKS.parent), "cat-file", "-e", f"{tick.BASELINE}^{{commit}}"],
                           capture_output=True)
    if known.returncode != 0:
        pytest.skip(f"no commit {tick.BASELINE} in this clone (a shallow one)")
    code, out, err = run(BENCHMARKS / "rig_tick.py", ["--ticks", "20", "--runs", "1", "--top", "3"], capsys)
    print(out)
    assert code == 0, err
    medians = {path: float(m[1]) for path, m in (
        (path, re.search(rf"^  {path} \(.*\) +([0-9.]+) us CPU per tick \(median\)", out, re.M)) for path in tick.PATHS)
        if m is not None}
    assert sorted(medians) == sorted(tick.PATHS) and all(v > 0 for v in medians.values())
    ratio = re.search(r"before / after: ([0-9.]+) x \(medians\)", out)
    assert ratio is not None
    assert float(ratio[1]) == pytest.approx(medians["before"] / medians["after"], abs=0.01 + 0.001 * float(ratio[1]))
    assert "the same on both paths and every run: yes" in out
    profile = out.split("where a tick's time goes on the after path")[1].splitlines()[2:]
    own = [float(line.split()[1]) for line in profile if line.strip()]
    assert len(own) == 3 and own == sorted(own, reverse=True)


ROOT = BENCHMARKS.parent
NAMES = "|".join(re.escape(s.stem) for s in SCRIPTS)
#: A command as the docs write one: the script, with or without the interpreter and its folder, then its arguments.
COMMAND = re.compile(rf"^\s*(?:\.venv/bin/)?(?:python3? )?(?:benchmarks/)?({NAMES})\.py((?:\s.*)?)$")
INLINE = re.compile(r"(?<!`)`(?!`)([^`]+)`(?!`)")


def documented_commands() -> list[tuple[str, str, list[str], bool]]:
    """(where, script, arguments, whole) of every run of a benchmark script that the docs and the scripts'
    docstrings show: a code line or span of its own, lines continued with a backslash joined; usage synopses
    (``[--steps N]``, ``A,B,...``) and a script's bare name left out. ``whole``: a command with the interpreter
    (its positional arguments all there), else a mention of the options (``w2_replay_windows.py --afc 3.95 5.05``)."""
    texts = [(str(p.relative_to(ROOT)), p.read_text(encoding="utf-8"), True)
             for p in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))] if "_build" not in p.parts]
    texts += [(s.name, module(s).__doc__ or "", False) for s in SCRIPTS]
    found = []
    for where, text, markdown in texts:
        text = re.sub(r"\\\n\s*", " ", text)
        candidates = [line.split("`")[0] for line in text.splitlines()]
        if markdown:
            candidates += [m[1].replace("\n", " ") for m in INLINE.finditer(text)]
        for line in candidates:
            m = COMMAND.match(line.split(" # ")[0])
            whole = "python" in line
            if m is None or not (whole or (markdown and m[2].strip())) or re.search(r"[\[\]<>|$]|\.\.\.|  +[a-z]", m[2]):
                continue
            found.append((where, m[1], shlex.split(m[2]), whole))
    return found


class _Parsed(Exception):
    pass


def test_every_documented_command_parses(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    # each through the script's own parser, stopped right after it (nothing runs): a renamed or dropped option
    # the docs still show fails here
    parse = Parser.parse_args

    whole = [True]

    def parsed(self: Parser, args: Any = None, namespace: Any = None) -> Any:
        for action in self._actions:  # a mention of options: its positionals may be left out
            if not action.option_strings and not whole[0]:
                action.required, action.nargs = False, "?" if action.nargs is None else action.nargs
        parse(self, args, namespace)
        raise _Parsed

    monkeypatch.setattr(Parser, "parse_args", parsed)
    commands = documented_commands()
    assert len({script for _, script, _, _ in commands}) >= 12
    bad = []
    for where, script, argv, whole[0] in commands:
        try:
            code, _, err = run(BENCHMARKS / f"{script}.py", argv, capsys)
        except _Parsed:
            continue
        bad.append(f"{where}: {script}.py {' '.join(argv)}: exit {code} {err.strip()}")
    assert not bad, "\n".join(bad)


def test_bench_drivetrain_stop_time_and_the_two_builds_agreeing(capsys: pytest.CaptureFixture[str]) -> None:
    # the default 30 s emergency stop, one run of each build: the disc stops where the rigid drivetrain does
    # (no aero or generator torque: J w0 = T_b (t - ramp / 2) at the high-speed shaft, the NREL 5-MW start
    # values of variables.toml; the shaft's torsion moves it by milliseconds), RK4 follows the exact step, and
    # the ratio printed is that of the two costs printed (never a timing)
    drive = module(BENCHMARKS / "bench_drivetrain.py")
    table = tomllib.loads((ROOT / "fmu_src" / "Drivetrain" / "variables.toml").read_text(encoding="utf-8"))
    start = {v["name"]: v.get("start") for v in table["variable"]}
    n = start["gear_ratio"]
    inertia = start["rotor_inertia"] / n**2 + start["hss_inertia"]
    rigid = drive.RAMP / 2 + inertia * n * start["rotor_speed_start"] / drive.BRAKE
    code, out, err = run(BENCHMARKS / "bench_drivetrain.py", ["--repeat", "1"], capsys)
    print(out)
    assert code == 0, err
    stop = re.search(r"the disc stops at ([0-9.]+) s \(exact\) and stays stuck", out)
    assert stop is not None and float(stop[1]) == pytest.approx(rigid, abs=0.02)  # 20.644 s, rigid 20.642 s
    exact, rk4, ratio = (float(re.search(rf"{label} +([0-9.]+)", out)[1])  # type: ignore[index]
                         for label in ("exact step", "RK4 with bisection", "RK4 / exact"))
    assert ratio == pytest.approx(rk4 / exact, abs=0.006 + 1e-3 * ratio)
    deviations = dict(re.findall(r"(\w+) ([0-9.]+e[-+][0-9]+)", out.split("relative to each output's largest value:")[1]))
    assert sorted(deviations) == sorted(drive.OUTPUTS) and all(float(d) < 1e-6 for d in deviations.values())
