"""The explicit SIMD layer of the compiled kernels (auvdepth._simd) against numpy, lane by
lane: the same IEEE results, the NaN conventions of the scalar code, one rounding for the
fused multiply-add, the envelope update and the bounds check under NUMBA_BOUNDSCHECK."""

from __future__ import annotations

import numpy as np
import pytest

numba = pytest.importorskip("numba", reason="numba not installed (optional)")
simd = pytest.importorskip("auvdepth._simd")
W = simd.W

SPECIAL = np.array([0.0, -0.0, 1.5, -2.25, np.inf, -np.inf, np.nan, 5e-324])


def lanes(rng, n=W):
    x = rng.standard_normal(n) * 10.0 ** rng.integers(-3, 4, n)
    x[rng.integers(0, n, 3)] = rng.choice(SPECIAL, 3)
    return x


@numba.njit
def _arith(a, b, c, out):
    x = simd.vload(a, 0)
    y = simd.vload(b, 0)
    z = simd.vload(c, 0)
    simd.vstore(out, 0 * W, simd.vadd(x, y))
    simd.vstore(out, 1 * W, simd.vsub(x, y))
    simd.vstore(out, 2 * W, simd.vmul(x, y))
    simd.vstore(out, 3 * W, simd.vabs(x))
    simd.vstore(out, 4 * W, simd.vneg(x))
    simd.vstore(out, 5 * W, simd.vsub(2.5, x))  # a scalar broadcast
    simd.vstore(out, 6 * W, simd.vsplat(-1.25))
    simd.vstore(out, 7 * W, simd.vsel(simd.vlt(x, y), x, z))
    simd.vstore(out, 8 * W, simd.vsel(simd.vgt(x, y), 1.0, 0.0))
    simd.vstore(out, 9 * W, simd.vsel(simd.vge(x, y), 1.0, 0.0))
    simd.vstore(out, 10 * W, simd.vsel(simd.veq(x, y), 1.0, 0.0))
    simd.vstore(out, 11 * W, simd.vsel(simd.vne(x, y), 1.0, 0.0))
    simd.vstore(out, 12 * W, simd.vsel(simd.vnlt(x, y), 1.0, 0.0))
    m = simd.mand(simd.vgt(x, 0.0), simd.mor(simd.vlt(y, 0.0), simd.veq(z, z)))
    simd.vstore(out, 13 * W, simd.vsel(m, 1.0, 0.0))
    return simd.many(simd.vgt(x, 1e300)), simd.many(simd.vne(x, x))


@pytest.mark.parametrize("seed", range(5))
def test_lane_operations_equal_numpys_with_the_scalar_nan_conventions(seed):
    rng = np.random.default_rng(seed)
    a, b, c = lanes(rng), lanes(rng), lanes(rng)
    out = np.empty(14 * W)
    big, any_nan = _arith(a, b, c, out)
    r = out.reshape(14, W)
    with np.errstate(all="ignore"):
        want = [
            a + b,
            a - b,
            a * b,
            np.abs(a),
            -a,
            2.5 - a,
            np.full(W, -1.25),
            np.where(a < b, a, c),
            a > b,
            a >= b,
            a == b,
            a != b,  # true with a NaN, as Python's !=
            ~(a < b),  # not (a < b): true with a NaN
            (a > 0.0) & ((b < 0.0) | (c == c)),
        ]
    for row, w in zip(r, want, strict=True):
        np.testing.assert_array_equal(row, np.asarray(w, dtype=float))
        assert np.array_equal(np.signbit(row), np.signbit(np.asarray(w, dtype=float)))
    assert big == bool(np.any(a > 1e300)) and any_nan == bool(np.any(a != a))


def test_fused_multiply_add_rounds_once_and_the_unfused_one_twice():
    fused, unfused = simd.make_fma(True), simd.make_fma(False)

    @numba.njit
    def both(a, b, c, out):
        x, y, z = simd.vload(a, 0), simd.vload(b, 0), simd.vload(c, 0)
        simd.vstore(out, 0, fused(x, y, z))
        simd.vstore(out, W, unfused(x, y, z))
        simd.vstore(out, 2 * W, fused(3.0, y, 0.5))  # scalars broadcast

    # (1 + 2^-30)^2 - 1 - 2^-29: 2^-60 exactly with one rounding, 0 with two
    e = 2.0**-30
    a = np.full(W, 1.0 + e)
    c = np.full(W, -(1.0 + 2 * e))
    out = np.empty(3 * W)
    both(a, a, c, out)
    np.testing.assert_array_equal(out[:W], 2.0**-60)
    np.testing.assert_array_equal(out[W : 2 * W], a * a + c)
    assert np.all(out[W : 2 * W] == 0.0)
    np.testing.assert_array_equal(out[2 * W :], 3.0 * a + 0.5)


@numba.njit
def _envelope(lo, hi, idx, v, live):
    simd.envelope_update(lo, hi, idx, simd.vload(v, 0), simd.vne(simd.vload(live, 0), 0.0))


def test_envelope_update_keeps_the_extremes_of_live_lanes_and_ignores_nan():
    rng = np.random.default_rng(7)
    lo = np.full(3 * W, np.inf)
    hi = np.full(3 * W, -np.inf)
    want_lo, want_hi = lo.copy(), hi.copy()
    for _ in range(20):
        v = lanes(rng)
        live = (rng.random(W) < 0.7).astype(float)
        _envelope(lo, hi, W, v, live)
        take = (live != 0.0) & ~np.isnan(v)
        win = want_lo[W : 2 * W]
        want_lo[W : 2 * W] = np.where(take & (v < win), v, win)
        win = want_hi[W : 2 * W]
        want_hi[W : 2 * W] = np.where(take & (v > win), v, win)
    np.testing.assert_array_equal(lo, want_lo)
    np.testing.assert_array_equal(hi, want_hi)
    assert np.isinf(lo[:W]).all() and np.isinf(lo[2 * W :]).all()  # only idx .. idx + W


def test_out_of_bounds_vector_access_raises_under_numba_bounds_checking(monkeypatch):
    monkeypatch.setattr(numba.config, "BOUNDSCHECK", 1)  # read when a function compiles

    @numba.njit
    def touch(a, i):
        simd.vstore(a, i, simd.vadd(simd.vload(a, i), 1.0))

    a = np.zeros(W + 2)
    touch(a, 2)
    np.testing.assert_array_equal(a, np.r_[0.0, 0.0, np.ones(W)])
    for i in (3, -1):
        with pytest.raises(IndexError, match="out of bounds"):
            touch(a, i)
