"""Compiled (numba) kernel of the batched loop (internal; see :mod:`auvdepth._batch_kernels`).

Same arguments and outputs as ``_batch_kernels.run_numpy``, for the lanes
``lane_lo .. lane_hi - 1`` (so that threads can share the work). Compiled lazily on first
use and cached on disk by numba (``AUVDEPTH_NUMBA_CACHE=0`` disables the cache); numba is
optional.

Two kernels: :func:`_make_kernel4` for 4-state plants (the vehicles; one fused pass over
the lanes of a block per sample, specialised on whether the batch has input delays and
a rate limit) and :func:`_numba_block_kernel` for any other state size (IPDT models,
transfer functions; a sequence of short passes). Both keep a block's lane state in the
rows of one flat array and vectorise over the lanes; on AVX-512 hosts LLVM is told to use
512-bit vectors (:func:`_forced_vector_width`). The progress metrics (rise, settling,
overshoot) compare ``(y - y0) sign(size)`` with exact per-lane thresholds
(:func:`first_reaching`, :func:`band_edges`) instead of dividing by the step size at
every sample: the same decisions, bit for bit. :func:`zoh_lanes` discretises the plants
of each thread's lanes (exact ZOH, the algorithm of ``batch._expm_batch``).
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Iterator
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
    VEC,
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


def _numba_block_kernel(
    phi: Any,
    gamma0: Any,
    gamma1: Any,
    nd: Any,
    ref: Any,
    raw: Any,
    cf: Any,
    ci: Any,
    keep_slot: Any,
    lane_lo: int,
    lane_hi: int,
    metrics: Any,
    depth_keep: Any,
    stern_keep: Any,
    env_min: Any,
    env_max: Any,
) -> None:  # pragma: no cover - compiled by numba; tested through simulate_batch
    """Plants of any state size (4-state ones use :func:`_make_kernel4`): lanes lane_lo ..
    lane_hi - 1, in blocks, each sample a sequence of short passes over the lanes of a
    block (each a vectorised loop). Rare events (a lane leaving the divergence bound, a
    first 10 % / 90 % crossing) are found by an integer reduction and handled in a scalar
    branch. Blocks are padded to VEC lanes with inert lanes (zero plant, marked dead).
    No fast-math: each lane does the IEEE operations of ``sampling._run_loop``, in its
    order, whatever its block.
    """
    n = phi.shape[0]
    K = ref.shape[0]
    dt = cf[0]
    kp = cf[1]
    ki_dt = cf[2]
    alpha = cf[3]
    d_gain = cf[4]
    aw_gain = cf[5]
    sat = cf[6]
    band = cf[7]
    beta = cf[8]
    bound2 = cf[9]
    final = cf[10]
    sband = cf[11]
    sat_thr = cf[12]
    out = ci[0]
    on_error = ci[1] != 0
    aw = ci[2]
    k0 = ci[3]
    saturated = ci[4] != 0
    nan = np.nan
    inf = np.inf
    B = BLOCK
    for b0 in range(lane_lo, lane_hi, BLOCK):
        m = min(BLOCK, lane_hi - b0)
        ph = np.zeros((n, n, BLOCK))
        g0 = np.zeros((n, BLOCK))
        g1 = np.zeros((n, BLOCK))
        for i in range(n):
            for j in range(m):
                g0[i, j] = gamma0[i, b0 + j]
                g1[i, j] = gamma1[i, b0 + j]
            for q in range(n):
                for j in range(m):
                    ph[i, q, j] = phi[i, q, b0 + j]
        S, ndl, ring, kept, keep_rows = _new_block(b0, m, nd, keep_slot)
        L = ring.shape[0]
        uniform = True
        for j in range(m):
            uniform = uniform and ndl[j] == ndl[0]
        nd0 = ndl[0]
        # per-lane state: views of rows of S
        x = np.zeros((n, BLOCK))
        xn = np.zeros((n, BLOCK))
        yv = S[_YV * B : (_YV + 1) * B]
        nrm = S[_NRM * B : (_NRM + 1) * B]
        u0 = S[_U0 * B : (_U0 + 1) * B]
        u1 = S[_U1 * B : (_U1 + 1) * B]
        deriv = S[_DER * B : (_DER + 1) * B]
        sprev = S[_SPR * B : (_SPR + 1) * B]  # s_{-1} = -z_0 = 0 (at rest)
        integral = S[_INT * B : (_INT + 1) * B]
        a_prev = S[_AP * B : (_AP + 1) * B]
        err = S[_ERR * B : (_ERR + 1) * B]
        uv = S[_UV * B : (_UV + 1) * B]
        wv = S[_WV * B : (_WV + 1) * B]
        ev = S[_EV * B : (_EV + 1) * B]
        iae = S[_IAE * B : (_IAE + 1) * B]
        ae_prev = S[_AEP * B : (_AEP + 1) * B]
        ise = S[_ISE * B : (_ISE + 1) * B]
        se_prev = S[_SEP * B : (_SEP + 1) * B]
        peak = S[_PEAK * B : (_PEAK + 1) * B]
        sat_time = S[_SATT * B : (_SATT + 1) * B]
        lim_prev = S[_LIMP * B : (_LIMP + 1) * B]
        y0 = S[_Y0 * B : (_Y0 + 1) * B]
        size = S[_SIZE * B : (_SIZE + 1) * B]
        sg = S[_SG * B : (_SG + 1) * B]
        esv = S[_ESV * B : (_ESV + 1) * B]
        esp = S[_ESP * B : (_ESP + 1) * B]
        es_max = S[_EMAX * B : (_EMAX + 1) * B]
        th10 = S[_TH10 * B : (_TH10 + 1) * B]
        th90 = S[_TH90 * B : (_TH90 + 1) * B]
        el = S[_EL * B : (_EL + 1) * B]
        eh = S[_EH * B : (_EH + 1) * B]
        t10 = S[_T10 * B : (_T10 + 1) * B]
        t90 = S[_T90 * B : (_T90 + 1) * B]
        last_out = S[_LOUT * B : (_LOUT + 1) * B]
        es_last = S[_ESLAST * B : (_ESLAST + 1) * B]
        es_after = S[_ESAFTER * B : (_ESAFTER + 1) * B]
        alive = S[_ALIVE * B : (_ALIVE + 1) * B]
        div_time = S[_DIVT * B : (_DIVT + 1) * B]
        emin = np.empty(VEC)
        emax = np.empty(VEC)
        n_kept = kept.shape[0]
        for k in range(K):
            tk = k * dt
            tprev = (k - 1) * dt
            h = tk - tprev if k > 0 else 0.0
            r = ref[k]
            rr = raw[k]
            slot = k % L
            rs = ring[slot]
            # envelope over the lanes inside the bound (VEC-wide partial min/max)
            for v in range(VEC):
                emin[v] = inf
                emax[v] = -inf
            for j0 in range(0, BLOCK, VEC):
                for v in range(VEC):
                    yy = yv[j0 + v] if alive[j0 + v] != 0.0 else inf
                    emin[v] = yy if yy < emin[v] else emin[v]
                for v in range(VEC):
                    yy = yv[j0 + v] if alive[j0 + v] != 0.0 else -inf
                    emax[v] = yy if yy > emax[v] else emax[v]
            mn = env_min[k]
            mx = env_max[k]
            for v in range(VEC):
                mn = emin[v] if emin[v] < mn else mn
                mx = emax[v] if emax[v] > mx else mx
            env_min[k] = mn
            env_max[k] = mx
            for c in range(n_kept):
                j = kept[c]
                if alive[j] != 0.0:
                    depth_keep[keep_rows[c], k] = yv[j]
            # controller and actuator, in the order of sampling._run_loop
            for j in range(BLOCK):
                y = yv[j]
                e = r - y
                s = e if on_error else -y
                d = alpha * deriv[j] + d_gain * (s - sprev[j])
                deriv[j] = d
                sprev[j] = s
                u = kp * e + integral[j] + d
                ap = a_prev[j]
                lo = ap - band
                lo = -sat if lo < -sat else lo
                hi = ap + band
                hi = sat if hi > sat else hi
                w = lo if u < lo else (hi if u > hi else u)
                a = ap + beta * (w - ap)
                a_prev[j] = a
                rs[j] = a
                err[j] = e
                uv[j] = u
                wv[j] = w
            if aw == 1:
                for j in range(BLOCK):
                    integral[j] = integral[j] + (ki_dt * err[j] + aw_gain * (wv[j] - uv[j]))
            elif aw == 2:
                for j in range(BLOCK):
                    ie = ki_dt * err[j]
                    skip = wv[j] != uv[j] and ie * (uv[j] - wv[j]) > 0.0
                    integral[j] = integral[j] if skip else integral[j] + ie
            else:
                for j in range(BLOCK):
                    integral[j] = integral[j] + ki_dt * err[j]
            # streaming metrics of sample k
            for j in range(BLOCK):
                e = rr - yv[j]
                ev[j] = e
                ae = abs(e)
                iae[j] += h * (ae + ae_prev[j])
                ae_prev[j] = ae
                se = e * e
                ise[j] += h * (se + se_prev[j])
                se_prev[j] = se
                aa = abs(a_prev[j])
                peak[j] = aa if aa > peak[j] else peak[j]
                sat_time[j] += h * lim_prev[j]
                lim_prev[j] = 1.0 if aa >= sat_thr else 0.0
            if k == k0:  # progress p = (y - y0) / size towards the final command
                for j in range(BLOCK):
                    y0[j] = yv[j]
                    size[j] = final - yv[j]
                    sz = size[j]
                    sgn = -1.0 if sz < 0.0 else 1.0
                    sg[j] = sgn
                    a_s = abs(sz)
                    if 0.0 < a_s < inf:
                        th10[j] = first_reaching(a_s, 0.1)
                        th90[j] = first_reaching(a_s, 0.9)
                        el[j], eh[j] = band_edges(a_s, sband)
                    es = (yv[j] - y0[j]) * sgn
                    esv[j] = es
                    t10[j] = tk if es >= th10[j] else nan
                    th10[j] = inf if es >= th10[j] else th10[j]
                    t90[j] = tk if es >= th90[j] else nan
                    th90[j] = inf if es >= th90[j] else th90[j]
                    es_max[j] = es
                    last_out[j] = k if (es > eh[j] or es < el[j]) else -1.0
                    es_last[j] = es
            elif k > k0:
                kf = float(k)
                crossed = 0
                for j in range(BLOCK):
                    es = (yv[j] - y0[j]) * sg[j]
                    esp[j] = esv[j]
                    esv[j] = es
                    es_max[j] = es if es > es_max[j] else es_max[j]
                    crossed |= 1 if (es >= th10[j]) | (es >= th90[j]) else 0
                    outside = (es > eh[j]) | (es < el[j])
                    after = (not outside) & (last_out[j] == kf - 1.0)
                    es_after[j] = es if after else es_after[j]
                    es_last[j] = es if outside else es_last[j]
                    last_out[j] = kf if outside else last_out[j]
                if crossed:
                    _record_crossings(S, tprev, h)
            for c in range(n_kept):
                j = kept[c]
                if alive[j] != 0.0:
                    stern_keep[keep_rows[c], k] = a_prev[j]
            if k == K - 1:
                break
            # delayed held inputs a_{k-n}, a_{k-n-1} (zero before t_0)
            if uniform:
                r0 = ring[(slot - nd0) % L]
                r1 = ring[(slot - nd0 - 1) % L]
                f0 = 1.0 if k - nd0 >= 0 else 0.0
                f1 = 1.0 if k - nd0 - 1 >= 0 else 0.0
                for j in range(BLOCK):
                    u0[j] = r0[j] if f0 != 0.0 else 0.0
                for j in range(BLOCK):
                    u1[j] = r1[j] if f1 != 0.0 else 0.0
            else:
                for j in range(BLOCK):
                    i0 = (slot - ndl[j]) % L
                    i1 = (slot - ndl[j] - 1) % L
                    u0[j] = ring[i0, j] if k - ndl[j] >= 0 else 0.0
                    u1[j] = ring[i1, j] if k - ndl[j] - 1 >= 0 else 0.0
            # x_{k+1} = phi x_k + gamma0 a_{k-n} + gamma1 a_{k-n-1}
            bad = 0
            if True:
                for i in range(n):
                    xi = xn[i]
                    p0 = ph[i, 0]
                    x0 = x[0]
                    for j in range(BLOCK):
                        xi[j] = p0[j] * x0[j]
                    for q in range(1, n):
                        pq = ph[i, q]
                        xq = x[q]
                        for j in range(BLOCK):
                            xi[j] += pq[j] * xq[j]
                    gi = g0[i]
                    for j in range(BLOCK):
                        xi[j] = xi[j] + gi[j] * u0[j]
                    gi = g1[i]
                    for j in range(BLOCK):
                        xi[j] = xi[j] + gi[j] * u1[j]
                x0 = xn[0]
                for j in range(BLOCK):
                    nrm[j] = x0[j] * x0[j]
                for i in range(1, n):
                    xi = xn[i]
                    for j in range(BLOCK):
                        nrm[j] += xi[j] * xi[j]
                for j in range(BLOCK):
                    bad |= 0 if nrm[j] < bound2 else 1
                x, xn = xn, x
                xo = x[out]
                for j in range(BLOCK):
                    yv[j] = xo[j]
            if bad:  # rare: stop the lanes that left the bound, make them inert
                for j in range(BLOCK):
                    if not (nrm[j] < bound2):
                        if alive[j] != 0.0:
                            alive[j] = 0.0
                            div_time[j] = (k + 1) * dt
                        yv[j] = 0.0
                        for i in range(n):
                            x[i, j] = 0.0
                            g0[i, j] = 0.0
                            g1[i, j] = 0.0
                            for q in range(n):
                                ph[i, q, j] = 0.0
                        for r_ in range(_NRM):
                            S[r_ * B + j] = 0.0
        _finish_block(S, metrics, b0, m, K, k0, dt, sband, saturated, -1.0)


def _new_block(
    b0: int, m: int, nd: Any, keep_slot: Any
) -> tuple[Any, Any, Any, Any, Any]:  # pragma: no cover - numba
    """The work array of the block of lanes b0 .. b0 + m - 1 (rows initialised; padding
    lanes dead), its lanes' whole-sample delays, a zero delay ring, and its kept lanes
    with their rows in the kept series."""
    B = BLOCK
    S = np.zeros(_NS * B)
    for j in range(B):
        S[_SIZE * B + j] = 1.0
        S[_SG * B + j] = 1.0
        S[_TH10 * B + j] = np.inf  # progress inert until the final command step
        S[_TH90 * B + j] = np.inf
        S[_EL * B + j] = -np.inf
        S[_EH * B + j] = np.inf
        S[_T10 * B + j] = np.nan
        S[_T90 * B + j] = np.nan
        S[_EMAX * B + j] = -np.inf
        S[_LOUT * B + j] = -1.0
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
    return S, ndl, np.zeros((L, B)), kept, keep_rows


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
    f_{k-1}) (:func:`_numba_block_kernel`). Else (:func:`_make_kernel4`) they hold plain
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


def _make_fused4(plain: bool, limited: bool, aw: int, on_error: bool, out: int) -> Any:
    """The per-sample pass of a 4-state block, specialised (numba compiles the closure with
    these constants) on

    * ``plain``: no whole-sample input delay and gamma1 = 0 in the batch, so the held
      inputs are a_k itself and nothing else (the ring and rows _U0, _U1 are not used);
    * ``limited``: a finite rate limit (else the reachable set is the saturation range);
    * the anti-windup code ``aw``, the derivative's input and the output state ``out``
      (``CI_ANTI_WINDUP``, ``CI_ON_ERROR``, ``CI_OUTPUT`` of ``_batch_kernels``).

    The specialisations drop operations that would add or select nothing (gamma1 u1 = 0
    changes at most the sign of a zero), so a lane gets the same bits in any block.
    """

    def fused4(
        S: Any, cf: Any, ci: Any, r: float, rr: float, h: float, kf: float
    ) -> tuple[int, int, int]:  # pragma: no cover - numba
        """Sample k for all lanes of the block: controller, actuator, integral, streaming
        metrics, progress towards the final command and x_{k+1}, per lane in that order.

        Returns bit 0: a lane left the divergence bound; bit 1: a lane first reached 10 %
        or 90 % (see :func:`_record_crossings`); and the order keys (:func:`_order_key`)
        of the smallest and largest y_k of the live lanes (the envelope). Products that
        are summed use fused multiply-adds (:func:`_fma`).
        """
        kp = cf[1]
        ki_dt = cf[2]
        alpha = cf[3]
        d_gain = cf[4]
        aw_gain = cf[5]
        sat = cf[6]
        band = cf[7]
        beta = cf[8]
        bound2 = cf[9]
        sat_thr = cf[12]
        B = BLOCK
        bad = 0
        crossed = 0
        kmin = _KEY_MAX
        kmax = -_KEY_MAX
        for j in range(BLOCK):
            y = S[_YV * B + j]
            # envelope: an integer min/max reduction (vectorises; a float one does not)
            key = _order_key(y)
            live = S[_ALIVE * B + j] != 0.0
            kmin = min(kmin, key if live else _KEY_MAX)
            kmax = max(kmax, key if live else -_KEY_MAX)
            # controller and actuator (as sampling._run_loop)
            e = r - y
            s = e if on_error else -y
            d = _fma(alpha, S[_DER * B + j], d_gain * (s - S[_SPR * B + j]))
            S[_DER * B + j] = d
            S[_SPR * B + j] = s
            ig = S[_INT * B + j]
            u = _fma(kp, e, ig) + d
            ap = S[_AP * B + j]
            if limited:
                lo = ap - band
                lo = -sat if lo < -sat else lo
                hi = ap + band
                hi = sat if hi > sat else hi
            else:
                lo = -sat
                hi = sat
            w = lo if u < lo else (hi if u > hi else u)
            a = _fma(beta, w - ap, ap)
            S[_AP * B + j] = a
            if aw == 1:  # back-calculation
                ig = ig + _fma(aw_gain, w - u, ki_dt * e)
            elif aw == 2:  # conditional integration
                ie = ki_dt * e
                skip = (w != u) & (ie * (u - w) > 0.0)
                ig = ig if skip else ig + ie
            else:
                ig = _fma(ki_dt, e, ig)
            S[_INT * B + j] = ig
            # streaming metrics: sums of |e|, e^2 and of the samples at the travel limit
            # (the trapezoids on the uniform grid, see _finish_block; the caller keeps
            # the first sample's |e|, e^2 and writes the last one's error)
            em = rr - y
            ae = abs(em)
            S[_IAE * B + j] = S[_IAE * B + j] + ae
            S[_ISE * B + j] = _fma(em, em, S[_ISE * B + j])
            aa = abs(a)
            pk = S[_PEAK * B + j]
            S[_PEAK * B + j] = aa if aa > pk else pk
            S[_SATT * B + j] = S[_SATT * B + j] + (1.0 if aa >= sat_thr else 0.0)
            # progress p = (y - y0) / size as es = p |size| = (y - y0) sg, exactly (y sg
            # and y0 sg are exact); compared with exact thresholds instead of dividing
            es = _fma(y, S[_SG * B + j], -S[_Y0S * B + j])
            S[_ESP * B + j] = S[_ESV * B + j]
            S[_ESV * B + j] = es
            emx = S[_EMAX * B + j]
            S[_EMAX * B + j] = es if es > emx else emx
            crossed |= 1 if (es >= S[_TH10 * B + j]) | (es >= S[_TH90 * B + j]) else 0
            outside = (es > S[_EH * B + j]) | (es < S[_EL * B + j])
            lout = S[_LOUT * B + j]
            after = (not outside) & (lout == kf - 1.0)
            S[_ESAFTER * B + j] = es if after else S[_ESAFTER * B + j]
            S[_ESLAST * B + j] = es if outside else S[_ESLAST * B + j]
            S[_LOUT * B + j] = kf if outside else lout
            # x_{k+1} = phi x_k + gamma0 a_{k-n} + gamma1 a_{k-n-1}
            if plain:
                w0 = a
                w1 = 0.0
            else:
                nd_zero = S[_NDZ * B + j] != 0.0  # a_k is computed here, not in the ring
                w0 = S[_U0 * B + j]  # (loaded unconditionally: a conditional load
                w1 = S[_U1 * B + j]  # blocks vectorising)
                w0 = a if nd_zero else w0
                w1 = ap if nd_zero else w1
            a0 = S[(_X + 0) * B + j]
            a1 = S[(_X + 1) * B + j]
            a2 = S[(_X + 2) * B + j]
            a3 = S[(_X + 3) * B + j]
            v0 = S[(_PH + 0) * B + j] * a0
            v0 = _fma(S[(_PH + 1) * B + j], a1, v0)
            v0 = _fma(S[(_PH + 2) * B + j], a2, v0)
            v0 = _fma(S[(_PH + 3) * B + j], a3, v0)
            v0 = _fma(S[(_G0 + 0) * B + j], w0, v0)
            v1 = S[(_PH + 4) * B + j] * a0
            v1 = _fma(S[(_PH + 5) * B + j], a1, v1)
            v1 = _fma(S[(_PH + 6) * B + j], a2, v1)
            v1 = _fma(S[(_PH + 7) * B + j], a3, v1)
            v1 = _fma(S[(_G0 + 1) * B + j], w0, v1)
            v2 = S[(_PH + 8) * B + j] * a0
            v2 = _fma(S[(_PH + 9) * B + j], a1, v2)
            v2 = _fma(S[(_PH + 10) * B + j], a2, v2)
            v2 = _fma(S[(_PH + 11) * B + j], a3, v2)
            v2 = _fma(S[(_G0 + 2) * B + j], w0, v2)
            v3 = S[(_PH + 12) * B + j] * a0
            v3 = _fma(S[(_PH + 13) * B + j], a1, v3)
            v3 = _fma(S[(_PH + 14) * B + j], a2, v3)
            v3 = _fma(S[(_PH + 15) * B + j], a3, v3)
            v3 = _fma(S[(_G0 + 3) * B + j], w0, v3)
            if not plain:
                v0 = _fma(S[(_G1 + 0) * B + j], w1, v0)
                v1 = _fma(S[(_G1 + 1) * B + j], w1, v1)
                v2 = _fma(S[(_G1 + 2) * B + j], w1, v2)
                v3 = _fma(S[(_G1 + 3) * B + j], w1, v3)
            S[(_X + 0) * B + j] = v0
            S[(_X + 1) * B + j] = v1
            S[(_X + 2) * B + j] = v2
            S[(_X + 3) * B + j] = v3
            nr = _fma(v3, v3, _fma(v2, v2, _fma(v1, v1, v0 * v0)))
            S[_NRM * B + j] = nr
            bad |= 0 if nr < bound2 else 1
            if out == 0:
                S[_YV * B + j] = v0
            elif out == 1:
                S[_YV * B + j] = v1
            elif out == 2:
                S[_YV * B + j] = v2
            else:
                S[_YV * B + j] = v3
        return bad | (crossed << 1), kmin, kmax

    return fused4


def _fma(a: float, b: float, c: float) -> float:
    """a b + c; compiled, a fused multiply-add (one rounding) where the CPU has FMA."""
    return a * b + c


def _make_kernel4(variant: tuple[bool, bool, int, bool, int]) -> Any:
    """The block kernel for 4-state plants around the :func:`_make_fused4` pass of
    ``variant`` (its arguments), which :func:`compiled_kernel` binds to ``_FUSED4`` while
    this kernel compiles (the kernel's cache key holds ``variant``).

    Same arguments and outputs as :func:`_numba_block_kernel`; each sample of a block is
    one call of the pass (plus the delay ring when it is not ``plain``), so every lane
    goes through the same code whatever its block.
    """

    def kernel4(
        phi: Any,
        gamma0: Any,
        gamma1: Any,
        nd: Any,
        ref: Any,
        raw: Any,
        cf: Any,
        ci: Any,
        keep_slot: Any,
        lane_lo: int,
        lane_hi: int,
        metrics: Any,
        depth_keep: Any,
        stern_keep: Any,
        env_min: Any,
        env_max: Any,
    ) -> None:  # pragma: no cover - numba
        plain = variant[0]
        B = BLOCK
        K = ref.shape[0]
        dt = cf[0]
        bound2 = cf[9]
        k0 = ci[3]
        for b0 in range(lane_lo, lane_hi, BLOCK):
            m = min(BLOCK, lane_hi - b0)
            S, ndl, ring, kept, keep_rows = _new_block(b0, m, nd, keep_slot)
            L = ring.shape[0]
            for i in range(4):
                for j in range(m):
                    S[(_G0 + i) * B + j] = gamma0[i, b0 + j]
                    S[(_G1 + i) * B + j] = gamma1[i, b0 + j]
                for q in range(4):
                    for j in range(m):
                        S[(_PH + 4 * i + q) * B + j] = phi[i, q, b0 + j]
            for k in range(K):
                tk = k * dt
                tprev = (k - 1) * dt
                h = tk - tprev if k > 0 else 0.0
                rr = raw[k]
                kf = float(k)
                slot = k % L
                if k == k0:
                    _start_progress(S, cf[10], cf[11])
                # held inputs a_{k-n}, a_{k-n-1}, zero before t_0 (lanes without a
                # whole-sample delay take a_k, a_{k-1} inside the pass; a plain pass
                # needs neither the ring nor these rows)
                if not plain:
                    for j in range(B):
                        n0 = ndl[j]
                        i0 = (slot - n0) % L
                        i1 = (slot - n0 - 1) % L
                        S[_U0 * B + j] = ring[i0, j] if k - n0 >= 0 else 0.0
                        S[_U1 * B + j] = ring[i1, j] if k - n0 - 1 >= 0 else 0.0
                for c in range(kept.shape[0]):
                    j = kept[c]
                    if S[_ALIVE * B + j] != 0.0:
                        depth_keep[keep_rows[c], k] = S[_YV * B + j]
                if k == 0:  # the trapezoids' first end (see _finish_block)
                    for j in range(B):
                        e = rr - S[_YV * B + j]
                        S[_AEP * B + j] = abs(e)
                        S[_SEP * B + j] = e * e
                if k == K - 1:
                    for j in range(B):
                        S[_EV * B + j] = rr - S[_YV * B + j]
                flags, kmin, kmax = _FUSED4(S, cf, ci, ref[k], rr, h, kf)
                if kmin != _KEY_MAX:  # some lane is live
                    mn = _from_order_key(kmin)
                    mx = _from_order_key(kmax)
                    env_min[k] = mn if mn < env_min[k] else env_min[k]
                    env_max[k] = mx if mx > env_max[k] else env_max[k]
                if not plain:
                    for j in range(B):
                        ring[slot, j] = S[_AP * B + j]
                if flags & 2:
                    _record_crossings(S, tprev, h)
                for c in range(kept.shape[0]):
                    j = kept[c]
                    if S[_ALIVE * B + j] != 0.0:
                        stern_keep[keep_rows[c], k] = S[_AP * B + j]
                if k == K - 1:
                    break
                if flags & 1:  # rare: stop the lanes that left the bound, make them inert
                    for j in range(B):
                        if not (S[_NRM * B + j] < bound2):
                            if S[_ALIVE * B + j] != 0.0:
                                S[_ALIVE * B + j] = 0.0
                                S[_DIVT * B + j] = (k + 1) * dt
                            S[_YV * B + j] = 0.0
                            for r_ in range(_NRM):
                                S[r_ * B + j] = 0.0
            _finish_block(S, metrics, b0, m, K, k0, dt, cf[11], ci[4] != 0, cf[12])

    return kernel4


_FUSED4: Any = None  # the pass a _make_kernel4 kernel calls; bound while it compiles


def _start_progress(S: Any, final: float, sband: float) -> None:  # pragma: no cover - numba
    """At the final command step: y0, size, the exact thresholds of the progress metrics,
    and the progress records reset (they ran inert before, with infinite thresholds)."""
    B = BLOCK
    for j in range(B):
        y = S[_YV * B + j]
        S[_Y0 * B + j] = y
        sz = final - y
        S[_SIZE * B + j] = sz
        sgn = -1.0 if sz < 0.0 else 1.0
        S[_SG * B + j] = sgn
        S[_Y0S * B + j] = y * sgn
        a_s = abs(sz)
        if 0.0 < a_s < np.inf:
            S[_TH10 * B + j] = first_reaching(a_s, 0.1)
            S[_TH90 * B + j] = first_reaching(a_s, 0.9)
            lo, hi = band_edges(a_s, sband)
            S[_EL * B + j] = lo
            S[_EH * B + j] = hi
        else:  # no step (metrics undefined): nothing crosses, nothing is outside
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


def _record_crossings(S: Any, tprev: float, h: float) -> None:  # pragma: no cover - numba
    """Rare: lanes whose progress first reached 10 % or 90 % at this sample get the
    crossing time interpolated between this sample and the one before (as
    :func:`auvdepth.metrics.step_metrics`), and their threshold is retired (+inf)."""
    B = BLOCK
    for j in range(BLOCK):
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


_KERNELS: dict[Any, Any] = {}
_LOCK = threading.Lock()
_CACHE = os.environ.get("AUVDEPTH_NUMBA_CACHE", "1") != "0"


def numba_available() -> bool:
    """True if numba can be imported."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


#: The Python originals of the functions rebound to compiled ones by :func:`compiled_kernel`.
PYTHON_FUNCTIONS: dict[str, Any] = {}


def _forced_vector_width() -> int:
    """8 doubles per SIMD vector on a host with AVX-512F, else 0 (LLVM chooses).

    LLVM's cost model prefers 256-bit vectors on AVX-512 CPUs (a compromise for code
    that mixes scalar and vector work); this kernel is almost all lane-parallel
    arithmetic and runs faster with 512-bit vectors (see benchmarks/bench_batch.py).
    Left to LLVM when numba is told to target another CPU (``NUMBA_CPU_NAME``/
    ``NUMBA_CPU_FEATURES``, e.g. for portable caches).
    """
    return 8 if _host_feature("avx512f") else 0


def _host_feature(name: str) -> bool:
    """Whether numba compiles for this host's CPU and it has feature ``name`` (False when
    numba is told to target another CPU, ``NUMBA_CPU_NAME`` / ``NUMBA_CPU_FEATURES``)."""
    import numba
    from llvmlite import binding

    config: Any = numba.config
    if config.CPU_NAME or config.CPU_FEATURES:
        return False
    try:
        return bool(binding.get_host_cpu_features().get(name, False))
    except RuntimeError:  # features not readable on this host
        return False


@contextlib.contextmanager
def _llvm_vector_width(width: int) -> Iterator[None]:
    """LLVM's loop vectoriser forced to ``width`` lanes while compiling (0: its choice).

    The option is process-wide; it is restored to LLVM's default on exit.
    """
    if not width:
        yield
        return
    from llvmlite import binding

    binding.set_option("auvdepth", f"-force-vector-width={width}")
    try:
        with _without_vectoriser_remarks():
            yield
    finally:
        binding.set_option("auvdepth", "-force-vector-width=0")


@contextlib.contextmanager
def _without_vectoriser_remarks() -> Iterator[None]:
    """Drop LLVM's "loop not vectorized" remarks (printed on the C stderr for each scalar
    loop once a vector width is forced); anything else written to stderr meanwhile is
    passed on when the block ends."""
    import sys
    import tempfile

    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            kept = [
                line
                for line in tmp.read().decode(errors="replace").splitlines(keepends=True)
                if not (line.startswith("remark: ") and "loop not vectorized" in line)
            ]
            if kept:
                sys.stderr.write("".join(kept))


def _bind_bit_intrinsics() -> None:
    """Replace _order_key / _from_order_key by numba intrinsics (an LLVM bitcast) and
    _fma by LLVM's fused multiply-add where the CPU has one."""
    import numba
    from llvmlite import ir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    def keyed(to_int: bool) -> Any:
        src, dst = (types.float64, types.int64) if to_int else (types.int64, types.float64)
        ty = ir.IntType(64) if to_int else ir.DoubleType()

        @intrinsic
        def bitcast(typingctx: Any, x: Any) -> Any:
            def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
                return builder.bitcast(args[0], ty)

            return dst(src), codegen

        return bitcast

    to_bits, from_bits = keyed(True), keyed(False)
    mask = 0x7FFFFFFFFFFFFFFF

    def order_key(x: float) -> int:  # pragma: no cover - numba
        b = to_bits(x)
        return b ^ ((b >> 63) & mask)

    def from_order_key(k: int) -> float:  # pragma: no cover - numba
        return from_bits(k ^ ((k >> 63) & mask))

    def llvm_fma_typer(typingctx: Any, a: Any, b: Any, c: Any) -> Any:
        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            dbl = ir.DoubleType()
            fn = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(dbl, [dbl, dbl, dbl]), "llvm.fma.f64"
            )
            return builder.call(fn, args)

        return types.float64(types.float64, types.float64, types.float64), codegen

    llvm_fma: Any = intrinsic(llvm_fma_typer)
    if _host_feature("fma"):

        def fma(a: float, b: float, c: float) -> float:  # pragma: no cover - numba
            return llvm_fma(a, b, c)

    else:  # one rounding would be emulated in software: keep two

        def fma(a: float, b: float, c: float) -> float:  # pragma: no cover - numba
            return a * b + c

    PYTHON_FUNCTIONS["_order_key"] = _order_key
    PYTHON_FUNCTIONS["_from_order_key"] = _from_order_key
    PYTHON_FUNCTIONS["_fma"] = _fma
    for name, fn in (
        ("_order_key", order_key),
        ("_from_order_key", from_order_key),
        ("_fma", fma),
    ):
        globals()[name] = numba.njit(
            nogil=True, cache=_CACHE, error_model="numpy", boundscheck=False
        )(fn)


def _bind_helpers() -> None:
    """Rebind the helpers the kernels call (module globals) to compiled functions."""
    import numba

    _bind_bit_intrinsics()
    for name in (
        "_new_block",
        "_finish_block",
        "_start_progress",
        "_record_crossings",
        "first_reaching",
        "band_edges",
        "_inside_band",
    ):
        PYTHON_FUNCTIONS[name] = globals()[name]
        globals()[name] = _jit(numba)(globals()[name])


def _jit(numba: Any) -> Any:
    return numba.njit(
        nogil=True, cache=_CACHE, error_model="numpy", boundscheck=False, fastmath=False
    )


def compiled_kernel(args: tuple[Any, ...], plain: bool, limited: bool) -> Any:
    """The numba-compiled block kernel for these call arguments.

    For 4-state plants :func:`_make_kernel4` with the pass for ``plain``, ``limited`` and
    the settings in ``ci`` (``args[7]``), else :func:`_numba_block_kernel`. Compiled (or
    loaded from numba's on-disk cache) on first use of each variant, with the vector
    width of :func:`_forced_vector_width`.
    """
    global _FUSED4
    import numba

    n = args[0].shape[0]
    ci = args[7]
    variant = (plain, limited, int(ci[2]), bool(ci[1] != 0), int(ci[0]))
    key: Any = variant if n == 4 else "any"
    with _LOCK:
        if not _KERNELS:
            _bind_helpers()
        kernel = _KERNELS.get(key)
        if kernel is None:
            with _llvm_vector_width(_forced_vector_width()):
                if n == 4:
                    _FUSED4 = _jit(numba)(_make_fused4(*variant))
                    kernel = _jit(numba)(_make_kernel4(variant))
                else:
                    kernel = _jit(numba)(_numba_block_kernel)
                kernel.compile(tuple(numba.typeof(a) for a in args))
            _KERNELS[key] = kernel
    return kernel


# --------------------------------------------------------------------------- ZOH


def _expm_aug(A: Any, B: Any, h: float, taylor: int) -> Any:  # pragma: no cover - numba
    """e^{M h} for M = [[A, B], [0, 0]], as ``batch._expm_batch`` computes it for one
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
    ``batch.discretize_batch`` does."""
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


_ZOH: Any = None


def compiled_zoh() -> Any:
    """:func:`zoh_lanes`, compiled (or loaded from numba's cache) on first use."""
    global _ZOH
    with _LOCK:
        if _ZOH is None:
            import numba

            PYTHON_FUNCTIONS["_expm_aug"] = _expm_aug
            globals()["_expm_aug"] = _jit(numba)(_expm_aug)
            _ZOH = _jit(numba)(zoh_lanes)
    return _ZOH
