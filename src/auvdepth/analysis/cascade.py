"""Margins of a cascade depth autopilot at each of its break points, with the exact delay.

The cascade (:class:`~auvdepth.models.controller.CascadeGains`) acts on a linear vehicle
model through the stern-plane servo A(s) = 1/(T s + 1) and the input delay e^{-ds}. With
the plant's transfer functions P_z = N_z/D (depth) and P_theta = N_theta/D (pitch) from
the stern plane, the outer law C_o(s) (depth error -> pitch command) and the inner law
C_theta(s) = kp_i + ki_i/s on the pitch error with kd_i on the measured pitch rate
q = s theta, the loops are (limits inactive):

* at the stern plane (break the loop at the servo's input, both loops closed):

      L_a(s) = [C_theta C_o P_z + (C_theta + kd_i s) P_theta] A(s) e^{-ds},

  a rational function times the delay, so its margins, Ms and the Nyquist stability
  verdict come from :func:`auvdepth.analysis.frequency.stability_margins` exactly. Its
  delay margin is the latency the autopilot survives at the actuator.
* the inner loop alone (the outer loop open): L_i(s) = (C_theta + kd_i s) P_theta A e^{-ds};
* at the pitch command, the inner loop closed:

      L_o(s) = C_o(s) T(s),   T(s) = C_theta P_z A e^{-ds} / (1 + L_i(s)),

  not rational in s (the delay sits inside the inner loop); its crossovers are bracketed
  on a logarithmic grid and refined with Brent's method (:func:`response_margins`).

Closed-loop stability is a property of the loop, not of the break point: the verdict is
the stern-plane loop's (its Nyquist count), and the outer margins are given only for a
stable inner loop.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from auvdepth.analysis.frequency import (
    COMMON_GAIN_MARGIN,
    COMMON_PHASE_MARGIN,
    Margins,
    margin_warnings,
    stability_margins,
)
from auvdepth.errors import InputError
from auvdepth.models.controller import CascadeGains, ControllerGains
from auvdepth.models.linear import STATE_NAMES, LinearModel
from auvdepth.models.transfer import TransferFunctionModel, state_space_coefficients

__all__ = [
    "MIN_BANDWIDTH_RATIO",
    "BreakPointMargins",
    "CascadeMargins",
    "break_point_warnings",
    "cascade_margins",
    "cascade_warnings",
    "inner_loop",
    "outer_plant_response",
    "response_margins",
    "stern_plane_loop",
    "stern_plane_loop_coefficients",
]

FloatArray = NDArray[np.float64]
Poly = NDArray[np.float64]

#: The least bandwidth separation w_c,inner / w_c,outer [-] successive loop closure wants
#: (the usual rule asks 3 to 5).
MIN_BANDWIDTH_RATIO = 3.0


def _plant_polynomials(A: Any, B: Any) -> tuple[Poly, Poly, Poly, Poly]:
    """(N_z, D, N_theta, D_theta) of N vehicle models (A (N, 4, 4), B (N, 4)), one row each:
    z/delta_s = N_z/D [m/rad] of the whole model and theta/delta_s = N_theta/D_theta [rad/rad]
    of its (w, q, theta) part, which the depth does not feed (D = s D_theta: the depth
    integrator)."""
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    iz, it = STATE_NAMES.index("z"), STATE_NAMES.index("theta")
    if iz != 3 or np.any(A[:, :, iz]):
        raise InputError("the depth state must not feed the vehicle dynamics (A[:, z] = 0)")
    n_z, den = state_space_coefficients(A, B, np.eye(4)[iz])
    n_t, den_t = state_space_coefficients(A[:, :3, :3], B[:, :3], np.eye(3)[it])
    return n_z, den, n_t, den_t


def _times(rows: Poly, k: Any) -> Poly:
    """Each row (descending powers) times the polynomial ``k``."""
    k = np.atleast_1d(np.asarray(k, dtype=float))
    out = np.zeros((rows.shape[0], rows.shape[1] + k.size - 1))
    for j, c in enumerate(k):
        out[:, j : j + rows.shape[1]] += c * rows
    return out


def _plus(a: Poly, b: Poly) -> Poly:
    width = max(a.shape[1], b.shape[1])
    out = np.zeros((a.shape[0], width))
    out[:, width - a.shape[1] :] += a
    out[:, width - b.shape[1] :] += b
    return out


def _one(model: Any) -> tuple[Poly, Poly]:
    m = _model(model)
    return np.asarray(m.A, dtype=float)[None], np.asarray(m.B, dtype=float)[None]


def _servo(poly: Any, time_constant: float) -> Poly:
    out = np.polymul(poly, [time_constant, 1.0]) if time_constant > 0.0 else poly
    return np.asarray(out, dtype=np.float64)


def _inner_parts(gains: CascadeGains) -> tuple[Poly, Poly, Poly]:
    """(N_c, D_c, N_c + kd_i s D_c) of C_theta = N_c/D_c and C_theta + kd_i s."""
    n_c, d_c = ControllerGains(gains.inner.kp, gains.inner.ki).transfer_function_coefficients()
    with_rate = np.polyadd(n_c, gains.inner.kd * np.polymul([1.0, 0.0], d_c))
    return n_c, d_c, np.asarray(with_rate, dtype=np.float64)


def _model(model: Any) -> LinearModel:
    if not isinstance(model, LinearModel):
        raise InputError(
            "a cascade's loops need the vehicle's LinearModel (pitch and depth), got "
            + type(model).__name__
        )
    return model


def stern_plane_loop_coefficients(
    A: Any, B: Any, gains: CascadeGains, actuator_time_constant: float = 0.0
) -> tuple[Poly, Poly]:
    """Numerators and denominators of L_a (the module docstring) for N vehicle models at once.

    Parameters
    ----------
    A, B : array_like, shapes (N, 4, 4) and (N, 4)
        The linear models, x = [w, q, theta, z] (:data:`~auvdepth.models.linear.STATE_NAMES`).
    gains : CascadeGains
    actuator_time_constant : float
        Servo lag [s].

    Returns
    -------
    num, den : ndarray, shape (N, m)
        Descending powers of s, leading zeros kept (a row is one loop).
    """
    n_z, den, n_t3, _ = _plant_polynomials(A, B)
    n_t = _times(n_t3, [1.0, 0.0])  # theta/delta_s over D = s D_theta
    n_c, d_c, with_rate = _inner_parts(gains)
    n_o, d_o = gains.outer.transfer_function_coefficients()
    num = _plus(_times(n_z, np.polymul(n_c, n_o)), _times(n_t, np.polymul(with_rate, d_o)))
    den_l = _times(den, _servo(np.polymul(d_c, d_o), actuator_time_constant))
    return num, den_l


def stern_plane_loop(
    model: LinearModel,
    gains: CascadeGains,
    *,
    input_delay: float = 0.0,
    actuator_time_constant: float = 0.0,
) -> TransferFunctionModel:
    """L_a(s) of the module docstring: the cascade's loop broken at the stern plane.

    Parameters
    ----------
    model : LinearModel
        The vehicle's linear depth-plane model (Kadam & Tiwari eq. (14)).
    gains : CascadeGains
        The cascade.
    input_delay : float
        Delay between the autopilot and the plane [s].
    actuator_time_constant : float
        Servo lag T [s] (0: none).

    Returns
    -------
    TransferFunctionModel
        L_a as numerator, denominator and the delay; its margins with a unit controller
        are the cascade's margins at the stern plane.
    """
    num, den = stern_plane_loop_coefficients(*_one(model), gains, actuator_time_constant)
    return TransferFunctionModel(num[0], den[0], input_delay, "cascade loop at the stern plane")


def inner_loop(
    model: LinearModel,
    gains: CascadeGains,
    *,
    input_delay: float = 0.0,
    actuator_time_constant: float = 0.0,
) -> TransferFunctionModel:
    """L_i(s) = (C_theta + kd_i s) P_theta A e^{-ds}: the pitch loop alone, outer loop open."""
    _, _, n_t_rows, den_rows = _plant_polynomials(*_one(model))
    n_t, den = n_t_rows[0], den_rows[0]
    _, d_c, with_rate = _inner_parts(gains)
    den_l = _servo(np.polymul(d_c, den), actuator_time_constant)
    num = np.asarray(np.polymul(with_rate, n_t), dtype=np.float64)
    return TransferFunctionModel(num, den_l, input_delay, "inner pitch loop at the stern plane")


def outer_plant_response(
    model: LinearModel,
    gains: CascadeGains,
    *,
    input_delay: float = 0.0,
    actuator_time_constant: float = 0.0,
) -> Callable[[Any], Any]:
    """s -> T(s) = z/theta_c with the inner loop closed [m/rad], for complex s (exact
    delay); the plant the outer depth loop sees."""
    n_z, den, n_t, den_t = (p[0] for p in _plant_polynomials(*_one(model)))
    n_c, d_c, with_rate = _inner_parts(gains)
    den_z, den_t = _servo(den, actuator_time_constant), _servo(den_t, actuator_time_constant)
    d = float(input_delay)

    def response(s: Any) -> Any:
        s = np.asarray(s, dtype=complex)
        delay = np.exp(-d * s)
        p_z = np.polyval(n_z, s) / np.polyval(den_z, s) * delay
        p_t = np.polyval(n_t, s) / np.polyval(den_t, s) * delay
        dc = np.polyval(d_c, s)
        return np.polyval(n_c, s) / dc * p_z / (1.0 + np.polyval(with_rate, s) / dc * p_t)

    return response


@dataclass(frozen=True)
class BreakPointMargins:
    """Gain, phase and delay margins at one break point of a multi-loop system.

    Attributes
    ----------
    gain_margin : float
        Smallest factor > 1 on the loop that reaches instability [-]; inf if none.
    phase_margin : float
        Smallest phase margin over the gain crossovers [rad]; inf if none.
    delay_margin : float
        Smallest added delay that destabilises, min PM_i / w_c,i [s]; inf if none.
    gain_crossover, phase_crossover : float or None
        Frequencies of the margins [rad/s].
    """

    gain_margin: float
    phase_margin: float
    delay_margin: float
    gain_crossover: float | None
    phase_crossover: float | None

    @property
    def phase_margin_deg(self) -> float:
        """Phase margin [deg]."""
        return math.degrees(self.phase_margin)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (inf as None)."""

        def num(x: float | None) -> float | None:
            return None if x is None or not math.isfinite(x) else float(x)

        return {
            "gain_margin": num(self.gain_margin),
            "phase_margin_deg": num(self.phase_margin_deg),
            "delay_margin": num(self.delay_margin),
            "gain_crossover": num(self.gain_crossover),
            "phase_crossover": num(self.phase_crossover),
        }


def response_margins(
    response: Callable[[Any], Any], w_lo: float = 1e-4, w_hi: float = 1e3, points: int = 6000
) -> BreakPointMargins:
    """Margins of a loop given by its frequency response ``response(1j w)``.

    Crossings of |L| = 1 and of the negative real axis are bracketed on a logarithmic grid
    of ``points`` frequencies in [w_lo, w_hi] [rad/s] and refined with Brent's method
    (``scipy.optimize.brentq``, to 1e-12 relative in w). For a loop that is not rational
    (a delay inside an inner loop) this is the method; the grid must resolve the
    crossings (the delay phase -w d turns by less than 0.4 rad per grid step for
    d <= 10 s at the defaults).
    """
    from scipy.optimize import brentq

    w = np.geomspace(w_lo, w_hi, points)
    L = response(1j * w)
    mag = np.log(np.abs(L))

    def at(x: float) -> complex:
        return complex(np.asarray(response(1j * x)).reshape(-1)[0])

    def lmag(x: float) -> float:
        return math.log(abs(at(x)))

    def imag(x: float) -> float:
        return at(x).imag

    pm, dm, wc = math.inf, math.inf, None
    for k in np.flatnonzero(np.sign(mag[:-1]) * np.sign(mag[1:]) < 0):
        x = brentq(lmag, w[k], w[k + 1], xtol=1e-14, rtol=1e-12)
        phase = float(np.angle(at(x)))  # in (-pi, pi]
        margin = math.pi + phase if phase <= 0.0 else phase - math.pi
        margin = math.remainder(margin, 2.0 * math.pi)
        delay = margin / x if margin > 0.0 else 0.0
        if abs(margin) < abs(pm):
            pm, wc = margin, x
        dm = min(dm, delay)
    gm, w180 = math.inf, None
    re = np.real(L)
    for k in np.flatnonzero(np.sign(np.imag(L[:-1])) * np.sign(np.imag(L[1:])) < 0):
        if re[k] >= 0.0 and re[k + 1] >= 0.0:
            continue
        x = brentq(imag, w[k], w[k + 1], xtol=1e-14, rtol=1e-12)
        value = at(x).real
        if value < 0.0 and 1.0 / -value > 1.0 and 1.0 / -value < gm:
            gm, w180 = 1.0 / -value, x
    return BreakPointMargins(gm, pm, dm, wc, w180)


@dataclass(frozen=True)
class CascadeMargins:
    """The margins of a cascade at its break points (see the module docstring).

    Attributes
    ----------
    stern_plane : Margins
        Both loops closed, broken at the servo input (exact; its ``stable`` is the
        closed loop's verdict).
    inner : Margins
        The pitch loop alone (outer loop open).
    pitch_command : BreakPointMargins or None
        The outer loop broken at the pitch command, inner loop closed (None when the
        inner loop is unstable).
    inner_bandwidth, outer_bandwidth : float or None
        The gain crossovers of the inner loop and of the outer loop [rad/s].
    """

    stern_plane: Margins
    inner: Margins
    pitch_command: BreakPointMargins | None
    inner_bandwidth: float | None
    outer_bandwidth: float | None

    @property
    def stable(self) -> bool:
        """True if the closed loop (both loops, exact delay) is stable."""
        return bool(self.stern_plane.stable)

    @property
    def bandwidth_ratio(self) -> float | None:
        """Inner over outer crossover [-] (successive loop closure wants >= 3-5)."""
        if not self.inner_bandwidth or not self.outer_bandwidth:
            return None
        return self.inner_bandwidth / self.outer_bandwidth

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary of every break point."""
        return {
            "stable": self.stable,
            "stern_plane": self.stern_plane.to_dict(),
            "inner_loop": self.inner.to_dict(),
            "pitch_command": None if self.pitch_command is None else self.pitch_command.to_dict(),
            "inner_bandwidth": self.inner_bandwidth,
            "outer_bandwidth": self.outer_bandwidth,
            "bandwidth_ratio": self.bandwidth_ratio,
        }


def cascade_margins(
    model: LinearModel,
    gains: CascadeGains,
    *,
    input_delay: float = 0.0,
    actuator_time_constant: float = 0.0,
) -> CascadeMargins:
    """Margins of ``gains`` on ``model`` at the stern plane, of the inner loop, and at the
    pitch command with the inner loop closed (see the module docstring).

    Examples
    --------
    >>> from auvdepth.models.vehicle import load_vehicle
    >>> from auvdepth.models.linear import build_linear_model
    >>> model = build_linear_model(load_vehicle("remus-100"))
    >>> g = CascadeGains(ControllerGains(kp=-0.1), ControllerGains(kp=-2.0, kd=-1.5))
    >>> m = cascade_margins(model, g, input_delay=0.1)
    >>> m.stable, round(m.stern_plane.gain_margin, 2)  # < 1: REMUS's pitch is unstable
    (True, 0.48)
    """
    kw = {"input_delay": input_delay, "actuator_time_constant": actuator_time_constant}
    unit = ControllerGains(kp=1.0)
    at_plane = stability_margins(stern_plane_loop(model, gains, **kw), unit)
    inner = stability_margins(inner_loop(model, gains, **kw), unit)
    outer = None
    if inner.stable:
        t = outer_plant_response(model, gains, **kw)
        n_o, d_o = gains.outer.transfer_function_coefficients()
        outer = response_margins(lambda s: np.polyval(n_o, s) / np.polyval(d_o, s) * t(s))
    return CascadeMargins(
        stern_plane=at_plane,
        inner=inner,
        pitch_command=outer,
        inner_bandwidth=_finite(inner.gain_crossover_frequency),
        outer_bandwidth=None if outer is None else outer.gain_crossover,
    )


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) and x > 0.0 else None


def break_point_warnings(
    margins: BreakPointMargins,
    gain_margin: float = COMMON_GAIN_MARGIN,
    phase_margin: float = COMMON_PHASE_MARGIN,
) -> tuple[str, ...]:
    """Where the margins at a break point short of a rational loop (the pitch command) fall
    short of the common bounds, one sentence each.

    The counterpart of :func:`auvdepth.analysis.frequency.margin_warnings` for
    :class:`BreakPointMargins`, which carry neither Ms nor a stability verdict (the verdict
    is the loop's, at the stern plane).

    Parameters
    ----------
    margins : BreakPointMargins
    gain_margin : float
        Smallest acceptable gain margin [-] (default 2).
    phase_margin : float
        Smallest acceptable phase margin [rad] (default 30 deg).

    Returns
    -------
    tuple of str
        Empty when both bounds are met (a margin within a relative 1e-9 of its bound
        meets it).
    """
    slack = 1.0 - 1e-9
    out = []
    if margins.gain_margin < gain_margin * slack:
        out.append(f"gain margin {margins.gain_margin:.4g} is below {gain_margin:g}")
    if margins.phase_margin < phase_margin * slack:
        out.append(
            f"phase margin {margins.phase_margin_deg:.4g} deg is below "
            f"{math.degrees(phase_margin):g} deg"
        )
    return tuple(out)


def cascade_warnings(margins: CascadeMargins) -> tuple[str, ...]:
    """Where a cascade's margins fall short of the common bounds, each named by its break
    point, and a bandwidth separation below :data:`MIN_BANDWIDTH_RATIO`.

    The stern plane and the inner loop are checked by
    :func:`~auvdepth.analysis.frequency.margin_warnings` (gain margin 2, phase margin
    30 deg, Ms 2; Astrom & Hagglund), the pitch command by :func:`break_point_warnings`.

    Examples
    --------
    >>> from auvdepth.models.vehicle import load_vehicle
    >>> from auvdepth.models.linear import build_linear_model
    >>> model = build_linear_model(load_vehicle("remus-100"))
    >>> g = CascadeGains(ControllerGains(kp=-0.5), ControllerGains(kp=-1.0, kd=-1.5))
    >>> for w in cascade_warnings(cascade_margins(model, g, input_delay=0.1)):
    ...     print(w)  # doctest: +ELLIPSIS
    stern plane: gain margin 0.7502 is above 1/2 (a gain reduction by the factor 1.333 ...
    stern plane: maximum sensitivity Ms 3.033 is above 2
    pitch command: gain margin 1.57 is below 2
    """
    out = [f"stern plane: {w}" for w in margin_warnings(margins.stern_plane)]
    out += [f"inner loop: {w}" for w in margin_warnings(margins.inner)]
    if margins.pitch_command is not None:
        out += [f"pitch command: {w}" for w in break_point_warnings(margins.pitch_command)]
    ratio = margins.bandwidth_ratio
    if ratio is not None and ratio < MIN_BANDWIDTH_RATIO:
        out.append(
            f"bandwidth separation w_c inner / w_c outer = {ratio:.3g} is below "
            f"{MIN_BANDWIDTH_RATIO:g}: the loops interact"
        )
    return tuple(out)
