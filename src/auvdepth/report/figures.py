"""Figures of the paper's pipeline (Kadam & Tiwari Figs. 2-7), drawn with matplotlib.

Each function returns a :class:`matplotlib.figure.Figure` built without pyplot (no global
state, no display needed); :func:`save_figure` writes it as PNG and SVG. matplotlib is
imported only when a figure is made. Axes show degrees where a person reads angles; the
data passed in are SI and radians.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from auvdepth.models.ipdt import IPDTFit
    from auvdepth.simulation.results import SimulationResult

__all__ = [
    "figure_bode",
    "figure_identification",
    "figure_states",
    "figure_step",
    "save_figure",
]

_STYLE = {"linewidth": 1.6}


def _figure(rows: int, height: float = 2.6, width: float = 7.5) -> tuple[Figure, Any]:
    from matplotlib.figure import Figure

    total = height * rows + 0.9
    fig = Figure(figsize=(width, total))
    # fixed margins: constrained layout costs about half the rendering time
    fig.subplots_adjust(
        left=0.11, right=0.975, top=1 - 0.45 / total, bottom=0.5 / total, hspace=0.12
    )
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    for ax in axes:
        ax.grid(True, alpha=0.35)
    return fig, axes


def figure_identification(
    time: NDArray[np.float64],
    true_response: NDArray[np.float64],
    fits: Sequence[IPDTFit],
    title: str = "Open-loop depth response and its IPDT approximations (Fig. 2)",
) -> Figure:
    """Fig. 2: the model's open-loop unit-step depth response beside IPDT fits.

    Parameters
    ----------
    time : ndarray
        Sample times [s].
    true_response : ndarray
        Depth response to a unit stern-plane step [m/rad].
    fits : sequence of IPDTFit
        IPDT models to draw, each labelled with its method, K and d.
    """
    fig, (ax,) = _figure(1, height=4.0)
    ax.plot(time, true_response, color="black", label="linear model (exact)", **_STYLE)
    for fit in fits:
        ax.plot(
            time,
            fit.model.step_response(time),
            linestyle="--",
            label=f"{fit.method}: K = {fit.gain:.4g}, d = {fit.dead_time:.3g} s "
            f"(rmse {fit.fit_rmse:.3g})",
            **_STYLE,
        )
    ax.set_xlabel("time [s]")
    ax.set_ylabel("depth per stern-plane angle [m/rad]")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize="small")
    return fig


def figure_step(
    results: Mapping[str, SimulationResult],
    title: str,
    show_reference: bool = True,
) -> Figure:
    """Figs. 3, 4, 6: depth and stern-plane angle of closed-loop runs.

    Parameters
    ----------
    results : mapping of label -> SimulationResult
        Runs to overlay.
    title : str
        Figure title.
    show_reference : bool
        Draw the depth command of the first run.
    """
    fig, (ax_z, ax_d) = _figure(2)
    first = True
    for label, res in results.items():
        if show_reference and first:
            ax_z.plot(
                res.time, res.reference, color="0.5", linestyle=":", label="command", linewidth=1.2
            )
            first = False
        ax_z.plot(res.time, res.depth, label=label, **_STYLE)
        ax_d.plot(res.time, np.degrees(res.stern_plane), label=label, **_STYLE)
    ax_z.set_ylabel("depth z [m] (down)")
    ax_z.invert_yaxis()
    ax_z.set_title(title)
    ax_z.legend(fontsize="small")
    ax_d.set_ylabel("stern plane [deg]")
    ax_d.set_xlabel("time [s]")
    return fig


def figure_states(results: Mapping[str, SimulationResult], title: str) -> Figure:
    """Fig. 7: heave velocity, pitch angle and pitch rate of vehicle-model runs."""
    fig, axes = _figure(3, height=2.2)
    for label, res in results.items():
        if res.heave_velocity is None or res.pitch is None or res.pitch_rate is None:
            continue
        axes[0].plot(res.time, res.heave_velocity, label=label, **_STYLE)
        axes[1].plot(res.time, np.degrees(res.pitch), label=label, **_STYLE)
        axes[2].plot(res.time, np.degrees(res.pitch_rate), label=label, **_STYLE)
    axes[0].set_ylabel("heave w [m/s]")
    axes[1].set_ylabel("pitch θ [deg]")
    axes[2].set_ylabel("pitch rate q [deg/s]")
    axes[2].set_xlabel("time [s]")
    axes[0].set_title(title)
    axes[0].legend(fontsize="small")
    return fig


def figure_bode(
    curves: Mapping[str, tuple[NDArray[np.float64], NDArray[np.complex128]]],
    margins: Mapping[str, Any] | None = None,
    title: str = "Loop transfer function with the exact delay (Fig. 5)",
) -> Figure:
    """Fig. 5: Bode plot of loop frequency responses L(j omega), margins marked.

    Parameters
    ----------
    curves : mapping of label -> (omega [rad/s], L(j omega))
        The phase is unwrapped (a delay makes it fall without bound).
    margins : mapping of label -> Margins, optional
        Marks the gain margin at the phase crossover and the phase margin at the gain
        crossover (objects with ``gain_margin``, ``phase_margin`` [rad],
        ``phase_crossover_frequency`` and ``gain_crossover_frequency`` [rad/s]).
    """
    fig, (ax_m, ax_p) = _figure(2, height=3.0)
    for label, (omega, resp) in curves.items():
        mag_db = 20 * np.log10(np.abs(resp))
        phase = np.degrees(np.unwrap(np.angle(resp)))
        (line,) = ax_m.semilogx(omega, mag_db, label=label, **_STYLE)
        ax_p.semilogx(omega, phase, color=line.get_color(), **_STYLE)
        m = None if margins is None else margins.get(label)
        if m is None:
            continue
        wpc = getattr(m, "phase_crossover_frequency", None)
        gm = getattr(m, "gain_margin", None)
        if wpc is not None and gm is not None and math.isfinite(wpc) and math.isfinite(gm):
            ax_m.plot(
                [wpc, wpc],
                [-20 * math.log10(gm), 0.0],
                color=line.get_color(),
                marker="v",
                linewidth=1.0,
            )
        wgc = getattr(m, "gain_crossover_frequency", None)
        pm = getattr(m, "phase_margin", None)
        if wgc is not None and pm is not None and math.isfinite(wgc) and math.isfinite(pm):
            ax_p.plot(
                [wgc, wgc],
                [-180.0, -180.0 + math.degrees(pm)],
                color=line.get_color(),
                marker="^",
                linewidth=1.0,
            )
    ax_m.axhline(0.0, color="0.4", linewidth=0.8)
    ax_p.axhline(-180.0, color="0.4", linewidth=0.8)
    # a delay makes the phase fall without bound: show down to -540 deg
    low, high = ax_p.get_ylim()
    ax_p.set_ylim(max(low, -540.0), high)
    ax_m.set_ylabel("|L| [dB]")
    ax_p.set_ylabel("phase of L [deg]")
    ax_p.set_xlabel("frequency ω [rad/s]")
    ax_m.set_title(title)
    ax_m.legend(fontsize="small")
    return fig


def save_figure(
    fig: Figure, stem: str | Path, formats: Sequence[str] = ("png", "svg")
) -> list[Path]:
    """Write ``fig`` as ``stem.png`` and ``stem.svg`` (PNG at 130 dpi); return the paths."""
    paths = []
    for fmt in formats:
        path = Path(f"{stem}.{fmt}")
        fig.savefig(path, dpi=130, metadata={"Date": None} if fmt == "svg" else None)
        paths.append(path)
    return paths
