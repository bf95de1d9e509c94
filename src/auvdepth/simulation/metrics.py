"""Step-response and effort metrics of a sampled depth record.

:class:`StepMetrics` holds rise time, 2 % settling time, overshoot, peak stern-plane angle,
IAE, ISE, steady-state error, time in saturation and disturbance recovery time;
:func:`step_metrics` computes them from sampled series (crossing times interpolated
linearly between samples) with the streaming accumulator that the batched simulator runs
inside its loop (:func:`auvdepth.simulation.loop.metrics_update`): one definition.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from auvdepth.errors import InputError
from auvdepth.jit import numba_available
from auvdepth.simulation.loop import MetricSettings, record_metrics, record_metrics_compiled
from auvdepth.simulation.results import NonlinearMetrics, StepMetrics
from auvdepth.simulation.zoh import GRID_TOLERANCE
from auvdepth.validation import finite, positive

__all__ = ["manoeuvre_metrics", "nonlinear_metrics", "step_metrics"]

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------- metrics


def _settle_time(t: FloatArray, dev: FloatArray, band: float) -> float | None:
    """Time after which |dev| stays <= band (linear interpolation); None if it never does."""
    outside = np.flatnonzero(dev > band)
    if outside.size == 0:
        return float(t[0])
    j = int(outside[-1])
    if j == dev.size - 1:
        return None
    return float(t[j] + (t[j + 1] - t[j]) * (dev[j] - band) / (dev[j] - dev[j + 1]))


def step_metrics(
    time: ArrayLike,
    reference: ArrayLike,
    depth: ArrayLike,
    *,
    stern_plane: ArrayLike | None = None,
    saturation: float | None = None,
    step_time: float | None = None,
    initial_value: float | None = None,
    final_value: float | None = None,
    disturbance_time: float | None = None,
    settling_band: float = 0.02,
) -> StepMetrics:
    """Step-response metrics of a sampled depth record.

    Parameters
    ----------
    time : array_like
        Increasing sample times [s].
    reference : array_like
        Depth command at the samples [m].
    depth : array_like
        Depth at the samples [m].
    stern_plane : array_like, optional
        Applied stern-plane angle [rad], for the peak and the time in saturation.
    saturation : float, optional
        Stern-plane travel limit [rad], for the time in saturation.
    step_time : float, optional
        Time of the step analysed [s]. Default: the last change of ``reference`` (or the
        first sample if it never changes).
    initial_value : float, optional
        Depth before the step [m]. Default: the depth at ``step_time``.
    final_value : float, optional
        Target depth [m]. Default: the last reference sample.
    disturbance_time : float, optional
        Onset of a load disturbance [s], for the recovery time.
    settling_band : float
        Settling band as a fraction of the step size [-] (0.02 for 2 %).

    Returns
    -------
    StepMetrics

    Notes
    -----
    Crossing times are interpolated linearly between samples; for a smooth response the
    error is at most dt^2 max|y''| / (8 min|y'|) near the crossing.

    Examples
    --------
    >>> t = np.linspace(0.0, 10.0, 10001)
    >>> m = step_metrics(t, np.ones_like(t), 1.0 - np.exp(-t))
    >>> round(m.rise_time, 4), round(m.settling_time, 4)  # ln 9, ln 50
    (2.1972, 3.912)
    """
    t = np.asarray(time, dtype=float).reshape(-1)
    r = np.asarray(reference, dtype=float).reshape(-1)
    y = np.asarray(depth, dtype=float).reshape(-1)
    if t.size < 1 or r.shape != t.shape or y.shape != t.shape:
        raise InputError("time, reference and depth must be non-empty 1-D arrays of one length")
    if np.any(np.diff(t) <= 0.0):
        raise InputError("time must be strictly increasing")
    band = positive("settling_band", settling_band)
    t_tol = GRID_TOLERANCE * (t[1] - t[0]) if t.size > 1 else 0.0
    if step_time is None:
        changes = np.flatnonzero(np.diff(r) != 0.0)
        k0 = int(changes[-1]) + 1 if changes.size else 0
    else:
        k0 = int(np.searchsorted(t, float(step_time) - t_tol))
        k0 = min(k0, t.size - 1)
    y0 = math.nan if initial_value is None else finite("initial_value", initial_value)
    yf = float(r[-1]) if final_value is None else finite("final_value", final_value)
    a = np.zeros(0)
    if stern_plane is not None:
        a = np.asarray(stern_plane, dtype=float).reshape(-1)
        if a.shape != t.shape:
            raise InputError("stern_plane must have the length of time")
    limited = saturation is not None and math.isfinite(saturation) and a.size > 0
    threshold = saturation * (1.0 - 1e-9) if limited else math.inf  # type: ignore[operator]
    ms = MetricSettings(k0, y0, yf, band, threshold)
    run = record_metrics_compiled if numba_available() else None
    run = run or record_metrics
    with np.errstate(all="ignore"):  # inf and nan of a diverged record propagate
        vals = run(ms, t, r, y, a)

    def opt(i: int) -> float | None:
        return None if math.isnan(vals[i]) else float(vals[i])

    recovery = None
    if disturbance_time is not None:
        kd = int(np.searchsorted(t, float(disturbance_time) - t_tol))
        if kd < t.size - 1:
            dev = np.abs(y[kd:] - y[-1])
            peak_dev = float(np.max(dev))
            if peak_dev == 0.0:
                recovery = 0.0
            else:
                rec = _settle_time(t[kd:], dev, band * peak_dev)
                recovery = None if rec is None else rec - float(disturbance_time)
    return StepMetrics(
        rise_time=opt(0),
        settling_time=opt(1),
        overshoot_percent=opt(2),
        peak_stern_plane=None if stern_plane is None else float(vals[3]),
        iae=float(vals[4]),
        ise=float(vals[5]),
        steady_state_error=float(vals[6]),
        time_in_saturation=opt(7) if limited else None,
        recovery_time=recovery,
    )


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
