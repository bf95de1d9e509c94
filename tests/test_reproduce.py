"""`auvdepth reproduce`: the paper's numbers, figures and report, written atomically."""

from __future__ import annotations

import json

import pytest

from auvdepth.cli import main
from auvdepth.models.paper import PRINTED_TABLE_II

FIGURES = [
    "fig2_ipdt_approximation",
    "fig3_step_paper_ipdt",
    "fig3_step_linear_model",
    "fig4_gain_margins_paper_ipdt",
    "fig4_gain_margins_linear_model",
    "fig5_bode_paper_ipdt",
    "fig5_bode_linear_model",
    "fig6_depth_commands",
    "fig7_heave_pitch",
    "fig8_recommended_vs_paper",
    "fig9_load_rejection_ipdt",
    "fig9_load_rejection_full",
]


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    target = tmp_path_factory.mktemp("r") / "out"
    assert main(["reproduce", "--out", str(target), "--quiet"]) == 0
    return target


@pytest.fixture(scope="module")
def results(out):
    return json.loads((out / "results.json").read_text())


def test_table_ii_reproduced(results):
    rows = {r["gain_margin_requested"]: r for r in results["table_II"]}
    for am, (kp, kd) in PRINTED_TABLE_II.items():
        # as printed, to half a unit of the 4th decimal
        assert rows[am]["kp"] == pytest.approx(kp, abs=5e-5)
        assert rows[am]["kd"] == pytest.approx(kd, abs=5e-5)
        assert rows[am]["kp_printed"] == kp
        # recomputed: the rule never achieves Am on its own IPDT model; with the exact delay
        # GM < lim |L| ^-1 = 1/(K Kd) = 1/d = 2 (a closed-form bound)
        gm = rows[am]["gain_margin_paper_ipdt"]
        assert gm < 1 / (1.47 * rows[am]["kd"])
        assert abs(gm - am) > 1e-2
    assert rows[1.0]["gain_margin_paper_ipdt"] == pytest.approx(1.95, abs=0.005)
    assert rows[3.0]["gain_margin_paper_ipdt"] == pytest.approx(1.99, abs=0.005)


def test_results_carry_printed_and_computed(results):
    errata = {e["quantity"]: e for e in results["model"]["errata"]}
    assert errata["eqs. (16)-(18), K"]["printed"] == 1.47
    assert errata["eqs. (16)-(18), K"]["computed"] == pytest.approx(0.7816, abs=5e-5)
    assert results["printed_table_I"]["M_theta"] == "0.156276/u0^2"
    assert results["ipdt_fits"]["paper"]["end_ratio"] == pytest.approx(1.9, abs=0.05)
    for design in results["designs"]:
        for plant in ("paper_ipdt", "fitted_ipdt", "linear_model"):
            ach = design["achieved"][plant]
            assert set(ach) >= {
                "gain_margin",
                "phase_margin_deg",
                "delay_margin",
                "max_sensitivity",
                "stable",
            }
        assert set(design["step_metrics"]) == {"paper_ipdt", "linear_model"}
    # the Table II designs on the nonlinear vehicle: 3 designs x 2 vehicles x 2 steps
    rows = results["nonlinear_verification"]["rows"]
    assert len(rows) == 12
    # load rejection: PD keeps d_u/kp, observer and PID remove it (on both plants)
    lr = {(r["controller"], r["plant"]): r for r in results["load_rejection"]["rows"]}
    assert len(lr) == 6
    for (controller, _plant), r in lr.items():
        if controller == "PD":
            assert r["steady_state_error"] == pytest.approx(
                r["predicted_steady_state_error"], rel=1e-3
            )
        else:
            assert abs(r["steady_state_error"]) < 1e-3
    rec = results["recommended_design"]
    assert rec["achieved"]["fitted_ipdt"]["gain_margin"] == pytest.approx(2.0, rel=1e-9)
    # strict JSON: no NaN or Infinity anywhere
    json.loads((results and json.dumps(results)), parse_constant=pytest.fail)


def test_figures_written(out, results):
    names = sorted(p.name for p in (out / "figures").iterdir())
    assert names == sorted(f"{f}.{ext}" for f in FIGURES for ext in ("png", "svg"))
    assert results["figures"] == names


def test_report_self_contained(out):
    html = (out / "report.html").read_text()
    assert html.startswith("<!DOCTYPE html>")
    for needle in (
        "Printed vs computed",
        "Table II",
        "Recommended design",
        "PD + observer",
        "erratum",
        "data:image/png;base64,",
    ):
        assert needle in html
    assert html.count("<img") == len(FIGURES)
    assert "http://" not in html and "https://" not in html  # nothing fetched


def test_refuses_existing_and_force(out, capsys, tmp_path):
    code = main(["reproduce", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "already exists" in err and "--force" in err
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["reproduce", "--out", str(f), "--force", "--quiet"]) == 2
    assert "is a file" in capsys.readouterr().err


def test_failure_leaves_no_half_report(tmp_path, monkeypatch, capsys):
    """A failure part-way through the figures (a full disk) is one line, and the old folder
    is left as it was."""
    import auvdepth.report.figures as plotting

    real = plotting.save_figure
    calls = []

    def failing(fig, stem, *a, **k):
        calls.append(stem)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        return real(fig, stem, *a, **k)

    monkeypatch.setattr(plotting, "save_figure", failing)
    target = tmp_path / "o"
    target.mkdir()
    (target / "old.txt").write_text("previous run")
    code = main(["reproduce", "--out", str(target), "--force", "--quiet", "--dt", "0.05"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "No space left on device" in err
    assert len(calls) == 3
    assert [p.name for p in tmp_path.iterdir()] == ["o"]  # no temporary folder left
    assert [p.name for p in target.iterdir()] == ["old.txt"]


def test_progress_lines_and_force(out, capsys):
    before = (out / "results.json").read_text()
    assert main(["reproduce", "--out", str(out), "--force"]) == 0
    err = capsys.readouterr().err.splitlines()
    stages = [line.split("] ", 1)[1].split(":")[0] for line in err]
    assert stages[:2] == ["model", "identify"] and "figures" in stages and stages[-1] == "done"
    assert (out / "results.json").read_text() == before  # deterministic
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize(
    ("flag", "value"), [("--dt", "0"), ("--t-end", "-1"), ("--gain-margin", "0.5")]
)
def test_bad_input(tmp_path, capsys, flag, value):
    target = tmp_path / "b"
    assert main(["reproduce", "--out", str(target), "--quiet", flag, value]) == 2
    assert not target.exists()
    assert "Traceback" not in capsys.readouterr().err
