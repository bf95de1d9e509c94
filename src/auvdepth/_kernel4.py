"""Compiled batch kernel for 4-state plants (internal; see :mod:`auvdepth._kernel_numba`).

The lanes of a block run in groups of ``W`` (one SIMD vector, :mod:`auvdepth._simd`),
each group through all samples before the next, its whole state (plant coefficients,
plant and controller state, streaming metrics) held in vector values, so in registers,
across the time loop. Rare events (the final command step, a first 10 % / 90 % crossing,
a lane leaving the divergence bound, a kept lane's sample) write the group's state to the
block's work array and call the shared helpers of :mod:`auvdepth._kernel_block` for the
group's lanes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._batch_kernels import BLOCK
from ._kernel_block import (  # work-array rows; helpers (rebound to compiled ones)
    _AEP,
    _ALIVE,
    _AP,
    _DER,
    _DIVT,
    _EH,
    _EL,
    _EMAX,
    _ESAFTER,
    _ESLAST,
    _ESP,
    _ESV,
    _EV,
    _G0,
    _G1,
    _IAE,
    _INT,
    _ISE,
    _LOUT,
    _NDZ,
    _NRM,
    _PEAK,
    _PH,
    _SATT,
    _SEP,
    _SG,
    _SPR,
    _TH10,
    _TH90,
    _X,
    _Y0S,
    _YV,
    _finish_block,
    _new_block,
    _record_crossings,
    _start_progress,
    _stop_diverged,
)
from ._simd import (
    W,
    envelope_update,
    mand,
    many,
    mor,
    vabs,
    vadd,
    veq,
    vge,
    vgt,
    vload,
    vlt,
    vmul,
    vne,
    vneg,
    vnlt,
    vsel,
    vsplat,
    vstore,
    vstore_where,
    vsub,
)

assert BLOCK % W == 0


def _plant(S: Any, o: int) -> tuple[Any, ...]:  # pragma: no cover - numba
    """The plants of lanes o .. o + W - 1 of a block: phi (16 vecs, row-major), gamma0,
    gamma1 (4 each)."""
    B = BLOCK
    return (
        vload(S, (_PH + 0) * B + o),
        vload(S, (_PH + 1) * B + o),
        vload(S, (_PH + 2) * B + o),
        vload(S, (_PH + 3) * B + o),
        vload(S, (_PH + 4) * B + o),
        vload(S, (_PH + 5) * B + o),
        vload(S, (_PH + 6) * B + o),
        vload(S, (_PH + 7) * B + o),
        vload(S, (_PH + 8) * B + o),
        vload(S, (_PH + 9) * B + o),
        vload(S, (_PH + 10) * B + o),
        vload(S, (_PH + 11) * B + o),
        vload(S, (_PH + 12) * B + o),
        vload(S, (_PH + 13) * B + o),
        vload(S, (_PH + 14) * B + o),
        vload(S, (_PH + 15) * B + o),
        vload(S, (_G0 + 0) * B + o),
        vload(S, (_G0 + 1) * B + o),
        vload(S, (_G0 + 2) * B + o),
        vload(S, (_G0 + 3) * B + o),
        vload(S, (_G1 + 0) * B + o),
        vload(S, (_G1 + 1) * B + o),
        vload(S, (_G1 + 2) * B + o),
        vload(S, (_G1 + 3) * B + o),
    )


def _lane_state(S: Any, o: int) -> tuple[Any, ...]:  # pragma: no cover - numba
    """x (4 vecs), y and the mask of live lanes of lanes o .. o + W - 1 of a block."""
    B = BLOCK
    return (
        vload(S, (_X + 0) * B + o),
        vload(S, (_X + 1) * B + o),
        vload(S, (_X + 2) * B + o),
        vload(S, (_X + 3) * B + o),
        vload(S, _YV * B + o),
        vne(vload(S, _ALIVE * B + o), 0.0),
    )


def _next_threshold(S: Any, o: int) -> Any:  # pragma: no cover - numba
    """min(TH10, TH90) of lanes o .. o + W - 1: the next progress threshold to cross
    (TH10 <= TH90; a crossed one is retired to +inf)."""
    B = BLOCK
    th10 = vload(S, _TH10 * B + o)
    th90 = vload(S, _TH90 * B + o)
    return vsel(vlt(th90, th10), th90, th10)


def _progress_state(S: Any, o: int) -> tuple[Any, ...]:  # pragma: no cover - numba
    """sign(size), -y0 sign(size), the next threshold, the band's ends and the largest
    progress so far of lanes o .. o + W - 1 (set by ``_new_block``, reset by
    ``_start_progress``)."""
    B = BLOCK
    return (
        vload(S, _SG * B + o),
        vneg(vload(S, _Y0S * B + o)),
        _next_threshold(S, o),
        vload(S, _EL * B + o),
        vload(S, _EH * B + o),
        vload(S, _EMAX * B + o),
    )


def _make_group4(
    plain: bool,
    limited: bool,
    aw: int,
    on_error: bool,
    out: int,
    tracked: bool,
    saturated: bool,
    lagged: bool,
    filtered: bool,
    integrating: bool,
) -> Any:
    """All samples of one group of ``W`` lanes, specialised (numba compiles the closure
    with these constants) on

    * ``plain``: no whole-sample input delay and gamma1 = 0 in the batch, so the held
      input is a_k itself (no delay ring, no gamma1 term);
    * ``limited``: a finite rate limit (the reachable set a_{k-1} +- band);
    * the anti-windup code ``aw``, the derivative's input and the output state ``out``
      (``CI_ANTI_WINDUP``, ``CI_ON_ERROR``, ``CI_OUTPUT`` of ``_batch_kernels``);
    * ``tracked``: the tracked reference differs from the raw command (a pre-filter), so
      the metrics' error rr - y is not the controller's r - y;
    * ``saturated``: a finite travel limit (else no clip to +-sat and no time at the
      limit: both would compare with infinity);
    * ``lagged``: an actuator lag (beta < 1; without one the applied angle is the
      commanded one, as in ``sampling._run_loop``);
    * ``filtered``: a derivative filter (alpha > 0; else no alpha D term);
    * ``integrating``: an integral term (ki > 0 or an anti-windup scheme; else the
      integral stays 0, as ``sampling._run_loop`` skips it).

    The specialisations drop operations that would add or select nothing (gamma1 u1 = 0
    or alpha D = 0 change at most the sign of a zero term, which cannot reach u: the
    integral is never -0), so a lane gets the same bits in any batch and in every pass.
    ``vfma`` is bound to :func:`auvdepth._simd.make_fma` for this host while the kernel
    compiles (one rounding where the CPU has FMA, as ``_kernel_block._fma``).
    """

    def group4(
        S: Any,
        o: int,
        ring: Any,
        off0: Any,
        gather: Any,
        series: Any,
        has_kept: bool,
        ks: Any,
        ref: Any,
        raw: Any,
        cf: Any,
        k0: int,
        env_lo: Any,
        env_hi: Any,
    ) -> None:  # pragma: no cover - numba
        """Lanes o .. o + W - 1 of the block in ``S`` (set up by ``_new_block``) through
        all samples, in the order of ``sampling._run_loop`` per lane: controller,
        actuator, integral, streaming metrics, progress towards the final command and
        x_{k+1}; their end state written back to ``S`` for ``_finish_block``.

        ``ring`` (2 L BLOCK, row-major (2 L, BLOCK)) holds the applied angles of the last
        L samples, each in rows r and r + L (so that row slot + L - n_j is one without a
        wrap), ``off0[j]`` = L - n_j for the whole-sample delay n_j < L of lane j, and
        ``gather`` is scratch for W doubles (not used when ``plain``), ``ks`` holds
        0.0, 1.0, .., K - 1 (the sample numbers as doubles, loaded, not counted). When
        ``has_kept``, ``series`` (2 K W) receives y_k and a_k of the group's lanes (rows
        k and K + k of W each; a diverged lane's samples from its divergence on are not
        read). ``env_lo``, ``env_hi`` (K W) hold
        per sample the running min / max of y_k of each lane position over the live
        lanes of the groups run so far (``_simd.envelope_update``).
        """
        B = BLOCK
        K = ref.shape[0]
        L = ring.shape[0] // (2 * B)
        w0_prev = vsplat(0.0)  # a before t_0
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
        # plant (reloaded when lanes diverge: _stop_diverged zeroes theirs)
        P = _plant(S, o)
        x0, x1, x2, x3, y, alive = _lane_state(S, o)
        ndz = vne(vload(S, _NDZ * B + o), 0.0)
        # controller and actuator
        der = vload(S, _DER * B + o)
        spr = vload(S, _SPR * B + o)  # s_{k-1}; on the measurement (s = -y) kept as -s
        if not on_error:
            spr = vneg(spr)
        ig = vload(S, _INT * B + o)
        ap = vload(S, _AP * B + o)
        # streaming metrics
        iae = vload(S, _IAE * B + o)
        ise = vload(S, _ISE * B + o)
        peak = vload(S, _PEAK * B + o)
        satt = vload(S, _SATT * B + o)
        em = vsub(raw[0], y)
        # progress (inert before the final command step: infinite thresholds)
        sg, ny0s, thn, el, eh, emax = _progress_state(S, o)
        esv = vload(S, _ESV * B + o)
        # rows _LOUT, _ESLAST, _ESAFTER are updated in S by masked stores (no registers)
        prev_out = veq(vload(S, _LOUT * B + o), -1.0)  # the previous sample was outside
        # the trapezoids' first end (see _finish_block)
        vstore(S, _AEP * B + o, vabs(em))
        vstore(S, _SEP * B + o, vmul(em, em))
        slot = 0
        for k in range(K):
            rr = raw[k]
            kf = vsplat(ks[k])  # k in every lane (exact: k < 2^53)
            if k == k0:
                vstore(S, _YV * B + o, y)
                _start_progress(S, final, sband, o, o + W)
                sg, ny0s, thn, el, eh, emax = _progress_state(S, o)
                prev_out = veq(vload(S, _LOUT * B + o), vsplat(k - 1.0))
            if has_kept:  # y_k (read back up to each lane's divergence)
                vstore(series, k * W, y)
            envelope_update(env_lo, env_hi, k * W, y, alive)  # of the live lanes
            # controller and actuator (as sampling._run_loop)
            e = vsub(ref[k], y)
            if on_error:
                ds = vsub(e, spr)
                spr = e
            else:  # (-y) - (-y_{k-1}) = y_{k-1} - y, the same bits without a negation
                ds = vsub(spr, y)
                spr = y
            if filtered:
                d = vfma(alpha, der, vmul(d_gain, ds))
                der = d
            else:
                d = vmul(d_gain, ds)
            u = vadd(vfma(kp, e, ig), d)
            if limited:  # the set reachable in one sample, within the travel
                lo = vsub(ap, band)
                hi = vadd(ap, band)
                if saturated:
                    lo = vsel(vlt(lo, -sat), -sat, lo)
                    hi = vsel(vgt(hi, sat), sat, hi)
                w = vsel(vlt(u, lo), lo, vsel(vgt(u, hi), hi, u))
            elif saturated:
                w = vsel(vlt(u, -sat), -sat, vsel(vgt(u, sat), sat, u))
            else:
                w = u
            a = vfma(beta, vsub(w, ap), ap) if lagged else w
            ap = a
            if aw == 1:  # back-calculation
                ig = vadd(ig, vfma(aw_gain, vsub(w, u), vmul(ki_dt, e)))
            elif aw == 2:  # conditional integration
                ie = vmul(ki_dt, e)
                skip = mand(vne(w, u), vgt(vmul(ie, vsub(u, w)), 0.0))
                ig = vsel(skip, ig, vadd(ig, ie))
            elif integrating:
                ig = vfma(ki_dt, e, ig)
            # streaming metrics: sums of |e|, e^2 and of the samples at the travel limit
            em = vsub(rr, y) if tracked else e
            iae = vadd(iae, vabs(em))
            ise = vfma(em, em, ise)
            aa = vabs(a)
            peak = vsel(vgt(aa, peak), aa, peak)
            if saturated:
                satt = vsel(vge(aa, sat_thr), vadd(satt, 1.0), satt)
            # progress es = (y - y0) sg, compared with exact thresholds
            es = vfma(y, sg, ny0s)
            esp = esv
            esv = es
            emax = vsel(vgt(es, emax), es, emax)
            crossed = vge(es, thn)
            outside = mor(vgt(es, eh), vlt(es, el))
            # es of the sample after the last one outside: the latest es whose sample
            # follows one outside
            vstore_where(S, _ESAFTER * B + o, es, prev_out)
            prev_out = outside
            vstore_where(S, _ESLAST * B + o, es, outside)
            vstore_where(S, _LOUT * B + o, kf, outside)
            # x_{k+1} = phi x_k + gamma0 a_{k-n} + gamma1 a_{k-n-1} (zero before t_0:
            # the ring's slots not yet written); a_{k-n-1} is the last sample's a_{k-n}
            if plain:
                w0 = a
                w1 = a
            else:
                w1 = w0_prev
                for j in range(W):  # a_{k-n_j}: row slot + L - n_j of the mirrored ring
                    gather[j] = ring[(slot + off0[o + j]) * B + o + j]
                w0 = vsel(ndz, a, vload(gather, 0))
                w0_prev = w0
                vstore(ring, slot * B + o, a)
                vstore(ring, (slot + L) * B + o, a)
                slot = slot + 1 if slot + 1 < L else 0
            (
                p00,
                p01,
                p02,
                p03,
                p10,
                p11,
                p12,
                p13,
                p20,
                p21,
                p22,
                p23,
                p30,
                p31,
                p32,
                p33,
                g00,
                g01,
                g02,
                g03,
                g10,
                g11,
                g12,
                g13,
            ) = P  # (free: the tuple's elements are values)
            v0 = vfma(g00, w0, vfma(p03, x3, vfma(p02, x2, vfma(p01, x1, vmul(p00, x0)))))
            v1 = vfma(g01, w0, vfma(p13, x3, vfma(p12, x2, vfma(p11, x1, vmul(p10, x0)))))
            v2 = vfma(g02, w0, vfma(p23, x3, vfma(p22, x2, vfma(p21, x1, vmul(p20, x0)))))
            v3 = vfma(g03, w0, vfma(p33, x3, vfma(p32, x2, vfma(p31, x1, vmul(p30, x0)))))
            if not plain:
                v0 = vfma(g10, w1, v0)
                v1 = vfma(g11, w1, v1)
                v2 = vfma(g12, w1, v2)
                v3 = vfma(g13, w1, v3)
            x0 = v0
            x1 = v1
            x2 = v2
            x3 = v3
            nr = vfma(v3, v3, vfma(v2, v2, vfma(v1, v1, vmul(v0, v0))))
            if out == 0:
                y = v0
            elif out == 1:
                y = v1
            elif out == 2:
                y = v2
            else:
                y = v3
            if has_kept:  # a_k
                vstore(series, (K + k) * W, a)
            bad = vnlt(nr, bound2)
            if many(mor(crossed, bad)):  # rare (one test for both events)
                if many(crossed):  # a lane first reached 10 % or 90 %
                    vstore(S, _ESV * B + o, esv)
                    vstore(S, _ESP * B + o, esp)
                    tprev = (k - 1) * dt
                    h = k * dt - tprev if k > 0 else 0.0
                    _record_crossings(S, tprev, h, o, o + W)
                    thn = _next_threshold(S, o)
                if k < K - 1 and many(bad):  # lanes left the divergence bound
                    vstore(S, (_X + 0) * B + o, x0)
                    vstore(S, (_X + 1) * B + o, x1)
                    vstore(S, (_X + 2) * B + o, x2)
                    vstore(S, (_X + 3) * B + o, x3)
                    vstore(S, _YV * B + o, y)
                    vstore(S, _NRM * B + o, nr)
                    _stop_diverged(S, bound2, (k + 1) * dt, o, o + W)
                    P = _plant(S, o)
                    x0, x1, x2, x3, y, alive = _lane_state(S, o)
        # what _finish_block reads (the rest is in S already)
        vstore(S, _AP * B + o, ap)
        vstore(S, _EV * B + o, em)  # the last sample's error
        vstore(S, _IAE * B + o, iae)
        vstore(S, _ISE * B + o, ise)
        vstore(S, _PEAK * B + o, peak)
        vstore(S, _SATT * B + o, satt)
        vstore(S, _EMAX * B + o, emax)

    return group4


def _copy_kept(
    S: Any,
    series: Any,
    kept: Any,
    keep_rows: Any,
    o: int,
    K: int,
    dt: float,
    depth_keep: Any,
    stern_keep: Any,
) -> None:  # pragma: no cover - numba
    """The kept lanes of the group at ``o`` from ``series`` into their rows of the kept
    series, up to the sample at which each diverged (divergence at t = (k + 1) dt ends a
    lane's series after sample k, as ``_record_kept``; the rest stay NaN). In one pass
    over the samples (a pass per lane would read all of ``series`` for each)."""
    B = BLOCK
    lanes = np.empty(W, dtype=np.int64)
    rows = np.empty(W, dtype=np.int64)
    ends = np.empty(W, dtype=np.int64)
    n = 0
    for c in range(kept.shape[0]):
        j = kept[c] - o
        if 0 <= j < W:
            t = S[_DIVT * B + kept[c]]
            lanes[n] = j
            rows[n] = keep_rows[c]
            ends[n] = K if np.isnan(t) else min(K, round(t / dt))
            n += 1
    for k in range(K):
        for i in range(n):
            if k < ends[i]:
                depth_keep[rows[i], k] = series[k * W + lanes[i]]
                stern_keep[rows[i], k] = series[(K + k) * W + lanes[i]]


def _make_kernel4(variant: tuple[bool, bool, int, bool, int, bool, bool, bool, bool, bool]) -> Any:
    """The block kernel for 4-state plants around the :func:`_make_group4` loop of
    ``variant`` (its arguments), which ``_kernel_numba.compiled_kernel`` binds to
    ``_GROUP4`` while this kernel compiles (the kernel's cache key holds ``variant``).

    Same arguments and outputs as ``_kernel_general._numba_block_kernel``, except the
    envelope: ``env_lo``, ``env_hi`` have K W entries, the running min / max of each SIMD
    lane position at each sample (row-major (K, W)), which the caller folds over the
    positions (:func:`_kernel_numba.envelope_width`; a call then allocates and reduces
    nothing of size K W). A lane's arithmetic does not depend on its group, block or batch.

    The kernel must read ``variant`` (a closure variable): numba's cache keys a closure
    on its variables' values, and the kernel's code includes the group loop it calls.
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
        env_lo: Any,
        env_hi: Any,
    ) -> None:  # pragma: no cover - numba
        plain = variant[0]
        B = BLOCK
        K = ref.shape[0]
        dt = cf[0]
        k0 = ci[3]
        gather = np.zeros(W)
        off0 = np.zeros(B, dtype=np.int64)
        n_kept = 0
        for j in range(lane_lo, lane_hi):
            if keep_slot[j] >= 0:
                n_kept += 1
        series = np.empty(2 * K * W if n_kept else 0)
        ks = np.arange(K).astype(np.float64)
        for b0 in range(lane_lo, lane_hi, BLOCK):
            m = min(BLOCK, lane_hi - b0)
            S, ndl, ring, kept, keep_rows = _new_block(b0, m, nd, keep_slot, 2)
            L = ring.shape[0] // 2  # mirrored: rows r and r + L (see group4)
            if not plain:  # ring positions of the delayed inputs (see group4)
                for j in range(B):
                    off0[j] = L - ndl[j]
            for i in range(4):
                for j in range(m):
                    S[(_G0 + i) * B + j] = gamma0[i, b0 + j]
                    S[(_G1 + i) * B + j] = gamma1[i, b0 + j]
                for q in range(4):
                    for j in range(m):
                        S[(_PH + 4 * i + q) * B + j] = phi[i, q, b0 + j]
            flat = ring.reshape(2 * L * B)
            for o in range(0, m, W):
                has_kept = False
                for c in range(kept.shape[0]):
                    has_kept = has_kept or o <= kept[c] < o + W
                _GROUP4(
                    S,
                    o,
                    flat,
                    off0,
                    gather,
                    series,
                    has_kept,
                    ks,
                    ref,
                    raw,
                    cf,
                    k0,
                    env_lo,
                    env_hi,
                )
                if has_kept:
                    _copy_kept(S, series, kept, keep_rows, o, K, dt, depth_keep, stern_keep)
            _finish_block(S, metrics, b0, m, K, k0, dt, cf[11], ci[4] != 0, cf[12])

    return kernel4


_GROUP4: Any = None  # the loop a _make_kernel4 kernel calls; bound while it compiles
vfma: Any = None  # bound to _simd.make_fma(host has FMA) while a kernel compiles
