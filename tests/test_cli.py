"""The command line, through main([...]) and once through a real subprocess."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from auvdepth.cli import main

#: The paper's Am = 2 PD (Table II) on its IPDT model 1.47 e^(-0.5 s)/s.
PAPER_PD_ON_IPDT = ["--gain", "1.47", "--dead-time", "0.5", "--kp", "0.2236", "--kd", "0.3401"]


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_presets(capsys):
    code, out, _ = run(capsys, "presets")
    assert code == 0 and "kadam-tiwari" in out and "Healey" in out
    code, out, _ = run(capsys, "presets", "--json")
    data = json.loads(out)
    assert any(p["name"] == "kadam-tiwari" and p["citation"] for p in data)


def test_model_json(capsys):
    code, out, _ = run(capsys, "model", "--vehicle", "kadam-tiwari", "--json")
    assert code == 0
    data = json.loads(out)
    for key in ("A", "B", "tf_num", "tf_den", "integrator_gain", "poles", "zeros", "errata"):
        assert key in data
    assert data["convention"] == "paper"
    assert data["integrator_gain"] == pytest.approx(0.7816, abs=5e-4)
    assert len(data["tf_den"]) == 5 and data["tf_den"][-1] == 0.0
    assert any(e["status"] == "erratum" for e in data["errata"])


def test_model_table(capsys):
    code, out, _ = run(capsys, "model", "--convention", "nondimensional")
    assert code == 0 and "integrator gain K_v" in out and "nondimensional" in out
    code, out, _ = run(capsys, "model")
    assert "Printed in the paper vs computed" in out and "1.4147" in out


def test_compare_conventions(capsys):
    _code, out, _ = run(capsys, "model", "--compare-conventions", "--json")
    rows = {r["convention"]: r for r in json.loads(out)}
    assert set(rows) == {"paper", "fossen", "nondimensional"}
    assert rows["paper"]["integrator_gain"] == pytest.approx(0.7816, abs=5e-4)


def test_identify(capsys):
    code, out, _ = run(capsys, "identify", "--method", "least-squares", "--window", "10", "--json")
    assert code == 0
    data = json.loads(out)
    for key in ("gain", "dead_time", "fit_rmse", "method"):
        assert key in data
    assert data["method"] == "least-squares" and data["window"] == 10.0
    code, out, _ = run(capsys, "identify")
    assert code == 0 and "ramp-asymptote" in out and "paper" in out


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["model", "--vehicle", "nope"], "valid presets are: "),
        (["model", "--convention", "bad"], "invalid choice"),
        (["identify", "--window", "0.1"], "apparent dead time"),
        (["identify", "--method", "nope"], "invalid choice"),
        (["model", "--speed", "-3"], "speed"),
        (["model", "--vehicle", "/no/such.toml"], "does not exist"),
        (["frobnicate"], "invalid choice"),
        ([], "usage"),
    ],
)
def test_bad_input_exit_2(capsys, argv, needle):
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert needle in err
    assert "Traceback" not in err
    assert out == ""


def test_bad_vehicle_file(capsys, tmp_path):
    f = tmp_path / "v.toml"
    f.write_text("[vehicle\nname = 'x'\n")
    code, _, err = run(capsys, "model", "--vehicle", str(f))
    assert code == 2 and "line" in err and str(f) in err
    assert len(err.strip().splitlines()) == 1


def test_help_documents_every_flag(capsys):
    assert main(["model", "--help"]) == 0
    out = capsys.readouterr().out
    for flag in ("--vehicle", "--convention", "--speed", "--json", "--compare-conventions"):
        assert flag in out


def test_subprocess_entry_point():
    proc = subprocess.run(
        [sys.executable, "-m", "auvdepth", "identify", "--method", "ramp-asymptote", "--json"],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["dead_time"] == pytest.approx(0.765, abs=1e-3)
    bad = subprocess.run(
        [sys.executable, "-m", "auvdepth", "model", "--vehicle", "nope"],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert bad.returncode == 2 and "Traceback" not in bad.stderr


def test_simulate_ipdt_json(capsys):
    code, out, _ = run(
        capsys,
        "simulate",
        "--gain",
        "1.47",
        "--dead-time",
        "0.5",
        "--kp",
        "0.2236",
        "--kd",
        "0.3401",
        "--json",
    )
    assert code == 0
    data = json.loads(out)
    assert data["plant_kind"] == "ipdt" and data["input_delay"] == 0.5
    assert data["metrics"]["rise_time"] > 0 and not data["diverged"]


def test_simulate_csv_and_plot(capsys, tmp_path):
    csv_path, png = tmp_path / "run.csv", tmp_path / "run.png"
    code, out, _ = run(
        capsys,
        "simulate",
        "--kp",
        "0.3",
        "--kd",
        "0.3",
        "--t-end",
        "5",
        "--csv",
        str(csv_path),
        "--plot",
        str(png),
    )
    assert code == 0 and "rise time" in out
    header = csv_path.read_text().splitlines()[0]
    assert header == (
        "time,reference,depth,stern_plane_deg,heave_velocity,pitch_deg,pitch_rate_deg_s"
    )
    assert len(csv_path.read_text().splitlines()) == 502  # header + t = 0, 0.01, ..., 5
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.png"]  # no temp files


def test_simulate_disturbance_offset(capsys):
    """PD on an integrating plant leaves the offset d_u/kp (closed form)."""
    import math

    code, out, _ = run(
        capsys,
        "simulate",
        "--gain",
        "1.0",
        "--dead-time",
        "0.2",
        "--kp",
        "0.5",
        "--disturbance",
        "constant:2",
        "--t-end",
        "60",
        "--json",
    )
    assert code == 0
    sse = json.loads(out)["metrics"]["steady_state_error"]
    assert sse == pytest.approx(-math.radians(2) / 0.5, rel=1e-6)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["simulate", "--kp", "0.3", "--disturbance", "step:2"], "malformed --disturbance"),
        (["simulate", "--kp", "0.3", "--commands", "0:1,30:x"], "malformed --commands"),
        (["simulate", "--kp", "0.3", "--commands", "5:1,3:2"], "strictly increasing"),
        (["simulate", "--kp", "0.3", "--dt", "0"], "dt must be > 0"),
        (["simulate", "--kp", "0.3", "--t-end", "-1"], "t_end"),
        (["simulate", "--kp", "0.3", "--saturation-deg", "0"], "saturation"),
        (["simulate", "--gain", "1.0", "--kp", "0.3"], "both --gain and --dead-time"),
        (["simulate", "--gain", "1.0", "--dead-time", "-1", "--kp", "1"], "non-causal"),
        (["simulate"], "--kp"),
        (["simulate", "--kp", "1", "--plot", "/tmp/x.gif"], ".png, .svg or .pdf"),
        (["simulate", "--kp", "1", "--csv", "/no/such/dir/x.csv"], "cannot write"),
    ],
)
def test_simulate_bad_input(capsys, argv, needle):
    code, out, err = run(capsys, *argv)
    assert code == 2, err
    assert needle in err and "Traceback" not in err
    assert out == ""


def test_simulate_profile_file(capsys, tmp_path):
    f = tmp_path / "profile.csv"
    f.write_text("time,depth\n0,1\n10,2\n")
    code, out, _ = run(capsys, "simulate", "--kp", "0.3", "--commands", str(f), "--json")
    assert code == 0 and json.loads(out)["metrics"]["steady_state_error"] is not None
    f.write_text("time,depth\n0,1\n10\n")
    code, _, err = run(capsys, "simulate", "--kp", "0.3", "--commands", str(f))
    assert code == 2 and "profile.csv:3" in err


def test_tune_json_fields(capsys):
    code, out, err = run(
        capsys, "tune", "--rule", "paper", "--gain-margin", "1", "--fit-method", "paper", "--json"
    )
    assert code == 0 and err == ""
    data = json.loads(out)
    for key in ("kp", "ki", "kd", "rule"):
        assert key in data
    for key in (
        "gain_margin",
        "phase_margin_deg",
        "phase_crossover_frequency",
        "gain_crossover_frequency",
        "delay_margin",
        "max_sensitivity",
        "stable",
    ):
        assert key in data["achieved"]
    assert data["kp"] == pytest.approx(0.4472, abs=5e-5)  # Table II as printed
    assert data["achieved"]["gain_margin"] == pytest.approx(1.951, abs=5e-4)
    assert any("achieved GM" in w for w in data["warnings"])
    # the design model is named: the paper's printed IPDT, chosen instead of the nominal one
    model = data["settings"]["design_model"]
    assert (model["gain"], model["dead_time"], model["nominal"]) == (1.47, 0.5, False)
    assert "paper's printed IPDT" in model["name"]


def test_tune_text_warns_on_stderr(capsys):
    code, out, err = run(
        capsys, "tune", "--rule", "paper", "--gain-margin", "3", "--fit-method", "paper"
    )
    assert code == 0 and "0.149071" in out and "achieved GM = 1.995" in err


def test_tune_gain_margin_exact(capsys):
    code, out, _ = run(
        capsys,
        "tune",
        "--rule",
        "gain-margin",
        "--gain-margin",
        "2.5",
        "--phase-margin-deg",
        "60",
        "--gain",
        "0.8",
        "--dead-time",
        "0.7",
        "--json",
    )
    assert code == 0
    data = json.loads(out)
    assert data["achieved"]["gain_margin"] == pytest.approx(2.5, rel=1e-9)
    assert data["achieved"]["phase_margin_deg"] == pytest.approx(60, rel=1e-9)


def test_tune_compare_with_vehicle(capsys):
    code, out, _ = run(capsys, "tune", "--compare", "--vehicle", "kadam-tiwari", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["gain"] == pytest.approx(0.7816, abs=5e-5)
    rules = {r["rule"] for r in data["rows"]}
    assert {"paper", "gain-margin", "simc-pi", "visioli-pd"} <= rules
    assert all(r["full_model"] is not None for r in data["rows"])
    code, out, _ = run(capsys, "tune", "--compare")
    assert code == 0 and "huba-pd" in out


def test_margins_json_top_level(capsys):
    code, out, _ = run(
        capsys,
        "margins",
        "--gain",
        "1.47",
        "--dead-time",
        "0.5",
        "--kp",
        "0.2236",
        "--kd",
        "0.3401",
        "--vehicle",
        "kadam-tiwari",
        "--json",
    )
    assert code == 0
    data = json.loads(out)
    assert data["gain_margin"] == pytest.approx(1.988, abs=1e-3) and data["stable"] is True
    assert data["full_model"]["gain_margin"] is None  # no phase crossover: explained
    assert "gain_margin" in data["full_model"]["notes"]


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["tune", "--rule", "nope"], "available: paper"),
        (
            ["tune", "--rule", "paper", "--gain-margin", "2", "--gain", "-1", "--dead-time", "1"],
            "K > 0",
        ),
        (
            ["tune", "--rule", "paper", "--gain-margin", "2", "--gain", "1", "--dead-time", "-1"],
            "non-causal",
        ),
        (["tune", "--rule", "gain-margin", "--gain-margin", "0.8"], "gain margin"),
        (
            ["tune", "--rule", "gain-margin", "--gain-margin", "2", "--phase-margin-deg", "130"],
            "feasible range",
        ),
        (["tune", "--rule", "paper", "--gain-margin", "nan"], "finite"),
        (["tune"], "--rule"),
        (["margins", "--kp", "1"], "give the plant"),
        (["margins", "--gain", "1", "--kp", "1"], "both --gain and --dead-time"),
    ],
)
def test_tune_bad_input(capsys, argv, needle):
    code, out, err = run(capsys, *argv)
    assert code == 2, err
    assert needle in err and "Traceback" not in err and out == ""


def test_verify_cli(capsys, tmp_path):
    out_dir = tmp_path / "v"
    code, out, err = run(
        capsys,
        "verify",
        "--vehicle",
        "kadam-tiwari",
        "--rule",
        "paper",
        "--gain-margin",
        "2",
        "--fit-method",
        "paper",
        "--steps",
        "1",
        "--dt",
        "0.05",
        "--out",
        str(out_dir),
        "--json",
    )
    assert code == 0, err
    data = json.loads(out)
    assert data["rule"] == "paper" and data["verified"] is True
    assert (out_dir / "verification.html").exists() and (out_dir / "verification.json").exists()
    code, _, err = run(
        capsys, "verify", "--vehicle", "kadam-tiwari", "--rule", "paper", "--out", str(out_dir)
    )
    assert code == 2 and "already exists" in err


def test_verify_strict_and_refusals(capsys):
    argv = ["verify", "--vehicle", "dsrv", "--rule", "gain-margin", "--gain-margin", "2",
            "--phase-margin-deg", "60", "--steps", "20", "--quiet", "--strict"]  # fmt: skip
    # the agreement required: 3.2 % > 2 % of a 20 m step fails the design
    code, out, _ = run(capsys, *argv, "--require-agreement")
    assert code == 1 and out.rstrip().endswith("NOT VERIFIED") and "FAILS" in out
    assert "differs from the linear one by 3.2" in out and "(required)" in out
    # by default the departure is reported: the nonlinear run settles, no limit cycle
    code, out, _ = run(capsys, *argv)
    assert code == 0 and out.rstrip().endswith("\nVERIFIED"), out
    assert "differs from the linear one by 3.2" in out and "reported, not required" in out
    assert "passes: settled to 2 %, no limit cycle at the travel limit" in out
    code, _, err = run(capsys, "verify", "--vehicle", "remus-100", "--rule", "paper",
                       "--structure", "single", "--quiet")  # fmt: skip
    assert code == 2 and "inner pitch loop" in err and "Traceback" not in err
    assert "--structure cascade" in err  # where to go instead
    # auto: the cascade, its outer loop by --rule, on the linear and the nonlinear vehicle
    code, out, err = run(capsys, "verify", "--vehicle", "remus-100", "--rule", "paper",
                         "--steps", "1", "--json")  # fmt: skip
    d = json.loads(out)
    assert d["structure"] == "cascade" and d["design"]["outer_rule"] == "paper"
    assert code == (0 if d["verified"] else 1) and "using the cascade" in err
    assert d["steps"][0]["diverged"] == {"linear": False, "nonlinear": False,
                                         "linear_unlimited": False}  # fmt: skip
    for argv, needle in [
        (["verify", "--rule", "nope"], "unknown tuning rule"),
        (["verify", "--rule", "paper", "--speed", "0"], "speed"),
        (["verify", "--rule", "paper", "--steps", "-1"], "step"),
        (["verify", "--rule", "paper", "--dt", "0"], "dt"),
        (["verify", "--rule", "paper", "--saturation-deg", "x"], "--saturation-deg"),
        # a travel limit no stern plane has: refused before the work, not an overflow after
        (["verify", "--rule", "paper", "--saturation-deg", "1e-308"], "0.01 to 90 degrees"),
        (["simulate", "--kp", "1", "--rate-limit-deg-s", "1e-308"], "0.01 to 1e5"),
        (["verify"], "--rule"),
    ]:
        code, _, err = run(capsys, *argv, "--quiet")
        assert code == 2 and needle in err, (argv, err)


def test_simulate_with_observer_removes_offset(capsys):
    import math

    base = [
        "simulate",
        *PAPER_PD_ON_IPDT,
        "--step",
        "0",
        "--disturbance",
        "step:2@5",
        "--t-end",
        "80",
        "--json",
    ]
    code, out, _ = run(capsys, *base)
    pd = json.loads(out)
    # PD alone: offset -d_u/kp (closed form)
    assert pd["metrics"]["steady_state_error"] == pytest.approx(
        -math.radians(2) / 0.2236, rel=1e-4
    )
    code, out, _ = run(capsys, *base, "--observer", "1")
    assert code == 0
    dob = json.loads(out)
    assert abs(dob["metrics"]["steady_state_error"]) < 1e-6
    # equivalent integral gain Kp/(lambda + d)
    assert dob["equivalent_integral_gain"] == pytest.approx(0.2236 / 1.5, rel=1e-12)
    assert (
        dob["margins_with_observer"]["gain_margin"]
        < dob["margins_without_observer"]["gain_margin"]
    )
    code, _, err = run(capsys, *base, "--observer", "0")
    assert code == 2 and "lambda" in err and "Traceback" not in err


def test_robustness_cli(capsys, tmp_path):
    argv = [
        "robustness",
        "--samples",
        "64",
        "--spread",
        "20",
        "--t-end",
        "20",
        "--dt",
        "0.02",
        "--margins",
        "8",
        "--seed",
        "7",
        "--no-progress",
        "--json",
    ]
    code, out, err = run(capsys, *argv)
    assert code == 0, err
    first = json.loads(out)
    code, out, _ = run(capsys, *argv)
    assert json.loads(out)["summary"] == first["summary"]  # seeded: bit-reproducible
    out_dir = tmp_path / "rob"
    code, out, _ = run(capsys, *argv[:-1], "--out", str(out_dir))
    assert code == 0 and "variants" in out
    assert (out_dir / "summary.json").exists()
    for bad, needle in [
        (["--spread", "-5"], "spread"),
        (["--spread", "150"], "spread"),
        (["--samples", "0"], "samples"),
        (["--dask", "tcp://127.0.0.1:1", "--dask-timeout", "2"], "scheduler"),
    ]:
        code, _, err = run(capsys, "robustness", "--samples", "8", "--no-progress", *bad)
        assert code == 2 and needle in err.lower() and "Traceback" not in err, (bad, err)


def test_permanent_saturation_reported_without_observer(capsys):
    """A load beyond the 30 deg authority is reported, not hidden (issue #7)."""

    def messages(load: str) -> list[str]:
        code, out, err = run(
            capsys,
            "simulate",
            *PAPER_PD_ON_IPDT,
            "--step",
            "0",
            "--disturbance",
            load,
            "--t-end",
            "60",
            "--json",
        )
        assert code == 0, err
        return json.loads(out)["messages"]

    assert any(
        m.startswith("permanent saturation") and "no controller" in m
        for m in messages("constant:40")
    )
    assert not any(m.startswith("permanent saturation") for m in messages("constant:20"))


def test_an_output_that_is_a_device_fifo_or_folder_is_refused_and_left_as_it_was(capsys, tmp_path):
    # An atomic rename over a device node replaces the node with a regular file (run as
    # root, `--csv /dev/null` would replace the system's /dev/null): such outputs are refused
    # before anything is computed, and nothing is written beside them.
    import os
    import stat

    fifo_csv, fifo_png, folder = tmp_path / "p.csv", tmp_path / "p.png", tmp_path / "d.png"
    os.mkfifo(fifo_csv)
    os.mkfifo(fifo_png)
    folder.mkdir()
    cases = [("--csv", "/dev/null"), ("--csv", str(fifo_csv)), ("--csv", str(tmp_path))]
    cases += [("--csv", "."), ("--plot", str(fifo_png)), ("--plot", str(folder))]
    for flag, target in cases:
        code = main(["simulate", "--kp", "0.2", "--kd", "0.3", "--t-end", "1", flag, target])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1, (target, err)
        assert "give the path of a regular file" in err, (target, err)
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    assert stat.S_ISFIFO(os.stat(fifo_csv).st_mode) and stat.S_ISFIFO(os.stat(fifo_png).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.png", "p.csv", "p.png"]
    assert list(folder.iterdir()) == []


def test_a_symlinked_output_is_written_through_and_the_link_kept(capsys, tmp_path):
    real = tmp_path / "real.csv"
    real.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    assert main(["simulate", "--kp", "0.2", "--t-end", "1", "--csv", str(link)]) == 0
    capsys.readouterr()
    assert link.is_symlink() and real.read_text().startswith("time,reference,depth,")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.csv", "real.csv"]


def test_an_empty_output_name_is_refused(capsys):
    assert main(["simulate", "--kp", "0.2", "--t-end", "1", "--csv", ""]) == 2
    assert "empty" in capsys.readouterr().err


def test_a_full_disk_while_writing_gives_one_line_and_no_temporary_file(
    capsys, tmp_path, monkeypatch
):
    import errno

    from auvdepth.simulation.results import SimulationResult

    def full(self, path):
        with open(path, "w") as f:
            f.write("t_s")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(SimulationResult, "write_csv", full)
    out = tmp_path / "run.csv"
    assert main(["simulate", "--kp", "0.2", "--t-end", "1", "--csv", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left on device" in err
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- hostile input


@pytest.mark.parametrize(
    "command", [["reproduce"], ["verify", "--rule", "paper"], ["robustness", "--no-progress"]]
)
def test_an_out_folder_that_cannot_be_written_is_refused_before_the_work(
    capsys, tmp_path, command
):
    # one line and no progress line: the computation (7 s for reproduce) never starts
    regular, fifo = tmp_path / "file", tmp_path / "fifo"
    regular.write_text("keep")
    import os

    os.mkfifo(fifo)
    cases = [
        ("", "name is empty"),
        (str(regular), "is a file, not a folder"),
        (str(fifo), "device, FIFO or socket"),
        ("/dev/null", "device, FIFO or socket"),
        (str(regular / "out"), "Not a directory"),
    ]
    if os.path.isdir("/proc/self"):
        cases.append(("/proc/x", "cannot create --out '/proc/x'"))
    for target, needle in cases:
        code, out, err = run(capsys, *command, "--out", target)
        assert code == 2 and err.count("\n") == 1 and needle in err, (target, err)
        assert out == ""
    assert regular.read_text() == "keep" and sorted(os.listdir(tmp_path)) == ["fifo", "file"]


def test_a_full_disk_while_writing_an_out_folder_is_one_line_and_leaves_nothing(
    capsys, tmp_path, monkeypatch
):
    import errno
    from pathlib import Path

    def full(real):
        def write(self, *args, **kwargs):
            if ".tmp-" in str(self):  # inside the temporary output folder only
                raise OSError(errno.ENOSPC, "No space left on device")
            return real(self, *args, **kwargs)

        return write

    # the first writes into the folder: figures/ (before any figure is drawn), the JSON
    monkeypatch.setattr(Path, "mkdir", full(Path.mkdir))
    monkeypatch.setattr(Path, "write_text", full(Path.write_text))
    out = tmp_path / "v"
    argv = ["verify", "--rule", "paper", "--gain-margin", "2", "--steps", "1", "--t-end", "10"]
    code, _, err = run(capsys, *argv, "--quiet", "--out", str(out))
    assert code == 2 and err.count("\n") == 1, err
    assert "No space left on device" in err and f"'{out}" in err and "free some space" in err
    assert list(tmp_path.iterdir()) == []


def test_an_unexpected_error_is_one_line_exit_3_and_its_traceback_with_debug(capsys, monkeypatch):
    import auvdepth.cli.model as model

    def broken(args):
        return 1 / 0

    monkeypatch.setattr(model, "_cmd_presets", broken)
    code, out, err = run(capsys, "presets")
    assert code == 3 and err.count("\n") == 1 and out == ""
    assert err.startswith("auvdepth presets: unexpected error ZeroDivisionError: division by zero")
    assert "bug" in err and "--debug" in err and "Traceback" not in err
    code, _, err = run(capsys, "--debug", "presets")
    assert code == 3 and "Traceback (most recent call last)" in err and "in broken" in err
    assert err.splitlines()[-1].startswith("auvdepth presets: unexpected error")
    assert main(["--help"]) == 0 and "--debug" in capsys.readouterr().out


def test_bad_dask_addresses_and_timeouts_are_one_line_before_the_work(capsys):
    base = ["robustness", "--samples", "8", "--no-progress"]
    for bad, needle in [
        (["--dask", "inproc://x"], "inproc:// only reaches"),
        (["--dask", "tls://127.0.0.1:1"], "tls:// needs certificates"),
        (["--dask", "ws://127.0.0.1:1"], "ws:// transport is not supported"),
        (["--dask", "127.0.0.1"], "not a scheduler address"),
        (["--dask", "tcp://127.0.0.1:99999"], "port 1-65535"),
        (["--dask", "::1:8786"], "IPv6 host in brackets"),
        (["--dask", ""], "tcp://HOST:PORT, HOST:PORT or 'local'"),
        (["--dask-timeout", "1e308"], "(0, 3600]"),
        (["--dask-timeout", "nan"], "(0, 3600]"),
        (["--dask-timeout", "0"], "(0, 3600]"),
    ]:
        code, _, err = run(capsys, *base, *bad)
        assert code == 2 and err.count("\n") == 1 and needle in err, (bad, err)


def test_a_peer_that_does_not_speak_dask_is_one_line(capsys):
    # a loopback server that greets like an SSH server: its banner read as a Dask frame
    # length asked numpy for 2.82 EiB
    pytest.importorskip("distributed")
    import socket
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    server.settimeout(0.2)
    stop = threading.Event()

    def greet():
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except OSError:
                continue
            with conn:
                conn.sendall(b"SSH-2.0-OpenSSH_9.6p1 Ubuntu-3ubuntu13\r\n")

    thread = threading.Thread(target=greet, daemon=True)
    thread.start()
    address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
    try:
        code, _, err = run(
            capsys, "robustness", "--samples", "8", "--no-progress", "--dask", address,
            "--dask-timeout", "3",
        )  # fmt: skip
    finally:
        stop.set()
        thread.join(timeout=5)
        server.close()
    assert code == 2 and err.count("\n") == 1 and "does not speak the Dask protocol" in err, err


def _signalled_verify(tmp_path, signum, when):
    """Run `auvdepth verify --out v` and send ``signum`` once ``when(proc)`` is true."""
    import os
    import signal
    import time

    argv = [sys.executable, "-m", "auvdepth", "verify", "--rule", "paper", "--gain-margin"]
    argv += ["2", "--steps", "1", "--t-end", "20", "--out", "v"]
    proc = subprocess.Popen(
        argv,
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        # as from a terminal: a shell's background job (a CI script run with &) starts its
        # children with SIGINT ignored, and the command rightly leaves an ignored one alone
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 60
    while not when(proc) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    os.kill(proc.pid, signum)
    _, err = proc.communicate(timeout=60)
    return proc.returncode, err


@pytest.mark.parametrize(("signame", "status"), [("SIGTERM", 143), ("SIGINT", 130)])
def test_a_signal_while_writing_exits_128_plus_n_with_one_line_and_no_temporary(
    tmp_path, signame, status
):
    import signal

    def writing(proc):
        return any(p.name.startswith(".v.tmp-") for p in tmp_path.iterdir())

    code, err = _signalled_verify(tmp_path, getattr(signal, signame), writing)
    lines = [line for line in err.splitlines() if not line.startswith("[")]  # progress
    assert code == status and len(lines) == 1, err
    assert lines[0].startswith("auvdepth verify: ") and "Traceback" not in err
    assert [p.name for p in tmp_path.iterdir()] == []


def test_sigint_during_the_imports_exits_130_without_a_traceback(tmp_path):
    import signal

    def started(proc):  # the first progress line: scipy and the models are being imported
        return proc.stderr.readline() != ""

    code, err = _signalled_verify(tmp_path, signal.SIGINT, started)
    lines = [line for line in err.splitlines() if not line.startswith("[")]  # progress
    assert code == 130 and lines == ["auvdepth verify: interrupted"], err


# ----------------------------------------------------------- defaults and flags that apply


def _robustness_rules() -> list[str]:
    """The --rule choices that 'auvdepth robustness --help' lists."""
    import argparse

    from auvdepth.cli import build_parser

    parser = build_parser(["robustness"])
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    rule = next(a for a in sub.choices["robustness"]._actions if a.dest == "rule")
    return list(rule.choices)


def test_robustness_help_lists_every_rule():
    from auvdepth.design.rules import rule_names

    assert _robustness_rules() == list(rule_names())


FAST_RUNS = {
    "tune": ["tune", "--json"],
    "simulate": ["simulate", "--t-end", "2", "--dt", "0.1", "--json"],
    "verify": ["verify", "--t-end", "4", "--dt", "0.1", "--steps", "1", "--quiet", "--json"],
    "robustness": [
        "robustness", "--samples", "5", "--margins", "2", "--t-end", "2", "--dt", "0.1",
        "--no-progress", "--json",
    ],
}  # fmt: skip


@pytest.mark.parametrize("command", list(FAST_RUNS))
@pytest.mark.parametrize("rule", _robustness_rules())
def test_every_rule_runs_with_its_default_specification(capsys, command, rule):
    # --gain-margin defaults to 2 for the rules that take one ('paper', 'gain-margin')
    # and to none for the others, which refuse one
    code, out, err = run(capsys, *FAST_RUNS[command], "--rule", rule)
    data = json.loads(out)
    # verify's 4 s runs do not settle: not verified, exit status 1
    assert code == (1 if command == "verify" and not data["verified"] else 0), err
    if command == "tune":
        assert data["rule"] == rule
        takes = rule in ("paper", "gain-margin")
        assert data["specification"]["gain_margin"] == (2.0 if takes else None)


def test_a_gain_margin_for_a_rule_without_one_is_refused_with_the_rules_that_take_one(capsys):
    code, _, err = run(capsys, *FAST_RUNS["robustness"], "--rule", "zn-pid", "--gain-margin", "3")
    assert code == 2 and len(err.splitlines()) == 1
    assert "'zn-pid' does not take gain_margin; rules that do: paper, gain-margin" in err


def test_plot_states_is_written_without_plot(capsys, tmp_path):
    import matplotlib.image

    path = tmp_path / "states.png"
    code, _, err = run(capsys, "simulate", "--kp", "0.2", "--t-end", "2", "--dt", "0.1",
                       "--plot-states", str(path))  # fmt: skip
    assert code == 0, err
    assert matplotlib.image.imread(path).shape[2] in (3, 4)  # a PNG image


def test_plot_states_on_an_ipdt_plant_is_refused_before_the_work(capsys, tmp_path):
    path = tmp_path / "states.png"
    code, out, err = run(capsys, "simulate", *PAPER_PD_ON_IPDT, "--plot-states", str(path))
    assert code == 2 and out == "" and len(err.splitlines()) == 1
    assert "--plot-states does not apply to an IPDT plant" in err
    assert list(tmp_path.iterdir()) == []


def test_paper_designs_exit_status_says_whether_all_are_verified(capsys):
    """0 verified, 1 not verified (with or without --strict), 2 bad input."""
    argv = ["verify", "--paper-designs", "--dt", "0.5", "--steps", "1", "--quiet", "--json"]
    code, out, _ = run(capsys, *argv)
    verified = [v["verified"] for v in json.loads(out)["verifications"]]
    assert not all(verified)  # Table II's Am = 1 is unstable on the dsrv
    assert code == 1
    code, out, _ = run(capsys, *argv, "--strict")
    assert code == 1
    assert [v["verified"] for v in json.loads(out)["verifications"]] == verified
    assert run(capsys, *argv, "--dt", "-1")[0] == 2


@pytest.mark.parametrize(
    "extra",
    [["--out", "OUT"], ["--rule", "paper"], ["--vehicle", "dsrv"], ["--t-end", "90"]],
)
def test_paper_designs_refuse_the_flags_of_one_design_before_the_work(capsys, tmp_path, extra):
    extra = [str(tmp_path / "v") if x == "OUT" else x for x in extra]
    code, out, err = run(capsys, "verify", "--paper-designs", "--quiet", *extra)
    assert code == 2 and out == "" and len(err.splitlines()) == 1
    assert f"{extra[0]} does not apply with --paper-designs" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["simulate", *PAPER_PD_ON_IPDT, "--speed", "3"], "--speed does not apply to an IPDT"),
        (["simulate", *PAPER_PD_ON_IPDT, "--vehicle", "dsrv"], "--vehicle does not apply"),
        (["simulate", "--kp", "1", "--gain-margin", "3"], "--gain-margin does not apply without"),
        (["simulate", "--kp", "1", "--phase-margin-deg", "50"], "--phase-margin-deg does not"),
        (["simulate", "--kp", "1", "--fit-method", "least-squares"], "--fit-method does not"),
        (["simulate", "--rule", "paper", "--derivative-filter-time", "0.1"], "--rule design"),
        (["simulate", "--kp", "1", "--commands", "0:1", "--step", "3"], "with --commands"),
        (["simulate", "--kp", "1", "--no-saturation", "--saturation-deg", "9"], "--no-saturation"),
        (["tune", "--list", "--rule", "paper"], "--rule does not apply with --list"),
        (["tune", "--compare", "--rule", "paper"], "--rule does not apply with --compare"),
        (["tune", "--gain", "1", "--dead-time", "1", "--rule", "paper", "--speed", "3"],
         "--speed does not apply without --vehicle"),
        (["tune", "--gain", "1", "--dead-time", "1", "--rule", "zn-pid", "--fit-method",
          "frequency"], "--fit-method does not apply with --gain/--dead-time"),
        (["margins", "--gain", "1", "--dead-time", "1", "--kp", "1", "--extra-delay", "1"],
         "--extra-delay does not apply without --vehicle"),
        (["model", "--compare-conventions", "--convention", "fossen"], "--convention does not"),
        (["verify", "--rule", "paper", "--force"], "--force does not apply without --out"),
        (["robustness", "--force"], "--force does not apply without --out"),
        (["robustness", "--dask-timeout", "5"], "--dask-timeout does not apply without --dask"),
    ],
)  # fmt: skip
def test_a_flag_that_cannot_apply_is_refused_with_its_reason(capsys, argv, needle):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == "" and len(err.splitlines()) == 1, err
    assert needle in err


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["simulate", "--kp", "1", "--csv", ""], "output file name is empty"),
        (["reproduce", "--out", ""], "output folder name is empty"),
        (["reproduce", "--phase-margin-deg=-inf"], "finite number in (0, 180) deg, got -inf"),
        (["reproduce", "--phase-margin-deg=-5"], "phase margin must be > 0 deg"),
        # no phase margin is the largest-Kp design: leave the flag out (0 is not a margin)
        (["reproduce", "--phase-margin-deg=0"], "phase margin must be > 0 deg"),
    ],
)
def test_empty_outputs_and_a_negative_phase_margin_are_refused(capsys, argv, needle):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == "" and len(err.splitlines()) == 1, err
    assert needle in err


def test_a_huge_integer_is_shown_by_its_magnitude(capsys):
    code, _, err = run(capsys, "robustness", "--samples", "1" + "0" * 308)
    assert code == 2 and len(err.splitlines()) == 1
    assert "got 1e+308" in err and "0" * 20 not in err


def test_every_command_prints_its_help(capsys):
    """--help of every command renders (argparse formats help text with %: a '%' of an
    allowed range must be escaped, or the help itself fails)."""
    from auvdepth.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.choices and "tune" in a.choices)
    for name in sub.choices:
        code, out, err = run(capsys, name, "--help")
        assert code == 0 and out.startswith("usage: auvdepth"), (name, err)


def test_tune_designs_a_cascade_where_no_single_loop_can(capsys):
    code, out, err = run(capsys, "tune", "--vehicle", "remus-100")
    assert code == 0, err
    assert "open-loop unstable" in out and "using the cascade" in out
    assert "stern plane (both loops closed)" in out and "bandwidth separation" in out
    code, out, _ = run(capsys, "tune", "--vehicle", "remus-100", "--json")
    d = json.loads(out)
    assert d["structure"] == "cascade" and d["margins"]["stable"] is True
    assert d["gains"]["inner"]["kp"] * math.radians(15.0) >= -math.radians(13.6) - 1e-12
    for argv, needle in [
        (["tune", "--structure", "cascade"], "needs --vehicle"),
        (["tune", "--vehicle", "dsrv", "--inner-rule", "pole-placement"], "--structure cascade"),
        (["tune", "--vehicle", "remus-100", "--compare"], "to a cascade"),
    ]:
        code, _, err = run(capsys, *argv)
        assert code == 2 and needle in err and "Traceback" not in err, (argv, err)


def test_simulate_runs_the_cascade_on_a_vehicle_no_single_loop_holds(capsys):
    code, out, err = run(capsys, "simulate", "--vehicle", "remus-100", "--t-end", "100", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["metrics"]["settling_time"] < 30.0 and not d["diverged"]
    assert any("using the cascade" in n for n in d["notes"])
    assert any("cascade margins at the stern plane" in n for n in d["notes"])
    # with given single-loop gains the user gets the single loop, which cannot hold it
    code, out, _ = run(capsys, "simulate", "--vehicle", "remus-100", "--kp", "0.2", "--kd",
                       "0.3", "--t-end", "20", "--json")  # fmt: skip
    assert code == 0 and json.loads(out)["loop_stable"] is False
    code, _, err = run(capsys, "simulate", "--structure", "cascade", "--gain", "1",
                       "--dead-time", "0.5")  # fmt: skip
    assert code == 2 and "needs a vehicle" in err
    # an outer rule and its Am: the cascade's, not a fit of the vehicle (there is none)
    code, out, err = run(capsys, "simulate", "--vehicle", "remus-100", "--rule", "paper",
                         "--gain-margin", "4", "--t-end", "20", "--json")  # fmt: skip
    assert code == 0, err
    code, tuned, err = run(capsys, "tune", "--vehicle", "remus-100", "--rule", "paper",
                           "--gain-margin", "4", "--json")  # fmt: skip
    assert json.loads(out)["gains"] == json.loads(tuned)["gains"]
    assert json.loads(tuned)["outer_rule"] == "paper"


def test_simulate_takes_the_vehicles_servo(capsys):
    """dsrv: DSRV.py's 1 s lag, its limit on the servo's state (as simulate_nonlinear)."""
    base = ["simulate", "--vehicle", "dsrv", "--kp", "0.2", "--kd", "0.3", "--t-end", "30",
            "--step", "20", "--json"]  # fmt: skip
    from auvdepth.models.controller import ControllerGains
    from auvdepth.models.linear import build_linear_model
    from auvdepth.models.vehicle import load_vehicle
    from auvdepth.simulation.linear import simulate

    own = json.loads(run(capsys, *base)[1])
    v = load_vehicle("dsrv")
    lib = simulate(build_linear_model(v), ControllerGains(kp=0.2, kd=0.3), t_end=30.0,
                   dt=0.01, reference=20.0, saturation=v.servo.travel_limit,
                   actuator_time_constant=1.0, limit_on="state")  # fmt: skip
    assert own["metrics"]["iae"] == pytest.approx(lib.metrics.iae, rel=1e-12)
    none = json.loads(run(capsys, *base, "--actuator-time-constant", "0")[1])
    assert none["metrics"]["iae"] != pytest.approx(lib.metrics.iae, rel=1e-3)


def test_margins_of_a_given_cascade_at_each_break_point(capsys):
    from auvdepth.analysis.cascade import cascade_margins
    from auvdepth.models.controller import CascadeGains, ControllerGains
    from auvdepth.models.linear import build_linear_model
    from auvdepth.models.vehicle import load_vehicle

    code, out, err = run(capsys, "margins", "--vehicle", "remus-100", "--structure", "cascade",
                         "--kp=-0.25", "--kd=-0.07", "--inner-kp=-0.49", "--inner-kd=-1.3",
                         "--extra-delay", "0.1", "--json")  # fmt: skip
    assert code == 0, err
    d = json.loads(out)["margins"]
    gains = CascadeGains(ControllerGains(kp=-0.25, kd=-0.07), ControllerGains(kp=-0.49, kd=-1.3))
    m = cascade_margins(build_linear_model(load_vehicle("remus-100")), gains, input_delay=0.1)
    assert d["stern_plane"]["delay_margin"] == pytest.approx(m.stern_plane.delay_margin)
    assert d["stable"] is True and d["pitch_command"]["gain_margin"] > 1.0
    for argv, needle in [
        (["margins", "--gain", "1", "--dead-time", "0.5", "--kp", "0.2", "--inner-kp", "1"],
         "--structure cascade"),
        (["margins", "--structure", "cascade", "--kp", "0.2", "--inner-kp", "1"], "--vehicle"),
        (["margins", "--vehicle", "dsrv", "--structure", "cascade", "--kp", "0.2"],
         "--inner-kp"),
    ]:  # fmt: skip
        code, _, err = run(capsys, *argv)
        assert code == 2 and needle in err, (argv, err)
