"""Depth transfer function, integrator split, step response (eqs. 15-17)."""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy import signal

from auvdepth.errors import ModelError
from auvdepth.models.linear import build_linear_model
from auvdepth.models.paper import printed_linear_model
from auvdepth.models.transfer import (
    TransferFunctionModel,
    depth_transfer_function,
    split_integrator,
    step_response,
)


@pytest.mark.parametrize("conv", ["paper", "fossen", "nondimensional"])
def test_depth_tf_matches_python_control(paper_vehicle, conv):
    model = build_linear_model(paper_vehicle, conv)
    tf = depth_transfer_function(model)
    ref = control.ss2tf(model.A, model.B.reshape(-1, 1), [[0, 0, 0, 1]], [[0]])
    num = np.trim_zeros(np.where(np.abs(ref.num[0][0]) < 1e-9, 0, ref.num[0][0]), "f")
    den = ref.den[0][0]
    np.testing.assert_allclose(tf.num, num / den[0], rtol=1e-9)
    np.testing.assert_allclose(tf.den, den / den[0], rtol=1e-9, atol=1e-12)
    # frequency responses agree with the state-space one
    w = np.logspace(-2, 2, 50)
    s = 1j * w
    g_ss = np.array([np.linalg.solve(si * np.eye(4) - model.A, model.B)[3] for si in s])
    np.testing.assert_allclose(tf.frequency_response(w), g_ss, rtol=1e-9)


def test_eq15_from_printed_eq14(paper_vehicle):
    """Recomputed from the printed A, B: the numbers the errata table shows."""
    tf = depth_transfer_function(printed_linear_model(paper_vehicle))
    # correct values (4 decimals): 0.4147, 25.4191, 22.5863 / 1, 3.7838, 54.6243, 28.8957, 0
    np.testing.assert_allclose(tf.num, [0.4147, 25.4191, 22.5863], atol=5e-5)
    np.testing.assert_allclose(tf.den, [1, 3.7838, 54.6243, 28.8957, 0], atol=5e-5)
    # s^2 coefficient = c^T A B = B[0] - u0 B[2] (closed form)
    assert tf.num[0] == pytest.approx(0.4147, abs=1e-12)


def test_integrator_split(paper_vehicle):
    tf = depth_transfer_function(printed_linear_model(paper_vehicle))
    split = split_integrator(tf)
    assert split.integrator_gain == pytest.approx(0.7816, abs=5e-5)
    # independent: lim_{w->0} j w P(j w) = K_v
    w = 1e-7
    assert (1j * w * tf.frequency_response(w)).real == pytest.approx(
        split.integrator_gain, rel=1e-6
    )
    assert np.polyval(split.rest.num, 0) / np.polyval(split.rest.den, 0) == pytest.approx(1.0)


def test_no_integrator_refused():
    with pytest.raises(ModelError, match="no pole at the origin"):
        split_integrator(TransferFunctionModel([1.0], [1.0, 1.0]))
    with pytest.raises(ModelError, match="multiple pole"):
        split_integrator(TransferFunctionModel([1.0], [1.0, 0.0, 0.0]))


def test_step_response_against_scipy_and_closed_form():
    tf = TransferFunctionModel([0.5, 2.0], [1.0, 3.0, 2.0, 0.0])
    t = np.linspace(0, 10, 501)
    _, y_ref = signal.step((tf.num, tf.den), T=t)
    np.testing.assert_allclose(step_response(tf, t), y_ref, atol=1e-9)
    # closed form for K e^{-ds}/(s (tau s + 1)), with the delay
    K, d, tau = 2.0, 0.3, 0.7
    tfd = TransferFunctionModel([K], [tau, 1.0, 0.0], input_delay=d)
    tt = np.maximum(t - d, 0)
    exact = K * (tt - tau * (1 - np.exp(-tt / tau)))
    np.testing.assert_allclose(step_response(tfd, t), exact, atol=1e-12)


def test_improper_refused():
    with pytest.raises(ModelError, match="improper"):
        TransferFunctionModel([1.0, 0.0, 0.0], [1.0, 1.0])
