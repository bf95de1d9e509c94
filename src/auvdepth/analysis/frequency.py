"""Loop frequency response with the exact delay, stability margins and a stability verdict.

The loop is L(s) = C(s) P(s), where C is a parallel P/PI/PD/PID controller with an optional
first-order derivative filter (:class:`~auvdepth.models.controller.ControllerGains`) and P is an
IPDT model K e^{-d s}/s (Kadam & Tiwari eq. (18)) or a rational model N(s)/D(s) e^{-d s}
(eq. (15), optionally with an input delay). The delay is kept exact: no Padé approximation.

Two paths compute the margins:

* IPDT plant with a P or PD controller (``Ki = 0``, no filter, ``Kp > 0``, ``Kd >= 0``,
  ``d > 0``), the paper's case: closed forms and 1-D Newton/``brentq`` roots only.
* Everything else: a vectorised logarithmic grid (plus a linear grid that resolves the
  delay's phase, and extra points at lightly damped poles and zeros) brackets every
  crossing, which is then refined by ``brentq``; gain crossovers are the positive real
  roots of the polynomial |N(jw)|^2 - |D(jw)|^2 (the delay does not change |L|). This
  path lives in :mod:`auvdepth.analysis.grid`, on the rational loop model of
  :mod:`auvdepth.analysis.rational`.

Stability of the delayed loop uses the Nyquist criterion with the exact delay, counted by
the crossings of the real axis left of -1, plus the neutral-type condition
lim |L(jw)| < 1 when L is biproper and delayed (PD or ideal PID on an IPDT process:
K*Kd < 1, see Hale & Verduyn Lunel 1993).

The margins follow python-control's ``stability_margins`` where the two overlap (see
:class:`Margins`): phase crossovers are the w >= 0 where L(jw) is real and negative, w = 0
included when L(0) is finite and negative; the gain margin is the one whose |log| is
smallest and the phase margin the one of smallest magnitude. The plant may be one of our
models or a SISO continuous-time python-control ``TransferFunction`` or ``StateSpace``
(:func:`auvdepth.models.interop.as_plant`), the controller :class:`ControllerGains` or a
python-control system (e.g. ``ControllerGains.to_control()``, improper allowed).
"""

from __future__ import annotations

import cmath
import math
from typing import TYPE_CHECKING, TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from auvdepth.analysis.closed_form import (
    _MARGINAL,
    _MAX_PHASE_CROSSOVERS,
    Margins,
    _listing_message,
    _neutral_messages,
)
from auvdepth.analysis.grid import (  # noqa: F401  (re-exported: importable from here as before)
    _band,
    _gain_crossovers,
    _general,
    _grid,
    _max_sensitivity_grid,
    _nyquist_unstable_count,
    _phase_crossovers,
    _resolved_end,
    _select_gain_margin,
)
from auvdepth.analysis.rational import (  # noqa: F401  (re-exported: importable from here as before)
    _TWO_PI,
    _horner,
    _Loop,
    _rational_loop,
    _roots,
    _trailing_zeros,
    _wrap,
)
from auvdepth.errors import InputError, ModelError  # noqa: F401  (ModelError re-exported)
from auvdepth.models.controller import ControllerGains
from auvdepth.models.interop import PlantLike, as_plant, is_control_system, rational_coefficients
from auvdepth.models.ipdt import IPDTModel
from auvdepth.models.linear import LinearModel
from auvdepth.models.transfer import TransferFunctionModel, depth_transfer_function

if TYPE_CHECKING:
    import control

__all__ = [
    "ControllerLike",
    "Margins",
    "Plant",
    "closed_loop_stable",
    "loop_frequency_response",
    "stability_margins",
]

#: Plant types the loop analysis accepts (:data:`auvdepth.models.interop.PlantLike`).
Plant: TypeAlias = PlantLike
#: Controller types the loop analysis accepts: our gains or a SISO continuous-time
#: python-control system (a transfer function may be improper, e.g. an ideal PD).
ControllerLike: TypeAlias = "ControllerGains | control.TransferFunction | control.StateSpace"


# --------------------------------------------------------------------------- validation


def _controller_polynomials(
    controller: ControllerLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    if isinstance(controller, ControllerGains):
        return controller.transfer_function_coefficients()
    if is_control_system(controller):
        return rational_coefficients(controller)
    raise InputError(
        "controller must be a ControllerGains or a SISO continuous-time python-control "
        f"TransferFunction or StateSpace, got {type(controller).__name__}"
    )


def _analysed_plant(plant: PlantLike) -> IPDTModel | TransferFunctionModel:
    """The plant as a rational model with delay (a LinearModel: its depth transfer function)."""
    p = as_plant(plant)
    return depth_transfer_function(p) if isinstance(p, LinearModel) else p


def loop_frequency_response(
    controller: ControllerLike, plant: PlantLike, omega: ArrayLike
) -> NDArray[np.complex128]:
    """Loop frequency response L(jw) = C(jw) P(jw) with the exact delay.

    Parameters
    ----------
    controller : ControllerGains, control.TransferFunction or control.StateSpace
        Parallel P/PI/PD/PID gains (optional derivative filter), or any SISO
        continuous-time python-control controller [rad/m].
    plant : IPDTModel, TransferFunctionModel, LinearModel or python-control system
        The process, its delay included (a python-control system has none; a
        LinearModel's output is its depth,
        :func:`~auvdepth.models.transfer.depth_transfer_function`).
    omega : array_like
        Angular frequencies [rad/s], finite and > 0.

    Returns
    -------
    ndarray of complex
        L(j omega) [-] (dimensionless: controller [rad/m] times plant [m/rad]).

    Notes
    -----
    Kadam & Tiwari eqs. (18)-(19): for PD on the IPDT model,
    L(jw) = K (Kp + j w Kd) e^{-j w d} / (j w).

    Examples
    --------
    >>> from auvdepth import ControllerGains, IPDTModel
    >>> L = loop_frequency_response(ControllerGains(kp=1.0), IPDTModel(1.0, 0.0), [1.0])
    >>> complex(L[0])
    -1j

    python-control objects are accepted for both (the delay stays explicit in the
    plant's model):

    >>> import control
    >>> L = loop_frequency_response(control.tf([2.0], [1.0]), control.tf([1.0], [1.0, 0.0]), [1.0])
    >>> complex(L[0])
    -2j
    """
    cn, cd = _controller_polynomials(controller)
    p_model = _analysed_plant(plant)
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    if w.size and (not np.all(np.isfinite(w)) or np.any(w <= 0.0)):
        raise InputError("omega must be finite and > 0 [rad/s]")
    if isinstance(controller, ControllerGains):
        c = controller.frequency_response(w)
    else:
        s = 1j * w
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.polyval(cn, s) / np.polyval(cd, s)
    p = np.asarray(p_model.frequency_response(w), dtype=np.complex128)
    return np.asarray(c * p, dtype=np.complex128)


# ----------------------------------------------------------------- IPDT + P/PD fast path


def _ipdt_pd(K: float, d: float, kp: float, kd: float) -> Margins | None:
    """Closed-form margins of K e^{-ds}/s with Kp + Kd s, or None if the loop is not stable.

    Phase crossovers solve w d - atan(Kd w / Kp) = pi/2 + 2 pi k (one root per k >= 0, in
    ((pi/2 + 2 pi k)/d, (pi + 2 pi k)/d); the left side is convex, so Newton from the right
    end converges monotonically). |L| = sqrt((K Kp/w)^2 + (K Kd)^2) decreases, so the first
    crossover sets the gain margin; w_gc = K Kp / sqrt(1 - (K Kd)^2) and
    PM = pi/2 + asin(K Kd) - w_gc d.
    """
    a, b, r = K * kp, K * kd, kd / kp
    if b >= 1.0:
        return None
    # same band as _band(): features 1/d, K Kp (integrator asymptote) and Kp/Kd (zero)
    w_hi = 100.0 * min(max(1.0 / d, a, kp / kd if kd > 0.0 else 0.0), 1e100)
    crossings: list[float] = []
    k = 0
    while k < _MAX_PHASE_CROSSOVERS and (math.pi / 2.0 + _TWO_PI * k) / d <= w_hi:
        x = (math.pi + _TWO_PI * k) / d
        target = math.pi / 2.0 + _TWO_PI * k
        for _ in range(60):
            step = (x * d - math.atan(r * x) - target) / (d - r / (1.0 + (r * x) ** 2))
            x -= step
            if abs(step) <= 4e-16 * x:
                break
        if x > w_hi:
            break
        crossings.append(x)
        k += 1
    w0 = crossings[0]
    gm = w0 / math.hypot(a, b * w0)
    if gm <= 1.0 + _MARGINAL:
        return None
    wgc = a / math.sqrt(1.0 - b * b)
    pm = _wrap(math.pi / 2.0 + math.asin(b) - wgc * d)
    # Ms: min of g = |1 + L|^2 lies in (0, w0] because g(w) >= (1 - |L(w)|)^2 >= g(w0) beyond.
    wg = w0 * np.arange(1, 33) / 32.0
    gg = 1.0 + 2.0 * (b * np.cos(wg * d) - a * np.sin(wg * d) / wg) + (a / wg) ** 2 + b * b
    j = int(np.argmin(gg))

    def dg(x: float) -> float:
        s, c = math.sin(x * d), math.cos(x * d)
        return -2.0 * b * d * s - 2.0 * a * (d * c / x - s / (x * x)) - 2.0 * a * a / x**3

    lo, hi = float(wg[j - 1]) if j > 0 else w0 / 1e3, float(wg[min(j + 1, 31)])
    if dg(lo) < 0.0 < dg(hi):
        wms = brentq(dg, lo, hi, xtol=1e-15 * hi, rtol=8.9e-16)
    else:
        wms = float(wg[j])
    # |1 + L| evaluated in complex arithmetic: no cancellation when L is close to -1
    dist = abs(1.0 + (a + 1j * b * wms) * cmath.exp(-1j * wms * d) / (1j * wms))
    msgs = _neutral_messages(b, d)
    last = crossings[-1] if len(crossings) >= _MAX_PHASE_CROSSOVERS else w_hi
    msgs.append(_listing_message(crossings, w_hi, math.hypot(a / last, b)))
    return Margins(
        gain_margin=gm,
        phase_margin=pm,
        phase_crossover_frequency=w0,
        gain_crossover_frequency=wgc,
        delay_margin=(pm % _TWO_PI) / wgc,
        max_sensitivity=1.0 / dist,
        max_sensitivity_frequency=wms,
        stable=True,
        neutral=b > 0.0,
        high_frequency_gain=b,
        all_phase_crossovers=tuple(crossings),
        all_gain_crossovers=(wgc,),
        unstable_closed_loop_poles=0,
        messages=tuple(msgs),
    )


def stability_margins(
    controller: ControllerLike, plant: PlantLike, *, method: str = "auto"
) -> Margins:
    """Gain, phase and delay margins, Ms and the stability verdict, with the exact delay.

    Parameters
    ----------
    controller : ControllerGains, control.TransferFunction or control.StateSpace
        Parallel P/PI/PD/PID gains, optional derivative filter, or any SISO
        continuous-time python-control controller (improper allowed if C P is proper).
    plant : IPDTModel, TransferFunctionModel, LinearModel or python-control system
        The process with its delay (a rational model may have poles at the origin; a
        python-control system has no delay: attach one with
        :func:`auvdepth.models.interop.from_control`).
    method : {'auto', 'grid'}
        ``'auto'`` uses closed forms for P/PD on an IPDT model (stable loops) and the grid
        path otherwise; ``'grid'`` forces the general grid-and-``brentq`` path.

    Returns
    -------
    Margins
        Margins [-], [rad], [s], crossover frequencies [rad/s], verdict and explanations.

    Notes
    -----
    For PD on Kadam & Tiwari's IPDT model (eqs. (18)-(19)), |L(jw)| -> K*Kd as w -> inf, so
    the gain margin is below 1/(K*Kd) for every Kp, and the loop is stable only if
    K*Kd < 1 (neutral delay system).

    Gain and phase margins and their crossovers follow python-control's
    ``stability_margins`` (w = 0 included); Ms is the true supremum, which python-control's
    ``sm`` is not always (see :class:`Margins`).

    Examples
    --------
    >>> from auvdepth import ControllerGains, IPDTModel
    >>> m = stability_margins(ControllerGains(kp=1.0), IPDTModel(gain=1.0, dead_time=1.0))
    >>> round(m.gain_margin, 12), round(m.phase_margin_deg, 6), m.stable
    (1.570796326795, 32.70422, True)

    A python-control plant; where L(0) is finite and negative, w = 0 is a phase crossover,
    as in python-control (P = 1/(s - 1), Kp = 2: reducing the gain below half destabilises):

    >>> import control
    >>> m = stability_margins(ControllerGains(kp=2.0), control.tf([1.0], [1.0, -1.0]))
    >>> m.gain_margin, m.phase_crossover_frequency, round(m.phase_margin_deg, 9), m.stable
    (0.5, 0.0, 60.0, True)
    """
    gains = _controller_polynomials(controller)
    process = _analysed_plant(plant)
    if method not in ("auto", "grid"):
        raise InputError(f"method must be 'auto' or 'grid', got {method!r}")
    if (
        method == "auto"
        and isinstance(controller, ControllerGains)
        and isinstance(process, IPDTModel)
        and process.dead_time > 0.0
        and controller.ki == 0.0
        and controller.derivative_filter_time == 0.0
        and controller.kp > 0.0
        and controller.kd >= 0.0
    ):
        fast = _ipdt_pd(process.gain, process.dead_time, controller.kp, controller.kd)
        if fast is not None:
            return fast
    return _general(_rational_loop(gains, process))


def closed_loop_stable(controller: ControllerLike, plant: PlantLike) -> bool:
    """True if the closed loop with the exact delay is (internally, exponentially) stable.

    Parameters
    ----------
    controller : ControllerGains, control.TransferFunction or control.StateSpace
        Controller gains or a SISO continuous-time python-control controller.
    plant : IPDTModel, TransferFunctionModel, LinearModel or python-control system
        Process with its delay.

    Returns
    -------
    bool
        The verdict of :func:`stability_margins` (Nyquist with the exact delay, plus the
        neutral-type condition |L(j inf)| < 1).

    Examples
    --------
    >>> from auvdepth import ControllerGains, IPDTModel
    >>> closed_loop_stable(ControllerGains(kp=0.2, kd=1.0), IPDTModel(1.47, 0.5))
    False
    """
    return stability_margins(controller, plant).stable
