"""The cascade depth autopilot: the law in every simulator, its margins at each break point
and its design by successive loop closure, each against an independent method."""

from __future__ import annotations

import math
import warnings

import control
import numpy as np
import pytest
import scipy.signal

from auvdepth.analysis.cascade import (
    BreakPointMargins,
    break_point_warnings,
    cascade_margins,
    cascade_warnings,
    inner_loop,
    response_margins,
    stern_plane_loop,
)
from auvdepth.analysis.frequency import loop_frequency_response, stability_margins
from auvdepth.design.cascade import design_cascade, exact_margin_inner, pole_placement_inner
from auvdepth.errors import InputError
from auvdepth.models.controller import CascadeGains, ControllerGains
from auvdepth.models.linear import build_linear_model
from auvdepth.models.vehicle import load_vehicle
from auvdepth.simulation.batch import simulate_batch
from auvdepth.simulation.linear import simulate
from auvdepth.simulation.nonlinear import simulate_nonlinear
from auvdepth.simulation.zoh import discretize_delayed_zoh

REMUS = build_linear_model(load_vehicle("remus-100"))
# an inner PD and outer PD that stabilise REMUS 100 (a design of design_cascade, rounded)
CASCADE = CascadeGains(ControllerGains(kp=-1.2, kd=-0.15), ControllerGains(kp=-9.0, kd=-3.0))
UNIT = ControllerGains(kp=1.0)
PADE_ORDER = 10


def _pade_loop(tf, delay):
    num, den = control.pade(delay, PADE_ORDER)
    return control.tf(tf.num, tf.den) * control.tf(num, den)


@pytest.mark.parametrize("delay", [0.0, 0.1, 0.3])
def test_stern_plane_margins_match_python_control_with_pade(delay):
    loop = stern_plane_loop(REMUS, CASCADE, input_delay=delay)
    ours = stability_margins(loop, UNIT)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # python-control warns about the unstable open loop
        gm, pm, wpc, wgc = control.margin(_pade_loop(loop, delay) if delay else
                                              control.tf(loop.num, loop.den))  # fmt: skip
    # Pade-10 of e^{-ds} is exact to ~1e-12 in phase below 10 rad/s for d <= 0.3 s
    assert ours.phase_margin_deg == pytest.approx(pm, rel=1e-6)
    assert ours.gain_crossover_frequency == pytest.approx(wgc, rel=1e-6)
    assert ours.gain_margin == pytest.approx(gm, rel=1e-6)
    assert ours.phase_crossover_frequency == pytest.approx(wpc, rel=1e-6)


@pytest.mark.parametrize("scale", [0.3, 1.0, 4.0, 8.0])
def test_stability_verdict_matches_closed_loop_poles_with_pade(scale):
    delay = 0.2
    gains = CascadeGains(
        ControllerGains(kp=scale * CASCADE.outer.kp, kd=scale * CASCADE.outer.kd), CASCADE.inner
    )
    m = cascade_margins(REMUS, gains, input_delay=delay)
    closed = control.feedback(_pade_loop(stern_plane_loop(REMUS, gains, input_delay=delay), delay))
    poles = control.poles(closed)
    assert m.stable == bool(np.all(poles.real < 0.0)), (scale, np.max(poles.real))


def test_response_margins_agree_with_the_exact_rational_path():
    loop = stern_plane_loop(REMUS, CASCADE, input_delay=0.1)
    exact = stability_margins(loop, UNIT)
    grid = response_margins(lambda s: loop_frequency_response(loop, UNIT, np.imag(s)))
    assert grid.phase_margin == pytest.approx(exact.phase_margin, rel=1e-8)
    assert grid.delay_margin == pytest.approx(exact.delay_margin, rel=1e-8)
    assert grid.gain_crossover == pytest.approx(exact.gain_crossover_frequency, rel=1e-8)
    # the upper gain margin (exact's gain_margin is the lower one of a conditionally stable loop)
    w = np.array([x for x in exact.all_phase_crossovers if x > 0])
    upper = min(g for g in 1.0 / np.abs(loop_frequency_response(loop, UNIT, w)) if g > 1.0)
    assert grid.gain_margin == pytest.approx(upper, rel=1e-8)


def test_cascade_linear_run_matches_scipy_dlsim_on_the_assembled_loop():
    dt, t_end = 0.05, 30.0
    gains = CascadeGains(CASCADE.outer, CASCADE.inner, pitch_limit=None)
    res = simulate(REMUS, gains, t_end=t_end, dt=dt, reference=1.0, saturation=None)
    d = discretize_delayed_zoh(REMUS.A, REMUS.B, dt)
    # state [w, q, theta, z, z_{k-1}]; u = kp_i (theta_c - theta) - kd_i q with
    # theta_c = kp_o (r - z) + kd_o (z_{k-1} - z)/dt (the backward difference of -z)
    kpo, kdo, kpi, kdi = gains.outer.kp, gains.outer.kd, gains.inner.kp, gains.inner.kd
    k_x = np.array([0.0, -kdi, -kpi, -kpi * (kpo + kdo / dt), kpi * kdo / dt])
    k_r = kpi * kpo
    a = np.zeros((5, 5))
    a[:4, :4] = d.phi
    a[:4] += np.outer(d.gamma0, k_x)
    a[4, 3] = 1.0
    b = np.append(d.gamma0 * k_r, 0.0).reshape(5, 1)
    c = np.array([[0.0, 0.0, 0.0, 1.0, 0.0]])
    n = res.time.size
    _, y, _ = scipy.signal.dlsim((a, b, c, np.zeros((1, 1)), dt), np.ones(n))
    np.testing.assert_allclose(res.depth, y[:, 0], rtol=0, atol=1e-10)
    assert res.loop_stable and abs(res.depth[-1] - 1.0) < 0.02
    # the recorded pitch command is the outer law on the recorded depth
    z = res.depth
    z_prev = np.concatenate([[0.0], z[:-1]])
    assert res.pitch_command is not None
    np.testing.assert_allclose(
        res.pitch_command, kpo * (1.0 - z) + kdo * (z_prev - z) / dt, rtol=0, atol=1e-12
    )
    limited = simulate(REMUS, CASCADE, t_end=t_end, dt=dt, reference=1.0, saturation=None)
    assert np.max(np.abs(limited.pitch_command)) == pytest.approx(CASCADE.pitch_limit)
    single = simulate(REMUS, ControllerGains(kp=0.1), t_end=1.0, dt=dt)
    assert single.pitch_command is None


def test_nonlinear_cascade_matches_a_fine_step_integrator():
    kw = {"t_end": 30.0, "dt": 0.02, "reference": 0.3}  # the plane stays inside its limits
    rk4 = simulate_nonlinear("remus-100", CASCADE, method="rk4", **kw)
    ref = simulate_nonlinear("remus-100", CASCADE, method="solve_ivp", **kw)
    assert not rk4.diverged
    # the same sampled law; RK4's global error at dt = 0.02 s is ~1e-6 m here (O(dt^4))
    np.testing.assert_allclose(rk4.depth, ref.depth, rtol=0, atol=5e-6)
    np.testing.assert_allclose(rk4.stern_plane, ref.stern_plane, rtol=0, atol=5e-6)
    assert np.max(np.abs(rk4.stern_plane)) <= math.radians(13.6)  # the vehicle's servo


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_batch_lane_is_one_simulate_run_with_limits_active(backend):
    if backend == "numba":
        pytest.importorskip("numba")
    kw = {"t_end": 40.0, "dt": 0.02, "reference": 5.0, "saturation": None}
    gains = CascadeGains(
        ControllerGains(kp=-1.2, ki=-0.01, kd=-0.15),
        ControllerGains(kp=-9.0, ki=-0.2, kd=-3.0),
        pitch_limit=math.radians(20.0),
    )
    one = simulate(REMUS, gains, **kw)
    batch = simulate_batch([REMUS, REMUS], gains, keep=[1], backend=backend, **kw)
    np.testing.assert_allclose(batch.depth[0], one.depth, rtol=0, atol=1e-12)
    np.testing.assert_allclose(batch.stern_plane[0], one.stern_plane, rtol=0, atol=1e-12)
    assert not one.diverged
    th = one.pitch  # the pitch-command limit acts (the pitch overshoots it a little)
    assert th is not None and -math.radians(25.0) < np.min(th) < -math.radians(18.0)


def test_cascade_needs_the_pitch_states():
    from auvdepth.models.ipdt import PAPER_IPDT

    with pytest.raises(InputError, match="feeds back pitch and pitch rate"):
        simulate(PAPER_IPDT, CASCADE, t_end=10.0, dt=0.1)
    with pytest.raises(InputError, match="pitch states"):
        simulate_batch([PAPER_IPDT], CASCADE, t_end=10.0, dt=0.1, backend="numpy")
    with pytest.raises(InputError, match="derivative_filter_time = 0"):
        CascadeGains(ControllerGains(kp=1.0), ControllerGains(1.0, 0.0, 1.0, 0.1))
    with pytest.raises(InputError, match="pitch_limit"):
        CascadeGains(ControllerGains(kp=1.0), ControllerGains(1.0), math.radians(95.0))


def test_pole_placement_places_the_pitch_poles():
    wn, zeta = 1.5, 0.7
    g = pole_placement_inner(REMUS, wn, zeta)
    m_q, m_theta, m_delta = REMUS.A[1, 1], REMUS.A[1, 2], REMUS.B[1]
    # theta'' = M_q q + M_theta theta + M_delta (kp (theta_c - theta) - kd q)
    a = np.array([[0.0, 1.0], [m_theta - m_delta * g.kp, m_q - m_delta * g.kd]])
    poles = np.sort_complex(np.linalg.eigvals(a))
    want = np.sort_complex(np.roots([1.0, 2.0 * zeta * wn, wn * wn]))
    np.testing.assert_allclose(poles, want, rtol=1e-12)


def test_exact_margin_inner_designs_meet_their_phase_margin_exactly():
    candidates = exact_margin_inner(REMUS, math.radians(50.0), input_delay=0.1)
    plant = inner_loop(REMUS, CascadeGains(ControllerGains(0.0), UNIT), input_delay=0.1)
    for g in candidates[:: max(1, len(candidates) // 5)]:
        m = stability_margins(plant, g)
        assert m.stable and m.phase_margin_deg == pytest.approx(50.0, abs=1e-9)


def test_design_stabilises_remus_and_reports_each_break_point():
    d = design_cascade(REMUS, input_delay=0.1)
    m = d.margins
    assert m.stable and m.bandwidth_ratio >= 3.0
    assert m.pitch_command is not None and m.pitch_command.gain_margin > 1.0
    assert 0.0 < m.stern_plane.delay_margin < math.inf
    # the delay margin at the stern plane is the latency the loop survives: just beyond, not
    extra = m.stern_plane.delay_margin
    assert cascade_margins(REMUS, d.gains, input_delay=0.1 + 0.98 * extra).stable
    assert not cascade_margins(REMUS, d.gains, input_delay=0.1 + 1.02 * extra).stable
    assert "IPDT K" in d.notes[1] and d.to_dict()["structure"] == "cascade"


def test_cascade_warnings_name_each_break_point_short_of_the_common_bounds():
    from auvdepth.analysis.frequency import margin_warnings

    servo = load_vehicle("remus-100").servo
    kw = {"pitch_limit": math.radians(15.0), "travel_limit": servo.travel_limit}
    # Am = 6 (the one design_cascade ranks best, `auvdepth tune --vehicle remus-100`): GM at
    # the stern plane 0.636 (a gain reduction by 1.57 < 2 destabilises), the inner loop's
    # 0.492 (by 2.03 >= 2: met, as exact_margin_inner requires)
    m = design_cascade(REMUS, gain_margin=6.0, **kw).margins
    assert m.stern_plane.gain_margin == pytest.approx(0.636, abs=5e-4)
    assert m.inner.gain_margin == pytest.approx(0.492, abs=5e-4)
    assert cascade_warnings(m) == tuple(
        f"stern plane: {w}" for w in margin_warnings(m.stern_plane)
    )
    assert len(cascade_warnings(m)) == 1 and "factor 1.572" in cascade_warnings(m)[0]
    # Am = 2: a fast outer loop, GM 1.19 and PM 8.7 deg at the pitch command, loops 2.06 apart
    m = design_cascade(REMUS, gain_margin=2.0, **kw).margins
    found = cascade_warnings(m)
    assert "pitch command: gain margin 1.187 is below 2" in found
    assert "pitch command: phase margin 8.66 deg is below 30 deg" in found
    assert found[-1] == (
        "bandwidth separation w_c inner / w_c outer = 2.06 is below 3: the loops interact"
    )
    # the bounds themselves are met (a design for exactly them)
    at = BreakPointMargins(2.0, math.radians(30.0), 1.0, 1.0, 2.0)
    assert break_point_warnings(at) == ()
    assert break_point_warnings(at, gain_margin=2.5, phase_margin=math.radians(31.0)) == (
        "gain margin 2 is below 2.5",
        "phase margin 30 deg is below 31 deg",
    )


def test_outer_ipdt_model_is_the_ramp_asymptote_of_a_simulated_pitch_step():
    """A constant pitch command into the closed inner loop (an outer P of 1e-6 rad/m on a
    1e4 m command: theta_c = 0.01 rad, drifting by 1e-6 z): z(t) -> K theta_c (t - d)."""
    from auvdepth.design.cascade import outer_ipdt_model

    ipdt, sign = outer_ipdt_model(REMUS, CASCADE)
    probe = CascadeGains(ControllerGains(kp=1e-6), CASCADE.inner, pitch_limit=None)
    res = simulate(REMUS, probe, t_end=200.0, dt=0.01, reference=1e4, saturation=None)
    theta_c = 1e-6 * (1e4 - res.depth)
    slope = np.gradient(res.depth, res.time)[-1000:] / theta_c[-1000:]
    assert sign * ipdt.gain == pytest.approx(float(np.mean(slope)), rel=2e-3)
    t, z = res.time[-1], res.depth[-1]
    assert t - z / (sign * ipdt.gain * float(np.mean(theta_c[-1000:]))) == pytest.approx(
        ipdt.dead_time, abs=0.05
    )


def _nonlinear_steps(name, gains):
    out = {}
    for step in (1.0, 20.0):
        r = simulate_nonlinear(name, gains, t_end=300.0, dt=0.02, reference=step)
        tail = r.time > r.time[-1] - 50.0  # the last 50 s
        out[step] = (r, float(np.ptp(r.stern_plane[tail])))
    return out


@pytest.mark.parametrize("name", ["remus-100", "kadam-tiwari", "dsrv", "nps-auv-ii"])
def test_every_preset_gets_a_cascade_that_settles_on_the_nonlinear_vehicle(name):
    """1 m: settled within 2 %; 20 m: no sustained limit cycle at the travel limit (the plane
    at rest over the last 50 s), both on the nonlinear model with the vehicle's servo."""
    vehicle = load_vehicle(name)
    d = design_cascade(
        build_linear_model(vehicle),
        pitch_limit=math.radians(15.0),
        travel_limit=vehicle.servo.travel_limit,
        actuator_time_constant=vehicle.servo.time_constant,
    )
    assert d.margins.stable
    runs = _nonlinear_steps(name, d.gains)
    small, _ = runs[1.0]
    assert not small.diverged and small.metrics.settling_time is not None
    assert abs(small.depth[-1] - 1.0) < 0.02
    large, swing = runs[20.0]
    assert not large.diverged and abs(large.depth[-1] - 20.0) < 0.4
    assert swing < math.radians(0.1), math.degrees(swing)


def test_on_remus_the_exact_margin_inner_loop_beats_pole_placement():
    """The comparison of the two inner rules on Prestero's REMUS 100, each with its own best
    crossover / natural frequency: delay margin at the stern plane and 1 m settling time on
    the nonlinear vehicle (exact-margin 0.575 s and 14.5 s, pole-placement 0.181 s and
    36.6 s when written)."""
    vehicle = load_vehicle("remus-100")
    rows = {}
    for rule in ("exact-margin", "pole-placement"):
        d = design_cascade(
            REMUS, inner_rule=rule, pitch_limit=math.radians(15.0),
            travel_limit=vehicle.servo.travel_limit,
        )  # fmt: skip
        r = simulate_nonlinear("remus-100", d.gains, t_end=300.0, dt=0.02, reference=1.0)
        rows[rule] = (d.margins.stern_plane.delay_margin, r.metrics.settling_time)
    (dm_e, ts_e), (dm_p, ts_p) = rows["exact-margin"], rows["pole-placement"]
    better = dm_e > dm_p or ts_e < ts_p
    assert better and dm_e >= 0.9 * dm_p and ts_e <= 1.1 * ts_p, rows


def test_robustness_of_a_cascade_margins_are_those_at_the_stern_plane():
    from auvdepth.models.linear import LinearModel
    from auvdepth.studies.robustness import robustness_study

    r = robustness_study("remus-100", None, gains=CASCADE, samples=6, spread=0.2,
                         t_end=20.0, dt=0.02, backend="numpy", keep=0)  # fmt: skip
    plants, speed = r.settings.plants(0, 6)
    for i in range(6):
        model = LinearModel(plants.A[i], plants.B[i], float(speed[i]))
        m = cascade_margins(model, CASCADE).stern_plane
        assert r.margins["phase_margin"][i] == pytest.approx(m.phase_margin, rel=1e-9)
        assert r.margins["delay_margin"][i] == pytest.approx(m.delay_margin, rel=1e-9)
        assert bool(r.margins["stable"][i]) == m.stable
    assert r.settings.nominal_ipdt is None  # no IPDT model of an unstable pitch


def test_robustness_command_takes_the_cascade_for_remus(capsys):
    import json

    from auvdepth.cli import main

    code = main(["robustness", "--vehicle", "remus-100", "--samples", "40", "--t-end", "30",
                 "--no-progress", "--json"])  # fmt: skip
    out, err = capsys.readouterr()
    assert code == 0 and "using the cascade" in err
    d = json.loads(out)
    assert d["settings"]["gains"]["structure"] == "cascade"
    assert d["fractions"]["diverged"] == 0.0


@pytest.mark.parametrize("name", ["kadam-tiwari", "dsrv", "nps-auv-ii", "remus-100"])
def test_cascade_verification_on_the_linear_and_the_nonlinear_vehicle(name):
    """verify --structure cascade: 1 m and 20 m steps on both models with the vehicle's servo.
    Every preset verifies: stable, both runs settled, no limit cycle at the travel limit.
    Three presets also agree (nonlinear within 2 % of linear); REMUS 100's nonlinear model
    departs from its linearisation by more than 2 % of a 1 m step (13.5 % when written,
    its quadratic pitch damping; see test_verify) though both runs settle: reported, and
    not verified when the agreement is required."""
    from dataclasses import replace

    from auvdepth.studies.verify import run_cascade_verification

    vehicle = load_vehicle(name)
    d = design_cascade(
        build_linear_model(vehicle), pitch_limit=math.radians(15.0),
        travel_limit=vehicle.servo.travel_limit,
        actuator_time_constant=vehicle.servo.time_constant,
    )  # fmt: skip
    r = run_cascade_verification(vehicle, d)
    assert all(s.settled and not s.limit_cycle for s in r.steps), [s.verdict for s in r.steps]
    assert r.verified, r.summary()
    assert all(s.agrees for s in r.steps) == (name != "remus-100"), r.summary()
    strict = replace(r, steps=tuple(replace(s, require_agreement=True) for s in r.steps),
                     require_agreement=True)  # fmt: skip
    assert strict.verified == (name != "remus-100"), strict.summary()
    d = r.to_dict()
    assert d["structure"] == "cascade" and d["verified"] and d["stable"]
    assert d["criteria"] and not d["require_agreement"]
    assert r.summary()[-1] == "VERIFIED" and strict.summary()[-1].endswith("VERIFIED")


def test_the_disturbance_observer_runs_with_a_cascade_and_removes_its_load_offset():
    """A constant load at the plane leaves the cascade of PDs an offset; the observer
    (Q = 1/(2d s + 1) on the dsrv's nominal IPDT, fed the applied angle) removes it, in the
    same law, and the sampled loop stays stable (its spectral radius)."""
    from auvdepth.design.nominal import nominal_model
    from auvdepth.design.observer import DisturbanceObserver
    from auvdepth.simulation.inputs import LoadDisturbance
    from auvdepth.simulation.observer import simulate_with_observer

    vehicle = load_vehicle("dsrv")
    model = build_linear_model(vehicle)
    d = design_cascade(model, pitch_limit=math.radians(15.0))
    ipdt = nominal_model(vehicle).ipdt
    obs = DisturbanceObserver.from_ipdt(ipdt, 2.0 * ipdt.dead_time)
    kw = {"t_end": 300.0, "dt": 0.02, "reference": 0.0, "saturation": None,
          "disturbance": LoadDisturbance.constant(math.radians(1.0))}  # fmt: skip
    plain = simulate(model, d.gains, **kw)
    with_obs = simulate_with_observer(model, d.gains, obs, **kw)
    assert abs(plain.depth[-1]) > 0.1 and plain.loop_stable
    assert abs(with_obs.depth[-1]) < 1e-6 and with_obs.loop_stable
