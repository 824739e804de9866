"""``smartbrake rig`` (the rig emulator behind a bus) and ``smartbrake hil`` (a HIL run).

``smartbrake rig`` serves the emulated rig as a socketcand endpoint on loopback (or on
any python-can bus with ``--interface``); it prints ``listening HOST:PORT`` once clients
may connect. Exit codes: 0 stopped, 3 died by fault injection, 2 bad input.

``smartbrake hil`` runs the controller FMU against a rig over CAN: by default the
built-in emulator as a ``smartbrake rig`` subprocess on a free loopback port, or a rig
on ``--interface/--channel/--bitrate`` (anything python-can's configuration allows).
It prints the timing and link health, and writes ``run.csv``, ``can.blf``,
``health.json`` and ``hil.png`` to ``-o DIR``.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from types import FrameType

import numpy as np

from smartbrake.arguments import Parser, Quantity, WholeNumber, number_or_text
from smartbrake.errors import InputError, RunAborted
from smartbrake.fmu_src import fmu_cache
from smartbrake.fmu_src.parameter_sets import NOISE_KEYS
from smartbrake.fmu_src.plant_defaults import U_ZERO, max_reference_pressure
from smartbrake.fmu_src.vartable import Table, load_table, table_path
from smartbrake.hil.bus import open_bus, resolve_config
from smartbrake.hil.emulator import RigEmulator
from smartbrake.hil.faults import FaultKind, parse_fault
from smartbrake.hil.hidden_plant import hidden_plant
from smartbrake.hil.messages import NodeState
from smartbrake.hil.stop_signals import interrupted, terminate_as_interrupt
from smartbrake.hil.plot import plot_run
from smartbrake.hil.realtime import OverrunPolicy
from smartbrake.hil.session import RIG_DIED_EXIT, RigOptions, open_rig
from smartbrake.hil.socketcand_server import DEFAULT_PORT, PORT, SocketcandServer
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot
from smartbrake.master.export import CONTROLLER, PLANT, parse_assignment, start_value
from smartbrake.master.slot import ParameterValue
from smartbrake.units import ANGULAR_SPEED, DURATION, PRESSURE, to_si

#: The fault syntax of ``rig --fault`` and ``hil --fault`` (both read by :func:`parse_fault`).
FAULT_HELP = ("a scheduled fault KIND[:VALUE][@TIME][+DURATION][/TARGET], times in s, e.g. drop:0.3@2.0+1.0 "
              "(kinds: " + ", ".join(kind.name.lower() for kind in FaultKind) + "; repeatable)")
#: ``--hidden-plant``: what it does, as ``[plant] hidden_plant`` in a scenario.
HIDDEN_PLANT_HELP = ("emulate a plant with hidden parameters drawn from SEED (a whole number >= 0), as a scenario's "
                     "[plant] hidden_plant = SEED: k_pc, k_po, k_dc within +-30 %% of the paper's, dead times 15-30 ms "
                     "rising and falling, a second-order valve (smartbrake.hil.hidden_plant); a rig to identify. "
                     "--set plant.NAME=VALUE overrides single values")
#: A time > 0 (a period, a duration, a bound), as a scenario file takes it.
TIME = Quantity(DURATION, positive=True)


@functools.cache
def _table(model: str) -> Table:
    return load_table(table_path(model), require_starts=False)


#: The model whose variable table types a slot's ``--set`` values.
SLOT_MODELS = {PLANT: fmu_cache.PLANT, CONTROLLER: fmu_cache.CONTROLLER}


def parse_start_value(text: str, slots: Sequence[str] = (PLANT, CONTROLLER)) -> tuple[str, str, ParameterValue]:
    """``--set SLOT.NAME=VALUE``, as simulate's and export's (:func:`parse_assignment`): the start
    value of variable ``NAME`` of slot ``SLOT`` (one of ``slots``): true/false, a number (the
    variable's SI unit), or a number with a unit (``plant.k_dc=0.35 MPa/V``), read as in a file,
    typed and range-checked by :func:`start_value` on the model's variable table (the source of its
    modelDescription), so a bad value is refused before any FMU is built or any rig or bus starts.

    Returns
    -------
    (slot, name, value)
    """
    slot, name, raw = parse_assignment(text)
    if slot not in slots:
        raise InputError(f"--set {text!r}: no slot {slot!r} here, use " + " or ".join(f"{s}.NAME=VALUE" for s in slots))
    model = SLOT_MODELS[slot]
    try:
        variable = _table(model).by_name(name)
    except KeyError:
        raise InputError(f"--set {text!r}: {model} has no variable {name!r}") from None
    try:
        return slot, name, start_value(variable, slot, name, raw, model)
    except InputError as exc:
        raise InputError(f"--set {text!r}: {exc}") from None


def start_values(texts: Sequence[str], slots: Sequence[str]) -> dict[str, dict[str, ParameterValue]]:
    """``--set`` options as start values by slot (every one of ``slots``, empty where none is set)."""
    out: dict[str, dict[str, ParameterValue]] = {slot: {} for slot in slots}
    for text in texts:
        slot, name, value = parse_start_value(text, slots)
        out[slot][name] = value
    return out


def _set_help(slots: str, example: str) -> str:
    return (f"a start value, SLOT.NAME=VALUE as simulate's and export's ({slots}): a number in the variable's "
            f"SI unit, or with a unit, e.g. {example}; repeatable")


def _bus_kwarg(text: str) -> tuple[str, object]:
    """``NAME=VALUE`` of a python-can bus option (``--bus-kwargs``): an int, a bool, or the text."""
    name, sep, raw = text.partition("=")
    if not sep or not name:
        raise InputError(f"--bus-kwargs {text!r}: expected NAME=VALUE")
    raw = raw.strip()
    if raw.lower() in ("true", "false"):
        return name.strip(), raw.lower() == "true"
    return name.strip(), int(raw) if raw.lstrip("-").isdigit() else raw


#: The signals whose sensor noise ``--noise`` sets (as a scenario's ``[plant.noise]``).
NOISE_SIGNALS = tuple(NOISE_KEYS)


def parse_noise(text: str) -> tuple[str, float]:
    """``SIGNAL=STD`` of ``--noise``: p_c or p_o, and a pressure >= 0 (Pa without a unit)."""
    name, sep, raw = (part.strip() for part in text.partition("="))
    if not sep or name not in NOISE_SIGNALS:
        raise InputError(f"--noise {text!r}: expected SIGNAL=STD with SIGNAL one of {', '.join(NOISE_SIGNALS)}")
    try:
        return name, Quantity(PRESSURE, low=0.0)(raw)
    except argparse.ArgumentTypeError as exc:
        raise InputError(f"--noise {text!r}: {exc}") from None


#: How often a dead rig looks whether its clients have left [s].
_DEAD_POLL = 0.02


class _Stop:
    """SIGTERM/SIGINT and a dead parent, as a flag the emulator polls."""

    def __init__(self, with_parent: bool) -> None:
        self.flag = False
        self.parent = os.getppid() if with_parent else None

    def handler(self, signum: int, frame: FrameType | None) -> None:
        self.flag = True

    def __call__(self) -> bool:
        return self.flag or (self.parent is not None and os.getppid() != self.parent)


#: The whole-number options' types.
BIT_RATE = WholeNumber("a bit rate", 1, unit="bit/s")
COUNT = WholeNumber("a count", 1)
SEED = WholeNumber("a seed", 0)
PRIORITY = WholeNumber("a SCHED_FIFO priority", 1, 99)


def _emulated_plant(args: argparse.Namespace, values: dict[str, dict[str, ParameterValue]]) -> dict[str, ParameterValue]:
    """The emulator's plant parameters: the hidden plant of ``--hidden-plant``, then the ``--set plant.NAME=VALUE``
    of ``values`` (:func:`start_values`)."""
    hidden: dict[str, ParameterValue] = dict(hidden_plant(args.hidden_plant)) if args.hidden_plant is not None else {}
    return {**hidden, **values[PLANT]}


def rig_main(argv: Sequence[str]) -> int:
    """``smartbrake rig``: run the rig emulator until stopped (SIGTERM, Ctrl-C) or killed by a ``die`` fault."""
    p = Parser(prog="smartbrake rig", description="The rig emulator: the plant FMU behind a CAN bus.")
    p.add_argument("--plant-fmu", type=Path, default=None, help="the plant FMU (default: from the FMU cache)")
    p.add_argument("--step", type=TIME, default=1e-3, help=TIME.help("period", "1 ms"))
    p.add_argument("--lockstep", action="store_true", help="one period per ValveCommand, no wall clock")
    p.add_argument("--answer", choices=("command", "schedule"), default="command",
                   help="real time: answer each ValveCommand as it arrives, or on the emulator's own period")
    p.add_argument("--watchdog", type=TIME, default=0.01, help=TIME.help("command watchdog", "10 ms"))
    p.add_argument("--noise-seed", type=SEED, default=None, help="add sensor noise from this seed (default: no noise)")
    p.add_argument("--noise", action="append", default=[], metavar="SIGNAL=STD",
                   help="that noise's standard deviation of p_c or p_o, e.g. p_c='1.5 kPa' (Pa without a unit; "
                   "default 2 kPa; repeatable)")
    p.add_argument("--set", action="append", default=[], metavar="plant.NAME=VALUE",
                   help=_set_help("the emulated plant's", "plant.k_dc='0.35 MPa/V'"))
    p.add_argument("--hidden-plant", type=SEED, default=None, metavar="SEED", help=HIDDEN_PLANT_HELP)
    p.add_argument("--fault", action="append", default=[], metavar="SPEC", help=FAULT_HELP)
    p.add_argument("--fault-seed", type=SEED, default=0, help="seed of the faults' random draws (default 0)")
    p.add_argument("--priority", type=PRIORITY, default=None,
                   help="SCHED_FIFO priority of the real-time loop, 1 to 99 (default: the normal scheduler)")
    p.add_argument("--lock-memory", action="store_true", help="mlockall for the real-time loop (where permitted)")
    p.add_argument("--host", default="127.0.0.1", help="socketcand listening address (default 127.0.0.1, loopback)")
    p.add_argument("--port", type=PORT, default=DEFAULT_PORT,
                   help=f"socketcand port (default {DEFAULT_PORT}; 0: a free one)")
    p.add_argument("--socketcand-channel", default="can0", help="channel name socketcand clients open (default can0)")
    p.add_argument("--interface", default=None, help="run on this python-can interface instead of serving socketcand")
    p.add_argument("--channel", default=None, help="python-can channel (with --interface)")
    p.add_argument("--bitrate", type=BIT_RATE, default=None, help="CAN bit rate in bit/s (> 0; with --interface)")
    p.add_argument("--exit-with-parent", action="store_true", help="exit when the parent process dies")
    args = p.parse_args(list(argv))
    faults = [parse_fault(f) for f in args.fault]  # bad input first, before the signal handlers
    params = _emulated_plant(args, start_values(args.set, (PLANT,)))
    noise = dict(parse_noise(text) for text in args.noise)
    stop = _Stop(args.exit_with_parent)
    signal.signal(signal.SIGTERM, stop.handler)
    signal.signal(signal.SIGINT, stop.handler)

    def emulator(bus: dict[str, object]) -> RigEmulator:
        return RigEmulator(args.plant_fmu or fmu_cache.fmu(fmu_cache.PLANT), bus, step=args.step, lockstep=args.lockstep, answer=args.answer,
                           plant_parameters=params,
                           noise_seed=args.noise_seed, noise=noise, watchdog=args.watchdog, faults=faults,
                           fault_seed=args.fault_seed, priority=args.priority, lock_memory=args.lock_memory,
                           should_stop=stop)

    if args.interface is not None:
        rig = emulator({k: v for k, v in (("interface", args.interface), ("channel", args.channel),
                                          ("bitrate", args.bitrate)) if v is not None})
        rig.open()
        print(f"running on {args.interface} {args.channel}", flush=True)
        ended = rig.run()
    else:
        channel = f"smartbrake-rig-{os.getpid()}"
        rig = emulator({"interface": "virtual", "channel": channel})
        rig.open()
        try:
            with open_bus("virtual", channel) as served, SocketcandServer(served, args.socketcand_channel,
                                                                          args.host, args.port) as server:
                print(f"listening {server.host}:{server.port}", flush=True)
                ended = rig.run()
                # a dead rig is a silent node: the bus stays (as a CAN bus does when a node dies), so
                # the master sees a rig that stopped answering, on this transport as on any other
                # (not a closed socket); it ends when its clients leave, or when it is stopped
                while ended == "died" and server.client_count > 0 and not stop():
                    time.sleep(_DEAD_POLL)
        finally:
            rig.stop()  # closes the plant and the bus where run() never started (safe twice)
    c = rig.counts
    print("counts " + json.dumps({"stalls": c.stalls, "watchdog_trips": c.watchdog_trips, "trips": c.trips,
                                  "steps": c.steps}), flush=True)
    if ended == "died":
        print("smartbrake rig: died (fault injection)", file=sys.stderr)
        return RIG_DIED_EXIT
    return 0


# ---------------------------------------------------------------------------------- hil
def staircase(t: np.ndarray) -> np.ndarray:
    """The default reference: 0.2, 0.4, 0.6, 0.4 MPa steps every 0.5 s from t = 0.25 s."""
    levels = np.array([0.0, 0.2e6, 0.4e6, 0.6e6, 0.4e6])
    index = np.clip(np.floor((t - 0.25) / 0.5) + 1, 0, len(levels) - 1).astype(int)
    return levels[index]


def load_profile(path: Path, plant: dict[str, ParameterValue]) -> tuple[np.ndarray, np.ndarray]:
    """``--profile``: a CSV of ``time, p_ref`` rows (an optional header line; ``#`` comments),
    each value as in a scenario file (a number in s or Pa, or with a unit), times increasing,
    p_ref within [0, :func:`~smartbrake.fmu_src.plant_defaults.max_reference_pressure`] for the
    plant parameters ``plant``, as a file's ``inputs.p_ref``.

    Returns
    -------
    (times in s, p_ref in Pa)
    """
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise InputError(f"{path}: {exc.strerror}") from None
    rows = [(n, line) for n, line in enumerate(lines, 1) if line.strip() and not line.lstrip().startswith("#")]
    values = []
    for i, (n, line) in enumerate(rows):
        if i == 0 and not any(c.isdigit() for c in line):
            continue  # header
        cells = [number_or_text(cell) for cell in line.split(",")]
        try:
            if len(cells) != 2:
                raise ValueError("expected two values, time and p_ref")
            values.append([to_si(cells[0], DURATION), to_si(cells[1], PRESSURE)])
        except ValueError as exc:
            raise InputError(f"{path}:{n}: {exc}") from None
    a = np.array(values)
    if len(a) < 1 or np.any(np.diff(a[:, 0]) <= 0):
        raise InputError(f"{path}: needs rows 'time, p_ref' with increasing times")
    p_max = max_reference_pressure(plant)
    outside = np.flatnonzero((a[:, 1] < 0) | (a[:, 1] > p_max * (1 + 1e-9)))
    if outside.size:
        raise InputError(f"{path}: p_ref {a[outside[0], 1] / 1e6:g} MPa at {a[outside[0], 0]:g} s is outside "
                         f"[0, {p_max / 1e6:g}] MPa")
    return a[:, 0], a[:, 1]


def hil_main(argv: Sequence[str]) -> int:
    """``smartbrake hil``: run the controller FMU against a rig over CAN and report timing and health."""
    p = Parser(prog="smartbrake hil", description="Run the controller FMU against a rig over CAN.")
    p.add_argument("-o", "--output", type=Path, default=Path("out/hil"),
                   help="folder for CSV, BLF, JSON and PNG (default out/hil)")
    p.add_argument("--controller-fmu", type=Path, default=None, help="the controller FMU (default: from the FMU cache)")
    p.add_argument("--set", action="append", default=[], metavar="SLOT.NAME=VALUE",
                   help=_set_help("plant: the built-in emulator's; controller", "plant.k_dc='0.35 MPa/V', "
                                  "controller.feedback_age_max='2.5 ms'"))
    p.add_argument("--duration", type=TIME, default=2.5, help=TIME.help("duration", "2.5 s"))
    p.add_argument("--step", type=TIME, default=1e-3, help=TIME.help("communication step", "1 ms"))
    p.add_argument("--profile", type=Path, default=None,
                   help="CSV of time, p_ref rows (a header line and # comments allowed), each a number in SI "
                   "(s, Pa) or with a unit as in a scenario file, e.g. 0.5 s, 0.4 MPa; p_ref within "
                   "[0, k_dc * (10 V - u_zero)] (default: a staircase of 0.2, 0.4, 0.6, 0.4 MPa)")
    speed = Quantity(ANGULAR_SPEED)
    p.add_argument("--shaft-speed", type=speed, default=0.0, help=speed.help("constant shaft speed", "0, standstill"))
    g = p.add_argument_group("rig bus (default: the built-in emulator over loopback socketcand)")
    g.add_argument("--interface", default=None, help="python-can interface of a real rig")
    g.add_argument("--channel", default=None, help="python-can channel of a real rig")
    g.add_argument("--bitrate", type=BIT_RATE, default=None, help="CAN bit rate in bit/s (> 0)")
    g.add_argument("--bus-kwargs", action="append", default=[], metavar="NAME=VALUE",
                   help="a further python-can bus option, as python-can's own --bus-kwargs (host=..., port=...; "
                   "repeatable)")
    g.add_argument("--context", default=None, help="section of the python-can configuration file")
    e = p.add_argument_group("built-in emulator")
    e.add_argument("--transport", choices=("socketcand", "virtual"), default="socketcand",
                   help="socketcand: a smartbrake rig subprocess on loopback TCP (default); virtual: in this process")
    e.add_argument("--lockstep", action="store_true", help="deterministic lock-step instead of real time")
    e.add_argument("--plant-fmu", type=Path, default=None, help="the plant FMU (default: from the FMU cache)")
    e.add_argument("--hidden-plant", type=SEED, default=None, metavar="SEED", help=HIDDEN_PLANT_HELP)
    e.add_argument("--noise-seed", type=SEED, default=None, help="add sensor noise from this seed (default: no noise)")
    e.add_argument("--watchdog", type=TIME, default=0.01, help=TIME.help("the emulator's command watchdog", "10 ms"))
    e.add_argument("--fault", action="append", default=[], metavar="SPEC", help=FAULT_HELP)
    r = p.add_argument_group("fail-safe bounds (abort into the safe state; defaults from the period and watchdog)")
    r.add_argument("--max-consecutive-overruns", type=COUNT, default=None,
                   help="overrun periods in a row (default: counted only)")
    r.add_argument("--max-feedback-age", type=TIME, default=None,
                   help=TIME.help("data age bound", "max(10 periods, watchdog)"))
    r.add_argument("--max-loop-delay", type=TIME, default=None, help=TIME.help("loop delay bound", "5 periods"))
    r.add_argument("--max-send-errors", type=COUNT, default=3, help="failed sends in a row (default 3; two failed ValveCommands in a row stop "
                   "the run anyway: the rig's E2E check would refuse the next, its alive counter a step of 3)")
    args = p.parse_args(list(argv))
    values = start_values(args.set, (PLANT, CONTROLLER))
    plant = _emulated_plant(args, values)

    bus = None
    if args.interface is not None or args.channel is not None or args.bus_kwargs or args.context is not None:
        options = dict(_bus_kwarg(t) for t in args.bus_kwargs)
        bus = {k: v for k, v in {"interface": args.interface, "channel": args.channel, "bitrate": args.bitrate,
                                 "context": args.context, **options}.items() if v is not None}
        resolve_config(**bus)
        real = "a real rig (--interface, --channel, --bus-kwargs, --context) has its own"
        if args.hidden_plant is not None:
            raise InputError(f"--hidden-plant: a plant of the built-in emulator; {real}")
        if values[PLANT]:
            raise InputError(f"--set plant.NAME=VALUE: a start value of the built-in emulator's plant; {real}")
    if args.controller_fmu is None:
        args.controller_fmu = fmu_cache.fmu(fmu_cache.CONTROLLER)
    elif not args.controller_fmu.is_file():
        raise InputError(f"{args.controller_fmu}: no such controller FMU")
    n = round(args.duration / args.step)
    if n < 1:
        raise InputError(f"duration {args.duration} s is shorter than one step")
    duration = n * args.step
    if args.profile is not None:
        t_p, v_p = load_profile(args.profile, plant)
        p_ref = lambda t: np.interp(t, t_p, v_p)  # noqa: E731
    else:
        p_ref = staircase
    speed = args.shaft_speed
    signals = {"p_ref": p_ref, "shaft_speed": lambda t: np.full_like(t, speed),
               "u_v_open_loop": lambda t: np.full_like(t, U_ZERO)}
    out: Path = args.output
    out.mkdir(parents=True, exist_ok=True)
    csv, blf = out / "run.csv", out / "can.blf"
    policy = OverrunPolicy(args.max_consecutive_overruns, args.max_feedback_age, args.max_loop_delay,
                           args.max_send_errors)
    opts = RigOptions(bus=bus, transport=args.transport, lockstep=args.lockstep, plant_fmu=args.plant_fmu,
                      plant_parameters=plant, noise_seed=args.noise_seed,
                      watchdog=args.watchdog, overrun_policy=policy, can_log=blf,
                      faults=[parse_fault(f) for f in args.fault])
    controller = controller_fmu_slot(args.controller_fmu, feedback_age=True)
    aborted: RunAborted | None = None
    t0 = time.monotonic()
    params = {CONTROLLER: values[CONTROLLER]}
    with terminate_as_interrupt():
        with open_rig(opts, args.step) as rig:
            print(f"rig: {rig.endpoint} ({'lock-step' if args.lockstep else 'real time'})", file=sys.stderr)
            rig_name = f"the rig at {rig.endpoint}"
            master = closed_loop(rig.slot, controller, args.step)
            try:
                result = master.run(duration, signals, params, (), pacer=rig.pacer, stream=csv)
            except RunAborted as exc:
                aborted, result = exc, exc.result
        health = rig.health()
    notes = list(rig.pacer.notes) if rig.pacer is not None else ["lock-step: no pacing"]
    lateness = np.asarray(rig.pacer.stats.lateness, dtype=float) * 1e-9 if rig.pacer is not None else np.zeros(0)
    health["wall_time"] = time.monotonic() - t0
    health["rows"] = len(result.data)
    verdict = "pass" if aborted is None else "interrupted" if interrupted(aborted) else "aborted"
    (out / "health.json").write_text(json.dumps({"verdict": verdict, "notes": notes, **health,
                                                 "rig": rig.slot.rig_health(), "rig_died": rig.rig_died(),
                                                 "aborted": str(aborted) if aborted else None}, indent=2) + "\n")
    png = plot_run(result, lateness, out / "hil.png", f"controller FMU against {rig_name}")
    print(_report(health, notes))
    print(f"wrote {csv}, {blf}, {out / 'health.json'}, {png}")
    if aborted is not None:
        if interrupted(aborted):
            print("smartbrake hil: interrupted; the rig was commanded to its safe state; outputs kept", file=sys.stderr)
            return 130
        raise aborted  # one line and exit 2: the rig was commanded to its safe state
    return 0


def _state_name(state: float | int) -> str:
    """A RigState by name (``RUNNING``), or the number where it is no known state."""
    try:
        return NodeState(int(state)).name
    except ValueError:
        return str(state)


def _report(h: dict[str, float | int], notes: list[str]) -> str:
    ms = lambda key: f"{h.get(key, float('nan')) * 1e3:7.3f}"  # noqa: E731
    lines = [
        f"real time   : {', '.join(notes)}",
        f"lateness    : p50 {ms('lateness_p50')} ms  p99 {ms('lateness_p99')} ms  max {ms('lateness_max')} ms"
        f"   overruns {h.get('overruns', 0)}  missed periods {h.get('missed_periods', 0)}",
        f"loop delay  : p50 {ms('loop_delay_p50')} ms  p99 {ms('loop_delay_p99')} ms  max {ms('loop_delay_max')} ms",
        *([f"round trip  : p50 {ms('round_trip_p50')} ms  p99 {ms('round_trip_p99')} ms  max {ms('round_trip_max')} ms"]
          if math.isfinite(h.get("round_trip_p50", math.nan)) else []),  # lock-step only: real time does not wait
        f"feedback age: p50 {ms('feedback_age_p50')} ms  p99 {ms('feedback_age_p99')} ms  max {ms('feedback_age_max')} ms",
        f"link        : crc {h['crc_errors']}  counter {h['counter_errors']}  repeated {h['repeated']}  "
        f"timeouts {h['timeouts']}  range {h['range_errors']}  lost {h['lost_frames']}  late {h['late_frames']}  "
        f"send errors {h['send_errors']}",
        f"rig         : state {_state_name(h['rig_state'])}  fault bits {h['rig_faults']}  commands sent {h['commands_sent']}",
    ]
    return "\n".join(lines)
