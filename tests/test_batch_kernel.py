"""Tests of the compiled batch kernel's own pieces (auvdepth._kernel_numba).

The kernel as a whole is checked against the single-loop simulator and the numpy kernel
in test_batch.py. Here: the exact division-free progress thresholds (against the
division they replace, one ulp either side), the order keys of the envelope, the
per-lane exact ZOH (against the batched numpy one, itself checked against scipy), that a
lane's bits do not depend on which variant of the 4-state pass its batch takes (nor on
the terms a pass leaves out because the settings make them identities) nor on the SIMD
width (and that doing without FMA changes only rounding), the 4-state pass's kept series
of diverging lanes, the threads' lane ranges and envelope folding, and a run with
numba's bounds checking on (the kernel itself runs without).
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from auvdepth import _kernel_numba as kn
from auvdepth._kernel_block import envelope_fold, envelope_start
from auvdepth.batch import (
    PlantBatch,
    _split_delays,
    discretize_batch,
    simulate_batch,
)
from auvdepth.batch_discretize import _TAYLOR_DEGREE
from auvdepth.batch_threads import _RANGE_ALIGN, _lane_ranges
from auvdepth.controller import ControllerGains
from auvdepth.simulate import simulate
from test_batch import HAVE_NUMBA, PID, vehicles

needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed (optional)")


def python(name):
    """The Python source of a kernel helper (the module global may be compiled)."""
    return kn.PYTHON_FUNCTIONS.get(name, getattr(kn, name))


sizes = st.floats(1e-6, 1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(s=sizes, c=st.sampled_from([0.1, 0.9, 0.5, 1.0]))
def test_first_reaching_is_the_smallest_double_whose_quotient_reaches_c(s, c):
    e = python("first_reaching")(s, c)
    assert e / s >= c
    assert np.nextafter(e, -np.inf) / s < c


@settings(max_examples=300, deadline=None)
@given(s=sizes, band=st.sampled_from([0.02, 0.05, 0.0, 0.3]))
def test_band_edges_bound_exactly_the_samples_inside_the_settling_band(s, band):
    lo, hi = python("band_edges")(s, band)

    def inside(e):
        return not (abs(e / s - 1.0) > band)

    assert inside(lo) and inside(hi) and lo <= hi
    assert not inside(np.nextafter(lo, -np.inf))
    assert not inside(np.nextafter(hi, np.inf))


@settings(max_examples=300, deadline=None)
@given(
    a=st.floats(allow_nan=False, allow_infinity=True),
    b=st.floats(allow_nan=False, allow_infinity=True),
)
def test_order_keys_order_doubles_and_invert(a, b):
    key, back = python("_order_key"), python("_from_order_key")
    if a < b:
        assert key(a) < key(b)
    assert back(key(a)) == a and np.signbit(back(key(a))) == np.signbit(a)


@needs_numba
@pytest.mark.parametrize("delay", [0.0, 0.237, [0.0, 0.1, 0.37, 0.02] * 2])
@pytest.mark.parametrize("dt", [0.01, 0.5])  # 0.5 s: ||A dt|| ~ 22, many squarings
def test_compiled_zoh_equals_the_batched_numpy_one(delay, dt):
    plants = vehicles(8, spread=0.5)
    A = np.stack([p.A for p in plants])
    B = np.stack([p.B for p in plants])
    ref = discretize_batch(A, B, dt, delay)
    steps, frac, h_late = _split_delays(8, delay, dt)
    phi, g0, g1 = np.empty((4, 4, 8)), np.empty((4, 8)), np.empty((4, 8))
    kn.compiled_zoh(A.shape[1])(A, B, h_late, frac * dt, 0, 8, _TAYLOR_DEGREE, phi, g0, g1)
    np.testing.assert_array_equal(steps, ref.delay_steps)
    for got, want in ((phi, np.moveaxis(ref.phi, 0, 2)), (g0, ref.gamma0.T), (g1, ref.gamma1.T)):
        scale = max(1.0, float(np.max(np.abs(want))))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * scale)


@needs_numba
@pytest.mark.parametrize("n", [1, 2, 4])
def test_compiled_zoh_of_any_state_size_is_per_plant_whatever_its_simd_group(n):
    # 11 plants: a full group of 8 and a partial one; scales 0.05 .. 40 give each plant its
    # own number of squarings inside a group
    rng = np.random.default_rng(n)
    N = 11
    A = rng.standard_normal((N, n, n)) * np.geomspace(0.05, 40.0, N)[:, None, None]
    B = rng.standard_normal((N, n))
    delay = rng.choice([0.0, 0.013, 0.031], N)
    dt = 0.02
    ref = discretize_batch(A, B, dt, delay)
    _, frac, h_late = _split_delays(N, delay, dt)
    zoh = kn.compiled_zoh(n)

    def run(lo, hi):
        out = np.full((n, n, N), np.nan), np.full((n, N), np.nan), np.full((n, N), np.nan)
        zoh(A, B, h_late, frac * dt, lo, hi, _TAYLOR_DEGREE, *out)
        return out

    together = run(0, N)
    want_all = (np.moveaxis(ref.phi, 0, 2), ref.gamma0.T, ref.gamma1.T)
    for got, want in zip(together, want_all, strict=True):
        scale = max(1.0, float(np.max(np.abs(want))))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * scale)
    for i in (0, 5, 9):  # alone (another group, other neighbours): the same bits
        for got, alone in zip(together, run(i, i + 1), strict=True):
            np.testing.assert_array_equal(got[..., i], alone[..., i])


@needs_numba
def test_a_lane_gets_the_same_bits_from_every_variant_of_the_4_state_pass():
    # lanes 0..9 alone take the plain pass (no delay, gamma1 = 0); with a delayed lane in
    # the batch the general one (delay ring, per-lane held inputs); with a rate limit
    # the limited ones; threads split the blocks differently
    plants = PlantBatch.from_plants(vehicles(130, spread=0.4, seed=11))
    delay = np.zeros(130)
    delay[-1] = 0.37
    mixed = PlantBatch(plants.A, plants.B, delay, plants.output_index)
    for kwargs in ({}, {"rate_limit": 0.4}):
        base = simulate_batch(
            plants.take(range(10)), PID, t_end=8.0, dt=0.01, backend="numba", **kwargs
        )
        for batch, threads in ((mixed, 1), (mixed, 2), (plants, 2)):
            res = simulate_batch(
                batch,
                PID,
                t_end=8.0,
                dt=0.01,
                backend="numba",
                threads=threads,
                keep=range(10),
                **kwargs,
            )
            for name, x in base.metrics.columns().items():
                np.testing.assert_array_equal(getattr(res.metrics, name)[:10], x, err_msg=name)
        assert not np.array_equal(
            res.metrics.iae[:10],
            simulate_batch(
                plants.take(range(10)),
                ControllerGains(kp=0.3),
                t_end=8.0,
                dt=0.01,
                backend="numba",
            ).metrics.iae,
        )  # (the comparison can fail)


@needs_numba
@pytest.mark.parametrize("out", [0, 1, 2])
def test_the_4_state_kernel_measures_any_state(out):
    # the vehicles with their states reordered so that depth is state `out`: the same
    # loops, so the same results to rounding (the matrix-vector sums run in another order)
    plants = PlantBatch.from_plants(vehicles(13, spread=0.3, seed=8))
    order = [q for q in range(4) if q != 3]
    order.insert(out, 3)  # new state i is old state order[i]
    moved = PlantBatch(
        np.ascontiguousarray(plants.A[:, order][:, :, order]),
        np.ascontiguousarray(plants.B[:, order]),
        plants.input_delay,
        out,
    )
    kw = dict(t_end=8.0, dt=0.01, keep=range(13), backend="numba", rate_limit=0.4)
    a = simulate_batch(plants, PID, **kw)
    b = simulate_batch(moved, PID, **kw)
    np.testing.assert_allclose(b.depth, a.depth, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.stern_plane, a.stern_plane, rtol=0, atol=1e-12)
    for name, x in a.metrics.columns().items():
        np.testing.assert_allclose(getattr(b.metrics, name), x, rtol=1e-12, atol=1e-12)


@needs_numba
@pytest.mark.parametrize(
    ("gains", "kwargs"),
    [
        # PD on the measurement, no travel limit: no clip, no filter, no integral
        (ControllerGains(kp=0.2236, kd=0.3401), {"saturation": None}),
        # filtered PD on the error, rate limit without a travel limit: no +-sat, no integral
        (
            ControllerGains(kp=0.3, kd=0.4, derivative_filter_time=0.05),
            {"saturation": None, "rate_limit": 0.4, "derivative_on": "error"},
        ),
    ],
)
def test_the_4_state_pass_without_identity_terms_gives_the_bits_of_the_one_with(
    gains, kwargs, monkeypatch
):
    # the pass specialised on the settings leaves out the clip at +-inf, alpha D with
    # alpha = 0 and the integral with ki = 0; the one computing them gets the same bits
    plants = PlantBatch.from_plants(vehicles(20, spread=0.4, seed=4))
    kw = dict(t_end=8.0, dt=0.01, keep=range(0, 20, 3), backend="numba", **kwargs)
    used = []
    original = kn.compiled_kernel

    def recording(*args, **kw_):
        used.append(original(*args, **kw_))
        return used[-1]

    monkeypatch.setattr(kn, "compiled_kernel", recording)
    fast = simulate_batch(plants, gains, **kw)
    monkeypatch.setattr(
        kn, "compiled_kernel", lambda *a, **k: recording(*a, **k, specialise=False)
    )
    generic = simulate_batch(plants, gains, **kw)
    assert used[0] is not used[1]  # two passes ran (the comparison can fail)
    for name, x in fast.metrics.columns().items():
        np.testing.assert_array_equal(getattr(generic.metrics, name), x, err_msg=name)
    np.testing.assert_array_equal(generic.depth, fast.depth)
    np.testing.assert_array_equal(generic.stern_plane, fast.stern_plane)
    np.testing.assert_array_equal(generic.envelope_min, fast.envelope_min)
    np.testing.assert_array_equal(generic.envelope_max, fast.envelope_max)


@needs_numba
def test_kept_series_of_4_state_lanes_stop_where_the_single_loop_does():
    # kp = 12 rad/m destabilises 7 of these 16 vehicles within 20 s
    plants = vehicles(16, spread=0.6, seed=2)
    gains = ControllerGains(kp=12.0, kd=0.3)
    kw = dict(t_end=20.0, dt=0.01, saturation=None)
    res = simulate_batch(plants, gains, keep=range(16), backend="numba", threads=2, **kw)
    assert 0 < int(np.sum(res.metrics.diverged)) < 16
    for i, plant in enumerate(plants):
        single = simulate(plant, gains, **kw)
        assert bool(res.metrics.diverged[i]) == single.diverged
        n = single.depth.size  # simulate's series stop at the last sample inside
        assert np.all(np.isnan(res.depth[i, n:])) and np.all(np.isnan(res.stern_plane[i, n:]))
        scale = max(1.0, float(np.max(np.abs(single.depth))))
        np.testing.assert_allclose(res.depth[i, :n], single.depth, rtol=0, atol=1e-12 * scale)
        a_scale = max(1e-3, float(np.max(np.abs(single.stern_plane))))
        np.testing.assert_allclose(
            res.stern_plane[i, :n], single.stern_plane, rtol=0, atol=1e-12 * a_scale
        )


@settings(max_examples=200, deadline=None)
@given(n=st.integers(1, 5000), parts=st.integers(1, 8))
def test_lane_ranges_cover_the_batch_in_shrinking_aligned_ranges(n, parts):
    ranges = _lane_ranges(n, parts)
    assert ranges[0][0] == 0 and ranges[-1][1] == n
    assert all(a[1] == b[0] for a, b in itertools.pairwise(ranges))  # contiguous, in order
    assert all(lo % _RANGE_ALIGN == 0 and hi > lo for lo, hi in ranges)
    sizes = [hi - lo for lo, hi in ranges]
    assert sizes == sorted(sizes, reverse=True)
    if parts == 1:
        assert ranges == [(0, n)]
    else:  # the last ranges are single groups: threads end about a group apart
        assert sizes[-1] <= _RANGE_ALIGN


@needs_numba
def test_lane_ranges_start_on_whole_simd_groups():
    from auvdepth._simd import W

    assert W == _RANGE_ALIGN == kn.envelope_width(4) and kn.envelope_width(3) == 1


def test_envelope_fold_is_the_min_and_max_over_lane_positions():
    rng = np.random.default_rng(3)
    lo_env, hi_env = rng.normal(size=(2, 50 * 8))
    lo, hi = np.empty(50), np.empty(50)
    envelope_fold(lo_env, hi_env, 8, lo, hi)
    np.testing.assert_array_equal(lo, lo_env.reshape(50, 8).min(axis=1))
    np.testing.assert_array_equal(hi, hi_env.reshape(50, 8).max(axis=1))
    envelope_start(lo_env, hi_env)
    assert np.all(lo_env == np.inf) and np.all(hi_env == -np.inf)


@needs_numba
def test_envelope_of_negative_depths_and_diverged_lanes_is_the_pointwise_range():
    plants = PlantBatch.from_plants(vehicles(70, spread=0.6, seed=2))
    res = simulate_batch(
        plants,
        ControllerGains(kp=8.0, kd=0.1),
        t_end=20.0,
        dt=0.01,
        reference=-2.0,
        saturation=None,
        keep=range(70),
        backend="numba",
    )
    assert res.metrics.diverged.any() and not res.metrics.diverged.all()
    with np.errstate(invalid="ignore"):
        np.testing.assert_array_equal(res.envelope_min, np.nanmin(res.depth, axis=0))
        np.testing.assert_array_equal(res.envelope_max, np.nanmax(res.depth, axis=0))
    assert np.nanmin(res.envelope_min) < 0.0


@needs_numba
def test_kernels_run_clean_with_numba_bounds_checking(tmp_path):
    # the kernels run with boundscheck=False: an index error would corrupt memory
    # silently, so run every kernel variant once with NUMBA_BOUNDSCHECK=1, no cache
    code = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {os.path.dirname(__file__)!r})
        import numpy as np
        from auvdepth.batch import PlantBatch, simulate_batch
        from auvdepth.ipdt import IPDTModel
        from test_batch import PID, vehicles
        p = PlantBatch.from_plants(vehicles(70, spread=0.5, seed=3))
        d = PlantBatch(p.A, p.B, np.r_[np.zeros(35), np.full(35, 0.123)], p.output_index)
        kw = dict(t_end=3.0, dt=0.01, keep=[0, 69], backend="numba", threads=2)
        simulate_batch(p, PID, **kw)
        simulate_batch(d, PID, rate_limit=0.5, **kw)
        simulate_batch([IPDTModel(1.47, 0.5), IPDTModel(0.8, 0.33)] * 35, PID, **kw)
        print("done")
        """
    )
    env = os.environ | {"NUMBA_BOUNDSCHECK": "1", "AUVDEPTH_NUMBA_CACHE": "0"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip() == "done"
    assert "remark:" not in out.stderr  # the forced-vector-width remarks are filtered


_VARIANT_RUN = """
import sys
sys.path.insert(0, {tests!r})
import numpy as np
from auvdepth import _kernel_numba as kn
mode = {mode!r}
if mode == "width0":  # LLVM's own vector width (what hosts without AVX-512 get)
    kn._forced_vector_width = lambda: 0
elif mode == "nofma":  # a CPU without FMA: multiply, then add
    host = kn._host_feature
    kn._host_feature = lambda name: False if name == "fma" else host(name)
from auvdepth.batch import PlantBatch, simulate_batch
from test_batch import PID, vehicles
p = PlantBatch.from_plants(vehicles(70, spread=0.5, seed=4))
res = simulate_batch(p, PID, t_end=6.0, dt=0.01, keep=[0, 69], backend="numba", threads=2)
np.save({out!r}, np.concatenate([res.metrics.iae, res.metrics.rise_time, res.depth.ravel()]))
"""


@needs_numba
def test_results_do_not_depend_on_the_vector_width_and_fma_only_rounds(tmp_path):
    got = {}
    for mode in ("default", "width0", "nofma"):
        out = tmp_path / f"{mode}.npy"
        code = _VARIANT_RUN.format(tests=os.path.dirname(__file__), mode=mode, out=str(out))
        env = os.environ | {"AUVDEPTH_NUMBA_CACHE": "0"}
        run = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600
        )
        assert run.returncode == 0, run.stderr[-3000:]
        got[mode] = np.load(out)
    # the same IEEE operations per lane whatever the vector width: the same bits
    np.testing.assert_array_equal(got["width0"], got["default"])
    # separate multiply and add round twice: equal to rounding, not bit for bit
    np.testing.assert_allclose(got["nofma"], got["default"], rtol=1e-12, atol=1e-12)
    assert not np.array_equal(got["nofma"], got["default"], equal_nan=True)


_CACHED_RUN = """
import sys
sys.path.insert(0, {tests!r})
import numpy as np
from auvdepth.batch import PlantBatch, simulate_batch
from auvdepth.ipdt import IPDTModel
from test_batch import PID, vehicles
p = PlantBatch.from_plants(vehicles(20, spread=0.3, seed=5))
d = PlantBatch(p.A, p.B, np.full(20, 0.234), p.output_index)
i = [IPDTModel(1.47, 0.5), IPDTModel(0.8, 0.33)] * 5
kw = dict(t_end=5.0, dt=0.01, keep=[0, 9])
for batch in {order}:  # p, d: two variants of the 4-state kernel; i: 1-state ZOH, kernel
    res = simulate_batch(batch, PID, backend="numba", **kw)
    ref = simulate_batch(batch, PID, backend="numpy", **kw)
    np.testing.assert_allclose(res.depth, ref.depth, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.metrics.iae, ref.metrics.iae, rtol=1e-12)
print("ok")
"""


@needs_numba
def test_cached_kernel_variants_compiled_in_different_processes_stay_apart(tmp_path):
    # numba keys a cached closure on its variables only, not on the globals it calls (a
    # kernel that did not read its variant loaded another variant's code), and names its
    # symbol after the closure's name and a per-process counter: variants compiled and
    # cached in separate processes, then loaded together, must each run their own code
    env = os.environ | {"AUVDEPTH_NUMBA_CACHE": "1", "NUMBA_CACHE_DIR": str(tmp_path)}
    for order in ("(p,)", "(d,)", "(i,)", "(p, d, i)", "(i, d, p)"):
        code = _CACHED_RUN.format(tests=os.path.dirname(__file__), order=order)
        run = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600
        )
        assert run.returncode == 0, (order, run.stderr[-3000:])
        assert run.stdout.strip() == "ok"
    assert list(tmp_path.rglob("*kernel4*.nbc"))  # the cache was used


_ZOH_ORDER_RUN = """
import numpy as np
from auvdepth import _kernel_numba as kn
from auvdepth.batch_discretize import _TAYLOR_DEGREE, discretize_batch
rng = np.random.default_rng(3)
for n, readonly in ((1, False), (4, False), (1, True), (4, True)):
    N = 9
    A = rng.standard_normal((N, n, n))
    B = rng.standard_normal((N, n))
    A.setflags(write=not readonly)  # (PlantBatch's arrays are read-only)
    out = np.empty((n, n, N)), np.empty((n, N)), np.empty((n, N))
    kn.compiled_zoh(n)(A, B, np.full(N, 0.1), np.zeros(N), 0, N, _TAYLOR_DEGREE, *out)
    want = np.moveaxis(discretize_batch(A, B, 0.1).phi, 0, 2)
    np.testing.assert_allclose(out[0], want, rtol=0, atol=1e-13)
print("ok")
"""


@needs_numba
def test_compiled_zoh_of_each_state_size_keeps_its_code_for_new_argument_types():
    # the ZOH of n states calls the exponential bound for n while it compiles: compiling
    # it again later (read-only input arrays) once bound the 4-state one to the 1-state
    # ZOH, which then wrote out of bounds; now each is compiled once, for one signature
    env = os.environ | {"AUVDEPTH_NUMBA_CACHE": "0"}
    run = subprocess.run(
        [sys.executable, "-c", _ZOH_ORDER_RUN],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout.strip() == "ok"


def test_a_changed_kernel_source_clears_only_the_kernels_cache_entries(tmp_path):
    # numba checks a cached function against its own file only; the kernels also bake in
    # constants of other modules, so a digest of all their sources guards the entries
    ours = [tmp_path / "_kernel4.kernel4-1.py311.nbi", tmp_path / "_kernel4.kernel4-1.py311.1.nbc"]
    other = tmp_path / "_nonlinear_numba._rhs-1.py311.nbi"
    for f in [*ours, other]:
        f.write_bytes(b"x")
    assert kn.clear_stale_cache(tmp_path, "digest-1")  # no stamp yet: cleared
    assert not any(f.exists() for f in ours) and other.exists()
    ours[0].write_bytes(b"x")
    assert not kn.clear_stale_cache(tmp_path, "digest-1")  # same sources: kept
    assert ours[0].exists()
    assert kn.clear_stale_cache(tmp_path, "digest-2") and not ours[0].exists()
    digest = kn._kernel_sources_digest()
    assert len(digest) == 64 and digest == kn._kernel_sources_digest()
