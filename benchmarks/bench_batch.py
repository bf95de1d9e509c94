"""Benchmark of auvdepth.batch: many closed loops at once against a per-variant loop.

Run by hand: ``python benchmarks/bench_batch.py [--baseline-variants M] [--million]``.

Case (issue #6): 1000 variants of the paper's 4-state model (Kadam & Tiwari eq. (14), every
entry of A and B scaled by 1 + 0.2 U(-1, 1)) under the PD of Table II (A_m = 2), 60 s at
dt = 0.01 s (6001 samples). Everything is measured in this process, in this run:

* baseline: python-control's ``forced_response`` on each variant's discrete closed loop.
  python-control cannot represent saturation, so the compared loop is the unsaturated one
  (no delay): the sampled PD on the measurement and the exact-ZOH plant, written as one
  discrete state space [x; z_{k-1}]. Its depth equals the batch's to rounding (printed).
  By default M = 50 variants are timed and the time is extrapolated linearly to 1000
  (the loop is per variant, so it scales linearly); ``--baseline-variants 1000`` times all.
* batch: :func:`auvdepth.batch.simulate_batch` (exact ZOH of every variant, the loop,
  streaming metrics and envelope included), each available kernel; the numba kernel at
  1 thread and at all CPUs, best of ``--rounds`` rounds interleaved with the peak-rate
  product.
* flop-count lower bound: arithmetic per variant and sample of the matrix-vector update
  and the controller (and, printed beside it, with the metrics the batch computes),
  counted for the case's settings (:func:`flops_per_sample`), divided by the peak float64
  rate of this machine measured with a large matrix product (numpy/BLAS, all cores; with
  threadpoolctl also one core, for the 1-thread kernel).
* throughput at N = 10^4 and 10^5 (saturation on, as in a robustness study).
* ``--million``: a 10^6-variant robustness study in a subprocess, its wall time and peak
  RSS (resource.getrusage of the child).
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import subprocess
import sys
import time

import control
import numpy as np

from auvdepth.batch import PlantBatch, discretize_batch, simulate_batch
from auvdepth.controller import ControllerGains
from auvdepth.sampling import discretize_delayed_zoh

A14 = np.array(
    [
        [-0.6529, -2.4522, 0.0855, 0.0],
        [3.2219, -3.1309, -44.6794, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [1.0, 0.0, -4.11, 0.0],
    ]
)
B14 = np.array([0.4147, -3.6757, 0.0, 0.0])
PD = ControllerGains(kp=0.2236, kd=0.3401)
T_END, DT, N_CASE = 60.0, 0.01, 1000
STEPS = round(T_END / DT) + 1


def flops_per_sample(
    n: int,
    *,
    filtered: bool,
    integral: bool,
    saturated: bool,
    rate_limited: bool,
    lagged: bool,
) -> tuple[int, int]:
    """Floating-point operations per variant and sample: (the loop, the loop and what
    the batch computes besides), each counted once, at the least, for these settings.

    The loop: x <- phi x + gamma a, n^2 mul + n (n - 1) add for phi x and n mul + n add
    for gamma a (36 for n = 4); the controller: e = r - y (1), D = g (s - s_prev) (2;
    alpha D + with a derivative filter, 2 more), u = kp e + D (2; + I with an integral, 1
    more, and its update I += ki dt e, 2 more), with a travel limit the clip to it (2
    compares), with a rate limit the reachable set a' +- band (2 add, 2 compare), with an
    actuator lag a = a' + beta (w - a') (3). Terms a setting switches off are not
    computed by the kernels either (a multiply by 0, a clip at +-inf, a lag of 1).

    Besides (the issue asks for the metrics inside the batch): the divergence check
    |x|^2 < bound (n mul, n - 1 add, 1 compare; 8); IAE (abs, add; the error is the
    controller's without a pre-filter) 2; ISE (multiply-add) 2; peak stern-plane angle
    (abs, max) 2; with a travel limit the time at it (compare, add) 2; progress towards
    the final command (multiply-add, max, one compare with the next 10 %/90 % threshold)
    4; settling band (2 compares) 2; envelope (min, max) 2.
    """
    loop = n * n + n * (n - 1) + 2 * n
    loop += 1 + 2 + 2 * filtered + 2 + 3 * integral
    loop += 2 * saturated + 4 * rate_limited + 3 * lagged
    besides = (2 * n) + 2 + 2 + 2 + 2 * saturated + 4 + 2 + 2
    return loop, loop + besides


# the case's loop settings (python-control's loop has no limits and no lag)
CASE = {"saturation": None, "rate_limit": None, "actuator_time_constant": 0.0}
FLOPS_PER_VARIANT_STEP, FLOPS_PER_VARIANT_STEP_WITH_METRICS = flops_per_sample(
    4,
    filtered=PD.derivative_filter_time > 0.0,
    integral=PD.ki != 0.0,
    saturated=CASE["saturation"] is not None,
    rate_limited=CASE["rate_limit"] is not None,
    lagged=CASE["actuator_time_constant"] > 0.0,
)


def variants(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    A = A14 * (1.0 + 0.2 * rng.uniform(-1.0, 1.0, (n, 4, 4)))
    B = B14 * (1.0 + 0.2 * rng.uniform(-1.0, 1.0, (n, 4)))
    return A, B


def closed_loop(A: np.ndarray, B: np.ndarray) -> control.StateSpace:
    """The sampled loop as one discrete system, state [x; z_{k-1}], input r, output z, u."""
    d = discretize_delayed_zoh(A, B, DT)
    phi, g = d.phi, d.gamma0.reshape(-1, 1)
    c = np.zeros((1, 4))
    c[0, 3] = 1.0
    dg = PD.kd / DT  # backward difference of -z (Tf = 0)
    k_row = np.hstack([-(PD.kp + dg) * c, [[dg]]])  # u = kp r + k_row [x; z_prev]
    Acl = (
        np.block([[phi, np.zeros((4, 1))], [c, np.zeros((1, 1))]])
        + np.vstack([g, [[0.0]]]) @ k_row
    )
    Bcl = np.vstack([g * PD.kp, [[0.0]]])
    Ccl = np.vstack([np.hstack([c, [[0.0]]]), k_row])
    Dcl = np.array([[0.0], [PD.kp]])
    return control.ss(Acl, Bcl, Ccl, Dcl, DT)


def baseline(A: np.ndarray, B: np.ndarray) -> tuple[float, np.ndarray]:
    t = np.arange(STEPS) * DT
    r = np.ones(STEPS)
    depth = np.empty((A.shape[0], STEPS))
    t0 = time.perf_counter()
    for i in range(A.shape[0]):
        res = control.forced_response(closed_loop(A[i], B[i]), T=t, U=r)
        depth[i] = res.outputs[0]
    return time.perf_counter() - t0, depth


def best_of(fn, repeat: int = 3) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def peak_flop_rate(n: int = 2000) -> float:
    a = np.random.default_rng(1).random((n, n))
    return 2.0 * n**3 / best_of(lambda: a @ a)


def interleaved_best(fns: dict[str, object], rounds: int) -> dict[str, float]:
    """Best time of each function over ``rounds`` rounds that run them in turn.

    This machine's speed drifts (shared hosts): interleaving puts the peak-rate
    measurement and the kernels under the same conditions before taking minima. Each
    timed call follows an untimed one of the same function (steady state, as chunk after
    chunk of a study: caches warm, worker threads awake). A pause follows the matrix
    product (key "peak"): BLAS threads keep spinning for a while after it and would slow
    down whatever runs next.
    """
    best = dict.fromkeys(fns, math.inf)
    for _ in range(rounds):
        for name, fn in fns.items():
            fn()
            t0 = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - t0)
            if name.startswith("peak"):
                time.sleep(0.25)
    return best


def million(args: argparse.Namespace) -> None:
    code = (
        "import time; from auvdepth.robustness import robustness_study; t=time.perf_counter(); "
        f"r = robustness_study('kadam-tiwari', 'paper', samples={args.million_samples}, "
        "spread=0.3, chunk_size=10000, margin_samples=1000, progress=False); "
        "print(f'{time.perf_counter()-t:.1f} s, diverged {r.fractions()[\"diverged\"]:.4f}')"
    )
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    print(
        f"robustness study of {args.million_samples:.0e} variants (60 s, dt 0.01 s): "
        f"{out.stdout.strip()}; peak RSS {max(rss, before) / 1024:.0f} MiB"
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline-variants", type=int, default=50)
    p.add_argument("--million", action="store_true", help="also run the 10^6 study")
    p.add_argument("--million-samples", type=int, default=1_000_000)
    p.add_argument("--rounds", type=int, default=15, help="interleaved timing rounds")
    args = p.parse_args()

    A, B = variants(N_CASE)
    m = min(args.baseline_variants, N_CASE)
    t_sub, depth_ref = baseline(A[:m], B[:m])
    t_base = t_sub * N_CASE / m
    print(f"machine: {os.cpu_count()} CPUs; {N_CASE} variants, {STEPS} samples each")
    note = "" if m == N_CASE else f" (timed {m}, extrapolated x{N_CASE / m:g})"
    print(f"baseline python-control forced_response loop: {t_base:8.3f} s{note}")

    plants = PlantBatch(A, B, np.zeros(N_CASE), 3)
    backends = ["numpy"]
    try:
        import numba  # noqa: F401

        backends.insert(0, "numba")
    except ImportError:
        print("numba not installed: only the numpy kernel is timed")
    big = np.random.default_rng(1).random((2000, 2000))
    fns: dict[str, object] = {"peak": lambda: big @ big}
    try:  # the one-core peak, for the one-thread kernel (extra "dev")
        from threadpoolctl import threadpool_limits

        def one_core_product():
            with threadpool_limits(limits=1, user_api="blas"):
                big @ big

        fns["peak1"] = one_core_product
    except ImportError:
        print("threadpoolctl not installed: no one-core peak (pip install threadpoolctl)")
    labels = {}
    for backend in backends:
        for threads in [1, os.cpu_count() or 1] if backend == "numba" else [1]:

            def run(backend=backend, threads=threads):
                return simulate_batch(
                    plants,
                    PD,
                    t_end=T_END,
                    dt=DT,
                    **CASE,
                    keep=range(m),
                    backend=backend,
                    threads=threads,
                )

            key = f"{backend}, {threads} thread(s)"
            labels[key] = run
            if backend == "numba":  # the slow numpy kernel is timed on its own, below
                fns[key] = run
    best = interleaved_best(fns, args.rounds)
    if "numpy, 1 thread(s)" in labels:
        best["numpy, 1 thread(s)"] = best_of(labels["numpy, 1 thread(s)"], repeat=2)
    rate = 2.0 * 2000**3 / best["peak"]
    bound = FLOPS_PER_VARIANT_STEP * STEPS * N_CASE / rate
    bound_m = FLOPS_PER_VARIANT_STEP_WITH_METRICS * STEPS * N_CASE / rate
    print(
        f"peak float64 rate: {rate / 1e9:.1f} GFLOP/s (2000x2000 matmul, all cores; best of "
        f"{args.rounds} rounds interleaved with the kernels)"
    )
    print(
        f"flop-count lower bound: {FLOPS_PER_VARIANT_STEP} flop/variant/sample x {STEPS} x "
        f"{N_CASE} = {FLOPS_PER_VARIANT_STEP * STEPS * N_CASE:.3g} flop = {1e3 * bound:.2f} ms; "
        f"with the metrics and divergence check computed in the batch "
        f"({FLOPS_PER_VARIANT_STEP_WITH_METRICS} flop) {1e3 * bound_m:.2f} ms"
    )
    print(
        f"{'kernel':28s} {'time [ms]':>10s} {'vs baseline':>12s} {'/ bound':>8s} "
        f"{'/ bound w. metrics':>19s}"
    )
    for key, run in labels.items():
        t = best[key]
        res = run()
        err = float(np.max(np.abs(res.depth - depth_ref)))
        print(
            f"{key:28s} {1e3 * t:10.2f} {t_base / t:11.0f}x {t / bound:7.1f}x "
            f"{t / bound_m:18.1f}x   (max |depth - baseline| = {err:.1e} m)"
        )
    if "peak1" in best and "numba, 1 thread(s)" in best:
        rate1 = 2.0 * 2000**3 / best["peak1"]
        t1 = best["numba, 1 thread(s)"]
        flop = STEPS * N_CASE
        print(
            f"one core: peak {rate1 / 1e9:.1f} GFLOP/s; numba 1 thread is "
            f"{t1 * rate1 / (FLOPS_PER_VARIANT_STEP * flop):.1f}x the one-core bound "
            f"({t1 * rate1 / (FLOPS_PER_VARIANT_STEP_WITH_METRICS * flop):.1f}x with the metrics)"
        )
    t_disc = best_of(lambda: discretize_batch(A, B, DT))
    print(
        f"  exact ZOH of 1000 variants, batched numpy expm (the numpy kernel's; the numba "
        f"kernel discretises per lane in its threads, included above): {1e3 * t_disc:.2f} ms"
    )

    saturated = {"t_end": T_END, "dt": DT, "saturation": math.radians(30)}
    simulate_batch(plants.take(range(8)), PD, **saturated)  # compiles this loop, untimed
    for n in (10_000, 100_000):
        An, Bn = variants(n, seed=2)
        pb = PlantBatch(An, Bn, np.zeros(n), 3)
        t0 = time.perf_counter()
        simulate_batch(pb, PD, **saturated)
        t = time.perf_counter() - t0
        print(
            f"N = {n:>7d} (saturation 30 deg, {backends[0]}): {t:7.2f} s = {n / t:9.0f} variants/s"
        )
    if args.million:
        million(args)


if __name__ == "__main__":
    main()
