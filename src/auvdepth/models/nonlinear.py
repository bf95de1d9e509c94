"""Nonlinear depth-plane model of a vehicle and its sampled-data closed-loop simulation.

The state is the one of the linear model, x = [w, q, theta, z] (heave velocity [m/s], pitch
rate [rad/s], pitch angle [rad], depth [m], positive down), with the surge speed held at u0.
For every convention of :func:`auvdepth.models.linear.build_linear_model` the model is

    M [w', q']^T = [Z(w, q, theta, delta_s), M(w, q, theta, delta_s)]^T
    theta' = q,    z' = -u0 sin(theta) + w cos(theta)          (full kinematics)

with M the 2x2 mass matrix of that convention and Z, M its linear terms plus:

``paper``
    Kadam & Tiwari eqs. (5)-(11) with the paper's reading of Table I (heave q-term
    Z_q - m u0, M_theta not divided by u0^2), the restoring moment M_theta sin(theta).
``fossen``
    Exactly MSS ``DSRV.m``: Z = Z_q q + Z_w w + Z_delta delta, M = M_q q + M_w w +
    M_theta(U) theta + M_delta delta with M_theta(U) = M_theta U0^2 / U^2 and
    U = sqrt(U0^2 + w^2) (for ``speed_scaling = "inverse_square"``).
``nondimensional``
    The SNAME prime equations with the m' q' term, made dimensional with L, u0 and
    1/2 rho (the scale cancels unless ``[nonlinear]`` gives rho), the restoring moment
    M_theta sin(theta), and the vehicle's ``[nonlinear]`` terms.
``dimensional``
    SI coefficients (speed-scaled ones at u0), M_theta sin(theta) and the ``[nonlinear]``
    terms.

``[nonlinear]`` terms (nondimensional and dimensional conventions only): quadratic drag
Z_ww w|w| + Z_qq q|q| (heave) and M_ww w|w| + M_qq q|q| (pitch); the rigid-body terms of a
centre of gravity z_g below the origin, m z_g q^2 (heave) and -m z_g w q (pitch, u' = 0); a
strip-theory cross-flow drag -(rho/2) Cd b int (w - x q)|w - x q| dx (heave) and
+(rho/2) Cd b int (w - x q)|w - x q| x dx (pitch) over x in [-L/2, L/2] (Healey & Lienard
1993), integrated exactly; and, on request, the net buoyancy (W - B) cos(theta) in heave.
None of them changes the Jacobian at the level trim of a neutrally buoyant vehicle, which is
therefore the linear model of the same vehicle and convention (tested to 1e-6). The surge
speed is held at u0 for every vehicle: none of the presets' sources gives a surge model that
would balance at another speed without a propulsion model (Prestero 2001, Sec. 4.6, uses a
constant thrust; npsauv.m's propeller terms vanish at the design loading).

The closed loop is :func:`auvdepth.simulation.nonlinear.simulate_nonlinear`; the level trim
and the Jacobian there are :mod:`auvdepth.models.trim`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from auvdepth.errors import InputError, ModelError, VehicleFileError
from auvdepth.jit import jitable
from auvdepth.models.actuator import SternPlaneServo
from auvdepth.models.linear import STATE_NAMES, build_linear_model, mass_matrix
from auvdepth.models.vehicle import Vehicle, load_vehicle, nonlinear_term

__all__ = [
    "RESTORING_FORMS",
    "NonlinearModel",
    "build_nonlinear_model",
    "crossflow_integrals",
    "depth_plane_rhs",
    "dynamics",
    "rhs_coefficients",
]

_HEAVE_TERMS = ("w", "q", "delta_s", "w|w|", "q|q|", "q^2", "cos(theta)")
_PITCH_TERMS = ("w", "q", "delta_s", "restoring", "w|w|", "q|q|", "w q")

FloatArray = NDArray[np.float64]
Rhs = Callable[[float, float, float, float], tuple[float, float, float, float]]


# ------------------------------------------------------------------------------ model


@jitable
def crossflow_integrals(w: float, q: float, half_length: float) -> tuple[float, float]:
    """Exact strip integrals of the cross-flow velocity v(x) = w - q x over [-a, a].

    Parameters
    ----------
    w : float
        Heave velocity [m/s].
    q : float
        Pitch rate [rad/s].
    half_length : float
        a, half the integration length [m].

    Returns
    -------
    (I, J) : tuple of float
        I = int v|v| dx [m^3/s^2] and J = int v|v| x dx [m^4/s^2].

    Notes
    -----
    Without a sign change of v on [-a, a] (|q| a <= |w|) the integrands are polynomials:
    I = s (2 a w^2 + 2 q^2 a^3 / 3), J = -s 4 w q a^3 / 3 with s = sign(w). Otherwise, with
    G(v) = v^2 |v| / 3 and H(v) = v^3 |v| / 4 (antiderivatives of v|v| and v^2|v|) and
    v1 = w + q a, v2 = w - q a: I = (G(v1) - G(v2)) / q and
    J = (w (G(v1) - G(v2)) - (H(v1) - H(v2))) / q^2; here |q| a > |w|, so no cancellation.

    Examples
    --------
    >>> crossflow_integrals(1.0, 0.0, 2.0)[0]  # 2 a w|w|
    4.0
    >>> round(crossflow_integrals(0.0, 1.0, 2.0)[1], 12)  # -q|q| a^4 / 2
    -8.0
    """
    a = half_length
    aw = abs(w)
    if abs(q) * a <= aw:
        sgn = 1.0 if w > 0.0 else (-1.0 if w < 0.0 else 0.0)
        return sgn * (2.0 * a * w * w + 2.0 * q * q * a**3 / 3.0), -sgn * 4.0 * w * q * a**3 / 3.0
    v1, v2 = w + q * a, w - q * a
    dg = (v1 * v1 * abs(v1) - v2 * v2 * abs(v2)) / 3.0
    dh = (v1**3 * abs(v1) - v2**3 * abs(v2)) / 4.0
    return dg / q, (w * dg - dh) / (q * q)


@dataclass(frozen=True)
class NonlinearModel:
    """The nonlinear depth-plane model of one vehicle, convention and speed.

    Build it with :func:`build_nonlinear_model`. Forces are in the convention's units (N and
    N m for ``nondimensional`` and ``dimensional``; the prime numbers used as they stand for
    ``paper`` and ``fossen``); the derivatives are SI.

    Attributes
    ----------
    vehicle : str
        Vehicle name.
    convention : str
        Modelling convention (see :data:`auvdepth.models.vehicle.CONVENTIONS`).
    speed : float
        Surge speed u0, held constant [m/s].
    mass_matrix : tuple of tuple of float, shape (2, 2)
        Rigid-body plus added mass of heave and pitch [kg, kg m, kg m^2 or prime].
    heave, pitch : Mapping[str, float]
        Coefficients of the heave force and pitch moment, by term: ``'w'``, ``'q'``,
        ``'delta_s'``, ``'w|w|'``, ``'q|q|'``, ``'q^2'``, ``'cos(theta)'`` (heave) and
        ``'w'``, ``'q'``, ``'delta_s'``, ``'restoring'``, ``'w|w|'``, ``'q|q|'``, ``'w q'``
        (pitch).
    restoring : str
        ``'sin'`` (M_theta sin(theta)), ``'linear'`` (M_theta theta) or
        ``'speed_dependent'`` (M_theta U0^2 theta / (U0^2 + w^2), MSS DSRV.m).
    crossflow : tuple of float or None
        (k, a): the cross-flow drag factor k = rho Cd b / 2 [kg/m^2] and the half length
        a [m]; None without cross-flow drag.
    terms : tuple of str
        Human-readable list of the nonlinear terms included.
    servo : SternPlaneServo
        The vehicle's stern-plane servo (travel limit [rad], rate limit [rad/s], lag [s],
        where the limit acts): the defaults of
        :func:`auvdepth.simulation.nonlinear.simulate_nonlinear`.
    """

    vehicle: str
    convention: str
    speed: float
    mass_matrix: tuple[tuple[float, float], tuple[float, float]]
    heave: Mapping[str, float]
    pitch: Mapping[str, float]
    restoring: str
    crossflow: tuple[float, float] | None
    terms: tuple[str, ...]
    servo: SternPlaneServo
    coefficients: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        mm = np.asarray(self.mass_matrix, dtype=float)
        if mm.shape != (2, 2) or not np.all(np.isfinite(mm)):
            raise ModelError("the mass matrix must be a finite 2x2 matrix")
        rows = ((float(mm[0, 0]), float(mm[0, 1])), (float(mm[1, 0]), float(mm[1, 1])))
        object.__setattr__(self, "mass_matrix", rows)
        object.__setattr__(self, "heave", {k: float(self.heave.get(k, 0.0)) for k in _HEAVE_TERMS})
        object.__setattr__(self, "pitch", {k: float(self.pitch.get(k, 0.0)) for k in _PITCH_TERMS})
        if self.restoring not in ("sin", "linear", "speed_dependent"):
            raise ModelError(f"unknown restoring-moment form {self.restoring!r}")
        extras = any(self.heave[k] for k in _HEAVE_TERMS[3:]) or any(
            self.pitch[k] for k in _PITCH_TERMS[4:]
        )
        if self.restoring != "sin" and (extras or self.crossflow is not None):
            raise ModelError("the 'fossen' model has no [nonlinear] terms")
        if not isinstance(self.servo, SternPlaneServo):
            raise ModelError(f"servo must be a SternPlaneServo, got {type(self.servo).__name__}")
        object.__setattr__(self, "coefficients", rhs_coefficients(self))

    @property
    def stern_plane_limit(self) -> float:
        """The servo's travel limit [rad] (``math.inf`` for none)."""
        limit = self.servo.travel_limit
        return math.inf if limit is None else limit

    @property
    def actuator_time_constant(self) -> float:
        """The servo's lag [s] (0 for none)."""
        return self.servo.time_constant

    def rhs(self, w: float, q: float, th: float, d: float) -> tuple[float, float, float, float]:
        """(w', q', theta', z') at heave velocity w [m/s], pitch rate q [rad/s], pitch th
        [rad] and stern-plane angle d [rad] (:func:`depth_plane_rhs`)."""
        return depth_plane_rhs(self.coefficients, w, q, th, d)

    def derivatives(self, x: ArrayLike, delta_s: float) -> FloatArray:
        """x' = f(x, delta_s) for x = [w [m/s], q [rad/s], theta [rad], z [m]].

        Parameters
        ----------
        x : array_like, shape (4,)
            State.
        delta_s : float
            Applied stern-plane angle [rad] (already limited by the actuator).

        Returns
        -------
        ndarray, shape (4,)
            [w' [m/s^2], q' [rad/s^2], theta' [rad/s], z' [m/s]].
        """
        w, q, th, _ = (float(v) for v in np.asarray(x, dtype=float).reshape(4))
        return np.array(self.rhs(w, q, th, float(delta_s)))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description of the model (coefficients and terms)."""
        return {
            "vehicle": self.vehicle,
            "convention": self.convention,
            "speed": self.speed,
            "state_names": list(STATE_NAMES),
            "mass_matrix": [list(row) for row in self.mass_matrix],
            "heave": dict(self.heave),
            "pitch": dict(self.pitch),
            "restoring": self.restoring,
            "crossflow": None if self.crossflow is None else list(self.crossflow),
            "terms": list(self.terms),
            "servo": self.servo.to_dict(),
        }


#: Forms of the restoring moment in :func:`depth_plane_rhs`'s coefficient vector.
RESTORING_FORMS = {"sin": 0.0, "linear": 1.0, "speed_dependent": 2.0}


def rhs_coefficients(model: NonlinearModel) -> FloatArray:
    """The coefficient vector of :func:`depth_plane_rhs` for ``model``.

    [restoring form, the linear terms premultiplied by the inverse mass matrix (a_ww, a_wq,
    a_wd, a_qw, a_qq, a_qd, a_wr, a_qr), u0, u0^2, the inverse mass matrix (i11, i12, i21,
    i22), Z_ww, Z_qq, Z_q2, Z_b, M_ww, M_qq, M_wq, the cross-flow factor k and half length].
    """
    mi = np.linalg.inv(model.mass_matrix)
    i11, i12, i21, i22 = (float(v) for v in mi.ravel())
    h, p = model.heave, model.pitch
    u0 = model.speed
    lin = [i11 * h[k] + i12 * p[k] for k in ("w", "q", "delta_s")]
    lin += [i21 * h[k] + i22 * p[k] for k in ("w", "q", "delta_s")]
    lin += [i12 * p["restoring"], i22 * p["restoring"]]
    kc, half = model.crossflow if model.crossflow is not None else (0.0, 0.0)
    extra = [h["w|w|"], h["q|q|"], h["q^2"], h["cos(theta)"], p["w|w|"], p["q|q|"], p["w q"]]
    form = RESTORING_FORMS[model.restoring]
    return np.array([form, *lin, u0, u0 * u0, i11, i12, i21, i22, *extra, kc, half])


@jitable
def depth_plane_rhs(
    c: FloatArray, w: float, q: float, th: float, d: float
) -> tuple[float, float, float, float]:
    """x' = f(x, delta_s) of the nonlinear depth-plane model (see the module docstring).

    Parameters
    ----------
    c : ndarray
        :func:`rhs_coefficients` of the model.
    w, q, th : float
        Heave velocity [m/s], pitch rate [rad/s], pitch angle [rad].
    d : float
        Applied stern-plane angle (plus any input-referred load) [rad].

    Returns
    -------
    tuple of float
        (w' [m/s^2], q' [rad/s^2], theta' [rad/s], z' [m/s]); z does not enter.
    """
    s, cth = math.sin(th), math.cos(th)
    if c[0] == 2.0:  # MSS DSRV.m: M_theta U0^2 / (U0^2 + w^2)
        r = th * c[10] / (c[10] + w * w)
    elif c[0] == 1.0:
        r = th
    else:
        r = s
    fz = c[15] * w * abs(w) + c[16] * q * abs(q) + c[17] * q * q + c[18] * cth
    fm = c[19] * w * abs(w) + c[20] * q * abs(q) + c[21] * w * q
    if c[22] != 0.0:
        ci, cj = crossflow_integrals(w, q, c[23])
        fz -= c[22] * ci
        fm += c[22] * cj
    return (
        c[1] * w + c[2] * q + c[7] * r + c[3] * d + c[11] * fz + c[12] * fm,
        c[4] * w + c[5] * q + c[8] * r + c[6] * d + c[13] * fz + c[14] * fm,
        q,
        w * cth - c[9] * s,
    )


def _as_vehicle(vehicle: Vehicle | str) -> Vehicle:
    if isinstance(vehicle, Vehicle):
        return vehicle
    if isinstance(vehicle, str):
        return load_vehicle(vehicle)
    raise InputError(
        f"vehicle must be a Vehicle or a preset name/path, got {type(vehicle).__name__}"
    )


def build_nonlinear_model(
    vehicle: Vehicle | str,
    convention: str | None = None,
    speed: float | None = None,
    *,
    include_net_buoyancy: bool = False,
) -> NonlinearModel:
    """The nonlinear depth-plane model of a vehicle (see the module docstring).

    Parameters
    ----------
    vehicle : Vehicle or str
        A vehicle, preset name or TOML path.
    convention : str, optional
        One of :data:`auvdepth.models.vehicle.CONVENTIONS` (default: the vehicle's).
    speed : float, optional
        Surge speed u0 [m/s], > 0 (default: the vehicle's nominal speed).
    include_net_buoyancy : bool
        Add the heave force (W - B) cos(theta) of ``[nonlinear] weight, buoyancy``. Off by
        default: the linear model and the IPDT design ignore it (as Prestero 2001, Sec.
        9.2.1, does), and with it the level trim is no longer the origin.

    Returns
    -------
    NonlinearModel

    Raises
    ------
    InputError
        Unknown convention, speed <= 0.
    ModelError
        Convention not applicable to the vehicle, or net buoyancy asked for without
        ``weight`` and ``buoyancy``.

    Notes
    -----
    Kadam & Tiwari eqs. (5)-(11) with the full kinematics z' = -u0 sin(theta) + w cos(theta)
    of eq. (11) before its small-angle step.

    Examples
    --------
    >>> model = build_nonlinear_model("dsrv", "fossen")
    >>> model.restoring, model.terms[0]
    ('speed_dependent', 'M_theta(U) theta with U = sqrt(u0^2 + w^2) (MSS DSRV.m)')
    """
    veh = _as_vehicle(vehicle)
    linear = build_linear_model(veh, convention, speed)  # validates convention and speed
    conv, u0 = linear.convention, linear.speed
    v = veh.value
    m, xg = v("m"), v("x_g")
    mth = veh.coefficients["M_theta"]
    terms: list[str] = []
    heave: dict[str, float]
    pitch: dict[str, float]
    crossflow: tuple[float, float] | None = None
    restoring = "sin"
    mass_kg: float | None = None
    if conv == "paper":
        mm = mass_matrix(veh)
        heave = {"w": v("Z_w"), "q": v("Z_q") - m * u0, "delta_s": v("Z_delta_s")}
        pitch = {
            "w": v("M_w"),
            "q": v("M_q") - m * xg * u0,
            "delta_s": v("M_delta_s"),
            "restoring": mth.value,
        }
        terms.append("M_theta sin(theta), M_theta as printed (not divided by u0^2)")
    elif conv == "fossen":
        mm = mass_matrix(veh)
        heave = {"w": v("Z_w"), "q": v("Z_q"), "delta_s": v("Z_delta_s")}
        pitch = {"w": v("M_w"), "q": v("M_q"), "delta_s": v("M_delta_s")}
        if mth.speed_scaling == "inverse_square":
            restoring = "speed_dependent"
            pitch["restoring"] = mth.value / u0**2
            terms.append("M_theta(U) theta with U = sqrt(u0^2 + w^2) (MSS DSRV.m)")
        else:
            restoring = "linear"
            pitch["restoring"] = mth.at_speed(u0)
            terms.append("M_theta theta (MSS DSRV.m form)")
    elif conv == "nondimensional":
        rho = nonlinear_term(veh, "rho")
        s = 0.5 * (1.0 if rho is None else rho)  # cancels unless physical terms are added
        L = veh.length
        mp = v("m")
        mm = s * np.array(
            [
                [L**3 * (mp - v("Z_wdot")), L**4 * (mp * xg - v("Z_qdot"))],
                [L**4 * (mp * xg - v("M_wdot")), L**5 * (v("I_y") - v("M_qdot"))],
            ]
        )
        heave = {
            "w": s * L**2 * u0 * v("Z_w"),
            "q": s * L**3 * u0 * (v("Z_q") + mp),
            "delta_s": s * L**2 * u0**2 * v("Z_delta_s"),
        }
        pitch = {
            "w": s * L**3 * u0 * v("M_w"),
            "q": s * L**4 * u0 * (v("M_q") - mp * xg),
            "delta_s": s * L**3 * u0**2 * v("M_delta_s"),
            "restoring": s * L**3 * u0**2 * v("M_theta", u0),
        }
        terms.append("M_theta sin(theta)")
        if rho is not None:
            mass_kg = s * L**3 * mp
    else:  # dimensional
        mm = mass_matrix(veh)
        heave = {
            "w": v("Z_w", u0),
            "q": v("Z_q", u0) + m * u0,
            "delta_s": v("Z_delta_s", u0),
        }
        pitch = {
            "w": v("M_w", u0),
            "q": v("M_q", u0) - m * xg * u0,
            "delta_s": v("M_delta_s", u0),
            "restoring": v("M_theta", u0),
        }
        terms.append("M_theta sin(theta)")
        mass_kg = m
    terms.append("z' = -u0 sin(theta) + w cos(theta), surge held at u0")

    if conv in ("nondimensional", "dimensional"):
        for name, table, key in (
            ("Z_ww", heave, "w|w|"),
            ("Z_qq", heave, "q|q|"),
            ("M_ww", pitch, "w|w|"),
            ("M_qq", pitch, "q|q|"),
        ):
            value = nonlinear_term(veh, name)
            if value is not None:
                table[key] = value
                terms.append(f"{name} {key}")
        z_g = nonlinear_term(veh, "z_g")
        if z_g is not None and z_g != 0.0 and mass_kg is not None:
            heave["q^2"] = mass_kg * z_g
            pitch["w q"] = -mass_kg * z_g
            terms.append("rigid-body m z_g q^2 (heave), -m z_g w q (pitch)")
        cf = veh.nonlinear.get("crossflow_drag")
        if cf is not None:
            rho = nonlinear_term(veh, "rho")
            if rho is None:  # pragma: no cover - parse_vehicle refuses this
                raise VehicleFileError(f"vehicle {veh.name!r}: crossflow_drag needs rho")
            k = 0.5 * rho * float(cf["drag_coefficient"]) * float(cf["breadth"])
            crossflow = (k, 0.5 * veh.length)
            terms.append("cross-flow drag, strip integral of (w - x q)|w - x q| over the length")
    elif veh.nonlinear:
        terms.append(f"the vehicle's [nonlinear] terms are not part of the {conv!r} equations")
    if include_net_buoyancy:
        weight, buoy = nonlinear_term(veh, "weight"), nonlinear_term(veh, "buoyancy")
        if conv in ("paper", "fossen"):
            raise ModelError(
                f"net buoyancy needs the 'nondimensional' or 'dimensional' convention; the "
                f"{conv!r} equations use the prime numbers as they stand"
            )
        if weight is None or buoy is None or mass_kg is None:
            raise ModelError(
                f"vehicle {veh.name!r} gives no weight and buoyancy ([nonlinear] weight, "
                "buoyancy, and rho for a prime file); use include_net_buoyancy=False"
            )
        heave["cos(theta)"] = weight - buoy
        terms.append(f"net buoyancy (W - B) cos(theta) = {weight - buoy:g} N cos(theta)")
    return NonlinearModel(
        vehicle=veh.name,
        convention=conv,
        speed=u0,
        mass_matrix=((mm[0, 0], mm[0, 1]), (mm[1, 0], mm[1, 1])),
        heave=heave,
        pitch=pitch,
        restoring=restoring,
        crossflow=crossflow,
        terms=tuple(terms),
        servo=veh.servo,
    )


def dynamics(model: NonlinearModel, x: ArrayLike, delta_s: float) -> FloatArray:
    """State derivative f(x, delta_s) of a model (:meth:`NonlinearModel.derivatives`).

    Examples
    --------
    >>> model = build_nonlinear_model("kadam-tiwari", "paper")
    >>> dynamics(model, [0.0, 0.0, 0.0, 0.0], 0.0).tolist()
    [0.0, 0.0, 0.0, 0.0]
    """
    return model.derivatives(x, delta_s)


# ------------------------------------------------- closed loop (auvdepth.simulation.nonlinear)
