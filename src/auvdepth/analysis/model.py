"""The model step of the pipeline: a vehicle's linear model and what it implies.

Collects for one vehicle and convention the state-space model (eq. 14), the depth transfer
function (eq. 15), its integrator split (eqs. 16-17), poles, zeros, stability and phase
character, and, for the paper's vehicle, the table of printed vs computed values.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from auvdepth.errors import ModelError
from auvdepth.models.ipdt import identify
from auvdepth.models.linear import LinearModel, build_linear_model
from auvdepth.models.paper import Comparison, model_errata
from auvdepth.models.transfer import (
    IntegratorSplit,
    TransferFunctionModel,
    depth_transfer_function,
    split_integrator,
)
from auvdepth.models.vehicle import CONVENTIONS, Vehicle, load_vehicle

__all__ = [
    "ConventionRow",
    "ModelAnalysis",
    "analyse_model",
    "compare_conventions",
    "load_depth_transfer_function",
]

_ORIGIN_TOL = 1e-9


def _vehicle(v: Vehicle | str) -> Vehicle:
    return v if isinstance(v, Vehicle) else load_vehicle(v)


def _complex_list(z: NDArray[np.complex128]) -> list[dict[str, float]]:
    return [{"real": float(c.real), "imag": float(c.imag)} for c in z]


def _sorted(z: NDArray[np.complex128]) -> NDArray[np.complex128]:
    z = np.where(np.abs(z) < _ORIGIN_TOL, 0.0, z)
    return np.asarray(sorted(z, key=lambda c: (-c.real, c.imag)), dtype=complex)


@dataclass(frozen=True)
class ModelAnalysis:
    """Linear model of one vehicle and convention with its transfer-function facts.

    Parameters
    ----------
    vehicle : Vehicle
    model : LinearModel
    transfer_function : TransferFunctionModel
        Z/delta_s [m/rad].
    split : IntegratorSplit or None
        (K_v/s) G(s), None if there is no single pole at the origin.
    poles, zeros : ndarray of complex
        Of Z/delta_s [1/s].
    open_loop_stable : bool
        No pole in the open right half-plane and none on the imaginary axis besides the
        single integrator.
    minimum_phase : bool
        No zero of Z/delta_s in the closed right half-plane.
    errata : list of Comparison
        Printed vs computed (paper vehicle only).
    warnings : tuple of str
    """

    vehicle: Vehicle
    model: LinearModel
    transfer_function: TransferFunctionModel
    split: IntegratorSplit | None
    poles: NDArray[np.complex128]
    zeros: NDArray[np.complex128]
    open_loop_stable: bool
    minimum_phase: bool
    ramp_lag: float | None
    errata: list[Comparison] = field(default_factory=list)
    warnings: tuple[str, ...] = ()

    @property
    def integrator_gain(self) -> float | None:
        """K_v [m/(s rad)] or None."""
        return None if self.split is None else self.split.integrator_gain

    @property
    def single_loop_obstacle(self) -> str | None:
        """Why the single depth loop (a PD on depth to the stern plane, Kadam & Tiwari eq.
        (19)) is not designed for this vehicle, or None where it is.

        An open-loop unstable depth plane (REMUS 100: the Munk moment M_w w puts two poles
        in the right half-plane) has no IPDT model to tune on, and no depth-only PD on the
        stern plane stabilises it: a cascade with an inner pitch loop is designed instead
        (:mod:`auvdepth.design.cascade`). ``--structure auto`` and the tuner's page decide
        by this and say so with this sentence.

        Examples
        --------
        >>> print(analyse_model("remus-100").single_loop_obstacle)  # doctest: +ELLIPSIS
        remus-100: the depth plane is open-loop unstable (poles 0.434-0.168j, ...
        >>> analyse_model("kadam-tiwari").single_loop_obstacle is None
        True
        """
        if self.open_loop_stable:
            return None
        return (
            f"{self.vehicle.name}: the depth plane is open-loop unstable (poles "
            + ", ".join(f"{p:.3g}" for p in self.poles if p.real > 1e-9)
            + "), which no depth-only PD on the stern plane stabilises"
        )

    @property
    def convention_description(self) -> str:
        """One line on the convention."""
        return CONVENTIONS[self.model.convention]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``A``, ``B``, ``tf_num``, ``tf_den``, ``integrator_gain``, ..."""
        d: dict[str, Any] = {
            "vehicle": self.vehicle.name,
            "convention": self.model.convention,
            "speed": self.model.speed,
            "state_names": list(self.model.state_names),
            "A": self.model.A.tolist(),
            "B": self.model.B.tolist(),
            "tf_num": self.transfer_function.num.tolist(),
            "tf_den": self.transfer_function.den.tolist(),
            "integrator_gain": self.integrator_gain,
            "ramp_asymptote_lag": self.ramp_lag,
            "g_num": None if self.split is None else self.split.rest.num.tolist(),
            "g_den": None if self.split is None else self.split.rest.den.tolist(),
            "poles": _complex_list(self.poles),
            "zeros": _complex_list(self.zeros),
            "open_loop_stable": self.open_loop_stable,
            "minimum_phase": self.minimum_phase,
            "warnings": list(self.warnings),
            "errata": [e.to_dict() for e in self.errata],
        }
        return d


def analyse_model(
    vehicle: Vehicle | str, convention: str | None = None, speed: float | None = None
) -> ModelAnalysis:
    """Build and analyse a vehicle's linear depth model (Kadam & Tiwari eqs. (14)-(17)).

    Parameters
    ----------
    vehicle : Vehicle or str
        A vehicle, preset name or TOML path.
    convention : str, optional
        Modelling convention (default: the vehicle's).
    speed : float, optional
        Forward speed [m/s].
    """
    veh = _vehicle(vehicle)
    model = build_linear_model(veh, convention, speed)
    tf = depth_transfer_function(model)
    poles = _sorted(tf.poles)
    zeros = _sorted(tf.zeros)
    warnings: list[str] = []
    split: IntegratorSplit | None
    ramp_lag: float | None = None
    try:
        split = split_integrator(tf)
    except ModelError as exc:
        split = None
        warnings.append(str(exc))
    at_origin = int(np.sum(poles == 0))
    rhp = poles[(poles.real > 0) | ((poles.real == 0) & (poles != 0))]
    stable = rhp.size == 0 and at_origin <= 1
    if rhp.size:
        warnings.append(
            "open-loop unstable: poles "
            + ", ".join(f"{p:.4g}" for p in rhp)
            + " (besides the integrator); an IPDT approximation does not apply"
        )
    nmp = zeros[zeros.real >= 0]
    if nmp.size:
        warnings.append(
            "non-minimum phase: zeros "
            + ", ".join(f"{z:.4g}" for z in nmp)
            + " of Z/delta_s in the right half-plane (the depth first moves the wrong way)"
        )
    if split is not None and stable:
        try:
            ramp_lag = identify(tf, "ramp-asymptote").dead_time
        except ModelError as exc:
            warnings.append(str(exc))
    errata = model_errata(veh) if model.convention == "paper" and speed is None else []
    return ModelAnalysis(
        vehicle=veh,
        model=model,
        transfer_function=tf,
        split=split,
        poles=poles,
        zeros=zeros,
        open_loop_stable=bool(stable),
        minimum_phase=bool(nmp.size == 0),
        ramp_lag=ramp_lag,
        errata=errata,
        warnings=tuple(warnings),
    )


def load_depth_transfer_function(
    vehicle: Vehicle | str, convention: str | None = None, speed: float | None = None
) -> TransferFunctionModel:
    """Z/delta_s of a vehicle (shortcut for the model step)."""
    return depth_transfer_function(build_linear_model(_vehicle(vehicle), convention, speed))


@dataclass(frozen=True)
class ConventionRow:
    """One convention's model facts, for comparing conventions side by side."""

    convention: str
    integrator_gain: float | None
    ramp_lag: float | None
    poles: NDArray[np.complex128]
    zeros: NDArray[np.complex128]
    open_loop_stable: bool
    minimum_phase: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return {
            "convention": self.convention,
            "integrator_gain": self.integrator_gain,
            "ramp_asymptote_lag": self.ramp_lag,
            "poles": _complex_list(self.poles),
            "zeros": _complex_list(self.zeros),
            "open_loop_stable": self.open_loop_stable,
            "minimum_phase": self.minimum_phase,
        }


def compare_conventions(vehicle: Vehicle | str, speed: float | None = None) -> list[ConventionRow]:
    """Every convention applicable to the vehicle, with its poles and integrating gain."""
    veh = _vehicle(vehicle)
    names = ["dimensional"] if veh.normalisation == "si" else ["paper", "fossen", "nondimensional"]
    rows = []
    for c in names:
        a = analyse_model(veh, c, speed)
        rows.append(
            ConventionRow(
                c,
                a.integrator_gain,
                a.ramp_lag,
                a.poles,
                a.zeros,
                a.open_loop_stable,
                a.minimum_phase,
            )
        )
    return rows
