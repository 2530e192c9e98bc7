"""A ``dict`` that cannot be changed: the ``initial`` table of a
:class:`refrig.benchmark.scenario.Scenario`."""

from __future__ import annotations


class ReadOnlyDict(dict):
    """A ``dict`` that refuses every change (``TypeError``): a scenario's ``initial``.

    A scenario is handed to every controller's ``reset``; one that wrote into it would move the
    start of every run after it (the reference runs included), so the table cannot be changed.
    It is a ``dict`` all the same for every reader (``json``, ``dict(...)``, comparisons) and
    pickles as one (for the worker processes).

    Examples
    --------
    >>> d = ReadOnlyDict(a=1.0)
    >>> d["a"] = 2.0
    Traceback (most recent call last):
    ...
    TypeError: a scenario's initial values are read-only (make a copy: dict(scenario.initial))
    """

    def _refuse(self, *args, **kwargs):
        raise TypeError("a scenario's initial values are read-only (make a copy: "
                        "dict(scenario.initial))")

    __setitem__ = __delitem__ = __ior__ = _refuse
    clear = pop = popitem = setdefault = update = _refuse

    def __reduce__(self):
        return (type(self), (dict(self),))

    def copy(self) -> dict:
        """A changeable copy (a plain ``dict``)."""
        return dict(self)
