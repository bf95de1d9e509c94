"""Tests of auvdepth.analysis.frequency: exact-delay loop response, margins and stability verdict.

Reference values come from (a) closed forms derived in the test itself for IPDT loops,
(b) python-control on a high-order Padé approximation of the delay, (c) a fine-step
time simulation of the delayed closed loop written here (method of steps, trapezoidal).
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from functools import reduce
from pathlib import Path

import control as ct
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from auvdepth import ControllerGains, IPDTModel, TransferFunctionModel
from auvdepth.analysis import frequency
from auvdepth.analysis.frequency import (
    Margins,
    batch_stability_margins,
    closed_loop_stable,
    loop_frequency_response,
    margin_warnings,
    stability_margins,
)
from auvdepth.analysis.rational import rational_loop
from auvdepth.errors import InputError, ModelError
from auvdepth.models.interop import from_control

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

PAPER = IPDTModel(gain=1.47, dead_time=0.5)
#: Kadam & Tiwari eq. (15) as printed, depth [m] / stern plane [rad]
EQ15 = TransferFunctionModel([1.4147, 25.4301, 22.5863], [1.0, 3.7838, 54.634, 28.8957, 0.0])
EQ15_DELAYED = TransferFunctionModel(EQ15.num, EQ15.den, input_delay=0.3)

SETTINGS = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.filter_too_much]
)


# ------------------------------------------------------------------------ references


def closed_form_ipdt_pd(K, d, kp, kd):
    """Independent closed forms for Kp + Kd s on K e^{-ds}/s (Kp > 0, 0 <= K Kd < 1).

    Phase of L: -pi/2 + atan(Kd w/Kp) - w d; |L| = K sqrt(Kp^2 + Kd^2 w^2)/w.
    """
    if kd == 0.0:
        wpc = math.pi / (2 * d)
    else:
        wpc = brentq(
            lambda w: math.atan(kd * w / kp) - w * d + math.pi / 2,
            math.pi / (2 * d),
            math.pi / d,
            xtol=1e-15,
            rtol=8.9e-16,
        )
    gm = wpc / (K * math.hypot(kp, kd * wpc))
    wgc = K * kp / math.sqrt(1 - (K * kd) ** 2)
    pm = math.pi / 2 + math.atan(kd * wgc / kp) - wgc * d
    return {"gm": gm, "wpc": wpc, "wgc": wgc, "pm": pm, "dm": pm / wgc}


def pade_loop(controller, plant, order=10):
    """python-control loop C P with the delay replaced by a Padé approximation."""
    cn, cd = controller.transfer_function_coefficients()
    if isinstance(plant, IPDTModel):
        pn, pd, d = [plant.gain], [1.0, 0.0], plant.dead_time
    else:
        pn, pd, d = plant.num, plant.den, plant.input_delay
    loop = ct.tf(cn, cd) * ct.tf(pn, pd)
    return loop * ct.tf(*ct.pade(d, order)) if d > 0 else loop


def simulate_ipdt(K, d, kp, ki, kd, t_end, steps_per_delay=20):
    """Unit set-point step of PID on K e^{-ds}/s (derivative on the measurement).

    y' = K u(t - d), z' = e = 1 - y, u = kp e + ki z - kd y' = kp e + ki z - kd K u(t - d):
    method of steps with h = d/N, trapezoidal integration; the neutral difference part
    u(t) = -K kd u(t - d) + ... is represented exactly. Stops when |y| > 1e6.
    """
    n_d = steps_per_delay
    h = d / n_d
    n = round(t_end / h)
    u = np.zeros(n + 1)
    y = np.zeros(n + 1)
    z = 0.0
    u[0] = kp
    for k in range(n):
        ud0 = u[k - n_d] if k >= n_d else 0.0
        ud1 = u[k + 1 - n_d] if k + 1 >= n_d else 0.0
        y[k + 1] = y[k] + 0.5 * h * K * (ud0 + ud1)
        z += 0.5 * h * ((1.0 - y[k]) + (1.0 - y[k + 1]))
        u[k + 1] = kp * (1.0 - y[k + 1]) + ki * z - kd * K * ud1
        if abs(y[k + 1]) > 1e6:
            return y[: k + 2], u[: k + 2], False
    return y, u, True


def tail_error(y, finished):
    """max |1 - y| over the last 10 % of the run (inf if the run blew up)."""
    if not finished:
        return math.inf
    return float(np.max(np.abs(1.0 - y[int(0.9 * y.size) :])))


def growth(y, finished):
    """max |1 - y| over the last 10 % of the run / over 40-50 % (inf if it blew up)."""
    if not finished:
        return math.inf
    e = np.abs(1.0 - y)
    n = e.size
    return float(np.max(e[int(0.9 * n) :]) / np.max(e[int(0.4 * n) : int(0.5 * n)]))


# --------------------------------------------------------------- frequency response


def test_loop_frequency_response_is_controller_times_plant_with_exact_delay():
    c = ControllerGains(kp=0.2236, kd=0.3401)
    w = np.array([0.1, 1.0, 7.0])
    expected = (0.2236 + 1j * w * 0.3401) * 1.47 * np.exp(-0.5j * w) / (1j * w)
    np.testing.assert_allclose(loop_frequency_response(PAPER, c, w), expected, rtol=1e-15)
    # rational plant with an input delay: N/D e^{-0.3 jw}
    s = 1j * w
    g = np.polyval(EQ15.num, s) / np.polyval(EQ15.den, s) * np.exp(-0.3 * s)
    np.testing.assert_allclose(
        loop_frequency_response(EQ15_DELAYED, c, w), (0.2236 + 0.3401 * s) * g, rtol=1e-14
    )


def test_loop_frequency_response_with_derivative_filter_and_integral():
    c = ControllerGains(kp=1.0, ki=0.5, kd=0.2, derivative_filter_time=0.02)
    w = np.logspace(-1, 2, 7)
    s = 1j * w
    cs = 1.0 + 0.5 / s + 0.2 * s / (0.02 * s + 1)
    np.testing.assert_allclose(
        loop_frequency_response(PAPER, c, w), cs * 1.47 * np.exp(-0.5 * s) / s, rtol=1e-14
    )


@pytest.mark.parametrize("omega", [[0.0, 1.0], [-1.0], [np.nan], [np.inf]])
def test_loop_frequency_response_rejects_bad_frequencies(omega):
    with pytest.raises(InputError, match="omega must be finite and > 0"):
        loop_frequency_response(PAPER, ControllerGains(kp=1.0), omega)


def test_bad_controller_and_plant_types():
    with pytest.raises(InputError, match="ControllerGains"):
        stability_margins(PAPER, (1.0, 0.0))
    with pytest.raises(InputError, match="IPDTModel or a TransferFunctionModel"):
        stability_margins("1.47/s", ControllerGains(kp=1.0))
    with pytest.raises(InputError, match="method must be"):
        stability_margins(PAPER, ControllerGains(kp=1.0), method="pade")


def test_bad_plant_numbers_are_refused_by_the_models():
    with pytest.raises(InputError, match="gain K must be > 0"):
        IPDTModel(gain=0.0, dead_time=0.5)
    with pytest.raises(InputError, match="dead time d must be >= 0"):
        IPDTModel(gain=1.0, dead_time=-0.1)
    with pytest.raises(InputError, match="finite"):
        IPDTModel(gain=math.inf, dead_time=0.1)
    with pytest.raises(InputError, match="finite"):
        ControllerGains(kp=math.nan)


def test_improper_loop_and_imaginary_axis_poles_are_model_errors():
    biproper = TransferFunctionModel([1.0, 1.0], [1.0, 2.0], input_delay=0.1)
    with pytest.raises(ModelError, match="improper"):
        stability_margins(biproper, ControllerGains(kp=1.0, kd=1.0))
    oscillator = TransferFunctionModel([1.0], [1.0, 0.0, 4.0, 0.0])
    with pytest.raises(ModelError, match="imaginary axis"):
        stability_margins(oscillator, ControllerGains(kp=1.0))


# --------------------------------------------------------------------- closed forms


def test_p_control_on_ipdt_matches_closed_forms():
    # P on K e^{-ds}/s: w_pc = pi/(2d), GM = pi/(2 K Kp d), w_gc = K Kp, PM = pi/2 - K Kp d
    K, d, kp = 1.47, 0.5, 0.6
    m = stability_margins(IPDTModel(K, d), ControllerGains(kp=kp))
    assert m.gain_margin == pytest.approx(math.pi / (2 * K * kp * d), rel=1e-12)
    assert m.phase_crossover_frequency == pytest.approx(math.pi / (2 * d), rel=1e-12)
    assert m.gain_crossover_frequency == pytest.approx(K * kp, rel=1e-12)
    assert m.phase_margin == pytest.approx(math.pi / 2 - K * kp * d, rel=1e-12)
    assert m.delay_margin == pytest.approx((math.pi / 2 - K * kp * d) / (K * kp), rel=1e-12)
    assert not m.neutral and m.high_frequency_gain == 0.0 and m.stable
    # every phase crossover: w_k = (pi/2 + 2 pi k)/d, listed up to 100 * max(1/d, K kp)
    k = np.arange(len(m.all_phase_crossovers))
    np.testing.assert_allclose(m.all_phase_crossovers, (math.pi / 2 + 2 * math.pi * k) / d)
    assert m.all_phase_crossovers[-1] <= 100 / d < m.all_phase_crossovers[-1] + 2 * math.pi / d


@pytest.mark.parametrize("method", ["auto", "grid"])
@pytest.mark.parametrize(
    ("K", "d", "kp", "kd"),
    [(1.47, 0.5, 0.2236, 0.3401), (0.7816, 0.35, 1.2, 0.2), (20.0, 3.0, 0.01, 0.04)],
)
def test_pd_on_ipdt_matches_closed_forms(method, K, d, kp, kd):
    ref = closed_form_ipdt_pd(K, d, kp, kd)
    m = stability_margins(IPDTModel(K, d), ControllerGains(kp=kp, kd=kd), method=method)
    assert m.gain_margin == pytest.approx(ref["gm"], rel=1e-9)
    assert m.phase_crossover_frequency == pytest.approx(ref["wpc"], rel=1e-9)
    assert m.gain_crossover_frequency == pytest.approx(ref["wgc"], rel=1e-9)
    assert m.phase_margin == pytest.approx(ref["pm"], rel=1e-9)
    assert m.delay_margin == pytest.approx(ref["dm"], rel=1e-9)
    assert m.neutral and m.high_frequency_gain == pytest.approx(K * kd, rel=1e-15)
    # GM < 1/(K Kd): |L(jw)| > K Kd at every finite frequency
    assert m.gain_margin < 1 / (K * kd)


def test_pi_on_ipdt_matches_closed_forms():
    # |L| = K sqrt(Kp^2 w^2 + Ki^2)/w^2 = 1: w^2 = (K^2 Kp^2 + sqrt(K^4 Kp^4 + 4 K^2 Ki^2))/2;
    # PM = atan(Kp w/Ki) - w d. Phase crossover: atan(Kp w/Ki) = w d.
    K, d, kp, ki = 1.47, 0.5, 0.5, 0.05
    m = stability_margins(IPDTModel(K, d), ControllerGains(kp=kp, ki=ki))
    wgc = math.sqrt((K**2 * kp**2 + math.sqrt(K**4 * kp**4 + 4 * K**2 * ki**2)) / 2)
    pm = math.atan(kp * wgc / ki) - wgc * d
    wpc = brentq(lambda w: math.atan(kp * w / ki) - w * d, 1e-3, math.pi / (2 * d))
    gm = wpc**2 / (K * math.hypot(kp * wpc, ki))
    assert m.gain_crossover_frequency == pytest.approx(wgc, rel=1e-9)
    assert m.phase_margin == pytest.approx(pm, rel=1e-9)
    assert m.phase_crossover_frequency == pytest.approx(wpc, rel=1e-9)
    assert m.gain_margin == pytest.approx(gm, rel=1e-9)
    assert m.delay_margin == pytest.approx(pm / wgc, rel=1e-9)
    assert m.stable and not m.neutral


def test_paper_table_ii_designs_recomputed():
    """Kadam & Tiwari Table II gains (eqs. (20)-(21), unrounded) and their exact margins.

    Pinned to 1e-10 relative: roots are refined to machine precision and agree with the
    independent closed form above to better than 1e-12.
    """
    expected = {  # Am: (GM, PM [deg], delay margin [s], Ms)
        1: (1.95116678138849, 98.2532512135103, 2.25903311290722, 2.05150904150293),
        2: (1.98836231262056, 109.126625606755, 5.01806622581444, 2.01178268738252),
        3: (1.99492549935484, 112.751083737837, 7.77709933872166, 2.00510181864076),
    }
    for am, (gm, pm_deg, dm, ms) in expected.items():
        kd = 0.5 / 1.47
        kp = 0.5 / (am * math.sqrt(1 + 1.47 * kd * 0.5))
        m = stability_margins(PAPER, ControllerGains(kp=kp, kd=kd))
        ref = closed_form_ipdt_pd(1.47, 0.5, kp, kd)
        assert m.gain_margin == pytest.approx(ref["gm"], rel=1e-12)
        assert m.gain_margin == pytest.approx(gm, rel=1e-10)
        assert m.phase_margin_deg == pytest.approx(pm_deg, rel=1e-10)
        assert m.delay_margin == pytest.approx(dm, rel=1e-10)
        assert m.max_sensitivity == pytest.approx(ms, rel=1e-10)
        assert m.stable and m.neutral and m.high_frequency_gain == pytest.approx(0.5)


def test_max_sensitivity_against_dense_evaluation():
    # Ms = max 1/|1+L|: fine linear grid around the peak, then scipy's bounded optimiser
    from scipy.optimize import minimize_scalar

    for c, p in [
        (ControllerGains(kp=0.2236, kd=0.3401), PAPER),
        (ControllerGains(kp=0.5, ki=0.05), PAPER),
        (ControllerGains(kp=0.8, ki=0.1, kd=0.3, derivative_filter_time=0.03), EQ15_DELAYED),
    ]:
        m = stability_margins(p, c)
        w = np.linspace(1e-3, 50, 200001)
        g = np.abs(1 + loop_frequency_response(p, c, w))
        i = int(np.argmin(g))
        r = minimize_scalar(
            lambda x, c=c, p=p: abs(1 + loop_frequency_response(p, c, [x])[0]),
            bounds=(w[i - 1], w[i + 1]),
            method="bounded",
            options={"xatol": 1e-12},
        )
        assert m.max_sensitivity == pytest.approx(1 / r.fun, rel=1e-9)
        assert m.max_sensitivity_frequency == pytest.approx(r.x, rel=1e-5)


# -------------------------------------------------------------- python-control + Padé

CASES = [
    (ControllerGains(kp=0.4472, kd=0.3401), PAPER),
    (ControllerGains(kp=0.2236, kd=0.3401), PAPER),
    (ControllerGains(kp=0.6, kd=0.1), IPDTModel(0.7816, 0.35)),
    (ControllerGains(kp=0.5, ki=0.05), PAPER),
    (ControllerGains(kp=0.8, ki=0.1, kd=0.3), PAPER),
    (ControllerGains(kp=0.8, ki=0.1, kd=0.3, derivative_filter_time=0.03), PAPER),
    (ControllerGains(kp=0.2236, kd=0.3401), EQ15),
    (ControllerGains(kp=0.2236, kd=0.3401), EQ15_DELAYED),
    (ControllerGains(kp=3.0, kd=0.3), EQ15_DELAYED),
    (ControllerGains(kp=5.0, ki=2.0, kd=0.5, derivative_filter_time=0.05), EQ15_DELAYED),
]


@pytest.mark.parametrize(("controller", "plant"), CASES)
def test_margins_agree_with_python_control_on_pade_10(controller, plant):
    """Padé [10/10] is all-pass; its phase error at x = w d <= 3.5 is about
    2 (10!)^2 / (20! 21!) x^21 < 1e-14 rad, so the tolerance (1e-7 relative) is set by
    python-control's polynomial root finding on degree-20+ polynomials, not by Padé."""
    m = stability_margins(plant, controller)
    gm, pm, sm, wpc, wgc, _ = ct.stability_margins(pade_loop(controller, plant, 10))
    if math.isinf(m.gain_margin):
        assert math.isinf(gm) or gm > 1e6
    else:
        assert m.gain_margin == pytest.approx(gm, rel=1e-7)
        assert m.phase_crossover_frequency == pytest.approx(wpc, rel=1e-7)
    assert m.phase_margin_deg == pytest.approx(pm, rel=1e-7)
    assert m.gain_crossover_frequency == pytest.approx(wgc, rel=1e-7)
    assert m.max_sensitivity == pytest.approx(1 / sm, rel=1e-7)


UNSTABLE_CASES = [
    (ControllerGains(kp=5.0, kd=0.3), PAPER, 2),
    (ControllerGains(kp=12.0, kd=0.3), PAPER, 4),
    (ControllerGains(kp=30.0), PAPER, 8),
    (ControllerGains(kp=1.0, ki=3.0), PAPER, 2),
    (ControllerGains(kp=0.1, ki=1.0), PAPER, 2),
    (ControllerGains(kp=-1.0), PAPER, 1),
    (ControllerGains(kp=10.0, kd=0.3), EQ15_DELAYED, 2),
    (ControllerGains(kp=5.0, ki=2.0, kd=0.5, derivative_filter_time=0.05), PAPER, 2),
]


@pytest.mark.parametrize(
    ("controller", "plant", "n_rhp"), UNSTABLE_CASES + [(*c, 0) for c in CASES]
)
def test_nyquist_count_agrees_with_pade_20_closed_loop_poles(controller, plant, n_rhp):
    """Closed-loop RHP roots of the Padé-20 loop (rightmost roots of the quasi-polynomial
    are approximated well at these frequencies) equal our exact-delay Nyquist count."""
    m = stability_margins(plant, controller)
    poles = ct.feedback(pade_loop(controller, plant, 20), 1).poles()
    assert int(np.sum(poles.real > 0)) == n_rhp
    assert m.unstable_closed_loop_poles == n_rhp
    assert m.stable is (n_rhp == 0)
    assert closed_loop_stable(plant, controller) is (n_rhp == 0)
    if n_rhp:
        assert m.delay_margin == 0.0
        assert any("unstable" in s for s in m.messages)


def test_grid_path_equals_fast_path_on_pd_ipdt_crossings():
    c = ControllerGains(kp=0.2236, kd=0.3401)
    fast, grid = stability_margins(PAPER, c), stability_margins(PAPER, c, method="grid")
    assert len(fast.all_phase_crossovers) == len(grid.all_phase_crossovers) == 16
    np.testing.assert_allclose(fast.all_phase_crossovers, grid.all_phase_crossovers, rtol=1e-12)
    np.testing.assert_allclose(fast.all_gain_crossovers, grid.all_gain_crossovers, rtol=1e-12)


# --------------------------------------------------------------------- neutral loops


def test_neutral_pd_with_high_frequency_gain_above_one_is_unstable_for_any_delay():
    c = ControllerGains(kp=0.3, kd=0.8)  # K Kd = 1.176
    m = stability_margins(PAPER, c)
    assert m.neutral and not m.stable
    assert m.high_frequency_gain == pytest.approx(1.47 * 0.8)
    assert m.unstable_closed_loop_poles is None
    assert m.delay_margin == 0.0
    assert any("unstable for any delay" in s for s in m.messages)
    d = m.to_dict()
    assert d["unstable_closed_loop_poles"] is None and "unstable_closed_loop_poles" in d["notes"]
    # the gain margin is the neutral-type limit 1/(K Kd) < 1, reached as w -> inf
    assert m.gain_margin == pytest.approx(1 / (1.47 * 0.8))
    assert math.isinf(m.phase_crossover_frequency)
    # simulated: the difference part u(t) = -K Kd u(t - d) + ... grows like 1.176^(t/d)
    y, _, finished = simulate_ipdt(1.47, 0.5, 0.3, 0.0, 0.8, 200.0)
    assert tail_error(y, finished) > 10


def test_no_delay_biproper_loop_has_zero_delay_margin():
    # PD on K/s with K Kd > 1 and d = 0: stable (s (1 + K Kd) + K Kp), but any delay makes it
    # a neutral loop with |L(j inf)| > 1.
    m = stability_margins(IPDTModel(1.47, 0.0), ControllerGains(kp=0.5, kd=1.0))
    assert m.stable and not m.neutral
    assert m.delay_margin == 0.0
    assert math.isinf(m.phase_margin) and math.isinf(m.gain_margin)


def test_zero_controller_and_origin_cancellation_are_not_stable():
    m = stability_margins(PAPER, ControllerGains(kp=0.0))
    assert not m.stable and "open" in m.messages[0]
    # Kd s on K e^{-ds}/s cancels the integrator: hidden mode at s = 0
    m = stability_margins(PAPER, ControllerGains(kp=0.0, kd=0.3))
    assert not m.stable
    assert any("cancellation at the origin" in s for s in m.messages)


def test_full_model_without_delay_uses_closed_loop_polynomial():
    c = ControllerGains(kp=0.2236, kd=0.3401)
    m = stability_margins(EQ15, c)
    poles = ct.feedback(pade_loop(c, EQ15), 1).poles()
    assert m.stable is bool(np.all(poles.real < 0))
    assert math.isinf(m.gain_margin) and not m.all_phase_crossovers
    assert m.to_dict()["gain_margin"] is None
    assert "never reaches -180" in m.to_dict()["notes"]["gain_margin"]


def test_conditionally_stable_loop_reports_gain_reduction_margin():
    # PID on eq. (15) (no delay): the phase starts at -180 deg (two integrators) and crosses
    # it at low frequency, where |L| >> 1: reducing the gain destabilises the loop.
    c = ControllerGains(kp=1.8639, ki=2.5019, kd=0.5499)
    m = stability_margins(EQ15, c)
    poles = ct.feedback(pade_loop(c, EQ15), 1).poles()
    assert m.stable and bool(np.all(poles.real < 0))
    assert m.gain_margin < 1
    assert any("conditionally stable" in s for s in m.messages)
    gm, *_ = ct.stability_margins(pade_loop(c, EQ15))
    assert m.gain_margin == pytest.approx(gm, rel=1e-7)


# ------------------------------------------------------------------------ to_dict


def test_to_dict_is_json_ready_without_infinity_or_nan():
    for c, p in [
        (ControllerGains(kp=0.2236, kd=0.3401), PAPER),
        (ControllerGains(kp=0.2236, kd=0.3401), EQ15),
        (ControllerGains(kp=0.3, kd=0.8), PAPER),
        (ControllerGains(kp=0.0), PAPER),
    ]:
        d = stability_margins(p, c).to_dict()
        text = json.dumps(d, allow_nan=False)
        assert "phase_margin_deg" in d and "phase_margin" not in d
        for key, value in d.items():
            if value is None:
                assert key in d["notes"]
        assert json.loads(text) == d


def test_margins_is_frozen():
    m = stability_margins(PAPER, ControllerGains(kp=0.2236, kd=0.3401))
    assert isinstance(m, Margins)
    with pytest.raises(AttributeError):
        m.gain_margin = 3.0  # type: ignore[misc]
    assert m.phase_margin_deg == pytest.approx(math.degrees(m.phase_margin))


# ---------------------------------------------------------------------- properties

log_uniform = st.floats(-2.0, 2.0).map(lambda x: 10.0**x)
#: K Kd: exactly 0 (P control) or in a realistic range (no subnormal gains)
neutral_gain = st.one_of(st.just(0.0), st.floats(1e-6, 0.97))


@SETTINGS
@given(
    K=log_uniform,
    d=st.floats(-2.0, 1.0).map(lambda x: 10.0**x),
    a=st.floats(0.05, 2.0),
    b=neutral_gain,
)
def test_property_fast_path_equals_grid_path(K, d, a, b):
    """Closed forms (auto) and the general grid + brentq path agree to 1e-9."""
    c = ControllerGains(kp=a / (K * d), kd=b / K)
    fast = stability_margins(IPDTModel(K, d), c)
    grid = stability_margins(IPDTModel(K, d), c, method="grid")
    assert fast.stable is grid.stable
    if fast.stable:
        for f in ("gain_margin", "phase_margin", "delay_margin", "max_sensitivity"):
            assert getattr(fast, f) == pytest.approx(getattr(grid, f), rel=1e-9), f
        assert fast.phase_crossover_frequency == pytest.approx(
            grid.phase_crossover_frequency, rel=1e-9
        )
        ref = closed_form_ipdt_pd(K, d, c.kp, c.kd)
        assert fast.gain_margin == pytest.approx(ref["gm"], rel=1e-9)
        assert fast.phase_margin == pytest.approx(ref["pm"], rel=1e-9)


@SETTINGS
@given(
    K=log_uniform,
    d=st.floats(-2.0, 1.0).map(lambda x: 10.0**x),
    a=st.floats(0.05, 2.0),
    b=neutral_gain,
)
def test_property_pd_judged_stable_decays_in_simulation(K, d, a, b):
    """Dimensionless a = K Kp d, b = K Kd; away from the stability boundary (GM outside
    [0.95, 1.05]) the verdict matches a fine-step simulation with the exact delay."""
    c = ControllerGains(kp=a / (K * d), kd=b / K)
    m = stability_margins(IPDTModel(K, d), c)
    assume(not 0.95 < m.gain_margin < 1.05)
    t_end = d * max(100.0, 30.0 * (1.0 + b) / a)
    y, _, finished = simulate_ipdt(K, d, c.kp, 0.0, c.kd, t_end)
    if m.stable:
        assert tail_error(y, finished) < 0.05
    else:
        assert growth(y, finished) > 1.5


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(
    K=log_uniform,
    d=st.floats(-2.0, 0.5).map(lambda x: 10.0**x),
    a=st.floats(0.1, 1.5),
    b=st.one_of(st.just(0.0), st.floats(1e-6, 0.9)),
    ci=st.floats(0.02, 0.5),
)
def test_property_pid_judged_stable_decays_in_simulation(K, d, a, b, ci):
    """PI/PID (general Nyquist path): a = K Kp d, b = K Kd, ci = K Ki d^2. Away from the
    stability boundary in both margins (GM outside [0.9, 1.1], |PM| > 5 deg): an unstable
    loop with PM = -0.9 deg (K = d = 1, a = 0.30, ci = 0.27) grows too slowly to show in
    the record."""
    c = ControllerGains(kp=a / (K * d), ki=ci / (K * d * d), kd=b / K)
    m = stability_margins(IPDTModel(K, d), c)
    assume(abs(m.phase_margin) > math.radians(5) and not 0.9 < m.gain_margin < 1.1)
    if m.stable:
        assume(m.gain_margin > 1.1 and m.phase_margin > math.radians(5))
    else:
        assume(m.gain_margin < 0.9 or m.phase_margin < math.radians(-5))
    t_end = d * max(150.0, 40.0 * (1.0 + b) / a, 40.0 * a / ci, 40.0 / math.sqrt(ci))
    y, _, finished = simulate_ipdt(K, d, c.kp, c.ki, c.kd, t_end)
    if m.stable:
        assert tail_error(y, finished) < 0.05
    else:
        assert growth(y, finished) > 1.5


@SETTINGS
@given(K=log_uniform, d=st.floats(-2.0, 1.0).map(lambda x: 10.0**x), b=st.floats(0.01, 0.99))
def test_property_pd_gain_margin_below_neutral_bound(K, d, b):
    """|L(jw)| > K Kd at every finite w, so GM < 1/(K Kd) for every Kp > 0."""
    for a in (0.01, 0.5, 1.5):
        m = stability_margins(IPDTModel(K, d), ControllerGains(kp=a / (K * d), kd=b / K))
        assert m.gain_margin < 1.0 / b * (1 + 1e-12)


# ------------------------------------------- the exact general path against the grid path


@st.composite
def rational_loops(draw):
    """A controller (P, PI, PD or PID with or without derivative filter) and a rational
    plant of order 1-5 (stable or not, maybe an integrator, zeros of either sign, gain of
    either sign) with a delay of 0 or 0.01-3 s."""
    log = st.floats(-1.0, 1.0)

    def poly(k):
        roots = []
        while len(roots) < k:
            mag = 10.0 ** draw(log)
            side = -1.0 if draw(st.integers(0, 4)) else 1.0  # one root in five unstable
            if k - len(roots) >= 2 and draw(st.booleans()):
                zeta = draw(st.floats(0.05, 1.0))
                re, im = side * zeta * mag, mag * math.sqrt(1.0 - zeta * zeta)
                roots += [complex(re, im), complex(re, -im)]
            else:
                roots.append(side * mag)
        return np.real(np.poly(roots)) if roots else np.array([1.0])

    order = draw(st.integers(1, 5))
    integrator = draw(st.booleans())
    den = np.polymul(poly(order - 1), [1.0, 0.0]) if integrator else poly(order)
    num = poly(draw(st.integers(0, order - 1))) * 10.0 ** draw(log)
    if draw(st.integers(0, 5)) == 0:
        num = -num
    form = draw(st.sampled_from(["P", "PI", "PD", "PID"]))
    kp = 10.0 ** draw(st.floats(-1.5, 1.0))
    ki = 10.0 ** draw(st.floats(-2.0, 0.5)) if "I" in form else 0.0
    kd = 10.0 ** draw(st.floats(-2.0, 0.5)) if "D" in form else 0.0
    tf = 10.0 ** draw(st.floats(-2.0, 0.0)) if kd and draw(st.booleans()) else 0.0
    delay = draw(st.one_of(st.just(0.0), st.floats(0.01, 3.0)))
    gains = ControllerGains(kp=kp, ki=ki, kd=kd, derivative_filter_time=tf)
    return gains, TransferFunctionModel(num, den, input_delay=delay)


def _loop_value(controller, plant, w):
    """L(jw) from the coefficients, here (numpy's polyval), independently of the module."""
    s = 1j * np.asarray(w, dtype=float)
    cn, cd = controller.transfer_function_coefficients()
    rational = np.polyval(cn, s) * np.polyval(plant.num, s)
    return (
        rational / (np.polyval(cd, s) * np.polyval(plant.den, s)) * np.exp(-s * plant.input_delay)
    )


@settings(max_examples=150, deadline=None)
@given(loop=rational_loops())
def test_property_exact_path_equals_grid_path(loop):
    """The exact general path and the grid path (an independent bracketing of the phase
    crossovers) agree: GM, PM, delay margin to 1e-9 relative, the crossovers and the
    verdict; Ms is at least the grid's (the grid refines only its local minima).

    Where the grid is not a reference the comparison is left out, each case checked
    otherwise: (1) the grid misses phase crossovers in its last step before the listing's
    end and those that fall on one of its points (the brentq bracket then has no sign
    change; P on K e^{-ds}/s puts every crossover on its linear grid): the grid's
    crossovers must be among the exact ones, and each extra one must lie on the negative
    real axis, L(jw) evaluated here; the gain margin and the verdict are compared only
    when the lists agree. (2) A gain margin set by two crossovers of nearly equal
    |log |L|| (within 1e-9) may be either: compared only when the choice is clear.
    (3) |L| within 1e-9 of 1 at a crossover (closed-loop roots near the axis): no verdict."""
    controller, plant = loop
    exact = stability_margins(plant, controller, method="exact")
    grid = stability_margins(plant, controller, method="grid")
    # the gain crossovers and the phase margin (the same polynomial roots in both paths):
    # checked against L(jw) evaluated here
    gcs = np.array(exact.all_gain_crossovers)
    np.testing.assert_allclose(np.abs(_loop_value(controller, plant, gcs)), 1.0, rtol=1e-7)
    assert exact.phase_margin == pytest.approx(grid.phase_margin, rel=1e-9)
    ours, theirs = np.array(exact.all_phase_crossovers), np.array(grid.all_phase_crossovers)
    lists_agree = ours.size == theirs.size and np.allclose(ours, theirs, rtol=1e-9, atol=0.0)
    if not lists_agree:  # (1)
        event("grid misses crossovers")
        # (the first 100 are listed: missing some, the grid lists later ones)
        covered = theirs <= ours.max(initial=0.0) * (1.0 + 1e-9)
        match = np.abs(ours[:, None] - theirs[None, :]) <= 1e-9 * np.maximum(theirs, 1e-300)
        assert np.all(match.any(axis=0)[covered]), "a crossover of the grid path is not found"
        extra = ours[~match.any(axis=1) & (ours > 0.0)]
        lw = _loop_value(controller, plant, extra)
        assert np.all(lw.real < 0.0) and np.all(np.abs(lw.imag) <= 1e-7 * np.abs(lw))
        assert exact.stable <= grid.stable or exact.unstable_closed_loop_poles is None
        return
    mags = np.abs(_loop_value(controller, plant, ours[ours > 0.0]))
    if ours.size and ours[0] == 0.0:
        mags = np.concatenate([[abs(controller.kp * plant.num[-1] / plant.den[-1])], mags])
    keys = np.sort(np.abs(np.log(mags)))
    if keys.size < 2 or keys[1] - keys[0] > 1e-9 * max(keys[0], 1e-9):  # (2)
        event("gain margin compared")
        assert exact.gain_margin == pytest.approx(grid.gain_margin, rel=1e-9)
        assert exact.phase_crossover_frequency == pytest.approx(
            grid.phase_crossover_frequency, rel=1e-9, nan_ok=True
        )
    if not np.any(np.abs(mags - 1.0) <= 1e-9):  # (3)
        event("verdict compared: " + ("stable" if grid.stable else "unstable"))
        assert exact.stable is grid.stable
        assert exact.unstable_closed_loop_poles == grid.unstable_closed_loop_poles
        assert exact.delay_margin == pytest.approx(grid.delay_margin, rel=1e-9)
    assert exact.max_sensitivity >= grid.max_sensitivity * (1.0 - 1e-9)
    assert exact.messages == grid.messages or not grid.stable


def _batch_rows(loops, controller):
    """Stacked coefficients (zero-padded on the left) and delays of plants."""
    width_n = max(p.num.size for p in loops)
    width_d = max(p.den.size for p in loops)
    num = np.array([np.pad(p.num, (width_n - p.num.size, 0)) for p in loops])
    den = np.array([np.pad(p.den, (width_d - p.den.size, 0)) for p in loops])
    return num, den, np.array([p.input_delay for p in loops])


@settings(max_examples=30, deadline=None)
@given(loop=rational_loops(), spread=st.floats(0.0, 0.5), seed=st.integers(0, 2**32 - 1))
def test_property_batch_equals_one_loop_at_a_time(loop, spread, seed):
    """batch_stability_margins on variants of a plant (every coefficient and the delay
    scaled by 1 +- spread, as a robustness study draws them) gives, plant by plant, the
    margins and the verdict of stability_margins(method='exact'), bit for bit: the same
    computation, only the phase crossovers that cannot set a margin left out."""
    controller, plant = loop
    rng = np.random.default_rng(seed)
    variants = [plant] + [
        TransferFunctionModel(
            plant.num * (1.0 + spread * rng.uniform(-1.0, 1.0, plant.num.size)),
            plant.den * (1.0 + spread * rng.uniform(-1.0, 1.0, plant.den.size)),
            input_delay=plant.input_delay * (1.0 + spread * rng.uniform(-1.0, 1.0)),
        )
        for _ in range(7)
    ]
    num, den, delays = _batch_rows(variants, controller)
    batch = batch_stability_margins(num, den, controller, delays)
    for i, p in enumerate(variants):
        try:
            one = stability_margins(p, controller, method="exact")
        except ModelError:
            assert batch.failed[i] and np.isnan(batch.gain_margin[i])
            continue
        assert not batch.failed[i]
        for name in (
            "gain_margin", "phase_margin", "phase_crossover_frequency",
            "gain_crossover_frequency", "delay_margin", "high_frequency_gain",
        ):  # fmt: skip
            np.testing.assert_array_equal(getattr(batch, name)[i], getattr(one, name), name)
        assert batch.stable[i] == one.stable and batch.neutral[i] == one.neutral
        count = batch.unstable_closed_loop_poles[i]
        assert (None if count < 0 else count) == one.unstable_closed_loop_poles


def test_batch_margins_of_mixed_structures_and_degenerate_rows():
    """Rows of different structure (a vanishing leading or constant coefficient) are
    analysed each by its own structure; a pole on the imaginary axis fails that row only;
    a zero controller opens every loop."""
    c = ControllerGains(kp=0.2236, kd=0.3401)
    num = np.array([[0.0, 1.47], [0.0, 1.2], [1.0, 2.0], [0.0, 1.0]])
    den = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 3.0, 2.0], [1.0, 0.0, 4.0]])
    m = batch_stability_margins(num, den, c, [0.0, 0.5, 0.3, 0.1])
    assert len(m) == 4 and m.failed.tolist() == [False, False, False, True]
    refs = [
        stability_margins(TransferFunctionModel([1.47], [1.0, 0.0, 0.0]), c),
        stability_margins(IPDTModel(1.2, 0.5), c, method="exact"),
        stability_margins(TransferFunctionModel([1.0, 2.0], [1.0, 3.0, 2.0], input_delay=0.3), c),
    ]
    for i, ref in enumerate(refs):
        assert m.gain_margin[i] == ref.gain_margin and m.stable[i] == ref.stable
        assert m.delay_margin[i] == ref.delay_margin
    assert np.isnan(m.gain_margin[3]) and not m.stable[3]
    with pytest.raises(ModelError, match="imaginary axis"):
        stability_margins(TransferFunctionModel([1.0], [1.0, 0.0, 4.0], input_delay=0.1), c)
    # IPDT-PD through the batch: the closed forms' numbers to rounding (Kadam & Tiwari
    # eqs. (18)-(19), closed_form_ipdt_pd above)
    ref = closed_form_ipdt_pd(1.2, 0.5, c.kp, c.kd)
    assert m.gain_margin[1] == pytest.approx(ref["gm"], rel=1e-12)
    assert m.phase_margin[1] == pytest.approx(ref["pm"], rel=1e-12)
    assert m.delay_margin[1] == pytest.approx(ref["dm"], rel=1e-12)
    zero = batch_stability_margins(num[:3], den[:3], ControllerGains(kp=0.0))
    assert np.all(np.isinf(zero.gain_margin)) and not zero.failed.any()
    assert zero.stable.tolist() == [False, False, True]  # open loops: 1/s^2, 1/s, stable


def test_batch_margins_to_dict_and_refusals():
    c = ControllerGains(kp=0.5, ki=0.05)
    m = batch_stability_margins([[1.47]] * 2, [[1.0, 0.0]] * 2, c, [0.5, 0.0])
    d = m.to_dict()
    assert json.loads(json.dumps(d, allow_nan=False)) == d
    assert d["phase_margin_deg"] == pytest.approx(np.degrees(m.phase_margin).tolist())
    assert "2 loops" in repr(m)
    for bad, match in [
        (dict(numerators=[1.0], denominators=[[1.0, 0.0]]), "2-D arrays"),
        (dict(numerators=[[1.0]], denominators=[[1.0, 0.0]] * 2), "2-D arrays"),
        (dict(numerators=[[math.nan]], denominators=[[1.0, 0.0]]), "finite"),
        (dict(numerators=[[1.0]], denominators=[[1.0, 0.0]], delays=[-1.0]), "delays"),
        (dict(numerators=[[1.0]], denominators=[[1.0, 0.0]], delays=[0.1, 0.2]), "delays"),
        (dict(numerators=[[1.0]], denominators=[[1.0, 0.0]], threads=0), "threads"),
    ]:
        with pytest.raises(InputError, match=match):
            batch_stability_margins(controller=c, **bad)
    with pytest.raises(ModelError, match="improper"):
        batch_stability_margins([[1.0, 1.0]], [[1.0, 2.0]], ControllerGains(kp=1.0, kd=1.0))


@settings(max_examples=25, deadline=None)
@given(loop=rational_loops())
def test_property_interpreted_path_equals_compiled(loop):
    """The same Python functions run compiled by numba or interpreted: the same margins
    to rounding (numba's libm may differ by an ulp), the same crossings and verdict, one
    loop and a batch. The interpreted run also checks every index, which compiled code
    does not."""
    pytest.importorskip("numba")
    controller, plant = loop
    num, den, delays = _batch_rows([plant, plant], controller)
    rl = rational_loop(controller.transfer_function_coefficients(), plant)
    one = (rl.num[None, :], rl.den[None, :], np.array([rl.delay]), rl.n0, rl.rel_degree)
    runs = [
        frequency._analyse(
            *one, rl.origin_cancellations, listing=True, sensitivity=True, compiled_run=c
        )
        for c in (True, False)
    ]
    # the frequency of Ms, where |1 + L| is stationary, is set only to about the square
    # root of the rounding of |1 + L| (a flat minimum): compared to 1e-7, the rest to 1e-12
    ms_w = frequency._MS_W
    np.testing.assert_allclose(runs[1].result[:, ms_w], runs[0].result[:, ms_w], rtol=1e-7)
    runs[0].result[:, ms_w] = runs[1].result[:, ms_w]
    for f in dataclasses.fields(runs[0]):  # the crossings listed, margins, Ms
        a, b = getattr(runs[0], f.name), getattr(runs[1], f.name)
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=0.0, equal_nan=True, err_msg=f.name)
    compiled_batch = batch_stability_margins(num, den, controller, delays, backend="numba")
    interpreted_batch = batch_stability_margins(num, den, controller, delays, backend="python")
    for name in ("gain_margin", "phase_margin", "delay_margin"):
        np.testing.assert_allclose(
            getattr(interpreted_batch, name), getattr(compiled_batch, name), 1e-12
        )
    np.testing.assert_array_equal(interpreted_batch.stable, compiled_batch.stable)
    np.testing.assert_array_equal(interpreted_batch.failed, compiled_batch.failed)


def test_batch_backend_by_size(monkeypatch):
    """'auto' analyses a batch interpreted below MIN_COMPILED_LOOPS loops (no compile
    for a small study) and compiled from there on; the choice is reported by which
    function ran, and 'numba' without numba is refused with the fix."""
    pytest.importorskip("numba")
    ran = []
    real = frequency._analyse

    def spy(*args, **kwargs):
        ran.append(kwargs["compiled_run"])
        return real(*args, **kwargs)

    monkeypatch.setattr(frequency, "_analyse", spy)
    n = frequency.MIN_COMPILED_LOOPS
    c = ControllerGains(kp=0.2236, kd=0.3401)
    small = batch_stability_margins([[1.47]] * (n - 1), [[1.0, 0.0]] * (n - 1), c, 0.5)
    big = batch_stability_margins([[1.47]] * n, [[1.0, 0.0]] * n, c, 0.5)
    assert ran == [False, True]
    assert np.all(small.gain_margin == pytest.approx(1.988571, abs=5e-7))
    np.testing.assert_allclose(big.gain_margin[: n - 1], small.gain_margin, rtol=1e-12)
    monkeypatch.setenv("AUVDEPTH_NUMBA", "0")
    with pytest.raises(InputError, match="needs the numba package"):
        batch_stability_margins([[1.47]], [[1.0, 0.0]], c, 0.5, backend="numba")
    with pytest.raises(InputError, match="backend must be"):
        batch_stability_margins([[1.47]], [[1.0, 0.0]], c, 0.5, backend="gpu")


# ----------------------------------------------------- python-control's conventions, w = 0


def test_zero_frequency_phase_crossover_follows_python_control():
    # Kp = 2 on 1/(s - 1): L(0) = -2 is on the negative real axis, so w = 0 is a phase
    # crossover with GM = 1/|L(0)| = 0.5 (python-control's convention); the closed loop
    # s + 1 is stable and unstable for Kp < 1, i.e. gain reductions by more than 0.5.
    # PM: |L| = 2/sqrt(1 + w^2) = 1 at w = sqrt(3), arg L = -180 + atan(sqrt 3) = -120 deg.
    c, p = ControllerGains(kp=2.0), TransferFunctionModel([1.0], [1.0, -1.0])
    m = stability_margins(p, c)
    assert m.gain_margin == 0.5 and m.phase_crossover_frequency == 0.0
    assert m.all_phase_crossovers == (0.0,)
    assert m.phase_margin_deg == pytest.approx(60.0, rel=1e-14)
    assert m.gain_crossover_frequency == pytest.approx(math.sqrt(3.0), rel=1e-14)
    assert m.stable and m.unstable_closed_loop_poles == 0
    assert any("conditionally stable" in s for s in m.messages)
    assert any("at w = 0" in s for s in m.messages)
    gm, pm, _, wpc, wgc, _ = ct.stability_margins(ct.tf([2.0], [1.0, -1.0]))
    assert (m.gain_margin, m.phase_crossover_frequency) == (gm, wpc)
    assert m.phase_margin_deg == pytest.approx(pm, rel=1e-14)
    assert m.gain_crossover_frequency == pytest.approx(wgc, rel=1e-14)


def test_zero_frequency_crossover_with_delay_against_pade():
    # Kp = -0.5 on e^{-s}/(s + 1): L(0) = -0.5 whatever the delay, GM = 2 at w = 0; at
    # w > 0 |L| = 0.5/sqrt(1 + w^2) < 0.5, so every other crossover has GM > 2. The
    # closed loop s + 1 - 0.5 e^{-s} is stable (|L| < 1 everywhere: small-gain theorem),
    # Ms = 1/|1 + L(0)| = 2 at w = 0 (|1 + L| >= 1 - |L| > 0.5 beyond).
    c, p = ControllerGains(kp=-0.5), TransferFunctionModel([1.0], [1.0, 1.0], input_delay=1.0)
    m = stability_margins(p, c)
    assert m.gain_margin == 2.0 and m.phase_crossover_frequency == 0.0
    assert m.all_phase_crossovers[0] == 0.0 and len(m.all_phase_crossovers) > 1
    assert m.stable and m.unstable_closed_loop_poles == 0
    assert m.max_sensitivity == 2.0 and m.max_sensitivity_frequency == 0.0
    assert math.isinf(m.phase_margin)
    gm, _, _, wpc, _, _ = ct.stability_margins(pade_loop(c, p, 10))
    assert m.gain_margin == pytest.approx(gm, rel=1e-12) and wpc == 0.0
    poles = ct.feedback(pade_loop(c, p, 20), 1).poles()
    assert np.all(poles.real < 0)


def test_zero_frequency_marginal_loop_is_not_stable():
    # Kp = -1 on 1/(s + 1): L(0) = -1, a closed-loop root at s = 0 (1 + L = s/(s + 1))
    for delay in (0.0, 0.5):
        m = stability_margins(
            TransferFunctionModel([1.0], [1.0, 1.0], input_delay=delay), ControllerGains(kp=-1.0)
        )
        assert m.gain_margin == 1.0 and m.phase_crossover_frequency == 0.0
        assert not m.stable and math.isinf(m.max_sensitivity)


def test_max_sensitivity_supremum_at_zero_frequency():
    # L = 2 s/(s + 1): |1 + L|^2 = (1 + 9 w^2)/(1 + w^2) >= 1 with equality only at w = 0:
    # Ms = 1 at w = 0 exactly (python-control's sm, interior minima only, has none)
    m = stability_margins(TransferFunctionModel([1.0, 0.0], [1.0, 1.0]), ControllerGains(kp=2.0))
    assert m.max_sensitivity == 1.0 and m.max_sensitivity_frequency == 0.0
    # L(0) = 0 (zero at the origin) is not listed as a phase crossover: GM = inf there
    assert m.all_phase_crossovers == () and math.isinf(m.gain_margin)


def test_positive_static_gain_is_not_a_phase_crossover():
    # 1/(s + 1)^3 with Kp = 0.8: L(0) = 0.8 > 0 (right of the origin), only w = sqrt(3)
    m = stability_margins(TransferFunctionModel([1.0], [1, 3, 3, 1]), ControllerGains(kp=0.8))
    assert m.all_phase_crossovers == pytest.approx((math.sqrt(3.0),), rel=1e-14)
    assert m.gain_margin == pytest.approx(8.0 / 0.8, rel=1e-14)


def test_margins_repr_names_the_phase_margin_in_degrees():
    m = stability_margins(PAPER, ControllerGains(kp=0.2236, kd=0.3401))
    text = repr(m)
    assert text.startswith("Margins(gain_margin=")
    assert f"phase_margin_deg={m.phase_margin_deg!r}" in text
    assert "phase_margin=" not in text and "np.float64" not in text
    assert str(m) == text
    assert m.phase_margin == pytest.approx(math.radians(m.phase_margin_deg))  # field: rad


# ------------------------------ python-control 0.10.2 control/tests/margin_test.py, ported

REFERENCE = Path(__file__).parent / "reference" / "python_control_margin_test.toml"
PC_CASES = tomllib.loads(REFERENCE.read_text(encoding="utf-8"))


def _pc_system(case):
    """The python-control system of a reference case (built as margin_test.py does)."""
    if "A" in case:
        return ct.ss(case["A"], case["B"], case["C"], case["D"])
    num = reduce(np.polymul, case["num_factors"], np.array([case.get("gain", 1.0)]))
    den = reduce(np.polymul, case["den_factors"], np.array([1.0]))
    return ct.tf(num, den)


def _loop_at(plant, k, w):
    """L(jw) = k P(jw), w >= 0 (w = 0 included: evaluated on the polynomials)."""
    s = 1j * np.asarray(w, dtype=float)
    return k * np.polyval(plant.num, s) / np.polyval(plant.den, s)


def _pm_deg(lw):
    """python-control's phase margin of L(j w_gc): mod(arg L, 360 deg) - 180 deg."""
    return np.remainder(np.angle(lw, deg=True), 360.0) - 180.0


def _tsys_id(case):
    return case["name"][:40]


def _assert_all_margins(m, plant, k, case, **tol):
    """Every crossing of python-control's returnall lists: phase crossovers (w = 0
    included) with 1/|L| there, gain crossovers with their phase margins; interior
    minima of |1 + L|: the smallest is 1/Ms where Ms is interior."""
    np.testing.assert_allclose(m.all_phase_crossovers, case["all_wpc"], **tol)
    gms = 1.0 / np.abs(_loop_at(plant, k, m.all_phase_crossovers))
    np.testing.assert_allclose(gms, case["all_gm"], **tol)
    np.testing.assert_allclose(m.all_gain_crossovers, case["all_wgc"], **tol)
    pms = _pm_deg(_loop_at(plant, k, m.all_gain_crossovers))
    np.testing.assert_allclose(pms, case["all_pm"], **tol)
    if case["all_sm"]:
        i = int(np.argmin(case["all_sm"]))
        np.testing.assert_allclose(1.0 / m.max_sensitivity, case["all_sm"][i], **tol)
        np.testing.assert_allclose(m.max_sensitivity_frequency, case["all_wms"][i], **tol)


#: Ms where python-control's sm is inf (no interior minimum of |1 + L|): the supremum is
#: approached as w -> inf. Closed forms of |1 + L(jw)|^2 - 1 (or - 16) > 0 that -> 0.
MS_AT_INFINITY = {
    # 1 + L = (s^2 + 3 s + 5)/(s^2 + 2 s + 3): |num|^2 - |den|^2 = w^2 + 16 > 0
    "tf([1, 2], [1, 2, 3])": 1.0,
    # G = (s - 18)/(s^2 - 3 s - 10): |s^2 - 2 s - 28|^2 - |s^2 - 3 s - 10|^2 = 31 w^2 + 684
    "ss([[1, 4], [3, 2]], [[1], [-4]], [[1, 0]], [[0]])": 1.0,
    # 1 + L = (s + 2)/(s + 1): (4 + w^2)/(1 + w^2) > 1
    "1 / (1 + s)": 1.0,
    # 1 + L = 4 (s + 8)/(s + 2): 16 (64 + w^2)/(4 + w^2) > 16, so Ms = 1/4
    "3 (10 + s) / (2 + s)": 0.25,
}


@pytest.mark.parametrize("case", PC_CASES["tsys"], ids=_tsys_id)
def test_python_control_margin_test_tsys(case):
    """margin_test.py test_stability_margins: stability_margins(sys) and returnall, with
    its atol 1.5e-2; gain and phase margins and crossovers also equal python-control's
    own result on the same system to 1e-12 (its polynomial method is exact to rounding
    here: measured agreement 4e-15)."""
    sys = _pc_system(case)
    plant = from_control(sys)
    m = stability_margins(plant, ControllerGains(kp=1.0))
    gm, pm, sm, wpc, wgc, wms = case["margins"]
    tol = {"atol": case["atol"], "rtol": 0.0}
    ours = [
        m.gain_margin,
        m.phase_margin_deg,
        m.phase_crossover_frequency,
        m.gain_crossover_frequency,
    ]
    np.testing.assert_allclose(ours, [gm, pm, wpc, wgc], **tol)
    live = ct.stability_margins(sys)
    np.testing.assert_allclose(ours, [live[0], live[1], live[3], live[4]], rtol=1e-12)
    _assert_all_margins(m, plant, 1.0, case, **tol)
    if math.isinf(sm):
        # python-control's sm misses the supremum at w -> inf (see Margins, Notes)
        assert m.max_sensitivity == pytest.approx(MS_AT_INFINITY[case["name"]], rel=1e-12)
        assert math.isinf(m.max_sensitivity_frequency)
    else:
        assert 1.0 / m.max_sensitivity == pytest.approx(sm, abs=case["atol"])
        assert m.max_sensitivity_frequency == pytest.approx(wms, abs=case["atol"])
        assert 1.0 / m.max_sensitivity == pytest.approx(live[2], rel=1e-9)


@pytest.mark.parametrize(
    "case", PC_CASES["zmore_margin"], ids=lambda c: f"{c['system']}-K{c['K']:g}"
)
def test_python_control_margin_test_zmore_margin(case):
    """margin_test.py test_zmore_margin: margin(sys * K) = (gm, pm, wpc, wgc) with its
    atol; example21 with K = 1 has its gain margin 0.01 = 1/|L(0)| at w = 0."""
    sys = _pc_system(PC_CASES["systems"][case["system"]])
    m = stability_margins(from_control(sys), ControllerGains(kp=case["K"]))
    ours = [
        m.gain_margin,
        m.phase_margin_deg,
        m.phase_crossover_frequency,
        m.gain_crossover_frequency,
    ]
    np.testing.assert_allclose(ours, case["result"], atol=case["atol"], rtol=0.0)
    gm, pm, _, wpc, wgc, _ = ct.stability_margins(sys * case["K"])
    np.testing.assert_allclose(ours, [gm, pm, wpc, wgc], rtol=1e-12)


@pytest.mark.parametrize("case", PC_CASES["zmore_stability_margins"], ids=lambda c: c["system"])
def test_python_control_margin_test_zmore_stability_margins(case):
    """margin_test.py test_zmore_stability_margins: example21, returnall, rtol = atol = 1e-3
    (the gain margin 179.2931 printed there is 179.406 by python-control 0.10.2 itself and
    here; both within the tolerance)."""
    sys = _pc_system(PC_CASES["systems"][case["system"]])
    plant = from_control(sys)
    m = stability_margins(plant, ControllerGains(kp=case["K"]))
    _assert_all_margins(m, plant, case["K"], case, rtol=case["rtol"], atol=case["atol"])
    assert not m.stable and m.unstable_closed_loop_poles == 2  # ct.feedback: 2 RHP poles
    assert int(np.sum(ct.feedback(sys * case["K"], 1).poles().real > 0)) == 2


@pytest.mark.parametrize("case", PC_CASES["phase_crossover_frequencies"], ids=str)
def test_python_control_margin_test_phase_crossover_frequencies(case):
    """margin_test.py test_phase_crossover_frequencies lists every real-axis crossing; the
    phase crossovers (-180 deg) are those where L(jw) < 0, with GM = 1/|L|; the others
    (L(0) > 0, or the integrator's L(0) = inf) lie right of the origin."""
    m = stability_margins(TransferFunctionModel(case["num"], case["den"]), ControllerGains(kp=1.0))
    gain = np.array(case["gain"])
    negative = gain < 0.0
    tol = {"atol": case["atol"], "rtol": 0.0}
    np.testing.assert_allclose(m.all_phase_crossovers, np.array(case["omega"])[negative], **tol)
    if np.any(negative):
        assert m.gain_margin == pytest.approx(1.0 / abs(gain[negative][0]), abs=case["atol"])
    else:
        assert math.isinf(m.gain_margin)


@pytest.mark.parametrize("case", PC_CASES["mag_phase_omega"], ids=str)
def test_python_control_margin_test_mag_phase_omega(case):
    """margin_test.py test_mag_phase_omega: (gm, pm, wpc, wgc) of 15/(s^3 + 6 s^2 + 11 s + 6)
    by two methods to atol 1.5e-3; here auvdepth against python-control's polynomial
    method, to that atol and to 1e-12 relative."""
    sys = ct.tf(case["num"], case["den"])
    m = stability_margins(sys, ControllerGains(kp=1.0))  # a python-control plant as is
    gm, pm, _, wpc, wgc, _ = ct.stability_margins(sys)
    ours = [
        m.gain_margin,
        m.phase_margin_deg,
        m.phase_crossover_frequency,
        m.gain_crossover_frequency,
    ]
    np.testing.assert_allclose(ours, [gm, pm, wpc, wgc], atol=case["atol"], rtol=0.0)
    np.testing.assert_allclose(ours, [gm, pm, wpc, wgc], rtol=1e-12)


# ------------------------------------------------------------------ margin_warnings


def _sensitivity_peak(kp: float) -> float:
    """sup 1/|1 + L| of kp e^{-s}/s on a dense grid (independent of stability_margins)."""
    w = np.linspace(1e-3, 60.0, 600_001)
    return float(np.max(1.0 / np.abs(1.0 + kp * np.exp(-1j * w) / (1j * w))))


def test_margin_warnings_against_closed_forms_of_p_control_on_an_integrator_with_delay():
    # kp e^{-s}/s: phase crossover at w = pi/2 (closed form), GM = pi/(2 kp); gain
    # crossover at w = kp, PM = pi/2 - kp [rad]
    plant = IPDTModel(1.0, 1.0)
    m = stability_margins(plant, ControllerGains(kp=1.0))  # GM = 1.571 < 2, PM = 32.7 deg
    assert _sensitivity_peak(1.0) > 2.0  # Ms above 2 too
    assert margin_warnings(m) == (
        "gain margin 1.571 is below 2",
        f"maximum sensitivity Ms {m.max_sensitivity:.4g} is above 2",
    )
    assert m.max_sensitivity == pytest.approx(_sensitivity_peak(1.0), rel=1e-6)
    m = stability_margins(plant, ControllerGains(kp=0.5))  # GM = pi, PM = 61.4 deg
    assert _sensitivity_peak(0.5) < 2.0
    assert margin_warnings(m) == ()
    # PM = pi/2 - kp < 30 deg for kp > pi/3 = 1.047 while GM = pi/(2 kp) > 1
    m = stability_margins(plant, ControllerGains(kp=1.2))
    assert "phase margin 21.25 deg is below 30 deg" in margin_warnings(m)
    # stricter bounds, as given
    m = stability_margins(plant, ControllerGains(kp=0.5))
    assert margin_warnings(m, gain_margin=4.0) == ("gain margin 3.142 is below 4",)


def test_margin_warnings_of_an_unstable_loop_say_so_only():
    m = stability_margins(IPDTModel(1.0, 1.0), ControllerGains(kp=2.0))  # GM = pi/4 < 1
    assert not m.stable
    assert margin_warnings(m) == ("the closed loop is unstable",)


def test_a_gain_margin_below_one_is_held_to_the_bound_as_a_gain_reduction():
    # kp/(s - 1): the closed-loop pole 1 - kp is stable for kp > 1; L(0) = -kp is the phase
    # crossover, so GM = 1/kp < 1 (a gain reduction by kp destabilises; closed form)
    from auvdepth.models.transfer import TransferFunctionModel

    plant = TransferFunctionModel(np.array([1.0]), np.array([1.0, -1.0]), 0.0)
    m = stability_margins(plant, ControllerGains(kp=3.0))  # reduction by 3 >= 2: met
    assert m.stable and m.gain_margin == pytest.approx(1.0 / 3.0, rel=1e-12)
    assert margin_warnings(m) == ()
    m = stability_margins(plant, ControllerGains(kp=1.6))  # reduction by 1.6 < 2
    assert m.gain_margin == pytest.approx(0.625, rel=1e-12)
    assert margin_warnings(m) == (
        "gain margin 0.625 is above 1/2 (a gain reduction by the factor 1.6 destabilises "
        "the loop)",
    )
    assert margin_warnings(m, gain_margin=1.5) == ()


def test_a_design_for_exactly_the_bound_meets_it():
    from auvdepth.design.tuning import tune

    # the gain-margin rule gives GM = 2 to rounding (2.0000000000000004 or 1.9999999999999998)
    for am in (2.0, 2.0 * (1 - 1e-12)):
        r = tune("gain-margin", IPDTModel(1.47, 0.5), gain_margin=am)
        assert not any(w.startswith("gain margin") for w in margin_warnings(r.achieved))
