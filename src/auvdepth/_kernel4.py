"""Compiled batch kernel for 4-state plants (internal; see :mod:`auvdepth._kernel_numba`):
one fused pass over the lanes of a block per sample, specialised per batch."""

from __future__ import annotations

from typing import Any

from ._batch_kernels import BLOCK
from ._kernel_block import (  # work-array rows; helpers (rebound to compiled ones)
    _AEP,
    _ALIVE,
    _AP,
    _DER,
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
    _KEY_MAX,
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
    _U0,
    _U1,
    _X,
    _Y0S,
    _YV,
    _finish_block,
    _fma,
    _from_order_key,
    _new_block,
    _order_key,
    _record_crossings,
    _record_kept,
    _start_progress,
    _stop_diverged,
)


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
        or 90 % (see ``_kernel_block._record_crossings``); and the order keys (``_order_key``)
        of the smallest and largest y_k of the live lanes (the envelope). Products that
        are summed use fused multiply-adds (``_kernel_block._fma``).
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


def _make_kernel4(variant: tuple[bool, bool, int, bool, int]) -> Any:
    """The block kernel for 4-state plants around the :func:`_make_fused4` pass of
    ``variant`` (its arguments), which ``_kernel_numba.compiled_kernel`` binds to
    ``_FUSED4`` while this kernel compiles (the kernel's cache key holds ``variant``).

    Same arguments and outputs as ``_kernel_general._numba_block_kernel``; each sample is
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
                _record_kept(S, _YV, kept, keep_rows, depth_keep, k)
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
                _record_kept(S, _AP, kept, keep_rows, stern_keep, k)
                if k == K - 1:
                    break
                if flags & 1:  # rare: lanes left the divergence bound
                    _stop_diverged(S, bound2, (k + 1) * dt)
            _finish_block(S, metrics, b0, m, K, k0, dt, cf[11], ci[4] != 0, cf[12])

    return kernel4


_FUSED4: Any = None  # the pass a _make_kernel4 kernel calls; bound while it compiles
