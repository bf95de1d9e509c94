"""The result of the loop analysis, :class:`Margins`, and the wording of its messages.

Re-exported by :mod:`auvdepth.analysis.frequency`, the public home of :class:`Margins`; the limits
and explanations here are shared by both margin paths (the IPDT closed forms in
:mod:`auvdepth.analysis.frequency` and the general grid path in :mod:`auvdepth.analysis.grid`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

#: relative tolerance below which |L| = 1 at a phase crossover counts as marginal
_MARGINAL = 1e-10
#: at most this many phase crossovers of a delayed loop are computed and listed
_MAX_PHASE_CROSSOVERS = 100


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


def _neutral_messages(h: float, delay: float) -> list[str]:
    """Explanations for a neutral loop, |L(j inf)| = h > 0 with a delay (else empty)."""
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
