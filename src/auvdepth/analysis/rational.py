"""Rational loop model L(s) = N(s)/D(s) e^{-d s} of controller times plant (internal).

:func:`_rational_loop` multiplies the controller's and the plant's polynomials, removes the
common factors s and records what that cancelled; :class:`_Loop` evaluates the product with
its exact delay. Used by :mod:`auvdepth.analysis.frequency` and :mod:`auvdepth.analysis.grid`.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from auvdepth.errors import ModelError
from auvdepth.models.ipdt import IPDTModel
from auvdepth.models.transfer import TransferFunctionModel

_TWO_PI = 2.0 * math.pi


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


def _horner(coeffs: list[float], s: complex) -> complex:
    """Polynomial (descending coefficients) at one complex point."""
    v = 0j
    for c in coeffs:
        v = v * s + c
    return v


def _trailing_zeros(p: NDArray[np.float64]) -> int:
    nz = np.flatnonzero(p)
    return 0 if nz.size == 0 else int(p.size - 1 - nz[-1])


def _wrap(x: float) -> float:
    """Angle wrapped into (-pi, pi]."""
    y = math.remainder(x, _TWO_PI)
    return math.pi if y == -math.pi else y


@dataclass(frozen=True)
class _Loop:
    """L(s) = num(s)/den(s) e^{-delay s}, common factors s removed (internal)."""

    num: NDArray[np.float64]
    den: NDArray[np.float64]
    delay: float
    n0: int  # poles at the origin minus zeros at the origin
    origin_cancellations: int
    rel_degree: int

    @property
    def high_frequency_gain(self) -> float:
        return abs(self.num[0] / self.den[0]) if self.rel_degree == 0 else 0.0

    @property
    def neutral(self) -> bool:
        return self.rel_degree == 0 and self.delay > 0.0 and self.high_frequency_gain > 0.0

    def low_frequency_coefficient(self) -> float:
        """c0 of L ~ c0 s^{-n0} as s -> 0."""
        n = self.num[: self.num.size - _trailing_zeros(self.num)]
        d = self.den[: self.den.size - _trailing_zeros(self.den)]
        return float(n[-1] / d[-1])

    def rational(self, w: NDArray[np.float64]) -> NDArray[np.complex128]:
        """N(jw)/D(jw) on an array of frequencies [rad/s]."""
        s = 1j * np.asarray(w, dtype=float)
        return np.asarray(np.polyval(self.num, s) / np.polyval(self.den, s), dtype=np.complex128)

    def r1(self, w: float) -> complex:
        """N(jw)/D(jw) at one frequency (Horner on Python complex numbers: fast)."""
        s = 1j * w
        return _horner(self.num.tolist(), s) / _horner(self.den.tolist(), s)

    def l1(self, w: float) -> complex:
        """L(jw) = N(jw)/D(jw) e^{-jwd} at one frequency."""
        return self.r1(w) * cmath.exp(-1j * w * self.delay)


def _rational_loop(
    controller: tuple[NDArray[np.float64], NDArray[np.float64]],
    plant: IPDTModel | TransferFunctionModel,
) -> _Loop:
    """The loop of a controller's (numerator, denominator) and a plant (may be improper:
    then a ModelError says so)."""
    cn, cd = controller
    if isinstance(plant, IPDTModel):
        pn, pd, delay = np.array([plant.gain]), np.array([1.0, 0.0]), plant.dead_time
    else:
        pn, pd, delay = plant.num, plant.den, plant.input_delay
    cancel = min(_trailing_zeros(cn), _trailing_zeros(pd)) + min(
        _trailing_zeros(pn), _trailing_zeros(cd)
    )
    if np.any(pn) and np.any(pd):
        cancel += min(_trailing_zeros(pn), _trailing_zeros(pd))
    num = np.polymul(cn, pn)
    den = np.polymul(cd, pd)
    if not np.any(num):
        num = np.array([0.0])
    else:
        k = min(_trailing_zeros(num), _trailing_zeros(den))
        num, den = num[: num.size - k], den[: den.size - k]
        num = num[np.flatnonzero(num)[0] :]
    den = den[np.flatnonzero(den)[0] :]
    rel = den.size - num.size
    if np.any(num) and rel < 0:
        raise ModelError(
            "the loop transfer function C(s) P(s) is improper (an ideal derivative on a "
            "biproper plant); filter the derivative (ControllerGains with "
            "derivative_filter_time > 0)"
        )
    n0 = _trailing_zeros(den) - (_trailing_zeros(num) if np.any(num) else 0)
    return _Loop(num, den, float(delay), n0, cancel, max(rel, 0))
