"""Results of the nonlinear closed loop: the manoeuvre metrics and
:class:`NonlinearResult` (from :func:`auvdepth.simulation.nonlinear.simulate_nonlinear`, which
re-exports them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from auvdepth.errors import InputError
from auvdepth.models.controller import ControllerGains
from auvdepth.simulation.metrics import step_metrics
from auvdepth.textformat import json_number

FloatArray = NDArray[np.float64]


def _json_series(a: FloatArray) -> list[float | None]:
    return [v if math.isfinite(v) else None for v in a.tolist()]


@dataclass(frozen=True)
class NonlinearMetrics:
    """Manoeuvre metrics of a nonlinear run (the last depth command is the step analysed).

    Attributes
    ----------
    peak_pitch : float
        max |theta| [rad].
    peak_pitch_rate : float
        max |q| [rad/s].
    peak_heave_velocity : float
        max |w| [m/s].
    peak_stern_plane : float
        max |delta_s| applied [rad].
    time_in_saturation : float or None
        Time the controller commands more than the travel limit, |u_k| >= sat [s] (held
        intervals counted; with an actuator lag the plane itself only approaches the
        limit); None without a limit.
    time_rate_limited : float or None
        Time the rate limit clips the command [s]; None without a rate limit.
    settling_time : float or None
        From the last command until the depth stays within 2 % of the step size of the
        command [s]; None if it does not settle within the record or the step is zero.
    overshoot_percent : float or None
        Peak overshoot past the command, in percent of the step [%]; None for a zero step.
    rise_time : float or None
        10 % to 90 % rise time [s]; None if not reached.
    steady_state_error : float
        Command minus depth at the end of the record [m].
    """

    peak_pitch: float
    peak_pitch_rate: float
    peak_heave_velocity: float
    peak_stern_plane: float
    time_in_saturation: float | None
    time_rate_limited: float | None
    settling_time: float | None
    overshoot_percent: float | None
    rise_time: float | None
    steady_state_error: float

    def to_dict(self) -> dict[str, float | None]:
        """JSON-ready dictionary (None for undefined values), angles also in degrees."""
        d = {k: json_number(getattr(self, k)) for k in self.__dataclass_fields__}
        d["peak_pitch_deg"] = json_number(math.degrees(self.peak_pitch))
        d["peak_stern_plane_deg"] = json_number(math.degrees(self.peak_stern_plane))
        return d


def nonlinear_metrics(
    t: FloatArray,
    r: FloatArray,
    z: FloatArray,
    w: FloatArray,
    q: FloatArray,
    th: FloatArray,
    a: FloatArray,
    u: FloatArray,
    saturation: float,
    rate_band: float,
) -> NonlinearMetrics:
    # rise, settling (2 %), overshoot and offset of the last command step: as for the linear
    # simulator; the saturation time is the nonlinear record's own (on the command u_k)
    step = step_metrics(t, r, z)
    held = np.diff(t)
    in_sat = rate_limited = None
    if math.isfinite(saturation):
        in_sat = float(np.sum(held[np.abs(u[:-1]) >= saturation]))
    if math.isfinite(rate_band):
        prev = np.concatenate([[0.0], a])[: u.size - 1]  # a_{k-1}, a_{-1} = 0
        wanted = np.clip(u[:-1], -saturation, saturation)
        got = np.clip(wanted, prev - rate_band, prev + rate_band)
        rate_limited = float(np.sum(held[got != wanted]))
    return NonlinearMetrics(
        peak_pitch=float(np.max(np.abs(th))),
        peak_pitch_rate=float(np.max(np.abs(q))),
        peak_heave_velocity=float(np.max(np.abs(w))),
        peak_stern_plane=float(np.max(np.abs(a))),
        time_in_saturation=in_sat,
        time_rate_limited=rate_limited,
        settling_time=step.settling_time,
        overshoot_percent=step.overshoot_percent,
        rise_time=step.rise_time,
        steady_state_error=step.steady_state_error,
    )


def manoeuvre_metrics(
    time: ArrayLike,
    reference: ArrayLike,
    depth: ArrayLike,
    heave_velocity: ArrayLike,
    pitch: ArrayLike,
    pitch_rate: ArrayLike,
    stern_plane: ArrayLike,
    stern_plane_command: ArrayLike,
    *,
    saturation: float | None = None,
    rate_limit: float | None = None,
    actuator_time_constant: float = 0.0,
) -> NonlinearMetrics:
    """:class:`NonlinearMetrics` of the sampled series of any run with this actuator law.

    For measuring a linear run (:func:`auvdepth.simulation.linear.simulate`, same actuator) exactly
    as :func:`simulate_nonlinear` measures its own.

    Parameters
    ----------
    time : array_like
        Uniform sample times [s].
    reference, depth : array_like
        Depth command and depth [m].
    heave_velocity, pitch, pitch_rate : array_like
        w [m/s], theta [rad], q [rad/s].
    stern_plane, stern_plane_command : array_like
        Applied angle and controller output [rad].
    saturation : float, optional
        Travel limit [rad]; None or ``math.inf`` for none.
    rate_limit : float, optional
        Rate limit [rad/s]; None for none.
    actuator_time_constant : float
        Actuator lag [s] (the rate limit acts on the lag's input).

    Examples
    --------
    >>> t = np.arange(5) * 0.5
    >>> m = manoeuvre_metrics(t, np.ones(5), t / 2, 0 * t, 0 * t, 0 * t, 0 * t + 0.1,
    ...                       0 * t + 0.2, saturation=0.2)
    >>> m.time_in_saturation, m.steady_state_error
    (2.0, 0.0)
    """
    t = np.asarray(time, dtype=float).reshape(-1)
    arrays = [
        np.asarray(a, dtype=float).reshape(-1)
        for a in (
            reference,
            depth,
            heave_velocity,
            pitch_rate,
            pitch,
            stern_plane,
            stern_plane_command,
        )
    ]
    if t.size < 2 or any(a.shape != t.shape for a in arrays):
        raise InputError("the series must be 1-D arrays of the length of time, at least 2")
    sat = math.inf if saturation is None else float(saturation)
    band = math.inf
    if rate_limit is not None:
        dt = float(t[1] - t[0])
        tau = float(actuator_time_constant)
        beta = -math.expm1(-dt / tau) if tau > 0.0 else 1.0
        band = rate_limit * dt / beta
    r, z, w, q, th, a, u = arrays
    return nonlinear_metrics(t, r, z, w, q, th, a, u, sat, band)


@dataclass(frozen=True)
class NonlinearResult:
    """Time series and metrics of one nonlinear closed-loop run.

    Series are sampled at ``time`` (t_k = k dt); inputs are held over [t_k, t_{k+1}).

    Attributes
    ----------
    time : ndarray
        [s].
    reference : ndarray
        Depth command [m].
    depth : ndarray
        z [m], positive down.
    stern_plane : ndarray
        Actuator output delta_s (after travel limit, rate limit and lag; before the
        input delay) [rad].
    stern_plane_command : ndarray
        Controller output [rad].
    heave_velocity, pitch, pitch_rate : ndarray
        w [m/s], theta [rad], q [rad/s].
    method : str
        Integration method and its settings, e.g. ``'rk4'`` or
        ``'solve_ivp(DOP853, rtol=1e-10, atol=1e-12)'``.
    diverged : bool
        True if the run stopped early (non-finite state, |theta| >= 90 deg or
        |w| >= 10 u0); the series end at the last valid sample.
    messages : tuple of str
    metrics : NonlinearMetrics
    vehicle, convention : str
    speed : float
        u0 [m/s].
    dt : float
        Sample and integration step [s].
    extra_delay : float
        Input delay [s].
    saturation : float or None
        Travel limit used [rad]; None for none.
    rate_limit : float or None
        [rad/s].
    actuator_time_constant : float
        [s].
    gains : ControllerGains
    terms : tuple of str
        The model's nonlinear terms.
    backend : str
        ``'numba'`` or ``'python'``: which implementation of the loop ran (see
        :data:`BACKENDS`; always ``'python'`` for ``method='solve_ivp'``).
    """

    time: FloatArray
    reference: FloatArray
    depth: FloatArray
    stern_plane: FloatArray
    stern_plane_command: FloatArray
    heave_velocity: FloatArray
    pitch: FloatArray
    pitch_rate: FloatArray
    method: str
    diverged: bool
    messages: tuple[str, ...]
    metrics: NonlinearMetrics
    vehicle: str
    convention: str
    speed: float
    dt: float
    extra_delay: float
    saturation: float | None
    rate_limit: float | None
    actuator_time_constant: float
    gains: ControllerGains
    terms: tuple[str, ...] = ()
    backend: str = "python"

    def to_dict(self, include_series: bool = False) -> dict[str, Any]:
        """JSON-ready dictionary (no NaN or Inf: None); the series only if asked for."""
        d: dict[str, Any] = {
            "vehicle": self.vehicle,
            "convention": self.convention,
            "speed": self.speed,
            "method": self.method,
            "backend": self.backend,
            "dt": self.dt,
            "t_end": float(self.time[-1]),
            "extra_delay": self.extra_delay,
            "saturation": json_number(self.saturation),
            "saturation_deg": None
            if self.saturation is None
            else json_number(math.degrees(self.saturation)),
            "rate_limit": json_number(self.rate_limit),
            "actuator_time_constant": self.actuator_time_constant,
            "gains": self.gains.to_dict(),
            "diverged": self.diverged,
            "messages": list(self.messages),
            "terms": list(self.terms),
            "metrics": self.metrics.to_dict(),
        }
        if include_series:
            d["series"] = {
                name: _json_series(getattr(self, name))
                for name in (
                    "time",
                    "reference",
                    "depth",
                    "stern_plane",
                    "stern_plane_command",
                    "heave_velocity",
                    "pitch",
                    "pitch_rate",
                )
            }
        return d
