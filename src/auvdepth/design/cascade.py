"""Design of a cascade depth autopilot by successive loop closure, each step with the exact
delay.

A depth PD on the stern plane alone (Kadam & Tiwari's structure) cannot stabilise every
vehicle: Prestero's REMUS 100 model has the open-loop poles 0.434 +- 0.168j (the Munk
moment M_w w) and a right-half-plane zero of Z/delta_s. Real depth autopilots close an
inner pitch loop first and command its pitch from an outer depth loop (Prestero 2001,
sec. 9; Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed.,
2021, sec. 16.3, the depth autopilot of PythonVehicleSimulator's ``remus100.py``):

1. **Inner loop** (pitch error -> stern plane, derivative from the measured q), by a rule:

   * ``'pole-placement'`` (the baseline, Fossen sec. 15.3): the pitch model
     q' = M_q q + M_theta theta + M_delta delta_s (the heave coupling neglected) with
     delta_s = kp (theta_c - theta) - kd q has the characteristic polynomial
     s^2 + (M_delta kd - M_q) s + (M_delta kp - M_theta); matching
     s^2 + 2 zeta w_n s + w_n^2 gives kp = (w_n^2 + M_theta)/M_delta,
     kd = (2 zeta w_n + M_q)/M_delta (and Fossen's ki = kp w_n/10 with integral action).
   * ``'exact-margin'``: on the full pitch loop L_i = (kp + kd s) P_theta A e^{-ds}
     (heave coupling, servo lag and delay included), kp and kd are solved exactly for the
     phase margin PM at a gain crossover w_c (|L_i(j w_c)| = 1, arg L_i(j w_c) =
     -180 deg + PM), and w_c is chosen on a grid to give the largest delay margin PM/w_c
     among the designs whose loop is stable with gain margins at least ``2`` up and
     (for an open-loop unstable pitch) ``1/2`` down, checked with the exact-delay
     margins.

2. **Outer plant and its IPDT model** (the paper's step 3): with the inner loop closed,
   T(s) = z/theta_c (:func:`auvdepth.analysis.cascade.outer_plant_response`) is an
   integrator times a lag; its ramp asymptote gives K = lim s T(s) and the dead time
   d = -(d/ds) ln(s T(s)) at s = 0 (exact, from the exact-delay response by central
   differences at s = +-1e-4).

3. **Outer loop** (the paper's step 4): any IPDT rule of :mod:`auvdepth.design.tuning`
   on K e^{-ds}/s (|K|; the sign of K goes into the gains), e.g. Kadam & Tiwari's
   eqs. (20)-(21) or the exact gain-margin rule.

4. **Check**: the margins at the stern plane (both loops closed), of the inner loop and
   at the pitch command (:func:`auvdepth.analysis.cascade.cascade_margins`), and the
   bandwidth separation w_c,inner / w_c,outer (at least 3 is the usual rule).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from auvdepth.analysis.cascade import (
    MIN_BANDWIDTH_RATIO,
    CascadeMargins,
    cascade_margins,
    inner_loop,
    outer_plant_response,
)
from auvdepth.analysis.frequency import loop_frequency_response, stability_margins
from auvdepth.design.tuning import TuningResult, tune
from auvdepth.errors import InfeasibleSpecificationError, InputError
from auvdepth.models.controller import CascadeGains, ControllerGains
from auvdepth.models.ipdt import IPDTModel
from auvdepth.models.linear import STATE_NAMES, LinearModel

__all__ = [
    "INNER_RULES",
    "CascadeDesign",
    "design_cascade",
    "exact_margin_inner",
    "outer_ipdt_model",
    "pole_placement_inner",
]

#: Inner-loop rules and what they do.
INNER_RULES: dict[str, str] = {
    "pole-placement": "pitch poles at (w_n, zeta) on the 2nd-order pitch model (Fossen)",
    "exact-margin": "exact phase margin at the crossover with the largest delay margin",
}

_MIN_GM = 2.0  # gain margin up, and 1/2 down for an unstable pitch [-]
_OUTER_GAIN_MARGINS = (2.0, 3.0, 4.0, 5.0, 6.0, 8.0)  # tried without a given Am [-]
_MAX_MS = 2.0  # the usual bound on the peak sensitivity (Astrom & Hagglund) [-]


def _pitch_coefficients(model: LinearModel) -> tuple[float, float, float]:
    iq, it = STATE_NAMES.index("q"), STATE_NAMES.index("theta")
    return float(model.A[iq, iq]), float(model.A[iq, it]), float(model.B[iq])


def pole_placement_inner(
    model: LinearModel,
    natural_frequency: float = 1.0,
    damping: float = 0.8,
    integral: bool = False,
) -> ControllerGains:
    """Inner pitch PD (PID) placing the poles of the 2nd-order pitch model.

    Parameters
    ----------
    model : LinearModel
        The vehicle's linear model; M_q = A[q, q] [1/s], M_theta = A[q, theta] [1/s^2],
        M_delta = B[q] [1/s^2].
    natural_frequency : float
        w_n [rad/s], > 0.
    damping : float
        zeta [-], > 0.
    integral : bool
        Add Fossen's ki = kp w_n / 10.

    Returns
    -------
    ControllerGains
        kp [-], ki [1/s], kd [s] (on q).

    Examples
    --------
    >>> from auvdepth.models.vehicle import load_vehicle
    >>> from auvdepth.models.linear import build_linear_model
    >>> g = pole_placement_inner(build_linear_model(load_vehicle("remus-100")), 1.0, 0.8)
    >>> round(g.kp, 4), round(g.kd, 4)
    (-0.1734, -0.6481)
    """
    wn = float(natural_frequency)
    zeta = float(damping)
    if not (math.isfinite(wn) and wn > 0.0 and math.isfinite(zeta) and zeta > 0.0):
        raise InputError("natural_frequency [rad/s] and damping [-] must be finite and > 0")
    m_q, m_theta, m_delta = _pitch_coefficients(model)
    if m_delta == 0.0:
        raise InputError("the stern plane has no pitch moment (B[q] = 0): no pitch loop")
    kp = (wn * wn + m_theta) / m_delta
    kd = (2.0 * zeta * wn + m_q) / m_delta
    return ControllerGains(kp=kp, ki=kp * wn / 10.0 if integral else 0.0, kd=kd)


def _inner_margins_ok(m: Any, gains: ControllerGains, plant: Any, unstable: bool) -> bool:
    """Stable, with gain margins of at least 2 up and, for an unstable pitch, 2 down."""
    if not m.stable:
        return False
    w = np.asarray(m.all_phase_crossovers, dtype=float)
    w = w[w > 0.0]
    factors = 1.0 / np.abs(loop_frequency_response(plant, gains, w)) if w.size else w
    if math.isfinite(m.gain_margin):  # also the one at w = 0
        factors = np.append(factors, m.gain_margin)
    up = factors[factors > 1.0]
    down = factors[factors < 1.0]
    if up.size and up.min() < _MIN_GM:
        return False
    return not (down.size and down.max() > 1.0 / _MIN_GM) and (unstable or not down.size)


def exact_margin_inner(
    model: LinearModel,
    phase_margin: float = math.radians(60.0),
    *,
    input_delay: float = 0.0,
    actuator_time_constant: float = 0.0,
    crossovers: Any = None,
) -> list[ControllerGains]:
    """Inner pitch PDs with the exact phase margin, one per admissible crossover.

    For each candidate gain crossover w_c (default 40 frequencies from 0.05 to 40 rad/s),
    kp and kd solve (kp + j kd w_c) P_theta(j w_c) A(j w_c) e^{-j w_c d} = -e^{j PM}
    exactly; a design is kept if its pitch loop is stable with gain margins of at least 2
    up and, for an open-loop unstable pitch, 2 down (exact-delay margins).

    Parameters
    ----------
    model : LinearModel
        The vehicle's linear model.
    phase_margin : float
        PM [rad], in (0, pi/2].
    input_delay, actuator_time_constant : float
        Delay [s] and servo lag [s] of the loop.
    crossovers : array_like, optional
        Candidate w_c [rad/s].

    Returns
    -------
    list of ControllerGains
        kp [-], kd [s] (on q), in increasing crossover; :func:`design_cascade` keeps the
        one that gives the whole cascade the largest delay margin.

    Raises
    ------
    InfeasibleSpecificationError
        No candidate meets the margins.
    """
    pm = float(phase_margin)
    if not 0.0 < pm <= 0.5 * math.pi:
        raise InputError(
            f"the inner phase margin must be in (0, 90] deg, got {math.degrees(pm):g}"
        )
    w = np.geomspace(0.05, 40.0, 40) if crossovers is None else np.asarray(crossovers, float)
    unit = CascadeGains(ControllerGains(0.0), ControllerGains(kp=1.0))
    kw = {"input_delay": input_delay, "actuator_time_constant": actuator_time_constant}
    plant = inner_loop(model, unit, **kw)  # P_theta A e^{-ds} (unit inner gain)
    p = loop_frequency_response(plant, ControllerGains(kp=1.0), w)
    target = -np.exp(1j * pm) / p  # C(j w_c) = kp + j kd w_c
    unstable = bool(np.any(np.real(np.roots(plant.den)) > 0.0))
    found = []
    for wc, c in zip(w, target, strict=True):
        gains = ControllerGains(kp=float(c.real), kd=float(c.imag / wc))
        if _inner_margins_ok(stability_margins(plant, gains), gains, plant, unstable):
            found.append(gains)
    if not found:
        raise InfeasibleSpecificationError(
            f"no inner PD gives PM = {math.degrees(pm):g} deg with a gain margin of 2 at any "
            f"crossover in {w[0]:g} .. {w[-1]:g} rad/s; lower the phase margin"
        )
    return found


def outer_ipdt_model(
    model: LinearModel,
    gains: CascadeGains,
    *,
    input_delay: float = 0.0,
    actuator_time_constant: float = 0.0,
) -> tuple[IPDTModel, float]:
    """The outer plant's IPDT model |K| e^{-ds}/s and the sign of K (step 2 of the module
    docstring); only ``gains.inner`` matters."""
    k, d = _ramp_asymptote(model, gains, input_delay, actuator_time_constant)
    return IPDTModel(abs(k), max(d, 0.0)), math.copysign(1.0, k)


def _ramp_asymptote(
    model: LinearModel, gains: CascadeGains, delay: float, tau: float
) -> tuple[float, float]:
    t = outer_plant_response(model, gains, input_delay=delay, actuator_time_constant=tau)
    h = 1e-4
    g_plus, g_minus = (complex(s * t(s)) for s in (h, -h))
    k = 0.5 * (g_plus + g_minus).real
    if not (math.isfinite(k) and k != 0.0):
        raise InputError("the outer plant has no integrator: the inner loop is not stable")
    return k, -((g_plus - g_minus).real / (2.0 * h)) / k


@dataclass(frozen=True)
class CascadeDesign:
    """A cascade autopilot designed by successive loop closure (see the module docstring).

    Attributes
    ----------
    gains : CascadeGains
        Outer and inner gains and the pitch-command limit.
    inner_rule, outer_rule : str
        The rules used.
    outer_model : IPDTModel
        |K| [m/(s rad)], d [s] of the outer plant (inner loop closed).
    outer_sign : float
        Sign of the outer plant's K (the outer gains carry it) [-].
    outer_tuning : TuningResult
        The outer rule's result on ``outer_model``.
    margins : CascadeMargins
        Margins at each break point with the exact delay.
    input_delay, actuator_time_constant : float
        The delay [s] and servo lag [s] designed for.
    notes : tuple of str
        How each step was done, and warnings (bandwidth separation below 3, margins below
        the usual bounds).
    """

    gains: CascadeGains
    inner_rule: str
    outer_rule: str
    outer_model: IPDTModel
    outer_sign: float
    outer_tuning: TuningResult
    margins: CascadeMargins
    input_delay: float
    actuator_time_constant: float
    notes: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return {
            "structure": "cascade",
            "gains": self.gains.to_dict(),
            "inner_rule": self.inner_rule,
            "outer_rule": self.outer_rule,
            "outer_model": self.outer_model.to_dict(),
            "outer_sign": self.outer_sign,
            "margins": self.margins.to_dict(),
            "input_delay": self.input_delay,
            "actuator_time_constant": self.actuator_time_constant,
            "notes": list(self.notes),
        }


def _score(m: CascadeMargins) -> tuple[bool, bool, bool, float]:
    """Rank of a candidate: stable, then Ms <= 2 at the stern plane, then a bandwidth
    separation of at least 3, then the largest delay margin (or, without Ms <= 2, the
    smallest Ms)."""
    ms = m.stern_plane.max_sensitivity
    robust = bool(m.stable and ms <= _MAX_MS)
    separated = (m.bandwidth_ratio or 0.0) >= MIN_BANDWIDTH_RATIO
    return (m.stable, robust, separated, m.stern_plane.delay_margin if robust else -ms)


def design_cascade(
    model: LinearModel,
    *,
    inner_rule: str = "exact-margin",
    outer_rule: str = "gain-margin",
    gain_margin: float | None = None,
    phase_margin: float | None = None,
    inner_phase_margin: float = math.radians(60.0),
    natural_frequency: float | None = None,
    damping: float = 0.8,
    pitch_limit: float | None = math.radians(30.0),
    travel_limit: float | None = None,
    input_delay: float = 0.0,
    actuator_time_constant: float = 0.0,
) -> CascadeDesign:
    """Design a cascade depth autopilot for ``model`` by successive loop closure.

    Parameters
    ----------
    model : LinearModel
        The vehicle's linear depth-plane model (Kadam & Tiwari eq. (14)).
    inner_rule : {'exact-margin', 'pole-placement'}
        The inner pitch loop's rule (:data:`INNER_RULES`).
    outer_rule : str
        An IPDT rule of :func:`auvdepth.design.tuning.tune` for the outer depth loop
        (default the exact gain-margin rule; ``'paper'`` is Kadam & Tiwari's eqs.
        (20)-(21), whose PD can violate the bound K kd < 1 of a stable IPDT-PD loop).
    gain_margin, phase_margin : float, optional
        The outer rule's specification (Am [-], PM [rad]) where it takes one. Without
        ``gain_margin``, a rule that takes one is tried at Am = 2, 3, 4, 5, 6 and 8 and the
        candidates ranked together: a slower outer loop (a larger Am) buys the bandwidth
        separation that successive loop closure assumes.
    inner_phase_margin : float
        PM of the ``'exact-margin'`` inner design [rad].
    natural_frequency : float, optional
        w_n [rad/s] of the ``'pole-placement'`` inner design (default: the one of 30 from
        0.2 to 20 rad/s that gives the cascade the largest delay margin, the criterion the
        ``'exact-margin'`` rule uses for its crossover).
    damping : float
        zeta [-] of the ``'pole-placement'`` inner design.
    pitch_limit : float or None
        Limit of the pitch command [rad] (None: none).
    travel_limit : float, optional
        The stern plane's travel limit [rad]. Where the pitch is open-loop unstable (REMUS
        100) only inner designs with |kp_i| pitch_limit <= travel_limit are kept, so that a
        full pitch command does not saturate the plane: there the inner loop is only
        conditionally stable (a gain reduction below its lower gain margin destabilises it),
        and a saturated plane is such a reduction.
    input_delay, actuator_time_constant : float
        The loop's delay [s] and servo lag [s].

    Returns
    -------
    CascadeDesign

    Examples
    --------
    >>> from auvdepth.models.vehicle import load_vehicle
    >>> from auvdepth.models.linear import build_linear_model
    >>> d = design_cascade(build_linear_model(load_vehicle("remus-100")), input_delay=0.1)
    >>> d.margins.stable, d.margins.bandwidth_ratio > 3.0
    (True, True)
    """
    if not isinstance(model, LinearModel):
        raise InputError(f"a cascade is designed on a LinearModel, got {type(model).__name__}")
    kw = {
        "input_delay": float(input_delay),
        "actuator_time_constant": float(actuator_time_constant),
    }
    if inner_rule == "pole-placement":
        wns = np.geomspace(0.2, 20.0, 30) if natural_frequency is None else [natural_frequency]
        inners = [pole_placement_inner(model, wn, damping) for wn in wns]
        how = (
            f"inner: pitch poles at zeta = {damping:g} and w_n = {natural_frequency:g} rad/s"
            if natural_frequency is not None
            else f"inner: pitch poles at zeta = {damping:g}, w_n giving the cascade the largest "
            "delay margin at the stern plane (30 from 0.2 to 20 rad/s)"
        )
    elif inner_rule == "exact-margin":
        inners = exact_margin_inner(model, inner_phase_margin, **kw)
        how = (
            f"inner: exact PM = {math.degrees(inner_phase_margin):g} deg at the crossover "
            f"giving the cascade the largest delay margin at the stern plane (of {len(inners)} "
            "admissible)"
        )
    else:
        raise InputError(
            f"unknown inner rule {inner_rule!r}; choose one of: {', '.join(INNER_RULES)}"
        )
    from auvdepth.design.rules import RULES

    takes_am = outer_rule in RULES and "gain_margin" in RULES[outer_rule].parameters
    ams: list[float | None] = [gain_margin]
    if gain_margin is None and takes_am:
        ams = list(_OUTER_GAIN_MARGINS)
    best: tuple[tuple[bool, bool, bool, float], Any] | None = None
    failures: list[str] = []
    pitch_plant = inner_loop(model, CascadeGains(ControllerGains(0.0), ControllerGains(kp=1.0)))
    unstable_pitch = bool(np.any(np.real(np.roots(pitch_plant.den)) > 0.0))
    if travel_limit is not None and pitch_limit is not None and unstable_pitch:
        fit = [g for g in inners if abs(g.kp) * pitch_limit <= travel_limit]
        if not fit:
            raise InfeasibleSpecificationError(
                f"every {inner_rule} inner design saturates the plane on a full pitch command "
                f"(|kp_i| pitch_limit > {math.degrees(travel_limit):.4g} deg); lower pitch_limit"
            )
        inners = fit
    for inner in inners:
        probe = CascadeGains(ControllerGains(0.0), inner, pitch_limit)
        try:
            k, d = _ramp_asymptote(model, probe, kw["input_delay"], kw["actuator_time_constant"])
            ipdt = IPDTModel(abs(k), max(d, 0.0))
        except InputError as exc:  # this inner design only
            failures.append(str(exc))
            continue
        for am in ams:
            spec = {"gain_margin": am, "phase_margin": phase_margin}
            try:
                tuning = tune(outer_rule, ipdt, **{n: x for n, x in spec.items() if x is not None})
            except (InputError, InfeasibleSpecificationError) as exc:
                failures.append(str(exc))
                continue
            sign = math.copysign(1.0, k)
            g = tuning.gains
            outer = ControllerGains(
                sign * g.kp, sign * g.ki + 0.0, sign * g.kd, g.derivative_filter_time
            )
            gains = CascadeGains(outer, inner, pitch_limit)
            margins = cascade_margins(model, gains, **kw)
            score = _score(margins)
            if best is None or score > best[0]:
                best = (score, (gains, ipdt, sign, tuning, margins, k, d))
    if best is None:
        raise InfeasibleSpecificationError(
            f"no {inner_rule} inner design admits the outer rule {outer_rule!r}: {failures[-1]}"
        )
    gains, ipdt, sign, tuning, margins, k, d = best[1]
    notes = [
        how,
        f"outer plant z/theta_c (inner loop closed): IPDT K = {k:.4g} m/(s rad), "
        f"d = {d:.4g} s (ramp asymptote, exact delay)",
        f"outer: rule {outer_rule!r} on |K| = {abs(k):.4g}, d = {ipdt.dead_time:.4g} s"
        + (
            f" at Am = {tuning.specification.get('gain_margin'):g} (of "
            + ", ".join(f"{a:g}" for a in ams if a is not None)
            + ": the best ranked)"
            if len(ams) > 1
            else ""
        ),
    ]
    notes.extend(f"outer tuning: {w}" for w in tuning.warnings)
    ratio = margins.bandwidth_ratio
    if ratio is not None and ratio < MIN_BANDWIDTH_RATIO:
        notes.append(
            f"bandwidth separation {ratio:.3g} < {MIN_BANDWIDTH_RATIO:g}: the loops interact; "
            "slow the outer loop (a larger gain margin) or speed up the inner one"
        )
    ms = margins.stern_plane.max_sensitivity
    if margins.stable and ms > _MAX_MS:
        notes.append(
            f"Ms = {ms:.3g} > 2 at the stern plane: stable, but a small change of the vehicle "
            "or the gains can destabilise it; no admissible candidate reached Ms <= 2"
        )
    if not margins.stable:
        notes.append("the closed loop (both loops, exact delay) is NOT stable")
    return CascadeDesign(
        gains=gains,
        inner_rule=inner_rule,
        outer_rule=outer_rule,
        outer_model=ipdt,
        outer_sign=sign,
        outer_tuning=tuning,
        margins=margins,
        input_delay=kw["input_delay"],
        actuator_time_constant=kw["actuator_time_constant"],
        notes=tuple(notes),
    )
