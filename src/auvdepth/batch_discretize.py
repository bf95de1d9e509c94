"""Exact zero-order-hold discretisation of N delayed linear plants at once.

Used by :func:`auvdepth.batch.simulate_batch` (its numpy kernel; the compiled kernel
discretises per thread with :mod:`auvdepth._kernel_zoh`, the same algorithm per plant).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validation import positive
from .errors import InputError, ModelError
from .sampling import GRID_TOLERANCE

__all__ = ["BatchDiscretization", "discretize_batch"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_TAYLOR_DEGREE = 16  # remainder < 0.5^17/17! e^0.5 < 1e-19 after scaling to norm <= 0.5


@dataclass(frozen=True)
class BatchDiscretization:
    """Exact ZOH discretisations of a plant batch (see
    :func:`auvdepth.sampling.discretize_delayed_zoh`, of which this is the batched form).

    Attributes
    ----------
    phi : ndarray, shape (N, n, n)
        e^{A_i dt} [-].
    gamma0, gamma1 : ndarray, shape (N, n)
        Input vectors of a_{k-n_i} and a_{k-n_i-1} [state unit / rad].
    delay_steps : ndarray of int, shape (N,)
        Whole samples n_i of each delay [-].
    delay_fraction : ndarray, shape (N,)
        Fractional part f_i of each delay in samples [-].
    dt : float
        Sample time [s].
    """

    phi: FloatArray
    gamma0: FloatArray
    gamma1: FloatArray
    delay_steps: IntArray
    delay_fraction: FloatArray
    dt: float


def _expm_batch(M: FloatArray) -> FloatArray:
    """e^{M_i} for a stack of matrices: Taylor series after scaling, then squaring.

    Each matrix is scaled by 2^{-s_i} to 1-norm <= 1/2, the degree-16 Taylor polynomial
    (Horner form) is evaluated, and the result squared s_i times (Moler & Van Loan,
    "Nineteen dubious ways to compute the exponential of a matrix", SIAM Rev. 2003,
    method 3); the truncation error is below 1e-19 relative, far under rounding.
    Every matrix is treated on its own, so the result does not depend on the stack.
    """
    N, n, _ = M.shape
    norm = np.max(np.sum(np.abs(M), axis=1), axis=1) if N else np.zeros(0)
    with np.errstate(divide="ignore"):
        s = np.where(norm > 0.5, np.ceil(np.log2(norm / 0.5)), 0.0).astype(np.int64)
    Ms = M * np.ldexp(1.0, -s)[:, None, None]
    eye = np.eye(n)
    E = eye + Ms / _TAYLOR_DEGREE
    for k in range(_TAYLOR_DEGREE - 1, 0, -1):
        E = eye + np.matmul(Ms, E) / k
    for j in range(int(s.max()) if N else 0):
        todo = s > j
        E[todo] = np.matmul(E[todo], E[todo])
    return E


def _zoh_batch(A: FloatArray, B: FloatArray, h: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(e^{A_i h_i}, int_0^{h_i} e^{A_i s} ds B_i) from one exponential per plant."""
    N, n, _ = A.shape
    M = np.zeros((N, n + 1, n + 1))
    M[:, :n, :n] = A * h[:, None, None]
    M[:, :n, n] = B * h[:, None]
    E = _expm_batch(M)
    return E[:, :n, :n], E[:, :n, n]


def _split_delays(N: int, delay: ArrayLike, dt: float) -> tuple[IntArray, FloatArray, FloatArray]:
    """delay = (n + f) dt per plant: (n, f, the length (1 - f) dt of the sample's late
    part, dt without a split); f = 0 within GRID_TOLERANCE of a grid point, as
    ``sampling._split_delay``."""
    d = np.broadcast_to(np.asarray(delay, dtype=float), (N,))
    if np.any(~np.isfinite(d)) or np.any(d < 0.0):
        raise InputError("delays must be finite and >= 0 s (a negative delay is non-causal)")
    ratio = d / dt
    near = np.round(ratio)
    on_grid = np.abs(ratio - near) <= GRID_TOLERANCE * np.maximum(1.0, ratio)
    steps = np.where(on_grid, near, np.floor(ratio)).astype(np.int64)
    frac = np.where(on_grid, 0.0, ratio - np.floor(ratio))
    return steps, frac, np.where(frac > 0.0, (1.0 - frac) * dt, dt)


def discretize_batch(
    A: ArrayLike, B: ArrayLike, dt: float, delay: ArrayLike = 0.0
) -> BatchDiscretization:
    """Exact ZOH discretisation of N delayed linear plants at once.

    Parameters
    ----------
    A : array_like, shape (N, n, n)
        State matrices [1/s].
    B : array_like, shape (N, n)
        Input vectors.
    dt : float
        Sample time [s], > 0.
    delay : array_like, shape (N,) or float
        Input delays [s], >= 0; need not be multiples of ``dt``.

    Returns
    -------
    BatchDiscretization

    Notes
    -----
    As :func:`auvdepth.sampling.discretize_delayed_zoh` per plant (the modified
    z-transform for a fractional delay; Åström & Wittenmark, *Computer-Controlled
    Systems*, ch. 2), with the matrix exponentials batched (:func:`_expm_batch`); the two
    agree to rounding (about 1e-16 relative).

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
    dt = positive("dt", dt, "the sample time must be a positive number of seconds")
    return _discretize_split(A_, B_, dt, *_split_delays(A_.shape[0], delay, dt))


def _discretize_split(
    A: FloatArray, B: FloatArray, dt: float, steps: IntArray, frac: FloatArray, h_late: FloatArray
) -> BatchDiscretization:
    """:func:`discretize_batch` with the delays already split (:func:`_split_delays`)."""
    split = frac > 0.0
    phi, gamma0 = _zoh_batch(A, B, h_late)
    gamma1 = np.zeros_like(gamma0)
    if np.any(split):
        idx = np.flatnonzero(split)
        phi_early, gamma_early = _zoh_batch(A[idx], B[idx], frac[idx] * dt)
        phi_late = phi[idx]
        phi[idx] = np.matmul(phi_late, phi_early)
        gamma1[idx] = np.matmul(phi_late, gamma_early[:, :, None])[:, :, 0]
    return BatchDiscretization(phi, gamma0, gamma1, steps, frac, dt)
