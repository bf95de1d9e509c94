"""The tuner's callbacks without a browser: for a given state they return the numbers of the
CLI (run here through ``auvdepth.cli.main``); the ``app`` command's flags and errors."""

from __future__ import annotations

import asyncio
import base64
import json
import sys

import pytest

from auvdepth.app.state import DesignState
from auvdepth.cli import main

dash = pytest.importorskip("dash", reason="needs the optional extra auvdepth[app]")


@pytest.fixture(scope="module")
def tuner():
    from auvdepth.app.server import Tuner

    return Tuner()


def _cells(component, prefix: str = "margin-") -> dict[str, str]:
    """The text of the components with an id starting with ``prefix``, by id."""
    found = {}

    def walk(c):
        if isinstance(c, (list, tuple)):
            for x in c:
                walk(x)
            return
        ident = getattr(c, "id", None)
        if isinstance(ident, str) and ident.startswith(prefix):
            found[ident] = c.children
        children = getattr(c, "children", None)
        if children is not None and not isinstance(children, str):
            walk(children)

    walk(component)
    return found


def test_the_slider_callback_shows_the_margins_auvdepth_tune_prints(cli, capsys, tuner):
    values = tuner.control_values(DesignState(gain_margin=2.5))
    out = tuner.update_views(None, *values)
    assert out[-1] == ""  # no error
    shown = _cells(out[1])
    printed = cli.tune_margins(
        "--vehicle", "kadam-tiwari", "--rule", "gain-margin", "--gain-margin", "2.5"
    )
    ids = ("gain-margin", "phase-margin", "delay-margin", "ms", "stable")
    labels = (
        "gain margin [-]",
        "phase margin [deg]",
        "delay margin [s]",
        "max sensitivity Ms [-]",
        "stable",
    )
    for ident, label in zip(ids, labels, strict=True):
        assert shown[f"margin-ipdt-{ident}"] == printed["ipdt"][label]
        assert shown[f"margin-full-{ident}"] == printed["full"][label]
    assert "auvdepth tune --vehicle kadam-tiwari --rule gain-margin --gain-margin 2.5" in str(
        out[7].children
    )


def test_an_infeasible_specification_is_one_line_on_the_page(cli, capsys, tuner):
    values = tuner.control_values(DesignState(gain_margin=2.0, phase_margin_deg=10.0))
    out = tuner.update_views(None, *values)
    assert out[0].startswith("not computed") and out[-2] == ""  # status, structure note
    assert all(x is dash.no_update for x in out[1:-2])  # the last design's views stay
    assert main(["tune", "--rule", "gain-margin", "--gain-margin", "2", "--phase-margin-deg", "10",
                 "--vehicle", "kadam-tiwari"]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert err == f"auvdepth tune: error: {out[-1]}\n"


def test_the_url_sets_the_controls_and_the_controls_set_the_url(tuner):
    default = tuner.control_values(tuner.default)
    out = tuner.sync_url(None, "?am=3&plant=ipdt&pm_deg=45", *default)
    values, search, messages = out[:-2], out[-2], out[-1]
    assert search is dash.no_update and messages == ""
    state, _ = tuner.state(values)
    assert state == DesignState(gain_margin=3.0, plant="ipdt", phase_margin_deg=45.0)
    moved = list(values)
    moved[6] = 3.5  # the gain-margin slider
    out = tuner.sync_url("gain-margin", "?am=3&plant=ipdt&pm_deg=45", *moved)
    assert all(x is dash.no_update for x in out[:-2])
    assert out[-2] == "?vehicle=kadam-tiwari&plant=ipdt&structure=single&am=3.5&pm_deg=45"
    moved[6] = 2.0500000000000003  # a slider's binary noise is rounded away
    assert tuner.state(moved)[0].gain_margin == 2.05
    out = tuner.sync_url("url", "?am=oops", *moved)
    assert "am must be a number" in str(out[-1])


def test_controls_that_cannot_apply_are_disabled(tuner):
    # rule, PM switch, PM, kp, ki, kd; then Am, 'Am chosen', IPDT plant, free gains; then
    # the inner rule, the inner PM, the damping and the pitch limit
    single = [False, True, False, False, True, True, True, True]  # (the Am slider onwards)
    enabled = tuner.enable_controls
    assert enabled("rule", "gain-margin", ["on"]) == [False, False, False, True, True, True,
                                                      *single]  # fmt: skip
    assert enabled("rule", "gain-margin", []) == [False, False, True, True, True, True, *single]
    assert enabled("rule", "paper", ["on"]) == [False, True, True, True, True, True, *single]
    assert enabled("gains", "paper", []) == [True, True, True, False, False, False, *single]
    # the cascade: no IPDT plant, no free gains, the inner rule's own option only; the Am
    # slider only where the design does not choose Am
    assert enabled("rule", "gain-margin", [], "cascade", "exact-margin", ["on"])[6:] == [
        *[True, False, True, True],
        *[False, False, True, False],
    ]
    assert enabled("rule", "gain-margin", [], "cascade", "pole-placement", [])[6:] == [
        *[False, False, True, True],
        *[False, True, False, False],
    ]
    assert enabled("rule", "simc-pi", [], "cascade", "exact-margin", [])[6:8] == [True, True]


def test_an_uploaded_file_is_checked_as_the_cli_checks_a_vehicle_file(
    cli, capsys, tmp_path, tuner
):
    from importlib import resources

    good = (resources.files("auvdepth.models") / "presets" / "dsrv.toml").read_text("utf-8")
    data = "data:application/toml;base64," + base64.b64encode(good.encode()).decode()
    store, vehicle, message = tuner.upload(data, "mine.toml")
    assert vehicle == "upload" and store == {"name": "mine.toml", "text": good}
    assert "checked" in message
    values = tuner.control_values(DesignState(vehicle="upload"))
    out = tuner.update_views(store, *values)
    assert out[-1] == "" and "auvdepth tune --vehicle mine.toml" in str(out[7].children)
    bad = good.replace("speed = ", "speed = -", 1)
    path = tmp_path / "bad.toml"
    path.write_text(bad, encoding="utf-8")
    data = "data:application/toml;base64," + base64.b64encode(bad.encode()).decode()
    store, vehicle, message = tuner.upload(data, str(path))
    assert store is dash.no_update and vehicle is dash.no_update
    assert main(["tune", "--vehicle", str(path), "--rule", "paper"]) == 2
    assert capsys.readouterr().err == f"auvdepth tune: error: {message}\n"
    assert "not UTF-8" in tuner.upload("data:x;base64,//79", "x.toml")[2]
    out = tuner.update_views(None, *values)  # upload chosen, nothing uploaded
    assert "no vehicle file uploaded" in out[-1]


def test_export_json_is_the_design_record(tuner):
    values = tuner.control_values(DesignState(gain_margin=2.5))
    data = tuner.export_json(None, *values)
    record = json.loads(data["content"])
    assert data["filename"] == "auvdepth-design.json"
    assert record["design"]["tuning"]["achieved"]["gain_margin"] == pytest.approx(2.5, rel=1e-12)
    assert record["state"]["gain_margin"] == 2.5
    assert record["commands"]["design"].endswith("--gain-margin 2.5")


def _frames(agen) -> list:
    async def collect():
        return [frame async for frame in agen]

    return asyncio.run(collect())


@pytest.mark.slow
def test_the_verification_button_streams_the_stages_and_ends_as_auvdepth_verify(
    cli, capsys, tuner
):
    values = tuner.control_values(DesignState(gain_margin=2.5))
    frames = _frames(tuner.verify(None, *values))
    progress, text = frames[-1]
    assert progress == 1 and all(f[0] is None for f in frames[:-1])
    ran = cli.json(
        "auvdepth verify --vehicle kadam-tiwari --rule gain-margin --gain-margin 2.5 "
        "--no-actuator-in-fit --quiet"
    )
    assert ran["verified"] and text.rstrip().endswith("VERIFIED")
    gains = ran["tuning"]
    assert f"kp = {gains['kp']:.4g} rad/m" in text


@pytest.mark.slow
def test_the_robustness_button_streams_progress_and_prints_the_cli_table(cli, capsys, tuner):
    values = tuner.control_values(DesignState(gain_margin=2.5))
    frames = _frames(tuner.robustness(200, 20, None, *values))
    assert frames[-1][0] == 1
    fractions = [f[0] for f in frames[:-1]]
    assert fractions == sorted(fractions) and all(0 <= f <= 1 for f in fractions)
    printed = cli.out(
        *("robustness", "--vehicle", "kadam-tiwari", "--rule", "gain-margin"),
        *("--gain-margin", "2.5", "--samples", "200", "--chunk-size", "100"),
    )

    def table(text: str) -> list[str]:  # all but the run time
        return [ln for ln in text.splitlines() if not ln.startswith("ran on")]

    assert table(frames[-1][1]) == table(printed)
    assert (
        "integer in 1 .. 10000 here" in _frames(tuner.robustness(10_001, 20, None, *values))[-1][1]
    )
    free = tuner.control_values(DesignState(mode="gains"))
    assert "gains given explicitly" in _frames(tuner.robustness(50, 20, None, *free))[-1][1]


# ------------------------------------------------------------------------------- CLI
def test_bad_flags_are_one_line_and_exit_2(cli, capsys, tmp_path):
    import socket

    assert main(["app", "--port", "70000"]) == 2
    assert "port must be in [1, 65535]" in capsys.readouterr().err
    assert main(["app", "--vehicle", str(tmp_path / "none.toml"), "--no-browser"]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert main(["app", "--port", str(port), "--no-browser"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"auvdepth app: error: cannot serve on 127.0.0.1:{port}")
    assert err.count("\n") == 1


def test_help_names_every_flag_and_does_not_import_the_framework():
    import subprocess

    code = (
        "import sys\nfrom auvdepth.cli import main\ntry:\n    main(['app', '--help'])\n"
        "except SystemExit:\n    pass\nprint(sorted(m for m in sys.modules if m.split('.')[0] "
        "in ('dash', 'flask', 'plotly', 'numpy')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.rstrip().endswith("[]")
    for flag in ("--vehicle", "--port", "--no-browser"):
        assert flag in out.stdout


# ----------------------------------------------------------------------------- cascade
MARGIN_IDS = ("gain-margin", "phase-margin", "delay-margin", "ms", "stable")
BREAK_POINTS = {
    "stern": "stern plane (both loops closed)",
    "inner": "inner loop alone",
    "pitch": "pitch command (inner closed)",
}


def test_remus_loads_with_the_cascade_and_shows_the_margins_auvdepth_tune_prints(
    cli, capsys, tuner
):
    out = tuner.sync_url(None, "?vehicle=remus-100", *tuner.control_values(tuner.default))
    state, _ = tuner.state(out[:-2])
    assert state.structure == "cascade"  # as auvdepth tune --structure auto
    out = tuner.update_views(None, *out[:-2])
    assert out[-1] == ""
    note = out[-2]
    assert "open-loop unstable" in note and note.endswith("; using the cascade")
    printed = cli.cascade_margins("--vehicle", "remus-100")  # the CLI's own choice
    shown = _cells(out[1])
    for where, row in BREAK_POINTS.items():
        assert [shown[f"margin-{where}-{i}"] for i in MARGIN_IDS] == printed[row], where
    commands = str(out[7].children)
    assert "auvdepth tune --vehicle remus-100 --structure cascade --rule gain-margin " in commands
    # the warnings: the stern plane's lower gain margin 0.636 (a reduction by 1.57 < 2)
    assert "stern plane: gain margin 0.636 is above 1/2" in str(out[2])


def test_single_on_remus_is_a_message_and_the_vehicle_sets_the_structure(tuner):
    cascade = tuner.sync_url(None, "?vehicle=remus-100", *tuner.control_values(tuner.default))
    values = list(cascade[:-2])
    values[3] = "single"  # the structure control
    out = tuner.sync_url("structure", None, *values)
    assert all(x is dash.no_update for x in out[:-2]) and "structure=single" in out[-2]
    out = tuner.update_views(None, *values)
    assert out[0].startswith("not computed") and out[-2] == ""
    assert (
        "the single depth loop cannot be designed here: remus-100: the depth plane is "
        in (out[-1])
    )
    assert out[-1].endswith("which no depth-only PD on the stern plane stabilises; choose "
                             "the cascade")  # fmt: skip
    # the URL keeps the choice; a change of vehicle takes the vehicle's structure
    again = tuner.sync_url("url", "?vehicle=remus-100&structure=single", *values)
    assert tuner.state(again[:-2])[0].structure == "single"
    values[0] = "kadam-tiwari"
    out = tuner.sync_url("vehicle", None, *values)
    assert tuner.state(out[:-2])[0].structure == "single" and "structure=single" in out[-2]
    values = list(out[:-2])
    values[0], values[2] = "remus-100", "ipdt"  # and the IPDT plant, which it lacks
    out = tuner.sync_url("vehicle", None, *values)
    moved, _ = tuner.state(out[:-2])
    assert (moved.structure, moved.plant) == ("cascade", "linear")
    assert out[-2].startswith("?vehicle=remus-100&structure=cascade")


def test_export_json_of_a_cascade_carries_its_design_and_commands(tuner):
    state = DesignState(vehicle="remus-100", structure="cascade", inner_rule="pole-placement")
    record = json.loads(tuner.export_json(None, *tuner.control_values(state))["content"])
    assert record["structure"] == "cascade" and record["ipdt_fit"] is None
    assert record["state"]["inner_rule"] == "pole-placement"
    assert record["design"]["cascade"]["inner_rule"] == "pole-placement"
    assert record["other_inner_rule"]["cascade"]["inner_rule"] == "exact-margin"
    assert record["commands"]["design"].endswith(
        "--structure cascade --rule gain-margin --inner-rule pole-placement --damping 0.8 "
        "--pitch-limit-deg 15"
    )
    assert "open-loop unstable" in record["notes"][0]


def test_the_buttons_verify_and_study_the_cascade_as_the_cli_does(cli, capsys, tuner):
    values = tuner.control_values(DesignState(vehicle="remus-100", structure="cascade"))
    progress, text = _frames(tuner.verify(None, *values))[-1]
    assert progress == 1
    capsys.readouterr()
    assert main(["verify", "--vehicle", "remus-100", "--quiet"]) == 0  # verified
    printed = capsys.readouterr().out.splitlines()
    assert text.splitlines()[-len(printed) :] == printed
    frames = _frames(tuner.robustness(200, 20, None, *values))
    assert frames[-1][0] == 1
    study = cli.out(
        *("robustness", "--vehicle", "remus-100", "--samples", "200", "--chunk-size", "100")
    )

    def table(text: str) -> list[str]:  # all but the run time
        return [ln for ln in text.splitlines() if not ln.startswith("ran on")]

    assert table(frames[-1][1]) == table(study)
