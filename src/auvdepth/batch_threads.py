"""The numba kernel's threads for :func:`auvdepth.batch.simulate_batch` (internal).

A process-wide pool of worker threads, the lane ranges they take in turn, and the run of
the compiled ZOH and kernel over them with per-thread envelope arrays.
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _batch_kernels as kern
from . import _kernel_numba
from .batch_discretize import _TAYLOR_DEGREE

FloatArray = NDArray[np.float64]

_POOL: ThreadPoolExecutor | None = None
_POOL_SIZE = 0
_POOL_LOCK = threading.Lock()


def _pool(workers: int) -> ThreadPoolExecutor:
    """A process-wide pool with at least ``workers`` threads (kept between calls: starting
    threads costs more than a small batch)."""
    global _POOL, _POOL_SIZE
    with _POOL_LOCK:
        if _POOL is None or _POOL_SIZE < workers:
            if _POOL is not None:
                _POOL.shutdown(wait=False)  # running jobs finish
            _POOL = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="auvdepth-batch")
            _POOL_SIZE = workers
        return _POOL


def _run_numba(
    args: tuple[Any, ...],
    zoh: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    N: int,
    threads: int,
    metrics: FloatArray,
    depth: FloatArray,
    stern: FloatArray,
    env_min: FloatArray,
    env_max: FloatArray,
) -> None:
    """Run the kernel on ``threads`` threads; per range of lanes, discretise the plants
    (``zoh`` = A, B, late and early part of each sample, into ``args``' phi, gamma0,
    gamma1) and simulate them.

    The ranges (:func:`_lane_ranges`, shrinking towards the end) are taken in turn by
    this thread and the pool's, so a worker that wakes late (idle virtual CPUs can take
    milliseconds) leaves less work behind and the threads finish close together. Each
    thread keeps its own envelope arrays and folds them over the lane positions (compiled,
    without the GIL); this thread then combines the threads' envelopes.
    """
    parts = max(1, min(threads, -(-N // _RANGE_ALIGN)))
    ranges = _lane_ranges(N, parts)
    K = env_min.shape[0]
    width = _kernel_numba.envelope_width(args[0].shape[0])
    # the 4-state pass without delay ring and gamma1 when no variant needs them; the
    # rate-limited pass only when there is a rate limit
    plain = not np.any(args[3]) and not np.any(zoh[3] > 0.0)
    limited = bool(args[6][kern.CF_BAND] < np.inf)
    tracked = not np.array_equal(args[4], args[5])  # a pre-filtered reference
    kernel = _kernel_numba.compiled_kernel(
        (*args, 0, N, metrics, depth, stern, env_min, env_max), plain, limited, tracked
    )
    discretize = _kernel_numba.compiled_zoh(args[0].shape[0])
    phi, g0, g1 = args[:3]
    mins: list[FloatArray] = []
    maxs: list[FloatArray] = []
    taken = iter(ranges)
    lock = threading.Lock()

    start, fold = _kernel_numba.compiled_envelope()

    def work() -> None:
        lo_env, hi_env = np.empty(K * width), np.empty(K * width)
        start(lo_env, hi_env)
        while True:
            with lock:
                r = next(taken, None)
            if r is None:
                break
            discretize(*zoh, *r, _TAYLOR_DEGREE, phi, g0, g1)
            kernel(*args, *r, metrics, depth, stern, lo_env, hi_env)
        lo, hi = np.empty(K), np.empty(K)
        fold(lo_env, hi_env, width, lo, hi)  # over the lane positions
        with lock:
            mins.append(lo)
            maxs.append(hi)

    # workers 1.. on the shared pool, worker 0 on this thread (the kernels release the GIL)
    futures = [_pool(parts - 1).submit(work) for _ in range(1, parts)]
    try:
        work()
    finally:
        for f in futures:
            f.result()  # waits for all; re-raises a kernel's exception
    for lo, hi in zip(mins, maxs, strict=True):
        np.minimum(env_min, lo, out=env_min)
        np.maximum(env_max, hi, out=env_max)


#: Lane ranges start on multiples of the 4-state kernel's SIMD width (``_simd.W``), so
#: that only a batch's last range has a partial group.
_RANGE_ALIGN = 8


def _lane_ranges(N: int, parts: int) -> list[tuple[int, int]]:
    """Lanes 0 .. N - 1 cut for ``parts`` threads taking ranges in turn: each range
    1 / (2 parts) of the lanes left (half a thread's share; rounded up to whole SIMD
    groups), so the ranges shrink to one group and the threads end within about a
    group's time of each other; one range for one thread."""
    if parts <= 1:
        return [(0, N)]
    out = []
    lo = 0
    while lo < N:
        size = -(-(N - lo) // (2 * parts))
        hi = min(N, lo + -(-size // _RANGE_ALIGN) * _RANGE_ALIGN)
        out.append((lo, hi))
        lo = hi
    return out
