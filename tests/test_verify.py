"""Design verification, IPDT design -> linear -> nonlinear model (auvdepth.studies.verify)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from auvdepth.errors import InputError, ModelError, OutputError, VehicleFileError
from auvdepth.models.paper import PRINTED_TABLE_II
from auvdepth.models.vehicle import list_presets
from auvdepth.report import verify as verify_report
from auvdepth.report.verify import figure_verification, paper_designs_html, write_verification
from auvdepth.simulation.metrics import saturation_time
from auvdepth.studies import verify
from auvdepth.studies.verify import run_verification, verify_paper_designs


def _no_nan(text):
    def refuse(name):
        raise AssertionError(f"{name} in JSON")

    return json.loads(text, parse_constant=refuse)


@pytest.fixture(scope="module")
def paper_designs():
    """Table II (Am = 1, 2, 3) on kadam-tiwari ('paper') and dsrv ('nondimensional')."""
    return verify_paper_designs()


@pytest.fixture(scope="module")
def dsrv_amplitudes():
    """The paper's Am = 2 design on the DSRV (nondimensional, 1 s actuator lag)."""
    return run_verification(
        "dsrv",
        "paper",
        gain_margin=2.0,
        fit_method="paper",
        steps=(0.25, 0.5, 1.0, 20.0),
        t_end=60.0,
    )


# ------------------------------------------------------------ small and large steps


def test_small_steps_agree_with_the_linear_model_like_amplitude_squared(dsrv_amplitudes):
    """With the same controller and actuator in both runs, the difference is the vehicle's
    nonlinearity. The DSRV model has only odd ones (sin(theta) in the restoring moment and
    the kinematics, w cos(theta)), so the depth difference relative to the step grows like
    a^2: doubling the step multiplies it by 4 (3.6..4.4 allowed), and the 0.25 m value
    predicts the 1 m one (16x) to 20 %."""
    dev = {s.step: s.depth_deviation for s in dsrv_amplitudes.steps}
    assert 3.6 < dev[0.5] / dev[0.25] < 4.4
    assert 3.6 < dev[1.0] / dev[0.5] < 4.4
    assert dev[1.0] == pytest.approx(16.0 * dev[0.25], rel=0.2)
    small = dsrv_amplitudes.steps[2]
    assert small.step == 1.0 and small.agrees and small.settled
    assert dev[1.0] < 1e-3  # far inside the 2 % tolerance
    assert small.nonlinear_metrics.time_in_saturation == 0.0
    # the measure is what it says
    n = small.linear.time.size
    assert small.depth_deviation == pytest.approx(
        np.max(np.abs(small.nonlinear.depth[:n] - small.linear.depth[:n])), rel=1e-12
    )


def test_quadratic_terms_make_the_difference_grow_like_the_amplitude():
    """NPS AUV II carries quadratic terms (cross-flow drag (w - xq)|w - xq|, m z_g q^2): the
    relative depth difference grows like a (doubling the step doubles it, 1.8..2.3)."""
    res = run_verification("nps-auv-ii", "huba-pd", steps=(0.25, 0.5), t_end=300.0)
    a, b = (s.depth_deviation for s in res.steps)
    assert 1.8 < b / a < 2.3
    assert all(s.agrees for s in res.steps)


def test_large_step_saturates_and_departs_from_the_linear_model(dsrv_amplitudes):
    """20 m on the DSRV: the stern plane saturates in both runs, the pitch reaches ~28 deg,
    and the nonlinear depth departs from the linear one by more than the 2 % tolerance
    (3.1 % here with DSRV.py's servo, the travel limit on the servo's state in both models;
    2.8 % when the limit clipped the command). It is less than the a^2 extrapolation from
    1 m (400x), because the travel limit bounds the pitch angle. The nonlinear run settles
    without a limit cycle at the travel limit, so the design is verified with the departure
    reported; required (require_agreement), the departure fails it."""
    small, large = dsrv_amplitudes.steps[2], dsrv_amplitudes.steps[3]
    assert large.linear_metrics.time_in_saturation > 1.0
    assert large.nonlinear_metrics.time_in_saturation > 1.0
    assert large.depth_deviation > large.tolerance == verify.DEFAULT_TOLERANCE
    assert not large.agrees and large.settled
    assert 10.0 * small.depth_deviation < large.depth_deviation < 400.0 * small.depth_deviation
    assert math.radians(20.0) < large.nonlinear_metrics.peak_pitch < math.radians(35.0)
    # without the travel limit the linear model would overshoot by 24 % (as for 1 m)
    assert large.unlimited_deviation > 0.5
    assert "differs from the linear one by 3.15" in large.verdict
    assert "reported, not required" in large.verdict
    assert not large.limit_cycle and large.final_saturation_time == 0.0 and large.passes
    assert dsrv_amplitudes.verified and not dsrv_amplitudes.require_agreement
    strict = replace(large, require_agreement=True)
    assert not strict.passes and strict.verdict.startswith("20 m step at u0 = 4.11 m/s: FAILS")
    assert "tolerance: required)" in strict.verdict
    assert replace(small, require_agreement=True).passes  # 1 m agrees
    strict_result = replace(
        dsrv_amplitudes,
        steps=tuple(replace(s, require_agreement=True) for s in dsrv_amplitudes.steps),
        require_agreement=True,
    )
    assert not strict_result.verified and "(required)" in strict_result.summary()[-2]
    assert strict_result.to_dict()["require_agreement"] is True


def test_a_limit_cycle_at_the_travel_limit_fails_a_settled_step(dsrv_amplitudes):
    """The third criterion on its own: a step whose depth settles but whose stern-plane
    command is still at the travel limit in the last quarter of the record does not pass,
    and its verdict says why."""
    small = dsrv_amplitudes.steps[2]
    cycling = replace(small, final_saturation_time=1.5)
    assert small.passes and cycling.settled and cycling.limit_cycle and not cycling.passes
    assert "at its travel limit for 1.5 s of the last quarter" in cycling.verdict
    assert cycling.to_dict()["limit_cycle"] is True and cycling.to_dict()["passes"] is False
    # measured on the record with the time-in-saturation measure, from 3/4 of t_end on
    run = small.nonlinear
    assert saturation_time(run.time, run.stern_plane_command, small.saturation) == pytest.approx(
        small.nonlinear_metrics.time_in_saturation, abs=1e-12
    )


# ---------------------------------------------------------------- paper's designs


def test_table_ii_designs_verified_on_the_paper_vehicle(paper_designs):
    """Table II on kadam-tiwari (paper convention, no actuator lag): the gains are the
    printed ones (to half a unit in the 4th decimal), every loop is stable on the full
    linear model, and the nonlinear runs agree with the linear ones to < 1e-3 of the
    step, even at 20 m with the stern plane saturated for ~40 s: the printed M_theta (not
    divided by u0^2) makes the vehicle so stiff in pitch that theta stays below 3 deg."""
    rows = [r for r in paper_designs.rows() if r["vehicle"] == "kadam-tiwari"]
    assert len(rows) == 6
    for r in rows:
        kp, kd = PRINTED_TABLE_II[r["gain_margin_requested"]]
        assert r["kp"] == pytest.approx(kp, abs=5e-5)
        assert r["kd"] == pytest.approx(kd, abs=5e-5)
        assert r["stable_linear_model"] and r["agrees"] and r["settled"] and not r["diverged"]
        assert r["depth_deviation"] < 1e-3
        assert r["peak_pitch_deg_nonlinear"] < 3.0
        saturated = r["time_in_saturation_nonlinear"]
        assert (saturated > 30.0) if r["step"] == 20.0 else (saturated == 0.0)
    # recorded metrics (this implementation, dt = 0.02 s; nonlinear = linear to 1e-4 s):
    # 2 % settling time [s] of the nonlinear run for Am = 1, 2, 3
    settle = {(r["gain_margin_requested"], r["step"]): r["settling_time_nonlinear"] for r in rows}
    expected = {
        (1.0, 1.0): 11.66,
        (2.0, 1.0): 26.19,
        (3.0, 1.0): 40.50,
        (1.0, 20.0): 50.09,
        (2.0, 20.0): 55.56,
        (3.0, 20.0): 63.34,
    }
    for key, value in expected.items():
        assert settle[key] == pytest.approx(value, abs=0.01)
    assert all(res.verified for res in paper_designs.results[:3])


def test_table_ii_designs_on_the_dsrv_with_its_actuator_lag(paper_designs):
    """The same gains on the DSRV preset (nondimensional, DSRV.py's 1 s lag): Am = 1 is
    unstable once the lag is in the loop (GM < 1) and ends in a saturated limit cycle;
    Am = 2 and 3 are stable, agree at 1 m and depart by 2-3 % at 20 m, where the
    nonlinear run still settles without a limit cycle: verified, the departure reported."""
    res = {r.specification["gain_margin"]: r for r in paper_designs.results[3:]}
    assert [r.vehicle.name for r in res.values()] == ["dsrv"] * 3
    am1 = res[1.0]
    assert am1.margins["linear_model"].stable  # without the lag the loop is stable
    assert not am1.stable and am1.margins["linear_model_with_actuator"].gain_margin < 1.0
    assert not am1.verified and not any(s.settled for s in am1.steps)
    assert all(s.limit_cycle and s.final_saturation_time > 10.0 for s in am1.steps)
    assert am1.steps[0].t_end == 240.0  # the default record was doubled twice
    for am in (2.0, 3.0):
        small, large = res[am].steps
        assert res[am].stable and small.agrees and small.settled
        # DSRV.py's servo (limit on its state): 3.15 % and 2.70 %, 5.8 s and 4.6 s at the limit
        assert 0.025 < large.depth_deviation < 0.035
        assert large.nonlinear_metrics.time_in_saturation > 4.0
        assert not large.agrees and not large.limit_cycle and res[am].verified
    html = paper_designs_html(paper_designs)
    assert html.count("<tr") == 1 + 12 and 'class="bad"' in html
    _no_nan(json.dumps(paper_designs.to_dict(), allow_nan=False))
    assert any("UNSTABLE" in line for line in paper_designs.summary())


# ---------------------------------------------------------------- other vehicles


def test_remus_is_refused_with_the_reason():
    with pytest.raises(ModelError, match="open-loop unstable") as info:
        run_verification("remus-100", "simc-p")
    message = str(info.value)
    assert "inner pitch loop" in message and "0.4342" in message and "\n" not in message


def test_remus_cascade_departs_from_its_linearisation_by_its_quadratic_pitch_damping():
    """Why REMUS 100's nonlinear run departs from the linear one by 13.5 % of a 1 m step and
    only 1.8 % of a 20 m step (Prestero 2001 coefficients, the cascade of verify).

    Not a trim or reference defect: without the net buoyancy (off in the verification, as in
    Prestero's linearisation, Sec. 9.2.1) the level trim is the origin, where both runs start,
    with a zero stern plane; the linear model is the Jacobian there (test_nonlinear); and the
    departure relative to the step vanishes with the step like the step itself (doubling a
    1 cm step doubles it, 1.8..2.3: quadratic terms, as for NPS AUV II above; an offset or a
    wrong linearisation point would leave it finite). The term is the pitch damping
    M_qq q|q| (Table B.2: -188 kg m^2): it exceeds the linear M_uq u0 q (-3.08 N m s) for
    |q| > 3.08 / 188 rad/s = 0.94 deg/s, and a 1 m step pitches the vehicle at ~4-5 deg/s;
    without it the departure falls below a quarter (1.7 %). The 20 m step is mostly a glide
    at the 15 deg pitch-command limit (q = 0), so a similar absolute departure is a small
    part of it. The nonlinear run itself settles: verified, with the departure reported."""
    from dataclasses import replace as change

    from auvdepth.design.cascade import design_cascade
    from auvdepth.models.linear import build_linear_model
    from auvdepth.models.nonlinear import build_nonlinear_model
    from auvdepth.models.trim import find_trim
    from auvdepth.models.vehicle import load_vehicle
    from auvdepth.simulation.linear import simulate
    from auvdepth.simulation.nonlinear import simulate_nonlinear
    from auvdepth.studies.verify import run_cascade_verification

    vehicle = load_vehicle("remus-100")
    linear = build_linear_model(vehicle)
    model = build_nonlinear_model(vehicle)
    trim = find_trim(model)
    assert (trim.heave_velocity, trim.pitch, trim.stern_plane) == (0.0, 0.0, 0.0)
    assert model.rhs(0.0, 0.0, 0.0, 0.0) == (0.0, 0.0, 0.0, 0.0)  # rests at trim
    design = design_cascade(
        linear, pitch_limit=math.radians(15.0), travel_limit=vehicle.servo.travel_limit,
        actuator_time_constant=vehicle.servo.time_constant,
    )  # fmt: skip
    res = run_cascade_verification(vehicle, design, steps=(0.01, 0.02, 1.0), t_end=60.0)
    dev = {s.step: s.depth_deviation for s in res.steps}
    assert 1.8 < dev[0.02] / dev[0.01] < 2.3
    assert dev[0.01] < 0.05 * dev[1.0] and res.steps[0].agrees
    one = res.steps[2]
    assert one.nonlinear.depth[0] == one.linear.depth[0] == 0.0
    assert abs(one.nonlinear.depth[-1] - one.linear.depth[-1]) < 1e-3  # no offset
    assert dev[1.0] > 0.1 and not one.agrees  # 13.5 % when written
    assert one.settled and not one.limit_cycle and one.passes and res.verified
    assert "differs from the linear one by" in one.verdict and "not required" in one.verdict
    # the pitch damping M_qq q|q| is the departure
    q_peak = float(np.max(np.abs(one.nonlinear.pitch_rate)))
    assert q_peak * abs(model.pitch["q|q|"]) > 3.0 * abs(model.pitch["q"])
    no_mqq = change(model, pitch={**model.pitch, "q|q|": 0.0})
    settings = {"t_end": 60.0, "dt": 0.02, "reference": 1.0}
    lin = simulate(linear, design.gains, **settings)
    without = simulate_nonlinear(no_mqq, design.gains, **settings)
    assert np.max(np.abs(lin.depth - one.linear.depth)) < 1e-12  # the same linear run
    assert np.max(np.abs(without.depth - lin.depth)) < 0.25 * dev[1.0]


@pytest.mark.parametrize("name", [p for p in list_presets() if p != "remus-100"])
def test_each_presets_linear_model_is_its_nonlinear_models_linearisation(name):
    """The Jacobian of the nonlinear model at the level trim equals the linear model used
    for the design (central differences, 1e-6 of each row's scale; see test_nonlinear)."""
    res = run_verification(name, "huba-pd", steps=(0.5,), t_end=60.0)
    assert res.jacobian_error is not None and res.jacobian_error < 1e-6


def test_nps_auv_ii_non_minimum_phase_is_explained():
    """NPS AUV II: zero at +2.646 1/s; the ramp-asymptote fit folds the inverse response
    into d (1/z = 0.378 s of it) and the fit includes the 0.1 s actuator lag."""
    res = run_verification("nps-auv-ii", "gain-margin", gain_margin=2.0, steps=(1.0,))
    note = next(n for n in res.notes if n.startswith("non-minimum phase"))
    assert "2.646" in note and "0.3779 s" in note
    assert res.fit.dead_time == pytest.approx(
        run_verification(
            "nps-auv-ii", "huba-pd", include_actuator_in_fit=False, steps=(1.0,), t_end=60.0
        ).fit.dead_time
        + 0.1,
        rel=1e-9,
    )
    assert res.verified and res.margins["linear_model_with_actuator"].gain_margin > 2.0


def test_off_design_speeds_and_progress():
    lines = []
    res = run_verification(
        "dsrv",
        "gain-margin",
        gain_margin=2.0,
        steps=(1.0,),
        speeds=[2.0],
        progress=lines.append,
    )
    (check,) = res.off_design
    assert check.speed == 2.0 and check.steps[0].speed == 2.0
    assert check.steps[0].nonlinear.speed == 2.0
    # lower speed, less stern-plane authority (u^2): the gain margin grows
    assert check.margins.gain_margin > res.margins["linear_model_with_actuator"].gain_margin
    assert any(line.startswith("off-design") for line in lines)
    assert any(line.startswith("identify") for line in lines)


def test_given_t_end_and_limits_are_used():
    sat = math.radians(10.0)
    res = run_verification(
        "dsrv",
        "huba-pd",
        steps=(5.0,),
        t_end=50.0,
        dt=0.05,
        saturation=sat,
        rate_limit=math.radians(10.0),
        actuator_time_constant=0.5,
    )
    (s,) = res.steps
    assert s.t_end == 50.0 and s.linear.time[-1] == pytest.approx(50.0)
    assert s.nonlinear.saturation == sat and s.nonlinear.actuator_time_constant == 0.5
    assert np.max(np.abs(s.nonlinear.stern_plane)) <= sat * (1 + 1e-12)
    assert np.max(np.abs(s.linear.stern_plane)) <= sat * (1 + 1e-12)
    assert s.linear_metrics.time_in_saturation > 0.0
    # the IPDT is fitted through the 0.5 s lag
    assert res.fit.dead_time == pytest.approx(0.4779305797772331 + 0.5, rel=1e-9)


def test_linear_and_nonlinear_runs_are_measured_alike(dsrv_amplitudes):
    """The linear runs' metrics come from the nonlinear simulator's own measure
    (manoeuvre_metrics): recomputed from the series here."""
    s = dsrv_amplitudes.steps[3]
    lin = s.linear
    held = np.diff(lin.time)[np.abs(lin.stern_plane_command[:-1]) >= s.saturation]
    assert s.linear_metrics.time_in_saturation == pytest.approx(np.sum(held), rel=1e-12)
    assert s.linear_metrics.peak_pitch == np.max(np.abs(lin.pitch))
    assert s.linear_metrics.settling_time == lin.metrics.settling_time
    assert s.nonlinear_metrics == s.nonlinear.metrics
    # DSRV.py's servo: the lag's state runs into the travel limit and stops there
    assert np.max(np.abs(lin.stern_plane)) == pytest.approx(s.saturation, rel=1e-12)
    assert np.max(np.abs(lin.stern_plane_command)) > 1.5 * s.saturation


# ------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("args", "kwargs", "error", "message"),
    [
        (("dsrv", "nope"), {}, InputError, "unknown tuning rule 'nope'; available: paper"),
        (("dsrv", "huba-pd"), {"speed": 0.0}, InputError, "speed must be > 0 m/s"),
        (("dsrv", "huba-pd"), {"speed": -3.0}, InputError, "speed must be > 0 m/s"),
        (("dsrv", "huba-pd"), {"steps": (1.0, 0.0)}, InputError, "step must be a depth change"),
        (("dsrv", "huba-pd"), {"steps": (-5.0,)}, InputError, "step must be a depth change"),
        (("dsrv", "huba-pd"), {"steps": ()}, InputError, "steps is empty"),
        (("dsrv", "huba-pd"), {"steps": ("deep",)}, InputError, "step must be a number"),
        (("dsrv", "huba-pd"), {"dt": 0.0}, InputError, "dt must be > 0"),
        (("dsrv", "huba-pd"), {"dt": -0.1}, InputError, "dt must be > 0"),
        (("dsrv", "huba-pd"), {"t_end": 0.01, "dt": 0.02}, InputError, "longer than t_end"),
        (("dsrv", "huba-pd"), {"speeds": [1.0, 0.0]}, InputError, "off-design speed must be"),
        (("dsrv", "huba-pd"), {"fit_method": "eyeball"}, InputError, "unknown fit method"),
        (("dsrv", "huba-pd"), {"tolerance": 0.0}, InputError, "tolerance must be > 0"),
        (("dsrv", "paper"), {}, InputError, "rule 'paper' needs gain_margin"),
        (("dsrv", "huba-pd"), {"gain_margin": 2.0}, InputError, "does not take gain_margin"),
        (("dsrv", "huba-pd"), {"convention": "nope"}, InputError, "unknown convention"),
        (("dsrv", "huba-pd"), {"saturation": -1.0}, InputError, "saturation must be > 0"),
        (("no-such-boat", "huba-pd"), {}, VehicleFileError, "unknown vehicle"),
    ],
)
def test_bad_input_is_one_actionable_line(args, kwargs, error, message):
    with pytest.raises(error, match=message) as info:
        run_verification(*args, **kwargs)
    assert "\n" not in str(info.value)


# ---------------------------------------------------------------------------- output


@pytest.fixture(scope="module")
def small_result():
    return run_verification(
        "kadam-tiwari",
        "paper",
        gain_margin=2.0,
        fit_method="paper",
        steps=(1.0, 20.0),
        t_end=80.0,
        dt=0.05,
    )


def test_result_is_json_safe(small_result):
    d = small_result.to_dict(include_series=True)
    text = json.dumps(d, allow_nan=False)
    data = _no_nan(text)
    # the paper's PD on its vehicle has no phase crossover: GM = inf becomes null
    assert data["margins"]["linear_model"]["gain_margin"] is None
    step = data["steps"][1]
    assert step["metrics"]["nonlinear"]["peak_pitch_deg"] == pytest.approx(
        math.degrees(small_result.steps[1].nonlinear_metrics.peak_pitch)
    )
    assert len(step["series"]["depth_nonlinear"]) == small_result.steps[1].nonlinear.time.size
    assert data["verified"] is True and data["summary"][-1] == "VERIFIED"


def test_figure_shows_the_runs(small_result):
    s = small_result.steps[1]
    fig = figure_verification(s)
    ax_z, ax_d, ax_p = fig.axes
    labels = {ln.get_label(): ln for ln in ax_z.get_lines()}
    np.testing.assert_array_equal(labels["nonlinear model"].get_ydata(), s.nonlinear.depth)
    np.testing.assert_array_equal(labels["linear model"].get_ydata(), s.linear.depth)
    d_nl = next(ln for ln in ax_d.get_lines() if ln.get_label() == "nonlinear model")
    np.testing.assert_allclose(d_nl.get_ydata(), np.degrees(s.nonlinear.stern_plane))
    limits = sorted(ln.get_ydata()[0] for ln in ax_d.get_lines() if ln.get_linestyle() == "--")
    assert limits == pytest.approx([-30.0, 30.0])
    p_nl = next(ln for ln in ax_p.get_lines() if ln.get_label() == "nonlinear model")
    np.testing.assert_allclose(p_nl.get_ydata(), np.degrees(s.nonlinear.pitch))


def test_write_verification_files(small_result, tmp_path):
    out = write_verification(small_result, tmp_path / "v")
    names = sorted(p.name for p in (out / "figures").iterdir())
    assert names == ["step_1m.png", "step_1m.svg", "step_20m.png", "step_20m.svg"]
    data = _no_nan((out / "verification.json").read_text(encoding="utf-8"))
    assert data["figures"] == names and data["rule"] == "paper"
    page = (out / "verification.html").read_text(encoding="utf-8")
    assert page.count("data:image/png;base64,") == 2 and "Linear vs nonlinear" in page
    csv = (out / "series" / "step_20m.csv").read_text(encoding="utf-8").splitlines()
    assert csv[0].startswith("time,reference,depth_linear,depth_nonlinear")
    assert len(csv) == 1 + small_result.steps[1].linear.time.size
    with pytest.raises(OutputError, match="already exists"):
        write_verification(small_result, out)
    (out / "stale.txt").write_text("old", encoding="utf-8")
    write_verification(small_result, out, force=True)
    assert not (out / "stale.txt").exists()


def test_write_verification_is_atomic(small_result, tmp_path, monkeypatch):
    def broken(path, sv):
        raise OSError("disk full")

    monkeypatch.setattr(verify_report, "_write_series", broken)  # its home since the split
    with pytest.raises(OSError, match="disk full"):
        write_verification(small_result, tmp_path / "v")
    assert list(tmp_path.iterdir()) == []
