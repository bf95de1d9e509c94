"""Tests of the batched simulator, auvdepth.batch.

The reference is the single-loop simulator :func:`auvdepth.simulation.linear.simulate` (itself
tested against solve_ivp, fine-step simulation and closed forms in test_simulate.py): the
batch computes the same sampled-data loop with the same discretisation and update order,
so per variant the series and metrics agree to rounding. Tolerance 1e-12 relative (the
differences seen are ~1e-15: summation order of a 4x4 matrix-vector product, pairwise vs
sequential sums of the IAE/ISE trapezoids).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from auvdepth.errors import InputError, ModelError
from auvdepth.jit import check_backend
from auvdepth.models.controller import ControllerGains
from auvdepth.models.ipdt import PAPER_IPDT, IPDTModel
from auvdepth.models.linear import LinearModel
from auvdepth.models.transfer import TransferFunctionModel
from auvdepth.simulation.batch import simulate_batch
from auvdepth.simulation.linear import simulate
from auvdepth.simulation.plants import PlantBatch
from auvdepth.simulation.results import BatchMetrics
from auvdepth.simulation.zoh import discretize_batch, discretize_delayed_zoh, expm

try:
    import numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - depends on the environment
    HAVE_NUMBA = False

BACKENDS = [
    "numpy",
    pytest.param(
        "numba",
        marks=pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed (optional)"),
    ),
]
RTOL = 1e-12

# Kadam & Tiwari eq. (14), as printed; x = [w, q, theta, z], u = delta_s.
A14 = np.array(
    [
        [-0.6529, -2.4522, 0.0855, 0.0],
        [3.2219, -3.1309, -44.6794, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [1.0, 0.0, -4.11, 0.0],
    ]
)
B14 = np.array([0.4147, -3.6757, 0.0, 0.0])
PD_PAPER = ControllerGains(kp=0.2236, kd=0.3401)  # Table II, A_m = 2
PID = ControllerGains(kp=0.3, ki=0.05, kd=0.4, derivative_filter_time=0.05)


def vehicles(n, spread=0.3, seed=1):
    """Eq. (14) with every entry of A and B scaled by 1 + spread U(-1, 1)."""
    rng = np.random.default_rng(seed)
    return [
        LinearModel(
            A14 * (1 + spread * rng.uniform(-1, 1, (4, 4))),
            B14 * (1 + spread * rng.uniform(-1, 1, 4)),
            speed=4.11,
        )
        for _ in range(n)
    ]


def assert_metrics_close(batch_metrics, i, single):
    got = batch_metrics.step_metrics(i).to_dict()
    want = single.to_dict()
    for name in (
        "rise_time",
        "settling_time",
        "overshoot_percent",
        "peak_stern_plane",
        "iae",
        "ise",
        "steady_state_error",
        "time_in_saturation",
    ):
        if want[name] is None:
            assert got[name] is None, name
        else:
            assert got[name] == pytest.approx(want[name], rel=RTOL, abs=RTOL), name


def assert_matches_single_runs(res, plants, gains, **kwargs):
    for i, plant in enumerate(plants):
        single = simulate(plant, gains, **kwargs)
        assert not single.diverged
        assert not res.metrics.diverged[i]
        row = int(np.flatnonzero(res.kept == i)[0])
        scale = max(1.0, float(np.max(np.abs(single.depth))))
        np.testing.assert_allclose(res.depth[row], single.depth, rtol=0, atol=RTOL * scale)
        a_scale = max(1e-3, float(np.max(np.abs(single.stern_plane))))
        np.testing.assert_allclose(
            res.stern_plane[row], single.stern_plane, rtol=0, atol=RTOL * a_scale
        )
        assert_metrics_close(res.metrics, i, single.metrics)


# --------------------------------------------------------------------------- equality


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("plant_name", ["ipdt", "vehicle"])
def test_batch_of_one_equals_single_loop(backend, plant_name):
    plant = PAPER_IPDT if plant_name == "ipdt" else LinearModel(A14, B14, speed=4.11)
    res = simulate_batch([plant], PD_PAPER, t_end=60.0, dt=0.01, keep=[0], backend=backend)
    assert res.size == 1 and res.backend == backend
    assert_matches_single_runs(res, [plant], PD_PAPER, t_end=60.0, dt=0.01)


CASES = {
    "PD, defaults": (PD_PAPER, {"t_end": 30.0, "dt": 0.01}),
    "PD, fractional delay, rate limit, lag": (
        PD_PAPER,
        {
            "t_end": 30.0,
            "dt": 0.01,
            "extra_delay": 0.237,
            "rate_limit": 0.3,
            "actuator_time_constant": 0.05,
        },
    ),
    "PID back-calculation, saturating": (
        PID,
        {"t_end": 30.0, "dt": 0.01, "reference": 3.0, "saturation": 0.1},
    ),
    "PID conditional, commands, pre-filter": (
        PID,
        {
            "t_end": 40.0,
            "dt": 0.02,
            "reference": [(0.0, 1.0), (10.0, 3.0), (25.0, 2.0)],
            "prefilter_time": 2.0,
            "prefilter_order": 2,
            "anti_windup": "conditional",
            "saturation": 0.1,
        },
    ),
    "PID no anti-windup, derivative on error, no limit": (
        PID,
        {
            "t_end": 30.0,
            "dt": 0.01,
            "derivative_on": "error",
            "anti_windup": "none",
            "saturation": None,
            "extra_delay": 0.5,
        },
    ),
}


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", list(CASES))
def test_batch_of_different_variants_equals_each_single_run(backend, case):
    gains, kwargs = CASES[case]
    plants = vehicles(5)
    res = simulate_batch(plants, gains, keep=range(5), backend=backend, **kwargs)
    assert_matches_single_runs(res, plants, gains, **kwargs)


@pytest.mark.parametrize("backend", BACKENDS)
def test_ipdt_variants_with_different_delays_equal_single_runs(backend):
    # per-variant delay buffers of different lengths, some fractional in samples
    plants = [IPDTModel(k, d) for k, d in [(1.47, 0.5), (1.2, 0.373), (1.8, 0.61), (1.0, 0.0)]]
    res = simulate_batch(plants, PD_PAPER, t_end=40.0, dt=0.01, keep=range(4), backend=backend)
    assert_matches_single_runs(res, plants, PD_PAPER, t_end=40.0, dt=0.01)


def test_transfer_function_plants_equal_single_runs():
    tf = TransferFunctionModel([1.4147, 25.4301, 22.5863], [1, 3.7838, 54.634, 28.8957, 0])
    res = simulate_batch([tf], PD_PAPER, t_end=20.0, dt=0.01, keep=[0], backend="numpy")
    assert_matches_single_runs(res, [tf], PD_PAPER, t_end=20.0, dt=0.01)


@pytest.mark.parametrize("backend", BACKENDS)
def test_plants_of_more_than_4_states_equal_single_runs(backend):
    # the depth transfer function of eq. (15) behind a first-order servo (0.1 s): 5 states,
    # the numba kernel's general pass (fewer states ride in the 4-state one, padded)
    num, den = [0.4147, 25.4191, 22.5863], [1, 3.7838, 54.6243, 28.8957, 0]
    tf = TransferFunctionModel(num, list(np.convolve(den, [0.1, 1.0])))
    assert PlantBatch.from_plants([tf]).A.shape[1] == 5
    kw = {"t_end": 20.0, "dt": 0.01, "rate_limit": 0.3}
    res = simulate_batch([tf, tf], PID, keep=[0, 1], backend=backend, **kw)
    assert_matches_single_runs(res, [tf, tf], PID, **kw)


@settings(max_examples=15, deadline=None)
@given(
    gain=st.floats(0.2, 5.0),
    delay=st.floats(0.0, 1.0),
    dt=st.sampled_from([0.01, 0.05, 0.1]),
    kp=st.floats(0.05, 0.6),
)
def test_property_ipdt_batch_equals_single_loop(gain, delay, dt, kp):
    plant = IPDTModel(gain, delay)
    gains = ControllerGains(kp=kp, kd=0.3 / gain)
    kwargs = {"t_end": 20.0, "dt": dt, "saturation": 0.3}
    single = simulate(plant, gains, **kwargs)
    res = simulate_batch([plant], gains, keep=[0], backend="numpy", **kwargs)
    assert bool(res.metrics.diverged[0]) == single.diverged
    if single.diverged:
        assert res.metrics.divergence_time[0] == pytest.approx(single.time[-1] + dt)
        return
    scale = max(1.0, float(np.max(np.abs(single.depth))))
    np.testing.assert_allclose(res.depth[0], single.depth, rtol=0, atol=1e-12 * scale)
    assert_metrics_close(res.metrics, 0, single.metrics)


# --------------------------------------------------------------------------- divergence


@pytest.mark.parametrize("backend", BACKENDS)
def test_diverged_variants_stop_at_the_single_loop_sample_without_warnings(backend):
    # kp = 5 rad/m on K = 1.47, d = 0.5 s is far past the ultimate gain; K = 0.01 is not
    plants = [IPDTModel(1.47, 0.5), IPDTModel(0.01, 0.5), IPDTModel(2.0, 0.33)]
    gains = ControllerGains(kp=5.0)
    res = simulate_batch(
        plants, gains, t_end=60.0, dt=0.01, saturation=None, keep=range(3), backend=backend
    )
    for i, p in enumerate(plants):
        single = simulate(p, gains, t_end=60.0, dt=0.01, saturation=None)
        assert bool(res.metrics.diverged[i]) == single.diverged
        n_live = int(np.sum(np.isfinite(res.depth[i])))
        assert n_live == single.depth.size  # the batch series stop where simulate's do
        if backend == "numpy":  # the same operations as simulate's loop, in its order
            np.testing.assert_array_equal(res.depth[i, :n_live], single.depth)
        else:  # the 4-state SIMD pass (these plants padded) fuses multiply-adds
            np.testing.assert_allclose(res.depth[i, :n_live], single.depth, rtol=RTOL, atol=RTOL)
        if single.diverged:
            # simulate: "exceeded ... at t = (last sample + 1) dt"
            assert res.metrics.divergence_time[i] == pytest.approx(single.time[-1] + 0.01)
            assert math.isnan(res.metrics.iae[i]) and math.isnan(res.metrics.rise_time[i])
        else:
            assert_metrics_close(res.metrics, i, single.metrics)
    live = ~res.metrics.diverged
    # after the divergences only the stable variant defines the envelope
    np.testing.assert_array_equal(res.envelope_min[-10:], res.depth[live][0, -10:])


# --------------------------------------------------------------------------- kernels


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed (optional)")
def test_numba_and_numpy_backends_agree_and_numba_is_independent_of_threads():
    plants = PlantBatch.from_plants(vehicles(300, spread=0.5, seed=3), extra_delay=0.123)
    kwargs = {"t_end": 10.0, "dt": 0.01, "rate_limit": 0.5, "keep": [0, 150, 299]}
    a = simulate_batch(plants, PID, backend="numpy", **kwargs)
    b = simulate_batch(plants, PID, backend="numba", threads=1, **kwargs)
    c = simulate_batch(plants, PID, backend="numba", threads=2, **kwargs)
    for name, x in a.metrics.columns().items():
        np.testing.assert_allclose(getattr(b.metrics, name), x, rtol=RTOL, atol=RTOL)
        np.testing.assert_array_equal(getattr(c.metrics, name), getattr(b.metrics, name))
    np.testing.assert_allclose(b.depth, a.depth, rtol=0, atol=RTOL)
    np.testing.assert_array_equal(c.depth, b.depth)
    np.testing.assert_array_equal(c.envelope_max, b.envelope_max)


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed (optional)")
def test_an_inline_jitable_is_inlined_into_its_compiled_caller_without_its_own_compile():
    # jitable(inline=True) relies on numba's IR inliner recognising the function: if a
    # numba release stopped doing so, the function would be compiled on its own (and run
    # as a call per lane). A compile event names every function numba compiles.
    from numba.core import event

    from auvdepth.jit import jitable

    @jitable(inline=True)
    def twice_plus(x, i, c):  # type: ignore[no-untyped-def]
        x[i] = 2.0 * x[i] + c

    def caller(x):  # type: ignore[no-untyped-def]
        for i in range(x.shape[0]):
            twice_plus(x, i, 1.0)

    compiled = []

    class Names(event.Listener):
        def on_start(self, ev):  # type: ignore[no-untyped-def]
            compiled.append(ev.data["dispatcher"].py_func.__name__)

        def on_end(self, ev):  # type: ignore[no-untyped-def]
            pass

    x = np.arange(3.0)
    with event.install_listener("numba:compile", Names()):
        numba.njit(caller)(x)
    assert x.tolist() == [1.0, 3.0, 5.0]
    assert "caller" in compiled and "twice_plus" not in compiled
    twice_plus(x, 0, 0.5)  # still a Python function
    assert x[0] == 2.5


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_variant_gives_the_same_bits_alone_and_in_any_batch(backend):
    plants = PlantBatch.from_plants(vehicles(200, seed=5))
    whole = simulate_batch(plants, PD_PAPER, t_end=10.0, dt=0.01, backend=backend)
    for idx in ([137], [3, 137, 199], list(range(130, 140))):
        part = simulate_batch(plants.take(idx), PD_PAPER, t_end=10.0, dt=0.01, backend=backend)
        for name, x in whole.metrics.columns().items():
            np.testing.assert_array_equal(getattr(part.metrics, name), x[idx])


def test_envelope_is_the_pointwise_range_of_all_trajectories():
    plants = vehicles(20, spread=0.5)
    res = simulate_batch(plants, PD_PAPER, t_end=20.0, dt=0.01, keep=range(20), backend="numpy")
    np.testing.assert_array_equal(res.envelope_min, res.depth.min(axis=0))
    np.testing.assert_array_equal(res.envelope_max, res.depth.max(axis=0))


@pytest.mark.parametrize("delay", [0.0, 0.3, 0.37])
@pytest.mark.parametrize("dt", [0.01, 0.5])  # 0.5 s: ||A dt|| ~ 22, exercises the squaring
def test_batched_discretisation_matches_the_single_one(delay, dt):
    plants = vehicles(6, spread=0.5)
    A = np.stack([p.A for p in plants])
    B = np.stack([p.B for p in plants])
    d = discretize_batch(A, B, dt, delay)
    for i in range(len(plants)):
        # one plant alone gives what it gives in the stack, to the bit (each its own
        # scaling); and scipy.linalg.expm of the augmented matrices, an independent
        # implementation of the exponential, to 1e-13 of the largest entry
        one = discretize_delayed_zoh(A[i], B[i], dt, delay)
        assert d.delay_steps[i] == one.delay_steps
        assert d.delay_fraction[i] == one.delay_fraction
        for got, want in (
            (d.phi[i], one.phi),
            (d.gamma0[i], one.gamma0),
            (d.gamma1[i], one.gamma1),
        ):
            np.testing.assert_array_equal(got, want)
        f, n = one.delay_fraction, A.shape[1]
        parts = []
        for h in ((1.0 - f) * dt, f * dt):
            m = np.zeros((n + 1, n + 1))
            m[:n, :n], m[:n, n] = A[i] * h, B[i] * h
            parts.append(scipy.linalg.expm(m))
        (late, g_late), (early, g_early) = ((e[:n, :n], e[:n, n]) for e in parts)
        for got, want in (
            (d.phi[i], late @ early),
            (d.gamma0[i], g_late),
            (d.gamma1[i], late @ g_early if f > 0.0 else 0.0 * g_late),
        ):
            scale = max(1.0, float(np.max(np.abs(want))))
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * scale)


@pytest.mark.parametrize("h", [1e-4, 0.01, 0.1, 0.5, 2.0, 10.0])  # ||M||_1 0.007 .. 690
def test_stacked_expm_matches_scipy(h):
    """zoh.expm ([13/13] Pade over a whole stack, each matrix scaled by its own 2^-s)
    against scipy.linalg.expm (the same algorithm, Higham 2005, per matrix with its own
    choice of degree): both have a backward error of about the unit roundoff, so they
    agree to a small multiple of it times the largest entry (measured: 3e-14 at 690);
    and a matrix gives the same bits alone as in the stack."""
    plants = vehicles(20, spread=0.5)
    m = np.zeros((20, 5, 5))
    for i, p in enumerate(plants):  # the augmented matrices [[A h, B h], [0, 0]]
        m[i, :4, :4], m[i, :4, 4] = p.A * h, p.B * h
    got = expm(m)
    for i in range(20):
        want = scipy.linalg.expm(m[i])
        np.testing.assert_allclose(got[i], want, rtol=0, atol=1e-13 * np.max(np.abs(want)))
        np.testing.assert_array_equal(expm(m[i]), got[i])
    np.testing.assert_array_equal(expm(np.zeros((2, 3, 3))), np.broadcast_to(np.eye(3), (2, 3, 3)))


def test_plant_batch_constructors():
    b = PlantBatch.ipdt([1.47, 1.2], [0.5, 0.25])
    assert b.kind == "ipdt" and b.order == 1 and b.output_index == 0
    v = PlantBatch.from_plants(vehicles(3), extra_delay=0.1)
    assert v.kind == "linear" and v.order == 4 and v.output_index == 3
    np.testing.assert_array_equal(v.input_delay, [0.1, 0.1, 0.1])
    assert v.take([2]).size == 1
    m = BatchMetrics.concatenate(
        [
            simulate_batch(b, PD_PAPER, t_end=5.0, dt=0.1, backend="numpy").metrics,
            simulate_batch(b.take([0]), PD_PAPER, t_end=5.0, dt=0.1, backend="numpy").metrics,
        ]
    )
    assert len(m) == 3 and m.iae[0] == m.iae[2]
    assert check_backend("auto", "numpy") in ("numba", "numpy")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"keep": [5]}, "keep indices"),
        ({"keep": [-1]}, "keep indices"),
        ({"backend": "cuda"}, "backend"),
        ({"threads": 0}, "threads"),
        ({"dt": -0.1}, "dt"),
        ({"saturation": -1.0}, "saturation"),
    ],
)
def test_bad_input_raises_input_error(kwargs, match):
    args = {"t_end": 5.0, "dt": 0.1} | kwargs
    with pytest.raises(InputError, match=match):
        simulate_batch([PAPER_IPDT], PD_PAPER, **args)


def test_bad_plant_batches():
    with pytest.raises(InputError, match="at least one"):
        simulate_batch([], PD_PAPER, t_end=1.0, dt=0.1)
    with pytest.raises(ModelError, match="one structure"):
        PlantBatch.from_plants([PAPER_IPDT, LinearModel(A14, B14, speed=4.11)])
    with pytest.raises(ModelError, match="non-finite"):
        PlantBatch(np.full((1, 1, 1), np.nan), np.ones((1, 1)), 0.0, 0)
    with pytest.raises(InputError, match="delays"):
        PlantBatch(np.zeros((1, 1, 1)), np.ones((1, 1)), -1.0, 0)
    with pytest.raises(InputError, match="gains K"):
        PlantBatch.ipdt([0.0], [0.5])
