"""Exact zero-order-hold discretisation per lane, compiled (internal; see
:func:`auvdepth._kernel_numba.compiled_zoh`): the algorithm of ``batch_discretize._expm_batch``,
one plant at a time, so that each kernel thread discretises its own lanes."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._simd import W, vadd, vgt, vload, vmul, vsel, vsplat, vstore


def _make_expm_aug(n: int) -> Any:
    """:func:`_expm_aug` for plants of ``n`` states: ``n`` is a constant of the compiled
    code, so that LLVM unrolls the loops over the matrix entries and keeps them in
    registers."""

    def expm_aug(
        A: Any, B: Any, h: Any, g0: int, m: int, taylor: int, M: Any, E: Any, T: Any
    ) -> Any:  # pragma: no cover - numba
        return _expm_aug(A, B, h, g0, m, taylor, M, E, T, n)

    return expm_aug


def _make_zoh_lanes(n: int) -> Any:
    """:func:`zoh_lanes` for plants of ``n`` states (see :func:`_make_expm_aug`), calling
    the ``_EXPM`` bound by ``_kernel_numba.compiled_zoh`` while it compiles."""

    def zoh(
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
        zoh_lanes(A, B, h_late, h_early, lo, hi, taylor, phi, gamma0, gamma1, n)

    return zoh


def _expm_aug(
    A: Any, B: Any, h: Any, g0: int, m: int, taylor: int, M: Any, E: Any, T: Any, n: int
) -> Any:  # pragma: no cover - numba
    """e^{M_w h_w} for M_w = [[A_w, B_w], [0, 0]], plants w = g0 .. g0 + m - 1 (m <= W),
    the algorithm of ``batch_discretize._expm_batch`` for each (scaling to 1-norm <= 1/2,
    Taylor polynomial of degree ``taylor`` in Horner form, squaring), W plants at once in
    SIMD vectors (:mod:`auvdepth._simd`): the work arrays M, E, T hold entry (i, q) of
    plant w at ((n + 1) i + q) W + w; n = A.shape[1] (a compile-time constant when
    called through :func:`_make_expm_aug`). Returns E or T.

    Each plant gets its own scaling and number of squarings and the same operations
    whatever the others (padding lanes: M = 0). The last row of M is zero, so that of
    every Horner iterate and square is exactly (0, ..., 0, 1): only the first n rows are
    computed. The Horner step multiplies by 1 / k instead of dividing (a rounding apart
    from the numpy version, whose results it matches to 1e-13, tested).
    """
    p = n + 1
    M[:] = 0.0
    for w in range(m):
        g = g0 + w
        for i in range(n):
            for q in range(n):
                M[(p * i + q) * W + w] = A[g, i, q] * h[g]
            M[(p * i + n) * W + w] = B[g, i] * h[g]
    s = np.zeros(W)  # squarings per plant (a float, to compare in SIMD)
    s_max = 0
    for w in range(m):
        norm = 0.0
        for q in range(p):
            col = 0.0
            for i in range(p):
                col += abs(M[(p * i + q) * W + w])
            norm = max(norm, col)
        if norm > 0.5:
            sw = int(np.ceil(np.log2(norm / 0.5)))
            s[w] = sw
            s_max = max(s_max, sw)
            scale = np.ldexp(1.0, -sw)
            for i in range(n):
                for q in range(p):
                    M[(p * i + q) * W + w] *= scale
    inv = 1.0 / taylor
    for i in range(p):
        for q in range(p):
            one = 1.0 if i == q else 0.0
            x = (p * i + q) * W
            vstore(E, x, vadd(one, vmul(vload(M, x), inv)))
            vstore(T, x, vsplat(one))  # (row n of T: e_n)
    for k in range(taylor - 1, 0, -1):
        inv = 1.0 / k
        for i in range(n):
            for q in range(p):
                acc = vsplat(0.0)
                for r in range(p):
                    acc = vadd(acc, vmul(vload(M, (p * i + r) * W), vload(E, (p * r + q) * W)))
                one = 1.0 if i == q else 0.0
                vstore(T, (p * i + q) * W, vadd(one, vmul(acc, inv)))
        E, T = T, E
    sv = vload(s, 0)
    for j in range(s_max):  # plant w squares s[w] times
        more = vgt(sv, float(j))
        for i in range(n):
            for q in range(p):
                acc = vsplat(0.0)
                for r in range(p):
                    acc = vadd(acc, vmul(vload(E, (p * i + r) * W), vload(E, (p * r + q) * W)))
                x = (p * i + q) * W
                vstore(T, x, vsel(more, acc, vload(E, x)))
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
    n: int,
) -> None:  # pragma: no cover - numba
    """Exact ZOH of plants lo .. hi - 1 (``n`` = A.shape[1] states) into the kernels'
    layout: phi (n, n, N), gamma0, gamma1 (n, N); a fractional input delay splits the
    sample at h_early (> 0), as ``batch_discretize.discretize_batch`` does. Compiled
    inlined into :func:`_make_zoh_lanes` for a constant ``n``."""
    p = n + 1
    work = np.zeros((6, p * p * W))
    for g0 in range(lo, hi, W):
        m = min(W, hi - g0)
        E = _EXPM(A, B, h_late, g0, m, taylor, work[0], work[1], work[2])
        F = E
        split = False
        for w in range(m):
            split = split or h_early[g0 + w] > 0.0
        if split:
            F = _EXPM(A, B, h_early, g0, m, taylor, work[3], work[4], work[5])
        for w in range(m):
            g = g0 + w
            if h_early[g] > 0.0:
                for i in range(n):
                    for q in range(n):
                        a = 0.0
                        for r in range(n):
                            a += E[(p * i + r) * W + w] * F[(p * r + q) * W + w]
                        phi[i, q, g] = a
                    a = 0.0
                    for r in range(n):
                        a += E[(p * i + r) * W + w] * F[(p * r + n) * W + w]
                    gamma1[i, g] = a
                    gamma0[i, g] = E[(p * i + n) * W + w]
            else:
                for i in range(n):
                    for q in range(n):
                        phi[i, q, g] = E[(p * i + q) * W + w]
                    gamma0[i, g] = E[(p * i + n) * W + w]
                    gamma1[i, g] = 0.0


_EXPM: Any = None  # the _make_expm_aug function zoh_lanes calls; bound while it compiles
