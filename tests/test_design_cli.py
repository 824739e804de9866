"""Tests of ``smartbrake design`` (controller.cli.design_command, through the dispatcher for its errors)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smartbrake.controller.design import Design, design
from smartbrake.cli import main
from smartbrake.controller.cli import design_command
from smartbrake.errors import InputError


def test_writes_the_design_it_was_asked_for(tmp_path, capsys) -> None:
    out = tmp_path / "d.json"
    rc = design_command(["--k-pc", "45", "--ts", "0.002", "--design-speed", "200 rpm", "-o", str(out)])
    assert rc == 0
    got = Design.from_json(out)
    assert got.inputs.design_speed == pytest.approx(200 * 2 * math.pi / 60, rel=1e-15)
    expected = design(k_pc=45.0, Ts=0.002, design_speed=got.inputs.design_speed)
    assert got.inputs == expected.inputs
    np.testing.assert_array_equal(got.L_c, expected.L_c)
    printed = capsys.readouterr()
    assert printed.err == ""
    assert printed.out == (f"wrote {out}: K = [{expected.K[0]:.4g}, {expected.K[1]:.4g}] V/MPa, "
                           f"N_bar = {expected.N_bar:.4g} V/MPa, design speed 200 rpm, Ts = 2 ms\n")


def test_poles_are_complex_literals(tmp_path) -> None:
    out = tmp_path / "d.json"
    poles = ["0.9+0.1j", "0.9-0.1i", "(-0.5+0.2j)", "(-0.5-0.2j)", "0.3"]
    assert design_command(["--poles", *poles, "-o", str(out)]) == 0
    assert Design.from_json(out).inputs.estimator_poles == (0.9 + 0.1j, 0.9 - 0.1j, -0.5 + 0.2j, -0.5 - 0.2j, 0.3 + 0j)


@pytest.mark.parametrize(
    "args, option",
    [
        (["--k-pc", "-1"], "--k-pc"),
        (["--k-po", "abc"], "--k-po"),
        (["--k-dc", "0"], "--k-dc"),
        (["--ts", "nan"], "--ts"),
        (["--design-speed", "-5 rpm"], "--design-speed"),
        (["--k-dc", "3 V"], "--k-dc"),
        (["--poles", "0.5", "0.5", "0.5", "0.4", "0.3"], "--poles"),
        (["--poles", "1.5", "0.5", "0.6", "0.4", "0.3"], "--poles"),
        (["--poles", "0.5", "0.4"], "--poles"),
        (["--bogus", "1"], "--bogus"),
    ],
)
def test_bad_input_is_one_line_naming_the_option(tmp_path, capsys, args: list[str], option: str) -> None:
    out = tmp_path / "d.json"
    assert main(["design", *args, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("smartbrake design: ") and option in err, err
    assert not out.exists()
    with pytest.raises(InputError):
        design_command([*args, "-o", str(out)])


def test_missing_output_is_reported(capsys) -> None:
    assert main(["design"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("smartbrake design: ") and "-o" in err, err


def test_a_plant_and_its_gains_both_given_is_one_line(tmp_path, capsys) -> None:
    assert main(["design", "--plant", "rig-fit", "--k-dc", "0.35 MPa/V", "-o", str(tmp_path / "d.json")]) == 2
    assert capsys.readouterr().err == ("smartbrake design: --plant: give the plant's parameter set or --k-dc, "
                                       "not both\n")


def test_unwritable_output_is_reported(tmp_path, capsys) -> None:
    out = tmp_path / "no" / "such" / "d.json"
    assert main(["design", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == f"smartbrake design: {out}: No such file or directory\n", err


def test_help_exits_zero(capsys) -> None:
    with pytest.raises(SystemExit) as exited:
        design_command(["--help"])
    assert exited.value.code == 0
    assert "--design-speed" in capsys.readouterr().out
