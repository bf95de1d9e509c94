"""Peak memory of a robustness study against its number of variants and its run length.

Run by hand: ``python benchmarks/bench_robustness_memory.py [--large N]``. Each study runs
in a fresh interpreter (the study, then its JSON summary and text table, as
``auvdepth robustness`` does) that reports its peak resident memory
(``resource.getrusage(RUSAGE_SELF).ru_maxrss``). Printed:

* variants: 10^4 and 10^6 (``--large``) variants of a short run (2 s at dt = 0.1 s), and
  the ratio of their peak memory against the target of 2;
* run length: 10 variants of 10^5 and 10^6 samples per run, all ten trajectories kept
  (``keep``): the kept trajectories are bounded (thinned to at most
  ``KEPT_TRAJECTORY_SAMPLES`` samples each), so the peak grows only with the run
  itself.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

CHILD = """
import json, resource, sys
from auvdepth.studies.robustness import robustness_study
from auvdepth.report.robustness import format_robustness
samples, t_end, dt, keep = {samples}, {t_end}, {dt}, {keep}
r = robustness_study("kadam-tiwari", "paper", samples=samples, spread=0.2, t_end=t_end,
                     dt=dt, margin_samples=100, keep=keep)
json.dumps(r.to_dict())
format_robustness(r)
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
print(json.dumps({{"rss_mib": rss / 1024, "elapsed": r.elapsed,
                   "kept": list(r.kept_depth.shape)}}))
"""


def peak(samples: int, t_end: float, dt: float, keep: int = 100) -> dict[str, float]:
    code = CHILD.format(samples=samples, t_end=t_end, dt=dt, keep=keep)
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if run.returncode != 0:
        raise SystemExit(run.stderr)
    return json.loads(run.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--large", type=int, default=1_000_000, help="variants of the large study")
    args = p.parse_args()
    small = peak(10_000, 2.0, 0.1)
    large = peak(args.large, 2.0, 0.1)
    ratio = large["rss_mib"] / small["rss_mib"]
    print(f"{10_000:>9} variants: {small['rss_mib']:7.1f} MiB peak ({small['elapsed']:.1f} s)")
    print(
        f"{args.large:>9} variants: {large['rss_mib']:7.1f} MiB peak ({large['elapsed']:.1f} s)"
        f"; ratio {ratio:.2f} ({'ok' if ratio <= 2.0 else 'over'} the target of 2)"
    )
    for n_samples in (100_000, 1_000_000):
        r = peak(10, n_samples * 0.01, 0.01, keep=10)
        print(
            f"{n_samples:>9} samples per run, 10 variants kept: {r['rss_mib']:7.1f} MiB peak "
            f"({r['elapsed']:.1f} s), kept trajectories {r['kept']}"
        )


if __name__ == "__main__":
    main()
