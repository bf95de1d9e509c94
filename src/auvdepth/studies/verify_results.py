"""Result types of :mod:`auvdepth.studies.verify`: one step, one off-design check, one
verification of a design on a vehicle, and the Table II designs on the paper's vehicles.
All frozen; ``to_dict`` gives the JSON form, ``summary`` the closing lines.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from auvdepth.analysis.frequency import Margins
from auvdepth.analysis.model import ModelAnalysis
from auvdepth.design.tuning import RULES, TuningResult
from auvdepth.models.controller import ControllerGains
from auvdepth.models.ipdt import IPDTFit
from auvdepth.models.vehicle import Vehicle
from auvdepth.report.verify import paper_designs_html
from auvdepth.simulation.linear import SimulationResult
from auvdepth.simulation.nonlinear import NonlinearMetrics, NonlinearResult
from auvdepth.studies.verify_checks import _metric_text, _num, _pitch
from auvdepth.textformat import json_safe

__all__ = ["OffDesignCheck", "PaperDesignVerification", "StepVerification", "VerificationResult"]


@dataclass(frozen=True)
class StepVerification:
    """One depth step on the linear and the nonlinear model, side by side.

    Attributes
    ----------
    step : float
        Depth change [m].
    speed : float
        Surge speed u0 [m/s].
    t_end : float
        Length of the runs [s].
    tolerance : float
        Agreement tolerance on ``depth_deviation`` [-].
    saturation : float or None
        Stern-plane travel limit [rad]; None for none.
    linear, linear_unlimited : SimulationResult
        The linear model with the same actuator, and without travel and rate limits.
    nonlinear : NonlinearResult
    linear_metrics, linear_unlimited_metrics, nonlinear_metrics : NonlinearMetrics
        Measured alike (:func:`auvdepth.simulation.nonlinear.manoeuvre_metrics`); time in
        saturation counts the samples whose command reaches the travel limit.
    depth_deviation : float
        max |z_nl - z_lin| / step over the common record [-] (the verdict measure).
    unlimited_deviation : float
        max |z_nl - z_lin,unlimited| / step [-]: the actuator limits' share shows here.
    stern_plane_deviation : float
        max |delta_nl - delta_lin| [rad].
    pitch_deviation : float
        max |theta_nl - theta_lin| [rad].
    messages : tuple of str
        Messages of the runs.
    """

    step: float
    speed: float
    t_end: float
    tolerance: float
    saturation: float | None
    linear: SimulationResult
    linear_unlimited: SimulationResult
    nonlinear: NonlinearResult
    linear_metrics: NonlinearMetrics
    linear_unlimited_metrics: NonlinearMetrics
    nonlinear_metrics: NonlinearMetrics
    depth_deviation: float
    unlimited_deviation: float
    stern_plane_deviation: float
    pitch_deviation: float
    messages: tuple[str, ...] = ()

    @property
    def agrees(self) -> bool:
        """Nonlinear within ``tolerance`` of linear, and neither run diverged."""
        return (
            not self.linear.diverged
            and not self.nonlinear.diverged
            and self.depth_deviation <= self.tolerance
        )

    @property
    def settled(self) -> bool:
        """Both runs settle (2 %) within the first three quarters of the record, so that
        they are seen to stay settled (a limit cycle may enter the band at the very end)."""
        return all(
            m.settling_time is not None and m.settling_time <= 0.75 * self.t_end
            for m in (self.linear_metrics, self.nonlinear_metrics)
        )

    @property
    def verdict(self) -> str:
        """One line: agreement, the measure and the tolerance."""
        tol = f"{100 * self.tolerance:g} %"
        head = f"{self.step:g} m step at u0 = {self.speed:g} m/s"
        if self.nonlinear.diverged or self.linear.diverged:
            which = "nonlinear" if self.nonlinear.diverged else "linear"
            return f"{head}: the {which} run diverged (see messages)"
        dev = f"{100 * self.depth_deviation:.3g} %"
        if self.agrees:
            text = f"{head}: nonlinear depth within {dev} of the linear one (tolerance {tol})"
        else:
            text = (
                f"{head}: nonlinear depth differs from the linear one by {dev} of the step "
                f"(more than the {tol} tolerance)"
            )
        if not self.settled:
            text += f"; not settled to 2 % within 3/4 of the {self.t_end:g} s record"
        return text

    def to_dict(self, include_series: bool = False) -> dict[str, Any]:
        """JSON-ready (no NaN/Inf); the time series only if asked for."""
        d: dict[str, Any] = {
            "step": self.step,
            "speed": self.speed,
            "t_end": self.t_end,
            "tolerance": self.tolerance,
            "saturation_deg": None if self.saturation is None else math.degrees(self.saturation),
            "agrees": self.agrees,
            "settled": self.settled,
            "verdict": self.verdict,
            "depth_deviation": self.depth_deviation,
            "unlimited_deviation": self.unlimited_deviation,
            "stern_plane_deviation_deg": math.degrees(self.stern_plane_deviation),
            "pitch_deviation_deg": math.degrees(self.pitch_deviation),
            "metrics": {
                "linear": self.linear_metrics.to_dict(),
                "nonlinear": self.nonlinear_metrics.to_dict(),
                "linear_unlimited": self.linear_unlimited_metrics.to_dict(),
            },
            "diverged": {
                "linear": self.linear.diverged,
                "nonlinear": self.nonlinear.diverged,
                "linear_unlimited": self.linear_unlimited.diverged,
            },
            "nonlinear_terms": list(self.nonlinear.terms),
            "messages": list(self.messages),
        }
        if include_series:
            d["series"] = self.series()
        return json_safe(d)

    def series(self) -> dict[str, list[float]]:
        """The compared series on the common time grid (angles in degrees)."""
        n = _common(self)
        lin, nl, un = self.linear, self.nonlinear, self.linear_unlimited
        cols = {
            "time": lin.time[:n],
            "reference": lin.reference[:n],
            "depth_linear": lin.depth[:n],
            "depth_nonlinear": nl.depth[:n],
            "depth_linear_unlimited": un.depth[: min(n, un.time.size)],
            "stern_plane_deg_linear": np.degrees(lin.stern_plane[:n]),
            "stern_plane_deg_nonlinear": np.degrees(nl.stern_plane[:n]),
            "pitch_deg_linear": np.degrees(_pitch(lin)[:n]),
            "pitch_deg_nonlinear": np.degrees(nl.pitch[:n]),
        }
        return {k: [float(x) for x in v] for k, v in cols.items()}


def _common(sv: StepVerification) -> int:
    return int(min(sv.linear.time.size, sv.nonlinear.time.size))


@dataclass(frozen=True)
class OffDesignCheck:
    """The design at another speed: margins on the linear model there, and the steps.

    Attributes
    ----------
    speed : float
        u0 [m/s].
    open_loop_stable, minimum_phase : bool
        Of the linear model at this speed.
    margins : Margins
        Exact-delay margins of the design on the linear model at this speed, with the
        actuator lag.
    jacobian_error : float or None
        Largest row-scaled |J - A| of the nonlinear model's Jacobian at trim against the
        linear model [-].
    steps : tuple of StepVerification
    notes : tuple of str
    """

    speed: float
    open_loop_stable: bool
    minimum_phase: bool
    margins: Margins
    jacobian_error: float | None
    steps: tuple[StepVerification, ...]
    notes: tuple[str, ...] = ()

    @property
    def verified(self) -> bool:
        """Stable loop and every step agrees and settles."""
        return self.margins.stable and all(s.agrees and s.settled for s in self.steps)

    def to_dict(self, include_series: bool = False) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return json_safe(
            {
                "speed": self.speed,
                "open_loop_stable": self.open_loop_stable,
                "minimum_phase": self.minimum_phase,
                "margins": self.margins.to_dict(),
                "jacobian_error": self.jacobian_error,
                "verified": self.verified,
                "steps": [s.to_dict(include_series) for s in self.steps],
                "notes": list(self.notes),
            }
        )


@dataclass(frozen=True)
class VerificationResult:
    """Everything :func:`run_verification` computed (see the module docstring).

    Attributes
    ----------
    vehicle : Vehicle
    convention : str
    speed : float
        Design speed u0 [m/s].
    rule : str
        Tuning rule.
    specification : Mapping
        ``gain_margin`` [-], ``phase_margin_deg``, ``closed_loop_time_constant`` [s].
    analysis : ModelAnalysis
        Linear model, transfer function, poles, zeros at the design speed.
    fit : IPDTFit
        The IPDT model the rule was applied to (K [m/(s rad)], d [s]).
    tuning : TuningResult
        Gains and the margins on the IPDT model.
    margins : Mapping of str -> Margins
        ``'ipdt'``, ``'linear_model'`` (vehicle only) and ``'linear_model_with_actuator'``
        (with the first-order actuator lag; the loop that is simulated).
    saturation : float or None
        Travel limit [rad]; None for none.
    rate_limit : float or None
        [rad/s].
    actuator_time_constant : float
        [s].
    include_actuator_in_fit : bool
        Whether the IPDT was fitted to the response through the actuator lag.
    dt : float
        Sample time [s].
    tolerance : float
        Agreement tolerance [-].
    jacobian_error : float or None
        Largest row-scaled |J - A| of the nonlinear model's Jacobian at trim against the
        linear model [-] (the linear model is the nonlinear one's linearisation).
    steps : tuple of StepVerification
        At the design speed.
    off_design : tuple of OffDesignCheck
    notes : tuple of str
        What the pipeline did and found (fit, phase character, rule warnings).
    """

    vehicle: Vehicle
    convention: str
    speed: float
    rule: str
    specification: Mapping[str, float | None]
    analysis: ModelAnalysis
    fit: IPDTFit
    tuning: TuningResult
    margins: Mapping[str, Margins]
    saturation: float | None
    rate_limit: float | None
    actuator_time_constant: float
    include_actuator_in_fit: bool
    dt: float
    tolerance: float
    jacobian_error: float | None
    steps: tuple[StepVerification, ...]
    off_design: tuple[OffDesignCheck, ...] = ()
    notes: tuple[str, ...] = field(default=())

    @property
    def gains(self) -> ControllerGains:
        """The controller gains."""
        return self.tuning.gains

    @property
    def stable(self) -> bool:
        """The simulated loop (linear model with actuator lag) is stable, exact delay."""
        return self.margins["linear_model_with_actuator"].stable

    @property
    def verified(self) -> bool:
        """Stable, and at the design speed every step agrees and settles."""
        return self.stable and all(s.agrees and s.settled for s in self.steps)

    def summary(self) -> list[str]:
        """The closing note: design, margins, one line per step with its metrics."""
        g, m = self.gains, self.margins["linear_model_with_actuator"]
        spec = ", ".join(f"{k} = {v:g}" for k, v in self.specification.items() if v is not None)
        lines = [
            f"{self.vehicle.name} ({self.convention}, u0 = {self.speed:g} m/s), rule "
            f"{self.rule!r}{' (' + spec + ')' if spec else ''}: kp = {g.kp:.4g} rad/m, "
            f"ki = {g.ki:.4g} rad/(m s), kd = {g.kd:.4g} rad s/m on IPDT K = "
            f"{self.fit.gain:.4g} m/(s rad), d = {self.fit.dead_time:.4g} s",
            f"full linear model with actuator: GM = {_num(m.gain_margin)}, PM = "
            f"{_num(m.phase_margin_deg)} deg, "
            f"{'stable' if m.stable else 'UNSTABLE'}",
        ]
        for s in self.steps:
            lines.append(s.verdict + "; " + _metric_text(s))
        for c in self.off_design:
            lines.append(
                f"off-design u0 = {c.speed:g} m/s: GM = {_num(c.margins.gain_margin)}, PM = "
                f"{_num(c.margins.phase_margin_deg)} deg, "
                f"{'verified' if c.verified else 'NOT verified'}"
            )
        lines.append("VERIFIED" if self.verified else "NOT VERIFIED")
        return lines

    def to_dict(self, include_series: bool = False) -> dict[str, Any]:
        """JSON-ready dictionary (no NaN or Inf); the time series only if asked for."""
        return json_safe(
            {
                "vehicle": self.vehicle.summary(),
                "convention": self.convention,
                "speed": self.speed,
                "rule": self.rule,
                "citation": RULES[self.rule].citation,
                "specification": dict(self.specification),
                "model": self.analysis.to_dict(),
                "ipdt_fit": self.fit.to_dict(),
                "include_actuator_in_fit": self.include_actuator_in_fit,
                "tuning": self.tuning.to_dict(),
                "margins": {k: v.to_dict() for k, v in self.margins.items()},
                "saturation_deg": None
                if self.saturation is None
                else math.degrees(self.saturation),
                "rate_limit_deg_s": None
                if self.rate_limit is None
                else math.degrees(self.rate_limit),
                "actuator_time_constant": self.actuator_time_constant,
                "dt": self.dt,
                "tolerance": self.tolerance,
                "verdict_measure": "max |z_nonlinear - z_linear| / step, same actuator",
                "jacobian_error": self.jacobian_error,
                "stable": self.stable,
                "verified": self.verified,
                "steps": [s.to_dict(include_series) for s in self.steps],
                "off_design": [c.to_dict(include_series) for c in self.off_design],
                "notes": list(self.notes),
                "summary": self.summary(),
            }
        )


@dataclass(frozen=True)
class PaperDesignVerification:
    """Kadam & Tiwari's Table II designs verified on vehicles (:func:`verify_paper_designs`).

    Attributes
    ----------
    gain_margins : tuple of float
        The Am of Table II [-].
    results : tuple of VerificationResult
        One per (vehicle, convention) case and Am, case-major.
    """

    gain_margins: tuple[float, ...]
    results: tuple[VerificationResult, ...]

    def rows(self) -> list[dict[str, Any]]:
        """One flat, JSON-ready row per (vehicle, Am, step): gains, margins, metrics."""
        out = []
        for res in self.results:
            m = res.margins["linear_model_with_actuator"]
            for s in res.steps:
                lin, nl = s.linear_metrics, s.nonlinear_metrics
                out.append(
                    json_safe(
                        {
                            "vehicle": res.vehicle.name,
                            "convention": res.convention,
                            "gain_margin_requested": res.specification.get("gain_margin"),
                            "kp": res.gains.kp,
                            "kd": res.gains.kd,
                            "actuator_time_constant": res.actuator_time_constant,
                            "gain_margin_linear_model": m.gain_margin,
                            "phase_margin_deg_linear_model": m.phase_margin_deg,
                            "stable_linear_model": m.stable,
                            "step": s.step,
                            "settling_time_linear": lin.settling_time,
                            "settling_time_nonlinear": nl.settling_time,
                            "overshoot_percent_linear": lin.overshoot_percent,
                            "overshoot_percent_nonlinear": nl.overshoot_percent,
                            "peak_pitch_deg_linear": math.degrees(lin.peak_pitch),
                            "peak_pitch_deg_nonlinear": math.degrees(nl.peak_pitch),
                            "peak_stern_plane_deg_nonlinear": math.degrees(nl.peak_stern_plane),
                            "time_in_saturation_linear": lin.time_in_saturation,
                            "time_in_saturation_nonlinear": nl.time_in_saturation,
                            "steady_state_error_nonlinear": nl.steady_state_error,
                            "depth_deviation": s.depth_deviation,
                            "unlimited_deviation": s.unlimited_deviation,
                            "agrees": s.agrees,
                            "settled": s.settled,
                            "diverged": s.nonlinear.diverged,
                        }
                    )
                )
        return out

    def summary(self) -> list[str]:
        """The closing note: every result's :meth:`VerificationResult.summary`."""
        return [line for res in self.results for line in res.summary()]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the rows and every verification (without series)."""
        return {
            "gain_margins": list(self.gain_margins),
            "rows": self.rows(),
            "verifications": [r.to_dict() for r in self.results],
        }

    def html(self) -> str:
        """An HTML table of :meth:`rows` (for the reproduce report)."""
        return paper_designs_html(self)
