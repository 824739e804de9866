"""``python -m smartbrake.fmu_src.fit_rig``: bad input is one line and exit code 2, as every verb's (it was
argparse's usage block, or a traceback for a file that is not a plant FMU).

The FMU checks are the script's own: ``fmu_src`` is below the master's ``check_fmu``
(docs/architecture.md)."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from smartbrake.fmu_src import fit_rig, fmu_cache


@pytest.mark.parametrize(("args", "message"), [
    (["--nope"], "unrecognized arguments: --nope"),
    (["--plant-fmu"], "argument --plant-fmu: expected one argument"),
    (["--plant-fmu", "{tmp}/missing.fmu"], "{tmp}/missing.fmu: no such file"),
    (["--plant-fmu", "{tmp}/notes.fmu"], "{tmp}/notes.fmu: not an FMU (BadZipFile: File is not a zip file)"),
    (["--plant-fmu", "{tmp}/empty.fmu"], "{tmp}/empty.fmu: not an FMU (KeyError: \"There is no item named "
                                         "'modelDescription.xml' in the archive\")"),
    (["--plant-fmu", "{controller}"], "{controller}: not a plant FMU: its 'u_v' is output, not input"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                          args: list[str], message: str) -> None:
    (tmp_path / "notes.fmu").write_text("not a zip")
    zipfile.ZipFile(tmp_path / "empty.fmu", "w").close()
    names = {"tmp": tmp_path, "controller": fmu_cache.fmu(fmu_cache.CONTROLLER)}
    capsys.readouterr()  # the FMU cache's build line, if it built
    assert fit_rig.main([a.format(**names) for a in args]) == 2
    captured = capsys.readouterr()
    err = captured.err.splitlines()
    assert err == [f"fit_rig: {message.format(**names)}"], captured.err
    assert captured.out == ""
