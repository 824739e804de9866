"""Bad scenario files: each kind of mistake gives exactly one problem, at the right key and line."""

from __future__ import annotations

from pathlib import Path

import pytest

from smartbrake.errors import ScenarioError
from smartbrake.scenarios.load import load_scenario, validate
from smartbrake.scenarios.locate import KeyLocator

# A valid closed-loop scenario; each case below changes it in one place. The line
# numbers in the cases are those of this text after the change.
BASE = """\
name = "base"
duration = "5 s"
communication_step = "1 ms"

[plant]
kind = "fmu"

[controller]
mode = 1

[inputs.p_ref]
kind = "steps"
steps = [
  [1, "0.2 MPa"],
  [2, "0.4 MPa"],
]

[inputs.shaft_speed]
kind = "constant"
value = "400 rpm"

[[checks]]
metric = "rms_error"
t_start = 1
max = "20 kPa"
"""


def change(old: str, new: str) -> str:
    assert BASE.count(old) == 1, old
    return BASE.replace(old, new)


CASES = {
    # name: (text, key, line, words the message must contain)
    "toml syntax": (change('kind = "fmu"', 'kind = "fmu'), "", 6, "TOML syntax"),
    "unknown top-level key": (change('duration = "5 s"', 'duration = "5 s"\nduraton = 3'), "duraton", 3, "unknown key"),
    "unknown key in a profile": (change('value = "400 rpm"', 'value = "400 rpm"\nvalu = 1'), "inputs.shaft_speed.valu", 21, "unknown key"),
    "unknown plant parameter": (change('kind = "fmu"', 'kind = "fmu"\nparameters = { kpc = 40 }'), "plant.parameters.kpc", 7, "unknown key"),
    "missing duration": (change('duration = "5 s"\n', ""), "duration", 1, "missing"),
    "missing profile field": (change('value = "400 rpm"\n', ""), "inputs.shaft_speed.value", 18, "missing"),
    "missing profile kind": (change('kind = "constant"\n', ""), "inputs.shaft_speed.kind", 18, "missing"),
    "unknown profile kind": (change('kind = "constant"', 'kind = "const"'), "inputs.shaft_speed.kind", 19, "'const'"),
    "wrong type": (change("mode = 1", 'mode = "one"'), "controller.mode", 9, "must be"),
    "wrong mode": (change("mode = 1", "mode = 3"), "controller.mode", 9, "must be 0, 1 or 2"),
    "negative duration": (change('duration = "5 s"', 'duration = "-5 s"'), "duration", 2, "greater than 0"),
    "step not a multiple of Ts": (change('communication_step = "1 ms"', 'communication_step = "1.5 ms"'), "communication_step", 3, "whole multiple"),
    "step below Ts": (change('communication_step = "1 ms"', "communication_step = 0.0005"), "communication_step", 3, "whole multiple"),
    "step longer than the run": (change('communication_step = "1 ms"', 'communication_step = "6 s"'), "communication_step", 3, "longer than"),
    "wrong dimension": (change('[2, "0.4 MPa"]', '[2, "3 V"]'), "inputs.p_ref.steps[1][1]", 15, "not a pressure"),
    "unitless string": (change('[2, "0.4 MPa"]', '[2, "0.4"]'), "inputs.p_ref.steps[1][1]", 15, "no unit"),
    "unknown unit": (change('value = "400 rpm"', 'value = "400 rpn"'), "inputs.shaft_speed.value", 20, "cannot read"),
    "Hz as a shaft speed": (change('value = "400 rpm"', 'value = "6 Hz"'), "inputs.shaft_speed.value", 20, "name the angle"),
    "step times not increasing": (change("[2, ", "[0.5, "), "inputs.p_ref.steps", 13, "strictly increasing"),
    "pressure reference too high": (change('[2, "0.4 MPa"]', '[2, "1.2 MPa"]'), "inputs.p_ref.steps[1][1]", 15, "1.05"),
    "negative pressure reference": (change('[1, "0.2 MPa"]', '[1, "-0.2 MPa"]'), "inputs.p_ref.steps[0][1]", 14, "outside"),
    "check window after the end": (change("t_start = 1", "t_start = 1\nt_end = 6"), "checks[0].t_end", 25, "after the end"),
    "check window start after the end": (change("t_start = 1", "t_start = 7"), "checks[0].t_start", 24, "not before the end"),
    "check window reversed": (change("t_start = 1", "t_start = 1\nt_end = 0.5"), "checks[0].t_end", 25, "after t_start"),
    "check bound of the wrong unit": (change('max = "20 kPa"', 'max = "20 ms"'), "checks[0].max", 25, "not a pressure"),
    "check without a bound": (change('max = "20 kPa"\n', ""), "checks[0]", 22, "needs a bound"),
    "unknown metric": (change('metric = "rms_error"', 'metric = "rms"'), "checks[0].metric", 23, "unknown metric"),
    "unknown signal": (change('metric = "rms_error"', 'metric = "rms_error"\nsignal = "p_x"'), "checks[0].signal", 24, "unknown signal"),
    "option the metric does not use": (change("t_start = 1", "t_start = 1\norder = 2"), "checks[0].order", 25, "does not use"),
    "rig signal on an FMU run": (
        change('metric = "rms_error"', 'metric = "max_feedback_age"').replace('"20 kPa"', '"50 ms"'),
        "checks[0].metric", 23, "rig only",
    ),
    "rig signal named on an FMU run": (
        change('metric = "rms_error"', 'metric = "max_value"\nsignal = "rig.loop_delay"').replace('"20 kPa"', '"5 ms"'),
        "checks[0].signal", 24, "rig only",
    ),
    "u_v in closed loop": (BASE + '\n[inputs.u_v]\nkind = "constant"\nvalue = "8 V"\n', "inputs.u_v", 27, "open loop only"),
    "open loop without u_v": (change("mode = 1", "mode = 0").replace("[[checks]]", "[[checksX]]"), "checksX", 22, "unknown key"),
    "fault on an FMU plant": (
        BASE + '\n[[events]]\naction = "rig_fault"\nkind = "silent"\nat = 1\nduration = "10 ms"\n',
        "events[0].action", 28, "rig plant",
    ),
    "unknown fault kind": (
        BASE + '\n[[events]]\naction = "rig_fault"\nkind = "explode"\nat = 1\n', "events[0].kind", 29, "'explode'",
    ),
    "event after the end": (
        BASE + '\n[[events]]\naction = "set_parameter"\nat = "9 s"\ntarget = "plant"\nname = "k_pc"\nvalue = 30\n',
        "events[0].at", 29, "after the end",
    ),
    "event parameter unknown": (
        BASE + '\n[[events]]\naction = "set_parameter"\nat = 1\ntarget = "plant"\nname = "kpc"\nvalue = 30\n',
        "events[0].name", 31, "no parameter 'kpc'",
    ),
    "event value of the wrong unit": (
        BASE + '\n[[events]]\naction = "set_parameter"\nat = 1\ntarget = "plant"\nname = "dead_time"\nvalue = "20 V"\n',
        "events[0].value", 32, "not a time",
    ),
    "csv file missing": (
        change('kind = "steps"\nsteps = [\n  [1, "0.2 MPa"],\n  [2, "0.4 MPa"],\n]', 'kind = "csv"\npath = "nope.csv"'),
        "inputs.p_ref.path", 13, "not found",
    ),
    "design file missing": (change("mode = 1", 'mode = 1\ndesign = "nope.json"'), "controller.design", 10, "not found"),
    "unknown design input": (change("mode = 1", "mode = 1\ndesign = { k_pcc = 1 }"), "controller.design.k_pcc", 10, "unknown key"),
    "rig without bus or emulator": (change('kind = "fmu"', 'kind = "rig"'), "plant", 5, "emulator = true"),
    "unknown CAN interface": (
        change('kind = "fmu"', 'kind = "rig"\n[plant.bus]\ninterface = "sockcan"\nchannel = "can0"'),
        "plant.bus.interface", 8, "unknown python-can interface",
    ),
    "emulator noise without a noise seed": (
        change('kind = "fmu"', 'kind = "rig"\nemulator = true\n[plant.noise]\np_c = "1.5 kPa"'),
        "plant.noise", 8, "noise_seed",
    ),
    "emulator noise of the wrong unit": (
        change('kind = "fmu"', 'kind = "rig"\nemulator = true\nnoise_seed = 1\n[plant.noise]\np_o = "1.5 V"'),
        "plant.noise.p_o", 10, "not a pressure",
    ),
    "sweep over nothing": (BASE + '\n[sweep]\nmethod = "grid"\n', "sweep", 27, "no parameter"),
    "sweep without a seed": (
        BASE + '\n[sweep]\nmethod = "monte_carlo"\nsamples = 3\n[sweep.plant.k_pc]\ndistribution = "uniform"\nlow = 1\nhigh = 2\n',
        "sweep.seed", 27, "missing",
    ),
    "sweep value of the wrong unit": (
        BASE + '\n[sweep]\nmethod = "grid"\n[sweep.plant]\nw2_amplitude = ["0.1 MPa", "3 V"]\n',
        "sweep.plant.w2_amplitude[1]", 30, "not a pressure",
    ),
    "duplicate check names": (
        BASE.replace('metric = "rms_error"', 'name = "a"\nmetric = "rms_error"')
        + '\n[[checks]]\nname = "a"\nmetric = "max_abs_error"\nmax = "0.1 MPa"\n',
        "checks[1].name", 29, "used by checks[0]",
    ),
}


def test_the_base_scenario_is_valid(tmp_path: Path) -> None:
    path = tmp_path / "base.toml"
    path.write_text(BASE, encoding="utf-8")
    assert validate(path) == []


@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_one_bad_thing_gives_one_problem_at_its_key_and_line(tmp_path: Path, case: str) -> None:
    text, key, line, words = CASES[case]
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    problems = validate(path)
    assert len(problems) == 1, [str(problem) for problem in problems]
    (problem,) = problems
    assert (problem.key, problem.line) == (key, line), str(problem)
    assert words in problem.message
    assert str(problem).startswith(f"{path}:{line}: ")


def test_an_unknown_event_parameter_lists_each_array_once(tmp_path: Path) -> None:
    """The known names of a bad set_parameter event: an array once as NAME[...], not its 1300 elements
    (a one-line error of 40 kB)."""
    path = tmp_path / "bad.toml"
    path.write_text(BASE + '[[events]]\naction = "set_parameter"\nat = 1\ntarget = "controller"\n'
                    'name = "mode"\nvalue = 2\n', encoding="utf-8")
    (problem,) = validate(path)
    text = str(problem)
    assert "controller has no parameter 'mode'; known: design_speed, " in text and len(text) < 2000
    assert "sched_omega[...]" in text and "sched_omega[2]" not in text and text.count("Phi[...]") == 1


def test_every_problem_is_reported_not_only_the_first(tmp_path: Path) -> None:
    text = change('duration = "5 s"', 'duration = "5 V"').replace("mode = 1", "mode = 7").replace('"400 rpm"', '"1 Hz"')
    path = tmp_path / "many.toml"
    path.write_text(text, encoding="utf-8")
    problems = validate(path)
    assert [(problem.key, problem.line) for problem in problems] == [
        ("duration", 2),
        ("controller.mode", 9),
        ("inputs.shaft_speed.value", 20),
    ]


def test_load_scenario_raises_an_input_error_listing_every_problem(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(change("mode = 1", "mode = 7").replace('"400 rpm"', '"1 Hz"'), encoding="utf-8")
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    assert isinstance(caught.value, ValueError)  # an InputError, so a ValueError
    assert len(caught.value.problems) == 2
    assert str(caught.value).splitlines()[0].startswith(f"{path}:9: controller.mode:")


def test_an_unreadable_file_is_an_input_error(tmp_path: Path) -> None:
    from smartbrake.errors import InputError

    with pytest.raises(InputError, match="cannot read"):
        validate(tmp_path / "missing.toml")


def test_a_larger_valve_gain_allows_a_higher_reference(tmp_path: Path) -> None:
    text = change('kind = "fmu"', 'kind = "fmu"\nparameters = { k_dc = "0.5 MPa/V" }').replace('"0.4 MPa"', '"1.4 MPa"')
    path = tmp_path / "gain.toml"
    path.write_text(text, encoding="utf-8")
    assert validate(path) == []  # 0.5 MPa/V * (10 V - 7 V) = 1.5 MPa


def test_valve_voltage_outside_0_to_10_volt(tmp_path: Path) -> None:
    text = change("mode = 1", "mode = 0").replace(
        '[inputs.p_ref]\nkind = "steps"\nsteps = [\n  [1, "0.2 MPa"],\n  [2, "0.4 MPa"],\n]',
        '[inputs.u_v]\nkind = "sine"\noffset = "8 V"\namplitude = "2.5 V"\nfrequency = "1 Hz"',
    ).replace('metric = "rms_error"', 'metric = "max_value"')
    path = tmp_path / "uv.toml"
    path.write_text(text, encoding="utf-8")
    problems = validate(path)
    assert [(p.key, p.line) for p in problems] == [("inputs.u_v.amplitude", 14)]
    assert "outside [0, 10] V" in problems[0].message


def test_a_float_tolerant_communication_step_is_accepted(tmp_path: Path) -> None:
    path = tmp_path / "step.toml"
    path.write_text(change('communication_step = "1 ms"', "communication_step = 0.0030000000001"), encoding="utf-8")
    assert load_scenario(path).communication_step == 0.003


def test_the_locator_finds_multi_line_arrays_and_array_tables() -> None:
    locator = KeyLocator(BASE)
    assert locator.line_of(("inputs", "p_ref", "steps", 1, 0)) == 15
    assert locator.line_of(("checks", 0, "max")) == 25
    assert locator.line_of(("checks", 0, "missing")) == 22
    assert locator.line_of(("nowhere",)) == 1
