"""Disturbance observer (DOB) for IPDT plants: removing the depth offset of PD control.

Under a constant input-referred load d_u (a buoyancy trim, in equivalent stern-plane angle
[rad]) PD control of an integrating plant settles with the depth error e = -d_u / Kp. A
disturbance observer, the structure of Kadam & Tiwari's reference [7] and of Kadam,
"Disturbance observer based control of integrating processes with dead-time using PD
controller", arXiv:1711.11250 (2017), estimates the load from the nominal IPDT model
K e^{-ds}/s and subtracts it from the command:

    d_hat = Q(s) [(s/K) y - e^{-ds} u],   Q(s) = 1 / (lambda s + 1),   u = u_C - d_hat,

where u_C is the PD (or PID) output and u the stern-plane angle. On the nominal plant
(s/K) y = e^{-ds} (u + d_u), so d_hat = Q e^{-ds} d_u -> d_u for a constant load.

The formulas below are derived here and checked by the tests (closed forms, python-control
on Padé approximations, fine-step simulation); only the abstract of arXiv:1711.11250 was at
hand to compare with, which confirms the structure (PD plus observer for load rejection on
IPDT processes) but not its equations.

Loop seen by the plant
----------------------
Solving u = C (r - y) - Q (s/K) y + Q e^{-ds} u for u gives
u = C r / (1 - Q e^{-ds}) - C_eq y with

    C_eq(s) = (C(s) + Q(s) s/K) / (1 - Q(s) e^{-ds})
            = (C(s) (lambda s + 1) + s/K) / (lambda s + 1 - e^{-ds}),

so the loop broken at the plant input is L(s) = C_eq(s) P(s) for any plant P (the IPDT
model, or the full vehicle model while the observer keeps its nominal K and d; with the
derivative on the measurement C is Kp + Kd s in the feedback path all the same). C_eq is
not rational-times-delay, which is why the margins are computed here and not by
:mod:`auvdepth.analysis.frequency`.

*Equivalent integral gain.* lambda s + 1 - e^{-ds} = (lambda + d) s - d^2 s^2 / 2 + ..., so for
C = Kp + Kd s (any derivative filter) lim_{s->0} s C_eq(s) = Kp / (lambda + d): the DOB acts as
integral action Ki_eq = Kp / (lambda + d) [rad/(m s)].

*No unstable poles besides s = 0.* A zero of lambda s + 1 - e^{-ds} with Re s >= 0, s != 0,
would need |lambda s + 1| = |e^{-ds}|, but |lambda s + 1| >= Re(lambda s) + 1 > 1 for
Re s > 0 and |1 + j lambda w| > 1 for w != 0, while |e^{-ds}| <= 1. The zero at s = 0 is
simple (derivative lambda + d > 0), and the numerator is Kp != 0 there. So C_eq has exactly one
pole at the origin (two with a PID's own integrator) and no other pole in Re s >= 0; the
Nyquist count needs only the plant's unstable poles. On the nominal IPDT plant,
1 + L = (lambda s + 1)(s + K C e^{-ds}) / (s (lambda s + 1 - e^{-ds})): the closed-loop
characteristic roots are those of the plain PD loop plus s = -1/lambda, so the observer does
not change nominal stability. It does change L: it lowers the gain and phase margins (not
always the delay margin).

*Neutral limit.* For large w, C_eq ~ Kd s with an ideal derivative, so |L(j inf)| = K Kd on the
IPDT plant, the same neutral-type limit as plain PD (stable only if K Kd < 1).
Sampled-data realisation: :mod:`auvdepth.simulation.observer`
(:func:`simulate_with_observer`, :func:`permanent_saturation`, :func:`disturbance_estimate`).
PD, PD + observer and PID under a load: :mod:`auvdepth.studies.load_rejection`
(:func:`compare_load_rejection`); the observer's margins
:mod:`auvdepth.design.observer_margins`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray

from auvdepth.analysis.frequency import loop_frequency_response
from auvdepth.analysis.rational import _trailing_zeros
from auvdepth.errors import InputError, ModelError
from auvdepth.models.controller import ControllerGains
from auvdepth.models.ipdt import IPDTModel
from auvdepth.models.linear import LinearModel
from auvdepth.models.transfer import TransferFunctionModel, depth_transfer_function
from auvdepth.validation import non_negative, positive

__all__ = [
    "DisturbanceObserver",
    "check_observer",
    "observer_loop_frequency_response",
]

#: Plants the observer loop analysis accepts (a LinearModel is analysed through its depth
#: transfer function, Kadam & Tiwari eq. (15)).
AnalysisPlant: TypeAlias = IPDTModel | TransferFunctionModel | LinearModel
FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


# --------------------------------------------------------------------------- the observer


@dataclass(frozen=True)
class DisturbanceObserver:
    """Input-disturbance observer d_hat = Q(s) [(s/K) y - e^{-ds} u], Q = 1/(lambda s + 1).

    Parameters
    ----------
    time_constant : float
        Filter time constant lambda [s], > 0: the estimate follows a load step with
        Q e^{-ds}, i.e. after the delay d with time constant lambda.
    gain : float
        Nominal integrating gain K [m/(s rad)] of the IPDT model the observer inverts, > 0.
    dead_time : float
        Nominal dead time d [s], >= 0.
    label : str
        Description (e.g. where K and d come from).

    Examples
    --------
    >>> from auvdepth import ControllerGains, PAPER_IPDT
    >>> obs = DisturbanceObserver.from_ipdt(PAPER_IPDT, time_constant=1.0)
    >>> round(obs.equivalent_integral_gain(ControllerGains(kp=0.2236, kd=0.3401)), 6)
    0.149067
    """

    time_constant: float
    gain: float
    dead_time: float
    label: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(
            self,
            "time_constant",
            positive(
                "observer time constant lambda",
                self.time_constant,
                "lambda = 0 would make (s/K) Q(s) a pure differentiator of the depth; "
                "choose lambda of the order of the dead time or longer, e.g. 1 s",
            ),
        )
        object.__setattr__(
            self,
            "gain",
            positive("observer gain K", self.gain, "the nominal IPDT model needs K > 0"),
        )
        object.__setattr__(
            self,
            "dead_time",
            non_negative(
                "observer dead time d", self.dead_time, "a negative dead time is non-causal"
            ),
        )

    @classmethod
    def from_ipdt(cls, model: IPDTModel, time_constant: float) -> DisturbanceObserver:
        """The observer built on an IPDT model's K and d, with filter time constant [s]."""
        if not isinstance(model, IPDTModel):
            raise InputError(f"model must be an IPDTModel, got {type(model).__name__}")
        return cls(time_constant, model.gain, model.dead_time, label=model.label)

    def filter_response(self, omega: ArrayLike) -> ComplexArray:
        """Q(j omega) = 1/(j omega lambda + 1) [-] at ``omega`` [rad/s]."""
        s = 1j * np.asarray(omega, dtype=float)
        return np.asarray(1.0 / (self.time_constant * s + 1.0), dtype=np.complex128)

    def equivalent_controller_response(
        self, gains: ControllerGains, omega: ArrayLike
    ) -> ComplexArray:
        """C_eq(j omega) = (C (lambda s + 1) + s/K) / (lambda s + 1 - e^{-ds}) [rad/m].

        The controller that PD/PID plus observer present to the plant, acting on -y;
        ``omega`` [rad/s] > 0.
        """
        _check_gains(gains)
        w = _positive_frequencies(omega)
        s = 1j * w
        lam = self.time_constant
        num = gains.frequency_response(w) * (lam * s + 1.0) + s / self.gain
        # lambda s + 1 - e^{-ds} without cancellation at low frequency
        den = lam * s - np.expm1(-self.dead_time * s)
        return np.asarray(num / den, dtype=np.complex128)

    def equivalent_integral_gain(self, gains: ControllerGains) -> float:
        """Ki_eq = lim_{s->0} s C_eq(s) = Kp / (lambda + d) [rad/(m s)] for P/PD gains.

        Raises
        ------
        InputError
            For gains with their own integral action (C_eq then has a double integrator,
            no single equivalent integral gain).
        """
        _check_gains(gains)
        if gains.ki != 0.0:
            raise InputError(
                "the gains have integral action of their own (ki != 0): with the observer "
                "C_eq has a double integrator, so there is no single equivalent integral gain"
            )
        return gains.kp / (self.time_constant + self.dead_time)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``time_constant`` [s], ``gain`` [m/(s rad)], ``dead_time`` [s]."""
        return {
            "time_constant": self.time_constant,
            "gain": self.gain,
            "dead_time": self.dead_time,
            "label": self.label,
        }


def _check_gains(gains: Any) -> None:
    if not isinstance(gains, ControllerGains):
        raise InputError(f"gains must be a ControllerGains, got {type(gains).__name__}")


def check_observer(observer: Any) -> None:
    """Raise :class:`InputError` unless ``observer`` is a :class:`DisturbanceObserver`."""
    if not isinstance(observer, DisturbanceObserver):
        raise InputError(f"observer must be a DisturbanceObserver, got {type(observer).__name__}")


def _frequency_plant(plant: Any) -> IPDTModel | TransferFunctionModel:
    if isinstance(plant, LinearModel):
        return depth_transfer_function(plant)
    if isinstance(plant, (IPDTModel, TransferFunctionModel)):
        return plant
    raise InputError(
        "plant must be an IPDTModel, a TransferFunctionModel or a LinearModel, got "
        + type(plant).__name__
    )


def _positive_frequencies(omega: ArrayLike) -> FloatArray:
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    if w.size and (not np.all(np.isfinite(w)) or np.any(w <= 0.0)):
        raise InputError("omega must be finite and > 0 [rad/s]")
    return w


# --------------------------------------------------------------------------- loop model


@dataclass(frozen=True)
class _ObserverLoop:
    """L = C_eq P with P = num/den e^{-delay s}: evaluation, asymptotes, features."""

    gains: ControllerGains
    observer: DisturbanceObserver
    num: FloatArray
    den: FloatArray
    delay: float
    n0: int  # poles of L at the origin
    c0: float  # L ~ c0 / s^n0 as s -> 0
    rhp_poles: int  # open right-half-plane poles of L (all from the plant)
    high_frequency_gain: float
    features: tuple[float, ...]
    lightly_damped: tuple[tuple[float, float], ...]  # (wn, zeta) of plant poles/zeros

    @property
    def neutral(self) -> bool:
        return self.high_frequency_gain > 0.0 and self.delay > 0.0

    @property
    def phase_delay(self) -> float:
        """Longest delay whose rotation the grid has to resolve [s]."""
        return max(self.delay, self.observer.dead_time)

    def plant(self, w: FloatArray) -> ComplexArray:
        s = 1j * w
        return np.asarray(np.polyval(self.num, s) / np.polyval(self.den, s), np.complex128)

    def response(self, w: ArrayLike) -> ComplexArray:
        ww = np.asarray(w, dtype=float)
        ceq = self.observer.equivalent_controller_response(self.gains, ww.reshape(-1))
        lr = ceq * self.plant(ww.reshape(-1)) * np.exp(-1j * ww.reshape(-1) * self.delay)
        return np.asarray(lr.reshape(ww.shape), dtype=np.complex128)

    def envelope(self, w: FloatArray) -> FloatArray:
        """Delay-free upper bound of |L(jw)|: |lambda jw + 1 - e^{-jwd}| >= |lambda jw + 1| - 1."""
        lam, k = self.observer.time_constant, self.observer.gain
        x = lam * w
        r = np.sqrt(1.0 + x * x)
        lower = x * x / (r + 1.0)  # r - 1 without cancellation
        c = np.abs(self.gains.frequency_response(w))
        return np.asarray((c * r + w / k) / lower * np.abs(self.plant(w)), dtype=float)


def _loop_model(
    gains: ControllerGains, observer: DisturbanceObserver, plant: Any
) -> _ObserverLoop:
    _check_gains(gains)
    check_observer(observer)
    plant = _frequency_plant(plant)
    if isinstance(plant, IPDTModel):
        num, den, delay = np.array([plant.gain]), np.array([1.0, 0.0]), plant.dead_time
    else:
        num, den, delay = plant.num, plant.den, plant.input_delay
    if not np.any(num):
        raise ModelError("the plant transfer function is identically zero")
    if _trailing_zeros(num):
        raise ModelError("the plant has a zero at the origin: the observer cannot estimate a load")
    if gains.ki == 0.0 and gains.kp == 0.0:
        raise InputError(
            "the observer loop needs kp != 0 (or integral action): C_eq's integrator has the "
            "gain Kp / (lambda + d)"
        )
    rel = den.size - num.size
    ideal_d = gains.kd != 0.0 and gains.derivative_filter_time == 0.0
    if rel < 0 or (rel == 0 and ideal_d):
        raise ModelError(
            "the loop transfer function is improper (an ideal derivative on a biproper plant); "
            "give the controller a derivative_filter_time > 0"
        )
    n_int = _trailing_zeros(den)
    den_r = den[: den.size - n_int]
    p0 = float(num[-1] / den_r[-1])
    lam, d = observer.time_constant, observer.dead_time
    ceq0 = (gains.ki if gains.ki != 0.0 else gains.kp) / (lam + d)
    n0 = n_int + 1 + (1 if gains.ki != 0.0 else 0)
    poles = np.roots(den_r) if den_r.size > 1 else np.array([], complex)
    zeros = np.roots(num) if num.size > 1 else np.array([], complex)
    for r in poles:
        if abs(r.real) <= 1e-12 * abs(r):
            raise ModelError(
                "open-loop poles on the imaginary axis other than the origin are not supported"
            )
    # lim |L(jw)|: C_eq -> Kd s (ideal derivative) or C(inf) + 1/(K lambda)
    lead = float(num[0] / den[0])
    if ideal_d:
        h = abs(gains.kd * lead) if rel == 1 else 0.0
    else:
        c_inf = gains.kp + (
            gains.kd / gains.derivative_filter_time if gains.derivative_filter_time > 0 else 0.0
        )
        h = abs((c_inf + 1.0 / (observer.gain * lam)) * lead) if rel == 0 else 0.0
    feats = [1.0 / lam, 1.0 / (lam + d), abs(p0 * ceq0) ** (1.0 / n0)]
    feats += [1.0 / x for x in (d, delay, gains.derivative_filter_time) if x > 0.0]
    if gains.kd != 0.0 and gains.kp != 0.0:
        feats.append(abs(gains.kp / gains.kd))
    if gains.ki != 0.0 and gains.kp != 0.0:
        feats.append(abs(gains.ki / gains.kp))
    feats += [float(abs(r)) for r in np.concatenate([poles, zeros]) if abs(r) > 0.0]
    feats = [min(max(f, 1e-8), 1e8) for f in feats if math.isfinite(f) and f > 0.0]
    damped = tuple(
        (float(abs(r)), float(abs(r.real) / abs(r)))
        for r in np.concatenate([poles, zeros])
        if abs(r) > 0.0 and r.imag > 0.0 and abs(r.real) / abs(r) < 0.5
    )
    return _ObserverLoop(
        gains=gains,
        observer=observer,
        num=num,
        den=den,
        delay=float(delay),
        n0=n0,
        c0=p0 * ceq0,
        rhp_poles=int(np.sum(poles.real > 0.0)),
        high_frequency_gain=h,
        features=tuple(feats),
        lightly_damped=damped,
    )


def observer_loop_frequency_response(
    gains: ControllerGains,
    observer: DisturbanceObserver,
    plant: AnalysisPlant,
    omega: ArrayLike,
) -> ComplexArray:
    """Loop frequency response L(jw) = C_eq(jw) P(jw) of PD/PID plus observer, exact delays.

    Parameters
    ----------
    gains : ControllerGains
        The PD/PID controller C [rad/m] the observer is added to.
    observer : DisturbanceObserver
        lambda [s] and the nominal K [m/(s rad)], d [s] the observer inverts.
    plant : IPDTModel, TransferFunctionModel or LinearModel
        The process the loop is closed around (its own gain, dynamics and delay).
    omega : array_like
        Angular frequencies [rad/s], finite and > 0.

    Returns
    -------
    ndarray of complex
        L(j omega) [-].

    Notes
    -----
    C_eq = (C + Q s/K) / (1 - Q e^{-ds}) (module docstring); the plain-PD loop C P is
    :func:`auvdepth.analysis.frequency.loop_frequency_response`, and
    L = (C P + Q (s/K) P) / (1 - Q e^{-ds}).

    Examples
    --------
    >>> from auvdepth import ControllerGains, PAPER_IPDT
    >>> obs = DisturbanceObserver.from_ipdt(PAPER_IPDT, 1.0)
    >>> L = observer_loop_frequency_response(ControllerGains(kp=0.2236, kd=0.3401), obs,
    ...                                      PAPER_IPDT, [1e-4])
    >>> round(float(-L[0].real * 1e-8), 4)  # ~ K Ki_eq / w^2 = 1.47 * 0.149067 / 1e-8
    0.2191
    """
    check_observer(observer)
    w = _positive_frequencies(omega)
    plant = _frequency_plant(plant)
    s = 1j * w
    cp = loop_frequency_response(gains, plant, w)
    qp = observer.filter_response(w) * (s / observer.gain) * plant.frequency_response(w)
    # 1 - Q e^{-ds} = (lambda s - expm1(-ds)) Q, written without cancellation
    one_minus = (observer.time_constant * s - np.expm1(-s * observer.dead_time)) * (
        observer.filter_response(w)
    )
    return np.asarray((cp + qp) / one_minus, dtype=np.complex128)
