"""Hostile numbers on the command line: every numeric flag of every command, at NaN, +-inf,
+-0, +-1e-308 .. +-1e308, its own bounds and ordinary values.

The flags are enumerated from the parser itself (:func:`auvdepth.cli.build_parser`), so a
new flag is fuzzed without editing this file, and a numeric flag that is not parsed
against stated bounds (:class:`auvdepth.cli.common.Number`) fails
:func:`test_every_numeric_flag_has_stated_bounds`. Each case must end with exit status 0
or 1 (the value was accepted and the command ran), or 2 with exactly one line on stderr
(refused); never a traceback, a RuntimeWarning (pytest turns warnings into errors, which
the CLI's last line of defence reports as exit status 3) or exit status 3.

Every run is short: the flags that are not fuzzed keep a few samples (--t-end and --dt
adapt to a fuzzed --dt or --t-end so that a run has at most about 200 samples), studies
run 10 variants, and the reproduction's report writer (figures, several seconds) is
replaced by a stub; writing the report has its own tests (tests/test_reproduce.py,
tests/test_output_safety.py).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import os
import re
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from auvdepth.cli import build_parser, main
from auvdepth.cli.common import Number

#: Flags that hold text (or nothing) and are not numbers, per command; every other flag
#: must be a Number, or a text flag with numbers inside fuzzed through a template below.
TEXT_FLAGS = {
    "--help", "--vehicle", "--convention", "--fit-method", "--rule", "--json", "--list",
    "--compare", "--compare-conventions", "--method", "--no-saturation", "--derivative-on",
    "--csv", "--plot", "--plot-states", "--out", "--force", "--quiet", "--no-actuator-in-fit",
    "--paper-designs", "--strict", "--model", "--backend", "--dask", "--no-progress",
    "--no-browser", "--structure", "--inner-rule", "--require-agreement",
}  # fmt: skip
#: Text flags with numbers inside: (command, flag) -> templates of the value ({} = number).
TEMPLATES = {
    ("simulate", "--disturbance"): ("constant:{}", "step:{}@1", "step:1@{}", "ramp:{}/s@1"),
    ("simulate", "--commands"): ("0:{}", "{}:1", "0:1,{}:2"),
    ("verify", "--saturation-deg"): ("{}",),
}

_OUT = Path(tempfile.mkdtemp(prefix="auvdepth-hostile-"))

#: Cheap runs of each command; a fuzzed flag replaces its own entry (and its value).
BASE: dict[str, list[str]] = {
    "presets": [],
    "model": ["--compare-conventions"],
    "identify": ["--method", "all"],
    "tune": ["--rule", "gain-margin", "--gain-margin", "2"],
    "margins": ["--gain", "1.47", "--dead-time", "0.5", "--kp", "0.2", "--kd", "0.3"],
    "simulate": [
        "--gain", "1.47", "--dead-time", "0.5", "--kp", "0.2", "--kd", "0.3",
        "--t-end", "2", "--dt", "0.1",
    ],
    "verify": [
        "--rule", "gain-margin", "--gain-margin", "2", "--t-end", "4", "--dt", "0.1",
        "--steps", "1", "--quiet",
    ],
    "robustness": [
        "--samples", "10", "--margins", "2", "--t-end", "2", "--dt", "0.1",
        "--no-progress",
    ],
    "reproduce": [
        "--t-end", "2", "--dt", "0.5", "--quiet", "--force", "--out", str(_OUT / "reproduce"),
    ],
    "app": ["--no-browser"],  # the server is a stub (_serve): the flags are what is tested
}  # fmt: skip
#: What a fuzzed flag needs besides the base run: (command, flag) -> extra arguments, and
#: arguments of the base to drop (a flag that does not apply to the base plant).
EXTRA: dict[tuple[str, str], tuple[list[str], tuple[str, ...]]] = {
    ("tune", "--phase-margin-deg"): (["--gain", "1.47", "--dead-time", "0.5"], ()),
    ("tune", "--closed-loop-time-constant"): (["--rule", "simc-pi"], ("--rule", "--gain-margin")),
    ("tune", "--gain"): (["--dead-time", "0.5"], ()),
    ("tune", "--dead-time"): (["--gain", "1.47"], ()),
    ("tune", "--speed"): (["--vehicle", "kadam-tiwari"], ()),
    ("margins", "--speed"): (["--vehicle", "kadam-tiwari"], ("--gain", "--dead-time")),
    ("margins", "--extra-delay"): (["--vehicle", "kadam-tiwari"], ("--gain", "--dead-time")),
    ("simulate", "--speed"): ([], ("--gain", "--dead-time")),
    ("simulate", "--gain-margin"): (["--rule", "gain-margin"], ("--kp", "--kd")),
    ("simulate", "--phase-margin-deg"): (
        ["--rule", "gain-margin", "--gain-margin", "2"],
        ("--kp", "--kd"),
    ),
    ("simulate", "--observer"): ([], ()),
    ("verify", "--closed-loop-time-constant"): (["--rule", "simc-p"], ("--rule", "--gain-margin")),
    ("robustness", "--gain-margin"): (["--rule", "gain-margin"], ()),
}


def _numeric_flags() -> Iterator[tuple[str, argparse.Action]]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for command, p in sub.choices.items():
        for action in p._actions:
            if action.option_strings:
                yield command, action


ACTIONS = list(_numeric_flags())
NUMERIC = [(c, a) for c, a in ACTIONS if isinstance(a.type, Number)]
TEMPLATED = [(c, a) for c, a in ACTIONS if (c, a.option_strings[-1]) in TEMPLATES]


def test_every_numeric_flag_has_stated_bounds():
    """A flag is a Number (bounds, help ending in 'allowed: ...'), a text flag known to
    hold no number, or a text flag whose numbers are fuzzed through a template."""
    loose = [
        f"{c} {a.option_strings[-1]}"
        for c, a in ACTIONS
        if not isinstance(a.type, Number)
        and a.option_strings[-1] not in TEXT_FLAGS
        and (c, a.option_strings[-1]) not in TEMPLATES
    ]
    assert loose == []
    for c, a in NUMERIC:
        assert "allowed: " in (a.help or ""), f"{c} {a.option_strings[-1]}"
    commands = {c for c, _ in NUMERIC}
    assert commands == set(BASE) - {"presets"}  # presets takes no number
    assert len(NUMERIC) >= 60


def _magnitudes() -> st.SearchStrategy[float]:
    return st.floats(-308.0, 308.0).map(lambda e: 10.0**e)


def _floats(number: Number | None) -> st.SearchStrategy[float]:
    """NaN, +-inf, +-0, +-1e-308 .. +-1e308, ordinary values and the flag's own bounds."""
    specials = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e308, 1e-308, -1e-308]
    if number is not None and number.bounds is not None:
        b = number.bounds
        for x in (b.low, b.high):
            specials += [x, -x, math.nextafter(x, math.inf), math.nextafter(x, -math.inf)]
    signed = st.tuples(st.sampled_from([1.0, -1.0]), _magnitudes()).map(lambda t: t[0] * t[1])
    return st.one_of(st.sampled_from(specials), signed, st.floats(-100.0, 100.0))


def _integers(number: Number) -> st.SearchStrategy[str]:
    """Out-of-range integers, cheap in-range ones, floats and huge digit strings.

    In range, at most 200: the number of variants of a study is its cost (2e7 variants,
    the stated maximum, take minutes), not a hostile value.
    """
    return st.one_of(
        st.integers(number.high + 1, 10**30).map(str),
        st.integers(-(10**30), number.low - 1).map(str),
        st.integers(number.low, min(number.high, 200)).map(str),
        st.sampled_from([str(number.low - 1), str(number.high + 1), "1" + "0" * 308]),
        st.sampled_from(["9" * 5000, "1e308", "nan", "-0", "2.5"]),
    )


def _argv(command: str, flag: str, text: str, value: float | None) -> list[str]:
    extra, drop = EXTRA.get((command, flag), ([], ()))
    base = list(BASE[command])
    for name in (flag, *drop, *extra[::2]):
        while name in base:
            i = base.index(name)
            j = i + 1
            while j < len(base) and not base[j].startswith("--"):
                j += 1
            del base[i:j]
    base += extra
    # a fuzzed run length or sample time keeps a run at about 200 samples
    ok = value is not None and math.isfinite(value) and value > 0.0
    if flag == "--t-end" and ok and "--dt" in base:
        i = base.index("--dt")
        base[i + 1] = repr(min(60.0, max(1e-6, value / 200)))  # type: ignore[operator]
    if flag == "--dt" and ok and "--t-end" in base:
        i = base.index("--t-end")
        base[i + 1] = repr(min(1e6, max(value * 20, 1e-6)))  # type: ignore[operator]
    return [command, *base, f"{flag}={text}"]


def _run(argv: list[str]) -> tuple[int, str, float]:
    err = io.StringIO()
    start = time.perf_counter()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    return code, err.getvalue(), time.perf_counter() - start


CASES = {"count": 0, "seconds": 0.0}


def _check(argv: list[str]) -> None:
    code, err, seconds = _run(argv)
    CASES["count"] += 1
    CASES["seconds"] += seconds
    lines = err.splitlines()
    where = " ".join(argv)
    assert code in (0, 1, 2), f"{where}: exit {code}: {err}"
    assert "Traceback" not in err and "Warning:" not in err, f"{where}: {err}"
    if code == 2:
        assert len(lines) == 1, f"{where}: {err}"
    # (the time of each case is summed for the report below, not asserted: a noisy
    # machine would fail a time limit; _argv keeps every run at about 200 samples)


def _write_reproduction(
    study: Any, out: Any, force: bool = False, progress: Any = None, **_: Any
) -> Path:
    Path(out).mkdir(parents=True, exist_ok=True)
    return Path(out)


def _serve(vehicle: str, port: int, ready: Any = None) -> None:
    """``auvdepth app``'s server, which would serve until interrupted, as a stub."""


def _stubs(mp: pytest.MonkeyPatch) -> None:
    import auvdepth.cli.app
    import auvdepth.report.paper

    mp.setattr(auvdepth.report.paper, "write_reproduction", _write_reproduction)
    mp.setattr(auvdepth.cli.app, "server_function", lambda: _serve)


@pytest.fixture(scope="module")
def _warm() -> None:
    """Each base run once, outside the timing: numba compiles its kernels here."""
    with pytest.MonkeyPatch.context() as mp:
        _stubs(mp)
        for command, argv in BASE.items():
            code, err, _ = _run([command, *argv])
            # verify's 4 s runs cannot settle: not verified, exit status 1
            assert code == (1 if command == "verify" else 0), f"{command}: {err}"
        code, err, _ = _run(["simulate", *BASE["simulate"][4:]])  # on the vehicle
        assert code == 0, err


@pytest.fixture
def _cheap(monkeypatch: pytest.MonkeyPatch, _warm: None) -> None:
    _stubs(monkeypatch)


FUZZ = settings(
    max_examples=int(os.environ.get("AUVDEPTH_FUZZ_EXAMPLES", "12")),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
_IDS = [f"{c}{a.option_strings[-1]}" for c, a in NUMERIC]


@pytest.mark.slow
@pytest.mark.usefixtures("_cheap")
@pytest.mark.parametrize(("command", "action"), NUMERIC, ids=_IDS)
@FUZZ
@given(data=st.data())
def test_numeric_flag_is_accepted_or_refused_in_one_line(command, action, data):
    number: Number = action.type
    flag = action.option_strings[-1]
    if number.integer:
        text = data.draw(_integers(number), label="value")
        value = None
    else:
        value = data.draw(_floats(number), label="value")
        text = repr(value)
    _check(_argv(command, flag, text, value))


@pytest.mark.slow
@pytest.mark.usefixtures("_cheap")
@pytest.mark.parametrize(
    ("command", "action"), TEMPLATED, ids=[f"{c}{a.option_strings[-1]}" for c, a in TEMPLATED]
)
@FUZZ
@given(data=st.data())
def test_number_inside_a_text_flag_is_accepted_or_refused_in_one_line(command, action, data):
    flag = action.option_strings[-1]
    template = data.draw(st.sampled_from(TEMPLATES[(command, flag)]), label="template")
    value = data.draw(_floats(None), label="value")
    _check(_argv(command, flag, template.format(repr(value)), None))


def test_zz_fuzz_report(record_property):
    """The number of cases tried and their run time (printed with ``-s``)."""
    record_property("fuzz_cases", CASES["count"])
    print(f"\nhostile input: {CASES['count']} cases in {CASES['seconds']:.1f} s")


# ------------------------------------------------------- the cases that used to break deep


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--kp", "0.2", "--t-end", "1e308"],
        ["simulate", "--kp", "0.2", "--dt", "1e-308"],
        ["simulate", "--kp", "0.2", "--extra-delay", "1e308"],
        ["simulate", "--kp", "0.2", "--gain", "1", "--dead-time", "1e308"],
        ["simulate", "--kp", "0.2", "--disturbance", "step:1@1e308"],
        ["simulate", "--kp", "0.2", "--observer", "1e-308"],
        ["simulate", "--kp", "0.2", "--prefilter-time", "1e-308"],
        ["simulate", "--kp", "0.2", "--gain", "1", "--dead-time", "1e4", "--dt", "1e-6"],
        ["tune", "--rule", "paper", "--gain-margin", "2", "--gain", "1", "--dead-time", "1e308"],
        ["tune", "--rule", "gain-margin", "--gain-margin", "1e-308"],
        ["margins", "--gain", "1", "--dead-time", "1e308", "--kp", "1"],
        ["margins", "--gain", "1", "--dead-time", "1e-308", "--kp", "1", "--ki", "1e308"],
        ["margins", "--gain", "1.47", "--dead-time", "0.5", "--kp", "1e308"],
        ["margins", "--gain", "1.47", "--dead-time", "0.5", "--kp", "1", "--kd=-1e308"],
        ["margins", "--gain", "1.47", "--dead-time", "0.5", "--kp=-1e-308"],
        ["margins", "--gain", "1.47", "--dead-time", "0.5", "--kp", "1",
         "--derivative-filter-time", "1e308"],
        ["identify", "--window", "1e308"],
        ["model", "--compare-conventions", "--speed", "1e-308"],
        ["verify", "--rule", "paper", "--gain-margin", "1e308"],
        ["verify", "--rule", "gain-margin", "--gain-margin", "1e-308"],
        ["verify", "--rule", "paper", "--actuator-time-constant", "1e-308"],
        ["verify", "--rule", "paper", "--t-end", "1e308"],
        ["verify", "--rule", "paper", "--speeds", "1e10"],
        ["robustness", "--t-end", "1e308"],
        ["robustness", "--dt", "1e-308"],
        ["robustness", "--step", "1e308"],
        ["robustness", "--gain-margin", "1e-308"],
        ["reproduce", "--dt", "1e-308"],
        ["reproduce", "--t-end", "1e308"],
        ["reproduce", "--observer", "1e-308"],
        ["reproduce", "--phase-margin-deg=-inf"],
        ["reproduce", "--dt", "1e-6"],  # 10^8 samples for the command sequence
    ],
)  # fmt: skip
def test_an_absurd_magnitude_is_refused_in_one_line_before_the_work(argv, monkeypatch):
    import auvdepth.simulation.linear as linear
    import auvdepth.simulation.nonlinear as nonlinear
    import auvdepth.studies.robustness as robustness

    def work(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("the simulation started: refused after the work")

    for module, name in ((linear, "run_record"), (nonlinear, "run_record"),
                         (robustness, "simulate_batch")):  # fmt: skip
        monkeypatch.setattr(module, name, work)
    code, err, _ = _run(argv)
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    assert re.search(r"allowed: |finite number in |exceeds the 1e\+07", err), err
    assert not re.search(r"\d{13}", err), err  # no 309-digit numbers


# ------------------------------------------------------------------ the library's bounds


def test_bounds_describe_check_and_convert():
    from auvdepth.errors import InputError
    from auvdepth.validation import (
        DELAY,
        GIVEN_CONTROLLER_GAIN,
        PHASE_MARGIN,
        SAMPLE_TIME,
        STERN_PLANE_LIMIT,
        TIME_CONSTANT,
        TOLERANCE,
    )

    assert SAMPLE_TIME.describe() == "[1e-06, 60] s"
    assert DELAY.describe() == "[0, 10000] s"
    assert TIME_CONSTANT.allowing_zero().describe() == "0 or [1e-06, 10000] s"
    assert GIVEN_CONTROLLER_GAIN.describe() == "0 or 1e-30 <= |x| <= 1e+12"
    assert PHASE_MARGIN.in_degrees().describe() == "(0, 180) deg"
    assert PHASE_MARGIN.in_degrees().allowing_zero().describe() == "[0, 180) deg"
    assert STERN_PLANE_LIMIT.in_degrees().high == 90.0  # exact through radians and back
    assert TOLERANCE.scaled(100.0, "%").describe() == "(0, 100] %"
    assert GIVEN_CONTROLLER_GAIN.contains(-3.0) and GIVEN_CONTROLLER_GAIN.contains(0.0)
    assert not GIVEN_CONTROLLER_GAIN.contains(1e-31)
    assert not GIVEN_CONTROLLER_GAIN.contains(2e12)
    for bad, needle in [
        (math.nan, "must be a finite number in [1e-06, 60] s, got nan"),
        (-1.0, "must be > 0 s, got -1 s"),
        (1e-308, "must be >= 1e-06 s, got 1e-308 s (allowed: [1e-06, 60] s); give the sample"),
        (1e308, "must be <= 60 s, got 1e+308 s"),
        (10**400, "must be a finite number in [1e-06, 60] s, got 1e+400"),
        ("x", "must be a number in [1e-06, 60] s, got 'x'"),
        (True, "must be a number"),
    ]:
        with pytest.raises(InputError) as info:
            SAMPLE_TIME.check("dt", bad)
        assert needle in str(info.value) and "\n" not in str(info.value)


def test_check_samples_names_the_memory_and_the_fix():
    from auvdepth.errors import InputError
    from auvdepth.validation import BYTES_PER_SAMPLE, MAX_SAMPLES, check_samples

    assert check_samples("t_end / dt", 1e5, 0.01) == MAX_SAMPLES
    with pytest.raises(InputError, match=r"exceeds the 1e\+07 .* about 14\.9\d* GiB.*increase dt"):
        check_samples("t_end / dt", 1e6, 0.01)
    assert BYTES_PER_SAMPLE * MAX_SAMPLES / 2**30 < 2.0  # the stated maximum: about 1.5 GiB


@pytest.mark.parametrize(
    ("call", "needle"),
    [
        (lambda: _ipdt(1e308, 0.5), "gain K must be <= 1e+06 m/(s rad), got 1e+308"),
        (lambda: _ipdt(1.0, 1e308), "dead time d must be <= 10000 s"),
        (lambda: _gains(derivative_filter_time=1e-308), "derivative_filter_time must be 0 or"),
        (lambda: _margins(kp=1e308), "kp must be of magnitude <= 1e+12, got 1e+308"),
        (lambda: _tune("paper", 1e308), "gain margin Am must be <= 1000, got 1e+308"),
        (lambda: _tune("gain-margin", 1e-308), "gain margin Am must be > 1"),
        (lambda: _tune("zn-pid", None, plant=(1e-6, 1e-6)), "this plant is outside what the"),
        (lambda: _identify(1e308), "window must be <= 1e+06 s, got 1e+308 s"),
        (lambda: _model(1e-308), "speed must be >= 0.001 m/s, got 1e-308 m/s"),
        (lambda: _simulate(t_end=1e308), "t_end must be <= 1e+06 s"),
        (lambda: _simulate(dt=1e-308), "t_end / dt = inf samples exceeds the 1e+07"),
        (lambda: _simulate(extra_delay=1e308), "extra_delay must be <= 10000 s"),
        (lambda: _simulate(extra_delay=100.0, dt=1e-6, t_end=1.0), "the delay buffer"),
        (lambda: _simulate(prefilter_time=1e-308), "prefilter_time must be >= 1e-06 s"),
        (lambda: _simulate(reference=1e308), "reference must be of magnitude <= 10000 m"),
        (lambda: _load(1e308), "disturbance start_time must be <= 1e+06 s"),
    ],
)
def test_the_library_refuses_absurd_magnitudes_with_the_range_and_the_fix(call, needle):
    from auvdepth.errors import InputError

    with pytest.raises(InputError) as info:
        call()
    message = str(info.value)
    assert needle in message and "\n" not in message, message
    assert not re.search(r"\d{13}", message), message


def _ipdt(gain: float, dead_time: float) -> Any:
    from auvdepth.models.ipdt import IPDTModel

    return IPDTModel(gain, dead_time)


def _gains(**kw: float) -> Any:
    from auvdepth.models.controller import ControllerGains

    return ControllerGains(kp=kw.pop("kp", 0.2), **kw)


def _margins(**kw: float) -> Any:
    from auvdepth.analysis.frequency import stability_margins

    return stability_margins(_ipdt(1.47, 0.5), _gains(**kw))


def _tune(rule: str, am: float | None, plant: tuple[float, float] = (1.47, 0.5)) -> Any:
    from auvdepth.design.tuning import tune

    return tune(rule, _ipdt(*plant), gain_margin=am)


def _identify(window: float) -> Any:
    from auvdepth.analysis.model import load_depth_transfer_function
    from auvdepth.models.ipdt import identify

    return identify(load_depth_transfer_function("kadam-tiwari"), "least-squares", window)


def _model(speed: float) -> Any:
    from auvdepth.models.linear import build_linear_model
    from auvdepth.models.vehicle import load_vehicle

    return build_linear_model(load_vehicle("kadam-tiwari"), speed=speed)


def _simulate(**kw: Any) -> Any:
    from auvdepth.simulation.linear import simulate

    args = {"t_end": 2.0, "dt": 0.1} | kw
    return simulate(_ipdt(1.47, 0.5), _gains(kd=0.3), **args)


def _load(start: float) -> Any:
    from auvdepth.simulation.inputs import LoadDisturbance

    return LoadDisturbance.step(0.01, start)


def test_a_controller_zero_on_the_imaginary_axis_is_analysed():
    # kp = 0, ki = kd = 1: C(s) = (s^2 + 1)/s has zeros at +-j, where L(j1) = 0 (was 0/0)
    from auvdepth.analysis.frequency import stability_margins

    m = stability_margins(_ipdt(1.47, 0.5), _gains(kp=0.0, ki=1.0, kd=1.0))
    assert not m.stable  # |L(j inf)| = K kd = 1.47 >= 1: unstable for any delay
    assert m.high_frequency_gain == pytest.approx(1.47)


@pytest.mark.parametrize("dead_time", [5e-324, 1e-308, 1e-200, 1e-60])
def test_a_vanishing_delay_is_analysed_as_no_delay(dead_time):
    # Crossovers of the delay's phase lie beyond 1e42 rad/s: the margins are those of
    # the delay-free loop (the phase margin and the crossover agree to rounding).
    from auvdepth.analysis.frequency import stability_margins

    for gains in (_gains(), _gains(kd=0.3), _gains(ki=0.01, kd=0.3)):
        tiny = stability_margins(_ipdt(1.47, dead_time), gains)
        none = stability_margins(_ipdt(1.47, 0.0), gains)
        assert tiny.stable and none.stable
        assert tiny.phase_margin == pytest.approx(none.phase_margin, rel=1e-12)
        assert tiny.gain_crossover_frequency == pytest.approx(
            none.gain_crossover_frequency, rel=1e-12
        )


# ------------------------------------------------------------- a study's bounded memory


def test_kept_trajectories_are_bounded_with_a_message(monkeypatch):
    import auvdepth.studies.robustness as study

    # room for three trajectories of 101 samples (depth + stern plane, twice, 8 B each)
    monkeypatch.setattr(study, "KEPT_TRAJECTORY_BYTES", 3 * 101 * 32)
    r = study.robustness_study(
        "kadam-tiwari", "paper", samples=5, t_end=1.0, dt=0.01, margin_samples=0, keep=5
    )
    assert r.kept_depth.shape == r.kept_stern_plane.shape == (3, 101)
    assert any("kept 3 of the 5 trajectories" in m for m in r.messages)
    assert r.settings.keep == 3


def test_the_factors_are_drawn_again_from_the_seed():
    from auvdepth.studies.robustness import robustness_study

    r = robustness_study(
        "kadam-tiwari", "paper", samples=7, t_end=1.0, dt=0.1, margin_samples=0, seed=3
    )
    assert "parameters" not in vars(r)  # not held while the study ran
    assert r.parameters.shape == (7, len(r.settings.uncertainty.parameter_names))
    assert r.parameters is r.parameters  # drawn once, then kept
    again = robustness_study(
        "kadam-tiwari", "paper", samples=7, t_end=1.0, dt=0.1, margin_samples=0, seed=3
    )
    assert again.parameters.tobytes() == r.parameters.tobytes()
