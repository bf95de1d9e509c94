"""Benchmark of auvdepth.analysis.frequency: exact-delay margins of one IPDT-PD loop.

Run by hand: ``python benchmarks/bench_margins.py``. Times, in the same process,

* ``auvdepth exact``: :func:`auvdepth.analysis.frequency.stability_margins` on the paper's loop,
  PD (Kadam & Tiwari Table II, A_m = 2) on 1.47 e^{-0.5 s}/s, delay kept exact
  (closed forms and 1-D root finding; target: median <= 0.5 ms);
* ``auvdepth grid path``: the same loop through the general grid-and-brentq path;
* ``python-control margin, Pade-10``: ``control.margin`` on C(s) P(s) with the delay
  replaced by a 10th-order Padé approximation (building the Padé loop is done once,
  outside the timing, which favours the baseline);

and prints each median, the ratio to the baseline and the margins each method finds.
"""

from __future__ import annotations

import statistics
import time
import warnings

import control as ct

from auvdepth.analysis.frequency import stability_margins
from auvdepth.models.controller import ControllerGains
from auvdepth.models.ipdt import PAPER_IPDT

GAINS = ControllerGains(kp=0.2236, kd=0.3401)  # Kadam & Tiwari Table II, A_m = 2
PADE_ORDER = 10


def median_seconds(fn, number: int, repeat: int = 7) -> float:
    """Median over ``repeat`` runs of the mean time of ``number`` calls [s]."""
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        runs.append((time.perf_counter() - t0) / number)
    return statistics.median(runs)


def main() -> None:
    num, den = GAINS.transfer_function_coefficients()
    pade = ct.tf(*ct.pade(PAPER_IPDT.dead_time, PADE_ORDER))
    loop = ct.tf(num, den) * ct.tf([PAPER_IPDT.gain], [1.0, 0.0]) * pade

    def ours() -> object:
        return stability_margins(GAINS, PAPER_IPDT)

    def ours_grid() -> object:
        return stability_margins(GAINS, PAPER_IPDT, method="grid")

    def baseline() -> object:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return ct.margin(loop)

    t_ours = median_seconds(ours, 2000)
    t_grid = median_seconds(ours_grid, 20)
    t_base = median_seconds(baseline, 200)
    m, mg = ours(), ours_grid()
    gm, pm, _, _ = baseline()
    d = PAPER_IPDT.dead_time
    print(f"loop: PD kp={GAINS.kp}, kd={GAINS.kd} on {PAPER_IPDT.gain} e^(-{d} s)/s")
    print(f"{'method':38s} {'median':>12s} {'vs baseline':>12s}   GM             PM [deg]")
    rows = [
        ("auvdepth exact (closed form)", t_ours, m.gain_margin, m.phase_margin_deg),
        ("auvdepth grid path", t_grid, mg.gain_margin, mg.phase_margin_deg),
        (f"python-control margin, Pade-{PADE_ORDER}", t_base, gm, pm),
    ]
    for name, t, g, p in rows:
        print(f"{name:38s} {t * 1e3:9.4f} ms {t_base / t:11.2f}x   {g:.12f} {p:.10f}")
    print(
        f"exact-path median {t_ours * 1e3:.4f} ms (target <= 0.5 ms); "
        f"ratio python-control Pade-{PADE_ORDER} / exact = {t_base / t_ours:.1f}"
    )


if __name__ == "__main__":
    main()
