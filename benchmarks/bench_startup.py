"""Start-up time of the light commands: ``auvdepth --help``, ``--version`` and ``presets``.

Run by hand: ``python benchmarks/bench_startup.py [--rounds R]``. Each command runs in a
fresh interpreter (``python -m auvdepth ...``), best of R; printed beside the baseline of
the same interpreter starting and exiting (``python -c pass``) and beside the target
(0.3 s). The light commands must not import scipy, matplotlib, python-control or numba;
the script checks that too.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

COMMANDS = (["--help"], ["--version"], ["presets"])
HEAVY = ("scipy", "matplotlib", "control", "numba")
PROBE = (
    "import sys, runpy\n"
    "sys.argv = ['auvdepth', *{args!r}]\n"
    "try:\n"
    "    runpy.run_module('auvdepth', run_name='__main__')\n"
    "except SystemExit:\n"
    "    pass\n"
    "print(sorted(m for m in {heavy!r} if m in sys.modules), file=sys.stderr)\n"
)


def best(cmd: list[str], rounds: int) -> float:
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        subprocess.run(cmd, capture_output=True, check=False)
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=7, help="runs per command (best is kept)")
    args = p.parse_args()
    base = best([sys.executable, "-c", "pass"], args.rounds)
    print(f"{'python -c pass':>24}: {base:.3f} s (baseline)")
    for c in COMMANDS:
        t = best([sys.executable, "-m", "auvdepth", *c], args.rounds)
        probe = PROBE.format(args=c, heavy=HEAVY)
        run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
        loaded = run.stderr.strip().splitlines()[-1]
        verdict = "ok" if t <= 0.3 else "over the 0.3 s target"
        print(
            f"{'auvdepth ' + ' '.join(c):>24}: {t:.3f} s ({t - base:+.3f} s over the baseline;"
            f" {verdict}); heavy modules imported: {loaded}"
        )


if __name__ == "__main__":
    main()
