"""Tests of the sampled-data closed-loop simulator, auvdepth.simulation.linear.

Reference values come from closed forms (integrator recursions, first-order step responses,
steady-state offsets of a loop with an integrating plant) and from independent integrators
(scipy's solve_ivp restarted at every input switch; a fine-step simulation on a grid on
which the delay is a whole number of steps, discretised with scipy.signal.cont2discrete).
"""

from __future__ import annotations

import itertools
import json
import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.signal import cont2discrete

from auvdepth.errors import InputError, ModelError, OutputError
from auvdepth.models.controller import ControllerGains
from auvdepth.models.ipdt import IPDTModel
from auvdepth.models.linear import LinearModel
from auvdepth.models.transfer import TransferFunctionModel
from auvdepth.simulation.inputs import LoadDisturbance
from auvdepth.simulation.linear import DEFAULT_SATURATION, simulate
from auvdepth.simulation.metrics import step_metrics
from auvdepth.simulation.zoh import discretize_delayed_zoh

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
# Kadam & Tiwari eq. (18) and Table II (A_m = 2).
K_PAPER, D_PAPER = 1.47, 0.5
PD_PAPER = ControllerGains(kp=0.2236, kd=0.3401)


@pytest.fixture(scope="module")
def vehicle() -> LinearModel:
    return LinearModel(A14, B14, speed=4.11, vehicle="Kadam & Tiwari eq. (14)")


@pytest.fixture(scope="module")
def ipdt() -> IPDTModel:
    return IPDTModel(gain=K_PAPER, dead_time=D_PAPER)


# --------------------------------------------------------------------------- helpers


def solve_ivp_states(A, B, dt, applied, delay=0.0, load=None):
    """States at t_k of x' = A x + B (a(t - delay) + load(t - delay)), x(0) = 0.

    a(t) = applied[k] on [t_k, t_k + dt) (0 before t_0). solve_ivp (DOP853, rtol = atol =
    1e-12) is restarted at every switch of the delayed input, so it never steps across a
    discontinuity.
    """
    n = applied.size
    grid = np.arange(n) * dt
    cuts = set(grid.tolist()) | set((grid + delay).tolist())
    if load is not None:
        cuts.add(load.start_time + delay)
    cuts = np.array(sorted(c for c in cuts if c <= grid[-1] + 1e-12))
    states = np.zeros((n, A.shape[0]))
    x = np.zeros(A.shape[0])
    k_next = 1
    for t0, t1 in itertools.pairwise(cuts):
        if t1 - t0 < 1e-12:
            continue
        j = math.floor(((t0 + t1) / 2 - delay) / dt)
        a = applied[j] if j >= 0 else 0.0

        def rhs(t, xx, a=a):
            d = 0.0 if load is None else float(load.value(t - delay))
            return A @ xx + B * (a + d)

        sol = solve_ivp(rhs, (t0, t1), x, method="DOP853", rtol=1e-12, atol=1e-12)
        x = sol.y[:, -1]
        while k_next < n and abs(grid[k_next] - t1) < 1e-9:
            states[k_next] = x
            k_next += 1
    return states


def pd_sampled(kp, kd, tf, dt, r, y, y_prev, d_prev):
    """The documented sampled PD on the measurement (ramp-invariant derivative filter)."""
    alpha = math.exp(-dt / tf) if tf > 0 else 0.0
    d = alpha * d_prev - kd * (1 - alpha) * (y - y_prev) / dt
    return kp * (r - y) + d, d


def fine_step_depth(A, B, iz, dt, substeps, delay, gains, r, saturation, rate_limit, n):
    """Depth at the coarse samples from a fine-step simulation (step h = dt / substeps).

    The delay is a whole number of fine steps, so it is a plain buffer; the plant is
    discretised with scipy.signal.cont2discrete; the controller and actuator run every
    ``substeps`` fine steps and are held in between. Same sampled-data system as
    :func:`simulate`, computed differently.
    """
    h = dt / substeps
    m = round(delay / h)
    assert abs(m * h - delay) < 1e-12
    nx = A.shape[0]
    phi, gam, *_ = cont2discrete((A, B.reshape(-1, 1), np.eye(nx), np.zeros((nx, 1))), h)
    gam = gam.ravel()
    held = np.zeros(n * substeps + 1)
    x = np.zeros(nx)
    depth = np.zeros(n + 1)
    a_prev = d = 0.0
    y_prev = 0.0
    for k in range(n + 1):
        y = x[iz]
        depth[k] = y
        u, d = pd_sampled(gains.kp, gains.kd, gains.derivative_filter_time, dt, r, y, y_prev, d)
        y_prev = y
        a = min(
            max(u, a_prev - rate_limit * dt, -saturation), a_prev + rate_limit * dt, saturation
        )
        a_prev = a
        if k == n:
            break
        for j in range(k * substeps, (k + 1) * substeps):
            held[j] = a
            x = phi @ x + gam * (held[j - m] if j >= m else 0.0)
    return depth


def delayed_integrator_depth(gain, delay, dt, kp, r, n):
    """Closed-loop P control of K e^{-ds}/s by direct integration of the held input.

    z_{k+1} - z_k = K * sum_j u_j |[t_k - d, t_{k+1} - d] ∩ [t_j, t_{j+1}]|: the exact
    integral of the delayed ZOH signal, with no splitting of the delay into n + f.
    """
    z = np.zeros(n + 1)
    u = np.zeros(n + 1)
    for k in range(n + 1):
        u[k] = kp * (r - z[k])
        if k == n:
            break
        lo, hi = k * dt - delay, (k + 1) * dt - delay
        total = 0.0
        for j in range(max(0, math.floor(lo / dt) - 1), k + 1):
            overlap = min(hi, (j + 1) * dt) - max(lo, j * dt)
            if overlap > 0:
                total += u[j] * overlap
        z[k + 1] = z[k] + gain * total
    return z


# --------------------------------------------------------------------------- discretisation


def test_discretization_of_a_delayed_integrator_splits_the_step():
    # K dt = 0.294 split as (1 - f) and f of the step, f = 0.5 (delay 0.5 = 2.5 dt).
    d = discretize_delayed_zoh([[0.0]], [K_PAPER], dt=0.2, delay=0.5)
    assert (d.delay_steps, d.delay_fraction) == (2, pytest.approx(0.5, abs=1e-12))
    assert d.phi[0, 0] == 1.0
    assert d.gamma0[0] == pytest.approx(K_PAPER * 0.1, rel=1e-14)
    assert d.gamma1[0] == pytest.approx(K_PAPER * 0.1, rel=1e-14)
    assert d.delay == pytest.approx(0.5, rel=1e-14)


def test_delay_on_the_grid_is_a_plain_buffer():
    # 0.3 / 0.1 = 2.9999999999999996 in floating point: still 3 whole samples.
    d = discretize_delayed_zoh(A14, B14, dt=0.1, delay=0.3)
    assert (d.delay_steps, d.delay_fraction) == (3, 0.0)
    assert not np.any(d.gamma1)


@pytest.mark.parametrize("delay", [0.0, 0.37])
def test_discretization_matches_cont2discrete(delay):
    # Independent: scipy.signal.cont2discrete (ZOH) at dt. The two parts of a split step
    # add up to the undelayed Gamma, and phi is e^{A dt} either way.
    dt = 0.1
    phi, gam, *_ = cont2discrete((A14, B14.reshape(-1, 1), np.eye(4), np.zeros((4, 1))), dt)
    d = discretize_delayed_zoh(A14, B14, dt=dt, delay=delay)
    np.testing.assert_allclose(d.phi, phi, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(d.gamma0 + d.gamma1, gam.ravel(), rtol=1e-12, atol=1e-14)


# ------------------------------------------------------------------ independent integrators


def test_delay_free_vehicle_matches_solve_ivp(vehicle):
    # (a) Saturation active (a 5 m step asks for more than 30 deg), so the input is a
    # genuinely nonlinear closed-loop signal; solve_ivp integrates the plant under it.
    res = simulate(vehicle, PD_PAPER, reference=5.0, t_end=8.0, dt=0.05)
    assert res.metrics.time_in_saturation > 0.5
    ref = solve_ivp_states(A14, B14, 0.05, res.stern_plane)
    got = np.column_stack([res.heave_velocity, res.pitch_rate, res.pitch, res.depth])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-8)


def test_delayed_vehicle_with_ramp_load_matches_solve_ivp(vehicle):
    # Fractional extra delay (0.37 s = 3.7 dt) and a ramp load switched on between samples;
    # solve_ivp sees the continuous ramp, the simulator its exact discretisation.
    load = LoadDisturbance.ramp(0.01, start_time=1.23, magnitude=0.02)
    res = simulate(
        vehicle, PD_PAPER, reference=2.0, t_end=6.0, dt=0.1, extra_delay=0.37, disturbance=load
    )
    ref = solve_ivp_states(A14, B14, 0.1, res.stern_plane, delay=0.37, load=load)
    np.testing.assert_allclose(res.depth, ref[:, 3], rtol=0, atol=1e-8)
    np.testing.assert_allclose(res.pitch, ref[:, 2], rtol=0, atol=1e-8)
    np.testing.assert_allclose(res.disturbance, load.value(res.time), rtol=0, atol=0)


@pytest.mark.parametrize("substeps, delay", [(10, 0.37), (2, 0.05)])
def test_fractional_delay_matches_fine_step_simulation(vehicle, substeps, delay):
    # (c) Same sampled-data loop: controller at dt = 0.1 s, delay a multiple of dt/substeps.
    gains = ControllerGains(kp=0.2236, kd=0.3401, derivative_filter_time=0.05)
    sat, rate = math.radians(10.0), math.radians(20.0)
    res = simulate(
        vehicle,
        gains,
        reference=1.5,
        t_end=10.0,
        dt=0.1,
        extra_delay=delay,
        saturation=sat,
        rate_limit=rate,
    )
    assert any("fractional" in m for m in res.messages)
    ref = fine_step_depth(A14, B14, 3, 0.1, substeps, delay, gains, 1.5, sat, rate, 100)
    np.testing.assert_allclose(res.depth, ref, rtol=0, atol=1e-9)


def test_fractional_dead_time_ipdt_matches_fine_step_simulation():
    # IPDT of eq. (18), dead time 0.5 s = 2.5 samples of dt = 0.2 s, vs dt/2 steps.
    gains = ControllerGains(kp=0.2236, kd=0.3401)
    res = simulate(IPDTModel(K_PAPER, 0.5), gains, reference=1.0, t_end=20.0, dt=0.2)
    ref = fine_step_depth(
        np.zeros((1, 1)),
        np.array([K_PAPER]),
        0,
        0.2,
        2,
        0.5,
        gains,
        1.0,
        DEFAULT_SATURATION,
        math.inf,
        100,
    )
    np.testing.assert_allclose(res.depth, ref, rtol=0, atol=1e-9)


def test_transfer_function_plant_matches_state_space(vehicle):
    # Eq. (15) recomputed from eq. (14) (python-control ss2tf); a different realisation of
    # the same input-output map, so the depth agrees to rounding.
    import control

    sys = control.ss2tf(control.ss(A14, B14.reshape(-1, 1), [[0, 0, 0, 1]], 0))
    num, den = sys.num[0][0], sys.den[0][0]
    num = np.where(np.abs(num) < 1e-9, 0.0, num)  # drop the rounding-level s^3 term
    tfm = TransferFunctionModel(num, den, input_delay=0.2)
    a = simulate(tfm, PD_PAPER, t_end=20.0, dt=0.02)
    b = simulate(vehicle, PD_PAPER, t_end=20.0, dt=0.02, extra_delay=0.2)
    assert a.plant_kind == "transfer_function" and a.heave_velocity is None
    np.testing.assert_allclose(a.depth, b.depth, rtol=0, atol=1e-8)


# --------------------------------------------------------------------------- closed forms


def test_open_loop_ipdt_ramp_is_exact():
    # (b) No control; a step load m at t_s (off the grid) through K e^{-ds}/s with d off the
    # grid too: z(t) = K m max(t - t_s - d, 0) at every sample (IPDTModel.step_response).
    plant = IPDTModel(K_PAPER, 0.537)
    load = LoadDisturbance.step(0.1, start_time=0.3333)
    res = simulate(
        plant, ControllerGains(kp=0.0), reference=0.0, t_end=5.0, dt=0.05, disturbance=load
    )
    expected = 0.1 * plant.step_response(res.time - 0.3333)
    np.testing.assert_allclose(res.depth, expected, rtol=1e-12, atol=1e-14)
    assert not np.any(res.stern_plane)


def test_open_loop_ramp_load_gives_a_parabola():
    # z(t) = K rho (t - t_s - d)^2 / 2 for a ramp load rho (t - t_s).
    res = simulate(
        IPDTModel(2.0, 0.25),
        ControllerGains(kp=0.0),
        reference=0.0,
        t_end=3.0,
        dt=0.1,
        disturbance=LoadDisturbance.ramp(0.3, start_time=0.55),
    )
    tau = np.maximum(res.time - 0.8, 0.0)
    np.testing.assert_allclose(res.depth, 2.0 * 0.3 * tau**2 / 2, rtol=1e-12, atol=1e-14)


def test_delay_free_p_control_of_an_integrator_is_geometric():
    # z_{k+1} = z_k + K dt Kp (r - z_k)  =>  z_k = r (1 - (1 - K Kp dt)^k).
    kp, dt, r = 0.8, 0.05, 2.0
    res = simulate(
        IPDTModel(K_PAPER, 0.0),
        ControllerGains(kp=kp),
        reference=r,
        t_end=10.0,
        dt=dt,
        saturation=None,
    )
    k = np.arange(res.time.size)
    np.testing.assert_allclose(
        res.depth, r * (1 - (1 - K_PAPER * kp * dt) ** k), rtol=1e-12, atol=1e-14
    )
    # The linear loop's only non-zero eigenvalue is 1 - K Kp dt.
    assert res.spectral_radius == pytest.approx(1 - K_PAPER * kp * dt, rel=1e-12)


@settings(max_examples=40, deadline=None)
@given(
    gain=st.floats(0.2, 3.0),
    delay=st.floats(0.0, 1.5),
    dt=st.floats(0.02, 0.3),
    kp=st.floats(0.05, 1.0),
)
def test_p_control_of_delayed_integrator_matches_direct_integration(gain, delay, dt, kp):
    # (b) Any delay, on or off the grid: the exact overlap integral of the held input.
    n = 40
    res = simulate(
        IPDTModel(gain, delay),
        ControllerGains(kp=kp),
        reference=1.0,
        t_end=n * dt,
        dt=dt,
        saturation=None,
    )
    ref = delayed_integrator_depth(gain, delay, dt, kp, 1.0, res.time.size - 1)
    scale = max(1.0, float(np.max(np.abs(ref))))
    np.testing.assert_allclose(res.depth, ref, rtol=0, atol=1e-9 * scale)


def test_spectral_radius_matches_characteristic_polynomial():
    # P control of K e^{-n dt s}/s sampled: z^{n+1} - z^n + K Kp dt = 0.
    dt, n, kp = 0.1, 5, 0.9
    res = simulate(IPDTModel(K_PAPER, n * dt), ControllerGains(kp=kp), t_end=1.0, dt=dt)
    roots = np.roots(np.r_[1.0, -1.0, np.zeros(n - 1), K_PAPER * kp * dt])
    assert res.spectral_radius == pytest.approx(np.max(np.abs(roots)), rel=1e-9)


def test_prefilters_are_exact_at_the_samples(ipdt):
    res1 = simulate(ipdt, PD_PAPER, reference=2.0, t_end=10.0, dt=0.1, prefilter_time=1.5)
    np.testing.assert_allclose(
        res1.filtered_reference, 2.0 * (1 - np.exp(-res1.time / 1.5)), rtol=1e-13, atol=1e-15
    )
    res2 = simulate(
        ipdt, PD_PAPER, reference=2.0, t_end=10.0, dt=0.1, prefilter_time=1.5, prefilter_order=2
    )
    tau = res2.time / 1.5
    np.testing.assert_allclose(
        res2.filtered_reference, 2.0 * (1 - (1 + tau) * np.exp(-tau)), rtol=1e-13, atol=1e-15
    )
    np.testing.assert_array_equal(res1.reference, np.full_like(res1.time, 2.0))


def test_command_sequence_switches_on_the_right_samples(ipdt):
    # Fig. 6 style commands; 20 / 0.01 is not exactly 2000 in floating point.
    cmds = [(0.0, 1.0), (20.0, 3.0), (40.0, 2.0)]
    res = simulate(ipdt, PD_PAPER, reference=cmds, t_end=60.0, dt=0.01)
    assert res.reference[1999] == 1.0 and res.reference[2000] == 3.0
    assert res.reference[3999] == 3.0 and res.reference[4000] == 2.0
    # metrics describe the last step, 3 m -> 2 m at 40 s: settles, no overshoot (PD, A_m = 2)
    assert res.metrics.settling_time is not None and res.metrics.settling_time < 20.0
    assert res.metrics.overshoot_percent < 0.5


# --------------------------------------------------------------------------- controller


def test_derivative_on_measurement_has_no_kick(ipdt):
    # (d) At the step the command is Kp r only; on the error it is Kp r + Kd r / dt.
    r, dt = 1.0, 0.01
    res = simulate(ipdt, PD_PAPER, reference=r, t_end=5.0, dt=dt, saturation=None)
    assert res.stern_plane_command[0] == pytest.approx(PD_PAPER.kp * r, rel=1e-15)
    # while the delayed plant has not moved, the command stays at Kp r
    np.testing.assert_allclose(res.stern_plane_command[:50], PD_PAPER.kp * r, rtol=1e-15)
    kick = simulate(
        ipdt, PD_PAPER, reference=r, t_end=5.0, dt=dt, saturation=None, derivative_on="error"
    )
    assert kick.stern_plane_command[0] == pytest.approx(
        PD_PAPER.kp * r + PD_PAPER.kd * r / dt, rel=1e-12
    )


def test_filtered_derivative_kick_is_ramp_invariant(ipdt):
    # With Tf > 0 the kick is Kd r (1 - e^{-dt/Tf}) / dt, then decays by e^{-dt/Tf}.
    gains = ControllerGains(kp=0.2, kd=0.3, derivative_filter_time=0.1)
    dt, r = 0.02, 1.0
    res = simulate(
        ipdt, gains, reference=r, t_end=0.2, dt=dt, saturation=None, derivative_on="error"
    )
    alpha = math.exp(-dt / 0.1)
    d0 = 0.3 * r * (1 - alpha) / dt
    expected = 0.2 * r + d0 * alpha ** np.arange(10)  # plant still inside its dead time
    np.testing.assert_allclose(res.stern_plane_command[:10], expected, rtol=1e-12)


def test_anti_windup_is_inert_without_limits(ipdt):
    gains = ControllerGains(kp=0.2236, ki=0.02, kd=0.3401)
    runs = [
        simulate(ipdt, gains, t_end=30.0, dt=0.05, saturation=None, anti_windup=aw)
        for aw in ("back_calculation", "conditional", "none")
    ]
    for other in runs[1:]:
        np.testing.assert_array_equal(runs[0].depth, other.depth)


def test_anti_windup_reduces_overshoot_after_saturation(ipdt):
    # A 10 m step with +-5 deg travel saturates for a long time; the plain integrator winds
    # up and overshoots much more.
    gains = ControllerGains(kp=0.2236, ki=0.02, kd=0.3401)
    kw = dict(reference=10.0, t_end=200.0, dt=0.05, saturation=math.radians(5))
    plain = simulate(ipdt, gains, anti_windup="none", **kw).metrics.overshoot_percent
    back = simulate(ipdt, gains, anti_windup="back_calculation", **kw).metrics.overshoot_percent
    cond = simulate(ipdt, gains, anti_windup="conditional", **kw).metrics.overshoot_percent
    assert plain > 2 * back and plain > 2 * cond


# --------------------------------------------------------------------------- actuator


def test_saturation_and_rate_limit_are_respected(vehicle):
    # (e)
    sat, rate, dt = math.radians(15), math.radians(10), 0.05
    res = simulate(
        vehicle, PD_PAPER, reference=5.0, t_end=30.0, dt=dt, saturation=sat, rate_limit=rate
    )
    a = res.stern_plane
    assert np.max(np.abs(a)) <= sat * (1 + 1e-15)
    assert np.max(np.abs(np.diff(np.r_[0.0, a]))) <= rate * dt * (1 + 1e-12)
    assert np.max(np.abs(res.stern_plane_command)) > sat  # the command itself is not clipped
    assert res.metrics.peak_stern_plane == pytest.approx(sat, rel=1e-12)
    assert res.metrics.peak_stern_plane_deg == pytest.approx(15.0, rel=1e-12)
    assert res.metrics.time_in_saturation > 1.0


def test_actuator_lag_is_its_exact_zoh_equivalent(ipdt):
    # Without limits: a_k = a_{k-1} + (1 - e^{-dt/Ta}) (u_k - a_{k-1}).
    dt, ta = 0.05, 0.2
    res = simulate(ipdt, PD_PAPER, t_end=10.0, dt=dt, saturation=None, actuator_time_constant=ta)
    beta = 1 - math.exp(-dt / ta)
    a, u = res.stern_plane, res.stern_plane_command
    np.testing.assert_allclose(a[1:], a[:-1] + beta * (u[1:] - a[:-1]), rtol=1e-13, atol=1e-15)
    assert a[0] == pytest.approx(beta * u[0], rel=1e-15)


def test_lagged_actuator_with_limits_stays_inside_them(vehicle):
    sat, rate, dt = math.radians(10), math.radians(5), 0.05
    res = simulate(
        vehicle,
        PD_PAPER,
        reference=4.0,
        t_end=20.0,
        dt=dt,
        saturation=sat,
        rate_limit=rate,
        actuator_time_constant=0.3,
    )
    assert np.max(np.abs(res.stern_plane)) <= sat * (1 + 1e-15)
    assert np.max(np.abs(np.diff(np.r_[0.0, res.stern_plane]))) <= rate * dt * (1 + 1e-12)


# --------------------------------------------------------------------------- divergence


@pytest.mark.parametrize(
    "gains",
    [
        ControllerGains(kp=0.2236, kd=1.0),  # K Kd = 1.47 > 1 with a dead time
        ControllerGains(kp=5.0),  # far past the ultimate gain
        ControllerGains(kp=1e300, ki=1e300, kd=1e300),
    ],  # overflows in one step
)
def test_unstable_loop_is_stopped_and_flagged_without_warnings(ipdt, gains):
    # (f)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = simulate(ipdt, gains, t_end=1000.0, dt=0.01, saturation=None)
        json.dumps(res.to_dict(), allow_nan=False)
    assert res.diverged
    assert res.loop_stable is False
    assert any("diverged" in m for m in res.messages)
    assert res.time[-1] < 1000.0
    assert np.all(np.isfinite(res.depth)) and np.max(np.abs(res.depth)) <= 1e6
    assert res.depth.size == res.stern_plane.size == res.time.size
    assert res.metrics.settling_time is None


def test_unstable_loop_with_saturation_is_flagged_but_bounded(ipdt):
    # The saturated loop oscillates in a bounded limit cycle: not diverged, but flagged.
    res = simulate(ipdt, ControllerGains(kp=5.0), t_end=60.0, dt=0.01)
    assert not res.diverged and res.loop_stable is False
    assert any("not asymptotically stable" in m for m in res.messages)


# --------------------------------------------------------------------------- disturbances


@pytest.mark.parametrize("plant_name", ["ipdt", "vehicle"])
def test_pd_settles_with_load_offset(plant_name, request):
    # (h) At rest the plant input a + d_u is 0 (integrating plant), and a = Kp e, so
    # e = r - z = -d_u / Kp: the vehicle sits d_u / Kp deeper.
    plant = request.getfixturevalue(plant_name)
    du = math.radians(2.0)
    res = simulate(
        plant,
        PD_PAPER,
        reference=1.0,
        t_end=250.0,
        dt=0.02,
        disturbance=LoadDisturbance.constant(du),
    )
    assert res.metrics.steady_state_error == pytest.approx(-du / PD_PAPER.kp, abs=1e-6)
    assert res.stern_plane[-1] == pytest.approx(-du, abs=1e-7)


@pytest.mark.parametrize("plant_name", ["ipdt", "vehicle"])
def test_integral_action_removes_load_offset(plant_name, request):
    plant = request.getfixturevalue(plant_name)
    gains = ControllerGains(kp=0.2236, ki=0.02, kd=0.3401)
    load = LoadDisturbance.step(math.radians(2.0), start_time=50.0)
    res = simulate(plant, gains, reference=1.0, t_end=400.0, dt=0.02, disturbance=load)
    assert res.metrics.steady_state_error == pytest.approx(0.0, abs=1e-6)
    assert res.metrics.recovery_time is not None and 0.0 < res.metrics.recovery_time < 300.0


def test_pid_with_ramp_load_has_constant_error(ipdt):
    # Ramp load rho t: the integral must supply -rho t, so Ki e = -rho at steady state.
    gains = ControllerGains(kp=0.2236, ki=0.02, kd=0.3401)
    rho = math.radians(0.01)
    res = simulate(
        ipdt,
        gains,
        reference=1.0,
        t_end=500.0,
        dt=0.05,
        disturbance=LoadDisturbance.ramp(rho, start_time=10.0),
    )
    assert res.metrics.steady_state_error == pytest.approx(-rho / gains.ki, rel=1e-5)


def test_pd_with_ramp_load_drifts_at_rho_over_kp(ipdt):
    # PD: Kp e = -d(t) at quasi-steady state, so de/dt = -rho / Kp.
    rho = math.radians(0.01)
    res = simulate(
        ipdt, PD_PAPER, reference=1.0, t_end=200.0, dt=0.05, disturbance=LoadDisturbance.ramp(rho)
    )
    e = res.reference - res.depth
    slope = (e[-1] - e[-201]) / (res.time[-1] - res.time[-201])
    assert slope == pytest.approx(-rho / PD_PAPER.kp, rel=1e-6)


def test_load_disturbance_values():
    assert LoadDisturbance.constant(0.1).value([0.0, 5.0]).tolist() == [0.1, 0.1]
    assert LoadDisturbance.step(0.1, 2.0).value([1.9, 2.0]).tolist() == [0.0, 0.1]
    np.testing.assert_allclose(
        LoadDisturbance.ramp(0.5, 1.0, 0.1).value([0.5, 3.0]), [0.0, 1.1], rtol=1e-15
    )
    assert LoadDisturbance.ramp(0.5, 1.0).to_dict()["kind"] == "ramp"


# --------------------------------------------------------------------------- metrics


def test_first_order_metrics():
    # (g) y = 1 - e^{-t/tau}: rise (10-90 %) tau ln 9, 2 % settling tau ln 50, no overshoot,
    # IAE tau (1 - e^{-T/tau}), ISE tau/2 (1 - e^{-2T/tau}). Linear interpolation of a
    # crossing errs by at most dt^2 / (8 tau) e^{dt/tau}; the trapezoid rule by
    # T dt^2 / (12 tau^2) in the IAE.
    tau, dt, T = 2.0, 0.05, 40.0
    t = np.arange(0.0, T + dt / 2, dt)
    m = step_metrics(t, np.ones_like(t), 1 - np.exp(-t / tau))
    tol = dt**2 / (8 * tau) * math.exp(dt / tau)
    assert m.rise_time == pytest.approx(tau * math.log(9), abs=2 * tol)
    assert m.settling_time == pytest.approx(tau * math.log(50), abs=tol)
    assert m.overshoot_percent == 0.0
    assert m.iae == pytest.approx(tau * (1 - math.exp(-T / tau)), abs=T * dt**2 / (12 * tau**2))
    assert m.ise == pytest.approx(tau / 2 * (1 - math.exp(-2 * T / tau)), abs=T * dt**2 / tau**2)
    assert m.steady_state_error == pytest.approx(math.exp(-T / tau), rel=1e-12)


def test_second_order_overshoot():
    # Underdamped step response: overshoot 100 exp(-pi zeta / sqrt(1 - zeta^2)) %; the
    # sampled peak is low by at most max|y''| dt^2 / 8 = wn^2 dt^2 / 8.
    zeta, wn, dt = 0.3, 1.0, 0.01
    t = np.arange(0.0, 60.0, dt)
    wd = wn * math.sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * t) * (
        np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)
    )
    m = step_metrics(t, 2 * np.ones_like(t), 2 * y)
    expected = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert m.overshoot_percent == pytest.approx(expected, abs=100 * wn**2 * dt**2 / 8)


def test_metrics_of_a_later_step_and_saturation_time():
    t = np.arange(6.0)
    r = np.array([0.0, 0.0, 1.0, 1.0, 1.0, 1.0])
    y = np.array([0.0, 0.0, 0.0, 0.5, 1.0, 1.0])
    a = np.array([0.0, 0.3, 0.3, 0.15, -0.3, -0.3])
    m = step_metrics(t, r, y, stern_plane=a, saturation=0.3)
    assert m.rise_time == pytest.approx(1.6)  # 10 % at 2.2 s, 90 % at 3.8 s
    assert m.settling_time == pytest.approx(2.0 - 0.02 / 0.5)  # band entered at 3.96 s
    # held intervals at the limit: [1, 2), [2, 3), [4, 5) -> 3 s (the last sample holds none)
    assert m.time_in_saturation == pytest.approx(3.0)
    assert m.peak_stern_plane == pytest.approx(0.3)


def test_unsettled_record_gives_none_and_clean_json():
    t = np.linspace(0.0, 1.0, 11)
    m = step_metrics(t, np.ones_like(t), 0.5 * t)
    assert m.settling_time is None and m.rise_time is None
    d = m.to_dict()
    assert d["settling_time"] is None and d["peak_stern_plane_deg"] is None
    json.dumps(d, allow_nan=False)


def test_recovery_time_of_an_exponential_disturbance_response():
    # dev = e^{-(t - 10)/tau} after 10 s: stays within 2 % of its peak after tau ln 50.
    tau = 3.0
    t = np.arange(0.0, 100.0, 0.01)
    y = np.where(t >= 10.0, np.exp(-(t - 10.0) / tau), 0.0)
    m = step_metrics(t, np.zeros_like(t), y, disturbance_time=10.0)
    assert m.recovery_time == pytest.approx(tau * math.log(50), abs=1e-4)


@pytest.mark.parametrize(
    ("reference", "load"),
    [
        (1.0, None),  # a step at t = 0
        ([(0.0, 0.0), (2.0, 5.0)], LoadDisturbance("step", 0.02, start_time=45.0)),
        ([(0.0, 0.0), (20.0, 2.0)], LoadDisturbance("step", 0.02, start_time=8.0)),
        (20.0, LoadDisturbance("constant", 0.01)),  # saturating, a load from the start
    ],
)
def test_streamed_metrics_equal_those_of_the_record(vehicle, reference, load):
    # simulate() takes its metrics from the loop's stream; step_metrics() measures the
    # stored record with the same law: the same numbers, bit for bit. A load after the
    # step ends the record of the rise, settling and overshoot: those equal step_metrics
    # of the record before the load.
    res = simulate(vehicle, PD_PAPER, reference=reference, disturbance=load, t_end=60.0)
    assert not res.diverged
    start = None if load is None else load.start_time
    rec = step_metrics(
        res.time, res.reference, res.depth, stern_plane=res.stern_plane,
        saturation=DEFAULT_SATURATION, disturbance_time=start,
    )  # fmt: skip
    assert res.metrics == rec
    if isinstance(reference, list) and load.start_time > reference[-1][0]:
        kd = int(np.searchsorted(res.time, load.start_time - 1e-9))
        before = step_metrics(res.time[:kd], res.reference[:kd], res.depth[:kd])
        assert res.metrics.rise_time == before.rise_time
        assert res.metrics.overshoot_percent == before.overshoot_percent
        assert res.metrics.settling_time == before.settling_time


def test_paper_gain_margin_ordering_makes_response_sluggish(ipdt):
    # Kadam & Tiwari, Sec. IV / Fig. 4: a larger gain margin A_m gives a slower response.
    # Gains as printed in Table II.
    rise = [
        simulate(ipdt, ControllerGains(kp=kp, kd=0.3401), t_end=80.0, dt=0.01).metrics.rise_time
        for kp in (0.4472, 0.2236, 0.1491)
    ]
    assert rise[0] < rise[1] < rise[2]


# --------------------------------------------------------------------------- result object


def test_result_series_csv_and_json(vehicle, ipdt, tmp_path):
    res = simulate(vehicle, PD_PAPER, t_end=2.0, dt=0.5)
    text = res.to_csv()
    lines = text.splitlines()
    assert lines[0] == (
        "time,reference,depth,stern_plane_deg,heave_velocity,pitch_deg,pitch_rate_deg_s"
    )
    first = [float(v) for v in lines[1].split(",")]
    assert first[3] == pytest.approx(math.degrees(PD_PAPER.kp), rel=1e-9)
    assert len(lines) == 1 + res.time.size
    path = tmp_path / "run.csv"
    res.write_csv(path)
    assert path.read_text() == text
    simple = simulate(ipdt, PD_PAPER, t_end=2.0, dt=0.5)
    assert simple.to_csv().splitlines()[0] == "time,reference,depth,stern_plane_deg"
    assert simple.heave_velocity is None and simple.pitch is None and simple.pitch_rate is None
    d = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    assert d["plant_kind"] == "linear" and d["metrics"]["iae"] > 0
    with pytest.raises(ValueError):
        res.depth[0] = 1.0  # read-only series
    with pytest.raises(OutputError, match="cannot write"):
        res.write_csv(tmp_path / "missing-dir" / "run.csv")


def test_grid_and_delay_messages(ipdt):
    res = simulate(ipdt, PD_PAPER, t_end=1.05, dt=0.1)
    assert res.time[-1] == pytest.approx(1.0)
    assert any("not a multiple" in m for m in res.messages)
    late = simulate(ipdt, PD_PAPER, reference=[(0.0, 1.0), (5.0, 2.0)], t_end=1.0, dt=0.1)
    assert any("ignored" in m for m in late.messages)


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"t_end": 0.0}, "t_end must be > 0"),
        ({"t_end": -1.0}, "t_end must be > 0"),
        ({"dt": 0.0}, "dt must be > 0"),
        ({"dt": -0.01}, "dt must be > 0"),
        ({"dt": 20.0}, "longer than t_end"),
        ({"dt": 1e-7}, "exceeds"),
        ({"saturation": 0.0}, "saturation must be > 0"),
        ({"saturation": -0.5}, "saturation must be > 0"),
        ({"rate_limit": 0.0}, "rate_limit must be > 0"),
        ({"extra_delay": -0.1}, "non-causal"),
        ({"actuator_time_constant": -1.0}, "actuator_time_constant"),
        ({"derivative_on": "setpoint"}, "derivative_on"),
        ({"anti_windup": "clamp"}, "anti_windup"),
        ({"prefilter_time": 0.0}, "prefilter_time"),
        ({"prefilter_order": 3}, "prefilter_order"),
        ({"reference": []}, "empty"),
        ({"reference": [(5.0, 1.0), (2.0, 2.0)]}, "increasing"),
        ({"reference": "deep"}, "sequence of"),
        ({"reference": math.nan}, "finite"),
        ({"disturbance": 0.1}, "LoadDisturbance"),
    ],
)
def test_bad_input_raises_input_error(ipdt, kwargs, match):
    # (i)
    args = {"t_end": 10.0, "dt": 0.01} | kwargs
    with pytest.raises(InputError, match=match):
        simulate(ipdt, PD_PAPER, **args)


def test_bad_disturbances_and_plants():
    with pytest.raises(InputError, match="kind"):
        LoadDisturbance("impulse", 0.1)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="kind='step'"):
        LoadDisturbance("constant", 0.1, start_time=2.0)
    with pytest.raises(InputError, match="ramp_rate"):
        LoadDisturbance("step", 0.1, ramp_rate=0.1)
    with pytest.raises(InputError, match="plant must be"):
        simulate("ipdt", PD_PAPER, t_end=1.0, dt=0.1)  # type: ignore[arg-type]
    with pytest.raises(ModelError, match="strictly proper"):
        simulate(TransferFunctionModel([1.0, 1.0], [1.0, 2.0]), PD_PAPER, t_end=1.0, dt=0.1)
    with pytest.raises(InputError, match="tracking_time"):
        simulate(IPDTModel(1.0, 0.1), ControllerGains(kp=0.0, ki=0.1), t_end=1.0, dt=0.1)


def test_no_limit_options_accept_none_and_inf(ipdt):
    a = simulate(ipdt, PD_PAPER, reference=20.0, t_end=5.0, dt=0.1, saturation=None)
    b = simulate(ipdt, PD_PAPER, reference=20.0, t_end=5.0, dt=0.1, saturation=math.inf)
    np.testing.assert_array_equal(a.stern_plane, b.stern_plane)
    assert a.metrics.time_in_saturation is None
    assert a.stern_plane[0] == pytest.approx(20.0 * PD_PAPER.kp)
