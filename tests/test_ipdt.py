"""IPDT identification (eq. 18, Fig. 2) on plants with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from auvdepth.errors import InputError, ModelError
from auvdepth.models.ipdt import (
    IDENTIFICATION_METHODS,
    PAPER_IPDT,
    IPDTModel,
    evaluate_fit,
    identify,
)
from auvdepth.models.paper import printed_linear_model
from auvdepth.models.transfer import TransferFunctionModel, depth_transfer_function, step_response


@settings(max_examples=25, deadline=None)
@given(K=st.floats(0.05, 20.0), d=st.floats(0.01, 5.0))
@pytest.mark.parametrize("method", ["ramp-asymptote", "least-squares", "frequency"])
def test_exact_ipdt_recovered(method, K, d):
    plant = TransferFunctionModel([K], [1.0, 0.0], input_delay=d)
    fit = identify(plant, method, window=10 * d + 1, samples=401)
    # the model is in the class: every method is exact up to its solver tolerance
    assert fit.gain == pytest.approx(K, rel=1e-7)
    assert fit.dead_time == pytest.approx(d, rel=1e-7, abs=1e-9)
    assert fit.fit_rmse <= 1e-6 * K * (10 * d + 1)


@pytest.mark.parametrize(("K", "d", "tau"), [(1.0, 0.0, 1.0), (2.5, 0.4, 0.3), (0.8, 1.0, 2.0)])
def test_ramp_asymptote_with_lag(K, d, tau):
    """(K/s) e^{-ds}/(tau s + 1) has the ramp asymptote K (t - d - tau)."""
    plant = TransferFunctionModel([K], [tau, 1.0, 0.0], input_delay=d)
    fit = identify(plant, "ramp-asymptote")
    assert fit.gain == pytest.approx(K, rel=1e-12)
    assert fit.dead_time == pytest.approx(d + tau, rel=1e-12)
    # independent: the step response approaches the asymptote at long times
    t = np.array([d + 40 * tau])
    assert step_response(plant, t)[0] == pytest.approx(K * (t[0] - d - tau), abs=1e-12)


def test_paper_model_fits(paper_vehicle):
    tf = depth_transfer_function(printed_linear_model(paper_vehicle))
    fits = {m: identify(tf, m, window=20.0) for m in IDENTIFICATION_METHODS}
    # ramp asymptote: K = N(0)/D'(0) = 0.7816, d = d1/d0 - n1/n0 (closed form, printed A)
    num, den = tf.num, tf.den[:-1]
    assert fits["ramp-asymptote"].gain == pytest.approx(num[-1] / den[-1], rel=1e-12)
    assert fits["ramp-asymptote"].dead_time == pytest.approx(
        den[-2] / den[-1] - num[-2] / num[-1], rel=1e-12
    )
    assert fits["ramp-asymptote"].dead_time == pytest.approx(0.765, abs=5e-4)
    # least squares beats the others on its own criterion and window
    ls = fits["least-squares"]
    for m, f in fits.items():
        assert ls.fit_rmse <= f.fit_rmse + 1e-12, m
    # the paper's K = 1.47 over-predicts the depth by about 1.9x at the end of the window
    paper = fits["paper"]
    assert paper.model == PAPER_IPDT
    assert paper.end_ratio == pytest.approx(1.47 / 0.7816 * (20 - 0.5) / (20 - 0.765), rel=1e-3)
    assert 1.85 < paper.end_ratio < 1.95
    # frequency fit: same phase crossover as the plant
    fr = fits["frequency"]
    w180 = (math.pi / 2) / fr.dead_time
    assert np.angle(tf.frequency_response(w180)) == pytest.approx(-math.pi, abs=1e-8) or (
        np.angle(tf.frequency_response(w180)) == pytest.approx(math.pi, abs=1e-8)
    )
    assert abs(tf.frequency_response(w180)) == pytest.approx(fr.gain / w180, rel=1e-8)


def test_evaluate_fit_zero_for_exact():
    m = IPDTModel(1.2, 0.4)
    fit = evaluate_fit(m, TransferFunctionModel([1.2], [1.0, 0.0], input_delay=0.4), window=5)
    assert fit.fit_rmse == pytest.approx(0.0, abs=1e-12)
    assert fit.end_ratio == pytest.approx(1.0)


def test_bad_inputs():
    plant = TransferFunctionModel([1.0], [1.0, 1.0, 0.0])
    with pytest.raises(InputError, match="choose one of"):
        identify(plant, "magic")
    with pytest.raises(InputError, match="not longer than the apparent dead time"):
        identify(plant, "least-squares", window=0.5)
    with pytest.raises(InputError, match="samples"):
        identify(plant, "least-squares", samples=5)
    with pytest.raises(InputError, match="window"):
        identify(plant, "least-squares", window=-1.0)
    with pytest.raises(ModelError, match="not an integrating process"):
        identify(TransferFunctionModel([1.0], [1.0, 1.0]), "ramp-asymptote")
    with pytest.raises(ModelError, match="right half"):
        identify(TransferFunctionModel([1.0], [1.0, -1.0, 0.0]), "ramp-asymptote")
    with pytest.raises(InputError, match="K > 0"):
        IPDTModel(0.0, 0.5)
    with pytest.raises(InputError, match="non-causal"):
        IPDTModel(1.0, -0.5)
    with pytest.raises(InputError, match="finite"):
        IPDTModel(float("inf"), 0.5)
