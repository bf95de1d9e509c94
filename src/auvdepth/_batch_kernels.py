"""Kernels of the batched sampled-data loop (internal; see :mod:`auvdepth.batch`).

Both kernels advance N independent closed loops sample by sample, with the update order
of the single-loop kernel ``auvdepth.sampling._run_loop`` (measure, controller, actuator,
integral, propagate), and reduce each loop's record to its step metrics on the fly, as
:func:`auvdepth.metrics.step_metrics` would compute them from the stored series.

* ``numpy``: the time loop in Python, each statement a vector operation over the batch.
* ``numba`` (:mod:`auvdepth._kernel_numba`): compiled (``nogil``, no fast-math); the
  variants are processed in blocks of ``BLOCK`` lanes held in L1 cache. 4-state plants
  run in groups of 8 lanes, each group through all samples with its state in SIMD
  registers (:mod:`auvdepth._kernel4`), with fused multiply-adds where the CPU has them
  (so they agree with the numpy kernel to rounding, not bit for bit); other plants run
  all samples of a block with the block's lanes as the inner (vectorised) loop. Each
  lane's arithmetic is fixed, so its result does not depend on the rest of the batch,
  the blocks or the threads. Used only when numba is installed; numba caches the
  compiled code on disk (set ``AUVDEPTH_NUMBA_CACHE=0`` to disable).

This module holds the shared layout constants and the numpy kernel.

Arguments (both kernels)
------------------------
phi : (n, n, N), gamma0, gamma1 : (n, N)
    Discretised plants, variant index last.
delay_steps : (N,) int64
    Whole samples of input delay.
reference, raw_reference : (K,)
    The tracked (pre-filtered) reference and the raw command at the samples [m].
cf : float64 array, see ``CF_*``; ci : int64 array, see ``CI_*``.
keep_slot : (N,) int64
    Row of the kept trajectories for a variant, -1 if not kept.
Outputs, written in place: ``metrics`` (N_METRICS, N), ``depth_keep`` and ``stern_keep``
(rows, K; NaN after divergence), ``envelope_min`` / ``envelope_max`` (K,) over the loops
still inside the divergence bound at each sample.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

# float settings
CF_DT, CF_KP, CF_KI_DT, CF_ALPHA, CF_D_GAIN, CF_AW_GAIN = 0, 1, 2, 3, 4, 5
CF_SAT, CF_BAND, CF_BETA, CF_BOUND2, CF_FINAL, CF_SETTLE_BAND, CF_SAT_THRESHOLD = (
    6,
    7,
    8,
    9,
    10,
    11,
    12,
)
N_CF = 13
# integer settings
CI_OUTPUT, CI_ON_ERROR, CI_ANTI_WINDUP, CI_STEP_INDEX, CI_SATURATED = 0, 1, 2, 3, 4
N_CI = 5
ANTI_WINDUP_CODES = {"none": 0, "back_calculation": 1, "conditional": 2}

# rows of the metrics array
METRIC_NAMES: tuple[str, ...] = (
    "rise_time",
    "settling_time",
    "overshoot_percent",
    "peak_stern_plane",
    "iae",
    "ise",
    "steady_state_error",
    "time_in_saturation",
    "diverged",
    "divergence_time",
)
N_METRICS = len(METRIC_NAMES)
(
    M_RISE,
    M_SETTLE,
    M_OVERSHOOT,
    M_PEAK,
    M_IAE,
    M_ISE,
    M_SSE,
    M_SAT_TIME,
    M_DIVERGED,
    M_DIVERGENCE_TIME,
) = range(N_METRICS)

#: Lanes per block of the compiled kernel (all state of a block stays in L1/L2 cache).
BLOCK = 64
#: Lane padding of a block (a multiple of the widest SIMD vector of doubles).
VEC = 8

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


# --------------------------------------------------------------------------- numpy


def run_numpy(
    phi: FloatArray,
    gamma0: FloatArray,
    gamma1: FloatArray,
    delay_steps: IntArray,
    reference: FloatArray,
    raw_reference: FloatArray,
    cf: FloatArray,
    ci: IntArray,
    keep_slot: IntArray,
    metrics: FloatArray,
    depth_keep: FloatArray,
    stern_keep: FloatArray,
    envelope_min: FloatArray,
    envelope_max: FloatArray,
) -> None:
    """The batched loop as vector operations over all N lanes (see the module docstring)."""
    with np.errstate(all="ignore"):  # diverged lanes and zero-size steps give inf/nan
        _numpy_loop(
            phi,
            gamma0,
            gamma1,
            delay_steps,
            reference,
            raw_reference,
            cf,
            ci,
            keep_slot,
            metrics,
            depth_keep,
            stern_keep,
            envelope_min,
            envelope_max,
        )


def _numpy_loop(
    phi: FloatArray,
    gamma0: FloatArray,
    gamma1: FloatArray,
    nd: IntArray,
    ref: FloatArray,
    raw: FloatArray,
    cf: FloatArray,
    ci: IntArray,
    keep_slot: IntArray,
    metrics: FloatArray,
    depth_keep: FloatArray,
    stern_keep: FloatArray,
    env_min: FloatArray,
    env_max: FloatArray,
) -> None:
    n, _, N = phi.shape
    K = ref.shape[0]
    dt, kp, ki_dt, alpha, d_gain, aw_gain = (float(cf[i]) for i in range(6))
    sat, band, beta, bound2 = (
        float(cf[CF_SAT]),
        float(cf[CF_BAND]),
        float(cf[CF_BETA]),
        float(cf[CF_BOUND2]),
    )
    final, sband, sat_thr = (
        float(cf[CF_FINAL]),
        float(cf[CF_SETTLE_BAND]),
        float(cf[CF_SAT_THRESHOLD]),
    )
    out, on_error, aw, k0 = (
        int(ci[CI_OUTPUT]),
        bool(ci[CI_ON_ERROR]),
        int(ci[CI_ANTI_WINDUP]),
        int(ci[CI_STEP_INDEX]),
    )
    phi_b = np.ascontiguousarray(np.moveaxis(phi, 2, 0))  # (N, n, n) for the matmul
    g0 = np.ascontiguousarray(gamma0.T)
    g1 = np.ascontiguousarray(gamma1.T)
    L = int(nd.max()) + 2 if N else 2
    ring = np.zeros((L, N))
    lanes = np.arange(N)
    x = np.zeros((N, n))
    sprev = np.zeros(N)
    deriv = np.zeros(N)
    integral = np.zeros(N)
    a_prev = np.zeros(N)
    alive = np.ones(N, dtype=bool)
    div_time = np.full(N, np.nan)
    iae = np.zeros(N)
    ise = np.zeros(N)
    ae_prev = np.zeros(N)
    se_prev = np.zeros(N)
    peak = np.zeros(N)
    sat_time = np.zeros(N)
    at_limit_prev = np.zeros(N)
    y0 = np.zeros(N)
    size = np.zeros(N)
    p_prev = np.zeros(N)
    t10 = np.full(N, np.nan)
    t90 = np.full(N, np.nan)
    pmax = np.full(N, -np.inf)
    last_out = np.full(N, -1, dtype=np.int64)
    dev_last = np.zeros(N)
    dev_after = np.zeros(N)
    e = np.zeros(N)
    kept = np.flatnonzero(keep_slot >= 0)
    rows = keep_slot[kept]
    for k in range(K):
        tk = k * dt
        tprev = (k - 1) * dt
        h = tk - tprev if k > 0 else 0.0
        y = x[:, out].copy()
        err = ref[k] - y
        s = err if on_error else -y
        if k == 0:
            sprev = -y
        deriv = alpha * deriv + d_gain * (s - sprev)
        sprev = s
        u = kp * err + integral + deriv
        lo = np.maximum(a_prev - band, -sat)
        hi = np.minimum(a_prev + band, sat)
        w = np.where(u < lo, lo, np.where(u > hi, hi, u))
        a = w if beta == 1.0 else a_prev + beta * (w - a_prev)  # 1: no lag
        ie = ki_dt * err
        if aw == 1:
            integral = integral + (ie + aw_gain * (w - u))
        elif aw == 2:
            integral = np.where((w != u) & (ie * (u - w) > 0.0), integral, integral + ie)
        else:
            integral = integral + ie
        a_prev = a
        slot = k % L
        ring[slot] = a
        # metrics of sample k
        e = raw[k] - y
        ae = np.abs(e)
        se = e * e
        iae += h * (ae + ae_prev)
        ise += h * (se + se_prev)
        ae_prev, se_prev = ae, se
        aa = np.abs(a)
        peak = np.where(aa > peak, aa, peak)
        sat_time += h * at_limit_prev
        at_limit_prev = (aa >= sat_thr).astype(np.float64)
        if k == k0:
            y0 = y.copy()
            size = final - y0
        if k >= k0:
            p = (y - y0) / size
            first = k == k0
            for level, tc in ((0.1, t10), (0.9, t90)):
                hit = np.isnan(tc) & (p >= level)
                if first:
                    tc[hit] = tk
                else:
                    tc[hit] = (tprev + h * (level - p_prev) / (p - p_prev))[hit]
            pmax = np.where(p > pmax, p, pmax)
            dev = np.abs(p - 1.0)
            outside = dev > sband
            after = ~outside & (last_out == k - 1)
            dev_after = np.where(after, dev, dev_after)
            last_out = np.where(outside, k, last_out)
            dev_last = np.where(outside, dev, dev_last)
            p_prev = p
        if np.any(alive):
            env_min[k] = min(env_min[k], float(np.min(y[alive])))
            env_max[k] = max(env_max[k], float(np.max(y[alive])))
        live_kept = alive[kept]
        depth_keep[rows[live_kept], k] = y[kept[live_kept]]
        stern_keep[rows[live_kept], k] = a[kept[live_kept]]
        if k == K - 1:
            break
        j0 = k - nd
        u0 = np.where(j0 >= 0, ring[(slot - nd) % L, lanes], 0.0)
        u1 = np.where(j0 - 1 >= 0, ring[(slot - nd - 1) % L, lanes], 0.0)
        xn = np.matmul(phi_b, x[:, :, None])[:, :, 0]
        xn = xn + g0 * u0[:, None]
        xn = xn + g1 * u1[:, None]
        nrm = np.sum(xn * xn, axis=1)
        dead = alive & ~(nrm < bound2)
        div_time[dead] = (k + 1) * dt
        alive &= ~dead
        xn[~alive] = 0.0
        x = xn
    _finish(
        metrics,
        K,
        k0,
        dt,
        sband,
        bool(ci[CI_SATURATED]),
        alive,
        div_time,
        size,
        t10,
        t90,
        pmax,
        last_out,
        dev_last,
        dev_after,
        peak,
        iae,
        ise,
        e,
        sat_time,
    )


def _finish(
    metrics: FloatArray,
    K: int,
    k0: int,
    dt: float,
    sband: float,
    saturated: bool,
    alive: NDArray[np.bool_],
    div_time: FloatArray,
    size: FloatArray,
    t10: FloatArray,
    t90: FloatArray,
    pmax: FloatArray,
    last_out: IntArray,
    dev_last: FloatArray,
    dev_after: FloatArray,
    peak: FloatArray,
    iae: FloatArray,
    ise: FloatArray,
    e_last: FloatArray,
    sat_time: FloatArray,
) -> None:
    """Turn the streaming accumulators into the metric rows (numpy backend)."""
    ts = k0 * dt
    defined = (size != 0.0) & (K - k0 >= 2)
    metrics[M_RISE] = np.where(defined, t90 - t10, np.nan)
    j = last_out
    tj = j * dt
    tj1 = (j + 1) * dt
    s = tj + (tj1 - tj) * (dev_last - sband) / (dev_last - dev_after)
    settle = np.where(j < 0, ts, np.where(j == K - 1, np.nan, s)) - ts
    metrics[M_SETTLE] = np.where(defined, settle, np.nan)
    metrics[M_OVERSHOOT] = np.where(defined, 100.0 * np.maximum(0.0, pmax - 1.0), np.nan)
    metrics[M_PEAK] = peak
    metrics[M_IAE] = iae / 2.0
    metrics[M_ISE] = ise / 2.0
    metrics[M_SSE] = e_last
    metrics[M_SAT_TIME] = sat_time if saturated else np.nan
    metrics[:, ~alive] = np.nan
    metrics[M_DIVERGED] = np.where(alive, 0.0, 1.0)
    metrics[M_DIVERGENCE_TIME] = div_time
