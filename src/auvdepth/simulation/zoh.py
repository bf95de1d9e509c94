"""Exact zero-order-hold (ZOH) discretisation of delayed linear plants, one or many at once.

x' = A x + B u(t - delay), with u held over [t_k, t_k + dt) and delay = (n + f) dt,
0 <= f < 1:

    x_{k+1} = phi x_k + gamma0 u_{k-n} + gamma1 u_{k-n-1}     (gamma1 = 0 when f = 0).

With f > 0 the delayed input switches from u_{k-n-1} to u_{k-n} at t_k + f dt, and the step
integral splits in two (the modified z-transform; Åström & Wittenmark, *Computer-Controlled
Systems*, 3rd ed., ch. 2, sampling of systems with time delay):

    gamma0 = int_0^{(1-f) dt} e^{As} ds B,    gamma1 = e^{A (1-f) dt} int_0^{f dt} e^{As} ds B.

Both are exact for a piecewise-constant input. The exponentials come from
``scipy.linalg.expm`` of the augmented matrix [[A h, B h], [0, 0]], stacked over plants (each
plant's result is the one expm gives it alone).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from auvdepth.errors import InputError, ModelError
from auvdepth.jit import one_blas_thread
from auvdepth.validation import non_negative, positive

__all__ = [
    "GRID_TOLERANCE",
    "DelayedZOH",
    "discretize_batch",
    "discretize_delayed_zoh",
    "expm",
    "split_delay",
]

#: A delay or a time is taken to lie on the sample grid when it is within this fraction
#: of a sample of a grid point [-].
GRID_TOLERANCE: float = 1e-9

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class DelayedZOH:
    """Exact ZOH discretisation of x' = A x + B u(t - delay): one plant, or N stacked.

    Attributes
    ----------
    phi : ndarray, shape (nx, nx), or (N, nx, nx)
        e^{A dt} [-].
    gamma0, gamma1 : ndarray, shape (nx,), or (N, nx)
        Input vectors of u_{k-n} and u_{k-n-1} [state unit / input unit].
    delay_steps : int, or ndarray of int, shape (N,)
        n, whole samples of delay [-].
    delay_fraction : float, or ndarray, shape (N,)
        f, the fractional part of the delay in samples [-].
    dt : float
        Sample time [s].
    """

    phi: FloatArray
    gamma0: FloatArray
    gamma1: FloatArray
    delay_steps: Any
    delay_fraction: Any
    dt: float

    @property
    def delay(self) -> Any:
        """The represented delay (n + f) dt [s]."""
        return (self.delay_steps + self.delay_fraction) * self.dt


def split_delay(delay: ArrayLike, dt: float) -> tuple[IntArray, FloatArray]:
    """delay = (n + f) dt: (n, f), with f = 0 within GRID_TOLERANCE of a grid point."""
    ratio = np.asarray(delay, dtype=float) / dt
    near = np.round(ratio)
    on_grid = np.abs(ratio - near) <= GRID_TOLERANCE * np.maximum(1.0, ratio)
    steps = np.where(on_grid, near, np.floor(ratio)).astype(np.int64)
    return steps, np.where(on_grid, 0.0, ratio - np.floor(ratio))


#: [13/13] Pade coefficients b_0 .. b_13 over b_0 (so that e^0 = I exactly) and the 1-norm
#: up to which it needs no scaling (Higham, SIAM J. Matrix Anal. Appl. 26(4), 2005,
#: Table 2.3 and eq. (2.3))
_PADE13 = tuple(b / 64764752532480000.0 for b in (
    64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
    129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
    40840800.0, 960960.0, 16380.0, 182.0, 1.0,
))  # fmt: skip
_THETA13 = 5.371920351148152


def expm(m: FloatArray) -> FloatArray:
    """e^M of one matrix or of each of a stack (..., n, n), all at once.

    Higham's scaling and squaring with the [13/13] Pade approximant (the algorithm of
    ``scipy.linalg.expm``, which loops over a stack in Python; ``m`` finite): each matrix
    is scaled by its own 2^-s, so its result does not depend on the others in the stack.
    """
    b, m = _PADE13, np.asarray(m, dtype=float)
    with np.errstate(divide="ignore"):  # (log2 of a zero norm)
        s = np.maximum(0.0, np.ceil(np.log2(np.abs(m).sum(axis=-2).max(axis=-1) / _THETA13)))
    a = m * (0.5**s)[..., None, None]
    eye = np.eye(m.shape[-1])
    with one_blas_thread():
        a2 = a @ a
        a4 = a2 @ a2
        a6 = a2 @ a4
        u = a @ (a6 @ (b[13] * a6 + b[11] * a4 + b[9] * a2) + b[7] * a6 + b[5] * a4
                 + b[3] * a2 + b[1] * eye)  # fmt: skip
        v = (a6 @ (b[12] * a6 + b[10] * a4 + b[8] * a2) + b[6] * a6 + b[4] * a4 + b[2] * a2
             + b[0] * eye)  # fmt: skip
        r = np.linalg.solve(v - u, v + u)  # the [13/13] approximant of e^a
        for j in range(int(s.max(initial=0.0))):  # squaring, each matrix its s times
            r = np.where((s > j)[..., None, None], r @ r, r)
    return r


def _zoh(A: FloatArray, B: FloatArray, h: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(e^{A_i h_i}, int_0^{h_i} e^{A_i s} ds B_i) from one exponential per plant."""
    N, n, _ = A.shape
    m = np.zeros((N, n + 1, n + 1))
    m[:, :n, :n] = A * h[:, None, None]
    m[:, :n, n] = B * h[:, None]
    e = expm(m) if N else m
    return e[:, :n, :n], e[:, :n, n]


def discretize_batch(A: ArrayLike, B: ArrayLike, dt: float, delay: ArrayLike = 0.0) -> DelayedZOH:
    """Exact ZOH discretisation of N delayed linear plants (stacked arrays).

    Parameters
    ----------
    A : array_like, shape (N, n, n)
        State matrices [1/s].
    B : array_like, shape (N, n)
        Input vectors [state unit / (s input unit)].
    dt : float
        Sample time [s], > 0.
    delay : array_like, shape (N,) or float
        Input delays [s], >= 0; need not be multiples of ``dt``.

    Returns
    -------
    DelayedZOH

    Examples
    --------
    >>> d = discretize_batch([[[0.0]]] * 2, [[1.47]] * 2, dt=0.2, delay=[0.4, 0.5])
    >>> d.delay_steps.tolist(), [round(float(f), 12) for f in d.delay_fraction]
    ([2, 2], [0.0, 0.5])
    """
    A_ = np.asarray(A, dtype=float)
    B_ = np.asarray(B, dtype=float)
    if A_.ndim != 3 or A_.shape[1] != A_.shape[2] or B_.shape != A_.shape[:2]:
        raise ModelError(f"A must be (N, n, n) and B (N, n), got {A_.shape} and {B_.shape}")
    if not (np.all(np.isfinite(A_)) and np.all(np.isfinite(B_))):
        raise ModelError("A and B must be finite")
    dt = positive("dt", dt, "the sample time must be a positive number of seconds")
    d = np.broadcast_to(np.asarray(delay, dtype=float), A_.shape[:1])
    if np.any(~np.isfinite(d)) or np.any(d < 0.0):
        raise InputError("delays must be finite and >= 0 s (a negative delay is non-causal)")
    steps, frac = split_delay(d, dt)
    split = frac > 0.0
    phi, gamma0 = _zoh(A_, B_, np.where(split, (1.0 - frac) * dt, dt))
    gamma1 = np.zeros_like(gamma0)
    if np.any(split):  # the sample's early part, then the late one
        phi_early, g_early = _zoh(A_[split], B_[split], frac[split] * dt)
        late = phi[split]
        phi[split] = np.matmul(late, phi_early)
        gamma1[split] = np.matmul(late, g_early[:, :, None])[:, :, 0]
    c = np.ascontiguousarray  # one memory layout for the compiled loop
    return DelayedZOH(c(phi), c(gamma0), c(gamma1), steps, frac, dt)


def discretize_delayed_zoh(
    A: ArrayLike, B: ArrayLike, dt: float, delay: float = 0.0
) -> DelayedZOH:
    """Exact discretisation of one delayed linear plant driven by a zero-order hold.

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
    delay = non_negative("delay", delay, "a negative delay is non-causal")
    b = discretize_batch(A_[None], B_[None], dt, delay)
    return DelayedZOH(
        b.phi[0], b.gamma0[0], b.gamma1[0], int(b.delay_steps[0]), float(b.delay_fraction[0]), dt
    )
