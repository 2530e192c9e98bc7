"""The controller protocol: what the benchmark runner needs from a controller.

Any object with a ``name``, a ``reset`` and a ``step`` method as in :class:`Controller` can be run
on the benchmark. The closed-loop runner calls, for one run::

    controller.reset(y0, u0, scenario)           # once, at the operating point
    for k in 0 .. N:
        u = controller.step(t_k, y(t_k), r(t_k))   # u is held over [t_k, t_k+1)

Controllers are made by name (``c1``, ``rmpc``, ...) or from ``module:Class`` by the benchmark's
controller registry; :func:`import_object` imports the ``module:attribute`` forms.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np

from refrig.errors import UserCodeError, describe

__all__ = ["Controller", "ControllerError", "import_object"]


@runtime_checkable
class Controller(Protocol):
    """What the benchmark runner needs from a controller.

    Attributes
    ----------
    name : str
        Short name used in tables and file metadata.

    Notes
    -----
    ``reset(y0, u0, scenario)`` prepares a run: ``y0`` (2,) are the plant outputs at the
    initial steady state (Tsec_evap_out °C, TSH K), ``u0`` (2,) the inputs that hold it (Av %,
    N Hz), ``scenario`` the :class:`~refrig.benchmark.scenario.Scenario` (its ``Ts_s`` is the controller's
    sampling period). ``step(t_s, y, r)`` receives the sample time ``t_k = k Ts``, the outputs
    measured at ``t_k`` and the references at ``t_k``, and returns the inputs (2,) to hold over
    ``[t_k, t_k+1)``. The plant saturates them to ``refrig.plant.signals.U_MIN/U_MAX``. A controller
    may keep diagnostics as attributes.
    """

    name: str

    def reset(self, y0: np.ndarray, u0: np.ndarray, scenario: Any) -> None: ...

    def step(self, t_s: float, y: np.ndarray, r: np.ndarray) -> np.ndarray: ...


class ControllerError(ValueError):
    """A controller name or ``module:Class`` that cannot be made into a controller."""


def import_object(spec: str, role: str = "controller") -> Callable:
    """Import the callable named by ``"module:attribute"`` (dots allowed in both parts).

    ``role`` (``"controller"`` or ``"plant"``) names what the object is in error messages.

    Raises
    ------
    ControllerError
        If the form is wrong, the module cannot be found or has no such callable.
    UserCodeError
        If importing the module raises anything else (its own code failed; ``SystemExit``
        included, so that ``sys.exit`` at import is a fault, not a silent exit).
    """
    module_name, _, attribute = spec.partition(":")
    if not module_name or not attribute:
        raise ControllerError(f"{spec!r} is not of the form module:Class")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ControllerError(f"cannot import module {module_name!r} of {spec!r}: {exc}") from exc
    except KeyboardInterrupt:
        raise
    except BaseException as exc:
        raise UserCodeError(role, spec, f"import of module {module_name}", None,
                            describe(exc)) from exc
    obj = module
    for part in attribute.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError as exc:
            raise ControllerError(f"module {module_name!r} has no attribute {attribute!r}") from exc
    if not callable(obj):
        raise ControllerError(f"{spec!r} is not a class or a factory function")
    return obj
