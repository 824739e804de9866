"""Every verb's options as argparse holds them (issue 12): each option has help, no help text
shows raw ``double backticks``, an option that carries a unit reads it as a scenario file does
(a :class:`~smartbrake.arguments.Quantity`: bare number SI, or with a unit) and its help names
the unit, and no option name carries a unit of its own (``--speed-rpm``: a bare number is SI)."""

from __future__ import annotations

import argparse
import importlib
import tomllib

import pytest

from smartbrake.arguments import Quantity, WholeNumber, finite
from smartbrake.cli import VERBS, main
from smartbrake.fmu_src.vartable import table_path

#: Options whose numbers carry no unit (the only floats allowed outside a Quantity).
DIMENSIONLESS = {("design", "--w2-order")}
UNIT_SUFFIXES = ("-rpm", "-ms", "-mpa", "-pa", "-bar", "-hz", "-v", "-s")


class _Parsed(Exception):
    def __init__(self, parser: argparse.ArgumentParser) -> None:
        self.parser = parser


def verb_parser(verb: str, monkeypatch: pytest.MonkeyPatch) -> argparse.ArgumentParser:
    """The parser a verb builds: its function is called and stopped where it parses."""
    def capture(self: argparse.ArgumentParser, *args: object, **kwargs: object) -> None:
        raise _Parsed(self)

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", capture)
    module, name, _ = VERBS[verb]
    with pytest.raises(_Parsed) as caught:
        getattr(importlib.import_module(module), name)([])
    return caught.value.parser


def parsers(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    """A parser and its sub-commands' parsers."""
    out = [parser]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):
                out += parsers(sub)
    return out


def options(verb: str, monkeypatch: pytest.MonkeyPatch) -> list[tuple[argparse.ArgumentParser, argparse.Action]]:
    return [(p, a) for p in parsers(verb_parser(verb, monkeypatch)) for a in p._actions
            if not isinstance(a, argparse._HelpAction | argparse._SubParsersAction)]


@pytest.mark.parametrize("verb", list(VERBS))
def test_every_option_has_help_without_backticks(verb: str, monkeypatch: pytest.MonkeyPatch) -> None:
    for parser in parsers(verb_parser(verb, monkeypatch)):
        assert "``" not in (parser.description or "") + (parser.epilog or ""), parser.prog
        assert "``" not in parser.format_help(), parser.prog
    for parser, action in options(verb, monkeypatch):
        name = "/".join(action.option_strings) or action.dest
        assert action.help and action.help != argparse.SUPPRESS, f"{parser.prog} {name} has no help"


@pytest.mark.parametrize("verb", list(VERBS))
def test_options_with_a_unit_read_it_as_a_file_does(verb: str, monkeypatch: pytest.MonkeyPatch) -> None:
    for parser, action in options(verb, monkeypatch):
        name = action.option_strings[-1] if action.option_strings else action.dest
        assert not name.lower().endswith(UNIT_SUFFIXES), f"{parser.prog} {name}: a unit in the name"
        if isinstance(action.type, Quantity):
            dimension = action.type.dimension
            assert dimension.symbol in (action.help or ""), f"{parser.prog} {name}: help names no unit"
            assert dimension.example in (action.help or ""), f"{parser.prog} {name}: help shows no example"
        elif action.type in (float, finite):
            assert (verb, name) in DIMENSIONLESS, f"{parser.prog} {name}: a number without its unit"


def test_quantities_convert_and_check_their_range() -> None:
    from smartbrake.units import ANGULAR_SPEED, DURATION, PRESSURE

    assert Quantity(PRESSURE)("7bar") == 7e5
    assert Quantity(PRESSURE)("5") == 5.0  # a bare number is SI
    assert Quantity(ANGULAR_SPEED)("60 rpm") == pytest.approx(6.283185307179586, rel=1e-15)
    with pytest.raises(argparse.ArgumentTypeError, match="must be > 0 s"):
        Quantity(DURATION, positive=True)("0 ms")
    with pytest.raises(argparse.ArgumentTypeError, match=r"out of range: pressure within \[0 Pa, 1 MPa\]"):
        Quantity(PRESSURE, 0.0, 1e6)("11 bar")
    with pytest.raises(argparse.ArgumentTypeError, match="is not a time"):
        Quantity(DURATION)("3 V")


def test_whole_numbers_check_their_range_and_name_what_they_hold() -> None:
    seed, port, rate = WholeNumber("a seed", 0), WholeNumber("a port", 0, 65535), WholeNumber("a bit rate", 1, unit="bit/s")
    assert seed("0") == 0 and port("65535") == 65535 and rate("500000") == 500_000
    for kind, text, message in [(seed, "seven", "'seven' is not a seed (a whole number >= 0)"),
                                (seed, "-1", "-1 is not a seed (must be >= 0)"),
                                (seed, "1.5", "'1.5' is not a seed"),
                                (port, "65536", "65536 is not a port (must be 0 to 65535)"),
                                (rate, "0", "0 is not a bit rate (must be >= 1 bit/s)")]:
        with pytest.raises(argparse.ArgumentTypeError) as info:
            kind(text)
        assert str(info.value).startswith(message), info.value


@pytest.mark.parametrize(("verb", "args", "message"), [
    # numpy refused a negative seed with a traceback, after the rig had started
    ("rig", ["--noise-seed", "-1"], "smartbrake rig: argument --noise-seed: -1 is not a seed (must be >= 0)"),
    ("rig", ["--fault-seed", "-3"], "smartbrake rig: argument --fault-seed: -3 is not a seed (must be >= 0)"),
    ("hil", ["--max-send-errors", "0"], "smartbrake hil: argument --max-send-errors: 0 is not a count (must be >= 1)"),
    # sweep's own check printed a line of another form; rig's priority reached sched_setscheduler
    ("sweep", ["x.toml", "--workers", "0"], "smartbrake sweep: argument --workers: 0 is not a number of workers (must be >= 1)"),
    ("sweep", ["x.toml", "--workers", "two"],
     "smartbrake sweep: argument --workers: 'two' is not a number of workers (a whole number >= 1)"),
    ("rig", ["--priority", "100"], "smartbrake rig: argument --priority: 100 is not a SCHED_FIFO priority (must be 1 to 99)"),
    ("simulate", ["--mode", "one"], "smartbrake simulate: argument --mode: 'one' is not a controller mode (a whole number)"),
    ("build", ["--fmi-version", "4"], "smartbrake build: argument --fmi-version: invalid choice: 4 (choose from 2, 3)"),
])
def test_a_bad_whole_number_option_is_one_line_and_exit_2(verb: str, args: list[str], message: str,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    assert main([verb, *args]) == 2
    assert capsys.readouterr().err.splitlines() == [message]


@pytest.mark.parametrize("verb", ["simulate", "export"])
def test_mode_lists_every_mode_of_the_controller(verb: str, monkeypatch: pytest.MonkeyPatch) -> None:
    table = tomllib.loads(table_path("BrakeController").read_text())
    mode = next(v for v in table["variable"] if v["name"] == "mode")
    action = next(a for _, a in options(verb, monkeypatch) if "--mode" in a.option_strings)
    assert sorted(action.choices or ()) == list(range(mode["min"], mode["max"] + 1))
    for number in range(mode["min"], mode["max"] + 1):
        assert f"{number} " in (action.help or "")


def test_rig_and_hil_share_the_fault_syntax_and_python_cans_bus_kwargs(monkeypatch: pytest.MonkeyPatch) -> None:
    def option(verb: str, flag: str) -> argparse.Action | None:
        return next((a for _, a in options(verb, monkeypatch) if flag in a.option_strings), None)

    rig, hil = option("rig", "--fault"), option("hil", "--fault")
    assert rig is not None and hil is not None and rig.help == hil.help and rig.metavar == hil.metavar
    assert option("hil", "--bus-kwargs") is not None and option("hil", "--bus-option") is None
