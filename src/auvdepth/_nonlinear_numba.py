"""Compiled (numba) RK4 closed loop of :func:`auvdepth.nonlinear_loop.simulate_nonlinear`.

Internal. The kernel repeats, operation for operation, the plain-float loop
``nonlinear_loop._loop`` with ``method='rk4'`` (controller, actuator travel limit, rate
limit and lag, input delay buffer, one RK4 step per sample, divergence stop) and the state
derivative that :func:`auvdepth.nonlinear._make_rhs` builds, so that both paths give the
same numbers (tested to 1e-12; with the same libm they agree to the last bit except where
``x**3`` is evaluated differently). All four forms of the model are ported:

* ``f_sin``: M_theta sin(theta) (``paper``, ``nondimensional`` and ``dimensional`` without
  ``[nonlinear]`` terms);
* ``f_lin``: M_theta theta (``fossen`` without speed scaling);
* ``f_speed``: M_theta U0^2 theta / (U0^2 + w^2) (``fossen``, MSS DSRV.m);
* ``f_full``: quadratic drag, z_g rigid-body terms, net buoyancy and the exact cross-flow
  strip integral.

A model whose ``rhs`` is not one of these closures (replaced by hand) is not supported:
:func:`coefficients` returns None and the caller keeps the Python path. Compiled lazily on
first use and cached on disk by numba (``AUVDEPTH_NUMBA_CACHE=0`` disables the cache);
numba is optional (``auvdepth[fast]``).
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ._kernel_numba import numba_available

if TYPE_CHECKING:
    from .nonlinear import NonlinearModel

__all__ = ["coefficients", "compiled_loop", "numba_available", "run"]

FloatArray = NDArray[np.float64]

FORM_SIN, FORM_LINEAR, FORM_SPEED, FORM_FULL = 0, 1, 2, 3
_FORMS = {"f_sin": FORM_SIN, "f_lin": FORM_LINEAR, "f_speed": FORM_SPEED, "f_full": FORM_FULL}
N_COEF = 23


def coefficients(model: NonlinearModel) -> tuple[int, FloatArray] | None:
    """(form, coefficient vector) of the model's equations, or None if not supported.

    The coefficients are computed exactly as :func:`auvdepth.nonlinear._make_rhs` computes
    the floats its closure uses (same inverse, same products), so that the compiled
    derivative is the Python one.
    """
    rhs = getattr(model, "rhs", None)
    name = getattr(rhs, "__qualname__", "")
    if not name.startswith("_make_rhs.<locals>."):
        return None
    form = _FORMS.get(name.rsplit(".", 1)[-1])
    if form is None:
        return None
    mi = np.linalg.inv(model.mass_matrix)
    i11, i12, i21, i22 = (float(v) for v in mi.ravel())
    h, p = model.heave, model.pitch
    u0 = model.speed
    aww, awq, awd = (i11 * h[k] + i12 * p[k] for k in ("w", "q", "delta_s"))
    aqw, aqq, aqd = (i21 * h[k] + i22 * p[k] for k in ("w", "q", "delta_s"))
    awr, aqr = i12 * p["restoring"], i22 * p["restoring"]
    kc, half = model.crossflow if model.crossflow is not None else (0.0, 0.0)
    c = np.array(
        [
            aww,
            awq,
            awd,
            aqw,
            aqq,
            aqd,
            awr,
            aqr,
            u0,
            u0 * u0,
            i11,
            i12,
            i21,
            i22,
            h["w|w|"],
            h["q|q|"],
            h["q^2"],
            h["cos(theta)"],
            p["w|w|"],
            p["q|q|"],
            p["w q"],
            kc,
            half,
        ],
        dtype=np.float64,
    )
    if not np.all(np.isfinite(c)):
        return None
    return form, c


def _crossflow(w: float, q: float, a: float) -> tuple[float, float]:  # pragma: no cover
    # auvdepth.nonlinear.crossflow_integrals, same operations
    aw = abs(w)
    if abs(q) * a <= aw:
        sgn = 1.0 if w > 0.0 else (-1.0 if w < 0.0 else 0.0)
        return sgn * (2.0 * a * w * w + 2.0 * q * q * a**3 / 3.0), -sgn * 4.0 * w * q * a**3 / 3.0
    v1, v2 = w + q * a, w - q * a
    dg = (v1 * v1 * abs(v1) - v2 * v2 * abs(v2)) / 3.0
    dh = (v1**3 * abs(v1) - v2**3 * abs(v2)) / 4.0
    return dg / q, (w * dg - dh) / (q * q)


def _rhs(
    form: int, c: Any, w: float, q: float, th: float, d: float
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled by numba
    # the closures of auvdepth.nonlinear._make_rhs, same operations in the same order
    aww, awq, awd = c[0], c[1], c[2]
    aqw, aqq, aqd = c[3], c[4], c[5]
    awr, aqr = c[6], c[7]
    u0 = c[8]
    if form == FORM_SPEED:
        u02 = c[9]
        r = th * u02 / (u02 + w * w)
        return (
            aww * w + awq * q + awr * r + awd * d,
            aqw * w + aqq * q + aqr * r + aqd * d,
            q,
            w * math.cos(th) - u0 * math.sin(th),
        )
    if form == FORM_LINEAR:
        return (
            aww * w + awq * q + awr * th + awd * d,
            aqw * w + aqq * q + aqr * th + aqd * d,
            q,
            w * math.cos(th) - u0 * math.sin(th),
        )
    if form == FORM_SIN:
        s = math.sin(th)
        return (
            aww * w + awq * q + awr * s + awd * d,
            aqw * w + aqq * q + aqr * s + aqd * d,
            q,
            w * math.cos(th) - u0 * s,
        )
    i11, i12, i21, i22 = c[10], c[11], c[12], c[13]
    zww, zqq, zq2, zb = c[14], c[15], c[16], c[17]
    mww, mqq, mwq = c[18], c[19], c[20]
    kc, half = c[21], c[22]
    s = math.sin(th)
    cth = math.cos(th)
    fz = zww * w * abs(w) + zqq * q * abs(q) + zq2 * q * q + zb * cth
    fm = mww * w * abs(w) + mqq * q * abs(q) + mwq * w * q
    if kc != 0.0:
        ci, cj = _crossflow(w, q, half)
        fz -= kc * ci
        fm += kc * cj
    return (
        aww * w + awq * q + awr * s + awd * d + i11 * fz + i12 * fm,
        aqw * w + aqq * q + aqr * s + aqd * d + i21 * fz + i22 * fm,
        q,
        w * cth - u0 * s,
    )


def _closed_loop(
    form: int,
    c: Any,
    ref: Any,
    h: float,
    n_delay: int,
    kp: float,
    ki_dt: float,
    alpha: float,
    d_gain: float,
    on_error: bool,
    sat: float,
    band: float,
    beta: float,
    w_bound: float,
    w0: float,
    q0: float,
    th0: float,
    z0: float,
    states: Any,
    command: Any,
    buffer: Any,
) -> tuple[int, bool]:  # pragma: no cover - compiled by numba; tested through the loop
    """``nonlinear_loop._loop`` with step=None: fills the arrays, returns (m, diverged)."""
    n = ref.shape[0]
    w, q, th, z = w0, q0, th0, z0
    integral = 0.0
    deriv = 0.0
    a = 0.0
    s_prev = -z
    h2 = 0.5 * h
    h6 = h / 6.0
    pitch_bound = 0.5 * math.pi
    m = n
    diverged = False
    for k in range(n):
        states[k, 0] = w
        states[k, 1] = q
        states[k, 2] = th
        states[k, 3] = z
        e = ref[k] - z
        sk = e if on_error else -z
        deriv = alpha * deriv + d_gain * (sk - s_prev)
        s_prev = sk
        u = kp * e + integral + deriv
        lo = a - band
        if lo < -sat:
            lo = -sat
        hi = a + band
        if hi > sat:
            hi = sat
        v = lo if u < lo else (hi if u > hi else u)
        a = v if beta == 1.0 else a + beta * (v - a)  # 1: no lag
        if ki_dt != 0.0 and not (v != u and ki_dt * e * (u - v) > 0.0):
            integral += ki_dt * e
        command[k] = u
        buffer[k + n_delay] = a
        d = buffer[k]
        k1w, k1q, k1t, k1z = _rhs(form, c, w, q, th, d)
        k2w, k2q, k2t, k2z = _rhs(form, c, w + h2 * k1w, q + h2 * k1q, th + h2 * k1t, d)
        k3w, k3q, k3t, k3z = _rhs(form, c, w + h2 * k2w, q + h2 * k2q, th + h2 * k2t, d)
        k4w, k4q, k4t, k4z = _rhs(form, c, w + h * k3w, q + h * k3q, th + h * k3t, d)
        w += h6 * (k1w + 2.0 * (k2w + k3w) + k4w)
        q += h6 * (k1q + 2.0 * (k2q + k3q) + k4q)
        th += h6 * (k1t + 2.0 * (k2t + k3t) + k4t)
        z += h6 * (k1z + 2.0 * (k2z + k3z) + k4z)
        if not (abs(th) < pitch_bound and abs(w) < w_bound and abs(q) < 1e6 and abs(z) < 1e9):
            if k < n - 1:
                diverged = True
                m = k + 1
            break
    return m, diverged


_COMPILED: Any = None
_CACHE = os.environ.get("AUVDEPTH_NUMBA_CACHE", "1") != "0"


def compiled_loop() -> Any:
    """The numba-compiled closed loop (compiled, or loaded from numba's cache, once).

    The helpers ``_crossflow`` and ``_rhs`` are replaced in this module's namespace by their
    compiled versions first: numba resolves the globals of ``_closed_loop`` when it compiles
    it, on the first call.
    """
    global _COMPILED, _crossflow, _rhs
    if _COMPILED is None:
        import numba

        def jit(fn: Any) -> Any:
            def compile_with(cache: bool) -> Any:
                return numba.njit(
                    cache=cache,
                    nogil=True,
                    error_model="numpy",
                    boundscheck=False,
                    fastmath=False,
                )(fn)

            try:
                return compile_with(_CACHE)
            except RuntimeError:  # no usable cache location: compile without caching
                return compile_with(False)

        if not hasattr(_crossflow, "py_func"):
            _crossflow = jit(_crossflow)
        if not hasattr(_rhs, "py_func"):
            _rhs = jit(_rhs)
        _COMPILED = jit(_closed_loop)
    return _COMPILED


def run(
    form: int,
    coef: FloatArray,
    ref: FloatArray,
    h: float,
    n_delay: int,
    kp: float,
    ki_dt: float,
    alpha: float,
    d_gain: float,
    on_error: bool,
    sat: float,
    band: float,
    beta: float,
    w_bound: float,
    x0: tuple[float, float, float, float],
) -> tuple[FloatArray, FloatArray, FloatArray, bool]:
    """Same arguments (the model as ``form, coef``) and outputs as ``nonlinear_loop._loop``."""
    kernel = compiled_loop()
    n = ref.shape[0]
    states = np.zeros((n, 4))
    command = np.zeros(n)
    buffer = np.zeros(n + n_delay)
    m, diverged = kernel(
        form,
        coef,
        np.ascontiguousarray(ref, dtype=np.float64),
        float(h),
        int(n_delay),
        float(kp),
        float(ki_dt),
        float(alpha),
        float(d_gain),
        bool(on_error),
        float(sat),
        float(band),
        float(beta),
        float(w_bound),
        float(x0[0]),
        float(x0[1]),
        float(x0[2]),
        float(x0[3]),
        states,
        command,
        buffer,
    )
    m = int(m)
    return states[:m], command[:m], buffer[n_delay : n_delay + m], bool(diverged)
