"""Conversions between auvdepth's models and python-control's LTI objects.

python-control (Fuller et al., "The Python Control Systems Library (python-control)",
60th IEEE Conference on Decision and Control, 2021) is the field's library. Our models
convert to it with their ``to_control()`` methods (:meth:`LinearModel.to_control
<auvdepth.models.linear.LinearModel.to_control>`, :meth:`TransferFunctionModel.to_control
<auvdepth.models.transfer.TransferFunctionModel.to_control>`, :meth:`IPDTModel.to_control
<auvdepth.models.ipdt.IPDTModel.to_control>`, :meth:`ControllerGains.to_control
<auvdepth.models.controller.ControllerGains.to_control>`), and back with :func:`from_control`.
:func:`as_plant` is how public functions accept either.

python-control has no exact continuous-time delay, so a dead time never travels inside a
python-control object: ``to_control()`` returns the rational part (times an optional Padé
approximation) and the delay stays the model's attribute; :func:`from_control` takes it as
an argument.

python-control itself is imported only when one of its objects is converted, so that
``import auvdepth`` stays light.
"""

from __future__ import annotations

import sys as _sys
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np
from numpy.typing import NDArray

from auvdepth.errors import InputError, ModelError
from auvdepth.models.ipdt import IPDTModel
from auvdepth.models.linear import LinearModel
from auvdepth.models.transfer import TransferFunctionModel, state_space_coefficients
from auvdepth.validation import DELAY

if TYPE_CHECKING:
    import control

__all__ = [
    "Plant",
    "PlantLike",
    "as_plant",
    "from_control",
    "is_control_system",
    "rational_coefficients",
]

#: auvdepth's own plant models.
Plant: TypeAlias = IPDTModel | LinearModel | TransferFunctionModel
#: What public functions accept as a plant: our models or a SISO continuous-time
#: python-control ``TransferFunction`` or ``StateSpace``.
PlantLike: TypeAlias = "Plant | control.TransferFunction | control.StateSpace"

_ACCEPTED_CONTROL = "a SISO continuous-time python-control TransferFunction or StateSpace"


def is_control_system(obj: object) -> bool:
    """True if ``obj`` is a python-control ``TransferFunction`` or ``StateSpace``.

    Does not import python-control: an instance of its classes exists only once the
    user has imported it.

    Examples
    --------
    >>> is_control_system(IPDTModel(1.47, 0.5))
    False
    >>> import control
    >>> is_control_system(control.tf([1.0], [1.0, 1.0]))
    True
    """
    control = _sys.modules.get("control")
    if control is None:
        return False
    return isinstance(obj, (control.TransferFunction, control.StateSpace))


def _check_siso_continuous(obj: Any) -> None:
    name = type(obj).__name__
    if obj.ninputs != 1 or obj.noutputs != 1:
        raise InputError(
            f"the python-control {name} has {obj.ninputs} inputs and {obj.noutputs} outputs; "
            "auvdepth's models are SISO (stern-plane angle to depth): select one channel, "
            "e.g. sys[0, 0]"
        )
    if obj.isdtime(strict=True):
        raise InputError(
            f"the python-control {name} is discrete-time (dt = {obj.dt}); auvdepth analyses "
            "continuous-time loops: give the continuous-time system"
        )


def rational_coefficients(
    sys: control.TransferFunction | control.StateSpace,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Numerator and denominator of a SISO continuous-time python-control system.

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace
        SISO, continuous-time. A transfer function may be improper (e.g. an ideal PD
        controller).

    Returns
    -------
    num, den : ndarray
        Coefficients in descending powers of s, leading zeros removed. A transfer function's
        coefficients are taken as they are; a state-space system's come from
        :func:`auvdepth.models.transfer.state_space_coefficients` (determinant identity, round-off
        below 1e-10 of the largest coefficient set to zero).

    Raises
    ------
    InputError
        Not a python-control TransferFunction or StateSpace, not SISO, or discrete-time.

    Examples
    --------
    >>> import control
    >>> num, den = rational_coefficients(control.tf([0.3, 1.0], [1.0]))
    >>> num.tolist(), den.tolist()
    ([0.3, 1.0], [1.0])
    """
    if not is_control_system(sys):
        raise InputError(f"expected {_ACCEPTED_CONTROL}, got {type(sys).__name__}")
    _check_siso_continuous(sys)
    import control  # already imported by the caller, who made ``sys``

    if isinstance(sys, control.StateSpace):
        return state_space_coefficients(sys.A, sys.B, sys.C, float(np.asarray(sys.D)[0, 0]))
    num_list, den_list = control.tfdata(sys)
    out = []
    for c in (num_list[0][0], den_list[0][0]):
        a = np.atleast_1d(np.asarray(c, dtype=float))
        nz = np.flatnonzero(a)
        out.append(a[nz[0] :] if nz.size else np.array([0.0]))
    if not np.any(out[1]):
        raise ModelError("the python-control transfer function has a zero denominator")
    return out[0], out[1]


def from_control(
    sys: control.TransferFunction | control.StateSpace,
    dead_time: float = 0.0,
    label: str | None = None,
) -> TransferFunctionModel:
    """A python-control system as a :class:`~auvdepth.models.transfer.TransferFunctionModel`.

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace
        SISO, continuous-time and proper (a plant).
    dead_time : float
        Input delay [s] to attach: python-control objects carry none (default 0).
    label : str, optional
        Description of the model (default: the python-control system's name).

    Returns
    -------
    TransferFunctionModel
        N(s)/D(s) e^{-dead_time s}, ``input_delay = dead_time``.

    Raises
    ------
    InputError
        Not a python-control TransferFunction or StateSpace, not SISO, discrete-time, or a
        negative dead time.
    ModelError
        An improper transfer function.

    Examples
    --------
    >>> import control
    >>> g = from_control(control.tf([1.47], [1.0, 0.0]), dead_time=0.5)
    >>> g.num.tolist(), g.den.tolist(), g.input_delay
    ([1.47], [1.0, 0.0], 0.5)
    """
    delay = DELAY.check("dead_time", dead_time)
    num, den = rational_coefficients(sys)
    if num.size > den.size:
        raise ModelError(
            f"the python-control transfer function is improper (numerator degree "
            f"{num.size - 1} > denominator degree {den.size - 1}); a plant must be proper. "
            "An ideal PD controller belongs in the controller argument"
        )
    return TransferFunctionModel(
        num, den, input_delay=delay, label=str(sys.name) if label is None else label
    )


def as_plant(obj: PlantLike) -> Plant:
    """Our plant model for ``obj``: our own models unchanged, python-control ones converted.

    Parameters
    ----------
    obj : IPDTModel, LinearModel, TransferFunctionModel or a python-control system
        The process (a python-control TransferFunction or StateSpace, SISO and
        continuous-time). A python-control system becomes a
        :class:`~auvdepth.models.transfer.TransferFunctionModel` without delay
        (:func:`from_control`; use it directly to attach a dead time).

    Returns
    -------
    IPDTModel, LinearModel or TransferFunctionModel

    Raises
    ------
    InputError
        Any other type (the message lists those accepted), a MIMO or discrete-time
        python-control system.
    ModelError
        An improper python-control transfer function.

    Examples
    --------
    >>> import control
    >>> as_plant(control.tf([2.0], [1.0, 1.0])).den.tolist()
    [1.0, 1.0]
    >>> p = IPDTModel(1.47, 0.5)
    >>> as_plant(p) is p
    True
    """
    if isinstance(obj, (IPDTModel, LinearModel, TransferFunctionModel)):
        return obj
    if is_control_system(obj):
        return from_control(obj)
    raise InputError(
        "plant must be an IPDTModel or a TransferFunctionModel (also accepted: a "
        f"LinearModel, or {_ACCEPTED_CONTROL}), got {type(obj).__name__}"
    )
