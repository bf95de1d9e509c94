"""Step-response and effort metrics of a sampled depth record.

:class:`StepMetrics` holds rise time, 2 % settling time, overshoot, peak stern-plane angle,
IAE, ISE, steady-state error, time in saturation and disturbance recovery time;
:func:`step_metrics` computes them from sampled series (crossing times interpolated
linearly between samples) with the streaming accumulator that the batched simulator runs
inside its loop (:func:`auvdepth.simulation.loop.metrics_update`): one definition.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from auvdepth.errors import InputError
from auvdepth.jit import numba_available
from auvdepth.simulation.loop import MetricSettings, record_metrics, record_metrics_compiled
from auvdepth.simulation.zoh import GRID_TOLERANCE
from auvdepth.textformat import json_number
from auvdepth.validation import finite, positive

__all__ = ["StepMetrics", "step_metrics"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class StepMetrics:
    """Step-response and effort metrics of a depth manoeuvre.

    Attributes
    ----------
    rise_time : float or None
        10 % to 90 % rise time of the last command step [s]; None if not reached.
    settling_time : float or None
        Time from the step until the depth stays within 2 % of the step size around the
        commanded depth [s]; None if it does not settle within the record.
    overshoot_percent : float or None
        Peak overshoot past the commanded depth, in percent of the step size [%].
    peak_stern_plane : float or None
        Largest applied stern-plane magnitude [rad].
    iae, ise : float
        Integral of |e| [m s] and of e^2 [m^2 s] over the record, e = command - depth
        (trapezoidal rule on the samples).
    steady_state_error : float
        Command minus depth at the end of the record [m].
    time_in_saturation : float or None
        Time the applied stern-plane angle spends at its travel limit [s] (each sample's
        held interval is counted); None without a limit.
    recovery_time : float or None
        After a load disturbance: time from its onset until the depth stays within 2 % of
        the peak deviation from its final value [s]; None without a disturbance.
    """

    rise_time: float | None
    settling_time: float | None
    overshoot_percent: float | None
    peak_stern_plane: float | None
    iae: float
    ise: float
    steady_state_error: float
    time_in_saturation: float | None
    recovery_time: float | None = None

    @property
    def peak_stern_plane_deg(self) -> float | None:
        """Largest applied stern-plane magnitude [deg]."""
        return None if self.peak_stern_plane is None else math.degrees(self.peak_stern_plane)

    def to_dict(self) -> dict[str, float | None]:
        """JSON-ready dictionary; undefined or non-finite values are None."""
        return {
            "rise_time": json_number(self.rise_time),
            "settling_time": json_number(self.settling_time),
            "overshoot_percent": json_number(self.overshoot_percent),
            "peak_stern_plane": json_number(self.peak_stern_plane),
            "peak_stern_plane_deg": json_number(self.peak_stern_plane_deg),
            "iae": json_number(self.iae),
            "ise": json_number(self.ise),
            "steady_state_error": json_number(self.steady_state_error),
            "time_in_saturation": json_number(self.time_in_saturation),
            "recovery_time": json_number(self.recovery_time),
        }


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
