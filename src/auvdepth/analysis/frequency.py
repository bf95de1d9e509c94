"""Loop frequency response with the exact delay, stability margins and a stability verdict.

The loop is L(s) = C(s) P(s), where C is a parallel P/PI/PD/PID controller with an optional
first-order derivative filter (:class:`~auvdepth.models.controller.ControllerGains`) and P is an
IPDT model K e^{-d s}/s (Kadam & Tiwari eq. (18)) or a rational model N(s)/D(s) e^{-d s}
(eq. (15), optionally with an input delay). The delay is kept exact: no Padé approximation.

Three paths compute the margins:

* IPDT plant with a P or PD controller (``Ki = 0``, no filter, ``Kp > 0``, ``Kd >= 0``,
  ``d > 0``), the paper's case: closed forms and 1-D Newton/``brentq`` roots only.
* Everything else, exactly and without a frequency grid (``method='exact'``): the gain
  crossovers are the positive real roots of the polynomial |N(jw)|^2 - |D(jw)|^2 in w^2
  (the delay does not change |L|). The phase of L(jw), continuous and known from the
  zeros and poles, has a derivative rational in w^2, so its stationary points are the
  roots of a polynomial too; between two of them the phase is monotone, and each phase
  crossover (-180 deg + k 360 deg, every k) is bracketed there and found by Newton's
  method with bisection, then polished on L(jw) itself. Ms is searched only where
  |1 + L| >= |1 - |L|| lets it be. All polynomial roots of a loop come from one call of
  numpy's eigenvalue solver on companion matrices; the rest runs loop by loop in plain
  Python functions that numba compiles when installed (:func:`batch_stability_margins`
  does this for many plants at once, compiled for a large batch).
* The reference (``method='grid'``), which checks the exact path: a vectorised
  logarithmic grid (plus a linear grid that resolves the delay's phase, and extra points
  at lightly damped poles and zeros) brackets every phase crossover, which is then
  refined by ``brentq``.

Both general paths work on the rational loop model
:class:`~auvdepth.analysis.rational.RationalLoop`.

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
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray

from auvdepth.analysis.rational import RationalLoop, horner, polynomial_products, rational_loop
from auvdepth.errors import InputError, ModelError
from auvdepth.jit import check_backend, compiled, default_threads, jitable, numba_available
from auvdepth.models.controller import ControllerGains
from auvdepth.models.interop import PlantLike, as_plant, is_control_system, rational_coefficients
from auvdepth.models.ipdt import IPDTModel
from auvdepth.models.linear import LinearModel
from auvdepth.models.transfer import TransferFunctionModel, depth_transfer_function
from auvdepth.validation import CONTROLLER_GAIN, DELAY

if TYPE_CHECKING:
    import control

__all__ = [
    "COMMON_GAIN_MARGIN",
    "COMMON_MAX_SENSITIVITY",
    "COMMON_PHASE_MARGIN",
    "MARGINAL_TOLERANCE",
    "MIN_COMPILED_LOOPS",
    "BatchMargins",
    "ControllerLike",
    "Margins",
    "Plant",
    "batch_stability_margins",
    "closed_loop_stable",
    "loop_frequency_response",
    "margin_warnings",
    "neutral_messages",
    "stability_margins",
    "wrap_angle",
]

#: Plant types the loop analysis accepts (:data:`auvdepth.models.interop.PlantLike`).
Plant: TypeAlias = PlantLike
#: Controller types the loop analysis accepts: our gains or a SISO continuous-time
#: python-control system (a transfer function may be improper, e.g. an ideal PD).
ControllerLike: TypeAlias = "ControllerGains | control.TransferFunction | control.StateSpace"


#: Common lower bounds of a robust design: gain margin [-], phase margin [rad], and the upper
#: bound of the maximum sensitivity Ms [-] (see :func:`margin_warnings`).
COMMON_GAIN_MARGIN = 2.0
COMMON_PHASE_MARGIN = math.radians(30.0)
COMMON_MAX_SENSITIVITY = 2.0

#: Relative tolerance [-] below which |L| = 1 at a phase crossover counts as marginal
#: (closed-loop roots on the imaginary axis: not stable).
MARGINAL_TOLERANCE = 1e-10
#: at most this many phase crossovers of a delayed loop are computed and listed
_MAX_PHASE_CROSSOVERS = 100
#: Loops from which :func:`batch_stability_margins` runs the analysis compiled (numba) by
#: default. Interpreted, a batch takes about 0.3 ms a loop; compiled, about 20 us, after a
#: first compile of about 10 s (later loaded from numba's cache in about 0.5 s): below this
#: the interpreted run is the quicker one. (A single loop, whose interpreted analysis with
#: its Ms takes about 5 ms, is analysed compiled when numba is installed.)
MIN_COMPILED_LOOPS = 4096


# ------------------------------------------------------------------------ the result


@dataclass(frozen=True, repr=False)
class Margins:
    """Stability margins of a loop with an exact delay.

    Parameters
    ----------
    gain_margin : float
        Gain margin [-]: the factor 1/|L(j w_pc)| at the phase crossover w_pc whose
        |log| is smallest (python-control's convention); ``math.inf`` if the phase never
        crosses -180 deg. For a neutral loop it is at most 1/``high_frequency_gain``.
    phase_margin : float
        Phase margin [rad], in (-pi, pi], at the gain crossover whose |PM| is smallest;
        ``math.inf`` if |L| never crosses 1. The repr and :meth:`to_dict` give it in
        degrees as ``phase_margin_deg``.
    phase_crossover_frequency : float
        w_pc [rad/s] of ``gain_margin`` (``nan`` if none, ``inf`` if the gain margin is the
        neutral-type bound reached only as w -> inf, 0 if it is 1/|L(0)|).
    gain_crossover_frequency : float
        w_gc [rad/s] of ``phase_margin`` (``nan`` if none).
    delay_margin : float
        Extra input delay [s] that destabilises the loop: min over gain crossovers of
        (PM_i mod 2 pi) / w_gc_i; ``inf`` without a gain crossover, 0 for an unstable loop.
    max_sensitivity : float
        Ms = sup over 0 <= w <= inf of 1/|1 + L(jw)| [-], the limits w -> 0 and w -> inf
        included (see Notes for how this differs from python-control's ``sm``).
    max_sensitivity_frequency : float
        Frequency of Ms [rad/s] (``inf`` if Ms is a supremum reached only as w -> inf, 0 if
        it is 1/|1 + L(0)|).
    stable : bool
        Closed-loop (internal) stability of the delayed loop.
    neutral : bool
        True if L(jw) tends to a non-zero constant as w -> inf while the loop has a delay:
        the closed loop is then a neutral delay system.
    high_frequency_gain : float
        lim_{w -> inf} |L(jw)| [-].
    all_phase_crossovers, all_gain_crossovers : tuple of float
        Every crossing found [rad/s], ascending (phase crossovers of a delayed loop continue
        without end; those listed lie in the analysed band, see ``messages``). The phase
        crossovers start with 0 when L(0) is finite and negative.
    unstable_closed_loop_poles : int or None
        Number of closed-loop characteristic roots in the open right half-plane
        (``None``: infinitely many, a neutral loop with ``high_frequency_gain >= 1``, or
        too many to count, |L| > 1 over more than 100 turns of the delay's phase).
    messages : tuple of str
        Explanations: why a margin is infinite, why the loop is unstable, etc.

    Notes
    -----
    Where they overlap, the margins follow python-control's ``stability_margins``
    (``control.stability_margins(L)`` of the rational loop, python-control 0.10): phase
    crossovers are the frequencies w >= 0 where L(jw) is real and <= 0, so w = 0 counts
    when L(0) is finite and negative, e.g. Kp = 2 on 1/(s - 1) has GM = 1/|L(0)| = 0.5 at
    w = 0 (a zero at the origin, L(0) = 0, would give GM = inf there and never sets the
    margin, so it is not listed). The selection rules (smallest |log GM|, smallest |PM|)
    are python-control's, which follow Bavafi-Toosi, "A note on the gain and phase margin
    concepts", Journal of Control and Systems Engineering 3(1), 2015, pp. 51-59. What
    python-control lacks, the exact delay, the delay margin and the stability verdict,
    is ours.

    One difference stays: python-control's stability margin ``sm`` is the smallest
    |1 + L(jw)| over the interior stationary points w > 0 of |1 + L|^2 only (``inf`` if
    there is none), so it misses a supremum of the sensitivity approached as w -> 0 or
    w -> inf. ``max_sensitivity`` is the true supremum: 1/``max_sensitivity`` equals ``sm``
    when the closest approach to -1 is interior, and is smaller otherwise; e.g. for
    L = 3 (s + 10)/(s + 2), |1 + L| = 4 |s + 8|/|s + 2| decreases to 4 as w -> inf:
    ``sm`` is ``inf``, Ms = 1/4 at w = inf.
    """

    gain_margin: float
    phase_margin: float
    phase_crossover_frequency: float
    gain_crossover_frequency: float
    delay_margin: float
    max_sensitivity: float
    max_sensitivity_frequency: float
    stable: bool
    neutral: bool
    high_frequency_gain: float
    all_phase_crossovers: tuple[float, ...] = ()
    all_gain_crossovers: tuple[float, ...] = ()
    unstable_closed_loop_poles: int | None = 0
    messages: tuple[str, ...] = ()

    @property
    def phase_margin_deg(self) -> float:
        """Phase margin [deg]."""
        return math.degrees(self.phase_margin)

    def __repr__(self) -> str:
        """The fields in order, the phase margin in degrees as ``phase_margin_deg``.

        Values print as plain Python numbers; the repr is for reading, not for ``eval``
        (the field itself is ``phase_margin`` [rad]).
        """

        def plain(x: Any) -> Any:  # numpy floats (a float subclass) as Python floats
            if isinstance(x, tuple):
                return tuple(plain(v) for v in x)
            return float(x) if isinstance(x, float) else x

        parts = []
        for f in fields(self):
            if f.name == "phase_margin":
                parts.append(f"phase_margin_deg={self.phase_margin_deg!r}")
            else:
                parts.append(f"{f.name}={plain(getattr(self, f.name))!r}")
        return f"{type(self).__name__}({', '.join(parts)})"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary; infinite or undefined values become ``None``.

        Each ``None`` is explained in ``notes`` (field name -> reason); the phase margin is
        written in degrees as ``phase_margin_deg``.
        """
        notes: dict[str, str] = {}

        def num(name: str, x: float, why_inf: str, why_nan: str = "undefined") -> float | None:
            if math.isfinite(x):
                return float(x)
            notes[name] = why_inf if math.isinf(x) else why_nan
            return None

        gm_inf = (
            "no phase crossover: the phase of L(jw) never reaches -180 deg"
            if not self.all_phase_crossovers
            else "infinite"
        )
        pm_inf = "no gain crossover: |L(jw)| never crosses 1"
        out: dict[str, Any] = {
            "gain_margin": num("gain_margin", self.gain_margin, gm_inf),
            "phase_margin_deg": num("phase_margin_deg", self.phase_margin_deg, pm_inf),
            "phase_crossover_frequency": num(
                "phase_crossover_frequency",
                self.phase_crossover_frequency,
                "gain margin set by the neutral-type limit 1/|L(j inf)|, reached as w -> inf",
                "no phase crossover",
            ),
            "gain_crossover_frequency": num(
                "gain_crossover_frequency", self.gain_crossover_frequency, "", pm_inf
            ),
            "delay_margin": num(
                "delay_margin",
                self.delay_margin,
                "no gain crossover: any extra delay is tolerated",
            ),
            "max_sensitivity": num("max_sensitivity", self.max_sensitivity, "unbounded"),
            "max_sensitivity_frequency": num(
                "max_sensitivity_frequency",
                self.max_sensitivity_frequency,
                "Ms is a supremum approached as w -> inf",
            ),
            "stable": bool(self.stable),
            "neutral": bool(self.neutral),
            "high_frequency_gain": float(self.high_frequency_gain),
            "all_phase_crossovers": [float(w) for w in self.all_phase_crossovers],
            "all_gain_crossovers": [float(w) for w in self.all_gain_crossovers],
            "unstable_closed_loop_poles": self.unstable_closed_loop_poles,
            "messages": list(self.messages),
        }
        if self.unstable_closed_loop_poles is None:
            notes["unstable_closed_loop_poles"] = (
                "infinitely many (neutral loop with |L(j inf)| >= 1) or too many to count"
            )
        out["notes"] = notes
        return out


def _listing_message(listed: list[float], w_hi: float, mag: float) -> str:
    if len(listed) >= _MAX_PHASE_CROSSOVERS:
        where = f"the first {len(listed)} are listed, up to {listed[-1]:.4g} rad/s"
    else:
        where = f"they are listed up to {w_hi:.4g} rad/s"
    return f"with the delay the phase crosses -180 deg without end; {where}, where |L| = {mag:.3g}"


def neutral_messages(high_frequency_gain: float, delay: float) -> list[str]:
    """Explanations for a neutral loop, |L(j inf)| = h > 0 with a delay (else none).

    Parameters
    ----------
    high_frequency_gain : float
        h = lim_{w -> inf} |L(jw)| [-].
    delay : float
        The loop's delay [s].

    Returns
    -------
    list of str
        Empty unless h > 0 and the delay > 0; then what neutrality means, and, for h >= 1,
        why the loop is unstable for any delay.

    Notes
    -----
    A delayed loop with lim |L(jw)| = h > 0 is a neutral delay system, stable only if
    h < 1 (Hale & Verduyn Lunel 1993); PD on Kadam & Tiwari's IPDT model has h = K*Kd.

    Examples
    --------
    >>> neutral_messages(0.5, 0.0)
    []
    >>> len(neutral_messages(1.2, 0.5))
    2
    """
    h = high_frequency_gain
    if not (h > 0.0 and delay > 0.0):
        return []
    out = [
        f"neutral loop: |L(jw)| -> {h:.6g} as w -> inf with delay {delay:g} s "
        "(biproper controller-plant product, e.g. PD on an IPDT process); "
        "stability requires this limit < 1"
    ]
    if h >= 1.0:
        out.append(
            f"unstable for any delay: |L(j inf)| = {h:.6g} >= 1 leaves infinitely many "
            "closed-loop roots in the closed right half-plane"
        )
    return out


def wrap_angle(angle: float) -> float:
    """An angle wrapped into (-pi, pi] [rad].

    Parameters
    ----------
    angle : float
        Any angle [rad].

    Returns
    -------
    float
        The angle plus the multiple of 2 pi that puts it in (-pi, pi] [rad]; -pi maps to pi.

    Examples
    --------
    >>> wrap_angle(-math.pi), round(wrap_angle(3.0 * math.pi / 2.0), 12)
    (3.141592653589793, -1.570796326795)
    """
    y = math.remainder(angle, math.tau)
    return math.pi if y == -math.pi else y


# --------------------------------------------------------------------------- validation


def _controller_polynomials(
    controller: ControllerLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    if isinstance(controller, ControllerGains):
        return controller.transfer_function_coefficients()
    if is_control_system(controller):
        return rational_coefficients(controller)
    order = (
        " (the arguments are plant, controller)"
        if hasattr(controller, "dead_time")
        or hasattr(controller, "input_delay")
        or hasattr(controller, "A")
        else ""
    )
    raise InputError(
        "controller must be a ControllerGains or a SISO continuous-time python-control "
        f"TransferFunction or StateSpace, got {type(controller).__name__}{order}"
    )


def _analysed_plant(plant: PlantLike) -> IPDTModel | TransferFunctionModel:
    """The plant as a rational model with delay (a LinearModel: its depth transfer function)."""
    p = as_plant(plant)
    return depth_transfer_function(p) if isinstance(p, LinearModel) else p


def loop_frequency_response(
    plant: PlantLike, controller: ControllerLike, omega: ArrayLike
) -> NDArray[np.complex128]:
    """Loop frequency response L(jw) = C(jw) P(jw) with the exact delay.

    Parameters
    ----------
    plant : IPDTModel, TransferFunctionModel, LinearModel or python-control system
        The process, its delay included (a python-control system has none; a
        LinearModel's output is its depth,
        :func:`~auvdepth.models.transfer.depth_transfer_function`).
    controller : ControllerGains, control.TransferFunction or control.StateSpace
        Parallel P/PI/PD/PID gains (optional derivative filter), or any SISO
        continuous-time python-control controller [rad/m].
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
    >>> L = loop_frequency_response(IPDTModel(1.0, 0.0), ControllerGains(kp=1.0), [1.0])
    >>> complex(L[0])
    -1j

    python-control objects are accepted for both (the delay stays explicit in the
    plant's model):

    >>> import control
    >>> L = loop_frequency_response(control.tf([1.0], [1.0, 0.0]), control.tf([2.0], [1.0]), [1.0])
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
    from scipy.optimize import brentq

    a, b, r = K * kp, K * kd, kd / kp
    if b >= 1.0:
        return None
    # same band as _band(): features 1/d, K Kp (integrator asymptote) and Kp/Kd (zero)
    w_hi = 100.0 * min(max(1.0 / d, a, kp / kd if kd > 0.0 else 0.0), FEATURE_LIMIT)
    crossings: list[float] = []
    k = 0
    while k < _MAX_PHASE_CROSSOVERS and (math.pi / 2.0 + math.tau * k) / d <= w_hi:
        x = (math.pi + math.tau * k) / d
        target = math.pi / 2.0 + math.tau * k
        for _ in range(60):
            step = (x * d - math.atan(r * x) - target) / (d - r / (1.0 + (r * x) ** 2))
            x -= step
            if abs(step) <= 4e-16 * x:
                break
        if x > w_hi:
            break
        crossings.append(x)
        k += 1
    if not crossings:  # d so short that the first crossover lies beyond the band
        return None
    w0 = crossings[0]
    gm = w0 / math.hypot(a, b * w0)
    if gm <= 1.0 + MARGINAL_TOLERANCE:
        return None
    wgc = a / math.sqrt(1.0 - b * b)
    pm = wrap_angle(math.pi / 2.0 + math.asin(b) - wgc * d)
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
    msgs = neutral_messages(b, d)
    last = crossings[-1] if len(crossings) >= _MAX_PHASE_CROSSOVERS else w_hi
    msgs.append(_listing_message(crossings, w_hi, math.hypot(a / last, b)))
    return Margins(
        gain_margin=gm,
        phase_margin=pm,
        phase_crossover_frequency=w0,
        gain_crossover_frequency=wgc,
        delay_margin=(pm % math.tau) / wgc,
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


# ------------------------------------------------------------ the general paths
#
# Both general paths (the exact one and the grid reference) analyse loops L(s) =
# num(s)/den(s) e^{-d s} (:class:`RationalLoop` rows) loop by loop in plain Python
# functions of scalars and small arrays (``jitable``), which numba compiles when it is
# installed; numpy computes all polynomial roots at once in between, as the eigenvalues of
# companion matrices (:func:`_analyse`). Polynomials in s are descending arrays, as
# everywhere in the package; polynomials in x = w^2 are ascending arrays.

#: Characteristic frequencies of a loop are taken within [1/FEATURE_LIMIT, FEATURE_LIMIT]
#: rad/s: beyond, a polynomial of degree 7 would overflow (1e42^7 = 1e294). A delay below
#: 1e-40 s then acts as none (its phase crossovers lie beyond 1e42 rad/s).
FEATURE_LIMIT = 1e40
#: Phase crossovers are listed over this many radians of the delay's phase
_RESOLVED_TURNS = math.tau * (_MAX_PHASE_CROSSOVERS + 1)

# The polynomials whose roots a loop needs, one companion block each (see _polynomials)
_ZEROS, _POLES, _GAIN, _PHASE_RATE, _MAGNITUDE_RATE, _CLOSED, _SENSITIVITY_RATE = range(7)
_BLOCKS = 7


def _roots(p: ArrayLike) -> NDArray[np.complex128]:
    """Roots of a polynomial, robust to coefficients spanning more than the float range.

    Leading coefficients below 1e-280 of the largest are treated as zero (their roots lie
    beyond 1e280 rad/s, outside any analysed band).
    """
    p = np.asarray(p, dtype=float)
    big = float(np.max(np.abs(p))) if p.size else 0.0
    if big == 0.0 or not math.isfinite(big):
        return np.array([], dtype=complex)
    q = p / big
    nz = np.flatnonzero(np.abs(q) >= 1e-280)
    q = q[nz[0] :]
    return np.roots(q).astype(complex) if q.size > 1 else np.array([], dtype=complex)


@jitable
def _put(out: NDArray[np.float64], at: int, values: NDArray[np.float64]) -> int:
    # out[at : at + n] = values, returning at + n (a loop: compiled, a slice assignment
    # brings in the formatting of its shape-mismatch message, seconds of compile time)
    for k in range(values.size):
        out[at + k] = values[k]
    return at + values.size


@jitable
def _energy_and_rate(p: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """E(x) = |p(jw)|^2 and W(x) = E d arg p(jw)/dw, ascending polynomials in x = w^2.

    With p(jw) = A(x) + j w B(x) (A from the even, B from the odd coefficients of p),
    E = A^2 + x B^2 and W = A B + 2 x (A B' - A' B).
    """
    a = np.zeros((p.size + 1) // 2)
    b = np.zeros(max(p.size // 2, 1))
    for k in range(p.size):
        c = p[p.size - 1 - k] * (1.0 if (k // 2) % 2 == 0 else -1.0)
        if k % 2 == 0:
            a[k // 2] = c
        else:
            b[k // 2] = c
    energy = _padded_sum(_convolve(a, a), _times_x(_convolve(b, b), 1), 1.0)
    cross = _padded_sum(_convolve(a, _derivative(b)), _convolve(_derivative(a), b), -1.0)
    return energy, _padded_sum(_convolve(a, b), _times_x(cross, 1), 2.0)


@jitable
def _convolve(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """The product of two polynomials (coefficient arrays in the same order)."""
    out = np.zeros(a.size + b.size - 1)
    for i in range(a.size):
        for j in range(b.size):
            out[i + j] += a[i] * b[j]
    return out


@jitable
def _padded_sum(
    a: NDArray[np.float64], b: NDArray[np.float64], sign: float
) -> NDArray[np.float64]:
    """a + sign b of ascending polynomials."""
    out = np.zeros(max(a.size, b.size))
    for k in range(a.size):
        out[k] = a[k]
    for k in range(b.size):
        out[k] += sign * b[k]
    return out


@jitable
def _times_x(a: NDArray[np.float64], k: int) -> NDArray[np.float64]:
    """An ascending polynomial times x^k."""
    out = np.zeros(a.size + k)
    for j in range(a.size):
        out[k + j] = a[j]
    return out


@jitable
def _derivative(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """The derivative of an ascending polynomial."""
    out = np.zeros(max(a.size - 1, 1))
    for k in range(1, a.size):
        out[k - 1] = k * a[k]
    return out


@jitable
def _companion(p: NDArray[np.float64], block: NDArray[np.float64], ascending: bool) -> int:
    """The companion matrix of the polynomial p into the top left of ``block`` (zero
    elsewhere: its other eigenvalues are exact zeros); returns the number of exact trailing
    zeros of p (its roots at the origin, left out). ``p`` descending, or ascending. A
    block smaller than the degree (a kind not asked for) stays empty.

    As :func:`_roots`: coefficients are scaled by the largest, leading ones below 1e-280
    count as zero.
    """
    n = p.size
    big = 0.0
    for c in p:
        big = max(big, abs(c))
    if not big > 0.0 or big == math.inf:
        return 0
    first = 0  # in descending order
    while first < n and abs(p[n - 1 - first if ascending else first]) < 1e-280 * big:
        first += 1
    last = n - 1
    while last > first and p[n - 1 - last if ascending else last] == 0.0:
        last -= 1
    k = last - first
    if k > block.shape[0]:  # a kind not asked for may not fit: left empty
        return 0
    lead = p[n - 1 - first if ascending else first] / big
    for j in range(k):
        i = first + 1 + j
        block[0, j] = -(p[n - 1 - i if ascending else i] / big) / lead
        if j:
            block[j, j - 1] = 1.0
    return n - 1 - last


@jitable
def _polynomials(
    num: NDArray[np.float64],
    den: NDArray[np.float64],
    delay: float,
    n0: int,
    gain: NDArray[np.float64],
    blocks: NDArray[np.float64],
    trailing: NDArray[np.int64],
) -> None:
    """The companion blocks of one loop (``blocks[_ZEROS]`` ...; those of the kinds not
    asked for are empty) and |num|^2 - |den|^2 (``gain``, ascending in x = w^2, zero
    padded).

    The zeros and poles other than s = 0; |N|^2 - |D|^2 in x (the gain crossovers); the
    stationary points of the phase: W_N E_D - W_D E_N - d E_N E_D in x, N, D without their
    factors s (dF/dw = W_N/E_N - W_D/E_D - d, _energy_and_rate); those of |L|:
    E_N' E_D - E_N E_D'; without delay the closed-loop polynomial den + num and the
    stationary points of |1 + L|^2 = E_C/E_D, E_C = |den + num|^2: E_C' E_D - E_C E_D'.
    """
    tz_num, tz_den = max(-n0, 0), max(n0, 0)
    num_z, den_z = num[: num.size - tz_num], den[: den.size - tz_den]
    trailing[_ZEROS] = _companion(num_z, blocks[_ZEROS], False)
    trailing[_POLES] = _companion(den_z, blocks[_POLES], False)
    e_n, w_n = _energy_and_rate(num_z)
    e_d, w_d = _energy_and_rate(den_z)
    rate = _padded_sum(_convolve(w_n, e_d), _convolve(w_d, e_n), -1.0)
    rate = _padded_sum(rate, _convolve(e_n, e_d), -delay)
    e_n, e_d = _times_x(e_n, tz_num), _times_x(e_d, tz_den)
    g = _padded_sum(e_n, e_d, -1.0)
    for k in range(g.size):
        gain[k] = g[k]
    mag = _padded_sum(_convolve(_derivative(e_n), e_d), _convolve(e_n, _derivative(e_d)), -1.0)
    trailing[_GAIN] = _companion(g, blocks[_GAIN], True)
    trailing[_PHASE_RATE] = _companion(rate, blocks[_PHASE_RATE], True)
    trailing[_MAGNITUDE_RATE] = _companion(mag, blocks[_MAGNITUDE_RATE], True)
    if delay == 0.0:
        k = max(num.size, den.size)
        closed = np.zeros(k)
        nonzero = False
        for j in range(k):
            if j >= k - den.size:
                closed[j] += den[j - (k - den.size)]
            if j >= k - num.size:
                closed[j] += num[j - (k - num.size)]
            nonzero = nonzero or closed[j] != 0.0
        trailing[_CLOSED] = _companion(closed, blocks[_CLOSED], False) if nonzero else -1
        e_c = _energy_and_rate(closed)[0]  # -1 above: ill-posed, 1 + L(inf) = 0
        e_den = _energy_and_rate(den)[0]
        s = _padded_sum(
            _convolve(_derivative(e_c), e_den), _convolve(e_c, _derivative(e_den)), -1.0
        )
        trailing[_SENSITIVITY_RATE] = _companion(s, blocks[_SENSITIVITY_RATE], True)


def _polynomials_rows(
    num: NDArray[np.float64],
    den: NDArray[np.float64],
    delay: NDArray[np.float64],
    n0: int,
    gain: NDArray[np.float64],
    blocks: NDArray[np.float64],
    trailing: NDArray[np.int64],
) -> None:
    """:func:`_polynomials` of each loop (row)."""
    for i in range(num.shape[0]):
        _polynomials(num[i], den[i], delay[i], n0, gain[i], blocks[i], trailing[i])


_polynomials_rows_compiled = compiled(_polynomials_rows)


# ------------------------------------------------ loop by loop (plain Python, jitable)


@jitable
def _sort(x: NDArray[np.float64], m: int) -> None:
    """Sort x[:m] in place (insertion: the arrays are short or nearly sorted)."""
    for i in range(1, m):
        v = x[i]
        j = i - 1
        while j >= 0 and x[j] > v:
            x[j + 1] = x[j]
            j -= 1
        x[j + 1] = v


@jitable
def _horner(p: NDArray[np.float64], s: Any) -> Any:
    """The descending polynomial p at s (float or complex)."""
    v = s * 0.0
    for k in range(p.size):
        v = v * s + p[k]
    return v


@jitable
def _rational(num: NDArray[np.float64], den: NDArray[np.float64], w: float) -> complex:
    """num(jw)/den(jw)."""
    s = 1j * w
    return _horner(num, s) / _horner(den, s)


@jitable
def _wrapped(angle: float) -> float:
    """The angle in (-pi, pi] [rad] (the value of :func:`wrap_angle`)."""
    y = float(np.fmod(angle, math.tau))  # exact, and so are the corrections (Sterbenz)
    if y > math.pi:
        return y - math.tau
    if y <= -math.pi:
        return y + math.tau
    return y


@jitable
def _phase(
    w: float, phase: NDArray[np.float64], const: float, delay: float
) -> tuple[float, float, float]:
    """F(w) [rad], F'(w) [s], F''(w) [s^2]: the continuous phase of L(jw).

    F(w) = const + sum_r c_r atan((w - b_r)/|a_r|) - w d over the zeros and poles
    r = a_r + j b_r other than s = 0: each arg(jw - r) is continuous in w, atan(.) on the
    left half-plane and pi - atan(.) on the right (the pi's are in ``const``, with -n0 pi/2
    and pi for a negative gain), c_r = +-1. The rows of ``phase`` are b_r, |a_r|, c_r, the
    rate coefficient -+a_r (dF/dw = sum rate_r/((w - b_r)^2 + a_r^2) - d) and a_r^2 (see
    :func:`_phase_terms`). A zero on the imaginary axis (a_r = 0) jumps by pi there, as if
    it lay just left of the axis.
    """
    f = const - w * delay
    f1 = -delay
    f2 = 0.0
    for r in range(phase.shape[1]):
        y = w - phase[0, r]
        a = phase[1, r]
        if a > 0.0:
            f += phase[2, r] * math.atan(y / a)
        else:
            f += phase[2, r] * (0.5 * math.pi if y > 0.0 else -0.5 * math.pi)
        q = y * y + phase[4, r]
        if q > 0.0:
            f1 += phase[3, r] / q
            f2 -= 2.0 * phase[3, r] * y / (q * q)
    return f, f1, f2


@jitable
def _phase_terms(
    zeros: NDArray[np.complex128], poles: NDArray[np.complex128], phase: NDArray[np.float64]
) -> float:
    """Fill ``phase`` (5, R) for :func:`_phase`; returns the sum of the pi's of the right
    half-plane roots (zeros count +1, poles -1)."""
    turns = 0.0
    for r in range(zeros.size + poles.size):
        root = zeros[r] if r < zeros.size else poles[r - zeros.size]
        sign = 1.0 if r < zeros.size else -1.0
        rhp = root.real > 0.0
        phase[0, r] = root.imag
        phase[1, r] = abs(root.real)
        phase[2, r] = -sign if rhp else sign
        phase[3, r] = -sign * root.real
        phase[4, r] = root.real * root.real
        if rhp:
            turns += sign
    return turns


@jitable
def _nonzero(values: NDArray[np.complex128], count: int) -> NDArray[np.complex128]:
    """The first ``count`` non-zero values (the roots of a companion block)."""
    out = np.empty(count, dtype=np.complex128)
    m = 0
    for v in values:
        if v != 0.0 and m < count:
            out[m] = v
            m += 1
    return out[:m]


@jitable
def _positive_real(values: NDArray[np.complex128], out: NDArray[np.float64]) -> int:
    """The real positive values into ``out`` (imaginary part at most 1e-6 of the modulus;
    the real part is kept); returns their number."""
    m = 0
    for v in values:
        if v.real > 0.0 and abs(v.imag) <= 1e-6 * abs(v):
            out[m] = v.real
            m += 1
    return m


@jitable
def _gain_crossovers_loop(
    eig: NDArray[np.complex128],
    poly: NDArray[np.float64],
    num: NDArray[np.float64],
    den: NDArray[np.float64],
    out: NDArray[np.float64],
) -> int:
    """The gain crossovers [rad/s] into ``out``, ascending; returns their number.

    The real positive roots x (``eig``) of ``poly`` = |N|^2 - |D|^2 in x = w^2 (the delay
    does not change |L|), Newton-polished on that exact polynomial and kept where
    |L(j sqrt(x))| = 1 to 1e-7.
    """
    roots = np.empty(eig.size)
    n_roots = _positive_real(eig, roots)
    m = 0
    for x0 in roots[:n_roots]:
        x = x0
        for _ in range(8):
            v, dv = 0.0, 0.0
            for k in range(poly.size - 1, -1, -1):
                dv = dv * x + v
                v = v * x + poly[k]
            if dv == 0.0:
                break
            step = v / dv
            x -= step
            if abs(step) <= 1e-15 * abs(x):
                break
        if x > 0.0:
            w = math.sqrt(x)
            if abs(abs(_rational(num, den, w)) - 1.0) < 1e-7:
                out[m] = w
                m += 1
    _sort(out, m)
    kept = 0
    for i in range(m):  # drop repeated roots
        if kept == 0 or out[i] - out[kept - 1] > 1e-12 * out[i]:
            out[kept] = out[i]
            kept += 1
    return kept


@jitable
def _solve_level(
    lo: float,
    hi: float,
    f_lo: float,
    f_hi: float,
    level: float,
    phase: NDArray[np.float64],
    const: float,
    delay: float,
    num: NDArray[np.float64],
    den: NDArray[np.float64],
) -> float:
    """The w in [lo, hi] [rad/s] with F(w) = level, F monotone there.

    Newton's method from the secant point, bisecting whenever a step leaves the bracket;
    then polished by Newton steps on the principal phase of L (Horner's scheme, no roots).
    """
    rising = f_hi > f_lo
    x = lo + (level - f_lo) / (f_hi - f_lo) * (hi - lo)
    if not lo < x < hi:
        x = 0.5 * (lo + hi)
    slope = -delay
    for _ in range(200):
        f, slope, _ = _phase(x, phase, const, delay)
        f -= level
        if f == 0.0:
            break
        if (f < 0.0) == rising:
            lo = x
        else:
            hi = x
        xn = x - f / slope
        if not lo < xn < hi:
            xn = 0.5 * (lo + hi)
        done = abs(xn - x) <= 4e-16 * x or hi - lo <= 4e-16 * hi
        x = xn
        if done:
            break
    for _ in range(2):
        r = _rational(num, den, x)
        xn = x - _wrapped(math.atan2(r.imag, r.real) - x * delay - level) / slope
        if lo <= xn <= hi:
            x = xn
    return x


@jitable
def _crossings_loop(
    num: NDArray[np.float64],
    den: NDArray[np.float64],
    delay: float,
    phase: NDArray[np.float64],
    const: float,
    start: int,
    end: float,
    stationary: NDArray[np.float64],
    last_gain: float,
    relevant: float,
    listing: bool,
    cap: int,
    w_out: NDArray[np.float64],
    mag_out: NDArray[np.float64],
    dir_out: NDArray[np.float64],
) -> tuple[int, int]:
    """The phase crossovers F(w) = (2k - 1) pi on (0, end], every k, into the outputs
    (frequency [rad/s], |L|, +1 where F rises); returns their number and how many lie
    below ``last_gain`` (all of them, also those not solved).

    F is monotone between its ``stationary`` points, so the levels between the values of
    F at two consecutive ones are crossed once each. At most ``cap`` are solved, the first;
    unless ``listing``, only those up to ``relevant`` (which must be a piece end) and the
    first beyond it.
    """
    ends = np.empty(stationary.size + 3)
    m = 0
    for w in stationary:
        if 0.0 < w < end:
            ends[m] = w
            m += 1
    for w in (last_gain, relevant):
        if 0.0 < w < end:
            ends[m] = w
            m += 1
    ends[m] = end
    _sort(ends, m + 1)
    ends = ends[: m + 1]
    # at w = 0+ the phase is J pi/2 exactly: on a level, the first piece leaves it
    lo, f_lo = 0.0, start * (0.5 * math.pi)
    sheet_lo = (start + 2) // 4  # the sheet s of a phase v: (2s - 1) pi <= v < (2s + 1) pi
    n, below, beyond_taken = 0, 0, False
    for j in range(ends.size):
        hi = ends[j]
        f_hi = _phase(hi, phase, const, delay)[0]
        sheet_hi = math.floor((f_hi + math.pi) / math.tau)
        if j == 0 and (start + 2) % 4 == 0 and f_hi < f_lo:
            sheet_lo -= 1
        count = abs(sheet_hi - sheet_lo)
        if hi <= last_gain:
            below += count
        take = count
        if not listing and hi > relevant:
            take = 1 if count > 0 and not beyond_taken else 0
            beyond_taken = beyond_taken or count > 0
        take = min(take, cap - n)
        x_lo, fx_lo = lo, f_lo
        for t in range(take):
            s = sheet_lo + 1 + t if sheet_hi > sheet_lo else sheet_lo - t
            level = (2.0 * s - 1.0) * math.pi
            x = _solve_level(x_lo, hi, fx_lo, f_hi, level, phase, const, delay, num, den)
            w_out[n] = x
            mag_out[n] = abs(_rational(num, den, x))
            dir_out[n] = 1.0 if sheet_hi > sheet_lo else -1.0
            n += 1
            x_lo, fx_lo = x, level
        lo, f_lo, sheet_lo = hi, f_hi, sheet_hi
    return n, below


#: Fields of a loop's result row: the decision (see _decide_loop), the crossings, the
#: smallest |1 + L|^2 and its w, and what the structure gives (see _analyse_rows)
_GM, _WPC, _HAS_GM, _ZERO, _PM, _WGC, _UNSTABLE, _MARGINAL, _STABLE, _DM = range(10)
_N_PHASE, _N_GAIN, _BEYOND, _RELEVANT, _MS_G, _MS_W = range(10, 16)
_W_LO, _W_HI, _W_RES, _C0, _H, _P_RHP, _FREE, _FAILED, _OPEN_STABLE, _OPEN_COUNT = range(16, 26)
_RESULT_SIZE = 26


@jitable
def _decide_loop(
    phase_w: NDArray[np.float64],
    phase_mag: NDArray[np.float64],
    phase_dir: NDArray[np.float64],
    n_phase: int,
    gain_w: NDArray[np.float64],
    n_gain: int,
    num: NDArray[np.float64],
    den: NDArray[np.float64],
    delay: float,
    n0: int,
    rel_degree: int,
    cancellations: int,
    c0: float,
    h: float,
    unstable_poles: int,
    delay_free_count: int,
    w_lo: float,
    beyond: bool,
    out: NDArray[np.float64],
) -> None:
    """python-control's selection of the margins, the exact-delay Nyquist verdict and the
    delay margin of one loop, from its listed phase and gain crossovers, into ``out``.

    Gain margin: the smallest |log GM|, then the smallest w, over w = 0 (L(0) finite and
    negative), the phase crossovers and the neutral limit 1/h (at w = inf); phase margin:
    the smallest |PM|. With a delay the Nyquist count is Z = P - 2 m + beta/pi, m the net
    number of sheet changes of arg(1 + L) along w > 0: its value at the band's low end w_lo
    plus the directions of the phase crossovers with |L| > 1; beta is the angle (0 or pi)
    of the low-frequency coefficient (or of 1 + L(0) without integrator). ``beyond``: |L| > 1
    past the listed phase crossovers, not counted. Without delay, the roots of the
    closed-loop polynomial count (``delay_free_count``).
    """
    neutral = rel_degree == 0 and delay > 0.0 and h > 0.0
    zero = n0 == 0 and c0 < 0.0
    has, gm, wpc, key = False, math.inf, math.nan, math.inf
    for i in range(-1, n_phase + 1):
        if i == -1:
            if not zero:
                continue
            g, w = -1.0 / c0, 0.0
        elif i == n_phase:
            if not neutral:
                continue
            g, w = 1.0 / h, math.inf
        else:
            g = 1.0 / phase_mag[i] if phase_mag[i] > 0.0 else math.inf
            w = phase_w[i]
        k = abs(math.log(g)) if g > 0.0 else math.inf
        if not has or k < key or (k == key and w < wpc):
            has, gm, wpc, key = True, g, w, k
    pm, wgc, dm = math.inf, math.nan, math.inf
    for i in range(n_gain):
        w = gain_w[i]
        r = -_rational(num, den, w) * cmath.exp(-1j * w * delay)
        p = _wrapped(math.atan2(r.imag, r.real))
        if abs(p) < abs(pm):
            pm, wgc = p, w
        dm = min(dm, (p % math.tau) / w)
    unbounded = neutral and h >= 1.0
    unstable = -1
    if unbounded:
        unstable = -1
    elif delay == 0.0:
        unstable = delay_free_count
    elif not beyond:
        if n0 >= 1:
            beta = 0.0 if c0 > 0.0 else math.pi
            alpha0 = beta - n0 * math.pi / 2.0
        else:
            beta = 0.0 if 1.0 + (c0 if n0 == 0 else 0.0) > 0.0 else math.pi
            alpha0 = beta
        f = 1.0 + _rational(num, den, w_lo) * cmath.exp(-1j * w_lo * delay)
        m = math.floor((alpha0 + _wrapped(math.atan2(f.imag, f.real) - alpha0)) / math.tau + 0.5)
        for i in range(n_phase):
            if phase_mag[i] > 1.0:
                m += int(phase_dir[i])
        unstable = unstable_poles - 2 * m + (1 if beta > 0.0 else 0)
    marginal = zero and abs(-c0 - 1.0) <= MARGINAL_TOLERANCE
    for i in range(n_phase):
        marginal = marginal or abs(phase_mag[i] - 1.0) <= MARGINAL_TOLERANCE
    stable = unstable == 0 and cancellations == 0 and not marginal and not unbounded
    if not stable or (rel_degree == 0 and h >= 1.0):
        dm = 0.0
    out[_GM], out[_WPC], out[_PM], out[_WGC], out[_DM] = gm, wpc, pm, wgc, dm
    out[_HAS_GM], out[_ZERO] = 1.0 if has else 0.0, 1.0 if zero else 0.0
    out[_UNSTABLE], out[_MARGINAL] = unstable, 1.0 if marginal else 0.0
    out[_STABLE] = 1.0 if stable else 0.0


@jitable
def _sensitivity_at(
    num: NDArray[np.float64], den: NDArray[np.float64], delay: float, w: float
) -> tuple[float, float, float]:
    """g = |1 + L(jw)|^2 [-], g' [s] and g'' [s^2] at w [rad/s].

    dL/dw = j (R' - d R) e^{-jwd} and d^2L/dw^2 = -(R'' - 2 d R' + d^2 R) e^{-jwd} with
    R = N/D, R' = (N' - R D')/D, R'' = (N'' - 2 R' D' - R D'')/D (derivatives in s, by
    Horner's scheme with derivatives).
    """
    s = 1j * w
    n0, n1, n2, d0, d1, d2 = 0j, 0j, 0j, 0j, 0j, 0j
    for c in num:
        n2, n1, n0 = n2 * s + n1, n1 * s + n0, n0 * s + c
    for c in den:
        d2, d1, d0 = d2 * s + d1, d1 * s + d0, d0 * s + c
    n2, d2 = 2.0 * n2, 2.0 * d2
    r = n0 / d0
    r1 = (n1 - r * d1) / d0
    r2 = (n2 - 2.0 * r1 * d1 - r * d2) / d0
    e = cmath.exp(-s * delay)
    one_l = 1.0 + r * e
    l1 = 1j * (r1 - delay * r) * e
    l2 = -(r2 - 2.0 * delay * r1 + delay * delay * r) * e
    g = one_l.real**2 + one_l.imag**2
    g1 = 2.0 * (one_l.real * l1.real + one_l.imag * l1.imag)
    g2 = 2.0 * (l1.real**2 + l1.imag**2 + one_l.real * l2.real + one_l.imag * l2.imag)
    return g, g1, g2


#: At most this many points sample a piece in the search for the smallest |1 + L|
_MOST_SAMPLES = 200
#: ... over at most this many phase crossovers beyond the listed ones
_MOST_TURNS = 100_000


@jitable
def _sensitivity_minimum_loop(
    num: NDArray[np.float64], den: NDArray[np.float64], delay: float, points: NDArray[np.float64]
) -> tuple[float, float]:
    """Smallest g = |1 + L(jw)|^2 [-] over [points[0], points[-1]] and its w [rad/s].

    ``points``: ascending, and between two consecutive ones |L| = rho is monotone and the
    phase turns at most once (the stationary points of the phase and of |L|, the gain and
    phase crossovers). g >= (1 - rho)^2 there, so a piece whose bound is not below the
    smallest g found cannot hold the minimum; the others are searched: 10 points (16 more
    a decade), then Newton's method on g' = 0 in each bracket where g' turns from negative
    to positive. Without delay ``points`` hold the stationary points of g as well.
    """
    n = points.size
    rho = np.empty(n)
    best_g, best_w = math.inf, math.nan
    for i in range(n):
        r = _rational(num, den, points[i])
        one_l = 1.0 + r * cmath.exp(-1j * points[i] * delay)
        g = one_l.real**2 + one_l.imag**2
        rho[i] = abs(r) - 1.0
        if g < best_g:
            best_g, best_w = g, points[i]
    xs = np.empty(_MOST_SAMPLES)
    slopes = np.empty(_MOST_SAMPLES)
    for i in range(n - 1):
        a, b = points[i], points[i + 1]
        bound = 0.0 if rho[i] * rho[i + 1] <= 0.0 else min(rho[i] ** 2, rho[i + 1] ** 2)
        if not bound < best_g:
            continue
        # 10 points, and 16 more a decade on a wide piece
        count = min(_MOST_SAMPLES, 10 + int(16.0 * math.log10(b / a)))
        for k in range(count):
            xs[k] = b if k == count - 1 else a * (b / a) ** (k / (count - 1.0))
            g, slopes[k], _ = _sensitivity_at(num, den, delay, xs[k])
            if g < best_g:
                best_g, best_w = g, xs[k]
        # a piece may hold two minima (near either end of a turn): refine each sampled one
        for k in range(count - 1):
            if not slopes[k] < 0.0 < slopes[k + 1]:
                continue
            lo, hi = xs[k], xs[k + 1]
            x = lo - slopes[k] * (hi - lo) / (slopes[k + 1] - slopes[k])
            for _ in range(60):
                g, d1, d2 = _sensitivity_at(num, den, delay, x)
                if g < best_g:
                    best_g, best_w = g, x
                if d1 == 0.0:
                    break
                if d1 < 0.0:
                    lo = x
                else:
                    hi = x
                xn = x - d1 / d2
                if not lo < xn < hi:
                    xn = 0.5 * (lo + hi)
                # near the minimum g' is rounding noise (about 1e-9 relative in w): stop at
                # 1e-10 relative; g is then exact to rounding, its error quadratic in w's
                if abs(xn - x) <= 1e-10 * x or hi - lo <= 1e-10 * hi:
                    g = _sensitivity_at(num, den, delay, xn)[0]
                    if g < best_g:
                        best_g, best_w = g, xn
                    break
                x = xn
    return best_g, best_w


@jitable
def _feature(f: float, lo: float, hi: float) -> tuple[float, float]:
    """The band's limits [rad/s] widened to a characteristic frequency f (if finite, > 0)."""
    if f > 0.0 and f < math.inf:
        f = min(max(f, 1.0 / FEATURE_LIMIT), FEATURE_LIMIT)
        return min(lo, f), max(hi, f)
    return lo, hi


@jitable
def _structure(
    num: NDArray[np.float64],
    den: NDArray[np.float64],
    delay: float,
    n0: int,
    rel_degree: int,
    eig: NDArray[np.complex128],
    trailing: NDArray[np.int64],
    res: NDArray[np.float64],
) -> tuple[NDArray[np.float64], float, int]:
    """What one loop's roots give: the phase terms and constant, J with F(0+) = J pi/2,
    and into ``res`` the band, c0, |L(j inf)|, the unstable poles, the delay-free count."""
    tz_num, tz_den = max(-n0, 0), max(n0, 0)
    zeros = _nonzero(eig[_ZEROS], num.size - tz_num - 1)
    poles = _nonzero(eig[_POLES], den.size - tz_den - 1)
    ratio = num[0] / den[0]
    h = abs(ratio) if rel_degree == 0 else 0.0
    c0 = num[num.size - tz_num - 1] / den[den.size - tz_den - 1]
    phase = np.empty((5, zeros.size + poles.size))
    turns = _phase_terms(zeros, poles, phase)
    negative = 1 if ratio < 0.0 else 0
    const = negative * math.pi - n0 * math.pi / 2.0 + math.pi * turns
    start = -n0 + 2 * negative + 2 * int(turns)
    # the analysed band: 1e-3 below and 1e2 above the loop's characteristic frequencies
    lo, hi = math.inf, -math.inf
    for r in zeros:
        lo, hi = _feature(abs(r), lo, hi)
    failed, p_rhp, p_open = False, 0, 0
    for r in poles:
        lo, hi = _feature(abs(r), lo, hi)
        failed = failed or abs(r.real) <= 1e-12 * abs(r)
        p_rhp += 1 if r.real > 0.0 else 0
        p_open += 1 if r.real >= 0.0 else 0
    if delay > 0.0:
        lo, hi = _feature(1.0 / delay, lo, hi)
    if n0 >= 1:
        lo, hi = _feature(abs(c0) ** (1.0 / n0), lo, hi)
    if rel_degree >= 1:
        lo, hi = _feature(abs(ratio) ** (1.0 / rel_degree), lo, hi)
    if lo == math.inf:
        lo, hi = 1.0, 1.0
    free = -1
    if delay == 0.0:
        free = -2 if trailing[_CLOSED] < 0 else trailing[_CLOSED]
        if trailing[_CLOSED] >= 0:
            for r in eig[_CLOSED]:
                free += 1 if r != 0.0 and r.real >= 0.0 else 0
    res[_W_LO], res[_W_HI] = lo * 1e-3, hi * 1e2
    res[_W_RES] = min(hi * 1e2, _RESOLVED_TURNS / delay) if delay > 0.0 else hi * 1e2
    res[_C0], res[_H], res[_P_RHP], res[_FREE] = c0, h, p_rhp, free
    res[_FAILED] = 1.0 if failed else 0.0
    res[_OPEN_STABLE] = 1.0 if n0 == 0 and p_open == 0 else 0.0
    res[_OPEN_COUNT] = 0 if n0 == 0 and p_open == 0 else p_open + n0
    return phase, const, start


def _analyse_rows(
    num: NDArray[np.float64],
    den: NDArray[np.float64],
    delay: NDArray[np.float64],
    n0: int,
    rel_degree: int,
    cancellations: int,
    eig: NDArray[np.complex128],
    trailing: NDArray[np.int64],
    gain_poly: NDArray[np.float64],
    listing: bool,
    sensitivity: bool,
    phase_w: NDArray[np.float64],
    phase_mag: NDArray[np.float64],
    phase_dir: NDArray[np.float64],
    gain_w: NDArray[np.float64],
    result: NDArray[np.float64],
) -> None:
    """Crossings, margins and verdict of each loop (row), and with ``sensitivity`` the
    smallest |1 + L|^2; see :func:`_structure`, :func:`_crossings_loop`,
    :func:`_decide_loop`, :func:`_sensitivity_minimum_loop`. ``eig``: the eigenvalues of
    the loops' companion blocks (:func:`_polynomials`). Writes the (n, .) outputs; numba
    compiles it."""
    cap = phase_w.shape[1]
    most = 0
    scratch = phase_w.shape[0] < num.shape[0]  # not listing: crossings in row 0
    for e in eig:
        most = max(most, e.shape[1])
    roots = np.empty(2 * most)
    for i in range(num.shape[0]):
        res = result[i]
        d = delay[i]
        phase, const, start = _structure(
            num[i], den[i], d, n0, rel_degree, eig[i], trailing[i], res
        )
        if res[_FAILED] == 1.0 or num[i, 0] == 0.0:
            continue
        n_gain = _gain_crossovers_loop(eig[i, _GAIN], gain_poly[i], num[i], den[i], gain_w[i])
        # the stationary points of the phase (Newton-polished on F') and of |L|
        stationary = np.empty(eig.shape[2])
        m = _positive_real(eig[i, _PHASE_RATE], roots)
        for k in range(m):
            w = math.sqrt(roots[k])
            x = w
            for _ in range(2):
                _, f1, f2 = _phase(x, phase, const, d)
                x -= f1 / f2
            stationary[k] = x if abs(x - w) <= 1e-3 * w else w
        last_gain = gain_w[i, n_gain - 1] if n_gain else -math.inf
        relevant = max(last_gain, 0.0)
        n_mag = _positive_real(eig[i, _MAGNITUDE_RATE], roots)
        for k in range(n_mag):
            roots[k] = math.sqrt(roots[k])
            relevant = max(relevant, roots[k])
        w_res = res[_W_RES]
        row = 0 if scratch else i
        n_phase, below = _crossings_loop(
            num[i], den[i], d, phase, const, start, w_res, stationary[:m], last_gain,
            relevant, listing, cap, phase_w[row], phase_mag[row], phase_dir[row],
        )  # fmt: skip
        beyond = d > 0.0 and n_gain > 0 and (last_gain > w_res or below >= _MAX_PHASE_CROSSOVERS)
        _decide_loop(
            phase_w[row], phase_mag[row], phase_dir[row], n_phase, gain_w[i], n_gain, num[i],
            den[i], d, n0, rel_degree, cancellations, res[_C0], res[_H], int(res[_P_RHP]),
            int(res[_FREE]), res[_W_LO], beyond, res,
        )  # fmt: skip
        res[_N_PHASE], res[_N_GAIN] = n_phase, n_gain
        res[_BEYOND], res[_RELEVANT] = 1.0 if beyond else 0.0, relevant
        if sensitivity:
            # with a delay, beyond the first phase crossover past ``relevant`` |L| moves
            # away from 1 (|1 + L| exceeds its value there, |1 - |L||) or towards its
            # limit (|1 + L| exceeds the limit w -> inf): the search ends there. Past the
            # listed ones, the crossovers up to there are solved for this search.
            w_lo, end = res[_W_LO], res[_W_HI]
            crossings = phase_w[row, :n_phase]
            if d > 0.0:
                end = min(end, w_res)
                beyond_listing = True
                for k in range(n_phase):
                    if phase_w[row, k] > relevant:
                        end = min(res[_W_HI], phase_w[row, k])
                        beyond_listing = False
                        break
                if beyond_listing:
                    more = np.empty((3, _MOST_TURNS))
                    n_more, _ = _crossings_loop(
                        num[i], den[i], d, phase, const, start, res[_W_HI], stationary[:m],
                        last_gain, relevant, False, _MOST_TURNS, more[0], more[1], more[2],
                    )  # fmt: skip
                    crossings = more[0, :n_more]
                    if n_more and crossings[-1] > relevant:
                        end = crossings[-1]
                    elif n_more == _MOST_TURNS:
                        end = crossings[-1]
                    else:
                        end = res[_W_HI]
            n_g = 0  # without delay: the stationary points of |1 + L|^2, exact
            if d == 0.0:
                n_g = _positive_real(eig[i, _SENSITIVITY_RATE], roots[n_mag:])
            for k in range(n_mag, n_mag + n_g):
                roots[k] = math.sqrt(roots[k])
            n_r = n_mag + n_g
            pts = np.empty(2 + m + n_r + n_gain + crossings.size)
            pts[0], pts[1] = w_lo, end
            at = _put(pts, 2, stationary[:m])
            at = _put(pts, at, roots[:n_r])
            _put(pts, _put(pts, at, gain_w[i, :n_gain]), crossings)
            kept = 0  # those in [w_lo, end], ascending, once each
            for w in pts:
                if w_lo <= w <= end:
                    pts[kept] = w
                    kept += 1
            _sort(pts, kept)
            unique = 0
            for k in range(kept):
                if unique == 0 or pts[k] > pts[unique - 1]:
                    pts[unique] = pts[k]
                    unique += 1
            res[_MS_G], res[_MS_W] = _sensitivity_minimum_loop(num[i], den[i], d, pts[:unique])


_analyse_rows_compiled = compiled(_analyse_rows)


@dataclass(frozen=True)
class _Analysis:
    """Outputs of :func:`_analyse` (internal): (n, .) arrays; ``result`` columns _GM ..."""

    phase_w: NDArray[np.float64]
    phase_mag: NDArray[np.float64]
    phase_dir: NDArray[np.float64]
    gain_w: NDArray[np.float64]
    result: NDArray[np.float64]


def _analyse(
    num: NDArray[np.float64],
    den: NDArray[np.float64],
    delay: NDArray[np.float64],
    n0: int,
    rel_degree: int,
    cancellations: int,
    *,
    listing: bool,
    sensitivity: bool,
    compiled_run: bool,
) -> _Analysis:
    """Analyse loops of one structure (rows of :class:`RationalLoop` coefficients): their
    companion blocks (:func:`_polynomials`), the eigenvalues of all of them in one numpy
    call, then :func:`_analyse_rows`; compiled if ``compiled_run``."""
    n = num.shape[0]
    deg_num, deg_den = num.shape[1] - 1, den.shape[1] - 1
    most = max(deg_num, deg_den)
    # the kinds asked for (the last two only without delay, the last only for Ms), and
    # the largest degree among them (see _polynomials)
    kinds = _CLOSED + (2 if sensitivity else 1) if np.any(delay == 0.0) else _CLOSED
    # zeros, poles, |N|^2 - |D|^2, den + num: at most ``most``; the phase rate:
    # deg N_z + deg D_z = deg_num + deg_den - |n0|; the rate of |L|: deg_num + deg_den - 1;
    # that of |1 + L|^2: 2 most - 1
    k = max(1, most, deg_num + deg_den - min(abs(n0), 1))
    if kinds > _SENSITIVITY_RATE:
        k = max(k, 2 * most - 1)
    blocks = np.zeros((n, _BLOCKS, k, k))
    gain = np.zeros((n, max(num.shape[1], den.shape[1]) + 1))
    trailing = np.zeros((n, _BLOCKS), dtype=np.int64)
    prepare: Callable[..., None] = _polynomials_rows
    run: Callable[..., None] = _analyse_rows
    if compiled_run and _polynomials_rows_compiled and _analyse_rows_compiled:
        prepare, run = _polynomials_rows_compiled, _analyse_rows_compiled
    with np.errstate(all="ignore"):
        prepare(num, den, delay, n0, gain, blocks, trailing)
    eig = np.zeros((n, _BLOCKS, k), dtype=complex)
    eig[:, :kinds] = np.linalg.eigvals(blocks[:, :kinds])
    cap = _MAX_PHASE_CROSSOVERS
    kept = n if listing else 1  # without the listing the crossings are scratch (row 0)
    out = _Analysis(
        np.full((kept, cap), math.nan),
        np.full((kept, cap), math.nan),
        np.full((kept, cap), math.nan),
        np.full((n, max(most, 1)), math.nan),
        np.full((n, _RESULT_SIZE), math.nan),
    )
    with np.errstate(all="ignore"):
        run(
            num, den, delay, n0, rel_degree, cancellations, eig, trailing, gain, listing,
            sensitivity, out.phase_w, out.phase_mag, out.phase_dir, out.gain_w, out.result,
        )  # fmt: skip
    return out


# ------------------------------------------------------------ one loop's Margins


def _assemble(
    loop: RationalLoop,
    phase_w: list[float],
    phase_dir: list[float],
    phase_mag: list[float],
    gain_w: list[float],
    res: NDArray[np.float64],
    sensitivity: tuple[float, float],
) -> Margins:
    """The Margins of one loop, with their explanations, from its crossings, the decision
    row ``res`` of :func:`_decide_loop` and the smallest |1 + L|^2 inside the band (both
    general paths end here)."""
    if res[_FREE] == -2:
        raise ModelError("the closed loop is ill-posed: 1 + L(inf) = 0")
    msgs: list[str] = []
    h = loop.high_frequency_gain
    neutral = loop.neutral
    # undefined values are math.nan itself: equal Margins compare equal
    gm, wpc, pm, wgc = (float(x) if x == x else math.nan for x in res[[_GM, _WPC, _PM, _WGC]])
    stable, dm, zero = bool(res[_STABLE]), float(res[_DM]), bool(res[_ZERO])
    unstable: int | None = int(res[_UNSTABLE]) if res[_UNSTABLE] >= 0 else None
    beyond = bool(res[_BEYOND])
    l0 = loop.low_frequency_coefficient() if loop.n0 == 0 else math.nan
    msgs += neutral_messages(h if neutral else 0.0, loop.delay)
    if loop.origin_cancellations:
        msgs.append(
            "a pole-zero cancellation at the origin between controller and plant leaves an "
            "uncontrolled mode at s = 0: not internally stable"
        )
    if not res[_HAS_GM]:
        msgs.append("gain margin infinite: the phase of L(jw) never reaches -180 deg")
    elif math.isinf(wpc):
        msgs.append(
            f"gain margin {gm:.6g} = 1/|L(j inf)| is the neutral-type limit, approached by "
            "phase crossovers as w -> inf"
        )
    if zero and wpc == 0.0:
        msgs.append(
            f"gain margin {gm:.6g} = 1/|L(0)| at w = 0, where L(0) = {l0:.6g} is on the "
            "negative real axis (python-control's convention)"
        )
    w_hi = float(res[_W_HI])
    if loop.delay > 0.0 and phase_w:
        last = phase_w[-1] if len(phase_w) >= _MAX_PHASE_CROSSOVERS else w_hi
        msgs.append(_listing_message(phase_w, w_hi, abs(loop.r1(last))))
    if not gain_w:
        msgs.append("phase margin infinite: |L(jw)| never crosses 1")
    if beyond and not (neutral and h >= 1.0):
        msgs.append(
            f"|L| > 1 beyond {_MAX_PHASE_CROSSOVERS} turns of the delay's phase: the "
            "Nyquist plot encircles -1 there again and again; not stable"
        )
    elif unstable is not None and unstable < 0:
        msgs.append("Nyquist count inconsistent (numerical); verdict: not stable")
    if res[_MARGINAL]:
        msgs.append("|L| = 1 at a phase crossover: closed-loop roots on the imaginary axis")
    if stable and gm < 1.0:
        gms = [1.0 / m if m > 0.0 else math.inf for m in ([-l0] if zero else []) + phase_mag]
        upper = [x for x in gms if x > 1.0] + ([1.0 / h] if neutral else [])
        msgs.append(
            f"conditionally stable: reducing the loop gain by the factor {gm:.4g} destabilises "
            "it; "
            + (
                f"it may increase by up to {min(upper):.4g}"
                if upper
                else "no phase crossover limits a gain increase"
            )
        )
    if unstable is not None and unstable > 0:
        msgs.append(
            f"closed loop unstable: {unstable} characteristic root(s) in the right half-plane"
        )
    if stable and loop.rel_degree == 0 and h >= 1.0:
        msgs.append(
            "delay margin 0: any delay makes this biproper loop neutral with |L(j inf)| >= 1"
        )
    elif stable and not gain_w:
        msgs.append("delay margin infinite: no gain crossover")
    ms, wms = _sensitivity_limits(loop, *sensitivity)
    if not stable:
        msgs.append("Ms of an unstable loop is not a robustness measure")
    return Margins(
        gain_margin=gm,
        phase_margin=pm,
        phase_crossover_frequency=wpc,
        gain_crossover_frequency=wgc,
        delay_margin=dm,
        max_sensitivity=ms,
        max_sensitivity_frequency=wms,
        stable=stable,
        neutral=neutral,
        high_frequency_gain=h,
        all_phase_crossovers=tuple(([0.0] if zero else []) + phase_w),
        all_gain_crossovers=tuple(gain_w),
        unstable_closed_loop_poles=unstable,
        messages=tuple(msgs),
    )


def _sensitivity_limits(loop: RationalLoop, g_min: float, w_min: float) -> tuple[float, float]:
    """Ms [-] and its frequency [rad/s] from the smallest |1 + L|^2 found inside the band
    and the limits w -> 0 (L(0) finite) and w -> inf."""
    ms = 1.0 / math.sqrt(g_min) if g_min > 0.0 else math.inf
    wms = w_min if w_min == w_min else math.nan
    h = loop.high_frequency_gain
    # supremum of 1/|1 + L| as w -> inf: L(j inf) rotates on the circle |L| = h with a delay
    l_inf = float(loop.num[0] / loop.den[0]) if loop.rel_degree == 0 else 0.0
    dist_inf = abs(1.0 - h) if loop.delay > 0.0 else abs(1.0 + l_inf)
    ms_inf = 1.0 / dist_inf if dist_inf > 0.0 else math.inf
    if ms_inf > ms:
        ms, wms = ms_inf, math.inf
    # ... and at w = 0 where L(0) is finite (a zero at the origin: L(0) = 0)
    if loop.n0 <= 0:
        l0 = loop.low_frequency_coefficient() if loop.n0 == 0 else 0.0
        dist_0 = abs(1.0 + l0)
        ms_0 = 1.0 / dist_0 if dist_0 > 0.0 else math.inf
        if ms_0 > ms:
            ms, wms = ms_0, 0.0
    return ms, wms


def _open_loop_margins(res: NDArray[np.float64]) -> Margins:
    """The Margins of a loop whose controller is identically zero."""
    return Margins(
        math.inf, math.inf, math.nan, math.nan, math.inf, 1.0, math.inf,
        bool(res[_OPEN_STABLE]), False, 0.0, (), (), int(res[_OPEN_COUNT]),
        ("the controller is identically zero: the loop is open",),
    )  # fmt: skip


def _analyse_one(loop: RationalLoop, sensitivity: bool) -> _Analysis:
    """:func:`_analyse` of one loop, every phase crossover listed; open-loop poles on the
    imaginary axis are refused."""
    an = _analyse(
        loop.num[None, :], loop.den[None, :], np.array([loop.delay]), loop.n0,
        loop.rel_degree, loop.origin_cancellations, listing=True, sensitivity=sensitivity,
        compiled_run=numba_available(),
    )  # fmt: skip
    if an.result[0, _FAILED] and np.any(loop.num):
        raise ModelError(
            "open-loop poles on the imaginary axis other than the origin are not supported"
        )
    return an


def _exact(loop: RationalLoop) -> Margins:
    """The margins of any rational loop with a delay, without a frequency grid
    (``method='exact'``; see :func:`_crossings_loop` and :func:`stability_margins`)."""
    an = _analyse_one(loop, sensitivity=True)
    res = an.result[0]
    if not np.any(loop.num):
        return _open_loop_margins(res)
    n_phase, n_gain = int(res[_N_PHASE]), int(res[_N_GAIN])
    return _assemble(
        loop,
        an.phase_w[0, :n_phase].tolist(),
        an.phase_dir[0, :n_phase].tolist(),
        an.phase_mag[0, :n_phase].tolist(),
        an.gain_w[0, :n_gain].tolist(),
        res,
        (float(res[_MS_G]), float(res[_MS_W])),
    )


# ------------------------------------------------------ the grid path (the reference)


def _grid(loop: RationalLoop, w_lo: float, w_hi: float, w_res: float) -> NDArray[np.float64]:
    decades = math.log10(w_hi / w_lo)
    parts = [np.logspace(math.log10(w_lo), math.log10(w_hi), math.ceil(100 * decades) + 1)]
    for p in (loop.num, loop.den):
        if p.size > 1:
            for r in _roots(p):
                wn = abs(r)
                if wn > 0.0 and abs(r.imag) > 0.0:
                    zeta = abs(r.real) / wn
                    if zeta < 0.5:
                        parts.append(wn * (1.0 + max(zeta, 1e-6) * np.linspace(-8.0, 8.0, 65)))
    step = math.pi / (8.0 * loop.delay) if loop.delay > 0.0 else math.inf
    if step < w_hi:  # (a delay so short that 1/d is beyond the band adds no points)
        parts.append(np.arange(step, w_res, step))
    w = np.unique(np.concatenate(parts))
    return w[(w >= w_lo) & (w <= w_hi)]


def _phase_crossovers(
    loop: RationalLoop, w: NDArray[np.float64], lr: NDArray[np.complex128]
) -> list[tuple[float, int]]:
    """(frequency, direction) of every crossing of an odd multiple of pi by arg L."""
    from scipy.optimize import brentq

    phr = np.unwrap(np.angle(lr))
    ph = phr - w * loop.delay
    sheet = np.floor((ph + math.pi) / math.tau)
    out: list[tuple[float, int]] = []
    for i in np.flatnonzero(np.diff(sheet)):
        s0, s1 = int(sheet[i]), int(sheet[i + 1])
        direction = 1 if s1 > s0 else -1
        ref, wa, wb = lr[i], float(w[i]), float(w[i + 1])
        if ref == 0.0:  # L = 0 at a zero on the imaginary axis: its phase jump is no crossing
            continue
        base = float(phr[i])

        for s in range(min(s0, s1) + 1, max(s0, s1) + 1):
            level = (2 * s - 1) * math.pi

            def f(x: float, level: float = level, ref: complex = ref, base: float = base) -> float:
                z = loop.r1(x) / ref
                return base + cmath.phase(z) - x * loop.delay - level

            fa, fb = f(wa), f(wb)
            if fa == 0.0:
                out.append((wa, direction))
            elif fa * fb < 0.0:
                out.append((brentq(f, wa, wb, xtol=1e-15 * wa, rtol=8.9e-16), direction))
    return out


def _grid_margins(loop: RationalLoop) -> Margins:
    """The margins of any rational loop with a delay on a frequency grid (``method='grid'``).

    The reference for the exact path: a logarithmic grid (100 points a decade over the
    band, a linear one resolving the delay's phase, 65 points at each lightly damped pole
    and zero) brackets every phase crossover, refined by ``brentq``; the minimum of
    |1 + L| is refined from the grid's local minima. The band, the gain crossovers, the
    selection of the margins and the verdict are those of the exact path.
    """
    an = _analyse_one(loop, sensitivity=False)
    res = an.result[0].copy()
    if not np.any(loop.num):
        return _open_loop_margins(res)
    w_lo, w_hi, w_res = float(res[_W_LO]), float(res[_W_HI]), float(res[_W_RES])
    w = _grid(loop, w_lo, w_hi, w_res)
    lr = loop.rational(w)
    n_res = int(np.searchsorted(w, w_res, side="right"))
    pcs = _phase_crossovers(loop, w[:n_res], lr[:n_res])[:_MAX_PHASE_CROSSOVERS]
    pc_w = [x for x, _ in pcs]
    pc_dir = [float(dirn) for _, dirn in pcs]
    pc_mag = [abs(loop.r1(x)) for x in pc_w]
    n_gain = int(res[_N_GAIN])
    gcs = an.gain_w[0, :n_gain].tolist()
    limit = pc_w[-1] if len(pc_w) >= _MAX_PHASE_CROSSOVERS else w_res
    beyond = loop.delay > 0.0 and bool(gcs) and gcs[-1] > limit
    with np.errstate(all="ignore"):
        _decide_loop(
            np.array([*pc_w, math.nan]), np.array([*pc_mag, math.nan]),
            np.array([*pc_dir, math.nan]), len(pc_w), an.gain_w[0], n_gain, loop.num,
            loop.den, loop.delay, loop.n0, loop.rel_degree, loop.origin_cancellations,
            res[_C0], res[_H], int(res[_P_RHP]), int(res[_FREE]), w_lo, beyond, res,
        )  # fmt: skip
        res[_BEYOND] = beyond
        # |1 + L|^2 = inf far from crossover: |S| = 0 there
        g = np.abs(1.0 + lr * np.exp(-1j * w * loop.delay)) ** 2
    return _assemble(loop, pc_w, pc_dir, pc_mag, gcs, res, _max_sensitivity_grid(loop, w, g))


def _max_sensitivity_grid(
    loop: RationalLoop, w: NDArray[np.float64], g: NDArray[np.float64]
) -> tuple[float, float]:
    """Refine the smallest local minima of g = |1 + L|^2 on the grid with a bounded
    optimiser: the smallest g found [-] and its w [rad/s]."""
    from scipy.optimize import brentq, minimize_scalar

    interior = np.flatnonzero((g[1:-1] <= g[:-2]) & (g[1:-1] <= g[2:])) + 1
    # a neutral loop has a local minimum per turn of the delay, all of similar depth, so
    # refine every grid minimum that is not clearly shallower than the deepest one
    # (vertex of the parabola through the three grid points estimates each minimum)
    h0, h2 = w[interior] - w[interior - 1], w[interior + 1] - w[interior]
    y0, y1, y2 = g[interior - 1], g[interior], g[interior + 1]
    with np.errstate(all="ignore"):
        alpha = (h0 * (y2 - y1) + h2 * (y0 - y1)) / (h0 * h2 * (h0 + h2))
        beta = ((y2 - y1) - alpha * h2**2) / h2
        est = np.where(alpha > 0.0, y1 - beta**2 / (4.0 * alpha), y1)
        est = np.where(np.isfinite(est), np.clip(est, 0.0, y1), y1)
    keep = est <= 1.02 * float(est.min()) + 1e-300 if est.size else est.astype(bool)
    cands = [int(i) for i in interior[keep][np.argsort(est[keep])][:64]]
    best_g, best_w = float(g.min()), float(w[int(np.argmin(g))])

    dnum = np.polyder(loop.num).tolist()
    dden = np.polyder(loop.den).tolist()
    den = loop.den.tolist()

    def obj(x: float) -> float:
        return abs(1.0 + loop.l1(x)) ** 2

    def dobj(x: float) -> float:
        # d|1 + L|^2/dw = 2 Re(conj(1 + L) dL/dw), dL/dw = j (R' - d R) e^{-j w d},
        # R' = N'/D - R D'/D
        s = 1j * x
        r = loop.r1(x)
        dr = (horner(dnum, s) - r * horner(dden, s)) / horner(den, s)
        e = cmath.exp(-s * loop.delay)
        dl = 1j * (dr - loop.delay * r) * e
        return 2.0 * ((1.0 + r * e).conjugate() * dl).real

    for i in cands:
        lo, hi = float(w[i - 1]), float(w[i + 1])
        r = minimize_scalar(obj, bounds=(lo, hi), method="bounded", options={"xatol": 1e-11 * hi})
        x, fx = float(r.x), float(r.fun)
        # the bounded optimiser stops at ~sqrt(eps) relative in w: polish on g' = 0
        step = 1e-6 * (hi - lo)
        a_, b_ = max(lo, x - step), min(hi, x + step)
        if dobj(a_) < 0.0 < dobj(b_):
            xp = brentq(dobj, a_, b_, xtol=1e-15 * b_, rtol=8.9e-16)
            if obj(xp) <= fx:
                x, fx = xp, obj(xp)
        if fx < best_g:
            best_g, best_w = fx, x
    return best_g, best_w


# ------------------------------------------------------------- many loops at once


@dataclass(frozen=True, repr=False)
class BatchMargins:
    """Stability margins of many loops of one controller and many plants (one entry each).

    The fields mean what they mean in :class:`Margins`, one array element per plant;
    undefined values are ``nan``.

    Parameters
    ----------
    gain_margin : ndarray of float
        Gain margins [-] (``inf``: no phase crossover).
    phase_margin : ndarray of float
        Phase margins [rad], in (-pi, pi] (``inf``: no gain crossover).
    phase_crossover_frequency, gain_crossover_frequency : ndarray of float
        Frequencies of the selected margins [rad/s].
    delay_margin : ndarray of float
        Delay margins [s] (0 for an unstable loop).
    stable : ndarray of bool
        Closed-loop stability with the exact delay.
    neutral : ndarray of bool
        Neutral-type loops (biproper and delayed).
    high_frequency_gain : ndarray of float
        lim_{w -> inf} |L(jw)| [-].
    unstable_closed_loop_poles : ndarray of int
        Closed-loop roots in the right half-plane; -1 where :class:`Margins` says ``None``
        (infinitely many, or too many to count).
    failed : ndarray of bool
        Loops that could not be analysed (an open-loop pole on the imaginary axis other
        than the origin, or an ill-posed delay-free closed loop); their values are ``nan``
        and ``stable`` is False.
    """

    gain_margin: NDArray[np.float64]
    phase_margin: NDArray[np.float64]
    phase_crossover_frequency: NDArray[np.float64]
    gain_crossover_frequency: NDArray[np.float64]
    delay_margin: NDArray[np.float64]
    stable: NDArray[np.bool_]
    neutral: NDArray[np.bool_]
    high_frequency_gain: NDArray[np.float64]
    unstable_closed_loop_poles: NDArray[np.int64]
    failed: NDArray[np.bool_]

    def __len__(self) -> int:
        return int(self.gain_margin.size)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({len(self)} loops, {int(np.sum(self.stable))} stable)"

    @property
    def phase_margin_deg(self) -> NDArray[np.float64]:
        """Phase margins [deg]."""
        return np.degrees(self.phase_margin)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready lists (the phase margin in degrees as ``phase_margin_deg``); infinite
        or undefined values become ``None``, and so does a count of -1."""

        def floats(x: NDArray[np.float64]) -> list[float | None]:
            return [float(v) if math.isfinite(v) else None for v in x.tolist()]

        return {
            "gain_margin": floats(self.gain_margin),
            "phase_margin_deg": floats(self.phase_margin_deg),
            "phase_crossover_frequency": floats(self.phase_crossover_frequency),
            "gain_crossover_frequency": floats(self.gain_crossover_frequency),
            "delay_margin": floats(self.delay_margin),
            "stable": self.stable.tolist(),
            "neutral": self.neutral.tolist(),
            "high_frequency_gain": floats(self.high_frequency_gain),
            "unstable_closed_loop_poles": [
                None if c < 0 else int(c) for c in self.unstable_closed_loop_poles.tolist()
            ],
            "failed": self.failed.tolist(),
        }


#: Loops analysed together in a batch (bounds the memory: 4 kB a loop of order 4)
_CHUNK = 4096


def _batch_results(
    num: NDArray[np.float64],
    den: NDArray[np.float64],
    delay: NDArray[np.float64],
    n0: int,
    rel_degree: int,
    cancellations: int,
    threads: int,
    compiled_run: bool,
) -> NDArray[np.float64]:
    """The result rows (_GM ...) of loops of one structure, in chunks of :data:`_CHUNK`,
    compiled: the chunks on ``threads`` threads (the compiled code and LAPACK release the
    GIL)."""

    def chunk(a: int) -> NDArray[np.float64]:
        b = a + _CHUNK
        return _analyse(
            num[a:b], den[a:b], delay[a:b], n0, rel_degree, cancellations,
            listing=False, sensitivity=False, compiled_run=compiled_run,
        ).result  # fmt: skip

    starts = range(0, num.shape[0], _CHUNK)
    if threads <= 1 or len(starts) == 1 or not compiled_run:
        return np.concatenate([chunk(a) for a in starts])
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=threads) as pool:
        return np.concatenate(list(pool.map(chunk, starts)))


def _leading_zeros(p: NDArray[np.float64]) -> NDArray[np.int64]:
    nz = p != 0.0
    return np.where(np.any(nz, axis=1), np.argmax(nz, axis=1), p.shape[1]).astype(np.int64)


def batch_stability_margins(
    numerators: ArrayLike,
    denominators: ArrayLike,
    controller: ControllerLike,
    delays: ArrayLike = 0.0,
    *,
    threads: int | None = None,
    backend: str = "auto",
) -> BatchMargins:
    """Gain, phase and delay margins and the stability verdict of many plants at once.

    The loops C(s) N_i(s)/D_i(s) e^{-d_i s} of one controller and many rational plants,
    each with the exact delay, as :func:`stability_margins` with ``method='exact'`` gives
    them (the same margins, crossover frequencies and verdict), computed for all plants
    together.

    Parameters
    ----------
    numerators, denominators : array_like, shape (n, k) and (n, m)
        Plant coefficients in descending powers of s, one plant per row [m/rad]; leading
        zeros are allowed (plants of lower degree).
    controller : ControllerGains, control.TransferFunction or control.StateSpace
        The controller [rad/m] (as :func:`stability_margins`; the plant comes first, as
        there).
    delays : array_like, shape (n,) or float
        Plant delays d_i [s], 0 <= d_i <= 1e4.
    threads : int, optional
        Threads for the compiled analysis (default: the CPUs this process may use); the
        interpreted one runs on one.
    backend : {'auto', 'numba', 'python'}
        The analysis compiled by numba or interpreted: the same functions and the same
        margins to rounding. ``'auto'`` compiles from :data:`MIN_COMPILED_LOOPS` plants on
        (below that the interpreted run is quicker than a first compile) when numba is
        installed.

    Returns
    -------
    BatchMargins
        Arrays of margins [-], [rad], [s], crossover frequencies [rad/s] and verdicts.

    Raises
    ------
    InputError
        Coefficients or delays that are not finite or out of range, shapes that do not
        match, a controller gain above 1e12 in magnitude, an unknown ``backend`` or
        ``'numba'`` without numba installed.
    ModelError
        A plant whose loop is improper, or whose denominator is identically zero.

    Notes
    -----
    The plants are grouped by structure (degrees and factors s); each group is analysed
    in one pass of vectorised polynomial roots and root finding (see the module notes).
    Only the phase crossovers that can set the gain margin or the Nyquist count are
    computed: those up to the last stationary point of |L| or the last gain crossover,
    and the first one beyond. Messages and the maximum sensitivity are those of
    :func:`stability_margins`, for one loop.

    Examples
    --------
    PD (Kadam & Tiwari Table II, A_m = 2) on three IPDT plants K e^{-ds}/s, the first the
    paper's (1.988571 by the closed forms of :func:`stability_margins`, the printed A_m = 2
    rounded to four digits in Kp):

    >>> from auvdepth import ControllerGains
    >>> m = batch_stability_margins(
    ...     [[1.47], [1.2], [2.5]], [[1.0, 0.0]] * 3, ControllerGains(kp=0.2236, kd=0.3401),
    ...     [0.5, 0.6, 0.5])
    >>> m.gain_margin.round(6).tolist(), m.stable.tolist()
    ([1.988571, 2.429503, 1.16928], [True, True, True])
    """
    if isinstance(numerators, ControllerGains) or is_control_system(numerators):
        raise InputError(
            "batch_stability_margins takes the plants first: (numerators, denominators, "
            "controller, delays)"
        )
    cn, cd = _controller_polynomials(controller)
    if isinstance(controller, ControllerGains):
        for name in ("kp", "ki", "kd"):
            CONTROLLER_GAIN.check(name, getattr(controller, name))
    pn = np.asarray(numerators, dtype=float)
    pd = np.asarray(denominators, dtype=float)
    if pn.ndim != 2 or pd.ndim != 2 or pn.shape[0] != pd.shape[0] or 0 in pn.shape + pd.shape:
        raise InputError(
            "numerators and denominators must be 2-D arrays of coefficients, one plant a "
            f"row, with as many rows; got shapes {pn.shape} and {pd.shape}"
        )
    n = pn.shape[0]
    if not (np.all(np.isfinite(pn)) and np.all(np.isfinite(pd))):
        raise InputError("plant coefficients must be finite")
    d = np.asarray(delays, dtype=float)
    if d.ndim > 1 or (d.ndim == 1 and d.size != n):
        raise InputError(f"delays must be a number or one per plant ({n}), got shape {d.shape}")
    d = np.broadcast_to(d, (n,)).astype(float)
    if not np.all(np.isfinite(d) & (d >= 0.0) & (d <= DELAY.high)):
        raise InputError(f"delays must be in 0 .. {DELAY.high:g} s (finite)")
    chosen = check_backend(backend, "python")
    compiled_run = chosen == "numba" and (backend == "numba" or n >= MIN_COMPILED_LOOPS)
    if threads is None:
        threads = default_threads()
    elif isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise InputError(f"threads must be a positive integer, got {threads!r}")
    out = {
        "gain_margin": np.full(n, math.nan),
        "phase_margin": np.full(n, math.nan),
        "phase_crossover_frequency": np.full(n, math.nan),
        "gain_crossover_frequency": np.full(n, math.nan),
        "delay_margin": np.full(n, math.nan),
        "stable": np.zeros(n, dtype=bool),
        "neutral": np.zeros(n, dtype=bool),
        "high_frequency_gain": np.full(n, math.nan),
        "unstable_closed_loop_poles": np.full(n, -1, dtype=np.int64),
        "failed": np.ones(n, dtype=bool),
    }
    # the structure of each row: its leading and trailing zeros, as one integer
    width = max(pn.shape[1], pd.shape[1]) + 1
    signature = _leading_zeros(pn)
    for part in (_leading_zeros(pd), _leading_zeros(pn[:, ::-1]), _leading_zeros(pd[:, ::-1])):
        signature = signature * width + part
    keys, which = np.unique(signature, return_inverse=True)
    groups = []
    for key in keys.tolist():
        digits = []
        for _ in range(4):
            key, digit = divmod(key, width)
            digits.append(digit)
        groups.append(digits[::-1])
    with np.errstate(all="ignore"):
        for g, (lz_n, lz_d, _, _) in enumerate(groups):
            rows = np.flatnonzero(which.reshape(-1) == g)
            if lz_d == pd.shape[1]:
                raise ModelError("denominator of a transfer function is identically zero")
            rep_num = pn[rows[0], lz_n:] if lz_n < pn.shape[1] else np.array([0.0])
            rep = rational_loop((cn, cd), TransferFunctionModel(rep_num, pd[rows[0], lz_d:]))
            # the rows of the group: the same products, cut where rational_loop cut the first
            num = polynomial_products(cn, pn[rows, lz_n:])
            den = polynomial_products(cd, pd[rows, lz_d:])
            off_n = int(np.flatnonzero(num[0])[0]) if np.any(rep.num) else 0
            off_d = int(np.flatnonzero(den[0])[0])
            num = (
                num[:, off_n : off_n + rep.num.size]
                if np.any(rep.num)
                else np.zeros((rows.size, 1))
            )
            den = den[:, off_d : off_d + rep.den.size]
            res = _batch_results(
                num,
                den,
                d[rows],
                rep.n0,
                rep.rel_degree,
                rep.origin_cancellations,
                threads,
                compiled_run,
            )
            h = res[:, _H]
            out["high_frequency_gain"][rows] = h
            out["neutral"][rows] = (rep.rel_degree == 0) & (d[rows] > 0.0) & (h > 0.0)
            if not np.any(rep.num):  # a zero controller: the loop is open
                for name in ("gain_margin", "phase_margin", "delay_margin"):
                    out[name][rows] = math.inf
                out["stable"][rows] = res[:, _OPEN_STABLE] == 1.0
                out["unstable_closed_loop_poles"][rows] = res[:, _OPEN_COUNT]
                out["failed"][rows] = False
                continue
            ok = (res[:, _FAILED] == 0.0) & (res[:, _FREE] != -2)
            res, rows = res[ok], rows[ok]
            for name, col in (
                ("gain_margin", _GM), ("phase_margin", _PM), ("phase_crossover_frequency", _WPC),
                ("gain_crossover_frequency", _WGC), ("delay_margin", _DM),
            ):  # fmt: skip
                out[name][rows] = res[:, col]
            out["stable"][rows] = res[:, _STABLE] == 1.0
            out["unstable_closed_loop_poles"][rows] = res[:, _UNSTABLE]
            out["failed"][rows] = False
    return BatchMargins(**out)


# ------------------------------------------------------------------------- public API


def stability_margins(
    plant: PlantLike, controller: ControllerLike, *, method: str = "auto"
) -> Margins:
    """Gain, phase and delay margins, Ms and the stability verdict, with the exact delay.

    Parameters
    ----------
    plant : IPDTModel, TransferFunctionModel, LinearModel or python-control system
        The process with its delay (a rational model may have poles at the origin; a
        python-control system has no delay: attach one with
        :func:`auvdepth.models.interop.from_control`).
    controller : ControllerGains, control.TransferFunction or control.StateSpace
        Parallel P/PI/PD/PID gains, optional derivative filter, or any SISO
        continuous-time python-control controller (improper allowed if C P is proper).
    method : {'auto', 'exact', 'grid'}
        ``'auto'`` uses closed forms for P/PD on an IPDT model (stable loops) and the exact
        general path otherwise; ``'exact'`` forces the exact general path (polynomial
        roots and monotone brackets, no frequency grid); ``'grid'`` the reference path,
        which brackets the crossings on a dense frequency grid (slower, for checking).

    Returns
    -------
    Margins
        Margins [-], [rad], [s], crossover frequencies [rad/s], verdict and explanations.

    Raises
    ------
    InputError
        A ControllerGains gain of magnitude above 1e12
        (:data:`~auvdepth.validation.CONTROLLER_GAIN`), an unknown ``method``.

    Notes
    -----
    For PD on Kadam & Tiwari's IPDT model (eqs. (18)-(19)), |L(jw)| -> K*Kd as w -> inf, so
    the gain margin is below 1/(K*Kd) for every Kp, and the loop is stable only if
    K*Kd < 1 (neutral delay system).

    The exact general path: the gain crossovers are the real roots of the polynomial
    |N(jw)|^2 - |D(jw)|^2 in w^2 (the delay does not change |L|); the phase of L is
    continuous and its derivative rational in w^2, so the stationary points of the phase
    are polynomial roots too, between them the phase is monotone, and each phase
    crossover (-180 deg + k 360 deg, every k) is bracketed there and found by Newton's
    method with bisection; the maximum sensitivity is searched only where the bound
    |1 + L| >= |1 - |L|| allows it to be.

    Gain and phase margins and their crossovers follow python-control's
    ``stability_margins`` (w = 0 included); Ms is the true supremum, which python-control's
    ``sm`` is not always (see :class:`Margins`).

    Examples
    --------
    >>> from auvdepth import ControllerGains, IPDTModel
    >>> m = stability_margins(IPDTModel(gain=1.0, dead_time=1.0), ControllerGains(kp=1.0))
    >>> round(m.gain_margin, 12), round(m.phase_margin_deg, 6), m.stable
    (1.570796326795, 32.70422, True)

    A python-control plant; where L(0) is finite and negative, w = 0 is a phase crossover,
    as in python-control (P = 1/(s - 1), Kp = 2: reducing the gain below half destabilises):

    >>> import control
    >>> m = stability_margins(control.tf([1.0], [1.0, -1.0]), ControllerGains(kp=2.0))
    >>> m.gain_margin, m.phase_crossover_frequency, round(m.phase_margin_deg, 9), m.stable
    (0.5, 0.0, 60.0, True)
    """
    gains = _controller_polynomials(controller)
    if isinstance(controller, ControllerGains):
        for name in ("kp", "ki", "kd"):
            CONTROLLER_GAIN.check(name, getattr(controller, name))
    process = _analysed_plant(plant)
    if method not in ("auto", "exact", "grid"):
        raise InputError(f"method must be 'auto', 'exact' or 'grid', got {method!r}")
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
    loop = rational_loop(gains, process)
    return _grid_margins(loop) if method == "grid" else _exact(loop)


def closed_loop_stable(plant: PlantLike, controller: ControllerLike) -> bool:
    """True if the closed loop with the exact delay is (internally, exponentially) stable.

    Parameters
    ----------
    plant : IPDTModel, TransferFunctionModel, LinearModel or python-control system
        Process with its delay.
    controller : ControllerGains, control.TransferFunction or control.StateSpace
        Controller gains or a SISO continuous-time python-control controller.

    Returns
    -------
    bool
        The verdict of :func:`stability_margins` (Nyquist with the exact delay, plus the
        neutral-type condition |L(j inf)| < 1).

    Examples
    --------
    >>> from auvdepth import ControllerGains, IPDTModel
    >>> closed_loop_stable(IPDTModel(1.47, 0.5), ControllerGains(kp=0.2, kd=1.0))
    False
    """
    return stability_margins(plant, controller).stable


def margin_warnings(
    margins: Margins,
    gain_margin: float = COMMON_GAIN_MARGIN,
    phase_margin: float = COMMON_PHASE_MARGIN,
    max_sensitivity: float = COMMON_MAX_SENSITIVITY,
) -> tuple[str, ...]:
    """Where margins fall short of common robustness bounds, one sentence each.

    Parameters
    ----------
    margins : Margins
        From :func:`stability_margins`.
    gain_margin : float
        Smallest acceptable gain margin [-] (default 2). A gain margin below 1 is the
        factor of a gain reduction that destabilises the loop (a conditionally stable loop,
        e.g. an open-loop unstable one): then 1/GM is held to this bound.
    phase_margin : float
        Smallest acceptable phase margin [rad] (default 30 deg).
    max_sensitivity : float
        Largest acceptable maximum sensitivity Ms [-] (default 2).

    Returns
    -------
    tuple of str
        Empty when every bound is met; an unstable loop gives one sentence only. A margin
        within a relative 1e-9 of its bound meets it (a design for GM = 2 exactly).

    Notes
    -----
    The defaults are the usual limits of a robust loop: gain margin 2 to 5, phase margin
    30 to 60 deg, Ms 1.2 to 2 (Åström & Hägglund, *Advanced PID Control*, ISA 2006, on
    robustness; Åström & Murray, *Feedback Systems*, 2008, on stability margins).

    Examples
    --------
    >>> from auvdepth import ControllerGains, IPDTModel
    >>> m = stability_margins(IPDTModel(1.47, 0.5), ControllerGains(kp=0.2236, kd=0.3401))
    >>> margin_warnings(m)
    ('gain margin 1.989 is below 2', 'maximum sensitivity Ms 2.012 is above 2')
    """
    if not margins.stable:
        return ("the closed loop is unstable",)
    out = []
    slack = 1.0 - 1e-9
    gm = margins.gain_margin
    if 0.0 < gm < 1.0:  # the nearest instability is a gain reduction
        if 1.0 / gm < gain_margin * slack:
            out.append(
                f"gain margin {gm:.4g} is above 1/{gain_margin:g} (a gain reduction by the "
                f"factor {1.0 / gm:.4g} destabilises the loop)"
            )
    elif gm < gain_margin * slack:
        out.append(f"gain margin {gm:.4g} is below {gain_margin:g}")
    if margins.phase_margin < phase_margin * slack:
        out.append(
            f"phase margin {margins.phase_margin_deg:.4g} deg is below "
            f"{math.degrees(phase_margin):g} deg"
        )
    if margins.max_sensitivity * slack > max_sensitivity:
        out.append(
            f"maximum sensitivity Ms {margins.max_sensitivity:.4g} is above {max_sensitivity:g}"
        )
    return tuple(out)
