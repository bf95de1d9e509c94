"""Benchmark: `auvdepth reproduce` end to end (issue #4 target: <= 15 s on 2 cores).

Prints the wall time of each stage, the total, its ratio to the 15 s target, and the ratio
to a reference workload measured in the same process (python-control's forced_response of
the paper's 4-state model, 20 runs of 3000 steps), so figures from noisy machines can be
compared. Run: ``python benchmarks/bench_reproduce.py``.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

import control
import numpy as np

from auvdepth.models.linear import build_linear_model
from auvdepth.models.vehicle import load_vehicle
from auvdepth.report.paper import write_reproduction
from auvdepth.studies.paper import run_paper_study

TARGET_S = 15.0


def reference_workload() -> float:
    model = build_linear_model(load_vehicle("kadam-tiwari"), "paper")
    sys = control.ss(model.A, model.B.reshape(-1, 1), np.eye(4), np.zeros((4, 1)))
    t = np.arange(3000) * 0.01
    u = np.ones_like(t)
    start = time.perf_counter()
    for _ in range(20):
        control.forced_response(sys, t, u)
    return time.perf_counter() - start


def main() -> None:
    stamps: list[tuple[str, float]] = []
    start = time.perf_counter()

    def progress(msg: str) -> None:
        stamps.append((msg.split(":")[0], time.perf_counter() - start))

    study = run_paper_study(progress=progress)
    out = Path(tempfile.mkdtemp()) / "out"
    try:
        write_reproduction(study, out, progress=progress)
        total = time.perf_counter() - start
    finally:
        shutil.rmtree(out.parent, ignore_errors=True)
    ref = reference_workload()
    for name, t in stamps:
        print(f"  from {t:6.2f} s  {name}")
    print(f"reproduce total: {total:.2f} s (target {TARGET_S:g} s, ratio {total / TARGET_S:.2f})")
    print(
        f"reference workload (20 x forced_response, 3000 steps): {ref:.3f} s; "
        f"reproduce / reference = {total / ref:.1f}"
    )


if __name__ == "__main__":
    main()
