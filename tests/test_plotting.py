"""Figures are checked on the data they plot, not on pixels."""

from __future__ import annotations

import numpy as np
import pytest

from auvdepth.models.controller import ControllerGains
from auvdepth.models.ipdt import PAPER_IPDT, IPDTModel, evaluate_fit
from auvdepth.models.linear import build_linear_model
from auvdepth.models.transfer import TransferFunctionModel
from auvdepth.report.figures import (
    figure_bode,
    figure_identification,
    figure_states,
    figure_step,
    save_figure,
)
from auvdepth.simulation.linear import simulate


@pytest.fixture(scope="module")
def runs(paper_vehicle):
    g = ControllerGains(kp=0.2236, kd=0.3401)
    model = build_linear_model(paper_vehicle, "paper")
    return {
        "ipdt": simulate(PAPER_IPDT, g, t_end=10, dt=0.05),
        "linear": simulate(model, g, t_end=10, dt=0.05),
    }


def test_identification_plots_true_response_and_fits():
    t = np.linspace(0, 5, 51)
    true = 2.0 * np.maximum(t - 0.3, 0)
    plant = TransferFunctionModel([2.0], [1.0, 0.0], input_delay=0.3)
    fit = evaluate_fit(IPDTModel(1.5, 0.2), plant, window=5.0, method="test")
    fig = figure_identification(t, true, [fit])
    lines = fig.axes[0].get_lines()
    np.testing.assert_array_equal(lines[0].get_ydata(), true)
    np.testing.assert_allclose(lines[1].get_ydata(), 1.5 * np.maximum(t - 0.2, 0))
    assert "K = 1.5" in lines[1].get_label()


def test_step_figure_plots_depth_and_degrees(runs):
    fig = figure_step(runs, "t")
    ax_z, ax_d = fig.axes
    labels = [ln.get_label() for ln in ax_z.get_lines()]
    assert labels == ["command", "ipdt", "linear"]
    np.testing.assert_array_equal(ax_z.get_lines()[2].get_ydata(), runs["linear"].depth)
    np.testing.assert_allclose(
        ax_d.get_lines()[0].get_ydata(), np.degrees(runs["ipdt"].stern_plane)
    )
    assert ax_z.yaxis_inverted()  # depth positive down is drawn downwards


def test_states_figure_skips_ipdt(runs):
    fig = figure_states(runs, "t")
    assert [len(ax.get_lines()) for ax in fig.axes] == [1, 1, 1]
    np.testing.assert_allclose(
        fig.axes[1].get_lines()[0].get_ydata(), np.degrees(runs["linear"].pitch)
    )


def test_bode_figure_marks_margins():
    from auvdepth.analysis.frequency import loop_frequency_response, stability_margins

    g = ControllerGains(kp=0.2236, kd=0.3401)
    w = np.logspace(-2, 2, 400)
    L = loop_frequency_response(g, PAPER_IPDT, w)
    m = stability_margins(g, PAPER_IPDT)
    fig = figure_bode({"Am=2": (w, L)}, {"Am=2": m})
    ax_m, ax_p = fig.axes
    np.testing.assert_allclose(ax_m.get_lines()[0].get_ydata(), 20 * np.log10(np.abs(L)))
    marker = ax_m.get_lines()[1]
    assert marker.get_xdata()[0] == pytest.approx(m.phase_crossover_frequency)
    assert marker.get_ydata()[0] == pytest.approx(-20 * np.log10(m.gain_margin))
    pm_marker = ax_p.get_lines()[1]
    assert pm_marker.get_xdata()[0] == pytest.approx(m.gain_crossover_frequency)
    assert pm_marker.get_ydata()[1] == pytest.approx(-180 + m.phase_margin_deg)


def test_save_png_and_svg(tmp_path, runs):
    paths = save_figure(figure_step(runs, "t"), tmp_path / "f")
    assert [p.suffix for p in paths] == [".png", ".svg"]
    assert paths[0].read_bytes()[:4] == b"\x89PNG"
    assert "<svg" in paths[1].read_text()[:500]
