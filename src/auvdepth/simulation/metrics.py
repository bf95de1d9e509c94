"""Step-response and effort metrics of a depth manoeuvre: one definition, streamed.

:func:`metrics_update` adds one sample to the accumulators of a run (or of an array of
lanes) and :func:`metrics_finish` gives the metrics from them at the end; every
simulator's loop streams them, and :func:`step_metrics` runs the same law over a stored
record (crossing times interpolated linearly between samples). :class:`StepMetrics` holds
rise time, 2 % settling time, overshoot, peak stern-plane angle, IAE, ISE, steady-state
error, time in saturation and disturbance recovery time; :class:`NonlinearMetrics` the
manoeuvre measures of :func:`manoeuvre_metrics` (peak pitch, time at the limits, ...).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from auvdepth.errors import InputError
from auvdepth.jit import compiled, jitable, numba_available, select
from auvdepth.simulation.zoh import GRID_TOLERANCE
from auvdepth.textformat import json_degrees, json_number
from auvdepth.validation import finite, positive

__all__ = [
    "METRIC_NAMES",
    "N_ACCUMULATORS",
    "MetricSettings",
    "NonlinearMetrics",
    "StepMetrics",
    "last_change",
    "manoeuvre_metrics",
    "metric_settings",
    "metrics_finish",
    "metrics_start",
    "metrics_update",
    "nonlinear_metrics",
    "record_metrics",
    "saturation_time",
    "step_metrics",
    "step_result",
]


#: Per-run metrics, in the order of :func:`metrics_finish`'s output.
METRIC_NAMES: tuple[str, ...] = (
    "rise_time",
    "settling_time",
    "overshoot_percent",
    "peak_stern_plane",
    "iae",
    "ise",
    "steady_state_error",
    "time_in_saturation",
)

_RISE, _SETTLE, _OVERSHOOT, _PEAK, _IAE, _ISE, _SSE, _SAT = range(8)

# streaming accumulators (beyond the ones named above)
_Y0, _QPREV, _T10, _T90, _QMAX, _JOUT, _DOUT, _DAFTER = range(8, 16)

_AEPREV, _SEPREV, _ATLIMIT = range(16, 19)

N_ACCUMULATORS = 19


class MetricSettings(NamedTuple):
    """What :func:`metrics_update` measures: the step at ``step_index`` to ``final``."""

    step_index: int
    initial: float  # depth before the step [m]; NaN: the depth at the step
    final: float  # target [m]
    band: float  # settling band, fraction of the step [-]
    saturation_threshold: float  # |a| at or above this counts as saturated [rad]
    # rise, settling and overshoot from the samples before this one (a load's onset)
    end_index: int = sys.maxsize


def metric_settings(
    time: FloatArray,
    step_time: float,
    final: float,
    saturation: float,
    initial: float = math.nan,
    band: float = 0.02,
    end_time: float | None = None,
) -> MetricSettings:
    """The :class:`MetricSettings` of the step at ``step_time`` [s] (the first of the
    samples ``time`` at or after it, within GRID_TOLERANCE of a sample) to ``final`` [m];
    the applied angle counts as at the travel limit ``saturation`` [rad] (inf: none) within
    1e-9 of it. A load that starts at ``end_time`` [s] after the step ends the record of
    its rise time, settling time and overshoot."""
    k0 = _sample_index(time, step_time)
    ke = time.size if end_time is None else _sample_index(time, end_time)
    threshold = saturation * (1.0 - 1e-9) if math.isfinite(saturation) else math.inf
    end = ke if k0 < ke < time.size else sys.maxsize
    return MetricSettings(min(k0, time.size - 1), initial, final, band, threshold, end)


def _sample_index(time: FloatArray, t: float) -> int:
    # the first sample at or after t (within GRID_TOLERANCE of a sample), time.size if none
    t_tol = GRID_TOLERANCE * (time[1] - time[0]) if time.size > 1 else 0.0
    return int(np.searchsorted(time, t - t_tol))


@jitable
def metrics_start(m: Any) -> None:
    """Reset the accumulators ``m`` (shape (N_ACCUMULATORS,) or (N_ACCUMULATORS, lanes))."""
    m[:] = 0.0
    m[_T10] = np.nan
    m[_T90] = np.nan
    m[_QMAX] = -np.inf
    m[_JOUT] = -1.0


@jitable(inline=True)
def _crossing(
    m: Any,
    i: Any,
    slot: int,
    level: Any,
    q: Any,
    on: Any,
    first: bool,
    t: float,
    t0: float,
    inverse: Any,
) -> None:
    # the first time q reaches ``level`` [m] (while ``on``), interpolated linearly between
    # samples (``inverse``: 1 / (q_k - q_{k-1}), shared by the levels)
    at = select(first, t, t0 + (t - t0) * (level - m[_QPREV, i]) * inverse)
    m[slot, i] = select(on & (m[slot, i] != m[slot, i]) & (q >= level), at, m[slot, i])


@jitable(inline=True)
def metrics_update(
    m: Any, i: Any, ms: MetricSettings, k: int, t: float, t_prev: float, y: Any, e: Any, a: Any
) -> None:
    """Add sample k of lane ``i`` at time ``t`` [s] (the previous at ``t_prev``): depth
    ``y`` [m], error ``e`` = command - depth [m], applied angle ``a`` [rad].

    Every accumulator is written on every sample (a value selected, no branch on the lane's
    data), so that compiled code can run it over many lanes at once.
    """
    h = t - t_prev
    ae = np.abs(e)
    se = e * e
    m[_IAE, i] += h * (ae + m[_AEPREV, i])
    m[_ISE, i] += h * (se + m[_SEPREV, i])
    m[_AEPREV, i] = ae
    m[_SEPREV, i] = se
    m[_SSE, i] = e
    aa = np.abs(a)
    m[_PEAK, i] = np.maximum(m[_PEAK, i], aa)
    m[_SAT, i] += h * m[_ATLIMIT, i]
    m[_ATLIMIT, i] = select(aa >= ms.saturation_threshold, 1.0, 0.0)
    first = k == ms.step_index  # the step's sample: the start of the measured response
    on = (k >= ms.step_index) & (k < ms.end_index)
    y0 = select(first, select(ms.initial != ms.initial, y, ms.initial + 0.0 * y), m[_Y0, i])
    m[_Y0, i] = y0
    # the progress, in metres along the step (no division): q from 0 at the start to |size|
    # at the target
    size = ms.final - y0
    q = select(size < 0.0, y0 - y, y - y0)
    span = np.abs(size)
    dq = q - m[_QPREV, i]
    inverse = 1.0 / select(dq == 0.0, 1.0, dq)
    _crossing(m, i, _T10, 0.1 * span, q, on, first, t, t_prev, inverse)
    _crossing(m, i, _T90, 0.9 * span, q, on, first, t, t_prev, inverse)
    m[_QMAX, i] = select(on, np.maximum(m[_QMAX, i], q), m[_QMAX, i])
    dev = np.abs(q - span)
    out_of_band = dev > ms.band * span
    outside = on & out_of_band
    after = on & np.logical_not(out_of_band) & (m[_JOUT, i] == k - 1)
    m[_DAFTER, i] = select(after, dev, m[_DAFTER, i])
    m[_JOUT, i] = select(outside, k, m[_JOUT, i])
    m[_DOUT, i] = select(outside, dev, m[_DOUT, i])
    m[_QPREV, i] = select(on, q, m[_QPREV, i])


def metrics_finish(m: FloatArray, ms: MetricSettings, n: int, time: FloatArray) -> FloatArray:
    """The METRIC_NAMES of each lane (columns of the accumulators ``m``) after ``n`` samples
    at ``time`` [s], shape (lanes, 8) (NaN: undefined).

    Rise time 10-90 %, 2 % settling time (from the step until the depth stays in the band,
    interpolated), overshoot [%], peak |a| [rad], IAE [m s] and ISE [m^2 s] by the
    trapezoidal rule, final error [m], time at the travel limit [s]; the first three from
    the samples before ``ms.end_index``.
    """
    n_on = min(n, ms.end_index)
    t_step = time[min(ms.step_index, n - 1)]
    span = np.abs(ms.final - m[_Y0])
    defined = (span != 0.0) & (n_on - ms.step_index >= 2)
    out = np.full((m.shape[1], len(METRIC_NAMES)), np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        out[:, _RISE] = np.where(defined, m[_T90] - m[_T10], np.nan)
        # the band entered between the last sample outside it, j, and j + 1
        j = m[_JOUT].astype(np.int64)
        t_out, t_after = time[j], time[np.minimum(j + 1, n - 1)]
        den = m[_DOUT] - m[_DAFTER]
        frac = (m[_DOUT] - ms.band * span) / np.where(den == 0.0, 1.0, den)
        settle = np.where(j == n_on - 1, np.nan, t_out + (t_after - t_out) * frac)
        settle = np.where(j < 0, t_step, settle) - t_step
        out[:, _SETTLE] = np.where(defined, settle, np.nan)
        peak = m[_QMAX] / np.where(defined, span, 1.0)
        out[:, _OVERSHOOT] = np.where(defined, 100.0 * np.maximum(0.0, peak - 1.0), np.nan)
    out[:, _PEAK] = m[_PEAK]
    out[:, _IAE] = m[_IAE] / 2.0
    out[:, _ISE] = m[_ISE] / 2.0
    out[:, _SSE] = m[_SSE]
    if math.isfinite(ms.saturation_threshold):
        out[:, _SAT] = m[_SAT]
    return out


@jitable
def record_metrics(
    ms: MetricSettings, time: FloatArray, raw: FloatArray, y: FloatArray, a: FloatArray
) -> FloatArray:
    """The accumulators (N_ACCUMULATORS, 1) of a whole record, for :func:`metrics_finish`
    (``a`` may be empty: peak 0)."""
    m = np.empty((N_ACCUMULATORS, 1))
    metrics_start(m)
    n = time.shape[0]
    for k in range(n):
        ak = a[k] if a.shape[0] > 0 else 0.0
        metrics_update(
            m, 0, ms, k, time[k], time[k - 1] if k > 0 else time[0], y[k], raw[k] - y[k], ak
        )
    return m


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
        After a load disturbance: time from its onset until the depth is back at the
        command and stays within 2 % of the peak error after the onset [s]; None without a
        disturbance and when it does not recover (an offset remains, as under PD).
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
            "peak_stern_plane_deg": json_degrees(self.peak_stern_plane),
            "iae": json_number(self.iae),
            "ise": json_number(self.ise),
            "steady_state_error": json_number(self.steady_state_error),
            "time_in_saturation": json_number(self.time_in_saturation),
            "recovery_time": json_number(self.recovery_time),
        }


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
        d["peak_pitch_deg"] = json_degrees(self.peak_pitch)
        d["peak_stern_plane_deg"] = json_degrees(self.peak_stern_plane)
        return d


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
        Onset of a load disturbance [s], for the recovery time. A load after the step
        analysed limits the rise time, settling time and overshoot to the record before
        it (``None`` if the step has not settled by then).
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
    # fresh C-contiguous, writable copies: the compiled record_metrics then has one
    # signature (a strided or read-only array would compile another, seconds each)
    t = np.array(time, dtype=float).reshape(-1)
    r = np.array(reference, dtype=float).reshape(-1)
    y = np.array(depth, dtype=float).reshape(-1)
    if t.size < 1 or r.shape != t.shape or y.shape != t.shape:
        raise InputError("time, reference and depth must be non-empty 1-D arrays of one length")
    if np.any(np.diff(t) <= 0.0):
        raise InputError("time must be strictly increasing")
    band = positive("settling_band", settling_band)
    if step_time is None:
        step_time = last_change(t, r)
    y0 = math.nan if initial_value is None else finite("initial_value", initial_value)
    yf = float(r[-1]) if final_value is None else finite("final_value", final_value)
    a = np.zeros(0)
    if stern_plane is not None:
        a = np.array(stern_plane, dtype=float).reshape(-1)
        if a.shape != t.shape:
            raise InputError("stern_plane must have the length of time")
    limit = saturation if saturation is not None and a.size > 0 else math.inf
    ms = metric_settings(t, float(step_time), yf, limit, y0, band, disturbance_time)
    run = record_metrics_compiled if numba_available() else None
    with np.errstate(all="ignore"):  # inf and nan of a diverged record propagate
        values = metrics_finish((run or record_metrics)(ms, t, r, y, a), ms, t.size, t)[0]
    return step_result(values, t, r, y, ms, disturbance_time, stern_plane is not None)


def last_change(time: FloatArray, reference: FloatArray) -> float:
    """Time of the last change of ``reference`` [s] (the first sample if none)."""
    changes = np.flatnonzero(np.diff(reference) != 0.0)
    return float(time[int(changes[-1]) + 1] if changes.size else time[0])


def step_result(
    values: FloatArray,
    time: FloatArray,
    reference: FloatArray,
    depth: FloatArray,
    ms: MetricSettings,
    disturbance_time: float | None,
    peak: bool,
) -> StepMetrics:
    """The :class:`StepMetrics` of a record (``time``, ``reference``, ``depth``) from its
    METRIC_NAMES ``values`` under ``ms`` (``peak``: the stern plane was measured), with
    the recovery from a load that starts at ``disturbance_time`` [s]."""
    t, r, y = time, reference, depth
    kd = t.size if disturbance_time is None else _sample_index(t, float(disturbance_time))

    def opt(i: int) -> float | None:
        return None if math.isnan(values[i]) else float(values[i])

    recovery = None
    if kd < t.size - 1:
        # back to the command and staying there: within 2 % of the peak error after the
        # onset; None while an offset remains (PD under a constant load)
        dev = np.abs(r[kd:] - y[kd:])
        peak_dev = float(np.max(dev))
        if peak_dev == 0.0:
            recovery = 0.0
        elif math.isfinite(peak_dev):
            rec = _settle_time(t[kd:], dev, ms.band * peak_dev)
            recovery = None if rec is None else rec - float(disturbance_time)  # type: ignore[arg-type]
    return StepMetrics(
        rise_time=opt(0),
        settling_time=opt(1),
        overshoot_percent=opt(2),
        peak_stern_plane=float(values[3]) if peak else None,
        iae=float(values[4]),
        ise=float(values[5]),
        steady_state_error=float(values[6]),
        time_in_saturation=opt(7) if math.isfinite(ms.saturation_threshold) else None,
        recovery_time=recovery,
    )


def saturation_time(
    time: ArrayLike, command: ArrayLike, saturation: float, *, start_time: float | None = None
) -> float:
    """Time the controller commands the travel limit or more, |u_k| >= sat [s].

    Parameters
    ----------
    time : array_like
        Sample times t_k [s], increasing.
    command : array_like
        The controller output u_k [rad], held over [t_k, t_{k+1}).
    saturation : float
        Travel limit [rad] (``math.inf``: never reached).
    start_time : float, optional
        Count only the intervals with t_k >= ``start_time`` [s] (default: the whole record).

    Returns
    -------
    float
        The summed length of the held intervals at the limit [s] (the last sample, which
        holds nothing, does not count).

    Examples
    --------
    >>> saturation_time([0.0, 0.5, 1.0, 1.5], [0.3, 0.1, 0.2, 0.2], 0.2)
    1.0
    >>> saturation_time([0.0, 0.5, 1.0, 1.5], [0.3, 0.1, 0.2, 0.2], 0.2, start_time=0.5)
    0.5
    """
    t = np.asarray(time, dtype=float).reshape(-1)
    u = np.asarray(command, dtype=float).reshape(-1)
    at = np.abs(u[:-1]) >= saturation
    if start_time is not None:
        at &= t[:-1] >= start_time
    return float(np.sum(np.diff(t)[at]))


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
    step: StepMetrics | None = None,
) -> NonlinearMetrics:
    # rise, settling (2 %), overshoot and offset of the last command step: as for the linear
    # simulator (``step``: already measured); the saturation time is the nonlinear record's
    # own (on the command u_k)
    step = step_metrics(t, r, z) if step is None else step
    held = np.diff(t)
    in_sat = rate_limited = None
    if math.isfinite(saturation):
        in_sat = saturation_time(t, u, saturation)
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


record_metrics_compiled = compiled(record_metrics)
