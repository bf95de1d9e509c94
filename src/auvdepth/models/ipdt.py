"""Integrating-plus-dead-time (IPDT) process models, P(s) = K e^{-d s} / s.

Kadam & Tiwari approximate the depth transfer function by such a model (eq. (18),
Fig. 2): K = 1.47, d = 0.5 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from auvdepth.errors import InputError, ModelError
from auvdepth.models.transfer import (
    TransferFunctionModel,
    pade_delay,
    split_integrator,
    step_response,
)
from auvdepth.validation import DELAY, INTEGRATING_GAIN, TIME_SPAN

if TYPE_CHECKING:
    import control

__all__ = [
    "IDENTIFICATION_METHODS",
    "PAPER_IPDT",
    "IPDTFit",
    "IPDTModel",
    "evaluate_fit",
    "identify",
]


@dataclass(frozen=True)
class IPDTModel:
    """An integrating process with dead time, P(s) = K e^{-d s} / s.

    Parameters
    ----------
    gain : float
        Integrating gain K [m/(s rad)]: depth rate per stern-plane angle.
    dead_time : float
        Dead time d [s].
    label : str
        Where the model comes from (e.g. ``'paper eq. (18)'`` or an identification method).

    Raises
    ------
    InputError
        K outside [1e-6, 1e6] m/(s rad) (:data:`~auvdepth.validation.INTEGRATING_GAIN`),
        d outside [0, 1e4] s (:data:`~auvdepth.validation.DELAY`).

    Examples
    --------
    >>> p = IPDTModel(gain=1.47, dead_time=0.5)
    >>> abs(p.frequency_response(1.0))
    1.47
    """

    gain: float
    dead_time: float
    label: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "gain", INTEGRATING_GAIN.check("gain K", self.gain))
        object.__setattr__(self, "dead_time", DELAY.check("dead time d", self.dead_time))

    def frequency_response(self, omega: ArrayLike) -> NDArray[np.complex128] | complex:
        """P(j omega) including the exact delay, for ``omega`` [rad/s] > 0."""
        w = np.asarray(omega, dtype=float)
        p = self.gain * np.exp(-1j * w * self.dead_time) / (1j * w)
        return complex(p) if p.ndim == 0 else p

    def step_response(self, t: ArrayLike) -> NDArray[np.float64]:
        """Open-loop unit-step response K max(t - d, 0) [m per rad] at times ``t`` [s]."""
        tt = np.asarray(t, dtype=float)
        return self.gain * np.maximum(tt - self.dead_time, 0.0)

    def to_control(self, pade_order: int | None = None) -> control.TransferFunction:
        """The integrator K/s as a python-control ``TransferFunction``.

        Parameters
        ----------
        pade_order : int, optional
            If given, the result is multiplied by python-control's Padé approximation of
            e^{-d s} of this order (:func:`auvdepth.models.transfer.pade_delay`).

        Returns
        -------
        control.TransferFunction
            K/s [m/(s rad)]. Without ``pade_order`` the dead time is not in it:
            python-control has no exact continuous-time delay, so it stays explicit as
            :attr:`dead_time` [s] (convert back with
            ``auvdepth.models.interop.from_control(sys, dead_time=model.dead_time)``, which gives
            the equivalent :class:`~auvdepth.models.transfer.TransferFunctionModel`).

        Examples
        --------
        >>> p = IPDTModel(gain=1.47, dead_time=0.5)
        >>> sys = p.to_control()
        >>> sys.num[0][0].tolist(), sys.den[0][0].tolist(), p.dead_time
        ([1.47], [1.0, 0.0], 0.5)
        """
        import control

        rational = control.tf([self.gain], [1.0, 0.0])
        if pade_order is None:
            return rational
        return rational * pade_delay(self.dead_time, pade_order)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary: ``gain``, ``dead_time``, ``label``."""
        return {"gain": self.gain, "dead_time": self.dead_time, "label": self.label}


#: The paper's IPDT model, Kadam & Tiwari eq. (18): K = 1.47, d = 0.5 s.
PAPER_IPDT = IPDTModel(gain=1.47, dead_time=0.5, label="Kadam & Tiwari eq. (18)")


#: Identification methods accepted by :func:`identify`, with a one-line description.
IDENTIFICATION_METHODS: dict[str, str] = {
    "ramp-asymptote": "exact: K = N(0)/D'(0), d = the lag of the step response's ramp "
    "asymptote K (t - d), from the transfer function's first moments",
    "least-squares": "K and d minimising the squared error of the open-loop step response "
    "over the window",
    "frequency": "K and d matching magnitude and phase at the frequency where the "
    "model's phase reaches -180 deg (the same ultimate point)",
    "paper": "the paper's eq. (18), K = 1.47, d = 0.5 s, evaluated against the model",
}

_MIN_SAMPLES = 20


@dataclass(frozen=True)
class IPDTFit:
    """An IPDT model identified from a rational model, with its fit error.

    Parameters
    ----------
    model : IPDTModel
        The identified K [m/(s rad)] and d [s].
    method : str
        Identification method (see :data:`IDENTIFICATION_METHODS`).
    window : float
        End of the time window the error is measured over [s] (from t = 0).
    fit_rmse : float
        Root-mean-square error of the unit-step response over the window [m per rad].
    max_error : float
        Largest absolute error of the unit-step response over the window [m per rad].
    end_ratio : float
        IPDT step response over the true one at the end of the window [-]
        (> 1: the IPDT over-predicts depth).
    notes : tuple of str
        What the method did.
    """

    model: IPDTModel
    method: str
    window: float
    fit_rmse: float
    max_error: float
    end_ratio: float
    notes: tuple[str, ...] = field(default=())

    @property
    def gain(self) -> float:
        """K [m/(s rad)]."""
        return self.model.gain

    @property
    def dead_time(self) -> float:
        """d [s]."""
        return self.model.dead_time

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary: ``gain``, ``dead_time``, ``fit_rmse``, ``method``, ..."""
        return {
            "method": self.method,
            "gain": self.gain,
            "dead_time": self.dead_time,
            "fit_rmse": self.fit_rmse,
            "max_error": self.max_error,
            "end_ratio": self.end_ratio,
            "window": self.window,
            "notes": list(self.notes),
        }


def _time_grid(window: float, samples: int) -> np.ndarray:
    return np.linspace(0.0, window, samples)


def evaluate_fit(
    model: IPDTModel,
    plant: TransferFunctionModel,
    window: float,
    samples: int = 1001,
    method: str = "given",
    notes: tuple[str, ...] = (),
) -> IPDTFit:
    """Measure how well an IPDT model reproduces a plant's open-loop unit-step response.

    Parameters
    ----------
    model : IPDTModel
        Candidate K, d.
    plant : TransferFunctionModel
        The true model (e.g. the vehicle's depth transfer function).
    window : float
        Error window [0, window] [s].
    samples : int
        Number of uniformly spaced samples in the window.
    """
    t = _time_grid(window, samples)
    y_true = step_response(plant, t)
    y_fit = model.step_response(t)
    err = y_fit - y_true
    end_true = float(y_true[-1])
    return IPDTFit(
        model=model,
        method=method,
        window=window,
        fit_rmse=float(np.sqrt(np.mean(err**2))),
        max_error=float(np.max(np.abs(err))),
        end_ratio=float(y_fit[-1] / end_true) if end_true != 0 else math.nan,
        notes=notes,
    )


def _ramp_asymptote(plant: TransferFunctionModel) -> tuple[float, float]:
    split = split_integrator(plant)
    num, den = split.rest.num, split.rest.den
    n1 = num[-2] if num.size > 1 else 0.0
    d1 = den[-2] if den.size > 1 else 0.0
    lag = d1 / den[-1] - n1 / num[-1] + plant.input_delay
    return split.integrator_gain, float(lag)


def _phase_crossover(plant: TransferFunctionModel) -> float:
    from scipy.optimize import brentq

    def phase(w: np.ndarray) -> np.ndarray:
        return np.unwrap(np.angle(np.asarray(plant.frequency_response(w))))

    w = np.logspace(-4, 4, 4001)
    ph = phase(w) + np.pi  # the integrator gives -pi/2 at low frequency
    idx = np.flatnonzero((ph[:-1] > 0) & (ph[1:] <= 0))
    if idx.size == 0:
        raise ModelError(
            f"{plant.label or 'the model'}: the phase never reaches -180 deg in 1e-4..1e4 rad/s, "
            "so the frequency fit is undefined; use --method ramp-asymptote or least-squares"
        )
    i = int(idx[0])
    wgrid = w[: i + 2]

    def f(x: float) -> float:
        grid = np.append(wgrid[wgrid < x], x)
        return float(phase(grid)[-1] + np.pi)

    return float(brentq(f, w[i], w[i + 1], xtol=1e-14, rtol=1e-13))


def identify(
    plant: TransferFunctionModel,
    method: str = "ramp-asymptote",
    window: float | None = None,
    samples: int = 1001,
) -> IPDTFit:
    """Approximate an integrating model by K e^{-ds}/s (Kadam & Tiwari eq. (18), Fig. 2).

    Parameters
    ----------
    plant : TransferFunctionModel
        Rational model with one pole at the origin (e.g. :func:`depth_transfer_function`).
    method : str
        One of :data:`IDENTIFICATION_METHODS`.
    window : float, optional
        Time window [s] for the fit error (and the least-squares fit), in (0, 1e6] s
        (:data:`~auvdepth.validation.TIME_SPAN`) and longer than the apparent dead time.
        Default: ten times the ramp-asymptote lag plus the slowest time constant of G(s),
        at least 5 s.
    samples : int
        Samples in the window (at least 20).

    Returns
    -------
    IPDTFit

    Raises
    ------
    InputError
        Unknown method (the message lists them), window too short or too few samples.
    ModelError
        The plant has no integrator.

    Notes
    -----
    ``ramp-asymptote``: with Z/delta_s = (K/s) G(s), G(0) = 1, the step response tends to
    K (t - T) with T = -G'(0) = d1/d0 - n1/n0 (+ input delay), the first moment of G.
    It is exact for K e^{-ds}/s and gives K (t - d - tau) for (K/s) e^{-ds}/(tau s + 1).

    Examples
    --------
    >>> fit = identify(TransferFunctionModel([2.0], [1.0, 0.0], input_delay=0.3))
    >>> round(fit.gain, 12), round(fit.dead_time, 12)
    (2.0, 0.3)
    """
    if method not in IDENTIFICATION_METHODS:
        raise InputError(
            f"unknown identification method {method!r}; choose one of: "
            f"{', '.join(IDENTIFICATION_METHODS)}"
        )
    if samples < _MIN_SAMPLES:
        raise InputError(f"samples must be at least {_MIN_SAMPLES}, got {samples}")
    gain, lag = _ramp_asymptote(plant)  # also checks for the integrator
    rest_poles = split_integrator(plant).rest.poles
    if np.any(rest_poles.real >= 0):
        raise ModelError(
            f"{plant.label or 'the model'}: poles besides the integrator in the right half "
            f"plane ({', '.join(f'{p:.3g}' for p in rest_poles[rest_poles.real >= 0])}): "
            "open-loop unstable, so an IPDT approximation does not apply; close an inner "
            "pitch loop first"
        )
    if gain <= 0:
        raise ModelError(
            f"{plant.label or 'the model'}: integrator gain {gain:.4g} <= 0; the IPDT tuning "
            "rules assume K > 0 (reverse the sign of the input to use them)"
        )
    if lag < 0:
        raise ModelError(
            f"{plant.label or 'the model'}: the step response's ramp asymptote leads the "
            f"input by {-lag:.4g} s (negative apparent dead time); an IPDT model does not fit"
        )
    slowest = float(np.max(-1.0 / rest_poles.real)) if rest_poles.size else 0.0
    if window is None:
        window = float(math.ceil(max(5.0, 10.0 * (lag + slowest))))
    window = TIME_SPAN.check("window", window)
    if window <= lag:
        raise InputError(
            f"window {window:g} s is not longer than the apparent dead time {lag:.4g} s; "
            "use a window of several dead times"
        )

    notes: tuple[str, ...]
    if method == "ramp-asymptote":
        model = IPDTModel(gain, lag, label="ramp asymptote")
        notes = (f"K = N(0)/D'(0) = {gain:.6g}, d = -G'(0) = {lag:.6g} s",)
    elif method == "paper":
        model = PAPER_IPDT
        notes = ("the paper's printed K = 1.47, d = 0.5 s (eq. 18)",)
    elif method == "frequency":
        w180 = _phase_crossover(plant)
        mag = abs(complex(plant.frequency_response(w180)))
        model = IPDTModel(mag * w180, (math.pi / 2) / w180, label="frequency fit")
        notes = (
            f"matched |P| = {mag:.6g} and phase -180 deg at w180 = {w180:.6g} rad/s: "
            f"K = |P| w180, d = (pi/2)/w180",
        )
    else:
        from scipy.optimize import least_squares

        t = _time_grid(window, samples)
        y = step_response(plant, t)

        def resid(p: np.ndarray) -> np.ndarray:
            return np.asarray(p[0] * np.maximum(t - p[1], 0.0) - y)

        sol = least_squares(
            resid,
            x0=[gain, min(lag, 0.9 * window)],
            bounds=([1e-12, 0.0], [np.inf, window]),
            xtol=1e-14,
            ftol=1e-14,
            gtol=1e-14,
        )
        model = IPDTModel(float(sol.x[0]), float(sol.x[1]), label="least-squares fit")
        notes = (f"least squares over 0..{window:g} s with {samples} samples",)
    return evaluate_fit(model, plant, window, samples, method=method, notes=notes)
