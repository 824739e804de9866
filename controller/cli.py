"""``smartbrake design``: compute a controller design and write its JSON file.

Usage::

    smartbrake design [--plant FIT.toml [--no-predict] [--mode2-candidate NAME:PARAM=VALUE,...]
                       | --k-pc K --k-po K --k-dc K --w2-order N] [--ts T]
                      [--design-speed W] [--poles Z Z Z Z Z] -o FILE

``--plant`` takes a plant parameter set (a file from ``smartbrake identify``, or a named
set such as ``rig-fit``): the paper's controller is designed for its k_pc, k_po, k_dc,
u_zero and w2 order, tuned (unless ``--poles`` is given) so that the loop with the set's dead
times and valve has the modulus margin of :mod:`~smartbrake.controller.loop_margin` (the
design file's ``inputs.tuning`` says which tuning and why), and the loop-aware mode-2
schedule for its valve and dead time (a scenario applies it with
``[controller] mode2_design = "FIT.toml"`` beside ``design = "FILE"``). The ``smartbrake design``
verb then predicts mode 2 on the plant and keeps the mode 2 to ship in the design file
(:mod:`smartbrake.scenarios.predict`, passed in as ``predict``: this layer cannot run scenarios);
``--no-predict`` skips that.

Values with a unit are read as in a scenario file: a bare number in SI (1/s, Pa/V, s,
rad/s) or a number with a unit (``--k-dc "0.35 MPa/V"``, ``--design-speed "200 rpm"``).

Poles are Python complex literals, e.g. ``0.8673+0.05554j``; write a pole with a
negative real part in parentheses, ``(-0.5+0.1j)``, so it is not taken for an option.
Bad input gives one line on stderr naming the option (``smartbrake design: --k-dc: ...``, as
every verb's), and exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from smartbrake.arguments import Parser, Quantity, finite
from smartbrake.errors import InputError
from smartbrake.fmu_src.plant_defaults import K_DC, K_PC, K_PO
from smartbrake.units import ANGULAR_SPEED, DURATION, PRESSURE_PER_VOLT, RATE, format_quantity

from .design import DEFAULT_ESTIMATOR_POLES, Design, design
from .loop_margin import robust_tuning
from .plant_file import design_keywords, loop_plant, plant_parameters
from .schedule_cache import mode2_schedule_for

PROG = "smartbrake design"

#: design() keyword -> command-line option, used to name the option in error messages.
_OPTION_OF = {
    "k_pc": "--k-pc",
    "k_po": "--k-po",
    "k_dc": "--k-dc",
    "Ts": "--ts",
    "design_speed": "--design-speed",
    "w2_order": "--w2-order",
    "estimator_poles": "--poles",
    "estimator pole": "--poles",
}


def _pole(text: str) -> complex:
    try:
        return complex(text.strip().replace("i", "j").replace(" ", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a complex number: {text!r}") from None


def _format_pole(z: complex) -> str:
    return f"{z.real:g}{z.imag:+g}j"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``smartbrake design`` (its ``error`` raises InputError).

    Returns
    -------
    argparse.ArgumentParser
    """
    p = Parser(prog=PROG, description="Compute the controller design and write its JSON design file.")
    rate, gain, time, speed = Quantity(RATE), Quantity(PRESSURE_PER_VOLT), Quantity(DURATION), Quantity(ANGULAR_SPEED, 0.0)
    p.add_argument("--plant", default=None, metavar="FIT.toml",
                   help="design for this plant parameter set (a smartbrake identify file or a named set) "
                        "instead of --k-pc, --k-po, --k-dc and --w2-order")
    p.add_argument("--k-pc", type=rate, default=None, metavar="K", help=rate.help("line/caliper constant", f"{K_PC:g} 1/s"))
    p.add_argument("--k-po", type=rate, default=None, metavar="K", help=rate.help("valve regulation constant", f"{K_PO:g} 1/s"))
    p.add_argument("--k-dc", type=gain, default=None, metavar="K", help=gain.help("valve gain", f"{K_DC * 1e-6:g} MPa/V"))
    p.add_argument("--ts", type=time, default=1e-3, metavar="T", help=time.help("sample time", "1 ms"))
    p.add_argument("--design-speed", type=speed, default=0.0, metavar="W",
                   help=speed.help("shaft speed of the w2 model, >= 0", "0, standstill"))
    p.add_argument("--w2-order", type=finite, default=None, metavar="N", help="w2 periods per revolution (default 1)")
    p.add_argument(
        "--poles",
        type=_pole,
        nargs=5,
        default=None,
        metavar="Z",
        help="5 estimator poles in the z-plane (default " + " ".join(_format_pole(z) for z in DEFAULT_ESTIMATOR_POLES) + ")",
    )
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="design file to write")
    p.add_argument("--no-predict", action="store_true",
                   help="with --plant: skip the prediction of mode 2 on the plant (the loop-aware mode 2 ships as it is)")
    p.add_argument("--mode2-candidate", action="append", default=None, metavar="NAME[:PARAM=VALUE,...]",
                   help="with --plant: a mode-2 candidate for the prediction, the loop-aware design with these "
                        "BrakeController parameters (repeatable; default: the model-based canceller, and the "
                        "adaptive feed-forward one, w2_afc = 2, where the FMU has w2_afc)")
    return p


def _option_for(message: str) -> str:
    for key, option in _OPTION_OF.items():
        if message.startswith(key + " ") or message.startswith(key + ":"):
            return option
    return ""


#: The prediction step of ``design --plant`` (:func:`smartbrake.scenarios.predict.choose_mode2`, a
#: layer above): (plant, the design, ``--mode2-candidate`` texts or None) -> the design with its
#: mode-2 choice.
Mode2Step = Callable[[str, Design, "list[str] | None"], Design]


def design_command(args: list[str], predict: Mode2Step | None = None) -> int:
    """Run ``smartbrake design`` with the arguments after the verb.

    Parameters
    ----------
    args : list of str
        Command-line arguments, e.g. ``["--design-speed", "200 rpm", "-o", "d.json"]``.
    predict : callable, optional
        With ``--plant`` (and no ``--no-predict``), what chooses the mode 2 the design ships
        (the ``smartbrake design`` verb passes :func:`smartbrake.scenarios.predict.choose_mode2`).

    Returns
    -------
    int
        0 on success.

    Raises
    ------
    InputError
        Bad input, naming the option (the dispatcher prints it in one line, exit code 2).
    """
    ns = build_parser().parse_args(args)
    plant_options = {"k_pc": ns.k_pc, "k_po": ns.k_po, "k_dc": ns.k_dc, "w2_order": ns.w2_order}
    given = [_OPTION_OF[k] for k, v in plant_options.items() if v is not None]
    if ns.plant is not None and given:
        raise InputError(f"--plant: give the plant's parameter set or {', '.join(given)}, not both")
    if ns.plant is None and (ns.no_predict or ns.mode2_candidate):
        raise InputError(f"{'--no-predict' if ns.no_predict else '--mode2-candidate'}: only with --plant")
    try:
        plant = plant_parameters(ns.plant) if ns.plant is not None else {}
        keywords = design_keywords(plant) if ns.plant is not None else {
            "k_pc": K_PC if ns.k_pc is None else ns.k_pc, "k_po": K_PO if ns.k_po is None else ns.k_po,
            # design() takes the paper's MPa/V
            "k_dc": (K_DC if ns.k_dc is None else ns.k_dc) * 1e-6, "w2_order": 1.0 if ns.w2_order is None else ns.w2_order}
        d = design(Ts=ns.ts, design_speed=ns.design_speed, estimator_poles=ns.poles, **keywords)
        tuning = robust_tuning(d.inputs, plant) if ns.plant is not None and ns.poles is None else None
        d = d if tuning is None else tuning.design
        # the schedule the prediction's mode-2 runs apply (mode2_design = the plant), made once for both
        mode2 = mode2_schedule_for(d, plant) if ns.plant is not None else None
    except InputError as exc:
        option = _option_for(str(exc))
        raise InputError(f"{option + ': ' if option else ''}{exc}") from None
    if mode2 is not None and predict is not None and not ns.no_predict:
        d = predict(ns.plant, d, ns.mode2_candidate)
    d.to_json(ns.output)  # an OSError names the path (the dispatcher)
    gains = ", ".join(f"{k:.4g}" for k in d.K)
    print(f"wrote {ns.output}: K = [{gains}] V/MPa, N_bar = {d.N_bar:.4g} V/MPa, "
          f"design speed {format_quantity(ns.design_speed, 'rad/s')}, Ts = {ns.ts * 1e3:g} ms")
    if mode2 is not None:
        inputs = d.inputs
        lp = loop_plant(plant)
        valve = f"valve omega {lp.valve.omega:.4g} rad/s, zeta {lp.valve.zeta:.3g}" if lp.valve else "first-order valve"
        print(f"  for the plant {ns.plant}: k_pc {inputs.k_pc:.4g} 1/s, k_po {inputs.k_po:.4g} 1/s, "
              f"k_dc {inputs.k_dc:.4g} MPa/V, u_zero {inputs.u_zero:.4g} V, w2 order {inputs.w2_order:.4g}")
        if inputs.tuning:
            print(f"  tuning: {inputs.tuning}")
        if tuning is not None and not tuning.holds:
            print(f"{PROG}: warning: --plant: no tuning gives the loop the modulus margin on this plant; "
                  "the design has the largest one (see its inputs.tuning)", file=sys.stderr)
        print(f"  mode 2: loop-aware for {valve}, dead time {lp.dead_time * 1e3:.3g} ms "
              f"({len(mode2.omega)} schedule points); a scenario applies it with "
              f'design = "{ns.output}" and mode2_design = "{ns.plant}"')
        if d.mode2 is not None:
            print("\n".join(d.mode2.table()))
        if d.mode2 is not None and d.mode2.as_mode_1:
            print(f"{PROG}: warning: --plant: {d.mode2.why()}", file=sys.stderr)
    return 0
