"""The FMU cache: keyed by the hash of the sources, built once, independent of the current directory."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import pytest
from fmpy import read_model_description

from smartbrake.errors import BuildError
from smartbrake.fmu_src import build, fmu_cache


@pytest.fixture
def sources(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[Path, Path]:
    """Copies of fmu_src/ and controller/ that the key is computed from."""
    copies = []
    for folder in fmu_cache.SOURCE_FOLDERS:
        copy = tmp_path / "src" / folder.name
        shutil.copytree(folder, copy, ignore=shutil.ignore_patterns("__pycache__"))
        copies.append(copy)
    monkeypatch.setattr(fmu_cache, "SOURCE_FOLDERS", tuple(copies))
    return copies[0], copies[1]


def test_the_key_follows_every_source_and_nothing_else(sources: tuple[Path, Path]) -> None:
    fmu_src, controller = sources
    key = fmu_cache.source_key()
    assert len(key) == 64 and fmu_cache.source_key() == key
    assert fmu_cache.source_key(sanitize=True) != key  # other flags, another build
    (fmu_src / "__pycache__").mkdir(exist_ok=True)
    (fmu_src / "__pycache__" / "build.cpython-311.pyc").write_bytes(b"junk")
    (fmu_src / "notes.txt").write_text("not a source")
    assert fmu_cache.source_key() == key
    layer = fmu_src / "fmi" / "fmi_layer.c"
    layer.write_text(layer.read_text() + "\n/* a change */\n")
    changed = fmu_cache.source_key()
    assert changed != key
    design = controller / "default_design.json"
    design.write_text(design.read_text() + " ")
    assert fmu_cache.source_key() not in (key, changed)


@pytest.fixture
def counted_builds(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """An empty cache and no shipped FMUs; the builds done, by model."""
    monkeypatch.setenv("SMARTBRAKE_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(fmu_cache, "PREBUILT", tmp_path / "no-prebuilt")
    builds: list[str] = []
    real = build.build

    def counting(identifier: str, out_dir: Path, sanitize: bool = False, **options: Any) -> build.Built:
        builds.append(identifier)
        return real(identifier, out_dir, sanitize, **options)

    monkeypatch.setattr(build, "build", counting)
    return builds


def test_an_fmu_is_built_once_into_the_cache_whatever_the_directory(
        counted_builds: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    path = fmu_cache.fmu(fmu_cache.PLANT)
    assert path == tmp_path / "cache" / "fmu" / fmu_cache.source_key()[:16] / "HydraulicBrake.fmu"
    assert read_model_description(str(path)).modelName == "HydraulicBrake"
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert fmu_cache.fmu(fmu_cache.PLANT) == path
    assert counted_builds == ["HydraulicBrake"]
    assert [p.name for p in path.parent.iterdir()] == ["HydraulicBrake.fmu"]  # no temporary left behind


def test_shipped_fmus_are_taken_only_for_their_own_sources(counted_builds: list[str], tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    shipped = tmp_path / "prebuilt"
    shipped.mkdir()
    (shipped / "HydraulicBrake.fmu").write_bytes(b"a shipped FMU")
    monkeypatch.setattr(fmu_cache, "PREBUILT", shipped)
    (shipped / "KEY").write_text(fmu_cache.source_key() + "\n")
    assert fmu_cache.fmu(fmu_cache.PLANT) == shipped / "HydraulicBrake.fmu"
    assert counted_builds == []
    (shipped / "KEY").write_text("0" * 64 + "\n")  # built from other sources: not taken
    path = fmu_cache.fmu(fmu_cache.PLANT)
    assert path.parent.parent == tmp_path / "cache" / "fmu"
    assert counted_builds == ["HydraulicBrake"]


def test_a_failed_build_names_the_fmu_it_was_building_and_leaves_nothing(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SMARTBRAKE_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(fmu_cache, "PREBUILT", tmp_path / "no-prebuilt")
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    with pytest.raises(BuildError) as info:
        fmu_cache.fmu(fmu_cache.PLANT)
    folder = tmp_path / "cache" / "fmu" / fmu_cache.source_key()[:16]
    message = str(info.value)
    assert message.startswith(f"{folder / 'HydraulicBrake.fmu'}: cannot build it from ") and "not found" in message
    assert list(folder.iterdir()) == []  # no FMU, no temporary
