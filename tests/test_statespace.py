"""The linear depth-plane model and its conventions (Kadam & Tiwari eqs. 5-14)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvdepth.errors import InputError, ModelError
from auvdepth.models.linear import build_linear_model
from auvdepth.models.vehicle import CONVENTIONS, Coefficient, Vehicle

# eq. (14) as printed
A_PRINTED = np.array(
    [
        [-0.6529, -2.4522, 0.0855, 0.0],
        [3.2219, -3.1309, -44.6794, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [1.0, 0.0, -4.11, 0.0],
    ]
)
B_PRINTED = np.array([0.4147, -3.6757, 0.0, 0.0])


def test_paper_convention_reproduces_eq14(paper_vehicle):
    model = build_linear_model(paper_vehicle, "paper")
    diff = np.abs(model.A - A_PRINTED)
    # Every entry but A[0,1] agrees to half a unit of the printed 4th decimal.
    mask = np.ones_like(diff, dtype=bool)
    mask[0, 1] = False
    assert np.all(diff[mask] <= 5e-5)
    # A[0,1]: recomputed -2.45253 vs printed -2.4522, 3.3e-4 apart (1.3e-4 relative):
    # beyond the printed rounding, within the 3e-4 relative the paper's rounded
    # intermediates allow.
    assert model.A[0, 1] == pytest.approx(-2.4525287, abs=1e-7)
    assert diff[0, 1] <= 3e-4 * abs(A_PRINTED[0, 1])
    np.testing.assert_allclose(model.B, B_PRINTED, atol=5e-5)
    assert model.A.flags.writeable is False


def _dsrv_m_xdot(x: np.ndarray, delta: float) -> np.ndarray:
    """Direct transcription of MSS DSRV.m (Fossen), state [w, q, x, z, theta]."""
    U0, W0 = 4.11, 0.0
    w, q, theta = x[0], x[1], x[4]
    U = math.sqrt(U0**2 + (W0 + w) ** 2)
    Iy, m = 0.001925, 0.036391
    Mqdot, Zqdot, Mwdot, Zwdot = -0.001573, -0.000130, -0.000146, -0.031545
    Mq, Zq, Mw, Zw = -0.01131, -0.017455, 0.011175, -0.043938
    Mtheta = -0.156276 / U**2
    Mdelta, Zdelta = -0.012797, 0.027695
    m11, m12, m22, m21 = m - Zwdot, -Zqdot, Iy - Mqdot, -Mwdot
    detM = m11 * m22 - m12 * m21
    Z = Zq * q + Zw * w + Zdelta * delta
    M = Mq * q + Mw * w + Mtheta * theta + Mdelta * delta
    return np.array(
        [
            (m22 * Z - m12 * M) / detM,
            (-m21 * Z + m11 * M) / detM,
            math.cos(theta) * U0 + math.sin(theta) * w,
            -math.sin(theta) * U0 + math.cos(theta) * w,
            q,
        ]
    )


def test_fossen_convention_is_dsrv_m_linearised(paper_vehicle):
    model = build_linear_model(paper_vehicle, "fossen")
    # central differences of DSRV.m at trim, reordered to [w, q, theta, z]
    order = [0, 1, 4, 3]
    h = 1e-6
    J = np.zeros((4, 4))
    for k, j in enumerate(order):
        e = np.zeros(5)
        e[j] = h
        J[:, k] = ((_dsrv_m_xdot(e, 0.0) - _dsrv_m_xdot(-e, 0.0)) / (2 * h))[order]
    b = ((_dsrv_m_xdot(np.zeros(5), h) - _dsrv_m_xdot(np.zeros(5), -h)) / (2 * h))[order]
    # central-difference error O(h^2 * f''') ~ 1e-12; rounding ~ eps/h ~ 1e-10
    np.testing.assert_allclose(model.A, J, atol=1e-8)
    np.testing.assert_allclose(model.B, b, atol=1e-8)


def test_nondimensional_equals_dimensional_route(paper_vehicle):
    """Dimensionalise each coefficient with 1/2 rho L^k U^j, then use the SI equations."""
    rho, L, U = 1025.0, paper_vehicle.length, paper_vehicle.speed
    q = 0.5 * rho
    v = paper_vehicle.value
    m = v("m") * q * L**3
    Iy = v("I_y") * q * L**5
    Zwd, Zqd = v("Z_wdot") * q * L**3, v("Z_qdot") * q * L**4
    Mwd, Mqd = v("M_wdot") * q * L**4, v("M_qdot") * q * L**5
    Zw, Zq = v("Z_w") * q * L**2 * U, v("Z_q") * q * L**3 * U
    Mw, Mq = v("M_w") * q * L**3 * U, v("M_q") * q * L**4 * U
    Zd, Md = v("Z_delta_s") * q * L**2 * U**2, v("M_delta_s") * q * L**3 * U**2
    Mth = v("M_theta") * q * L**3 * U**2
    M = np.array([[m - Zwd, -Zqd], [-Mwd, Iy - Mqd]])
    N = np.array([[Zw, Zq + m * U, 0.0, Zd], [Mw, Mq, Mth, Md]])
    top = np.linalg.solve(M, N)
    model = build_linear_model(paper_vehicle, "nondimensional")
    np.testing.assert_allclose(model.A[:2, :3], top[:, :3], rtol=1e-12)
    np.testing.assert_allclose(model.B[:2], top[:, 3], rtol=1e-12)
    # hydrostatics independent of speed in the consistent model
    fast = build_linear_model(paper_vehicle, "nondimensional", speed=2 * U)
    assert fast.A[1, 2] == pytest.approx(model.A[1, 2], rel=1e-12)
    # SI file through the 'dimensional' convention gives the same model
    si = Vehicle(
        name="dsrv-si",
        title="",
        length=L,
        speed=U,
        stern_plane_limit=math.radians(30),
        normalisation="si",
        coefficients={
            k: Coefficient(val)
            for k, val in dict(
                m=m,
                I_y=Iy,
                Z_wdot=Zwd,
                Z_qdot=Zqd,
                M_wdot=Mwd,
                M_qdot=Mqd,
                Z_w=Zw,
                Z_q=Zq,
                M_w=Mw,
                M_q=Mq,
                Z_delta_s=Zd,
                M_delta_s=Md,
                M_theta=Mth,
            ).items()
        },
    )
    dim = build_linear_model(si, "dimensional")
    np.testing.assert_allclose(dim.A, model.A, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(dim.B, model.B, rtol=1e-12)
    with pytest.raises(ModelError, match="dimensional"):
        build_linear_model(si, "paper")
    with pytest.raises(ModelError, match="SI coefficients"):
        build_linear_model(paper_vehicle, "dimensional")


def test_conventions_give_different_vehicles(paper_vehicle):
    """Document how the conventions differ (values recomputed, see README table)."""
    kin = {}
    for conv in ("paper", "fossen", "nondimensional"):
        model = build_linear_model(paper_vehicle, conv)
        assert model.convention == conv
        # structure common to all: theta' = q, z' = w - u0 theta
        assert model.A[2].tolist() == [0.0, 1.0, 0.0, 0.0]
        assert model.A[3].tolist() == [1.0, 0.0, -4.11, 0.0]
        kin[conv] = model.A[1, 2]
    # the pitch stiffness differs by u0^2 between paper and fossen (M_theta not divided)
    assert kin["paper"] / kin["fossen"] == pytest.approx(4.11**2, rel=1e-12)


def test_default_convention_and_speed(paper_vehicle):
    assert build_linear_model(paper_vehicle).convention == "paper"
    slow = build_linear_model(paper_vehicle, "paper", speed=2.0)
    assert slow.speed == 2.0 and slow.A[3, 2] == -2.0


@pytest.mark.parametrize("speed", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_speed(paper_vehicle, speed):
    with pytest.raises(InputError, match="speed"):
        build_linear_model(paper_vehicle, "paper", speed=speed)


def test_unknown_convention_lists_names(paper_vehicle):
    with pytest.raises(InputError) as info:
        build_linear_model(paper_vehicle, "wrong")
    for name in CONVENTIONS:
        assert name in str(info.value)
