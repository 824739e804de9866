"""What ``smartbrake design --plant`` ships as mode 2, chosen by a prediction on the fitted plant.

``design --plant FIT.toml`` simulates mode 1 and mode 2 on the plant FMU with the fit's
parameters, behind the lock-step rig emulator with its sensor noise (:mod:`smartbrake.scenarios.predict`),
for each candidate: the loop-aware mode-2 design for the fit with some of its parameters overridden. It keeps the candidate with the
lowest predicted worst-speed ratio (mode 2's residual over mode 1's); where even that one is
predicted worse than mode 1, mode 2 is shipped as mode 1 (:data:`AS_MODE_1`: its parameters set
``mode = 1``, so a scenario in mode 2 runs mode 1's controller tick for tick).

The choice is the design file's ``"mode2"`` object, and a scenario with ``design = D.json`` and
``mode2_design = FIT.toml`` applies it (:func:`smartbrake.fmu_src.controller_defaults.named_mode2_design`):
on top of the loop-aware schedule for the fit, the chosen candidate's parameters. The choice holds
for the plant it was predicted on only: it records that plant's :func:`plant_digest`, and a
plant whose parameter values differ is refused (:meth:`Mode2Choice.plant_mismatch`).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from smartbrake.errors import InputError
from smartbrake.fmu_src.vartable import ParameterValue

#: The choice's name when the prediction says every candidate is worse than mode 1.
AS_MODE_1 = "mode 1"


def _number(value: Any) -> float:
    """A parameter's value: a whole number stays an int (an Integer parameter such as ``mode``)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TypeError(f"not a number: {value!r}")
    return value


def plant_digest(values: Mapping[str, ParameterValue]) -> str:
    """SHA-256 (hex) of a plant parameter set's values: the names sorted, each value as a float.

    Of the values, not of a file's bytes: a file reformatted, reordered, commented or with
    ``3`` written ``3.0`` has the same digest; any value changed gives another.
    """
    canonical = json.dumps({name: float(values[name]) for name in sorted(values)}, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


@dataclass(frozen=True)
class Mode2Choice:
    """The mode 2 a design ships, and the prediction that chose it.

    Attributes
    ----------
    candidate : str
        The candidate kept, or :data:`AS_MODE_1`.
    parameters : mapping of str to float
        The BrakeController parameters it sets on top of the loop-aware mode-2 design
        (``{"mode": 1}`` for :data:`AS_MODE_1`).
    predicted : mapping of str to mapping of str to float
        Candidate -> operating point (``"400 rpm"``) -> predicted ratio, mode 2's residual p_c
        peak to peak over mode 1's (the median over the prediction's noise seeds).
    fell_back : mapping of str to tuple of str
        Candidate -> the operating points where mode 2's guard fell back to mode 1 in the
        prediction (``w2_fallback`` above 0, with most of the seeds).
    plant : str
        The plant parameter set the prediction simulated, as named to ``design --plant``.
    plant_sha256 : str
        :func:`plant_digest` of that set's values; empty in a design file written before it
        was recorded (such a choice is applied to any plant, with a note).
    """

    candidate: str
    parameters: Mapping[str, float] = field(default_factory=dict)
    predicted: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    fell_back: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    plant: str = ""
    plant_sha256: str = ""

    @property
    def as_mode_1(self) -> bool:
        """Mode 2 is shipped as mode 1."""
        return self.candidate == AS_MODE_1

    def to_dict(self) -> dict[str, Any]:
        """The design file's ``"mode2"`` object."""
        return {"candidate": self.candidate, "parameters": dict(self.parameters), "plant": self.plant,
                **({"plant_sha256": self.plant_sha256} if self.plant_sha256 else {}),
                "predicted": {name: dict(ratios) for name, ratios in self.predicted.items()},
                "fell_back": {name: list(points) for name, points in self.fell_back.items() if points}}

    @classmethod
    def from_dict(cls, d: Any) -> Mode2Choice:
        """Inverse of :meth:`to_dict`.

        Raises
        ------
        InputError
            Not an object with a ``candidate`` string and ``parameters`` of numbers.
        """
        if not isinstance(d, dict) or not isinstance(d.get("candidate"), str):
            raise InputError("design file: 'mode2' must be an object with a 'candidate' string")
        parameters, predicted, fell_back = d.get("parameters", {}), d.get("predicted", {}), d.get("fell_back", {})
        try:
            return cls(d["candidate"], {str(k): _number(v) for k, v in parameters.items()},
                       {str(n): {str(p): float(r) for p, r in ratios.items()} for n, ratios in predicted.items()},
                       {str(n): tuple(str(p) for p in points) for n, points in fell_back.items()},
                       str(d.get("plant", "")), str(d.get("plant_sha256", "")))
        except (AttributeError, TypeError, ValueError):
            raise InputError("design file: mode2.parameters and mode2.predicted must map names to numbers, "
                             "mode2.fell_back names to lists") from None

    def plant_mismatch(self, name: str, values: Mapping[str, ParameterValue], design: str = "the design") -> str | None:
        """Why the choice (of ``design``, for the message) does not hold for the plant ``name`` with
        parameter ``values``, or None where it was predicted on that plant (or where no digest was
        recorded: :attr:`plant_sha256`)."""
        digest = plant_digest(values)
        if not self.plant_sha256 or digest == self.plant_sha256:
            return None
        return (f"the mode-2 choice of {design} ({self.candidate!r}) was predicted on the plant {self.plant or '?'} "
                f"(parameter digest {self.plant_sha256[:12]}), not on {name} ({digest[:12]}): "
                f"re-run `smartbrake design --plant {name}` to predict and choose for this plant, "
                "or name the plant it was predicted on")

    def score(self, name: str) -> float:
        """A candidate's predicted worst-speed ratio; ``inf`` where its guard fell back (worse than mode 1)."""
        return math.inf if self.fell_back.get(name) else max(self.predicted[name].values())

    def why(self) -> str:
        """One line: what ships and why (for people)."""
        if not self.as_mode_1:
            return f"mode 2 ships as {self.candidate!r}, predicted worst-speed ratio {self.score(self.candidate):.3f}"
        scores = {name: self.score(name) for name in self.predicted}
        best = min(scores, key=lambda name: scores[name], default="")
        because = (f"the best, {best!r}, at {scores[best]:.3f} x mode 1" if best and math.isfinite(scores[best])
                   else "every candidate's guard fell back to mode 1")
        return f"every mode-2 candidate is predicted worse than mode 1 on {self.plant or 'this plant'} ({because}): mode 2 ships as mode 1"

    def table(self) -> list[str]:
        """The predicted ratios, candidate x operating point, and the choice, for people."""
        points = list(next(iter(self.predicted.values()), {}))
        lines = ["  mode 2 predicted on the plant (residual p_c peak to peak, mode 2 / mode 1, the median over the "
                 "noise seeds; (fb): the guard fell back to mode 1 with most of them):",
                 f"    {'candidate':<24}" + "".join(f"{p:>12}" for p in points)]
        for name, ratios in self.predicted.items():
            back = self.fell_back.get(name, ())
            cells = "".join(f"{f'{r:.3f}' + (' (fb)' if p in back else ''):>12}" for p, r in ratios.items())
            lines.append(f"    {name:<24}{cells}")
        settings = ", ".join(f"{k} = {v:g}" for k, v in self.parameters.items())
        lines.append(f"  mode 2 ships: {self.candidate}" + (f" ({settings})" if settings else ""))
        return lines


def design_file_choice(path: Path) -> Mode2Choice | None:
    """The ``"mode2"`` choice a design file keeps, read without the design maths (for a
    scenario's validation); None where it keeps none, or where the file is one the design
    reader (:meth:`smartbrake.controller.design.Design.from_json`) refuses with its own error."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return Mode2Choice.from_dict(data["mode2"]) if isinstance(data, dict) and "mode2" in data else None
    except (OSError, ValueError, InputError):
        return None
