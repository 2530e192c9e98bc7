"""The optional dependencies of refrig, grouped as the extras of ``pyproject.toml``, and the one
error that names the extra to install when a command needs one that is missing.

``pip install refrig`` gives what ``simulate``, ``benchmark``, ``scenario``, ``evaluate`` and
the rest of the command line need. The extras add what a part needs beyond that:

========  ===========================================================  ======================
extra     for                                                          modules it brings
========  ===========================================================  ======================
tune      ``refrig tune`` (Optuna; ``--dask``: Dask distributed)        optuna, distributed
bench     ``bench/peers.py``: the peer MPC tools timed beside refrig   do_mpc, qpsolvers
gym       ``refrig.gym``: the benchmark as a Gymnasium environment     gymnasium
book      building and testing the book (Jupyter Book 1, nbval, ...)   jupyter_book, nbval
========  ===========================================================  ======================

:func:`require` imports a module of an extra, or raises :class:`MissingExtraError`, whose one
line says who needs it and what to type: ``refrig tune needs the 'tune' extra: pip install
'refrig[tune]' (No module named 'optuna')``.
"""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["EXTRAS", "MissingExtraError", "install_hint", "require"]

#: The modules each extra of ``pyproject.toml`` provides (the names imported, not the
#: distributions), the ones :func:`require` may be asked for; tests/test_extras.py checks that
#: every extra here is declared in ``pyproject.toml``.
EXTRAS: dict[str, tuple[str, ...]] = {
    "tune": ("optuna", "cmaes", "distributed"),
    "bench": ("do_mpc", "qpsolvers"),
    "gym": ("gymnasium",),
    "book": ("jupyter_book", "jupytext", "nbval", "optuna", "gymnasium"),
}


class MissingExtraError(ImportError, ValueError):
    """A module of an extra is not installed.

    An ImportError (it is one) and a ValueError, so that the command line reports it in one
    line with exit code 2, as any other input the user can fix.
    """


def install_hint(extra: str) -> str:
    """The command that installs ``extra``: ``pip install 'refrig[EXTRA]'`` (quoted for the
    shells that expand brackets)."""
    return f"pip install 'refrig[{extra}]'"


def require(extra: str, module: str, needed_by: str) -> ModuleType:
    """Import ``module`` of ``extra``, or fail with a message that names the extra.

    Parameters
    ----------
    extra : str
        A key of :data:`EXTRAS`.
    module : str
        The module to import; one of ``EXTRAS[extra]``.
    needed_by : str
        Who needs it, for the message (``"refrig tune"``, ``"refrig.gym"``).

    Returns
    -------
    module
        The imported module.

    Raises
    ------
    MissingExtraError
        If ``module`` cannot be imported: ``{needed_by} needs the '{extra}' extra: pip install
        'refrig[{extra}]' ({the ImportError})``.
    ValueError
        If ``module`` is not a module of ``extra`` (a mistake in refrig).
    """
    if module not in EXTRAS.get(extra, ()):
        raise ValueError(f"{module!r} is not a module of the extra {extra!r} (extras: "
                         + ", ".join(f"{k}: {', '.join(v)}" for k, v in EXTRAS.items()) + ")")
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtraError(f"{needed_by} needs the '{extra}' extra: {install_hint(extra)} "
                                f"({exc})", name=module) from exc
