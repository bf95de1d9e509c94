"""Without numba (the optional extra auvdepth[fast]) every command still works.

Each command runs in a fresh interpreter in which ``import numba`` fails, as in an
installation without the extra: the loop law then runs interpreted (the same functions),
the batch on its numpy kernel.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

BLOCK = (
    "import sys\n"
    "sys.modules['numba'] = None  # import numba raises ImportError\n"
    "from auvdepth.cli import main\n"
    "code = main(sys.argv[1:])\n"
    "assert 'numba' not in sys.modules or sys.modules['numba'] is None\n"
    "sys.exit(code)\n"
)

COMMANDS = [
    ["presets"],
    ["model", "--json"],
    ["tune", "--rule", "gain-margin", "--gain-margin", "2", "--json"],
    ["margins", "--gain", "1.47", "--dead-time", "0.5", "--kp", "0.2236", "--kd", "0.3401"],
    ["simulate", "--kp", "0.2236", "--kd", "0.3401", "--t-end", "30", "--json"],
    [
        "simulate",
        "--kp",
        "0.2236",
        "--kd",
        "0.3401",
        "--step",
        "0",
        "--disturbance",
        "step:2@5",
        "--observer",
        "1",
        "--t-end",
        "30",
        "--json",
    ],
    ["verify", "--rule", "gain-margin", "--gain-margin", "2", "--dt", "0.05", "--json"],
    [
        "robustness",
        "--samples",
        "40",
        "--t-end",
        "20",
        "--dt",
        "0.05",
        "--margins",
        "5",
        "--json",
    ],
]


@pytest.mark.slow
@pytest.mark.parametrize("args", COMMANDS, ids=lambda a: " ".join(a[:3]))
def test_every_command_runs_without_numba(args):
    run = subprocess.run(
        [sys.executable, "-c", BLOCK, *args], capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stderr
    assert "Traceback" not in run.stderr
    if "--json" in args:
        data = json.loads(run.stdout)
        assert data  # a real result, not an empty document
    if args[0] == "robustness":
        assert data["settings"]["backend"] == "numpy"
