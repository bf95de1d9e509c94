"""Exact zero-order-hold discretisation per lane, compiled (internal; see
:func:`auvdepth._kernel_numba.compiled_zoh`): the algorithm of ``batch_discretize._expm_batch``,
one plant at a time, so that each kernel thread discretises its own lanes."""

from __future__ import annotations

from typing import Any

import numpy as np


def _expm_aug(A: Any, B: Any, h: float, taylor: int) -> Any:  # pragma: no cover - numba
    """e^{M h} for M = [[A, B], [0, 0]], as ``batch_discretize._expm_batch`` computes it for one
    matrix (scaling to 1-norm <= 1/2, Taylor polynomial of degree ``taylor`` in Horner
    form, squaring)."""
    n = A.shape[0]
    p = n + 1
    M = np.zeros((p, p))
    for i in range(n):
        for q in range(n):
            M[i, q] = A[i, q] * h
        M[i, n] = B[i] * h
    norm = 0.0
    for q in range(p):
        col = 0.0
        for i in range(p):
            col += abs(M[i, q])
        norm = max(norm, col)
    s = 0
    if norm > 0.5:
        s = int(np.ceil(np.log2(norm / 0.5)))
    scale = np.ldexp(1.0, -s)
    for i in range(p):
        for q in range(p):
            M[i, q] *= scale
    E = np.zeros((p, p))
    T = np.zeros((p, p))
    for i in range(p):
        for q in range(p):
            E[i, q] = (1.0 if i == q else 0.0) + M[i, q] / taylor
    for k in range(taylor - 1, 0, -1):
        for i in range(p):
            for q in range(p):
                acc = 0.0
                for r in range(p):
                    acc += M[i, r] * E[r, q]
                T[i, q] = (1.0 if i == q else 0.0) + acc / k
        E, T = T, E
    for _ in range(s):
        for i in range(p):
            for q in range(p):
                acc = 0.0
                for r in range(p):
                    acc += E[i, r] * E[r, q]
                T[i, q] = acc
        E, T = T, E
    return E


def zoh_lanes(
    A: Any,
    B: Any,
    h_late: Any,
    h_early: Any,
    lo: int,
    hi: int,
    taylor: int,
    phi: Any,
    gamma0: Any,
    gamma1: Any,
) -> None:  # pragma: no cover - numba
    """Exact ZOH of plants lo .. hi - 1 into the kernels' layout: phi (n, n, N), gamma0,
    gamma1 (n, N); a fractional input delay splits the sample at h_early (> 0), as
    ``batch_discretize.discretize_batch`` does."""
    n = A.shape[1]
    for g in range(lo, hi):
        E = _expm_aug(A[g], B[g], h_late[g], taylor)
        if h_early[g] > 0.0:
            F = _expm_aug(A[g], B[g], h_early[g], taylor)
            for i in range(n):
                for q in range(n):
                    acc = 0.0
                    for r in range(n):
                        acc += E[i, r] * F[r, q]
                    phi[i, q, g] = acc
                acc = 0.0
                for r in range(n):
                    acc += E[i, r] * F[r, n]
                gamma1[i, g] = acc
                gamma0[i, g] = E[i, n]
        else:
            for i in range(n):
                for q in range(n):
                    phi[i, q, g] = E[i, q]
                gamma0[i, g] = E[i, n]
                gamma1[i, g] = 0.0
