"""``design --plant``'s speed-ups give the same design and the same prediction as the paths before them.

Truths: for the design's one BLAS thread (:mod:`smartbrake.controller.blas`), the same functions run
with OpenBLAS's own number of threads (two here, set so) give the same numbers bit for bit, and the
limit is in force inside them and gone after; for the prediction's inline lock-step emulator
(``transport = "inline"``), the emulator on its own thread (``"virtual"``) gives the same run, sample
for sample, the same health counts and the same end (with sensor noise, a delay fault that holds
frames, and a ``die`` fault), and the same prediction; the EmulatorPeriodEnd frames the codec keeps
are the ones cantools encodes.
"""

from __future__ import annotations

from collections.abc import Callable
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from threadpoolctl import ThreadpoolController

from smartbrake.controller import blas, cancellation, design as design_module
from smartbrake.controller.cancellation import design_mode2
from smartbrake.controller.design import load_default_design
from smartbrake.controller.loop_margin import robust_tuning
from smartbrake.controller.plant_file import design_keywords, loop_plant, plant_parameters
from smartbrake.errors import InputError, RunAborted
from smartbrake.hil.codec import read_e2e_config
from smartbrake.hil.e2e import E2EProtector
from smartbrake.hil.emulator_control import PERIOD_END, PeriodEnd, PeriodEndCodec, load_database
from smartbrake.hil.faults import FaultKind, FaultSpec
from smartbrake.hil.session import RigOptions, open_rig
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot
from smartbrake.scenarios import predict as prediction

STEP = 1e-3
SIGNALS = {
    "p_ref": lambda t: np.where(t >= 0.02, 0.7e6, 0.0),
    "shaft_speed": lambda t: np.full_like(t, 41.89),  # 400 rpm
    "u_v_open_loop": lambda t: np.full_like(t, 7.0),
}


def _blas_threads() -> list[int]:
    return [int(lib["num_threads"]) for lib in ThreadpoolController().info() if lib["user_api"] == "blas"]


def test_the_design_runs_with_one_blas_thread_and_gives_the_same_numbers(monkeypatch: pytest.MonkeyPatch) -> None:
    plant = plant_parameters("rig-fit")
    tuned = robust_tuning(design_module.design(**design_keywords(plant)).inputs, plant).design
    seen: list[list[int]] = []
    inner: Callable[..., Any] = cancellation.valve_plant_matrices

    def recording(*args: Any, **kwargs: Any) -> Any:
        seen.append(_blas_threads())
        return inner(*args, **kwargs)

    monkeypatch.setattr(cancellation, "valve_plant_matrices", recording)
    with ThreadpoolController().limit(limits=2, user_api="blas"):  # OpenBLAS's own number on this 2-core machine
        assert set(_blas_threads()) == {2}
        m2 = design_mode2(tuned, loop_plant=loop_plant(plant))
        assert seen and all(threads and set(threads) == {1} for threads in seen)  # in force inside
        assert set(_blas_threads()) == {2}  # and gone after
        seen.clear()
        monkeypatch.setattr(blas, "BLAS_THREADS", None)  # the path before: no limit anywhere
        m2_before = design_mode2(tuned, loop_plant=loop_plant(plant))
        assert seen and all(set(threads) == {2} for threads in seen)
    assert m2.parameters() == m2_before.parameters()  # every schedule array, float for float
    assert m2.parameters() != design_mode2(load_default_design()).parameters()  # the comparison can tell


def _rig_run(fmus: tuple[Path, Path], transport: str, faults: tuple[FaultSpec, ...]) -> dict[str, Any]:
    plant, controller = fmus
    opts = RigOptions(transport=transport, lockstep=True, plant_fmu=plant, noise_seed=2, faults=faults,
                      plant_parameters={"w2_amplitude": 0.15e6})
    aborted = None
    with open_rig(opts, STEP) as rig:
        emulator = rig.emulator
        assert emulator is not None
        try:
            result = closed_loop(rig.slot, controller_fmu_slot(controller), STEP).run(
                0.25, SIGNALS, {"controller": {"mode": 2}})
        except RunAborted as exc:
            aborted, result = str(exc.__cause__), exc.result
        # the run's end sent the safe commands: the threaded emulator takes them when its thread runs
        deadline = time.monotonic() + 60.0
        while (emulator.counts.commands_valid + emulator.counts.commands_invalid < rig.slot.commands_sent
               and emulator.ended is None and time.monotonic() < deadline):
            time.sleep(0.001)
        health = {k: v for k, v in rig.health().items() if not k.startswith("round_trip")}  # wall clock
    return {"result": result, "aborted": aborted, "health": health, "ended": emulator.ended,
            "counts": emulator.counts, "trace": emulator.trace.arrays()}


@pytest.mark.parametrize("faults", [
    (),
    (FaultSpec(FaultKind.DELAY, 0.003, 0.1, 0.02, "RigFeedback"),),
    (FaultSpec(FaultKind.DIE, None, 0.1, 0.0, None),),
], ids=["noise", "delay", "die"])
def test_the_inline_emulator_runs_as_the_threaded_one(fmu_build: Callable[[str], Path],
                                                      faults: tuple[FaultSpec, ...]) -> None:
    fmus = fmu_build("HydraulicBrake"), fmu_build("BrakeController")
    inline, threaded = _rig_run(fmus, "inline", faults), _rig_run(fmus, "virtual", faults)
    for column in threaded["result"].columns:
        np.testing.assert_array_equal(inline["result"][column], threaded["result"][column], err_msg=column)
    for key in ("aborted", "health", "ended", "counts"):
        assert inline[key] == threaded[key], key
    for key, values in threaded["trace"].items():
        np.testing.assert_array_equal(inline["trace"][key], values, err_msg=key)
    assert (threaded["aborted"] is not None) == (faults[:1] != () and faults[0].kind == FaultKind.DIE)
    assert threaded["ended"] == ("died" if threaded["aborted"] else "stopped")
    # the runs are worth comparing: mode 2 tracks, the noise is in the samples
    p_c = threaded["result"]["plant.p_c"]
    assert p_c.max() > 0.3e6 and len(np.unique(np.diff(p_c[-50:]))) > 10


def test_an_inline_emulator_runs_in_lock_step_only(fmu_build: Callable[[str], Path]) -> None:
    with pytest.raises(InputError, match="lock-step only"):
        open_rig(RigOptions(transport="inline", lockstep=False, plant_fmu=fmu_build("HydraulicBrake")), STEP)


def test_the_prediction_on_the_inline_emulator_is_the_one_on_its_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    # the runs of the shipped path (the emulator inline) against the path before (the emulator's own
    # thread): the same residuals, the same fall-backs
    monkeypatch.setattr(prediction, "DURATION", 0.3)
    monkeypatch.setattr(prediction, "WINDOW", 0.15)
    monkeypatch.setattr(prediction, "SPEEDS_RPM", (400.0,))
    plant = "rig-fit"
    d = robust_tuning(design_module.design(**design_keywords(plant_parameters(plant))).inputs,
                      plant_parameters(plant)).design
    chosen = prediction.candidates(None)
    shipped = prediction.predict(plant, d, chosen, seeds=[1, 2])
    monkeypatch.setattr(prediction, "TRANSPORT", "virtual")
    before = prediction.predict(plant, d, chosen, seeds=[1, 2])
    assert shipped == before
    assert len(shipped.residuals) == 2 * (1 + len(chosen)) and len(set(shipped.residuals.values())) > 3


def test_the_period_end_markers_kept_are_the_ones_cantools_encodes() -> None:
    # each of the 512 payloads twice (made, then kept) against cantools' own encoding and E2E, and decoded back
    message = load_database().get_message_by_name(PERIOD_END)
    codec, protector = PeriodEndCodec(), E2EProtector(read_e2e_config(message, 0.0, load_database()))
    for _ in range(2):
        for dead in (False, True):
            for sequence in range(256):
                frame = codec.encode(sequence, dead)
                truth = bytearray(message.encode({"Crc": 0, "AliveCounter": 0, "Dead": int(dead), "Sequence": sequence},
                                                 scaling=True, padding=False, strict=True))
                protector.protect(truth)
                assert bytes(frame.data) == bytes(truth), (sequence, dead)
                assert PeriodEndCodec().decode(frame) == codec.decode(frame) == PeriodEnd(sequence, dead)
