"""Benchmark of the tuner in the browser: the server time of a slider move.

Run by hand: ``python benchmarks/bench_app.py`` (needs ``auvdepth[app]``). Each case moves
one slider over 31 values and times each move in the same process:

* single loop, the paper's vehicle, IPDT and full linear plant: the gain-margin slider over
  Am = 1.5 ... 4.5 in steps of 0.1 (rule ``gain-margin``, the paper's rule beside it);
* cascade, REMUS 100 (no single loop holds it), full linear plant: the inner phase-margin
  slider over 50 ... 80 deg (inner rule ``exact-margin``, Am chosen by the design; the
  pole-placement inner loop beside it, unchanged by the move), and the gain-margin slider
  over Am = 1.5 ... 4.5 with Am given (both inner rules designed again at each move);

each move timed as

* ``server``: the whole request the browser sends, POST /_dash-update-component through
  Flask's test client (parsing, the callback, JSON of the margins, warnings, step, Bode and
  Nyquist figures, comparison and commands; target: median <= 150 ms, and the count of
  moves within it is printed);
* ``callback``: :meth:`auvdepth.app.server.Tuner.update_views` alone, on the state half
  a slider step further (not the one just requested: the page keeps its cascade designs,
  and a design is made once per move);
* ``baseline``: what the CLI computes for the same numbers, the page's own ``auvdepth tune
  ... --json`` and ``auvdepth simulate ... --json`` (:func:`auvdepth.app.state.cli_commands`)
  through :func:`auvdepth.cli.main` (standard output discarded);

and prints the median and largest time of each, the ratio server / baseline and whether the
target is met.
"""

from __future__ import annotations

import contextlib
import io
import os
import shlex
import statistics
import time
from dataclasses import replace

from auvdepth.app.server import CONTROLS, Tuner
from auvdepth.app.state import DesignState
from auvdepth.app.views import equivalent_commands
from auvdepth.cli import main as cli

TARGET = 0.150  # [s]
MOVES = [round(1.5 + 0.1 * i, 10) for i in range(31)]
INNER_MOVES = [50.0 + i for i in range(31)]
OUTPUTS = (
    "status.children",
    "margins.children",
    "warnings.children",
    "step-figure.figure",
    "bode-figure.figure",
    "nyquist-figure.figure",
    "comparison.children",
    "commands.children",
    "structure-note.children",
    "error.children",
)
SINGLE = DesignState(vehicle="kadam-tiwari", rule="gain-margin")
CASCADE = DesignState(vehicle="remus-100", structure="cascade", plant="linear")
#: (name, the slider's control id, the field it sets, its values, the state it moves)
CASES = [
    ("ipdt", "gain-margin", "gain_margin", MOVES, replace(SINGLE, plant="ipdt")),
    ("linear", "gain-margin", "gain_margin", MOVES, replace(SINGLE, plant="linear")),
    ("cascade, inner PM", "inner-phase-margin", "inner_phase_margin_deg", INNER_MOVES, CASCADE),
    (
        "cascade, Am",
        "gain-margin",
        "gain_margin",
        MOVES,
        replace(CASCADE, outer_gain_margin="given"),
    ),
]


def _payload(values: list, changed: str) -> dict:
    """The body of the request Dash's renderer sends when the slider ``changed`` moves."""
    return {
        "output": ".." + "...".join(OUTPUTS) + "..",
        "outputs": [dict(zip(("id", "property"), o.split("."), strict=True)) for o in OUTPUTS],
        "inputs": [{"id": "upload-store", "property": "data", "value": None}]
        + [
            {"id": i, "property": p, "value": v}
            for (i, p), v in zip(CONTROLS, values, strict=True)
        ],
        "changedPropIds": [f"{changed}.value"],
        "state": [],
    }


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main() -> None:
    tuner = Tuner("kadam-tiwari")
    app = tuner.app()
    tuner.warm_up()
    tuner.evaluation(CASCADE, None)  # (its first design: the cascade's models and the cache)
    client = app.server.test_client()
    client.get("/")
    print(
        f"{len(MOVES)} moves of a slider per case; load average {os.getloadavg()[0]:.1f} on "
        f"{os.cpu_count()} CPUs"
    )
    print(
        f"{'case':<18} {'what':<10} {'median [ms]':>12} {'p90 [ms]':>10} {'max [ms]':>10} "
        f"{'KiB':>6}"
    )
    met = True
    for name, slider, field, moves, start in CASES:
        server, callback, baseline, size = [], [], [], 0
        step = 0.5 * (moves[1] - moves[0])
        for x in moves:
            state = replace(start, **{field: x})
            values = tuner.control_values(state)
            twin = tuner.control_values(replace(start, **{field: x + step}))
            body = _payload(values, slider)
            response = None

            def post(body=body) -> None:
                nonlocal response
                response = client.post("/_dash-update-component", json=body)

            server.append(_timed(post))
            assert response is not None and response.status_code == 200
            assert b"not computed" not in response.data, name
            size = max(size, len(response.data))
            callback.append(_timed(lambda twin=twin: tuner.update_views(None, *twin)))
            commands = equivalent_commands(tuner.evaluation(state, None), state.vehicle)

            def run_cli(commands=commands) -> None:
                with contextlib.redirect_stdout(io.StringIO()):
                    for key in ("design", "step_response"):
                        assert cli([*shlex.split(commands[key])[1:], "--json"]) == 0

            baseline.append(_timed(run_cli))
        for what, times in (("server", server), ("callback", callback), ("baseline", baseline)):
            kib = f"{size / 1024:6.0f}" if what == "server" else ""
            p90 = statistics.quantiles(times, n=10)[-1]
            print(
                f"{name:<18} {what:<10} {1e3 * statistics.median(times):12.1f} "
                f"{1e3 * p90:10.1f} {1e3 * max(times):10.1f} {kib:>6}"
            )
        ratio = statistics.median(server) / statistics.median(baseline)
        moves = sum(t <= TARGET for t in server)
        met &= statistics.median(server) <= TARGET
        print(
            f"{name:<18} server / baseline (medians) = {ratio:.2f}; moves within "
            f"{1e3 * TARGET:.0f} ms: {moves} of {len(server)}"
        )
    print(
        f"target (median server time <= {1e3 * TARGET:.0f} ms) "
        + ("met" if met else "NOT met")
        + "; on a machine shared with other work the largest times include waiting for a CPU"
    )


if __name__ == "__main__":
    main()
