"""Shared pieces of the compiled batch kernels (internal; see :mod:`auvdepth._kernel_numba`).

The layout of a block's work array, its set-up and its reduction to metrics, and the
helpers both kernels call: exact division-free progress thresholds
(:func:`first_reaching`, :func:`band_edges`), the 10 % / 90 % crossing record, order keys
for the envelope's integer reductions and the multiply-add; and the set-up and fold of
the per-thread envelope arrays (:func:`envelope_start`, :func:`envelope_fold`, compiled
by :func:`auvdepth._kernel_numba.compiled_envelope` and called by each kernel thread).
Plain Python here (testable as such); :func:`auvdepth._kernel_numba.compiled_kernel`
rebinds the kernels' helpers to compiled functions in every kernel module before
compiling a kernel.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._batch_kernels import (
    BLOCK,
    M_DIVERGED,
    M_DIVERGENCE_TIME,
    M_IAE,
    M_ISE,
    M_OVERSHOOT,
    M_PEAK,
    M_RISE,
    M_SAT_TIME,
    M_SETTLE,
    M_SSE,
    N_METRICS,
)

# Rows of the flat per-block work array: every access is ``S[ROW * BLOCK + j]`` with a
# compile-time row, so that LLVM sees one base pointer and constant distances and
# vectorises the fused loop without runtime alias checks between the lane state arrays.
_PH = 0  # phi[i, q] at row _PH + 4 i + q (4-state fast path)
_G0 = 16
_G1 = 20
_X = 24
_YV = 28  # the measured output y_k
_NRM = 29  # |x_{k+1}|^2; rows below it are the plant, zeroed when a lane diverges
_U0 = 30
_U1 = 31
_DER = 32  # derivative state
_SPR = 33  # previous derivative signal
_INT = 34  # integral
_AP = 35  # applied angle a_k
_ERR = 36
_UV = 37
_WV = 38
_EV = 39  # raw-reference error of the last sample (steady-state error)
_IAE = 40
_AEP = 41
_ISE = 42
_SEP = 43
_PEAK = 44
_SATT = 45
_LIMP = 46
_Y0 = 47  # output at the final command step
_SIZE = 48  # final command - y0
_SG = 49  # sign of _SIZE (+-1); es = (y - y0) sg, and the progress is p = es / |size|
_ESV = 50  # es of the latest sample
_ESP = 51  # es of the sample before (for the 10 % / 90 % interpolation)
_EMAX = 52  # largest es so far (max p = EMAX / |size|)
_TH10 = 53  # smallest es with p >= 0.1 (+inf once the time is recorded)
_TH90 = 54
_EL = 55  # es range of the settling band: outside iff es < EL or es > EH
_EH = 56
_T10 = 57
_T90 = 58
_LOUT = 59  # last sample outside the band (-1: none)
_ESLAST = 60  # es at that sample
_ESAFTER = 61  # es at the sample after it
_ALIVE = 62
_DIVT = 63
_Y0S = 64  # y0 sg
_NDZ = 65  # 1.0 for a lane without a whole-sample input delay
_NS = 66


def _new_block(
    b0: int, m: int, nd: Any, keep_slot: Any, copies: int = 1
) -> tuple[Any, Any, Any, Any, Any]:  # pragma: no cover - numba
    """The work array of the block of lanes b0 .. b0 + m - 1 (rows initialised; padding
    lanes dead), its lanes' whole-sample delays, a zero delay ring of L rows (``copies``
    times: the 4-state pass mirrors it), and its kept lanes with their rows in the kept
    series."""
    B = BLOCK
    S = np.zeros(_NS * B)
    for j in range(B):
        S[_SIZE * B + j] = 1.0
        S[_SG * B + j] = 1.0
        _reset_progress(S, j)  # inert until the final command step
        S[_ALIVE * B + j] = 1.0 if j < m else 0.0
        S[_DIVT * B + j] = np.nan
    ndl = np.zeros(B, dtype=np.int64)
    L = 2
    for j in range(m):
        ndl[j] = nd[b0 + j]
        L = max(L, ndl[j] + 2)
        S[_NDZ * B + j] = 1.0 if ndl[j] == 0 else 0.0
    n_kept = 0
    for j in range(m):
        if keep_slot[b0 + j] >= 0:
            n_kept += 1
    kept = np.empty(n_kept, dtype=np.int64)
    keep_rows = np.empty(n_kept, dtype=np.int64)
    c = 0
    for j in range(m):
        if keep_slot[b0 + j] >= 0:
            kept[c] = j
            keep_rows[c] = keep_slot[b0 + j]
            c += 1
    return S, ndl, np.zeros((copies * L, B)), kept, keep_rows


def _record_kept(
    S: Any, row: int, kept: Any, keep_rows: Any, series: Any, k: int, j0: int, j1: int
) -> None:  # pragma: no cover - numba
    """Sample k of row ``row`` (y or the applied angle) of the kept live lanes among
    j0 .. j1 - 1 into ``series`` (the kept lanes' rows ``keep_rows``)."""
    B = BLOCK
    for c in range(kept.shape[0]):
        j = kept[c]
        if j0 <= j < j1 and S[_ALIVE * B + j] != 0.0:
            series[keep_rows[c], k] = S[row * B + j]


def _stop_diverged(
    S: Any, bound2: float, t: float, j0: int, j1: int
) -> None:  # pragma: no cover - numba
    """Rare: the lanes among j0 .. j1 - 1 whose |x|^2 (row _NRM) left the bound are marked
    dead at time t (the first time) and made inert: every row below _NRM (plant, state,
    output) zeroed."""
    B = BLOCK
    for j in range(j0, j1):
        if not (S[_NRM * B + j] < bound2):
            if S[_ALIVE * B + j] != 0.0:
                S[_ALIVE * B + j] = 0.0
                S[_DIVT * B + j] = t
            for r_ in range(_NRM):
                S[r_ * B + j] = 0.0


def _finish_block(
    S: Any,
    metrics: Any,
    b0: int,
    m: int,
    K: int,
    k0: int,
    dt: float,
    sband: float,
    saturated: bool,
    summed_at: float,
) -> None:  # pragma: no cover - numba
    """The block's accumulators -> its columns of ``metrics`` (as
    :func:`auvdepth.metrics.step_metrics` computes them from the stored series).

    ``summed_at < 0``: rows _IAE, _ISE, _SATT hold the trapezoid sums sum h (f_k +
    f_{k-1}) (``_kernel_general``). Else (``_kernel4``) they hold plain
    sums of |e|, e^2 and of the samples with |a| >= ``summed_at``, rows _AEP, _SEP the
    first sample's |e|, e^2 and _EV, _AP the last sample's error and angle: the
    trapezoid on the uniform grid is dt (sum - (f_0 + f_{K-1}) / 2), and the time at the
    limit counts samples 0 .. K - 2 (a sample's state holds until the next).
    """
    B = BLOCK
    nan = np.nan
    ts = k0 * dt
    defined = K - k0 >= 2
    for j in range(m):
        g = b0 + j
        if S[_ALIVE * B + j] == 0.0:
            for row in range(N_METRICS):
                metrics[row, g] = nan
            metrics[M_DIVERGED, g] = 1.0
            metrics[M_DIVERGENCE_TIME, g] = S[_DIVT * B + j]
            continue
        size = S[_SIZE * B + j]
        if defined and size != 0.0:
            metrics[M_RISE, g] = S[_T90 * B + j] - S[_T10 * B + j]
            a_s = abs(size)
            jo = int(S[_LOUT * B + j])
            if jo < 0:
                settle = ts - ts
            elif jo == K - 1:
                settle = nan
            else:
                tj = jo * dt
                tj1 = (jo + 1) * dt
                dev_last = abs(S[_ESLAST * B + j] / a_s - 1.0)
                dev_after = abs(S[_ESAFTER * B + j] / a_s - 1.0)
                settle = tj + (tj1 - tj) * (dev_last - sband) / (dev_last - dev_after) - ts
            metrics[M_SETTLE, g] = settle
            metrics[M_OVERSHOOT, g] = 100.0 * max(0.0, S[_EMAX * B + j] / a_s - 1.0)
        else:
            metrics[M_RISE, g] = nan
            metrics[M_SETTLE, g] = nan
            metrics[M_OVERSHOOT, g] = nan
        metrics[M_PEAK, g] = S[_PEAK * B + j]
        ev = S[_EV * B + j]
        if summed_at < 0.0:
            metrics[M_IAE, g] = S[_IAE * B + j] / 2.0
            metrics[M_ISE, g] = S[_ISE * B + j] / 2.0
            sat_time = S[_SATT * B + j]
        else:
            metrics[M_IAE, g] = dt * (S[_IAE * B + j] - 0.5 * (S[_AEP * B + j] + abs(ev)))
            metrics[M_ISE, g] = dt * (S[_ISE * B + j] - 0.5 * (S[_SEP * B + j] + ev * ev))
            at_limit = 1.0 if abs(S[_AP * B + j]) >= summed_at else 0.0
            sat_time = dt * (S[_SATT * B + j] - at_limit)
        metrics[M_SSE, g] = ev
        metrics[M_SAT_TIME, g] = sat_time if saturated else nan
        metrics[M_DIVERGED, g] = 0.0
        metrics[M_DIVERGENCE_TIME, g] = nan


def _fma(a: float, b: float, c: float) -> float:
    """a b + c; compiled, a fused multiply-add (one rounding) where the CPU has FMA."""
    return a * b + c


def _start_progress(
    S: Any, final: float, sband: float, j0: int, j1: int
) -> None:  # pragma: no cover - numba
    """At the final command step, for lanes j0 .. j1 - 1: y0, size, the exact thresholds of
    the progress metrics, and the progress records reset (they ran inert before, with
    infinite thresholds)."""
    B = BLOCK
    for j in range(j0, j1):
        y = S[_YV * B + j]
        S[_Y0 * B + j] = y
        sz = final - y
        S[_SIZE * B + j] = sz
        sgn = -1.0 if sz < 0.0 else 1.0
        S[_SG * B + j] = sgn
        S[_Y0S * B + j] = y * sgn
        _reset_progress(S, j)
        a_s = abs(sz)
        if 0.0 < a_s < np.inf:  # (else no step, metrics undefined: stays inert)
            S[_TH10 * B + j] = first_reaching(a_s, 0.1)
            S[_TH90 * B + j] = first_reaching(a_s, 0.9)
            lo, hi = band_edges(a_s, sband)
            S[_EL * B + j] = lo
            S[_EH * B + j] = hi


def _reset_progress(S: Any, j: int) -> None:  # pragma: no cover - numba
    """Lane j's progress records cleared and its thresholds inert (+-inf: nothing
    crosses, nothing is outside the band)."""
    B = BLOCK
    S[_TH10 * B + j] = np.inf
    S[_TH90 * B + j] = np.inf
    S[_EL * B + j] = -np.inf
    S[_EH * B + j] = np.inf
    S[_T10 * B + j] = np.nan
    S[_T90 * B + j] = np.nan
    S[_EMAX * B + j] = -np.inf
    S[_LOUT * B + j] = -1.0
    S[_ESLAST * B + j] = 0.0
    S[_ESAFTER * B + j] = 0.0


#: Order keys: int64 with the order of the doubles (-0.0 just below +0.0), see _order_key.
_KEY_MAX = np.iinfo(np.int64).max


def _order_key(x: float) -> int:
    """An int64 with the order of ``x`` among doubles (NaN excluded): the bits, with the
    magnitude bits flipped for negative ``x``. Its own inverse (see _from_order_key)."""
    b = int(np.float64(x).view(np.int64))
    return b ^ ((b >> 63) & 0x7FFFFFFFFFFFFFFF)


def _from_order_key(k: int) -> float:
    """The double of an order key."""
    b = k ^ ((k >> 63) & 0x7FFFFFFFFFFFFFFF)
    return float(np.int64(b).view(np.float64))


def first_reaching(s: float, c: float) -> float:
    """The smallest double ``e`` with ``e / s >= c`` in floating point (``s > 0`` finite).

    Correctly rounded division is monotone in ``e``, so ``fl(e / s) >= c`` holds exactly
    for ``e >= first_reaching(s, c)``: the kernels compare ``e`` with it instead of dividing
    at every sample, with bit-identical decisions. The start ``c s`` is within an ulp or
    two of the answer; the loops step to it one ulp at a time.
    """
    e = c * s
    while e / s >= c:
        e = np.nextafter(e, -np.inf)
    while e / s < c:
        e = np.nextafter(e, np.inf)
    return e


def _inside_band(e: float, s: float, band: float) -> bool:
    return not (abs(e / s - 1.0) > band)


def band_edges(s: float, band: float) -> tuple[float, float]:
    """The doubles ``lo, hi`` with ``|fl(fl(e / s) - 1)| <= band`` exactly for ``lo <= e <= hi``.

    (``s > 0`` finite, ``0 <= band < 1``.) ``e / s`` and ``x - 1`` are monotone in floating
    point, so the set is an interval of ``e``; its ends are found one ulp at a time from
    ``(1 -+ band) s``.
    """
    hi = (1.0 + band) * s
    while not _inside_band(hi, s, band):
        hi = np.nextafter(hi, -np.inf)
    while _inside_band(np.nextafter(hi, np.inf), s, band):
        hi = np.nextafter(hi, np.inf)
    lo = (1.0 - band) * s
    while not _inside_band(lo, s, band):
        lo = np.nextafter(lo, np.inf)
    while _inside_band(np.nextafter(lo, -np.inf), s, band):
        lo = np.nextafter(lo, -np.inf)
    return lo, hi


def _record_crossings(
    S: Any, tprev: float, h: float, j0: int, j1: int
) -> None:  # pragma: no cover - numba
    """Rare: lanes among j0 .. j1 - 1 whose progress first reached 10 % or 90 % at this
    sample get the crossing time interpolated between this sample and the one before (as
    :func:`auvdepth.metrics.step_metrics`), and their threshold is retired (+inf)."""
    B = BLOCK
    for j in range(j0, j1):
        es = S[_ESV * B + j]
        if es >= S[_TH10 * B + j] or es >= S[_TH90 * B + j]:
            a_s = abs(S[_SIZE * B + j])
            p = es / a_s
            pp = S[_ESP * B + j] / a_s
            if es >= S[_TH10 * B + j]:
                S[_T10 * B + j] = tprev + h * (0.1 - pp) / (p - pp)
                S[_TH10 * B + j] = np.inf
            if es >= S[_TH90 * B + j]:
                S[_T90 * B + j] = tprev + h * (0.9 - pp) / (p - pp)
                S[_TH90 * B + j] = np.inf


def envelope_start(lo: Any, hi: Any) -> None:  # pragma: no cover - numba
    """Envelope work arrays before any lane: +inf in ``lo``, -inf in ``hi``."""
    for i in range(lo.shape[0]):
        lo[i] = np.inf
        hi[i] = -np.inf


def envelope_fold(
    lo_env: Any, hi_env: Any, width: int, lo: Any, hi: Any
) -> None:  # pragma: no cover - numba
    """``lo`` [k], ``hi`` [k] = min / max of the ``width`` entries k width .. (k + 1) width
    - 1 of the work arrays (a kernel's running envelope per lane position; no NaN)."""
    for k in range(lo.shape[0]):
        mn = lo_env[k * width]
        mx = hi_env[k * width]
        for i in range(1, width):
            a = lo_env[k * width + i]
            b = hi_env[k * width + i]
            mn = a if a < mn else mn
            mx = b if b > mx else mx
        lo[k] = mn
        hi[k] = mx
