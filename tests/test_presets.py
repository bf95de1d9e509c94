"""The published-vehicle presets: values pinned to their sources, stability facts, bad files."""

from __future__ import annotations

import math
import re
from importlib import resources

import numpy as np
import pytest

from auvdepth.analysis.model import (
    analyse_model,
    compare_conventions,
    load_depth_transfer_function,
)
from auvdepth.cli import main
from auvdepth.errors import ModelError, VehicleFileError
from auvdepth.models.ipdt import identify
from auvdepth.models.linear import build_linear_model
from auvdepth.models.vehicle import (
    NONLINEAR_TERMS,
    REQUIRED_COEFFICIENTS,
    list_presets,
    load_vehicle,
    nonlinear_term,
    parse_vehicle,
)

PUBLISHED = ("dsrv", "nps-auv-ii", "remus-100")

# MSS DSRV.m (Healey 1992), the literals of its parameter block.
DSRV_M = {
    "I_y": 0.001925,
    "m": 0.036391,
    "M_qdot": -0.001573,
    "Z_qdot": -0.000130,
    "M_wdot": -0.000146,
    "Z_wdot": -0.031545,
    "M_q": -0.01131,
    "Z_q": -0.017455,
    "M_w": 0.011175,
    "Z_w": -0.043938,
    "M_delta_s": -0.012797,
    "Z_delta_s": 0.027695,
}

# MSS npsauv.m (Healey & Lienard 1993): Zwdot, Zqdot, Zq, Zw, Zds, Mwdot, Mqdot, Muq, Muw, Mds.
NPSAUV_M = {
    "Z_wdot": -2.4e-1,
    "Z_qdot": -6.8e-3,
    "Z_q": -1.4e-1,
    "Z_w": -3.0e-1,
    "Z_delta_s": -7.3e-2,
    "M_wdot": -6.8e-3,
    "M_qdot": -1.7e-2,
    "M_q": -6.8e-2,
    "M_w": 1.0e-1,
    "M_delta_s": -4.1e-2,
}

# Prestero (2001), Tables B.1 and B.2 (combined non-linear coefficients), SI.
PRESTERO_B = {
    "Z_wdot": -35.5,
    "Z_qdot": -1.93,
    "Z_w": -28.6,  # Z_uw
    "Z_q": -5.22,  # Z_uq
    "Z_delta_s": -9.64,  # Z_uuds
    "M_wdot": -1.93,
    "M_qdot": -4.88,
    "M_w": 24.0,  # M_uw
    "M_q": -2.00,  # M_uq
    "M_delta_s": -6.15,  # M_uuds
}
PRESTERO_QUADRATIC = {"Z_ww": -131.0, "Z_qq": -0.632, "M_ww": 3.18, "M_qq": -188.0}


@pytest.fixture(scope="module", params=PUBLISHED)
def preset(request):
    return load_vehicle(request.param)


def test_published_presets_listed():
    assert set(PUBLISHED) <= set(list_presets())


def test_every_preset_loads_with_provenance(preset):
    for key in ("citation", "table", "origin", "normalisation", "sign_convention", "notes"):
        assert preset.provenance.get(key), key
    for key in REQUIRED_COEFFICIENTS:
        c = preset.coefficients[key]
        assert c.unit and c.source, key
    for key, entry in preset.nonlinear.items():
        assert key in NONLINEAR_TERMS
        assert entry["unit"] and entry["source"], key
    assert preset.length > 0 and preset.speed > 0
    assert 0 < preset.stern_plane_limit <= math.radians(30)
    # every preset builds its default linear model
    build_linear_model(preset)


def test_dsrv_equals_mss_dsrv_m_and_the_paper_table(paper_vehicle):
    dsrv = load_vehicle("dsrv")
    for key, value in DSRV_M.items():
        assert dsrv.coefficients[key].value == value, key  # same literal as DSRV.m
        assert paper_vehicle.coefficients[key].value == value, key  # = Kadam & Tiwari Table I
    mth = dsrv.coefficients["M_theta"]
    assert mth.value == -0.156276 and mth.speed_scaling == "inverse_square"
    assert (dsrv.length, dsrv.speed) == (5.0, 4.11)  # DSRV.m: L = 5.0, U0 = 4.11
    assert dsrv.stern_plane_limit == pytest.approx(math.radians(30), rel=1e-15)  # DSRV.m
    assert dsrv.actuator_time_constant == 1.0  # DSRV.py T_delta
    assert dsrv.default_convention == "nondimensional"
    # identical linear models to the paper's vehicle in every convention
    for conv in ("paper", "fossen", "nondimensional"):
        a = build_linear_model(dsrv, conv)
        b = build_linear_model(paper_vehicle, conv)
        np.testing.assert_array_equal(a.A, b.A)


# Where each preset's travel limit acts, from its source (the [provenance] notes say why):
# DSRV.py clips the actuator state every step; SIMnpsauv.m clips the command before
# npsauv.m's lag; the paper and Prestero model no lag (the two models coincide).
SERVO_LIMIT_ON = {
    "dsrv": "state",
    "nps-auv-ii": "command",
    "kadam-tiwari": "command",
    "remus-100": "command",
}


@pytest.mark.parametrize("name", sorted(SERVO_LIMIT_ON))
def test_every_preset_states_its_servo_model_and_why(name):
    vehicle = load_vehicle(name)
    text = (resources.files("auvdepth.models") / "presets" / f"{name}.toml").read_text()
    assert re.search(r"^actuator_limit_on = ", text, re.MULTILINE)  # explicit, not the default
    servo = vehicle.servo
    assert servo.limit_on == vehicle.actuator_limit_on == SERVO_LIMIT_ON[name]
    assert servo.travel_limit == vehicle.stern_plane_limit and servo.rate_limit is None
    assert servo.time_constant == vehicle.actuator_time_constant
    notes = [n for n in vehicle.provenance["notes"] if n.startswith("Stern-plane servo, ")]
    assert len(notes) == 1 and f"actuator_limit_on = {servo.limit_on}:" in notes[0]
    if servo.time_constant == 0.0:
        assert "the two servo models are the same" in notes[0]


def test_dsrv_servo_is_dsrv_py():
    """PythonVehicleSimulator DSRV.py: T_delta = 1.0 s, the state clipped every step."""
    servo = load_vehicle("dsrv").servo
    assert (servo.time_constant, servo.limit_on) == (1.0, "state")
    assert servo.to_dict() == {
        "travel_limit": math.radians(30.0),
        "travel_limit_deg": 30.0,
        "rate_limit": None,
        "rate_limit_deg_s": None,
        "time_constant": 1.0,
        "limit_on": "state",
    }


def test_nps_auv_ii_values_from_npsauv_m():
    nps = load_vehicle("nps-auv-ii")
    for key, value in NPSAUV_M.items():
        assert nps.coefficients[key].value == value, key
    assert nps.length == 5.3
    assert nps.stern_plane_limit == pytest.approx(math.radians(20), rel=1e-15)
    # derived from npsauv.m: W = B = 53400 N, g = 9.81, rho = 1025, Iy = 13587, zG = 0.061;
    # the file rounds to 6 significant digits
    rho, L, W = 1025.0, 5.3, 53400.0
    r3, r5 = 0.5 * rho * L**3, 0.5 * rho * L**5
    assert nps.value("m") == pytest.approx(W / 9.81 / r3, rel=5e-6)
    assert nps.value("I_y") == pytest.approx(13587.0 / r5, rel=5e-6)
    assert nps.coefficients["M_theta"].value == pytest.approx(-0.061 * W / r3, rel=5e-6)
    assert nonlinear_term(nps, "weight") == nonlinear_term(nps, "buoyancy") == W
    cf = nps.nonlinear["crossflow_drag"]
    assert (cf["drag_coefficient"], cf["breadth"]) == (0.6, 0.53)  # npsauv.m Cdz, Bx


def test_remus_values_from_prestero():
    remus = load_vehicle("remus-100")
    assert remus.normalisation == "si" and remus.default_convention == "dimensional"
    for key, value in PRESTERO_B.items():
        assert remus.coefficients[key].value == value, key
    for key, value in PRESTERO_QUADRATIC.items():
        assert nonlinear_term(remus, key) == value, key
    assert remus.value("m") == pytest.approx(299.0 / 9.81, abs=5e-3)  # W/g, Table 2.3
    assert remus.value("I_y") == 3.45  # Table 2.6
    assert remus.value("M_theta") == pytest.approx(-0.0196 * 299.0, rel=1e-12)  # -z_g W
    assert (remus.length, remus.speed) == (1.33, 1.54)  # Tables 2.1, 8.1
    assert remus.stern_plane_limit == pytest.approx(math.radians(13.6), rel=1e-15)  # Table 2.2


def test_remus_speed_scaled_coefficients_at_another_speed():
    """Z_w = Z_uw u, Z_delta_s = Z_uuds u^2 (Prestero eq. 4.49) at u = 1.0 and 2.0 m/s."""
    remus = load_vehicle("remus-100")
    m = remus.value("m")
    M = np.array([[m + 35.5, 1.93], [1.93, 3.45 + 4.88]])
    for u in (1.0, 2.0):
        N = np.array([[-28.6 * u, -5.22 * u + m * u, 0.0], [24.0 * u, -2.0 * u, -5.8604]])
        b = np.array([-9.64 * u**2, -6.15 * u**2])
        expected = np.linalg.solve(M, np.column_stack([N, b]))
        lin = build_linear_model(remus, speed=u)
        np.testing.assert_allclose(lin.A[:2, :3], expected[:, :3], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(lin.B[:2], expected[:, 3], rtol=1e-12)
        assert lin.A[3, 2] == -u


def test_prestero_eq_9_36_needs_x_udot_in_the_heave_mass():
    """Prestero's printed eq. (9.36) follows from his Table 9.3 only with m - X_udot.

    Tolerance: one unit of the last printed digit (0.01); all entries but one agree to half
    a unit, the (2, 1) entry gives 4.237 against 4.23 printed. With the correct heave mass
    m - Z_wdot the matrix differs by far more; the preset records this erratum.
    """
    remus = load_vehicle("remus-100")
    t = remus.printed["table_9_3"]
    m, u = remus.value("m"), t["U"]

    def matrices(m11):
        """[w', q'] rows of A (state [w, q, theta]) and of B for a heave mass entry m11."""
        M = np.array([[m11, -t["Z_qdot"]], [-t["M_wdot"], 3.45 - t["M_qdot"]]])
        N = np.array(
            [
                [t["Z_w"], m * u + t["Z_q"], 0.0, t["Z_delta_s"]],
                [t["M_w"], t["M_q"], t["M_theta"], t["M_delta_s"]],
            ]
        )
        out = np.linalg.solve(M, N)
        return out[:, :3], out[:, 3]

    printed_A = np.array(remus.printed["eq_9_36_A"])[:2][:, [0, 1, 3]]  # [w, q, z, theta]
    printed_B = np.array(remus.printed["eq_9_36_B"])[:2]
    A, B = matrices(m - t["X_udot"])
    np.testing.assert_allclose(A, printed_A, atol=0.01)
    np.testing.assert_allclose(B, printed_B, atol=0.005)
    A_right, _ = matrices(m - t["Z_wdot"])
    assert np.max(np.abs(A_right - printed_A)) > 1.0


# ------------------------------------------------------------------ stability, phase


# (convention, open-loop stable, minimum phase), as analyse_model computes them
EXPECTED_CHARACTER = {
    "dsrv": [("paper", True, True), ("fossen", True, True), ("nondimensional", True, True)],
    "nps-auv-ii": [
        ("paper", True, False),
        ("fossen", True, False),
        ("nondimensional", True, False),
    ],
    "remus-100": [("dimensional", False, False)],
}


@pytest.mark.parametrize("name", PUBLISHED)
def test_stability_and_phase_character(name):
    rows = compare_conventions(name)
    got = [(r.convention, r.open_loop_stable, r.minimum_phase) for r in rows]
    assert got == EXPECTED_CHARACTER[name]
    for r in rows:
        # the only pole at the origin is the depth integrator; K_v > 0 for every preset
        assert r.integrator_gain is not None and r.integrator_gain > 0
        rhp_zeros = r.zeros[r.zeros.real > 0]
        assert (rhp_zeros.size == 0) == r.minimum_phase


def test_nps_auv_ii_non_minimum_phase_zero_and_ipdt_lag():
    """A stern plane that lifts the tail: Z/delta_s has a right-half-plane zero.

    The ramp-asymptote IPDT fit handles it explicitly: a real RHP zero z0 adds 1/z0 to the
    apparent dead time, so d exceeds the lag of the minimum-phase reflection by 2/z0.
    """
    a = analyse_model("nps-auv-ii")
    assert not a.minimum_phase and a.open_loop_stable
    assert any("non-minimum phase" in w for w in a.warnings)
    (z0,) = a.zeros[a.zeros.real > 0]
    assert abs(z0.imag) < 1e-12
    fit = identify(a.transfer_function, "ramp-asymptote")
    num = a.transfer_function.num
    # (1 - s/z0) -> (1 + s/z0): same N(0), hence the sign
    mirrored = -np.real(np.poly(np.where(a.zeros.real > 0, -a.zeros, a.zeros))) * num[0]
    tf_mp = type(a.transfer_function)(mirrored, a.transfer_function.den)
    lag_mp = identify(tf_mp, "ramp-asymptote").dead_time
    assert fit.dead_time - lag_mp == pytest.approx(2.0 / z0.real, rel=1e-9)
    assert fit.gain == pytest.approx(a.integrator_gain, rel=1e-12)


def test_remus_is_open_loop_unstable_and_ipdt_refuses_it():
    a = analyse_model("remus-100")
    assert not a.open_loop_stable and not a.minimum_phase
    unstable = a.poles[a.poles.real > 0]
    assert unstable.size == 2 and np.all(np.abs(unstable.imag) > 0)  # an oscillatory pair
    assert a.ramp_lag is None
    assert any("open-loop unstable" in w for w in a.warnings)
    with pytest.raises(ModelError, match="right half"):
        identify(load_depth_transfer_function("remus-100"), "ramp-asymptote")


def test_cli_model_reports_instability_and_phase(capsys):
    assert main(["model", "--vehicle", "remus-100"]) == 0
    out = capsys.readouterr().out
    assert "open-loop unstable" in out and "non-minimum phase" in out
    assert main(["model", "--vehicle", "nps-auv-ii"]) == 0
    out = capsys.readouterr().out
    assert "non-minimum phase" in out and "open-loop unstable" not in out
    assert main(["identify", "--vehicle", "remus-100"]) == 2
    assert "right half" in capsys.readouterr().err


# --------------------------------------------------------------------- bad vehicle files

GOOD = """
[vehicle]
name = "test"
length = 1.33
speed = 1.54
stern_plane_limit_deg = 13.6
normalisation = "si"

[coefficients]
m = { value = 30.48, unit = "kg" }
I_y = 3.45
Z_wdot = -35.5
Z_qdot = -1.93
Z_w = { value = -28.6, speed_scaling = "proportional" }
Z_q = { value = -5.22, speed_scaling = "proportional" }
Z_delta_s = { value = -9.64, speed_scaling = "square" }
M_wdot = -1.93
M_qdot = -4.88
M_w = { value = 24.0, speed_scaling = "proportional" }
M_q = { value = -2.0, speed_scaling = "proportional" }
M_theta = -5.86
M_delta_s = { value = -6.15, speed_scaling = "square" }

[nonlinear]
rho = 1030.0
weight = 299.0
buoyancy = 306.0
Z_ww = -131.0
"""


def test_good_file_parses():
    v = parse_vehicle(GOOD, source="good.toml")
    assert nonlinear_term(v, "rho") == 1030.0 and nonlinear_term(v, "z_g") is None
    assert v.value("Z_w") == pytest.approx(-28.6 * 1.54)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda s: s.replace("I_y = 3.45\n", ""), r"missing coefficient\(s\) I_y"),
        (lambda s: s.replace("m = { value = 30.48", "m = { value = -30.48"), "mass m must be > 0"),
        (lambda s: s.replace("speed = 1.54", "speed = 0.0"), "speed must be > 0 m/s"),
        (lambda s: s.replace("speed = 1.54", "speed = -1.0"), "speed must be > 0 m/s"),
        (lambda s: s.replace("length = 1.33", "length = 0"), "length must be > 0 m"),
        (lambda s: s.replace("rho = 1030.0", "rho = -1.0"), r"\[nonlinear\] rho must be > 0"),
        (lambda s: s.replace("Z_ww = -131.0", "Zww = -131.0"), "unknown term 'Zww'"),
        (lambda s: s.replace("weight = 299.0", "weight = 100.0"), "does not match the mass"),
        (lambda s: s.replace("Z_ww = -131.0", 'Z_ww = "big"'), "must be a number"),
        (
            lambda s: s.replace(
                'speed_scaling = "square" }\nM_wdot', 'speed_scaling = "cube" }\nM_wdot'
            ),
            "speed_scaling must be one of",
        ),
        (
            lambda s: s + "crossflow_drag = { drag_coefficient = 0.6 }\n",
            "crossflow_drag is missing 'breadth'",
        ),
        (
            lambda s: s.replace('normalisation = "si"', 'normalisation = "prime"'),
            "quadratic drag coefficients are read as SI",
        ),
        (
            lambda s: (
                s.replace('normalisation = "si"', 'normalisation = "prime"')
                .replace("Z_ww = -131.0", "z_g = 0.02")
                .replace("rho = 1030.0\n", "")
            ),
            "need the water density rho",
        ),
    ],
)
def test_malformed_or_unphysical_files(edit, message):
    with pytest.raises(VehicleFileError, match=message) as info:
        parse_vehicle(edit(GOOD), source="bad.toml")
    text = str(info.value)
    assert "\n" not in text and text.startswith("bad.toml")


def test_toml_syntax_error_names_the_line():
    broken = GOOD.replace("I_y = 3.45", "I_y = = 3.45")
    line = GOOD.splitlines().index("I_y = 3.45") + 1
    with pytest.raises(VehicleFileError, match="malformed TOML") as info:
        parse_vehicle(broken, source="bad.toml")
    assert re.search(rf"line {line}\b", str(info.value))


def test_preset_files_are_valid_when_edited_in_place(tmp_path):
    """A copy of a preset is a valid user file; breaking a nonlinear term is caught."""
    text = resources.files("auvdepth.models").joinpath("presets/remus-100.toml").read_text("utf-8")
    path = tmp_path / "mine.toml"
    path.write_text(text, encoding="utf-8")
    assert load_vehicle(str(path)).name == "remus-100"
    path.write_text(text.replace("value = 1030.0", "value = 0.0"), encoding="utf-8")
    with pytest.raises(VehicleFileError, match="rho must be > 0"):
        load_vehicle(str(path))
