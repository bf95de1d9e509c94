"""Inputs and settings of the sampled-data depth loop.

The loop's exogenous inputs, shared by the single-loop simulator
(:func:`auvdepth.simulation.linear.simulate`), the batched one (:mod:`auvdepth.simulation.batch`)
and the
observer-based loop: the depth command (a step or a sequence of (time, depth) commands,
optionally pre-filtered, sampled exactly), an input-referred load disturbance with its
exact per-sample response, and the validation of a run's settings into the per-sample
controller and actuator coefficients (:func:`setup_run`). SI units and radians.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from auvdepth.errors import InputError
from auvdepth.models.controller import ControllerGains
from auvdepth.simulation.loop import ANTI_WINDUP_CODES, LoopCoefficients
from auvdepth.simulation.zoh import GRID_TOLERANCE, expm, split_delay
from auvdepth.validation import (
    DELAY,
    DEPTH,
    LOAD,
    LOAD_RATE,
    MAX_SAMPLES,
    RATE_LIMIT,
    SAMPLE_TIME,
    STERN_PLANE_LIMIT,
    TIME_CONSTANT,
    TIME_SPAN,
    check_samples,
    positive,
    shorten,
)

__all__ = [
    "LoadDisturbance",
    "Reference",
    "RunSetup",
    "command_sequence",
    "load_increments",
    "loop_coefficients",
    "setup_run",
]

Reference = float | Sequence[tuple[float, float]]
FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------- inputs


@dataclass(frozen=True)
class LoadDisturbance:
    """An input-referred load: an equivalent stern-plane angle added to the plant input.

    Sign: a positive load acts like a positive stern-plane angle, i.e. it drives the depth z
    (positive down) deeper. With a PD controller the loop then settles ``magnitude / kp``
    deeper than the reference (steady-state error reference - depth = -magnitude / kp);
    integral action removes the offset. A buoyancy trim is expressed this way by dividing
    the depth rate it causes by the plant's integrating gain K.

    Parameters
    ----------
    kind : {'constant', 'step', 'ramp'}
        ``'constant'``: ``magnitude`` from t = 0. ``'step'``: ``magnitude`` from
        ``start_time``. ``'ramp'``: ``magnitude + ramp_rate (t - start_time)`` from
        ``start_time`` (a slowly varying load). Zero before the start.
    magnitude : float
        Load, or the ramp's initial value [rad], at most 90 deg in magnitude
        (:data:`~auvdepth.validation.LOAD`).
    start_time : float
        Onset time [s], in [0, 1e6] s (must be 0 for ``'constant'``).
    ramp_rate : float
        Slope of a ramp [rad/s], at most 90 deg/s in magnitude (must be 0 for the other
        kinds).

    Examples
    --------
    >>> LoadDisturbance.ramp(0.01, start_time=5.0).value([4.0, 7.0]).tolist()
    [0.0, 0.02]
    """

    kind: Literal["constant", "step", "ramp"] = "step"
    magnitude: float = 0.0
    start_time: float = 0.0
    ramp_rate: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("constant", "step", "ramp"):
            raise InputError(
                f"disturbance kind must be 'constant', 'step' or 'ramp', got {self.kind!r}"
            )
        object.__setattr__(self, "magnitude", LOAD.check("disturbance magnitude", self.magnitude))
        object.__setattr__(
            self,
            "start_time",
            TIME_SPAN.allowing_zero().check("disturbance start_time", self.start_time),
        )
        object.__setattr__(
            self, "ramp_rate", LOAD_RATE.check("disturbance ramp_rate", self.ramp_rate)
        )
        if self.kind == "constant" and self.start_time != 0.0:
            raise InputError(
                "a 'constant' load acts from t = 0; use kind='step' for a later onset"
            )
        if self.kind != "ramp" and self.ramp_rate != 0.0:
            raise InputError(f"ramp_rate is only used by kind='ramp', not {self.kind!r}")

    @classmethod
    def constant(cls, magnitude: float) -> LoadDisturbance:
        """A load ``magnitude`` [rad] acting from t = 0."""
        return cls("constant", magnitude)

    @classmethod
    def step(cls, magnitude: float, start_time: float) -> LoadDisturbance:
        """A load ``magnitude`` [rad] switched on at ``start_time`` [s]."""
        return cls("step", magnitude, start_time)

    @classmethod
    def ramp(
        cls, ramp_rate: float, start_time: float = 0.0, magnitude: float = 0.0
    ) -> LoadDisturbance:
        """A load ``magnitude + ramp_rate (t - start_time)`` [rad] from ``start_time`` [s]."""
        return cls("ramp", magnitude, start_time, ramp_rate)

    def value(self, t: ArrayLike) -> FloatArray:
        """The load [rad] at times ``t`` [s]."""
        tt = np.asarray(t, dtype=float)
        on = tt >= self.start_time
        v = np.where(on, self.magnitude + self.ramp_rate * (tt - self.start_time), 0.0)
        return np.asarray(v, dtype=float)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary: magnitude [rad], start_time [s], ramp_rate [rad/s]."""
        return {
            "kind": self.kind,
            "magnitude": self.magnitude,
            "start_time": self.start_time,
            "ramp_rate": self.ramp_rate,
        }


def command_sequence(reference: Reference) -> list[tuple[float, float]]:
    """The (time [s], depth [m]) commands of a step size or a command sequence, checked.

    Times in [0, 1e6] s, strictly increasing; depths at most 1e4 m in magnitude
    (:data:`~auvdepth.validation.DEPTH`).
    """
    if isinstance(reference, (int, float, np.floating, np.integer)):
        return [(0.0, DEPTH.check("reference", reference))]
    try:
        items = [(float(t), float(z)) for t, z in reference]
    except (TypeError, ValueError):
        raise InputError(
            "reference must be a step size [m] or a sequence of (time [s], depth [m]) pairs"
        ) from None
    if not items:
        raise InputError("reference sequence is empty; give at least one (time, depth) pair")
    for t, z in items:
        TIME_SPAN.allowing_zero().check("reference command time", t)
        DEPTH.check("reference command depth", z)
    times = [t for t, _ in items]
    if any(b <= a for a, b in itertools.pairwise(times)):
        first = next(b for a, b in itertools.pairwise(times) if b <= a)
        raise InputError(
            f"reference command times must be strictly increasing, got {shorten(first)} s "
            f"after a later or equal time ({len(times)} commands)"
        )
    return items


def reference_samples(
    commands: list[tuple[float, float]],
    time: FloatArray,
    dt: float,
    prefilter_time: float | None,
    prefilter_order: int,
) -> tuple[FloatArray, FloatArray]:
    """Sampled command r(t_k) and the exactly pre-filtered reference at t_k."""
    raw = np.zeros_like(time)
    filtered = np.zeros_like(time)
    previous = 0.0  # the vehicle starts at rest at z = 0, which is the command before t_0
    for t_i, z_i in commands:
        jump = z_i - previous
        previous = z_i
        first = math.ceil(t_i / dt - GRID_TOLERANCE)
        raw[first:] += jump
        if prefilter_time is None:
            filtered[first:] += jump
        else:
            tau = np.maximum(time - t_i, 0.0) / prefilter_time
            if prefilter_order == 1:
                filtered += jump * -np.expm1(-tau)
            else:
                filtered += jump * (1.0 - (1.0 + tau) * np.exp(-tau))
    return raw, filtered


def _ramp_response(A: FloatArray, B: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
    """Forced response over [0, h] from x = 0 to u(s) = m + rho s: x(h) = g_m m + g_rho rho."""
    nx = A.shape[0]
    m = np.zeros((nx + 2, nx + 2))
    m[:nx, :nx] = A * h
    m[:nx, nx] = B * h
    m[nx, nx + 1] = h
    e = expm(m)
    return e[:nx, nx], e[:nx, nx + 1]


def load_increments(
    A: FloatArray,
    B: FloatArray,
    dt: float,
    delay: float,
    n_steps: int,
    start_time: float,
    magnitude: float,
    ramp_rate: float,
) -> FloatArray:
    """Exact per-step forced response of a delayed load, shape (n_steps, nx).

    The load magnitude + ramp_rate (t - start_time) [input unit] acts from ``start_time``
    [s] (zero before), through the input delay [s]; row k is its contribution to x_{k+1}.
    """
    delta = np.zeros((n_steps, A.shape[0]))
    t_on = start_time + delay  # the load reaches the rational plant here
    steps, frac = split_delay(t_on, dt)
    j, f = int(steps), float(frac)
    if j >= n_steps:
        return delta
    if f > 0.0:  # onset inside step j: only the part after the onset contributes
        g_m, g_rho = _ramp_response(A, B, (1.0 - f) * dt)
        delta[j] = g_m * magnitude + g_rho * ramp_rate
        j += 1
    if j < n_steps:
        g_m, g_rho = _ramp_response(A, B, dt)
        start_values = magnitude + ramp_rate * (np.arange(j, n_steps) * dt - t_on)
        delta[j:] = np.outer(start_values, g_m) + g_rho * ramp_rate
    if not math.isfinite(float(np.max(np.abs(delta)))):
        raise InputError("the load's response overflows; give a smaller load or a shorter run")
    return delta


# --------------------------------------------------------------------------- settings


def loop_coefficients(
    gains: ControllerGains,
    dt: float,
    derivative_on: str = "measurement",
    saturation: float | None = None,
    rate_limit: float | None = None,
    actuator_time_constant: float = 0.0,
    anti_windup: str = "back_calculation",
    tracking_time: float | None = None,
    limit_on: str = "command",
    observer: Any = None,
) -> LoopCoefficients:
    """The discrete coefficients of the law for sample time ``dt`` [s].

    ``saturation`` [rad] and ``rate_limit`` [rad/s] are None for none;
    ``actuator_time_constant`` [s] is 0 for none; ``limit_on`` is ``'command'`` (the travel
    limit clips the command before the lag) or ``'state'`` (it clips the actuator's state,
    as MSS DSRV.py and remus100.py do); ``observer`` is a discretised disturbance observer
    (:func:`auvdepth.simulation.observer.discretize_observer`) or None.
    """
    tf = gains.derivative_filter_time
    alpha = math.exp(-dt / tf) if tf > 0.0 else 0.0
    beta = -math.expm1(-dt / actuator_time_constant) if actuator_time_constant > 0.0 else 1.0
    tracking_gain = 0.0
    if gains.ki != 0.0 and anti_windup == "back_calculation":
        if tracking_time is None:
            if gains.kp <= 0.0:
                raise InputError(
                    "give tracking_time [s] for back-calculation anti-windup; the default "
                    "(Ti = kp/ki, sqrt(Ti Td) with derivative action) needs kp > 0"
                )
            ti = abs(gains.kp / gains.ki)
            tracking_time = math.sqrt(ti * gains.kd / gains.kp) if gains.kd > 0.0 else ti
        tracking_gain = min(dt / tracking_time, 1.0) if tracking_time > 0.0 else 1.0
    on_state = limit_on == "state"
    band = math.inf if rate_limit is None else rate_limit * dt / (1.0 if on_state else beta)
    ob = (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0) if observer is None else observer.coefficients
    return LoopCoefficients(
        kp=gains.kp,
        ki_dt=gains.ki * dt,
        d_alpha=alpha,
        d_gain=gains.kd * (1.0 - alpha) / dt,
        on_error=derivative_on == "error",
        anti_windup=ANTI_WINDUP_CODES[anti_windup if gains.ki != 0.0 else "none"],
        tracking_gain=tracking_gain,
        saturation=math.inf if saturation is None else saturation,
        rate_band=band,
        beta=beta,
        limit_on_state=on_state,
        observer=observer is not None,
        ob_y_pole=ob[0],
        ob_y_prev=ob[1],
        ob_y_now=ob[2],
        ob_inv_gain_tc=ob[3],
        ob_u_pole=ob[4],
        ob_h0=ob[5],
        ob_h1=ob[6],
        ob_delay_steps=0 if observer is None else observer.delay_steps,
    )


@dataclass(frozen=True)
class RunSetup:
    """Validated settings of a run, shared by :func:`simulate` and the batched simulator."""

    dt: float
    saturation: float | None
    extra_delay: float
    n_steps: int
    time: FloatArray
    commands: list[tuple[float, float]]
    raw_reference: FloatArray
    reference: FloatArray
    coeffs: LoopCoefficients
    divergence_bound: float
    messages: tuple[str, ...]


def setup_run(
    gains: ControllerGains,
    *,
    t_end: float,
    dt: float,
    reference: Reference,
    saturation: float | None,
    rate_limit: float | None,
    actuator_time_constant: float,
    derivative_on: str,
    extra_delay: float,
    prefilter_time: float | None,
    prefilter_order: int,
    anti_windup: str,
    tracking_time: float | None,
    divergence_bound: float | None,
    limit_on: str = "command",
    observer: Any = None,
) -> RunSetup:
    """Check the settings of a run (see :func:`simulate`) and sample the reference.

    Every number is checked against its bounds in :mod:`auvdepth.validation`: ``t_end`` in
    (0, 1e6] s, ``dt`` in [1e-6, 60] s and t_end / dt at most
    :data:`~auvdepth.validation.MAX_SAMPLES` = 10^7 samples (about 1.6 GB), the travel
    limit in (0, 90] deg (or None / inf for none), the rate limit in (0, 1e5] deg/s, the
    time constants in [1e-6, 1e4] s (the actuator lag 0 for none), ``extra_delay`` in
    [0, 1e4] s and at most 10^7 samples, depths at most 1e4 m; each refusal is an
    :class:`~auvdepth.errors.InputError` naming the value, the range and the fix.
    """
    t_end = TIME_SPAN.check("t_end", t_end)
    dt = positive("dt", dt, "the sample time must be positive [s]")
    if dt > t_end * (1.0 + GRID_TOLERANCE):
        raise InputError(
            f"dt = {shorten(dt)} s is longer than t_end = {shorten(t_end)} s; nothing to "
            "simulate (give dt <= t_end)"
        )
    check_samples("t_end / dt", t_end, dt)
    dt = SAMPLE_TIME.check("dt", dt)
    if saturation is not None:
        if isinstance(saturation, (int, float)) and saturation == math.inf:
            saturation = None  # +inf means no travel limit
        else:
            saturation = STERN_PLANE_LIMIT.check("saturation", saturation)
    if rate_limit is not None:
        rate_limit = RATE_LIMIT.check("rate_limit", rate_limit)
    actuator_time_constant = TIME_CONSTANT.allowing_zero().check(
        "actuator_time_constant", actuator_time_constant
    )
    extra_delay = DELAY.check("extra_delay", extra_delay)
    check_samples("extra_delay / dt (the delay buffer)", extra_delay, dt)
    if derivative_on not in ("measurement", "error"):
        raise InputError(f"derivative_on must be 'measurement' or 'error', got {derivative_on!r}")
    if anti_windup not in ("back_calculation", "conditional", "none"):
        raise InputError(
            f"anti_windup must be 'back_calculation', 'conditional' or 'none', got {anti_windup!r}"
        )
    if prefilter_time is not None:
        prefilter_time = TIME_CONSTANT.check("prefilter_time", prefilter_time)
    if prefilter_order not in (1, 2):
        raise InputError(f"prefilter_order must be 1 or 2, got {prefilter_order!r}")
    if tracking_time is not None:
        tracking_time = TIME_CONSTANT.check("tracking_time", tracking_time)
    if not isinstance(gains, ControllerGains):
        raise InputError(f"gains must be a ControllerGains, got {type(gains).__name__}")

    messages: list[str] = []
    ratio = t_end / dt
    n_steps = round(ratio)
    if abs(ratio - n_steps) > GRID_TOLERANCE * max(1.0, ratio):
        n_steps = math.floor(ratio)
        messages.append(
            f"t_end = {t_end:g} s is not a multiple of dt = {dt:g} s; "
            f"the grid ends at {n_steps * dt:g} s"
        )
    if n_steps > MAX_SAMPLES:  # pragma: no cover - check_samples refused it above
        raise InputError(f"t_end / dt = {n_steps} samples is more than {MAX_SAMPLES}")
    time: FloatArray = np.arange(n_steps + 1, dtype=np.float64) * dt

    commands = command_sequence(reference)
    late = [t for t, _ in commands if t > time[-1]]
    if late:
        messages.append(f"{len(late)} depth command(s) after the end of the run are ignored")
        commands = [(t, z) for t, z in commands if t <= time[-1]] or [(0.0, 0.0)]
    raw_ref, ref = reference_samples(commands, time, dt, prefilter_time, prefilter_order)

    coeffs = loop_coefficients(
        gains,
        dt,
        derivative_on,
        saturation,
        rate_limit,
        actuator_time_constant,
        anti_windup,
        tracking_time,
        limit_on,
        observer,
    )
    if divergence_bound is None:
        divergence_bound = 1e6 * max(1.0, float(np.max(np.abs(raw_ref))))
    else:
        divergence_bound = positive("divergence_bound", divergence_bound)
    return RunSetup(
        dt=dt,
        saturation=saturation,
        extra_delay=extra_delay,
        n_steps=n_steps,
        time=time,
        commands=commands,
        raw_reference=raw_ref,
        reference=ref,
        coeffs=coeffs,
        divergence_bound=divergence_bound,
        messages=tuple(messages),
    )
