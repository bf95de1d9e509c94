"""Compiled batch kernel for plants of any state size (internal; see
:mod:`auvdepth._kernel_numba`): IPDT models and transfer functions; 4-state plants use
:mod:`auvdepth._kernel4`."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._batch_kernels import BLOCK, VEC
from ._kernel_block import (  # work-array rows; helpers (rebound to compiled ones)
    _AEP,
    _ALIVE,
    _AP,
    _DER,
    _EH,
    _EL,
    _EMAX,
    _ERR,
    _ESAFTER,
    _ESLAST,
    _ESP,
    _ESV,
    _EV,
    _IAE,
    _INT,
    _ISE,
    _LIMP,
    _LOUT,
    _NRM,
    _PEAK,
    _SATT,
    _SEP,
    _SG,
    _SPR,
    _TH10,
    _TH90,
    _U0,
    _U1,
    _UV,
    _WV,
    _Y0,
    _YV,
    _finish_block,
    _new_block,
    _record_crossings,
    _record_kept,
    _start_progress,
    _stop_diverged,
)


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
    """Plants of any state size (those of 4 or fewer use :func:`_make_kernel4`, padded by
    ``batch._padded_plants``): lanes lane_lo ..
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
        sg = S[_SG * B : (_SG + 1) * B]
        esv = S[_ESV * B : (_ESV + 1) * B]
        esp = S[_ESP * B : (_ESP + 1) * B]
        es_max = S[_EMAX * B : (_EMAX + 1) * B]
        th10 = S[_TH10 * B : (_TH10 + 1) * B]
        th90 = S[_TH90 * B : (_TH90 + 1) * B]
        el = S[_EL * B : (_EL + 1) * B]
        eh = S[_EH * B : (_EH + 1) * B]
        last_out = S[_LOUT * B : (_LOUT + 1) * B]
        es_last = S[_ESLAST * B : (_ESLAST + 1) * B]
        es_after = S[_ESAFTER * B : (_ESAFTER + 1) * B]
        alive = S[_ALIVE * B : (_ALIVE + 1) * B]
        emin = np.empty(VEC)
        emax = np.empty(VEC)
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
            _record_kept(S, _YV, kept, keep_rows, depth_keep, k, 0, B)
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
                a = w if beta == 1.0 else ap + beta * (w - ap)  # 1: no lag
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
                _start_progress(S, final, sband, 0, B)
            if k >= k0:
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
                    _record_crossings(S, tprev, h, 0, B)
            _record_kept(S, _AP, kept, keep_rows, stern_keep, k, 0, B)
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
            if bad:  # rare: lanes left the divergence bound; their plant here too
                _stop_diverged(S, bound2, (k + 1) * dt, 0, B)
                for j in range(BLOCK):
                    if alive[j] == 0.0:
                        for i in range(n):
                            x[i, j] = 0.0
                            g0[i, j] = 0.0
                            g1[i, j] = 0.0
                            for q in range(n):
                                ph[i, q, j] = 0.0
        _finish_block(S, metrics, b0, m, K, k0, dt, sband, saturated, -1.0)
