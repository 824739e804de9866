"""The wheel: built from this tree, installed into a fresh virtual environment, run from outside
the repository on a machine with no C compiler.

Lean on purpose: the fresh environment takes the dependencies from this one's site-packages
(added as a plain path, so that none of this environment's ``.pth`` files, and so none of its
smartbrake, is seen), and only the wheel is installed into it.
"""

from __future__ import annotations

import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.wheel


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """The built wheel, and what its build printed."""
    dist = tmp_path_factory.mktemp("dist")
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(dist), str(ROOT)],
                          capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (built,) = dist.glob("smartbrake-*.whl")
    return built, proc.stdout + proc.stderr


@pytest.fixture(scope="module")
def installed(wheel: tuple[Path, str], tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """The environment of a shell in the fresh venv: no compiler on PATH, an empty FMU cache."""
    root = tmp_path_factory.mktemp("fresh")
    env_dir = root / "venv"
    venv.create(env_dir, with_pip=False)
    python = env_dir / "bin" / "python"
    proc = subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--quiet",
                           str(wheel[0])], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    fresh_site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                capture_output=True, text=True, check=True).stdout.strip()
    (Path(fresh_site) / "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    home = root / "home"
    home.mkdir()
    return {"PATH": str(env_dir / "bin"), "HOME": str(home), "SMARTBRAKE_CACHE": str(root / "cache"),
            "CC": str(root / "no-such-compiler"), "LANG": "C.UTF-8", "MPLBACKEND": "Agg"}


def run(env: dict[str, str], cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(list(args), cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


def test_the_wheel_holds_the_compiled_loop_and_the_fmus_for_its_platform(wheel: tuple[Path, str]) -> None:
    built, log = wheel
    assert "-linux_x86_64.whl" in built.name or sys.platform != "linux"
    names = zipfile.ZipFile(built).namelist()
    assert any(n.startswith("smartbrake/master/_fast_loop.") and n.endswith((".so", ".pyd")) for n in names)
    for model in ("HydraulicBrake", "BrakeController"):
        assert f"smartbrake/fmu_src/prebuilt/{model}.fmu" in names
    assert "smartbrake/fmu_src/prebuilt/KEY" in names
    assert "smartbrake/scenarios/open_loop_step_9v.toml" in names
    assert "Warning" not in log and "warning" not in log, log  # no setuptools warnings


def test_a_shipped_scenario_runs_from_outside_the_repository_without_a_compiler(
        installed: dict[str, str], tmp_path: Path) -> None:
    env = installed
    assert run(env, tmp_path, "/bin/sh", "-c", "command -v cc gcc clang").returncode != 0  # no compiler on PATH
    version = run(env, tmp_path, "smartbrake", "--version")
    assert version.returncode == 0 and version.stdout.startswith("smartbrake "), version.stderr
    loop = run(env, tmp_path, "python", "-c", "from smartbrake.master import fast_loop; import smartbrake; "
               "print(fast_loop.library()._name); print(smartbrake.__file__)")
    assert loop.returncode == 0, loop.stderr
    library, package = loop.stdout.split()
    assert library.startswith(env["PATH"].removesuffix("bin")) and package.startswith(env["PATH"].removesuffix("bin"))
    assert loop.stderr == ""  # the installed loop matches its source: no fallback message

    copied = run(env, tmp_path, "smartbrake", "scenarios", "copy", "mine")
    assert copied.returncode == 0, copied.stderr
    proc = run(env, tmp_path, "smartbrake", "run", "mine/open_loop_step_9v.toml", "-o", "out", "--no-plots")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.startswith("PASS"), proc.stdout
    assert (tmp_path / "out" / "index.html").is_file()
    assert "building" not in proc.stderr  # the shipped FMUs were taken ...
    assert not list(Path(env["SMARTBRAKE_CACHE"]).rglob("*.fmu"))  # ... and nothing was built
    assert not any(p.name.startswith("fast_loop") for p in Path(env["HOME"]).rglob("*"))  # nor compiled
