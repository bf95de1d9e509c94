"""The option matrix of the one loop law, through every simulator that runs it.

Every simulator runs :func:`auvdepth.simulation.loop.run_loop` (the numpy batch runs the same
law functions over arrays of lanes); they differ only in the plant. So for every combination
of the loop's options each pair of implementations must give the same numbers:

* ``simulate`` interpreted (``backend='python'``) vs compiled (``'numba'``): depth, applied and
  commanded stern plane, pre-filtered reference, vehicle states, every metric;
* ``simulate_batch`` (numba and numpy kernels) over three plant variants vs a ``simulate`` run
  of each variant: the kept depth and stern-plane series and every metric of each lane;
* the same two comparisons with a disturbance observer (``simulate_with_observer`` python vs
  numba, and ``simulate_batch(observer=...)`` lane by lane vs ``simulate_with_observer``);
* ``simulate_nonlinear`` (RK4 of the nonlinear depth plane) interpreted vs compiled.

The reference of each comparison is another implementation of the same arithmetic, so the
tolerance is rounding: 1e-12 relative, with an absolute floor of 1e-12 times the scale of the
series (its largest magnitude; for a metric, the scale of the series it comes from). Seen:
interpreted and compiled runs identical to the bit, the numpy kernel within 1e-13 of the
scale (summation order of the matrix-vector product). The numba batch lane and the numba
``simulate`` run call the same compiled function on the same discretisation: there equality
is bit for bit (``assert_array_equal``), whatever the lane's place in the batch and the
thread count.

Cases
-----
Full factorial over the options that interact inside the law (``control_step``): derivative
on the measurement / the error (2) x derivative filter off / on (Tf = 0.1 s) (2) x integral
action with back-calculation / conditional / no anti-windup, or no integral action (ki = 0)
(4) x travel limit off / on (2) x rate limit off / on (2) x actuator lag off / on (2) x
limits on the command / on the lag's state (2) = 256 cases.

The options that act on the loop from outside the law are the plant (IPDT, linear vehicle
model, transfer function: 3), the input delay on the sample grid or fractional (dt = 0.05 s,
extra delay 0.1 s or 0.125 s: 2), the load (none, step, ramp: 3), the pre-filter (none, order
1, order 2: 3) and the commands (a 1 m step, or [(0, 1), (3, 2)]: 2): 108 combinations. Case
i takes combination (37 i + i // 108) mod 108 (:func:`outer_index`): each of the 108 goes to
at least two cases, and every pair of values of any two of the 12 options meets in at least
one case (:func:`test_the_cases_cover_every_pair_of_option_values`). The batch has no load
input: its cases run without the load, and so do the single runs it is compared with. The
nonlinear runs use the kadam-tiwari vehicle whatever the case's plant.

Each case checks that its limits act (the travel limit is reached, or the command passes it
when the lag hides it; the rate limit is reached) and that the anti-windup scheme changes
the depth when a limit acts on the integral action and is inert to the bit when none does,
so that no combination silently tests the linear loop; and each option, changed alone from
the case with every option on, changes the response.

Tests: 512 ``simulate`` python vs numba (256 cases x without / with observer); 1024 batch
lanes vs single runs (256 x observer x kernel); 256 ``simulate_nonlinear`` python vs numba;
12 bit-for-bit lanes (3 plants x observer x 1 or 2 threads; the lane at seven places of a
130-lane batch, three blocks, and alone); 32 single-option changes (17 for ``simulate``, 15
for ``simulate_nonlinear``); one coverage test. 1837 in all: about 32 s with numba's cache
warm on two cores shared with other jobs (compiling the loop first takes another 30 s).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
from dataclasses import dataclass

import numpy as np
import pytest

from auvdepth.design.observer import DisturbanceObserver
from auvdepth.models.controller import ControllerGains
from auvdepth.models.ipdt import IPDTModel
from auvdepth.models.linear import build_linear_model
from auvdepth.models.transfer import depth_transfer_function
from auvdepth.models.vehicle import load_vehicle
from auvdepth.simulation.batch import simulate_batch
from auvdepth.simulation.inputs import LoadDisturbance
from auvdepth.simulation.linear import simulate
from auvdepth.simulation.nonlinear import simulate_nonlinear
from auvdepth.simulation.observer import simulate_with_observer

pytest.importorskip("numba", reason="the compiled loop needs numba (optional extra)")

RTOL = 1e-12
DT = 0.05  # [s]
T_END = 6.0  # [s]
LAG = 0.2  # actuator time constant [s]
FILTER_TIME = 0.1  # derivative filter Tf [s]
PREFILTER_TIME = 0.3  # [s]
DELAYS = {"grid": 0.1, "fractional": 0.125}  # extra input delay [s]: 2 and 2.5 samples
LOAD_START = 2.01  # [s], between two samples
COMMANDS = {"step": 1.0, "sequence": [(0.0, 1.0), (3.0, 2.0)]}  # [m]
OBSERVER_TIME = 1.0  # lambda [s]

# The loop in depth terms: the controller gains, the limits and the loads times the plant's
# integrating gain K [m/(s rad)]. Each plant family gets them divided by its own K, so that
# every loop moves alike: a 1 m command saturates the stern plane for about a second and
# the run leaves the limits again well before its end (the anti-windup scheme then shows in
# the depth), the loop without limits is stable.
LOOP = {
    "kp": 1.2,  # kp K [1/s]
    "ki": 0.6,  # ki K [1/s^2]
    "kd": 0.9,  # kd K [-]
    "saturation": 0.45,  # depth rate at the travel limit [m/s]
    "rate_limit": 0.5,  # [m/s^2]
    "load_step": 0.05,  # [m/s]
    "load_ramp": 0.02,  # [m/s^2]
}
# K of the IPDT (Kadam & Tiwari eq. (18)) and of the kadam-tiwari vehicle (the depth rate per
# stern-plane angle of its linear model, eq. (14), at steady state: 0.78 m/(s rad); the same
# for its transfer function and its nonlinear model)
NOMINAL_GAIN = {"ipdt": 1.47, "linear": 0.78, "transfer_function": 0.78, "nonlinear": 0.78}

# Plant variants: the first is the single-run plant, the three make the batch. The IPDT and
# transfer-function variants have their own delays, so that with either extra delay a batch
# mixes lanes with a delay on the sample grid and lanes with a fractional one.
VEHICLE = load_vehicle("kadam-tiwari")
_LINEAR = tuple(build_linear_model(VEHICLE, speed=u) for u in (4.11, 3.6, 4.6))  # [m/s]
PLANTS = {
    "ipdt": (IPDTModel(1.47, 0.5), IPDTModel(1.2, 0.425), IPDTModel(1.8, 0.55)),
    "linear": _LINEAR,
    "transfer_function": tuple(
        depth_transfer_function(m, input_delay=d)
        for m, d in zip(_LINEAR, (0.25, 0.2, 0.275), strict=True)
    ),
}


def total_delay(plant, extra_delay: float) -> float:
    """The plant's own input delay plus the extra one [s]."""
    own = getattr(plant, "dead_time", None)
    if own is None:
        own = getattr(plant, "input_delay", 0.0)
    return own + extra_delay


def is_fractional(delay: float) -> bool:
    """A delay that is not a whole number of samples."""
    return abs(delay / DT - round(delay / DT)) > 1e-9


def limits(family: str) -> tuple[float, float]:
    """Travel limit [rad] and rate limit [rad/s] of a plant family."""
    k = NOMINAL_GAIN[family]
    return LOOP["saturation"] / k, LOOP["rate_limit"] / k


# --------------------------------------------------------------------------- the cases

LAW_OPTIONS = {
    "derivative_on": ("measurement", "error"),
    "derivative_filter": (False, True),
    "integral": ("back_calculation", "conditional", "none", "ki=0"),
    "travel_limit": (False, True),
    "rate_limit": (False, True),
    "lag": (False, True),
    "limit_on": ("command", "state"),
}
OUTER_OPTIONS = {
    "plant": tuple(PLANTS),
    "delay": tuple(DELAYS),
    "load_kind": ("none", "step", "ramp"),
    "prefilter": (0, 1, 2),
    "commands": tuple(COMMANDS),
}
_STRIDE = 37  # coprime with 108: each run of 108 cases takes every outer combination


def outer_index(i: int, n: int) -> int:
    """The outer combination of case i: (37 i + i // n) mod n. The shift by one per run of n
    cases breaks the alias of the parities of i and 37 i (n = 108 is even), which would pair
    the last law option (limit_on) with the last outer one (commands) value for value."""
    return (_STRIDE * i + i // n) % n


@dataclass(frozen=True)
class Case:
    """One combination of the loop's options."""

    derivative_on: str
    derivative_filter: bool
    integral: str
    travel_limit: bool
    rate_limit: bool
    lag: bool
    limit_on: str
    plant: str
    delay: str
    load_kind: str
    prefilter: int
    commands: str

    @property
    def id(self) -> str:
        return "-".join(
            [
                "err" if self.derivative_on == "error" else "meas",
                "Tf" if self.derivative_filter else "Tf0",
                {"back_calculation": "bc", "conditional": "cond", "none": "noaw"}.get(
                    self.integral, "ki0"
                ),
                "sat" if self.travel_limit else "nosat",
                "rate" if self.rate_limit else "norate",
                "lag" if self.lag else "nolag",
                f"on{self.limit_on}",
                self.plant,
                self.delay,
                f"load{self.load_kind}",
                f"pf{self.prefilter}",
                self.commands,
            ]
        )

    def gains(self, family: str | None = None) -> ControllerGains:
        """The controller of the case for a plant family (default: the case's)."""
        k = NOMINAL_GAIN[family or self.plant]
        ki = 0.0 if self.integral == "ki=0" else LOOP["ki"] / k  # [rad/(m s)]
        tf = FILTER_TIME if self.derivative_filter else 0.0
        return ControllerGains(
            kp=LOOP["kp"] / k, ki=ki, kd=LOOP["kd"] / k, derivative_filter_time=tf
        )

    @property
    def anti_windup(self) -> str:
        return "back_calculation" if self.integral == "ki=0" else self.integral

    @property
    def limited(self) -> bool:
        return self.travel_limit or self.rate_limit

    def load(self, family: str) -> LoadDisturbance | None:
        k = NOMINAL_GAIN[family]
        if self.load_kind == "step":
            return LoadDisturbance.step(LOOP["load_step"] / k, start_time=LOAD_START)
        if self.load_kind == "ramp":
            return LoadDisturbance.ramp(LOOP["load_ramp"] / k, start_time=LOAD_START)
        return None

    def settings(self, family: str | None = None, *, load: bool = True) -> dict:
        """The keywords of simulate / simulate_batch (without the load for the batch)."""
        family = family or self.plant
        saturation, rate_limit = limits(family)
        kwargs = {
            "t_end": T_END,
            "dt": DT,
            "reference": COMMANDS[self.commands],
            "saturation": saturation if self.travel_limit else None,
            "rate_limit": rate_limit if self.rate_limit else None,
            "actuator_time_constant": LAG if self.lag else 0.0,
            "limit_on": self.limit_on,
            "derivative_on": self.derivative_on,
            "extra_delay": DELAYS[self.delay],
            "prefilter_time": PREFILTER_TIME if self.prefilter else None,
            "prefilter_order": self.prefilter or 1,
            "anti_windup": self.anti_windup,
        }
        if load:
            kwargs["disturbance"] = self.load(family)
        return kwargs

    def nonlinear_settings(self) -> dict:
        """The keywords of simulate_nonlinear (its saturation=None is the vehicle's limit,
        math.inf none)."""
        kwargs = self.settings("nonlinear")
        if kwargs["saturation"] is None:
            kwargs["saturation"] = math.inf
        return kwargs

    def observer(self) -> DisturbanceObserver:
        """The observer on the nominal IPDT of the family, its delay the IPDT's 0.5 s plus
        the extra delay (fractional in samples with the fractional delay)."""
        nominal = IPDTModel(NOMINAL_GAIN[self.plant], 0.5 + DELAYS[self.delay])
        return DisturbanceObserver.from_ipdt(nominal, OBSERVER_TIME)


def make_cases() -> list[Case]:
    outer = list(itertools.product(*OUTER_OPTIONS.values()))
    law = itertools.product(*LAW_OPTIONS.values())
    return [Case(*values, *outer[outer_index(i, len(outer))]) for i, values in enumerate(law)]


CASES = make_cases()
CASE_IDS = [c.id for c in CASES]


def test_the_cases_cover_every_pair_of_option_values():
    names = [*LAW_OPTIONS, *OUTER_OPTIONS]
    levels = {**LAW_OPTIONS, **OUTER_OPTIONS}
    assert len(CASES) == 256 and len(set(CASES)) == 256
    law = {tuple(getattr(c, n) for n in LAW_OPTIONS) for c in CASES}
    assert len(law) == math.prod(len(v) for v in LAW_OPTIONS.values())  # full factorial
    outer = [tuple(getattr(c, n) for n in OUTER_OPTIONS) for c in CASES]
    assert min(outer.count(o) for o in set(outer)) >= 2 and len(set(outer)) == 108
    for a, b in itertools.combinations(names, 2):
        seen = {(getattr(c, a), getattr(c, b)) for c in CASES}
        assert len(seen) == len(levels[a]) * len(levels[b]), (a, b)


# --------------------------------------------------------------------------- comparisons


def scale_of(x) -> float:
    """Largest magnitude of a series (1 for a series of zeros)."""
    s = float(np.max(np.abs(x))) if np.size(x) else 0.0
    return s if s > 0.0 else 1.0


def assert_series_equal(actual, desired, name: str) -> None:
    """Equal to rounding: 1e-12 relative, floor 1e-12 of the series' scale."""
    np.testing.assert_allclose(
        actual, desired, rtol=RTOL, atol=RTOL * scale_of(desired), err_msg=name
    )


def metric_scales(depth, stern_plane) -> dict[str, float]:
    """The scale of each metric: that of the series it is computed from [SI]."""
    z, a = scale_of(depth), scale_of(stern_plane)
    return {
        "rise_time": T_END,
        "settling_time": T_END,
        "overshoot_percent": 100.0,
        "peak_stern_plane": a,
        "iae": z * T_END,
        "ise": z * z * T_END,
        "steady_state_error": z,
        "time_in_saturation": T_END,
        "recovery_time": T_END,
        "time_rate_limited": T_END,
        "peak_pitch": a,
        "peak_pitch_rate": a,
        "peak_heave_velocity": a,
    }


def assert_metrics_equal(actual: dict, desired: dict, scales: dict, label: str) -> None:
    """Metric dictionaries equal (None / NaN where undefined) to 1e-12 of their scales."""
    assert actual.keys() == desired.keys()
    for name, want in desired.items():
        got = actual[name]
        undefined = want is None or (isinstance(want, float) and math.isnan(want))
        if undefined:
            assert got is None or math.isnan(got), f"{label} {name}: {got} vs undefined"
            continue
        assert got is not None and not math.isnan(got), f"{label} {name}: undefined vs {want}"
        tol = RTOL * abs(want) + RTOL * scales[name]
        assert abs(got - want) <= tol, f"{label} {name}: {got!r} vs {want!r}"


def batch_metrics_dict(metrics, i: int) -> dict:
    """Lane i of a BatchMetrics in the form of StepMetrics (NaN: undefined)."""
    names = [f.name for f in dataclasses.fields(metrics)]
    skip = ("diverged", "divergence_time")
    return {n: float(getattr(metrics, n)[i]) for n in names if n not in skip}


def run_single(case: Case, plant, backend: str, *, observer: bool, load: bool = True, **kw):
    kwargs = {**case.settings(load=load), **kw}
    if observer:
        return simulate_with_observer(
            plant, case.gains(), case.observer(), backend=backend, **kwargs
        )
    return simulate(plant, case.gains(), backend=backend, **kwargs)


@functools.cache
def batch_reference(case: Case, lane: int, observer: bool):
    """The numba single run of a batch lane (no load), shared by the two kernels' tests."""
    return run_single(case, PLANTS[case.plant][lane], "numba", observer=observer, load=False)


# --------------------------------------------------------------------------- the limits act


def assert_the_limits_act(case: Case, family: str, applied, command, label: str) -> None:
    """The 'on' limits of a case act in its run (and hold)."""
    saturation, rate_limit = limits(family)
    a = np.asarray(applied)
    u = np.asarray(command)
    if case.travel_limit:
        assert np.max(np.abs(a)) <= saturation * (1 + RTOL), label
        if case.lag and case.limit_on == "command":  # lag(clip(u)): |a| stays below the limit
            assert np.max(np.abs(u)) > 1.05 * saturation, f"{label}: travel limit never acts"
        else:  # a = clip(...): the limit is reached
            assert np.max(np.abs(a)) >= saturation * (1 - RTOL), f"{label}: limit not reached"
    if case.rate_limit:
        step = np.max(np.abs(np.diff(a, prepend=0.0)))  # a_{-1} = 0
        assert step <= rate_limit * DT * (1 + 1e-9), label
        assert step >= rate_limit * DT * (1 - 1e-9), f"{label}: rate limit never reached"


def other_anti_windup(case: Case) -> str:
    return "none" if case.anti_windup != "none" else "back_calculation"


def assert_the_anti_windup_acts(case: Case, run, alternative, label: str) -> None:
    """With integral action and a limit the scheme changes the depth; without either, the
    scheme is inert bit for bit (w_k = u_k at every sample, or no integral)."""
    if case.integral != "ki=0" and case.limited:
        assert np.max(np.abs(alternative.depth - run.depth)) > 1e-6, f"{label}: windup inert"
    else:
        np.testing.assert_array_equal(alternative.stern_plane_command, run.stern_plane_command)
        np.testing.assert_array_equal(alternative.depth, run.depth)


# --------------------------------------------------------------------------- simulate


@pytest.mark.parametrize("observer", [False, True], ids=["plain", "observer"])
@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_simulate_python_equals_numba(case, observer):
    plant = PLANTS[case.plant][0]
    nb = run_single(case, plant, "numba", observer=observer)
    py = run_single(case, plant, "python", observer=observer)
    assert not nb.diverged and not py.diverged
    for name in ("depth", "stern_plane", "stern_plane_command", "filtered_reference"):
        assert_series_equal(getattr(py, name), getattr(nb, name), f"{case.id} {name}")
    if case.plant == "linear":
        for name in ("heave_velocity", "pitch", "pitch_rate"):
            assert_series_equal(getattr(py, name), getattr(nb, name), f"{case.id} {name}")
    scales = metric_scales(nb.depth, nb.stern_plane)
    assert_metrics_equal(
        dataclasses.asdict(py.metrics), dataclasses.asdict(nb.metrics), scales, case.id
    )
    assert_the_limits_act(case, case.plant, nb.stern_plane, nb.stern_plane_command, case.id)
    fractional = any("fractional part" in m for m in nb.messages)
    assert fractional == (case.delay == "fractional")
    assert fractional == is_fractional(total_delay(plant, DELAYS[case.delay]))
    alt = run_single(case, plant, "numba", observer=observer, anti_windup=other_anti_windup(case))
    assert_the_anti_windup_acts(case, nb, alt, case.id)


# --------------------------------------------------------------------------- batch


@pytest.mark.parametrize("backend", ["numba", "numpy"])
@pytest.mark.parametrize("observer", [False, True], ids=["plain", "observer"])
@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_batch_lanes_equal_single_runs(case, observer, backend):
    plants = PLANTS[case.plant]
    extra = {"observer": case.observer()} if observer else {}
    res = simulate_batch(
        list(plants), case.gains(), keep=range(len(plants)), backend=backend, threads=1,
        **case.settings(load=False), **extra,
    )  # fmt: skip
    assert res.backend == backend
    np.testing.assert_array_equal(res.kept, np.arange(len(plants)))
    fractional = sum(is_fractional(total_delay(p, DELAYS[case.delay])) for p in plants)
    if case.plant != "linear":
        assert 0 < fractional < len(plants)  # the batch mixes both kinds of delay
    noted = [m for m in res.messages if "fractional input delay" in m]
    assert noted == (
        [
            f"{fractional} of {len(plants)} variants have a fractional input delay in samples; "
            "handled exactly (split ZOH step)"
        ]
        if fractional
        else []
    )
    for i in range(len(plants)):
        single = batch_reference(case, i, observer)
        label = f"{case.id} lane {i}"
        assert not single.diverged and not res.metrics.diverged[i], label
        assert_series_equal(res.depth[i], single.depth, f"{label} depth")
        assert_series_equal(res.stern_plane[i], single.stern_plane, f"{label} stern_plane")
        want = dataclasses.asdict(single.metrics)
        del want["recovery_time"]  # after a load; the batch has none
        assert_metrics_equal(
            batch_metrics_dict(res.metrics, i),
            want,
            metric_scales(single.depth, single.stern_plane),
            label,
        )


def _bit_case(plant: str) -> Case:
    return Case(
        "error", True, "back_calculation", True, True, True, "state", plant, "fractional",
        "none", 2, "sequence",
    )  # fmt: skip


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("observer", [False, True], ids=["plain", "observer"])
@pytest.mark.parametrize("plant", list(PLANTS))
def test_a_numba_batch_lane_is_the_single_run_bit_for_bit(plant, observer, threads):
    case = _bit_case(plant)
    mine, *others = PLANTS[plant]
    extra = {"observer": case.observer()} if observer else {}
    single = run_single(case, mine, "numba", observer=observer, load=False)
    assert not single.diverged
    assert_the_limits_act(case, plant, single.stern_plane, single.stern_plane_command, case.id)
    # 130 lanes run as three blocks of 44 (blocks of at most 64, the last one padded with
    # two copies of lane 0): the lane first, second, at both sides of both block boundaries
    # and last; and alone in a batch of one
    positions = [0, 1, 43, 44, 87, 88, 129]
    lanes = [others[i % 2] for i in range(130)]
    for p in positions:
        lanes[p] = mine
    for batch, kept in ((lanes, positions), ([mine], [0])):
        res = simulate_batch(
            batch, case.gains(), keep=kept, backend="numba", threads=threads,
            **case.settings(load=False), **extra,
        )  # fmt: skip
        want = dataclasses.asdict(single.metrics)
        for row, p in enumerate(kept):
            np.testing.assert_array_equal(res.depth[row], single.depth, err_msg=f"lane {p}")
            np.testing.assert_array_equal(res.stern_plane[row], single.stern_plane)
            for name, value in batch_metrics_dict(res.metrics, p).items():
                w = np.nan if want[name] is None else want[name]
                np.testing.assert_array_equal(value, w, err_msg=f"lane {p} {name}")


# --------------------------------------------------------------------------- nonlinear


@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_nonlinear_python_equals_numba(case):
    kwargs = case.nonlinear_settings()
    gains = case.gains("nonlinear")
    nb = simulate_nonlinear(VEHICLE, gains, backend="numba", **kwargs)
    py = simulate_nonlinear(VEHICLE, gains, backend="python", **kwargs)
    assert nb.backend == "numba" and py.backend == "python"
    assert not nb.diverged and not py.diverged
    for name in (
        "depth", "stern_plane", "stern_plane_command", "heave_velocity", "pitch", "pitch_rate",
    ):  # fmt: skip
        assert_series_equal(getattr(py, name), getattr(nb, name), f"{case.id} {name}")
    scales = metric_scales(nb.depth, nb.stern_plane)
    scales["peak_pitch"] = scale_of(nb.pitch)
    scales["peak_pitch_rate"] = scale_of(nb.pitch_rate)
    scales["peak_heave_velocity"] = scale_of(nb.heave_velocity)
    assert_metrics_equal(
        dataclasses.asdict(py.metrics), dataclasses.asdict(nb.metrics), scales, case.id
    )
    assert_the_limits_act(case, "nonlinear", nb.stern_plane, nb.stern_plane_command, case.id)
    kwargs["anti_windup"] = other_anti_windup(case)
    alt = simulate_nonlinear(VEHICLE, gains, backend="numba", **kwargs)
    assert_the_anti_windup_acts(case, nb, alt, case.id)


# --------------------------------------------------------------------------- no inert option

_ALL_ON = Case(
    "error", True, "back_calculation", True, True, True, "command", "ipdt", "fractional",
    "step", 2, "sequence",
)  # fmt: skip


def _toggles(skip: tuple[str, ...] = ()) -> list[Case]:
    """The all-on case with one option changed, for every other value of every option."""
    levels = {**LAW_OPTIONS, **OUTER_OPTIONS}
    return [
        dataclasses.replace(_ALL_ON, **{name: value})
        for name, values in levels.items()
        if name not in skip
        for value in values
        if value != getattr(_ALL_ON, name)
    ]


def _differ(a, b) -> bool:
    n = min(len(a), len(b))
    return len(a) != len(b) or float(np.max(np.abs(np.asarray(a[:n]) - b[:n]))) > 1e-9


@pytest.mark.parametrize("case", _toggles(), ids=lambda c: c.id)
def test_every_option_changes_the_simulate_response(case):
    base = run_single(_ALL_ON, PLANTS["ipdt"][0], "numba", observer=False)
    res = run_single(case, PLANTS[case.plant][0], "numba", observer=False)
    assert _differ(res.depth, base.depth) and _differ(res.stern_plane, base.stern_plane)


@pytest.mark.parametrize("case", _toggles(skip=("plant",)), ids=lambda c: c.id)
def test_every_option_changes_the_nonlinear_response(case):
    gains = _ALL_ON.gains("nonlinear")
    base = simulate_nonlinear(VEHICLE, gains, backend="numba", **_ALL_ON.nonlinear_settings())
    res = simulate_nonlinear(
        VEHICLE, case.gains("nonlinear"), backend="numba", **case.nonlinear_settings()
    )
    assert _differ(res.depth, base.depth) and _differ(res.stern_plane, base.stern_plane)
