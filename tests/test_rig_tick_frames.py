"""The lock-step rig path's frames do not change when the path is made faster.

Truth: the CAN log (BLF, :mod:`smartbrake.hil.canlog`) of one fixed-seed lock-step run through the
inline emulator, recorded before the per-tick speed-up (commit 37e5b35): every frame the master sent
and received, in order, with its id, direction, error flag, DLC and data bytes (not its time: the
ValveCommand's log time is the monotonic clock's). The run has sensor noise, a varying valve command
and set point, and faults on what the rig sends (corrupted CRCs, a frozen alive counter, out-of-range
values, dropped frames), so the E2E, range and fault paths of both sides are in it; its health counts
are compared too. Recorded with the plant FMU of that commit: a change to the plant's physics (or to
what the rig sends) changes the frames and needs a new digest (run this file with ``-s`` and
``REPRINT=1``: it prints the new one).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from smartbrake.errors import SmartbrakeError
from smartbrake.hil.canlog import read_log
from smartbrake.hil.codec import Codec
from smartbrake.hil.faults import parse_fault
from smartbrake.hil.session import RigOptions, open_rig

STEPS = 400
STEP_NS = 1_000_000
FAULTS = ("crc:0.3@0.05+0.03/RigFeedback", "counter@0.12+0.004/RigFeedback", "range:0.5@0.2+0.01/RigFeedback",
          "drop:0.5@0.25+0.05/RigStatus", "range@0.31+0.01/RigStatus")
#: sha256 of the frames and the health counts of :func:`run_frames`, recorded at commit 37e5b35.
DIGEST = "2832f40c767950a774e55296f49446c1e512f3ed41cc234ca5fc4a89796f1cb5"
FRAMES = 1298


def run_frames(folder: Path) -> tuple[int, str]:
    """The number of frames in the CAN log of the fixed run, and the digest of them and the counts."""
    log = folder / "run.blf"
    options = RigOptions(transport="inline", lockstep=True, noise_seed=7, can_log=log,
                         faults=tuple(parse_fault(text) for text in FAULTS))
    ended = "completed"
    with open_rig(options, STEP_NS / 1e9) as rig:
        slot = rig.slot
        slot.start(0, STEP_NS, {})
        try:
            for k in range(STEPS):
                slot.set_inputs((4.0 + 0.0137 * (k % 97), 10.0 + 0.05 * (k % 31)))
                slot.do_step(k * STEP_NS, STEP_NS)
        except SmartbrakeError as exc:
            ended = f"{type(exc).__name__}: {exc}".split(" at t = ")[0]
        finally:
            slot.stop()
        health = {key: value for key, value in slot.health().items()
                  if not key.startswith(("round_trip", "loop_delay_p", "feedback_age_p"))}
    digest = hashlib.sha256()
    frames = read_log(log)
    codec = Codec()
    heartbeats = {codec.frame_id(name) for name in ("MasterHeartbeat", "RigHeartbeat")}
    for m in frames:
        # a heartbeat's uptime (and so its CRC) is wall-clock time: only its state and alive counter are fixed
        data = bytes(m.data[1:2]) if m.arbitration_id in heartbeats else bytes(m.data)
        digest.update(repr((m.arbitration_id, m.is_rx, m.is_error_frame, m.dlc, data)).encode())
    digest.update(repr((ended, sorted(health.items()))).encode())
    return len(frames), digest.hexdigest()


def test_lockstep_frames_as_recorded(tmp_path: Path) -> None:
    frames, digest = run_frames(tmp_path)
    if os.environ.get("REPRINT"):
        print(f"\nFRAMES = {frames}\nDIGEST = {digest!r}")
    assert (frames, digest) == (FRAMES, DIGEST)
