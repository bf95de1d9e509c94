"""Level-flight trim of the nonlinear depth-plane model and its Jacobian there
(:func:`find_trim`, :func:`jacobian_at_trim`; re-exported by :mod:`auvdepth.models.nonlinear`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auvdepth.errors import ModelError
from auvdepth.models.linear import LinearModel
from auvdepth.models.nonlinear import FloatArray, NonlinearModel
from auvdepth.validation import positive


@dataclass(frozen=True)
class Trim:
    """A level-flight equilibrium: w' = q' = 0, q = 0, z' = 0.

    Attributes
    ----------
    heave_velocity : float
        w0 [m/s].
    pitch : float
        theta0 [rad].
    stern_plane : float
        delta_s0 [rad].
    residual : float
        Largest |f| at the trim [SI].
    """

    heave_velocity: float
    pitch: float
    stern_plane: float
    residual: float

    @property
    def state(self) -> FloatArray:
        """[w0, 0, theta0, 0]."""
        return np.array([self.heave_velocity, 0.0, self.pitch, 0.0])

    def to_dict(self) -> dict[str, float]:
        """JSON-ready: SI values and the angles in degrees."""
        return {
            "heave_velocity": self.heave_velocity,
            "pitch": self.pitch,
            "pitch_deg": math.degrees(self.pitch),
            "stern_plane": self.stern_plane,
            "stern_plane_deg": math.degrees(self.stern_plane),
            "residual": self.residual,
        }


def find_trim(model: NonlinearModel, *, stern_plane_limit: float | None = None) -> Trim:
    """Level-flight trim of a nonlinear model at its speed.

    Parameters
    ----------
    model : NonlinearModel
    stern_plane_limit : float, optional
        Largest admissible |delta_s0| [rad] (default: the vehicle's travel limit).

    Returns
    -------
    Trim

    Raises
    ------
    ModelError
        If the trim equations have no solution, or the trim needs a stern-plane angle
        beyond the limit or a pitch angle of 45 deg or more.

    Examples
    --------
    >>> from auvdepth.models.nonlinear import build_nonlinear_model
    >>> find_trim(build_nonlinear_model("dsrv")).stern_plane
    0.0
    """
    from scipy.optimize import root

    f = model.rhs
    lim = model.stern_plane_limit if stern_plane_limit is None else stern_plane_limit
    r0 = f(0.0, 0.0, 0.0, 0.0)
    if all(v == 0.0 for v in r0):
        return Trim(0.0, 0.0, 0.0, 0.0)

    def equations(p: FloatArray) -> list[float]:
        wd, qd, _, zd = f(float(p[0]), 0.0, float(p[1]), float(p[2]))
        return [wd, qd, zd]

    sol = root(equations, np.zeros(3), method="hybr", tol=1e-14)
    w0, th0, d0 = (float(v) for v in sol.x)
    res = float(np.max(np.abs(equations(sol.x))))
    scale = max(abs(v) for v in r0)
    where = f"vehicle {model.vehicle!r} at u0 = {model.speed:g} m/s"
    if not math.isfinite(res) or res > 1e-9 * max(1.0, scale):  # judged by the residual
        raise ModelError(f"{where}: no level-flight trim found ({sol.message.strip()})")
    if abs(th0) >= math.pi / 4:
        raise ModelError(
            f"{where}: level flight needs a pitch angle of {math.degrees(th0):.3g} deg; "
            "no usable trim"
        )
    if abs(d0) > lim * (1.0 + 1e-12):
        raise ModelError(
            f"{where}: level flight needs delta_s = {math.degrees(d0):.3g} deg, beyond the "
            f"{math.degrees(lim):.3g} deg stern-plane limit; no trim exists at this speed"
        )
    return Trim(w0, th0, d0, res)


def jacobian_at_trim(
    model: NonlinearModel, trim: Trim | None = None, *, step: float = 1e-8
) -> LinearModel:
    """The Jacobian (A, B) of a nonlinear model at a trim, by central differences.

    Parameters
    ----------
    model : NonlinearModel
    trim : Trim, optional
        Default: :func:`find_trim`.
    step : float
        Relative difference step h (h max(1, |x_i|)) [-]. The quadratic drag terms v|v| are
        only once differentiable at v = 0, where central differences err by h times the
        coefficient; hence the small default.

    Returns
    -------
    LinearModel
        A [SI] and B [SI per rad] for x = [w, q, theta, z], comparable with
        :func:`auvdepth.models.linear.build_linear_model` of the same vehicle and convention.

    Examples
    --------
    >>> from auvdepth.models.nonlinear import build_nonlinear_model
    >>> from auvdepth.models.linear import build_linear_model
    >>> from auvdepth.models.vehicle import load_vehicle
    >>> model = build_nonlinear_model("kadam-tiwari", "paper")
    >>> lin = build_linear_model(load_vehicle("kadam-tiwari"), "paper")
    >>> bool(np.allclose(jacobian_at_trim(model).A, lin.A, rtol=1e-8, atol=1e-8))
    True
    """
    trim = find_trim(model) if trim is None else trim
    x0 = trim.state
    d0 = trim.stern_plane
    h = positive("step", step)
    A = np.zeros((4, 4))
    for j in range(4):
        hj = h * max(1.0, abs(x0[j]))
        xp, xm = x0.copy(), x0.copy()
        xp[j] += hj
        xm[j] -= hj
        A[:, j] = (model.derivatives(xp, d0) - model.derivatives(xm, d0)) / (2.0 * hj)
    hd = h * max(1.0, abs(d0))
    B = (model.derivatives(x0, d0 + hd) - model.derivatives(x0, d0 - hd)) / (2.0 * hd)
    return LinearModel(
        A=A, B=B, speed=model.speed, convention=model.convention, vehicle=model.vehicle
    )
