"""The tuner in the browser without a browser: its state, its views and its callbacks give
the numbers of the CLI commands they stand for (run here through ``auvdepth.cli.main``)."""

from __future__ import annotations

import json
import math
import shlex
import sys
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from auvdepth.app.state import DesignState, cli_commands, state_from_query
from auvdepth.cli import main
from auvdepth.models.vehicle import list_presets

VEHICLES = [*list_presets(), "upload"]


# ------------------------------------------------------------------------------ state
def test_state_round_trips_through_the_url_and_refuses_what_it_cannot_take():
    state = DesignState(plant="ipdt", rule="paper", gain_margin=2.5, phase_margin_deg=None)
    query = state.to_query()
    # the structure always: its default depends on the vehicle (the cascade for remus-100)
    assert query == "vehicle=kadam-tiwari&plant=ipdt&structure=single&rule=paper&am=2.5"
    assert state_from_query("?" + query, VEHICLES) == (state, ())
    back, messages = state_from_query("vehicle=/etc/passwd&am=-3&kp=abc&plant=ipdt&zz=1", VEHICLES)
    assert back == DesignState(plant="ipdt")  # the refused values keep their defaults
    assert len(messages) == 4
    assert "vehicle must be one of dsrv" in messages[0]  # a URL never names a server file
    assert messages[1].startswith("am must be > 0, got -3")


@settings(max_examples=60, deadline=None)
@given(
    am=st.floats(1.001, 1000.0),
    pm=st.none() | st.floats(0.01, 179.9),
    kp=st.just(0.0) | st.floats(1e-30, 1e12) | st.floats(-1e12, -1e-30),  # the CLI's bounds
    plant=st.sampled_from(["ipdt", "linear", "nonlinear"]),
    mode=st.sampled_from(["rule", "gains"]),
)
def test_every_state_survives_the_url(am, pm, kp, plant, mode):
    state = DesignState(gain_margin=am, phase_margin_deg=pm, kp=kp, plant=plant, mode=mode)
    back, messages = state_from_query(state.to_query(), VEHICLES)
    assert messages == ()
    assert back.gain_margin == am
    assert back.kp == kp and back.phase_margin_deg == pm
    assert (back.phase_margin_deg is None) == (pm is None)
    assert (back.plant, back.mode) == (plant, mode)


# ---------------------------------------------------------- the views against the CLI
@pytest.fixture(scope="module")
def kadam_tiwari():
    from auvdepth.app.views import plant_models
    from auvdepth.models.vehicle import load_vehicle

    return plant_models(load_vehicle("kadam-tiwari"))


@pytest.mark.parametrize("plant", ["ipdt", "linear"])
@pytest.mark.parametrize(
    "design",
    [
        {"rule": "gain-margin", "gain_margin": 2.5},
        {"rule": "gain-margin", "gain_margin": 2.0, "phase_margin_deg": 55.0},
        {"rule": "paper", "gain_margin": 3.0},
        {"rule": "simc-pi"},
        {"mode": "gains", "kp": 0.3, "ki": 0.01, "kd": 0.5},
    ],
)
def test_the_exported_commands_print_the_numbers_of_the_page(
    cli, capsys, kadam_tiwari, plant, design
):
    """Each command the page exports, run through the CLI, gives the page's numbers exactly
    (the same library calls)."""
    from auvdepth.app.views import design_record, evaluate

    state = DesignState(plant=plant, **design)
    ev = evaluate(state, kadam_tiwari)
    record = design_record(ev, "kadam-tiwari")
    commands = record["commands"]
    margins = cli.json(commands["design"])
    full = margins["full_model"]
    ipdt = margins["achieved"] if state.mode == "rule" else margins
    ipdt = {k: v for k, v in ipdt.items() if k not in ("full_model", "plant")}
    assert ipdt == ev.design.ipdt.to_dict()
    assert full == ev.design.full_model.to_dict()
    if state.mode == "rule":
        assert (margins["kp"], margins["ki"], margins["kd"]) == (
            ev.design.gains.kp,
            ev.design.gains.ki,
            ev.design.gains.kd,
        )
    run = cli.json(commands["step_response"])
    assert run["metrics"] == ev.design.run.metrics.to_dict()
    assert run["plant_kind"] == plant
    assert record["design"]["step_response"]["metrics"] == run["metrics"]
    if ev.beside is not None:  # the paper's rule beside it: auvdepth tune --rule paper
        paper = cli.json(
            f"auvdepth tune --vehicle kadam-tiwari --rule paper --gain-margin {state.gain_margin}"
        )
        assert paper["achieved"] == ev.beside.ipdt.to_dict()
        assert paper["full_model"] == ev.beside.full_model.to_dict()
    json.dumps(record, allow_nan=False)


def test_the_margins_table_shows_what_auvdepth_tune_prints(cli, capsys, kadam_tiwari):
    from auvdepth.app.views import evaluate, margin_rows

    ev = evaluate(DesignState(rule="gain-margin", gain_margin=2.05), kadam_tiwari)
    printed = cli.tune_margins(
        "--vehicle", "kadam-tiwari", "--rule", "gain-margin", "--gain-margin", "2.05"
    )
    for label, cells in margin_rows(ev):
        assert cells[0][0] == printed["ipdt"][label], label
        assert cells[1][0] == printed["full"][label], label


def test_cells_short_of_the_common_bounds_are_flagged(kadam_tiwari):
    from auvdepth.app.views import evaluate, margin_rows

    # the paper's rule with Am = 1: GM 1.305 on the IPDT fit, below 2 (its eq. (20) caps it)
    ev = evaluate(DesignState(rule="paper", gain_margin=1.0), kadam_tiwari)
    rows = dict(margin_rows(ev))
    assert rows["gain margin [-]"][0][1] and not rows["gain margin [-]"][1][1]
    assert any("gain margin" in w and "below 2" in w for w in ev.warnings())
    assert not rows["stable"][0][1]  # stable: not flagged


def test_the_step_figure_draws_the_travel_limit_and_the_paper_rule(kadam_tiwari):
    from auvdepth.app.views import bode_figure, evaluate, nyquist_figure, step_figure

    ev = evaluate(DesignState(), kadam_tiwari)
    fig = step_figure(ev)
    names = [t["name"] for t in fig["data"]]
    assert "rule gain-margin" in names and "rule paper, eqs. (20)-(21)" in names
    limit = [t for t in fig["data"] if t["name"].startswith("travel limit")]
    assert sorted(t["y"][0] for t in limit) == pytest.approx([-30.0, 30.0])
    stern_trace = [
        t for t in fig["data"] if t.get("yaxis") == "y2" and t["name"] == "rule gain-margin"
    ]
    drawn = next(t for t in fig["data"] if t["name"] == "rule gain-margin" and "yaxis" not in t)
    run = ev.design.run
    assert len(drawn["x"]) <= 801 and drawn["x"][-1] == run.time[-1]  # every k-th, the last
    # drawn to 6 significant digits
    assert drawn["y"] == pytest.approx(np.interp(drawn["x"], run.time, run.depth).tolist(), 1e-5)
    stern = np.degrees(np.interp(drawn["x"], run.time, run.stern_plane))
    assert stern_trace[0]["y"] == pytest.approx(stern.tolist(), rel=1e-5, abs=1e-9)
    bode = bode_figure(ev)
    gm = next(t for t in bode["data"] if t["name"].startswith("GM"))
    assert gm["x"][0] == pytest.approx(ev.design.ipdt.phase_crossover_frequency, rel=1e-5)
    assert gm["y"][0] == pytest.approx(-20 * math.log10(ev.design.ipdt.gain_margin), rel=1e-5)
    nyq = nyquist_figure(ev)
    circle = next(t for t in nyq["data"] if t["name"].startswith("|1 + L|"))
    radius = math.hypot(circle["x"][0] + 1.0, circle["y"][0])
    assert radius == pytest.approx(1.0 / ev.design.ipdt.max_sensitivity, rel=1e-5)


def test_the_nonlinear_plant_is_the_nonlinear_vehicle(kadam_tiwari):
    from auvdepth.app.views import NONLINEAR_SAMPLE_TIME, evaluate
    from auvdepth.simulation.nonlinear import simulate_nonlinear

    ev = evaluate(DesignState(plant="nonlinear", t_end=20.0), kadam_tiwari)
    direct = simulate_nonlinear(
        "kadam-tiwari", ev.design.gains, t_end=20.0, dt=NONLINEAR_SAMPLE_TIME, reference=1.0
    )
    assert ev.design.run.metrics == direct.metrics


def test_commands_of_an_uploaded_file_and_of_free_gains_on_the_nonlinear_vehicle():
    state = DesignState(vehicle="upload", mode="gains", plant="nonlinear")
    commands = cli_commands(state, "my vehicle.toml", 1.0, 0.5, 30.0)
    assert commands["design"].startswith("auvdepth margins --vehicle 'my vehicle.toml'")
    # verify and robustness tune by a rule: no command computes the same for free gains
    assert set(commands) == {"design"}
    state = replace(state, mode="rule", rule="gain-margin", phase_margin_deg=50.0)
    commands = cli_commands(state, "v.toml", 1.0, 0.5, 30.0)
    assert "robustness" not in commands  # the robustness command takes no phase margin
    assert commands["step_response"].startswith("auvdepth verify --vehicle v.toml --rule")


# ------------------------------------------------------------------------------- CLI
def test_without_the_extra_the_command_names_it_in_one_line(cli, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "dash", None)  # import dash fails
    assert main(["app", "--no-browser"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'auvdepth[app]'" in err


# ----------------------------------------------------------------------------- cascade
@pytest.fixture(scope="module")
def remus():
    from auvdepth.app.views import plant_models
    from auvdepth.models.vehicle import load_vehicle

    return plant_models(load_vehicle("remus-100"))


def test_the_inner_loop_defaults_are_those_of_the_cli():
    from auvdepth.cli import build_parser

    args = build_parser().parse_args(["tune"])
    default = DesignState()
    assert (args.inner_rule, args.inner_phase_margin_deg, args.damping, args.pitch_limit_deg) == (
        default.inner_rule,
        default.inner_phase_margin_deg,
        default.damping,
        default.pitch_limit_deg,
    )
    assert args.gain_margin is None and default.outer_gain_margin == "chosen"  # Am chosen


@pytest.mark.parametrize(
    "design",
    [
        {},  # the CLI's defaults: auvdepth tune --vehicle remus-100
        {"inner_rule": "pole-placement", "damping": 0.7, "pitch_limit_deg": 12.0},
        {"outer_gain_margin": "given", "gain_margin": 4.0, "inner_phase_margin_deg": 50.0},
        {"rule": "paper", "outer_gain_margin": "given", "gain_margin": 6.0, "plant": "nonlinear"},
    ],
)
def test_a_cascade_on_remus_gives_the_numbers_of_its_commands(cli, capsys, remus, design):
    """REMUS 100 (no IPDT model, no single loop): the page's cascade, its margins at each
    break point and its step are those the exported commands print."""
    from auvdepth.app.views import design_record, evaluate, margin_columns, margin_rows

    state = DesignState(vehicle="remus-100", structure="cascade", **design)
    ev = evaluate(state, remus)
    record = design_record(ev, "remus-100")
    commands = record["commands"]
    assert "--structure cascade" in commands["design"]
    tuned = cli.json(commands["design"])
    assert tuned == json.loads(json.dumps(ev.design.design.to_dict()))  # gains, margins, notes
    if not design:
        assert commands["design"] == (
            "auvdepth tune --vehicle remus-100 --structure cascade --rule gain-margin "
            "--inner-rule exact-margin --inner-phase-margin-deg 60 --pitch-limit-deg 15"
        )
        assert tuned == cli.json("auvdepth tune --vehicle remus-100")
    # the table as auvdepth tune prints it, each break point a column
    printed = cli.cascade_margins(*shlex.split(commands["design"])[2:])
    columns = [heading for _, heading in margin_columns(ev)]
    assert columns == list(printed)
    for i, (label, cells) in enumerate(margin_rows(ev)):
        assert [c[0] for c in cells] == [printed[h][i] for h in columns], label
    if state.plant == "linear":
        run = cli.json(commands["step_response"])
        assert run["metrics"] == ev.design.run.metrics.to_dict()
    else:  # verify --steps STEP --t-end T: the same nonlinear run (exit 1: not verified)
        capsys.readouterr()
        assert main([*shlex.split(commands["step_response"])[1:], "--json", "--quiet"]) == 1
        run = json.loads(capsys.readouterr().out)
        assert run["steps"][0]["metrics"]["nonlinear"] == ev.design.run.metrics.to_dict()
    # beside it, the other inner rule with the same outer design
    assert ev.beside is not None and ev.beside.design.inner_rule != state.inner_rule
    json.dumps(record, allow_nan=False)


def test_the_single_loop_on_remus_says_it_cannot_stabilise_it(remus):
    from auvdepth.analysis.model import analyse_model
    from auvdepth.app.views import evaluate
    from auvdepth.errors import ModelError

    with pytest.raises(ModelError) as refused:
        evaluate(DesignState(vehicle="remus-100", structure="single"), remus)
    obstacle = analyse_model("remus-100").single_loop_obstacle
    assert obstacle and "no depth-only PD on the stern plane stabilises" in obstacle
    assert str(refused.value).endswith(f"{obstacle}; choose the cascade")
    assert remus.fit is None and remus.needs_cascade


def test_a_cascade_is_not_given_free_gains_nor_the_ipdt_plant_here(remus):
    from auvdepth.app.views import evaluate
    from auvdepth.errors import InputError

    for change, needle in ((("mode", "gains"), "free gains"), (("plant", "ipdt"), "IPDT fit")):
        state = replace(DesignState(vehicle="remus-100", structure="cascade"), **dict([change]))
        with pytest.raises(InputError, match=needle):
            evaluate(state, remus)


def test_the_cascade_figures_draw_its_loops_and_its_pitch(remus):
    from auvdepth.app.views import bode_figure, evaluate, nyquist_figure, step_figure

    ev = evaluate(DesignState(vehicle="remus-100", structure="cascade"), remus)
    d = ev.design.design
    fig = step_figure(ev)
    run = ev.design.run
    pitch = next(t for t in fig["data"] if t["name"] == "pitch, exact-margin inner loop")
    command = next(t for t in fig["data"] if t["name"].startswith("pitch command, exact"))
    assert pitch["yaxis"] == command["yaxis"] == "y3"
    theta = np.degrees(np.interp(pitch["x"], run.time, run.pitch))
    assert pitch["y"] == pytest.approx(theta.tolist(), rel=1e-5, abs=1e-9)
    assert max(abs(y) for y in command["y"]) <= 15.0 + 1e-9  # within its limit
    limits = {t["name"]: abs(t["y"][0]) for t in fig["data"] if "limit" in t["name"]}
    assert limits == {
        "travel limit ±13.6 deg": pytest.approx(13.6, abs=1e-9),
        "pitch-command limit ±15 deg": pytest.approx(15.0, abs=1e-9),
    }
    bode = bode_figure(ev)
    m = d.margins.stern_plane
    mag = next(t for t in bode["data"] if t["name"] == "stern plane" and "yaxis" not in t)
    # |L_a| crosses 0 dB at the gain crossover of the margins (interpolated on the drawn grid)
    w = np.asarray(mag["x"])
    at = np.interp(math.log(m.gain_crossover_frequency), np.log(w), mag["y"])
    assert abs(at) < 0.02
    assert "broken at the stern plane" in bode["layout"]["title"]["text"]
    gm = next(t for t in bode["data"] if t["name"].startswith("GM") and "stern" in t["name"])
    assert gm["y"][0] == pytest.approx(-20 * math.log10(m.gain_margin), rel=1e-5)
    nyq = nyquist_figure(ev)
    circle = next(t for t in nyq["data"] if t["name"] == "|1 + L| = 1/Ms (stern plane)")
    assert math.hypot(circle["x"][0] + 1.0, circle["y"][0]) == pytest.approx(
        1.0 / m.max_sensitivity, rel=1e-5
    )


def test_the_cascade_state_survives_the_url():
    state = DesignState(
        vehicle="remus-100",
        structure="cascade",
        inner_rule="pole-placement",
        inner_phase_margin_deg=45.0,
        damping=0.7,
        pitch_limit_deg=12.5,
        outer_gain_margin="given",
    )
    query = state.to_query()
    assert "structure=cascade&" in query and "inner_rule=pole-placement" in query
    assert state_from_query(query, VEHICLES) == (state, ())
    back, messages = state_from_query("damping=9&pitch_limit_deg=0&inner_rule=pid", VEHICLES)
    assert back == DesignState() and len(messages) == 3
    assert messages[0].startswith("damping must be <= 5")
