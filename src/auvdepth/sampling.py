"""Exact sampled-data discretisation and the per-sample loop kernel.

Two pieces shared by the single-loop simulator (:mod:`auvdepth.simulate`) and the batched
one (:mod:`auvdepth.batch`):

* the exact zero-order-hold (ZOH) discretisation of x' = A x + B u(t - delay) for any
  delay, whole or fractional in samples (:func:`discretize_delayed_zoh`);
* the discrete controller and actuator coefficients and the sequential loop over the
  samples (one controller update per sample), with the spectral radius of the linear
  sampled-data loop.

The update order documented in :func:`auvdepth.simulate.simulate` is implemented once
here (``_run_loop``); the batched kernels in :mod:`auvdepth.batch` follow it statement by
statement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from ._validation import non_negative, positive
from .controller import ControllerGains
from .errors import InputError, ModelError

__all__ = ["GRID_TOLERANCE", "DelayedZOH", "discretize_delayed_zoh"]

#: A delay or a time is taken to lie on the sample grid when it is within this fraction
#: of a sample of a grid point [-].
GRID_TOLERANCE: float = 1e-9

_MAX_STABILITY_STATES = 300

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------- discretisation


@dataclass(frozen=True)
class DelayedZOH:
    """Exact ZOH discretisation of x' = A x + B u(t - delay).

    With the input held at u_k on [t_k, t_k + dt) and delay = (n + f) dt, 0 <= f < 1,

        x_{k+1} = phi x_k + gamma0 u_{k-n} + gamma1 u_{k-n-1}

    (gamma1 = 0 when f = 0).

    Attributes
    ----------
    phi : ndarray, shape (nx, nx)
        e^{A dt} [-].
    gamma0, gamma1 : ndarray, shape (nx,)
        Input vectors of the two held input values acting inside one step
        [state unit / input unit].
    delay_steps : int
        n, whole samples of delay [-].
    delay_fraction : float
        f, the fractional part of the delay in samples [-].
    dt : float
        Sample time [s].
    """

    phi: FloatArray
    gamma0: FloatArray
    gamma1: FloatArray
    delay_steps: int
    delay_fraction: float
    dt: float

    @property
    def delay(self) -> float:
        """The represented delay (n + f) dt [s]."""
        return (self.delay_steps + self.delay_fraction) * self.dt


def _zoh(A: FloatArray, B: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
    """(e^{A h}, int_0^h e^{A s} ds B) from one matrix exponential."""
    nx = A.shape[0]
    m = np.zeros((nx + 1, nx + 1))
    m[:nx, :nx] = A * h
    m[:nx, nx] = B * h
    e = expm(m)
    return e[:nx, :nx], e[:nx, nx]


def _split_delay(delay: float, dt: float) -> tuple[int, float]:
    """delay = (n + f) dt, with f = 0 when delay is within GRID_TOLERANCE of a grid point."""
    ratio = delay / dt
    n = round(ratio)
    if abs(ratio - n) <= GRID_TOLERANCE * max(1.0, ratio):
        return int(n), 0.0
    n = math.floor(ratio)
    return int(n), ratio - n


def discretize_delayed_zoh(
    A: ArrayLike, B: ArrayLike, dt: float, delay: float = 0.0
) -> DelayedZOH:
    """Exact discretisation of a delayed linear plant driven by a zero-order hold.

    Parameters
    ----------
    A : array_like, shape (nx, nx)
        State matrix [1/s].
    B : array_like, shape (nx,)
        Input vector [state unit / (s input unit)].
    dt : float
        Sample time [s], > 0.
    delay : float
        Input delay [s], >= 0. Need not be a multiple of ``dt``.

    Returns
    -------
    DelayedZOH

    Notes
    -----
    Write delay = (n + f) dt. When f is zero (to a relative tolerance of
    ``GRID_TOLERANCE``), the delay is an n-sample buffer and gamma0 = int_0^dt e^{As} ds B.
    Otherwise the delayed held input switches from u_{k-n-1} to u_{k-n} at t_k + f dt, and
    the step integral splits in two (the modified z-transform; Åström & Wittenmark,
    *Computer-Controlled Systems*, 3rd ed., ch. 2, sampling of systems with time delay):

        gamma0 = int_0^{(1-f) dt} e^{As} ds B,
        gamma1 = e^{A (1-f) dt} int_0^{f dt} e^{As} ds B.

    Both are exact for a piecewise-constant input; no rounding of the delay is done.

    Examples
    --------
    >>> d = discretize_delayed_zoh([[0.0]], [1.47], dt=0.2, delay=0.5)
    >>> d.delay_steps, round(d.delay_fraction, 12)
    (2, 0.5)
    >>> float(d.gamma0[0] + d.gamma1[0])  # K dt for an integrator
    0.294
    """
    A_ = np.atleast_2d(np.asarray(A, dtype=float))
    B_ = np.asarray(B, dtype=float).reshape(-1)
    if A_.shape != (B_.size, B_.size):
        raise ModelError(f"A must be square and match B, got A {A_.shape} and B {B_.shape}")
    if not (np.all(np.isfinite(A_)) and np.all(np.isfinite(B_))):
        raise ModelError("A and B must be finite")
    dt = positive("dt", dt, "the sample time must be a positive number of seconds")
    delay = non_negative("delay", delay, "a negative delay is non-causal")
    n, f = _split_delay(delay, dt)
    if f == 0.0:
        phi, gamma0 = _zoh(A_, B_, dt)
        gamma1 = np.zeros_like(gamma0)
    else:
        phi_late, gamma0 = _zoh(A_, B_, (1.0 - f) * dt)
        phi_early, gamma_early = _zoh(A_, B_, f * dt)
        phi = phi_late @ phi_early
        gamma1 = phi_late @ gamma_early
    return DelayedZOH(
        phi=phi, gamma0=gamma0, gamma1=gamma1, delay_steps=n, delay_fraction=f, dt=dt
    )


def _ramp_response_vectors(
    A: FloatArray, B: FloatArray, h: float
) -> tuple[FloatArray, FloatArray]:
    """Forced response over [0, h] from x = 0 to u(s) = m + rho s: x(h) = g_m m + g_rho rho."""
    nx = A.shape[0]
    m = np.zeros((nx + 2, nx + 2))
    m[:nx, :nx] = A * h
    m[:nx, nx] = B * h
    m[nx, nx + 1] = h
    e = expm(m)
    return e[:nx, nx], e[:nx, nx + 1]


# --------------------------------------------------------------------------- controller


@dataclass(frozen=True)
class _LoopCoefficients:
    """Per-sample coefficients of the discrete controller and actuator (see :func:`simulate`)."""

    kp: float
    ki_dt: float  # ki dt
    d_alpha: float  # derivative filter pole e^{-dt/Tf}
    d_gain: float  # kd (1 - alpha) / dt
    derivative_on_error: bool
    anti_windup: str
    tracking_gain: float  # dt / Tt, capped at 1
    saturation: float  # inf for none
    rate_band: float  # rate_limit dt / beta, inf for none
    beta: float  # actuator lag: 1 - e^{-dt/Ta}, 1 for none


def _loop_coefficients(
    gains: ControllerGains,
    dt: float,
    derivative_on: str,
    saturation: float | None,
    rate_limit: float | None,
    actuator_time_constant: float,
    anti_windup: str,
    tracking_time: float | None,
) -> _LoopCoefficients:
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
        tracking_gain = min(dt / tracking_time, 1.0)
    return _LoopCoefficients(
        kp=gains.kp,
        ki_dt=gains.ki * dt,
        d_alpha=alpha,
        d_gain=gains.kd * (1.0 - alpha) / dt,
        derivative_on_error=derivative_on == "error",
        anti_windup=anti_windup if gains.ki != 0.0 else "none",
        tracking_gain=tracking_gain,
        saturation=math.inf if saturation is None else saturation,
        rate_band=math.inf if rate_limit is None else rate_limit * dt / beta,
        beta=beta,
    )


@dataclass
class _LoopOutput:
    states: FloatArray
    command: FloatArray
    applied: FloatArray
    last_sample: int
    diverged: bool


def _run_loop(
    disc: DelayedZOH,
    output_index: int,
    c: _LoopCoefficients,
    reference: FloatArray,
    delta: FloatArray | None,
    bound: float,
) -> _LoopOutput:
    """The sequential sampled-data loop over t_0 ... t_N (one controller update per sample).

    Per sample k: measure y_k, compute the command u_k, pass it through the actuator to the
    applied angle a_k, update the integral, then propagate the plant with the delayed held
    inputs a_{k-n}, a_{k-n-1} and the precomputed load response delta_k.
    """
    n_samples = reference.size
    nx = disc.phi.shape[0]
    n = disc.delay_steps
    offset = n + 1  # applied[offset + k] = a_k; zeros before t_0 (actuator at rest)
    states = np.zeros((n_samples, nx))
    command = [0.0] * n_samples
    applied = [0.0] * (n_samples + offset)
    phi, g0, g1 = disc.phi, disc.gamma0, disc.gamma1
    use_g1 = disc.delay_fraction > 0.0
    kp, ki_dt, alpha, d_gain = c.kp, c.ki_dt, c.d_alpha, c.d_gain
    on_error, aw, aw_gain = c.derivative_on_error, c.anti_windup, c.tracking_gain
    sat, band, beta = c.saturation, c.rate_band, c.beta
    bound2 = bound * bound
    x = np.zeros(nx)
    integral = derivative = a_prev = 0.0
    s_prev: float | None = None
    diverged = False
    last = n_samples - 1
    ref = reference.tolist()
    rng = range(n_samples)
    with np.errstate(over="ignore", invalid="ignore"):
        for k in rng:
            states[k] = x
            y = x.item(output_index)
            e = ref[k] - y
            s = e if on_error else -y
            if s_prev is None:  # the signal before t_0: plant at rest, command 0
                s_prev = -y
            derivative = alpha * derivative + d_gain * (s - s_prev)
            s_prev = s
            u = kp * e + integral + derivative
            # actuator: clip to the set reachable in one sample, then the first-order lag
            lo = a_prev - band
            if lo < -sat:
                lo = -sat
            hi = a_prev + band
            if hi > sat:
                hi = sat
            w = lo if u < lo else (hi if u > hi else u)
            a = w if beta == 1.0 else a_prev + beta * (w - a_prev)  # 1: no lag
            if aw == "back_calculation":
                integral += ki_dt * e + aw_gain * (w - u)
            elif aw == "conditional":
                if not (w != u and ki_dt * e * (u - w) > 0.0):
                    integral += ki_dt * e
            elif ki_dt != 0.0:
                integral += ki_dt * e
            command[k] = u
            applied[offset + k] = a
            a_prev = a
            if k == last:
                break
            x = phi @ x + g0 * applied[offset + k - n]
            if use_g1:
                x += g1 * applied[offset + k - n - 1]
            if delta is not None:
                x += delta[k]
            if not (x @ x < bound2):  # also catches inf and nan
                diverged = True
                last = k
                break
    m = last + 1
    return _LoopOutput(
        states[:m], np.array(command[:m]), np.array(applied[offset : offset + m]), last, diverged
    )


def _loop_spectral_radius(
    disc: DelayedZOH, output_index: int, c: _LoopCoefficients, has_integral: bool
) -> float | None:
    """Spectral radius of the linear sampled-data loop (limits inactive, r = 0, no load)."""
    nx = disc.phi.shape[0]
    n = disc.delay_steps
    nb = n + 1  # buffer a_{k-1} ... a_{k-n-1}
    ib = nx
    ii = ib + nb
    idd = ii + (1 if has_integral else 0)
    dim = idd + 2
    if dim > _MAX_STABILITY_STATES:
        return None
    unit = np.eye(dim)
    y_row = unit[output_index]
    s_row = -y_row  # with r = 0, error and measurement derivatives coincide
    d_row = c.d_alpha * unit[idd] + c.d_gain * (s_row - unit[idd + 1])
    u_row = -c.kp * y_row + d_row + (unit[ii] if has_integral else 0.0)
    a_row = (1.0 - c.beta) * unit[ib] + c.beta * u_row
    v0_row = a_row if n == 0 else unit[ib + n - 1]
    m = np.zeros((dim, dim))
    m[:nx, :nx] = disc.phi
    m[:nx] += np.outer(disc.gamma0, v0_row) + np.outer(disc.gamma1, unit[ib + n])
    m[ib] = a_row
    m[ib + 1 : ib + nb] = unit[ib : ib + nb - 1]
    if has_integral:
        m[ii] = unit[ii] - c.ki_dt * y_row
    m[idd] = d_row
    m[idd + 1] = s_row
    return float(np.max(np.abs(np.linalg.eigvals(m))))
