"""Commands leave nothing in the temporary folder; what a killed process left is reaped.

Each command runs in a subprocess whose ``TMPDIR`` is a fresh folder of the test, which must
be empty afterwards: a passing run, a run that stops at a bad file (exit 2), a run that an
error ends after its FMUs were unpacked (exit 2), and a sweep on a local Dask cluster.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from smartbrake.errors import BuildError
from smartbrake.fmu_src import build, fmu_cache
from smartbrake.tempdirs import PREFIX, TempFolder, reap_stale

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


def _smartbrake(args: list[str], cwd: Path, tmp: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "TMPDIR": str(tmp), "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, "-m", "smartbrake", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=600, stdin=subprocess.DEVNULL)


@pytest.fixture
def fmu_dir(fmu_build, tmp_path: Path) -> Path:
    folder = tmp_path / "fmus"
    folder.mkdir()
    for model in ("HydraulicBrake", "BrakeController"):
        shutil.copy(fmu_build(model), folder / f"{model}.fmu")
    return folder


def _empty_after(tmp_path: Path, *commands: tuple[list[str], int]) -> list[str]:
    """Run each command with its exit code; the temporary folder is empty after each. Their stdouts."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    outputs = []
    for args, code in commands:
        proc = _smartbrake(args, tmp_path, tmp)
        assert proc.returncode == code, f"{args}: exit {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}"
        assert sorted(p.name for p in tmp.iterdir()) == [], args
        outputs.append(proc.stdout)
    return outputs


def test_run_leaves_nothing_behind_on_a_pass_a_bad_file_and_an_error(tmp_path: Path, fmu_dir: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\nduration = "1 s"\n[[checks]]\nname = "x"\nmetric = "nope"\n')
    aborted = tmp_path / "aborted.toml"  # the silent rig's abort, now not expected: an error
    aborted.write_text((SCENARIOS / "hil_fault_silent_safe_stop.toml").read_text()
                       .replace("expect_safe_stop = true", "expect_safe_stop = false"))
    common = ["--fmu-dir", str(fmu_dir), "--no-plots"]
    outputs = _empty_after(tmp_path,
                           (["run", str(SCENARIOS / "open_loop_step_9v.toml"), "-o", "out/pass", *common], 0),
                           (["run", str(bad), "-o", "out/bad", *common], 2),
                           (["run", str(aborted), "-o", "out/aborted", *common], 2))
    assert "error: run aborted" in outputs[2]  # ended by the error, after the FMUs were unpacked


def test_a_sweep_leaves_nothing_behind(tmp_path: Path, fmu_dir: Path) -> None:
    scenario = tmp_path / "sweep.toml"
    scenario.write_text((SCENARIOS / "sweep_plant_tolerance.toml").read_text().replace("samples = 200", "samples = 4"))
    _empty_after(tmp_path, (["sweep", str(scenario), "--workers", "1", "-o", "out/sweep", "--fmu-dir", str(fmu_dir)], 1))
    assert (tmp_path / "out" / "sweep" / "results.parquet").is_file()


def test_the_folders_of_a_killed_process_are_reaped_and_no_others(tmp_path: Path) -> None:
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    killed = subprocess.run([sys.executable, "-c", "import os, signal\nfrom smartbrake.tempdirs import TempFolder\n"
                             "f = TempFolder('test')\nprint(f.path, flush=True)\nos.kill(os.getpid(), signal.SIGKILL)"],
                            env=env, capture_output=True, text=True, timeout=120)
    assert killed.returncode == -signal.SIGKILL
    left = Path(killed.stdout.strip())
    assert left.is_dir() and left.parent == tmp_path and left.name.startswith(PREFIX)
    (left / "file").write_text("x")
    live = left.with_name(left.name.replace(f"-{left.name.split('-')[-2]}-", f"-{os.getppid()}-"))
    live.mkdir()  # a folder of a process that runs
    elsewhere = left.with_name(left.name.replace(left.name.split("-")[2], "otherhost", 1))
    elsewhere.mkdir()  # a folder of another host that shares the folder: its PID means nothing here
    unrelated = tmp_path / "smartbrake-notes"
    unrelated.mkdir()
    assert reap_stale(tmp_path) == [left]
    assert not left.exists() and live.is_dir() and elsewhere.is_dir() and unrelated.is_dir()


def test_a_folder_goes_with_its_owner_and_on_remove() -> None:
    folder = TempFolder("test")
    path = folder.path
    (path / "file").write_text("x")
    folder.remove()
    assert not path.exists()
    folder.remove()  # idempotent
    with TempFolder("test") as inside:
        assert inside.is_dir()
    assert not inside.exists()
    owned = TempFolder("test").path  # no reference kept: collected at once
    assert not owned.exists()
    with pytest.raises(ValueError, match="kind"):
        TempFolder("Bad-Kind")


def test_the_benchmarks_make_their_folders_as_the_package_does() -> None:
    """A benchmark's scratch folder is a TempFolder, so a benchmark killed by SIGKILL leaves a folder the next
    TempFolder reaps (tempfile's folders stay for ever). A temporary *file* (unlinked at once) is fine."""
    uses = {path.name for path in (ROOT / "benchmarks").glob("*.py")
            if any(call in path.read_text() for call in ("TemporaryDirectory(", "mkdtemp("))}
    assert not uses, sorted(uses)


def _killed_in(step: str, env: dict[str, str]) -> Path:
    """The folder a process left that SIGKILL ended at ``build.STEP`` (patched to print its folder and die)."""
    code = ("import os, signal\nfrom smartbrake.fmu_src import build, fmu_cache\n"
            "def killed(identifier, folder, *args, **kwargs):\n"
            "    print(folder, flush=True)\n    os.kill(os.getpid(), signal.SIGKILL)\n"
            f"build.{step} = killed\nfmu_cache.fmu(fmu_cache.PLANT, sanitize=True)\n")
    killed = subprocess.run([sys.executable, "-c", code], env={**os.environ, **env}, capture_output=True, text=True,
                            timeout=120)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    return Path(killed.stdout.strip())


def test_a_cache_build_killed_by_sigkill_leaves_a_folder_the_next_build_reaps(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """fmu_cache builds in a folder beside the entry and moves the FMU in (atomic); the folder was a
    tempfile dot-folder that a SIGKILL left in the cache for ever."""
    cache = tmp_path / "cache"
    left = _killed_in("build", {"SMARTBRAKE_CACHE": str(cache)})
    entry = left.parent
    assert left.is_dir() and entry.parent.parent == cache and left.name.startswith(PREFIX)

    def fake(identifier: str, out_dir: Path, sanitize: bool = False, **kwargs: object) -> build.Built:
        path = out_dir / f"{identifier}.fmu"
        path.write_bytes(b"an FMU")
        return build.Built(identifier, path, sanitize)

    monkeypatch.setenv("SMARTBRAKE_CACHE", str(cache))
    monkeypatch.setattr(build, "build", fake)
    assert fmu_cache.fmu(fmu_cache.PLANT, sanitize=True) == entry / "HydraulicBrake.fmu"
    assert sorted(p.name for p in entry.iterdir()) == ["HydraulicBrake.fmu"]  # reaped; the FMU moved in whole


def test_an_fmu_build_killed_by_sigkill_leaves_a_folder_the_next_build_reaps(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """build.build's sources and binaries folder was a tempfile folder that a SIGKILL left for ever."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    left = _killed_in("write_sources", {"TMPDIR": str(tmp), "SMARTBRAKE_CACHE": str(tmp_path / "cache")}).parent
    assert left.is_dir() and left.parent == tmp and left.name.startswith(PREFIX)

    def fails(*args: object, **kwargs: object) -> None:
        raise BuildError("no compiler")

    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    monkeypatch.setattr(build, "write_sources", fails)
    with pytest.raises(BuildError):
        build.build(fmu_cache.PLANT, tmp_path / "out")
    assert list(tmp.iterdir()) == []  # the dead build's folder reaped, the failed one's removed
