"""Benchmark of the batched loop against python-control's per-variant loop, in one run.

Run by hand: ``python benchmarks/bench_batch.py [--baseline-variants M] [--baseline-rounds B]
[--rounds R]``.

Case: 1000 variants of the paper's 4-state model (Kadam & Tiwari eq. (14), every entry of
A and B scaled by 1 + 0.2 U(-1, 1)) under the PD of Table II (A_m = 2), 60 s at
dt = 0.01 s (6001 samples), no actuator limits (python-control's loop cannot represent
them).

* baseline: python-control's ``forced_response`` of each variant's discrete closed loop
  (the sampled PD on the measurement and the exact-ZOH plant as one state space
  [x; z_{k-1}]); M variants are timed (default 50), the best of B passes (default 3), and
  the time scaled to 1000 (the loop is per variant). Its depth equals the batch's to
  rounding (printed).
* :func:`auvdepth.simulation.batch.simulate_batch` (the exact ZOH of every variant, the
  loop, streamed metrics and envelope): numba on 1 and on all threads (best of R rounds)
  and the numpy kernel (best of min(R, 3)), after an untimed call (compilation, caches).

The baseline's passes and the kernels' rounds are interleaved (round r: a baseline pass,
then each kernel), so that a slow spell of the machine weighs on both sides of a ratio.
"""

from __future__ import annotations

import argparse
import time
from functools import partial

import control
import numpy as np

from auvdepth.jit import default_threads, numba_available, one_blas_thread
from auvdepth.models.controller import ControllerGains
from auvdepth.simulation.batch import simulate_batch
from auvdepth.simulation.plants import PlantBatch
from auvdepth.simulation.zoh import discretize_delayed_zoh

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
CASE = {"t_end": T_END, "dt": DT, "saturation": None}


def variants(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    A = A14 * (1.0 + 0.2 * rng.uniform(-1.0, 1.0, (n, 4, 4)))
    B = B14 * (1.0 + 0.2 * rng.uniform(-1.0, 1.0, (n, 4)))
    return A, B


def closed_loop(A: np.ndarray, B: np.ndarray) -> control.StateSpace:
    """The sampled loop as one discrete system, state [x; z_{k-1}], input r, output z."""
    d = discretize_delayed_zoh(A, B, DT)
    phi, g = d.phi, d.gamma0.reshape(-1, 1)
    c = np.zeros((1, 4))
    c[0, 3] = 1.0
    dg = PD.kd / DT  # backward difference of -z (Tf = 0)
    k_row = np.hstack([-(PD.kp + dg) * c, [[dg]]])  # u = kp r + k_row [x; z_prev]
    a_cl = (
        np.block([[phi, np.zeros((4, 1))], [c, np.zeros((1, 1))]])
        + np.vstack([g, [[0.0]]]) @ k_row
    )
    b_cl = np.vstack([g * PD.kp, [[0.0]]])
    return control.ss(a_cl, b_cl, np.hstack([c, [[0.0]]]), [[0.0]], DT)


def baseline_pass(A: np.ndarray, B: np.ndarray, depth: np.ndarray) -> float:
    """One timed pass of python-control's loop over the variants; their depths into
    ``depth``."""
    t = np.arange(STEPS) * DT
    t0 = time.perf_counter()
    for i in range(A.shape[0]):
        u = np.ones(STEPS)
        depth[i] = control.forced_response(closed_loop(A[i], B[i]), T=t, U=u).y[0]
    return time.perf_counter() - t0


def timed(fn) -> float:  # type: ignore[no-untyped-def]
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline-variants", type=int, default=50, help="variants timed (M)")
    p.add_argument("--rounds", type=int, default=5, help="timed rounds per numba kernel (R)")
    p.add_argument(
        "--baseline-rounds", type=int, default=3, help="timed passes of the baseline (B)"
    )
    args = p.parse_args()
    A, B = variants(N_CASE)
    plants = PlantBatch(A, B, 0.0, 3)
    m = args.baseline_variants
    kernels = [("numpy", 1)]
    if numba_available():
        kernels = [("numba", 1), ("numba", default_threads()), *kernels]
    runs = {
        (backend, threads): partial(
            simulate_batch, plants, PD, backend=backend, threads=threads, **CASE
        )
        for backend, threads in kernels
    }
    for run in runs.values():
        run()  # untimed: compilation and caches
    # the rounds interleave the baseline and the kernels, so that a slow spell of this
    # machine slows both sides of a ratio; BLAS on one thread throughout (its idle threads
    # would spin beside the kernel's, and the baseline's matrices are 5 x 5)
    depth_base = np.empty((m, STEPS))
    base: list[float] = []
    times: dict[tuple[str, int], list[float]] = {k: [] for k in runs}
    with one_blas_thread():
        for r in range(max(args.rounds, args.baseline_rounds)):
            if r < args.baseline_rounds:
                base.append(baseline_pass(A[:m], B[:m], depth_base) * N_CASE / m)
            for (backend, threads), run in runs.items():
                if r < (args.rounds if backend == "numba" else min(args.rounds, 3)):
                    times[backend, threads].append(timed(run))
    t_base = min(base)
    print(f"python-control forced_response loop, {N_CASE} variants: {t_base:.2f} s")
    res = simulate_batch(plants, PD, keep=np.arange(m), backend="numpy", **CASE)
    gap = np.max(np.abs(res.depth - depth_base))
    print(f"  max |depth - batch depth| over {m} variants: {gap:.2e} m")
    for (backend, threads), ts in times.items():
        t = min(ts)
        label = f"{backend}, {threads} thread{'s' if threads > 1 else ''}"
        print(f"{label:>18}: {1e3 * t:9.1f} ms   {t_base / t:8.0f}x the python-control loop")


if __name__ == "__main__":
    main()
