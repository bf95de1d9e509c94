"""Benchmark: exact-delay margins of every variant of a robustness study.

Run by hand: ``python benchmarks/bench_robustness_margins.py [--samples N]``. On N = 10^5
variants of the paper's 4th-order plant (the depth transfer function Z/delta_s of the
linear model, eq. (14), ``kadam-tiwari`` preset; every hydrodynamic coefficient off by
+-20 %, as ``auvdepth robustness`` draws them) with the PD of Kadam & Tiwari Table II
(A_m = 2), times in one process:

* ``batch``: :func:`auvdepth.analysis.frequency.batch_stability_margins` on all variants at
  once, without delay and with a 0.5 s input delay, on the CPUs this process may use
  (target: <= 10 s for 10^5 variants on 2 cores, with numba);
* ``one at a time, grid path``: the baseline, the margins as the study computed them before,
  ``stability_margins(..., method='grid')`` variant by variant on 200 variants,
  extrapolated to N; and the exact path one at a time, likewise on 2000;
* ``in the study``: :func:`auvdepth.studies.robustness.robustness_study` of the N variants
  with the margins of every variant and with none (a short run, 1 s at dt = 0.01 s, so the
  simulation does not hide the margins); the difference is what the margins cost there.

It prints the agreement of the batch with the one-at-a-time paths (largest relative
difference of the gain, phase and delay margins) and the ratios to the baseline.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from auvdepth.analysis.frequency import batch_stability_margins, stability_margins
from auvdepth.jit import default_threads, numba_available
from auvdepth.models.controller import ControllerGains
from auvdepth.models.transfer import TransferFunctionModel, state_space_coefficients
from auvdepth.models.uncertainty import (
    Uncertainty,
    linear_model_variants,
    perturbation_factors,
)
from auvdepth.models.vehicle import load_vehicle
from auvdepth.studies.robustness import robustness_study

GAINS = ControllerGains(kp=0.2236, kd=0.3401)  # Kadam & Tiwari Table II, A_m = 2
SPREAD = 0.2


def relative(a: float, b: float) -> float:
    if a == b or (math.isinf(a) and math.isinf(b)):
        return 0.0
    return abs(a - b) / max(abs(a), abs(b))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=100_000, help="variants (default 10^5)")
    n = p.parse_args().samples
    vehicle = load_vehicle("kadam-tiwari")
    uncertainty = Uncertainty(SPREAD, 0.0, "linear")
    t0 = time.perf_counter()
    A, B, _ = linear_model_variants(
        vehicle, "paper", uncertainty, perturbation_factors(uncertainty, 0, 0, n)
    )
    output = np.zeros(4)
    output[3] = 1.0  # the depth z
    num, den = state_space_coefficients(A, B, output)
    t_models = time.perf_counter() - t0
    print(
        f"{n} variants of Z/delta_s (eq. (14), +-{SPREAD:.0%} on each coefficient), PD "
        f"kp={GAINS.kp}, kd={GAINS.kd}; numba: {'yes' if numba_available() else 'no'}, "
        f"{default_threads()} CPUs; variants and their coefficients {t_models:.2f} s"
    )
    kernel = "numba" if numba_available() else "python"  # the compiled analysis if any
    batch_stability_margins(num[:10], den[:10], GAINS, 0.5, backend=kernel)  # compile or load
    for delay in (0.0, 0.5):
        t0 = time.perf_counter()
        m = batch_stability_margins(num, den, GAINS, delay, backend=kernel)
        t_batch = time.perf_counter() - t0
        plants = [TransferFunctionModel(num[i], den[i], input_delay=delay) for i in range(2200)]
        t0 = time.perf_counter()
        grid = [stability_margins(q, GAINS, method="grid") for q in plants[:200]]
        t_grid = (time.perf_counter() - t0) / 200 * n
        t0 = time.perf_counter()
        exact = [stability_margins(q, GAINS, method="exact") for q in plants[200:]]
        t_exact = (time.perf_counter() - t0) / 2000 * n
        worst = {"grid": 0.0, "exact": 0.0}
        for key, ms, offset in (("grid", grid, 0), ("exact", exact, 200)):
            for k, one in enumerate(ms):
                for f in ("gain_margin", "phase_margin", "delay_margin"):
                    got = float(getattr(m, f)[offset + k])
                    worst[key] = max(worst[key], relative(got, getattr(one, f)))
        print(f"delay {delay} s: stable {np.mean(m.stable):.4f}, failed {int(np.sum(m.failed))}")
        print(
            f"  batch, all at once             {t_batch:8.2f} s  {t_batch / n * 1e6:7.1f} us a "
            f"variant  {t_grid / t_batch:7.1f}x the baseline (target <= 10 s for 10^5)"
        )
        print(
            f"  one at a time, exact path      {t_exact:8.2f} s  (extrapolated from 2000)   "
            f"batch agrees to {worst['exact']:.1e}"
        )
        print(
            f"  one at a time, grid path       {t_grid:8.2f} s  (extrapolated from 200, the "
            f"baseline)  batch agrees to {worst['grid']:.1e}"
        )
    short = {"t_end": 1.0, "dt": 0.01, "spread": SPREAD, "samples": n}
    robustness_study("kadam-tiwari", "paper", **(short | {"samples": 100}))  # warm up
    t_with = robustness_study("kadam-tiwari", "paper", **short).elapsed
    t_without = robustness_study("kadam-tiwari", "paper", margin_samples=0, **short).elapsed
    print(
        f"in the study (1 s runs): margins of every variant {t_with:.2f} s, of none "
        f"{t_without:.2f} s: the margins cost {t_with - t_without:.2f} s there"
    )


if __name__ == "__main__":
    main()
