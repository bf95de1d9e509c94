"""The general margin computation: grid, ``brentq`` roots, exact-delay Nyquist count, Ms.

:func:`_general` analyses any rational loop with a delay
(:class:`~auvdepth.analysis.rational._Loop`);
:func:`auvdepth.analysis.frequency.stability_margins` calls it for ``method='grid'`` and for
every loop the IPDT closed forms do not cover. The method is described in
:mod:`auvdepth.analysis.frequency`.
"""

from __future__ import annotations

import cmath
import math

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq, minimize_scalar

from auvdepth.analysis.closed_form import (
    _MARGINAL,
    _MAX_PHASE_CROSSOVERS,
    Margins,
    _listing_message,
    _neutral_messages,
)
from auvdepth.analysis.rational import _TWO_PI, _horner, _Loop, _roots, _trailing_zeros, _wrap
from auvdepth.errors import ModelError


def _band(loop: _Loop) -> tuple[float, float]:
    """Analysed frequency band [rad/s] from the loop's characteristic frequencies."""
    feats: list[float] = []
    for p in (loop.num, loop.den):
        p = p[: p.size - _trailing_zeros(p)]
        feats.extend(float(abs(r)) for r in _roots(p) if abs(r) > 0.0)
    if loop.delay > 0.0:
        feats.append(1.0 / loop.delay)
    if loop.n0 >= 1:
        feats.append(abs(loop.low_frequency_coefficient()) ** (1.0 / loop.n0))
    if loop.rel_degree >= 1:
        feats.append(abs(loop.num[0] / loop.den[0]) ** (1.0 / loop.rel_degree))
    feats = [min(max(f, 1e-100), 1e100) for f in feats if math.isfinite(f) and f > 0.0]
    feats = feats or [1.0]
    return min(feats) * 1e-3, max(feats) * 1e2


def _resolved_end(loop: _Loop, w_hi: float) -> float:
    """End [rad/s] of the band where the grid resolves the delay's phase (100 turns)."""
    if loop.delay <= 0.0:
        return w_hi
    return min(w_hi, _TWO_PI * (_MAX_PHASE_CROSSOVERS + 1) / loop.delay)


def _grid(loop: _Loop, w_lo: float, w_hi: float) -> NDArray[np.float64]:
    decades = math.log10(w_hi / w_lo)
    parts = [np.logspace(math.log10(w_lo), math.log10(w_hi), math.ceil(100 * decades) + 1)]
    for p in (loop.num, loop.den):
        if p.size > 1:
            for r in _roots(p):
                wn = abs(r)
                if wn > 0.0 and abs(r.imag) > 0.0:
                    zeta = abs(r.real) / wn
                    if zeta < 0.5:
                        parts.append(wn * (1.0 + max(zeta, 1e-6) * np.linspace(-8.0, 8.0, 65)))
    if loop.delay > 0.0:
        step = math.pi / (8.0 * loop.delay)
        parts.append(np.arange(step, _resolved_end(loop, w_hi), step))
    w = np.unique(np.concatenate(parts))
    return w[(w >= w_lo) & (w <= w_hi)]


def _gain_crossovers(loop: _Loop) -> list[float]:
    """Positive w with |N(jw)| = |D(jw)|: real roots of a polynomial in x = w^2."""

    def sq(p: NDArray[np.float64]) -> NDArray[np.float64]:
        n = p.size - 1
        pneg = p * (-1.0) ** (n - np.arange(n + 1))
        e = np.polymul(p, pneg)[::2]  # coefficients of s^{2n}, s^{2n-2}, ..., 1
        m = n - np.arange(n + 1)
        return np.asarray(e * (-1.0) ** m, dtype=float)  # descending powers of x = w^2

    g = np.polysub(sq(loop.num), sq(loop.den))
    g = np.trim_zeros(g, "f")
    if g.size < 2:
        return []
    dg = np.polyder(g)
    out: list[float] = []
    for x in _roots(g):
        if x.real <= 0.0 or abs(x.imag) > 1e-6 * abs(x):
            continue
        xr = float(x.real)
        for _ in range(8):  # Newton polish on the exact polynomial
            dv = np.polyval(dg, xr)
            if dv == 0.0:
                break
            step = np.polyval(g, xr) / dv
            xr -= step
            if abs(step) <= 1e-15 * abs(xr):
                break
        if xr > 0.0:
            w = math.sqrt(xr)
            if abs(abs(loop.r1(w)) - 1.0) < 1e-7:
                out.append(w)
    out.sort()
    dedup: list[float] = []
    for w in out:
        if not dedup or w - dedup[-1] > 1e-12 * w:
            dedup.append(w)
    return dedup


def _phase_crossovers(
    loop: _Loop, w: NDArray[np.float64], lr: NDArray[np.complex128]
) -> list[tuple[float, int]]:
    """(frequency, direction) of every crossing of an odd multiple of pi by arg L."""
    phr = np.unwrap(np.angle(lr))
    ph = phr - w * loop.delay
    sheet = np.floor((ph + math.pi) / _TWO_PI)
    out: list[tuple[float, int]] = []
    for i in np.flatnonzero(np.diff(sheet)):
        s0, s1 = int(sheet[i]), int(sheet[i + 1])
        direction = 1 if s1 > s0 else -1
        ref, wa, wb = lr[i], float(w[i]), float(w[i + 1])
        base = float(phr[i])

        for s in range(min(s0, s1) + 1, max(s0, s1) + 1):
            level = (2 * s - 1) * math.pi

            def f(x: float, level: float = level, ref: complex = ref, base: float = base) -> float:
                z = loop.r1(x) / ref
                return base + cmath.phase(z) - x * loop.delay - level

            fa, fb = f(wa), f(wb)
            if fa == 0.0:
                out.append((wa, direction))
            elif fa * fb < 0.0:
                out.append((brentq(f, wa, wb, xtol=1e-15 * wa, rtol=8.9e-16), direction))
    return out


def _nyquist_unstable_count(
    loop: _Loop, w_lo: float, crossings: list[tuple[float, float, int]]
) -> int:
    """Closed-loop RHP roots Z = P - 2 m + beta/pi from the exact-delay Nyquist plot.

    m is the net number of sheet changes of arg(1 + L) along w in (0, inf), which happen
    where L crosses the real axis left of -1 (phase crossovers with |L| > 1); beta is the
    angle (0 or pi) of the low-frequency coefficient (or of 1 + L(0) without integrator).
    """
    den = loop.den[: loop.den.size - _trailing_zeros(loop.den)]
    poles = _roots(den)
    p_rhp = int(np.sum(poles.real > 0.0))
    c0 = loop.low_frequency_coefficient()
    if loop.n0 >= 1:
        beta = 0.0 if c0 > 0.0 else math.pi
        alpha0 = beta - loop.n0 * math.pi / 2.0
    else:
        l0 = c0 if loop.n0 == 0 else 0.0
        beta = alpha0 = 0.0 if 1.0 + l0 > 0.0 else math.pi
    f_eps = 1.0 + loop.l1(w_lo)
    phi_eps = alpha0 + _wrap(cmath.phase(f_eps) - alpha0)
    m = math.floor(phi_eps / _TWO_PI + 0.5)
    m += sum(direction for (_, mag, direction) in crossings if mag > 1.0)
    return p_rhp - 2 * m + round(beta / math.pi)


def _select_gain_margin(
    gms: list[float], ws: list[float], loop: _Loop
) -> tuple[float, float, list[str]]:
    msgs: list[str] = []
    cands = list(zip(gms, ws, strict=True))
    h = loop.high_frequency_gain
    if loop.neutral:
        cands.append((1.0 / h, math.inf))
    if not cands:
        msgs.append("gain margin infinite: the phase of L(jw) never reaches -180 deg")
        return math.inf, math.nan, msgs
    gm, wpc = min(cands, key=lambda c: (abs(math.log(c[0])), c[1]))
    if math.isinf(wpc):
        msgs.append(
            f"gain margin {gm:.6g} = 1/|L(j inf)| is the neutral-type limit, approached by "
            "phase crossovers as w -> inf"
        )
    return gm, wpc, msgs


def _general(loop: _Loop) -> Margins:
    msgs: list[str] = []
    h = loop.high_frequency_gain
    neutral = loop.neutral
    if not np.any(loop.num):
        den = loop.den[: loop.den.size - _trailing_zeros(loop.den)]
        poles = _roots(den)
        ol_stable = loop.n0 == 0 and bool(np.all(poles.real < 0.0))
        return Margins(
            math.inf, math.inf, math.nan, math.nan, math.inf, 1.0, math.inf, ol_stable,
            False, 0.0, (), (), 0 if ol_stable else int(np.sum(poles.real >= 0.0)) + loop.n0,
            ("the controller is identically zero: the loop is open",),
        )  # fmt: skip
    den_nz = loop.den[: loop.den.size - _trailing_zeros(loop.den)]
    for r in _roots(den_nz):
        if abs(r.real) <= 1e-12 * abs(r):
            raise ModelError(
                "open-loop poles on the imaginary axis other than the origin are not supported"
            )
    msgs += _neutral_messages(h if neutral else 0.0, loop.delay)
    if loop.origin_cancellations:
        msgs.append(
            "a pole-zero cancellation at the origin between controller and plant leaves an "
            "uncontrolled mode at s = 0: not internally stable"
        )
    w_lo, w_hi = _band(loop)
    w = _grid(loop, w_lo, w_hi)
    lr = loop.rational(w)
    w_res = _resolved_end(loop, w_hi)
    n_res = int(np.searchsorted(w, w_res, side="right"))
    pcs = _phase_crossovers(loop, w[:n_res], lr[:n_res])[:_MAX_PHASE_CROSSOVERS]
    pc_w = [x for x, _ in pcs]
    pc_mag = [abs(loop.r1(x)) for x in pc_w]
    # python-control's convention: w = 0 is a phase crossover where L(0) is finite and
    # negative (L(j0) is real, on the negative real axis; the delay does not change it)
    l0 = loop.low_frequency_coefficient() if loop.n0 == 0 else math.nan
    zero_w, zero_mag = ([0.0], [-l0]) if l0 < 0.0 else ([], [])
    gms = [1.0 / m if m > 0.0 else math.inf for m in zero_mag + pc_mag]
    gm, wpc, gm_msgs = _select_gain_margin(gms, zero_w + pc_w, loop)
    msgs += gm_msgs
    if zero_w and wpc == 0.0:
        msgs.append(
            f"gain margin {gm:.6g} = 1/|L(0)| at w = 0, where L(0) = {l0:.6g} is on the "
            "negative real axis (python-control's convention)"
        )
    if loop.delay > 0.0 and pc_w:
        last = pc_w[-1] if len(pc_w) >= _MAX_PHASE_CROSSOVERS else w_hi
        msgs.append(_listing_message(pc_w, w_hi, abs(loop.r1(last))))

    gcs = _gain_crossovers(loop)
    pms = [_wrap(cmath.phase(-loop.l1(x))) for x in gcs]
    if gcs:
        i = min(range(len(gcs)), key=lambda k: abs(pms[k]))
        pm, wgc = pms[i], gcs[i]
    else:
        pm, wgc = math.inf, math.nan
        msgs.append("phase margin infinite: |L(jw)| never crosses 1")

    # ---- stability verdict
    unstable: int | None
    if neutral and h >= 1.0:
        unstable = None
    elif loop.delay == 0.0:
        n = max(loop.num.size, loop.den.size)
        char = np.pad(loop.den, (n - loop.den.size, 0)) + np.pad(loop.num, (n - loop.num.size, 0))
        char = np.trim_zeros(char, "f")
        if char.size == 0 or char[0] == 0.0:
            raise ModelError("the closed loop is ill-posed: 1 + L(inf) = 0")
        roots = _roots(char)
        unstable = int(np.sum(roots.real >= 0.0))
    else:
        cross = [(x, m, dirn) for (x, dirn), m in zip(pcs, pc_mag, strict=True)]
        unstable = _nyquist_unstable_count(loop, w_lo, cross)
        if gcs and gcs[-1] > (pc_w[-1] if len(pc_w) >= _MAX_PHASE_CROSSOVERS else w_res):
            unstable = None
            msgs.append(
                f"|L| > 1 beyond {_MAX_PHASE_CROSSOVERS} turns of the delay's phase: the "
                "Nyquist plot encircles -1 there again and again; not stable"
            )
        elif unstable < 0:
            msgs.append("Nyquist count inconsistent (numerical); verdict: not stable")
    marginal = any(abs(m - 1.0) <= _MARGINAL for m in zero_mag + pc_mag)
    if marginal:
        msgs.append("|L| = 1 at a phase crossover: closed-loop roots on the imaginary axis")
    stable = (
        unstable == 0
        and not loop.origin_cancellations
        and not marginal
        and not (neutral and h >= 1.0)
    )
    if stable and gm < 1.0:
        upper = [x for x in gms if x > 1.0] + ([1.0 / h] if neutral else [])
        msgs.append(
            f"conditionally stable: reducing the loop gain by the factor {gm:.4g} destabilises "
            "it; "
            + (
                f"it may increase by up to {min(upper):.4g}"
                if upper
                else "no phase crossover limits a gain increase"
            )
        )
    if unstable is not None and unstable > 0:
        msgs.append(
            f"closed loop unstable: {unstable} characteristic root(s) in the right half-plane"
        )

    # ---- delay margin
    if not stable:
        dm = 0.0
    elif loop.rel_degree == 0 and h >= 1.0:
        dm = 0.0
        msgs.append(
            "delay margin 0: any delay makes this biproper loop neutral with |L(j inf)| >= 1"
        )
    elif gcs:
        dm = min((p % _TWO_PI) / x for p, x in zip(pms, gcs, strict=True))
    else:
        dm = math.inf
        msgs.append("delay margin infinite: no gain crossover")

    # ---- maximum sensitivity
    g = np.abs(1.0 + lr * np.exp(-1j * w * loop.delay)) ** 2
    ms, wms = _max_sensitivity_grid(loop, w, g)
    # supremum of 1/|1 + L| as w -> inf: L(j inf) rotates on the circle |L| = h with a delay
    l_inf = float(loop.num[0] / loop.den[0]) if loop.rel_degree == 0 else 0.0
    dist_inf = abs(1.0 - h) if loop.delay > 0.0 else abs(1.0 + l_inf)
    ms_inf = 1.0 / dist_inf if dist_inf > 0.0 else math.inf
    if ms_inf > ms:
        ms, wms = ms_inf, math.inf
    # ... and at w = 0 where L(0) is finite (a zero at the origin: L(0) = 0)
    if loop.n0 <= 0:
        dist_0 = abs(1.0 + (l0 if loop.n0 == 0 else 0.0))
        ms_0 = 1.0 / dist_0 if dist_0 > 0.0 else math.inf
        if ms_0 > ms:
            ms, wms = ms_0, 0.0
    if not stable:
        msgs.append("Ms of an unstable loop is not a robustness measure")
    return Margins(
        gain_margin=gm,
        phase_margin=pm,
        phase_crossover_frequency=wpc,
        gain_crossover_frequency=wgc,
        delay_margin=dm,
        max_sensitivity=ms,
        max_sensitivity_frequency=wms,
        stable=stable,
        neutral=neutral,
        high_frequency_gain=h,
        all_phase_crossovers=tuple(zero_w + pc_w),
        all_gain_crossovers=tuple(gcs),
        unstable_closed_loop_poles=unstable,
        messages=tuple(msgs),
    )


def _max_sensitivity_grid(
    loop: _Loop, w: NDArray[np.float64], g: NDArray[np.float64]
) -> tuple[float, float]:
    """Refine the smallest local minima of |1 + L|^2 on the grid with a bounded optimiser."""
    interior = np.flatnonzero((g[1:-1] <= g[:-2]) & (g[1:-1] <= g[2:])) + 1
    # a neutral loop has a local minimum per turn of the delay, all of similar depth, so
    # refine every grid minimum that is not clearly shallower than the deepest one
    # (vertex of the parabola through the three grid points estimates each minimum)
    h0, h2 = w[interior] - w[interior - 1], w[interior + 1] - w[interior]
    y0, y1, y2 = g[interior - 1], g[interior], g[interior + 1]
    with np.errstate(all="ignore"):
        alpha = (h0 * (y2 - y1) + h2 * (y0 - y1)) / (h0 * h2 * (h0 + h2))
        beta = ((y2 - y1) - alpha * h2**2) / h2
        est = np.where(alpha > 0.0, y1 - beta**2 / (4.0 * alpha), y1)
        est = np.where(np.isfinite(est), np.clip(est, 0.0, y1), y1)
    keep = est <= 1.02 * float(est.min()) + 1e-300 if est.size else est.astype(bool)
    cands = [int(i) for i in interior[keep][np.argsort(est[keep])][:64]]
    best_g, best_w = float(g.min()), float(w[int(np.argmin(g))])

    dnum = np.polyder(loop.num).tolist()
    dden = np.polyder(loop.den).tolist()
    den = loop.den.tolist()

    def obj(x: float) -> float:
        return abs(1.0 + loop.l1(x)) ** 2

    def dobj(x: float) -> float:
        # d|1 + L|^2/dw = 2 Re(conj(1 + L) dL/dw), dL/dw = j (R' - d R) e^{-j w d},
        # R' = N'/D - R D'/D
        s = 1j * x
        r = loop.r1(x)
        dr = (_horner(dnum, s) - r * _horner(dden, s)) / _horner(den, s)
        e = cmath.exp(-s * loop.delay)
        dl = 1j * (dr - loop.delay * r) * e
        return 2.0 * ((1.0 + r * e).conjugate() * dl).real

    for i in cands:
        lo, hi = float(w[i - 1]), float(w[i + 1])
        r = minimize_scalar(obj, bounds=(lo, hi), method="bounded", options={"xatol": 1e-11 * hi})
        x, fx = float(r.x), float(r.fun)
        # the bounded optimiser stops at ~sqrt(eps) relative in w: polish on g' = 0
        step = 1e-6 * (hi - lo)
        a_, b_ = max(lo, x - step), min(hi, x + step)
        if dobj(a_) < 0.0 < dobj(b_):
            xp = brentq(dobj, a_, b_, xtol=1e-15 * b_, rtol=8.9e-16)
            if obj(xp) <= fx:
                x, fx = xp, obj(xp)
        if fx < best_g:
            best_g, best_w = fx, x
    return (1.0 / math.sqrt(best_g) if best_g > 0.0 else math.inf), best_w
