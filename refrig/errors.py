"""Errors raised by refrig, and the one way faults in code refrig calls are reported.

Three kinds of failure reach a user, and each ends in one line (see ``refrig.cli.main``):

* bad input (a file, an option, a scenario entry): a :class:`ValueError` whose message names the
  field and the allowed range;
* the plant leaving the region where its model holds: :class:`ValidRegionError`;
* a fault inside code that refrig calls but does not control, a user's controller or plant
  class (an exception in ``__init__``, ``reset`` or ``step``, or a value that is not what the
  protocol asks for): :class:`UserCodeError`, which names the object, the class, the method, the
  simulated time and the exception. :func:`call_user` wraps such a call.

:func:`warn` is the one-line warning used when refrig repairs something by itself (a damaged
cache rebuilt, a fallback taken).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

__all__ = [
    "MAX_MESSAGE_CHARS",
    "CacheWarning",
    "RefrigWarning",
    "UserCodeError",
    "ValidRegionError",
    "call_factory",
    "call_user",
    "describe",
    "one_line",
    "printable",
    "qualified",
    "user_attribute",
    "warn",
]

#: Longest message kept by :func:`one_line` (a CasADi or solver message can be pages long).
MAX_MESSAGE_CHARS = 400


class ValidRegionError(ValueError):
    """The plant left the region where its model holds.

    Raised, with the cause in the message, when a heat-exchanger zone would vanish (superheat
    lost, no subcooling), when a state leaves the property fits, or when an input or disturbance
    is not finite or outside its allowed range. Deriving from ValueError lets the CLI report it
    as a user-facing error.
    """


class CacheWarning(RuntimeWarning):
    """A cached artefact (compiled code, property fits) was missing or unusable and is rebuilt."""


class RefrigWarning(UserWarning):
    """Something went wrong and refrig repaired it (a cache rebuilt, a fallback taken)."""


def warn(message: str, category: type[Warning] = RefrigWarning) -> None:
    """Emit ``message`` as one warning of ``category`` (the CLI prints it as one line)."""
    warnings.warn(one_line(message), category, stacklevel=2)


def one_line(text: str, limit: int = MAX_MESSAGE_CHARS) -> str:
    """``text`` on one line (whitespace runs collapsed, other non-printable characters escaped:
    :func:`printable`), cut to ``limit`` characters."""
    flat = printable(" ".join(str(text).split()))
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."


def printable(text: str) -> str:
    """``text`` with every non-printable character written as its Python escape (``\\x1b``,
    ``\\x7f``, ``\\udc80``), so that a name from a file (a scenario's) printed to a terminal
    cannot carry terminal escapes, and one that is not UTF-8 prints at all.

    Examples
    --------
    >>> printable("pid2018 \\x1b[2J°C")
    'pid2018 \\\\x1b[2J°C'
    """
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def describe(exc: BaseException) -> str:
    """``"TypeName: message"`` of an exception, on one line."""
    text = one_line(str(exc))
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class UserCodeError(ValueError):
    """A fault inside a controller or a plant: an exception it raised or a bad value it returned.

    Deriving from ValueError lets every command report it as one line with exit code 2.

    Parameters
    ----------
    role : str
        ``"controller"`` or ``"plant"``.
    name : str
        What the user called it (``c1``, ``mypkg.ctrl:MyController``).
    where : str
        ``module.Class.method`` that failed.
    t_s : float or None
        Simulated time of the call, s (``None`` before the run starts: ``__init__``, import).
    problem : str
        The exception (``"RuntimeError: ..."``) or what was wrong with the value returned.
    """

    def __init__(self, role: str, name: str, where: str, t_s: float | None, problem: str):
        self.role = role
        self.name = name
        self.where = where
        self.t_s = t_s
        self.problem = problem
        when = "before the run" if t_s is None else f"at t = {t_s:g} s"
        super().__init__(f"{role} {name!r}: {where} failed {when}: {one_line(problem)}")


def qualified(obj: Any, method: str) -> str:
    """``module.Class.method`` for a bound call ``obj.method``."""
    cls = type(obj)
    module = cls.__module__
    prefix = "" if module in (None, "builtins", "__main__") else f"{module}."
    return f"{prefix}{cls.__qualname__}.{method}"


def call_user(role: str, name: str, obj: Any, method: str, *args: Any, t_s: float | None = None,
              passthrough: tuple[type[BaseException], ...] = ()) -> Any:
    """Call ``obj.method(*args)`` and attribute any exception to the object.

    Parameters
    ----------
    role, name : str
        As for :class:`UserCodeError`.
    obj : object
        The controller or plant.
    method : str
        The method to call.
    *args
        Its arguments.
    t_s : float, optional
        The simulated time, for the message.
    passthrough : tuple of exception types
        Exceptions that are part of the protocol and propagate unchanged (a plant's
        :class:`ValidRegionError`).

    Raises
    ------
    UserCodeError
        For any exception the call raises, ``SystemExit``, ``GeneratorExit`` and a bare
        ``BaseException`` included (user code does not end refrig's process), chained to it so
        that ``--debug`` shows the traceback. Only ``KeyboardInterrupt`` (Ctrl-C) propagates.
    """
    try:
        return getattr(obj, method)(*args)
    except passthrough:
        raise
    except (UserCodeError, KeyboardInterrupt):
        raise
    except BaseException as exc:
        raise UserCodeError(role, name, qualified(obj, method), t_s, describe(exc)) from exc


def user_attribute(role: str, name: str, obj: Any, attribute: str, default: Any = None) -> Any:
    """``getattr(obj, attribute, default)`` with a fault of the user's property attributed, as
    :func:`call_user` attributes a method's (a ``name`` property that raises).

    Raises
    ------
    UserCodeError
        If reading the attribute raises anything but ``AttributeError`` or ``KeyboardInterrupt``.
    """
    try:
        return getattr(obj, attribute, default)
    except (UserCodeError, KeyboardInterrupt):
        raise
    except BaseException as exc:
        raise UserCodeError(role, name, qualified(obj, attribute), None, describe(exc)) from exc


def call_factory(role: str, name: str, factory: Callable[..., Any], *,
                 passthrough: tuple[type[BaseException], ...] = (), **kwargs: Any) -> Any:
    """Call a controller or plant factory (``__init__`` of a class) and attribute its faults.

    ``passthrough`` exceptions (refrig's own, already clear, messages) propagate unchanged.
    """
    try:
        return factory(**kwargs)
    except passthrough:
        raise
    except (UserCodeError, KeyboardInterrupt):
        raise
    except BaseException as exc:
        module = getattr(factory, "__module__", None)
        qual = getattr(factory, "__qualname__", repr(factory))
        where = qual if module in (None, "builtins", "__main__") else f"{module}.{qual}"
        if isinstance(factory, type):
            where += ".__init__"
        raise UserCodeError(role, name, where, None, describe(exc)) from exc
