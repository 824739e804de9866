"""The loop-aware mode-2 schedule of a mode-1 design for a plant, made once per process.

:func:`~smartbrake.controller.cancellation.design_mode2` of a design for a plant takes about a
second; ``smartbrake design --plant`` makes it for the identified plant, and the mode-2
prediction's runs that follow apply the same schedule (through
:func:`smartbrake.fmu_src.controller_defaults.mode2_schedule`), as do a sweep's runs that share one
design and plant. Both ask here, so it is made once: the last few (design, plant) pairs are kept,
keyed by their JSON texts.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import replace
from functools import lru_cache
from typing import Any

from .cancellation import Mode2Design, design_mode2
from .design import Design
from .plant_file import loop_plant


def design_json(design: Design) -> str:
    """A mode-1 design's file text without its mode-2 choice: what a schedule is made from."""
    return json.dumps(replace(design, mode2=None).to_dict(), sort_keys=True)


def mode2_schedule_for(base: Design, plant: Mapping[str, Any] | None) -> Mode2Design:
    """:func:`~smartbrake.controller.cancellation.design_mode2` of ``base`` for the HydraulicBrake
    parameter set ``plant`` (:func:`~smartbrake.controller.plant_file.loop_plant` of it; ``None``:
    the paper's plant), kept for the next call with the same design and values."""
    return _schedule_of(design_json(base), None if plant is None else json.dumps(dict(plant), sort_keys=True))


@lru_cache(maxsize=8)
def _schedule_of(design_text: str, plant_text: str | None) -> Mode2Design:
    base = Design.from_dict(json.loads(design_text))
    if plant_text is None:
        return design_mode2(base)
    return design_mode2(base, loop_plant=loop_plant(json.loads(plant_text)))
