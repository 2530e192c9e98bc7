"""The registry of named controllers: each name's factory and options, the baselines included.

``--controller NAME`` of ``refrig simulate|benchmark|tune`` and :class:`~refrig.benchmark.sweeps.RunSpec`
name controllers registered here. Each entry has the factory that makes the controller and its
options (:class:`refrig.control.options.Options`: the ``--params`` schema and, for the options
with a search range, the search space of ``refrig tune``). Adding a controller is its module and
one line, in ``_REGISTRY`` below or at run time::

    register_controller("mine", "mypkg.ctrl:make_mine", options=MY_OPTIONS)

:func:`make_controller` also accepts ``module:Class`` (or ``module:factory``) for a controller
that is not registered, e.g. ``mypkg.ctrl:MyController`` (with no options: no ``--params``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from refrig.control.open_loop import OpenLoop
from refrig.control.options import (
    BOUND_OPTIONS,
    NMPC_OF_OPTIONS,
    NMPC_OPTIONS,
    OFMPC_ADAPTIVE_CI_OPTIONS,
    OFMPC_ADAPTIVE_OPTIONS,
    OFMPC_OPTIONS,
    RMPC_FCI_OPTIONS,
    RMPC_OPTIONS,
    RMPC_SCI_ADAPTIVE_OPTIONS,
    RMPC_SCI_KALMAN_OPTIONS,
    RMPC_SCI_OPTIONS,
    Options,
)
from refrig.control.protocol import Controller, ControllerError, import_object
from refrig.errors import call_factory, user_attribute

__all__ = [
    "ControllerEntry",
    "added_entries",
    "controller_names",
    "controller_options",
    "make_controller",
    "register_controller",
    "restore_entries",
]


@dataclass(frozen=True)
class ControllerEntry:
    """A registered controller: how to make it and which options a parameter file may set.

    Parameters
    ----------
    factory : callable or str
        Returns a new controller from keyword arguments; or ``"module:attribute"`` naming one,
        imported only when a controller is made (so that naming a controller does not import
        every controller's dependencies).
    options : Options
        The options of the factory that ``--params`` may set (empty: no parameter file).
    """

    factory: Callable[..., Controller] | str
    options: Options = field(default_factory=Options)


#: The registered controllers, by name.
_REGISTRY: dict[str, ControllerEntry] = {
    "open-loop": ControllerEntry(OpenLoop),
    "c1": ControllerEntry("refrig.benchmark.baselines:make_c1"),
    "c2": ControllerEntry("refrig.benchmark.baselines:make_c2"),
    "c1-open-loop": ControllerEntry("refrig.benchmark.baselines:make_c1_open_loop"),
    "rmpc": ControllerEntry("refrig.control.rmpc:make_rmpc", RMPC_OPTIONS),
    "ofmpc": ControllerEntry("refrig.control.ofmpc:make_ofmpc", OFMPC_OPTIONS),
    "ofmpc-adaptive": ControllerEntry("refrig.control.ofmpc:make_ofmpc_adaptive",
                                      OFMPC_ADAPTIVE_OPTIONS),
    "ofmpc-adaptive-ci": ControllerEntry("refrig.control.ofmpc:make_ofmpc_adaptive_ci",
                                         OFMPC_ADAPTIVE_CI_OPTIONS),
    "rmpc-sci": ControllerEntry("refrig.control.rmpc_variants:make_rmpc_sci", RMPC_SCI_OPTIONS),
    "rmpc-sci-kalman": ControllerEntry("refrig.control.rmpc_variants:make_rmpc_sci_kalman",
                                       RMPC_SCI_KALMAN_OPTIONS),
    "rmpc-sci-adaptive": ControllerEntry("refrig.control.rmpc_variants:make_rmpc_sci_adaptive",
                                         RMPC_SCI_ADAPTIVE_OPTIONS),
    "rmpc-fci": ControllerEntry("refrig.control.rmpc_variants:make_rmpc_fci", RMPC_FCI_OPTIONS),
    "nmpc": ControllerEntry("refrig.control.nmpc:make_nmpc", NMPC_OPTIONS),
    "nmpc-of": ControllerEntry("refrig.control.nmpc:make_nmpc_offset_free", NMPC_OF_OPTIONS),
    "bound": ControllerEntry("refrig.benchmark.bound:make_bound", BOUND_OPTIONS),
}

#: The names registered at run time (by :func:`register_controller`), which worker processes
#: started by ``spawn`` re-register (:func:`added_entries`, :func:`restore_entries`).
_ADDED: dict[str, ControllerEntry] = {}


def register_controller(name: str, factory: Callable[..., Controller] | str,
                        options: Options | None = None) -> None:
    """Register a named controller.

    Parameters
    ----------
    name : str
        The name users give (``--controller NAME``); must not contain ``:``.
    factory : callable or str
        A callable returning a new controller, or ``"module:attribute"`` naming one, imported
        only when the controller is made. A callable must be importable by its module and name
        for process-pool workers to make it.
    options : Options, optional
        The options ``--params`` may set; those with a search range make the controller's
        search space for ``refrig tune``.
    """
    if not name or ":" in name:
        raise ControllerError(f"controller name {name!r} must be non-empty and without ':'")
    if not (callable(factory) or (isinstance(factory, str) and ":" in factory)):
        raise ControllerError(f"factory for {name!r} must be a callable or 'module:attribute'")
    if options is not None and not isinstance(options, Options):
        raise ControllerError(f"options for {name!r} must be a refrig.control.options.Options")
    entry = ControllerEntry(factory, Options() if options is None else options)
    _REGISTRY[name] = _ADDED[name] = entry


def added_entries() -> dict[str, ControllerEntry]:
    """The controllers registered at run time (to hand to a worker process)."""
    return dict(_ADDED)


def restore_entries(entries: dict[str, ControllerEntry]) -> None:
    """Register again, in a worker process, the controllers of :func:`added_entries`."""
    for name, entry in entries.items():
        register_controller(name, entry.factory, entry.options)


def controller_names() -> list[str]:
    """The registered controller names."""
    return list(_REGISTRY)


def controller_options(name: str) -> Options:
    """The options of a registered controller (empty for one that takes no parameter file).

    Raises
    ------
    ControllerError
        If the name is not registered.
    """
    try:
        return _REGISTRY[name].options
    except KeyError:
        raise ControllerError(f"unknown controller {name!r} (registered: "
                              f"{', '.join(_REGISTRY)})") from None


def controller_factory(name_or_spec: str) -> Callable[..., Controller]:
    """The factory of a registered name or of ``module:Class`` (imported if named by a string).

    Raises
    ------
    ControllerError
        If the name is unknown or the import fails.
    """
    if name_or_spec in _REGISTRY:
        factory = _REGISTRY[name_or_spec].factory
        return import_object(factory) if isinstance(factory, str) else factory
    if ":" in name_or_spec:
        return import_object(name_or_spec)
    raise ControllerError(
        f"unknown controller {name_or_spec!r} (registered: {', '.join(_REGISTRY)}; "
        "or give module:Class)"
    )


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
    factory = controller_factory(name_or_spec)
    controller = call_factory("controller", name_or_spec, factory,
                              passthrough=(ControllerError,), **kwargs)
    missing = [m for m in ("reset", "step") if not callable(getattr(controller, m, None))]
    if missing:
        raise ControllerError(
            f"{name_or_spec!r} made a {type(controller).__name__} without "
            f"{' and '.join(missing)} (see refrig.control.protocol.Controller)"
        )
    if not isinstance(user_attribute("controller", name_or_spec, controller, "name"), str):
        try:
            controller.name = name_or_spec
        except AttributeError as exc:
            raise ControllerError(f"{name_or_spec!r} made a controller without a name") from exc
    return controller
