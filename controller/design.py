"""The complete controller design, its JSON file (the contract with the C FMU), and the
speed grid that the C FMU interpolates.

``design()`` builds, from the plant constants and the design choices:

* the ZOH-discretized augmented model ``Phi`` (5x5), ``Gamma`` (5), ``H`` (2x5) at
  ``omega0 = w2_order * design_speed`` (:mod:`~smartbrake.controller.model`);
* the current-estimator gain ``L_c`` (5x2) (:mod:`~smartbrake.controller.estimator`);
* the LQR gain ``K`` (2) and reference gain ``N_bar`` on the 2-state plant
  (:mod:`~smartbrake.controller.lqr`);
* the w1 low-pass filter as second-order sections (:mod:`~smartbrake.controller.filter`).

The control law that uses them is documented, and implemented exactly, in
:mod:`smartbrake.controller.reference`.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from smartbrake.errors import InputError
from smartbrake.fmu_src.plant_defaults import K_DC, K_PC, K_PO, U_ZERO

from .blas import one_blas_thread
from .design_file import DESIGN_FORMAT, check_design_object, default_design_path, read_design_file
from .estimator import (
    OBSERVABILITY_TOLERANCE,
    PLACEMENT_TOLERANCE,
    EigenvectorParameters,
    eigenvector_parameters,
    error_dynamics,
    observability_margin,
    place_with_parameters,
    pole_distance,
    validate_poles,
)
from .filter import butterworth_sos
from .lqr import lqr_gain, reference_gain, validate_weights
from .mode2_choice import Mode2Choice
from .model import (
    N_AUGMENTED_STATES,
    N_OUTPUTS,
    N_PLANT_STATES,
    discrete_augmented_model,
    disturbance_frequency,
)

#: Value of the ``format`` key of a design file.

#: Default estimator poles (z-plane). The dominant pair is the paper's (section IV):
#: ``|z|`` = 0.8691, i.e. s = -140 +/- 64j rad/s at Ts = 1 ms, an error envelope time
#: constant of 7.1 ms. The other three are real and 2.5 to 3.6 times faster (time
#: constants 2.8, 2.3 and 2.0 ms), so after a few ticks only the paper's pair is left;
#: they are distinct (a 2-output placement can repeat a pole at most twice) and away
#: from the plant's open-loop eigenvalues (0.978 and 0.880 at the paper's constants),
#: and not so fast that the gains amplify sensor noise needlessly.
DEFAULT_ESTIMATOR_POLES: tuple[complex, ...] = (
    complex(0.8673, 0.05554),
    complex(0.8673, -0.05554),
    0.70 + 0j,
    0.65 + 0j,
    0.60 + 0j,
)
#: LQR weights of section V.
DEFAULT_Q: tuple[tuple[float, float], tuple[float, float]] = ((5.0, 0.0), (0.0, 1.0))
DEFAULT_R: float = 0.1

#: Speed at which the free eigenvector directions of the estimator placement are fixed
#: (standstill); see :mod:`smartbrake.controller.estimator`.
EIGENVECTOR_REFERENCE_SPEED: float = 0.0

RPM_TO_RAD_S = 2.0 * math.pi / 60.0

_UNITS = {"pressure": "MPa", "voltage": "V", "time": "s"}


def rpm_to_rad_s(rpm: float) -> float:
    """Convert a shaft speed from rpm to rad/s.

    Parameters
    ----------
    rpm : float

    Returns
    -------
    float
    """
    return float(rpm) * RPM_TO_RAD_S


def default_speed_grid() -> np.ndarray:
    """Default design grid: 0 to 1000 rpm every 10 rpm, in rad/s (101 points).

    Returns
    -------
    ndarray, shape (101,)
    """
    return np.arange(0, 1001, 10, dtype=float) * RPM_TO_RAD_S


@dataclass(frozen=True)
class DesignInputs:
    """Everything ``design()`` depends on. Units: MPa, V, s, rad/s."""

    k_pc: float = K_PC
    k_po: float = K_PO
    k_dc: float = K_DC * 1e-6
    Ts: float = 1e-3
    design_speed: float = 0.0
    w2_order: float = 1.0
    estimator_poles: tuple[complex, ...] = DEFAULT_ESTIMATOR_POLES
    Q: tuple[tuple[float, float], tuple[float, float]] = DEFAULT_Q
    R: float = DEFAULT_R
    filter_order: int = 4
    filter_cutoff_hz: float = 3.0
    u_zero: float = U_ZERO
    u_v_min: float = U_ZERO
    u_v_max: float = 10.0
    #: What chose ``R`` and the poles when not the paper's defaults by hand (``design --plant``:
    #: :mod:`~smartbrake.controller.loop_margin`); empty for a design made from the arguments.
    tuning: str = ""

    def to_dict(self) -> dict[str, Any]:
        """The ``inputs`` object of the design file (poles as ``[re, im]`` pairs; ``tuning`` when set)."""
        d = asdict(self)
        if not self.tuning:
            del d["tuning"]
        d["estimator_poles"] = [[float(p.real), float(p.imag)] for p in self.estimator_poles]
        d["Q"] = [[float(v) for v in row] for row in self.Q]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DesignInputs:
        """Inverse of :meth:`to_dict`; missing keys take their defaults."""
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise InputError(f"inputs: unknown key(s) {sorted(unknown)}")
        kwargs = dict(d)
        if "estimator_poles" in kwargs:
            try:
                kwargs["estimator_poles"] = tuple(complex(float(re), float(im)) for re, im in kwargs["estimator_poles"])
            except (TypeError, ValueError):
                raise InputError("inputs.estimator_poles must be a list of [re, im] pairs") from None
        if "Q" in kwargs:
            try:
                kwargs["Q"] = tuple(tuple(float(v) for v in row) for row in kwargs["Q"])
            except (TypeError, ValueError):
                raise InputError("inputs.Q must be a 2x2 list of numbers") from None
        return cls(**kwargs)


def _as_array(d: dict[str, Any], key: str, shape: tuple[int, ...]) -> np.ndarray:
    if key not in d:
        raise InputError(f"design file: missing key {key!r}")
    try:
        a = np.array(d[key], dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"design file: {key} must be numbers") from None
    if a.shape != shape and not (len(shape) == 2 and shape[0] < 0 and a.ndim == 2 and a.shape[1] == shape[1]):
        raise InputError(f"design file: {key} must have shape {shape} (got {a.shape})")
    if not np.all(np.isfinite(a)):
        raise InputError(f"design file: {key} must be finite")
    return a


@dataclass(frozen=True, eq=False)
class Design:
    """A complete controller design. Arrays are float64, row-major.

    Attributes
    ----------
    inputs : DesignInputs
        What the design was computed from.
    Phi : ndarray, shape (5, 5)
        ZOH-discretized augmented model at ``omega0 = w2_order * design_speed``.
    Gamma : ndarray, shape (5,)
    H : ndarray, shape (2, 5)
    L_c : ndarray, shape (5, 2)
        Current-estimator gain.
    K : ndarray, shape (2,)
        LQR gain on ``[p_c, p_o]`` in V/MPa.
    N_bar : float
        Reference gain in V/MPa.
    filter_sos : ndarray, shape (n_sections, 6)
        w1 low-pass, rows ``[b0, b1, b2, a0, a1, a2]``.
    mode2 : Mode2Choice, optional
        What mode 2 ships for the plant ``design --plant`` designed for, chosen by a prediction
        (:mod:`~smartbrake.controller.mode2_choice`); the design file's ``"mode2"``. None: the
        loop-aware mode-2 design as it is.
    """

    inputs: DesignInputs
    Phi: np.ndarray
    Gamma: np.ndarray
    H: np.ndarray
    L_c: np.ndarray
    K: np.ndarray
    N_bar: float
    filter_sos: np.ndarray = field(repr=False)
    mode2: Mode2Choice | None = None

    @property
    def omega0(self) -> float:
        """Angular frequency of w2 in rad/s that ``Phi`` was built for."""
        return self.inputs.w2_order * self.inputs.design_speed

    def to_dict(self) -> dict[str, Any]:
        """The design file's JSON object (see :meth:`to_json`)."""
        return {
            "format": DESIGN_FORMAT,
            "inputs": self.inputs.to_dict(),
            "units": dict(_UNITS),
            "Phi": self.Phi.tolist(),
            "Gamma": self.Gamma.tolist(),
            "H": self.H.tolist(),
            "L_c": self.L_c.tolist(),
            "K": self.K.tolist(),
            "N_bar": float(self.N_bar),
            "filter_sos": self.filter_sos.tolist(),
            **({"mode2": self.mode2.to_dict()} if self.mode2 is not None else {}),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Design:
        """Build a design from a design file's JSON object, checking every key and shape.

        Raises
        ------
        InputError
            Wrong format, missing key, wrong shape or non-finite value (named in the message).
        """
        check_design_object(d)
        n, p = N_AUGMENTED_STATES, N_OUTPUTS
        if "N_bar" not in d:
            raise InputError("design file: missing key 'N_bar'")
        try:
            N_bar = float(d["N_bar"])
        except (TypeError, ValueError):
            raise InputError("design file: N_bar must be a number") from None
        if not math.isfinite(N_bar):
            raise InputError("design file: N_bar must be finite")
        return cls(
            inputs=DesignInputs.from_dict(d["inputs"]),
            Phi=_as_array(d, "Phi", (n, n)),
            Gamma=_as_array(d, "Gamma", (n,)),
            H=_as_array(d, "H", (p, n)),
            L_c=_as_array(d, "L_c", (n, p)),
            K=_as_array(d, "K", (N_PLANT_STATES,)),
            N_bar=N_bar,
            filter_sos=_as_array(d, "filter_sos", (-1, 6)),
            mode2=Mode2Choice.from_dict(d["mode2"]) if "mode2" in d else None,
        )

    def to_json(self, path: str | os.PathLike[str]) -> None:
        """Write the design file.

        Parameters
        ----------
        path : path-like
            Output file. Floats are written with Python's shortest round-trip repr, so
            :meth:`from_json` reads back exactly the same float64 values.
        """
        Path(path).write_text(_format_json(self.to_dict()), encoding="utf-8")

    @classmethod
    def from_json(cls, path: str | os.PathLike[str]) -> Design:
        """Read a design file written by :meth:`to_json` (or by hand, same layout).

        Parameters
        ----------
        path : path-like

        Returns
        -------
        Design

        Raises
        ------
        InputError
            Unreadable file, invalid JSON, or a layout error (see :meth:`from_dict`).
        """
        return cls.from_dict(read_design_file(path))


def _format_json(d: dict[str, Any]) -> str:
    """JSON text with one key per line and one matrix row per line (still plain JSON)."""

    def value(v: Any, indent: str) -> str:
        if isinstance(v, dict):
            items = [f'{indent}  {json.dumps(k)}: {value(x, indent + "  ")}' for k, x in v.items()]
            return "{\n" + ",\n".join(items) + "\n" + indent + "}"
        if isinstance(v, list) and v and all(isinstance(x, list) for x in v):
            rows = [f"{indent}  {json.dumps(x)}" for x in v]
            return "[\n" + ",\n".join(rows) + "\n" + indent + "]"
        return json.dumps(v)

    return value(d, "") + "\n"


def _validated_inputs(inputs: DesignInputs) -> DesignInputs:
    """Check the scalar inputs and normalise types (poles conjugate-exact, floats)."""
    for name in ("k_pc", "k_po", "k_dc", "Ts", "w2_order"):
        value = getattr(inputs, name)
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
            raise InputError(f"{name} must be a number (got {value!r})")
        if not math.isfinite(float(value)) or float(value) <= 0.0:
            raise InputError(f"{name} must be a positive finite number (got {value!r})")
    disturbance_frequency(inputs.design_speed, inputs.w2_order)
    for name in ("u_zero", "u_v_min", "u_v_max", "filter_cutoff_hz", "R"):
        value = getattr(inputs, name)
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
            raise InputError(f"{name} must be a number (got {value!r})")
        if not math.isfinite(float(value)):
            raise InputError(f"{name} must be finite (got {value!r})")
    if not float(inputs.u_v_min) < float(inputs.u_v_max):
        raise InputError(f"u_v_min must be below u_v_max (got {inputs.u_v_min!r} >= {inputs.u_v_max!r})")
    poles = validate_poles(inputs.estimator_poles, N_AUGMENTED_STATES, N_OUTPUTS)
    Q, R = validate_weights(inputs.Q, inputs.R, N_PLANT_STATES)
    if isinstance(inputs.filter_order, bool) or not isinstance(inputs.filter_order, (int, np.integer)):
        raise InputError(f"filter_order must be a positive integer (got {inputs.filter_order!r})")
    return DesignInputs(
        k_pc=float(inputs.k_pc),
        k_po=float(inputs.k_po),
        k_dc=float(inputs.k_dc),
        Ts=float(inputs.Ts),
        design_speed=float(inputs.design_speed),
        w2_order=float(inputs.w2_order),
        estimator_poles=tuple(complex(z) for z in poles),
        Q=(tuple(float(v) for v in Q[0]), tuple(float(v) for v in Q[1])),  # type: ignore[arg-type]
        R=R,
        filter_order=int(inputs.filter_order),
        filter_cutoff_hz=float(inputs.filter_cutoff_hz),
        u_zero=float(inputs.u_zero),
        u_v_min=float(inputs.u_v_min),
        u_v_max=float(inputs.u_v_max),
        tuning=str(inputs.tuning),
    )


def _estimator_parameters(inputs: DesignInputs) -> EigenvectorParameters:
    """Eigenvector parameters fixed at the reference speed (independent of design_speed)."""
    reference = discrete_augmented_model(
        inputs.k_pc, inputs.k_po, inputs.k_dc, disturbance_frequency(EIGENVECTOR_REFERENCE_SPEED), inputs.Ts
    )
    poles = np.array(inputs.estimator_poles, dtype=complex)
    if observability_margin(reference.Phi, reference.H) < OBSERVABILITY_TOLERANCE:
        raise InputError("the standstill model is not observable from y = [p_c, p_o]")
    return eigenvector_parameters(reference.Phi, reference.H, poles)


def _estimator_at_speed(
    inputs: DesignInputs, parameters: EigenvectorParameters, speed: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Phi, Gamma, H, L_c at one shaft speed (rad/s)."""
    omega0 = disturbance_frequency(speed, inputs.w2_order)
    model = discrete_augmented_model(inputs.k_pc, inputs.k_po, inputs.k_dc, omega0, inputs.Ts)
    if observability_margin(model.Phi, model.H) < OBSERVABILITY_TOLERANCE:
        raise InputError(
            f"design_speed {speed!r} rad/s: the sampled model is not observable "
            f"(omega0*Ts = {omega0 * inputs.Ts:.6g} is near a multiple of 2 pi)"
        )
    L_c = place_with_parameters(model.Phi, model.H, parameters)
    achieved = np.linalg.eigvals(error_dynamics(model.Phi, model.H, L_c))
    if pole_distance(achieved, parameters.poles) > PLACEMENT_TOLERANCE:
        raise InputError(f"design_speed {speed!r} rad/s: estimator poles could not be placed accurately")
    return model.Phi, model.Gamma, model.H, L_c


def _make_inputs(overrides: dict[str, Any]) -> DesignInputs:
    unknown = set(overrides) - set(DesignInputs.__dataclass_fields__)
    if unknown:
        raise TypeError(f"unknown design input(s): {sorted(unknown)}")
    cleaned = {k: v for k, v in overrides.items() if v is not None}
    if "estimator_poles" in cleaned:
        try:
            cleaned["estimator_poles"] = tuple(complex(z) for z in cleaned["estimator_poles"])
        except (TypeError, ValueError):
            raise InputError("estimator_poles must be complex numbers") from None
    if "Q" in cleaned:
        try:
            cleaned["Q"] = tuple(tuple(float(v) for v in row) for row in cleaned["Q"])
        except (TypeError, ValueError):
            raise InputError("Q must be a 2x2 matrix of numbers") from None
    return _validated_inputs(DesignInputs(**cleaned))


def design(
    k_pc: float = K_PC,
    k_po: float = K_PO,
    k_dc: float = K_DC * 1e-6,
    Ts: float = 1e-3,
    design_speed: float = 0.0,
    w2_order: float = 1.0,
    estimator_poles: Sequence[complex] | None = None,
    Q: Sequence[Sequence[float]] | np.ndarray | None = None,
    R: float | None = None,
    filter_order: int = 4,
    filter_cutoff_hz: float = 3.0,
    u_zero: float = U_ZERO,
    u_v_min: float = U_ZERO,
    u_v_max: float = 10.0,
) -> Design:
    """Compute the complete controller design.

    Parameters
    ----------
    k_pc, k_po : float
        Plant constants in 1/s (paper: 40, 70).
    k_dc : float
        Valve steady-state gain in MPa/V (paper: 0.35).
    Ts : float
        Sample time in s (default 1 ms).
    design_speed : float
        Shaft speed in rad/s (>= 0) at which the w2 model is built;
        ``omega0 = w2_order * design_speed``.
    w2_order : float
        w2 periods per shaft revolution (default 1).
    estimator_poles : sequence of 5 complex, optional
        z-plane poles of the current-estimator error dynamics ``Phi - L_c H Phi``.
        Default :data:`DEFAULT_ESTIMATOR_POLES`.
    Q : array_like (2, 2), optional
        LQR state weight on ``[p_c, p_o]`` (default ``diag(5, 1)``).
    R : float, optional
        LQR input weight (default 0.1).
    filter_order : int
        Butterworth order of the w1 low-pass (default 4).
    filter_cutoff_hz : float
        Its -3 dB frequency in Hz (default 3).
    u_zero : float
        Valve virtual zero in V: ``u = u_v - u_zero`` (default 7).
    u_v_min, u_v_max : float
        Valve voltage limits in V (default 7 and 10).

    Returns
    -------
    Design

    Raises
    ------
    InputError
        A bad value, named in the message.

    Notes
    -----
    The eigenvector directions of the estimator placement are fixed at standstill (see
    :mod:`smartbrake.controller.estimator`), so ``L_c`` is a smooth function of
    ``design_speed`` and ``design(design_speed=s).L_c`` equals the grid point of
    :func:`design_grid` at ``s``.
    """
    inputs = _make_inputs(
        dict(
            k_pc=k_pc,
            k_po=k_po,
            k_dc=k_dc,
            Ts=Ts,
            design_speed=design_speed,
            w2_order=w2_order,
            estimator_poles=estimator_poles,
            Q=Q,
            R=R,
            filter_order=filter_order,
            filter_cutoff_hz=filter_cutoff_hz,
            u_zero=u_zero,
            u_v_min=u_v_min,
            u_v_max=u_v_max,
        )
    )
    return design_from_inputs(inputs)


@one_blas_thread
def design_from_inputs(inputs: DesignInputs) -> Design:
    """Compute the design for a :class:`DesignInputs` (see :func:`design`).

    Parameters
    ----------
    inputs : DesignInputs

    Returns
    -------
    Design
    """
    inputs = _validated_inputs(inputs)
    Phi, Gamma, H, L_c = _estimator_at_speed(inputs, _estimator_parameters(inputs), inputs.design_speed)
    n = N_PLANT_STATES
    # The augmented model is block upper-triangular, so its plant block is the ZOH plant
    # from u alone: Phi_p = Phi[:2, :2], Gamma_p = Gamma[:2] (B_w ignored, section V).
    Phi_p, Gamma_p = Phi[:n, :n].copy(), Gamma[:n].copy()
    K = lqr_gain(Phi_p, Gamma_p, np.array(inputs.Q), inputs.R)
    N_bar = reference_gain(Phi_p, Gamma_p, K)
    sos = butterworth_sos(inputs.filter_order, inputs.filter_cutoff_hz, inputs.Ts)
    return Design(inputs=inputs, Phi=Phi, Gamma=Gamma, H=H, L_c=L_c, K=K, N_bar=N_bar, filter_sos=sos)


@one_blas_thread
def design_grid(speeds_rad_s: Sequence[float] | np.ndarray | None = None, **inputs: Any) -> dict[str, np.ndarray]:
    """The speed-dependent part of the design over a grid of shaft speeds.

    Parameters
    ----------
    speeds_rad_s : array_like, optional
        Strictly increasing shaft speeds in rad/s (>= 0). Default
        :func:`default_speed_grid` (0 to 1000 rpm every 10 rpm).
    **inputs
        Any keyword of :func:`design` except ``design_speed``.

    Returns
    -------
    dict
        ``"speeds_rad_s"`` (n,) shaft speeds, ``"omega0_rad_s"`` (n,) the w2 angular
        frequencies ``w2_order * speeds_rad_s`` the models were built for, ``"Phi"``
        (n, 5, 5), ``"Gamma"`` (n, 5) and ``"L_c"`` (n, 5, 2). Entry i equals
        ``design(design_speed=speeds_rad_s[i], **inputs)``. K, N_bar and the filter do
        not depend on speed. Interpolate on shaft speed, or on omega0; the two differ
        when ``w2_order != 1``.
    """
    if "design_speed" in inputs:
        raise TypeError("design_grid() takes the speeds as speeds_rad_s, not design_speed")
    speeds = default_speed_grid() if speeds_rad_s is None else np.asarray(speeds_rad_s, dtype=float).reshape(-1)
    if speeds.size < 1 or not np.all(np.isfinite(speeds)) or np.any(speeds < 0.0):
        raise InputError("speeds_rad_s must be finite speeds >= 0 rad/s")
    if np.any(np.diff(speeds) <= 0.0):
        raise InputError("speeds_rad_s must be strictly increasing")
    base = _make_inputs(inputs)
    parameters = _estimator_parameters(base)
    n, p = N_AUGMENTED_STATES, N_OUTPUTS
    Phi = np.empty((speeds.size, n, n))
    Gamma = np.empty((speeds.size, n))
    L_c = np.empty((speeds.size, n, p))
    for i, speed in enumerate(speeds):
        Phi[i], Gamma[i], _, L_c[i] = _estimator_at_speed(base, parameters, float(speed))
    return {"speeds_rad_s": speeds, "omega0_rad_s": base.w2_order * speeds, "Phi": Phi, "Gamma": Gamma, "L_c": L_c}


def interpolate_grid(grid: dict[str, np.ndarray], speed: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear interpolation of ``Phi``, ``Gamma``, ``L_c`` on a :func:`design_grid`.

    This is the rule the C FMU implements: with grid speeds ``s[0] < ... < s[n-1]``,
    clamp ``speed`` to ``[s[0], s[n-1]]``, take the largest ``i <= n-2`` with
    ``s[i] <= speed``, ``t = (speed - s[i]) / (s[i+1] - s[i])`` and
    ``M = M[i] + t * (M[i+1] - M[i])`` element-wise.

    Parameters
    ----------
    grid : dict
        Output of :func:`design_grid`.
    speed : float
        Shaft speed in rad/s.

    Returns
    -------
    Phi : ndarray, shape (5, 5)
    Gamma : ndarray, shape (5,)
    L_c : ndarray, shape (5, 2)
    """
    s = np.asarray(grid["speeds_rad_s"], dtype=float)
    if s.size == 1:
        return grid["Phi"][0].copy(), grid["Gamma"][0].copy(), grid["L_c"][0].copy()
    x = min(max(float(speed), float(s[0])), float(s[-1]))
    i = int(np.searchsorted(s, x, side="right")) - 1
    i = min(max(i, 0), s.size - 2)
    t = (x - s[i]) / (s[i + 1] - s[i])
    out = []
    for key in ("Phi", "Gamma", "L_c"):
        M = np.asarray(grid[key], dtype=float)
        out.append(M[i] + t * (M[i + 1] - M[i]))
    return out[0], out[1], out[2]


def load_default_design() -> Design:
    """Read the shipped default design (equal to ``design()`` to 1e-12).

    Returns
    -------
    Design
    """
    return Design.from_json(default_design_path())
