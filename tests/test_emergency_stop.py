"""Emergency stops after a grid loss, three FMUs in one loop: full, soft and smart braking.

The goals of issue 10 on the NREL 5-MW reference turbine are checks here; the lab rig's
figures are checked against the inertia split that explains them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smartbrake.scenarios import emergency

pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")


@pytest.fixture(scope="module")
def fmus(fmu_build):
    return {k: fmu_build(k) for k in ("Drivetrain", "HydraulicBrake", "BrakeController", "BrakeSupervisor")}


@pytest.fixture(scope="module")
def nrel(fmus):
    turbine = emergency.turbines()["nrel-5mw"]
    results = {kind: emergency.run(fmus, turbine, kind) for kind in emergency.STRATEGIES}
    return turbine, results, {kind: emergency.metrics(r, turbine) for kind, r in results.items()}


def test_three_fmus_exchange_speed_and_torque(nrel):
    turbine, results, _ = nrel
    r = results["full"]
    # Gauss-Seidel order brake, controller, plant, drivetrain: the drivetrain steps with the
    # plant's brake torque of the same step, and slipping, its friction is exactly that torque
    assert r["drivetrain.disc_speed"][0] == pytest.approx(97 * 12.1 * np.pi / 30)
    slipping = (r["time"] > turbine.grid_loss + 1.0) & (r["drivetrain.disc_speed"] > 1.0)
    assert np.count_nonzero(slipping) > 10000
    np.testing.assert_allclose(r["drivetrain.friction_torque"][slipping], r["plant.brake_torque"][slipping],
                               rtol=1e-12)
    # and the brake's w2 turns with the disc: its angle is the integral of the disc speed
    assert np.max(np.abs(r["plant.w2"])) == pytest.approx(0.15e6, rel=1e-3)


def test_full_brake_mean_shaft_torque_is_the_inertia_split(nrel):
    """While the disc slips, both inertias decelerate together: the shaft carries
    T_lss = (J_g N^2 T_aero + J_r N T_f) / (J_r + J_g N^2), which explains why the full
    NREL brake cannot reach twice the nominal torque: its 28.1 kN m is 0.65 of the nominal
    on the low-speed side, and the rotor's share of it is 0.88."""
    turbine, results, m = nrel
    r = results["full"]
    d = turbine.drivetrain
    j_r, j_hss, n = d["rotor_inertia"], d["hss_inertia"] * d["gear_ratio"] ** 2, d["gear_ratio"]
    t = r["time"]
    window = (t > turbine.grid_loss + 12.0) & (t < turbine.grid_loss + 16.0)
    expected = (j_hss * turbine.aero_torque(t) + j_r * n * r["drivetrain.friction_torque"]) / (j_r + j_hss)
    assert np.mean(r["drivetrain.lss_torque"][window]) == pytest.approx(np.mean(expected[window]), rel=1e-3)
    assert 28116.2 * n / turbine.nominal_torque == pytest.approx(0.652, abs=1e-3)
    assert 1.0 < m["full"].peak_lss_over_nominal < 1.3  # the grid loss's own swing, not twice the nominal


def test_smart_brake_meets_the_goals_on_the_reference_turbine(nrel):
    _, _, m = nrel
    smart, soft = m["smart"], m["soft"]
    assert smart.peak_lss_over_nominal <= 1.2
    assert smart.residual_over_nominal <= 0.25 * soft.residual_over_nominal
    assert smart.stopping_time <= 1.15 * soft.stopping_time
    # full and soft leave the shaft ringing at about the braking torque's share after the stop
    assert m["full"].residual_over_nominal > 0.4 and soft.residual_over_nominal > 0.4


def test_every_stop_ends_stuck_with_the_disc_energy_as_heat(nrel):
    turbine, results, m = nrel
    for kind, r in results.items():
        assert r["drivetrain.disc_speed"][-1] == 0.0, kind
        heat = turbine.drivetrain.get("disc_heat_capacity", 115000.0)
        rise = m[kind].peak_disc_temperature - 293.15
        # the lumped disc warms by its energy over its heat capacity (less the little it cooled)
        assert rise == pytest.approx(np.max(r["drivetrain.disc_energy"]) / heat, rel=0.05), kind
        assert m[kind].stop_angle > 0.0


def test_rig_full_brake_peak_is_the_motor_share_of_the_brake_torque(fmus):
    """The rig's shaft carries only the torque that decelerates the motor, J_m / (J_m + J_d)
    of the brake's: about a fifth of its 147 N m even with the step's overshoot."""
    turbine = emergency.turbines()["lab-rig"]
    r = emergency.run(fmus, turbine, "full")
    m = emergency.metrics(r, turbine)
    d = turbine.drivetrain
    share = d["rotor_inertia"] / (d["rotor_inertia"] + d["hss_inertia"])
    brake = turbine.torque_gain * turbine.p_max
    assert m.peak_lss_over_nominal * turbine.nominal_torque <= 2 * share * brake
    assert m.peak_lss_over_nominal * turbine.nominal_torque >= share * brake


def test_comparison_table_lists_every_run(nrel):
    turbine, _, m = nrel
    text = emergency.table({(turbine.name, k): v for k, v in m.items()})
    assert len(text.splitlines()) == 2 + 3 and "smart" in text and "peak LSS/nom" in text


def test_unknown_strategy_is_an_input_error():
    from smartbrake.errors import InputError

    with pytest.raises(InputError, match="unknown brake strategy 'gentle'"):
        emergency.strategy(emergency.turbines()["nrel-5mw"], "gentle")


def test_compare_verb_rejects_an_unknown_set_in_one_line(capsys):
    from smartbrake.cli import main

    assert main(["compare", "--set", "nrel-6mw"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "nrel-6mw" in err and "Traceback" not in err


def test_compare_writes_plot_table_and_passes_the_goals(nrel, fmus, tmp_path, monkeypatch):
    """The verb on the reference turbine: the same figures as the runs above, and exit 0."""
    from smartbrake.scenarios import compare

    _, _, m = nrel
    text, checks, plots = compare.compare(fmus, ["nrel-5mw"], tmp_path)
    assert [held for _, held in checks] == [True, True, True]
    assert (tmp_path / "comparison.txt").read_text().strip() == text
    assert f"{m['smart'].stopping_time:11.3f}" in text
    assert plots == [tmp_path / "comparison_nrel-5mw.png"] and plots[0].stat().st_size > 10000


@pytest.fixture(scope="module")
def rig_holds(fmus):
    return {(rpm, mode): emergency.rig_hold(fmus, rpm * math.pi / 30, mode) for rpm in (200, 400) for mode in (1, 2)}


@pytest.mark.parametrize("rpm", [200, 400])
def test_rig_shaft_carries_the_w2_torque_in_mode_1_as_the_paper_measured(rig_holds, rpm):
    """The servo holds the disc's speed, so the shaft carries the brake torque's oscillation,
    torque_gain times p_c's (w2, 0.15 MPa, the paper's +-20 N.m order)."""
    r = rig_holds[(rpm, 1)]
    rig = emergency.turbines()["lab-rig"]
    tail = r["time"] >= r["time"][-1] - 1.0
    brake = 0.5 * rig.torque_gain * (np.max(r["plant.p_c"][tail]) - np.min(r["plant.p_c"][tail]))
    shaft = emergency.shaft_oscillation(r)
    assert shaft == pytest.approx(brake, rel=0.1)
    assert 10.0 < shaft < 25.0
    speed = r["drivetrain.disc_speed"][tail] * 30 / math.pi
    assert np.all(np.abs(speed - rpm) < 0.02 * rpm)


@pytest.mark.parametrize("rpm", [200, 400])
def test_rig_smart_brake_with_mode_2_keeps_the_shaft_within_5_nm(rig_holds, rpm):
    assert emergency.shaft_oscillation(rig_holds[(rpm, 2)]) < 5.0
    assert emergency.shaft_oscillation(rig_holds[(rpm, 2)]) < 0.1 * emergency.shaft_oscillation(rig_holds[(rpm, 1)])
