"""The controller protocol, the open-loop controller and the registry of named controllers.

Any object with a ``name``, a ``reset`` and a ``step`` method as in :class:`Controller` can be run
on the benchmark. The closed-loop runner calls, for one run::

    controller.reset(y0, u0, scenario)           # once, at the operating point
    for k in 0 .. N:
        u = controller.step(t_k, y(t_k), r(t_k))   # u is held over [t_k, t_k+1)

Named controllers (``open-loop``, ``c1``, ``c2``, ...) are made by :func:`make_controller`, which
also accepts ``module:Class`` (or ``module:factory``) for a user's own controller, e.g.
``mypkg.ctrl:MyController``. Register a new name with :func:`register_controller`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from refrig.errors import UserCodeError, call_factory, describe

if TYPE_CHECKING:
    from refrig.benchmark.scenario import Scenario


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

    def reset(self, y0: np.ndarray, u0: np.ndarray, scenario: Scenario) -> None: ...

    def step(self, t_s: float, y: np.ndarray, r: np.ndarray) -> np.ndarray: ...


class ControllerError(ValueError):
    """A controller name or ``module:Class`` that cannot be made into a controller."""


class OpenLoop:
    """Holds the initial inputs ``u0`` for the whole run (no feedback).

    Useful as a reference for how the plant drifts under the scenario's disturbances.
    """

    name = "open-loop"

    def __init__(self):
        self._u0 = None

    def reset(self, y0: np.ndarray, u0: np.ndarray, scenario: Scenario) -> None:
        self._u0 = np.array(u0, dtype=float)

    def step(self, t_s: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        if self._u0 is None:
            raise RuntimeError("OpenLoop.step called before reset")
        return self._u0.copy()


#: Registered controllers: name -> factory, or "module:attribute" of a factory imported on use
#: (so that naming a controller does not import every controller's dependencies).
_REGISTRY: dict[str, Callable[..., Controller] | str] = {
    "open-loop": OpenLoop,
    "c1": "refrig.benchmark.baselines:make_c1",
    "c2": "refrig.benchmark.baselines:make_c2",
    "rmpc": "refrig.control.mpc:make_rmpc",
    "ofmpc": "refrig.control.ofmpc:make_ofmpc",
    "rmpc-sci": "refrig.control.rmpc_variants:make_rmpc_sci",
    "rmpc-fci": "refrig.control.rmpc_variants:make_rmpc_fci",
    "nmpc": "refrig.control.nmpc:make_nmpc",
}


def register_controller(name: str, factory: Callable[..., Controller] | str) -> None:
    """Register a named controller.

    Parameters
    ----------
    name : str
        The name users give (``--controller NAME``); must not contain ``:``.
    factory : callable or str
        A callable returning a new controller, or ``"module:attribute"`` naming one, imported
        only when the controller is made.
    """
    if not name or ":" in name:
        raise ControllerError(f"controller name {name!r} must be non-empty and without ':'")
    if not (callable(factory) or (isinstance(factory, str) and ":" in factory)):
        raise ControllerError(f"factory for {name!r} must be a callable or 'module:attribute'")
    _REGISTRY[name] = factory


def controller_names() -> list[str]:
    """The registered controller names."""
    return list(_REGISTRY)


def import_object(spec: str, role: str = "controller") -> Callable:
    """Import the callable named by ``"module:attribute"`` (dots allowed in both parts).

    ``role`` (``"controller"`` or ``"plant"``) names what the object is in error messages.

    Raises
    ------
    ControllerError
        If the form is wrong, the module cannot be found or has no such callable.
    UserCodeError
        If importing the module raises anything else (its own code failed).
    """
    module_name, _, attribute = spec.partition(":")
    if not module_name or not attribute:
        raise ControllerError(f"{spec!r} is not of the form module:Class")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ControllerError(f"cannot import module {module_name!r} of {spec!r}: {exc}") from exc
    except Exception as exc:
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


def make_controller(name_or_spec: str, **kwargs) -> Controller:
    """Make a controller from a registered name or from ``module:Class``.

    Parameters
    ----------
    name_or_spec : str
        A registered name (see :func:`controller_names`) or ``module:Class`` /
        ``module:factory``, called with ``kwargs``.
    **kwargs
        Passed to the factory.

    Returns
    -------
    Controller
        A new controller (with a ``name``; one is set from the spec if the object has none).

    Raises
    ------
    ControllerError
        If the name is unknown, the import fails, or the object made lacks ``reset``/``step``.
    UserCodeError
        If the factory (the class's ``__init__``) or the module's import raises.
    """
    if name_or_spec in _REGISTRY:
        factory = _REGISTRY[name_or_spec]
        if isinstance(factory, str):
            factory = import_object(factory)
    elif ":" in name_or_spec:
        factory = import_object(name_or_spec)
    else:
        raise ControllerError(
            f"unknown controller {name_or_spec!r} (registered: {', '.join(_REGISTRY)}; "
            "or give module:Class)"
        )
    controller = call_factory("controller", name_or_spec, factory,
                              passthrough=(ControllerError,), **kwargs)
    missing = [m for m in ("reset", "step") if not callable(getattr(controller, m, None))]
    if missing:
        raise ControllerError(
            f"{name_or_spec!r} made a {type(controller).__name__} without "
            f"{' and '.join(missing)} (see refrig.control.protocol.Controller)"
        )
    if not isinstance(getattr(controller, "name", None), str):
        try:
            controller.name = name_or_spec
        except AttributeError as exc:
            raise ControllerError(f"{name_or_spec!r} made a controller without a name") from exc
    return controller
