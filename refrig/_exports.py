"""Lazy re-exports for the subpackages' ``__init__`` modules (PEP 562).

A subpackage lists its public names by module; a name is imported from its module on first use,
so ``import refrig.plant.signals`` (or ``refrig --help``) does not load CasADi, and the
subpackages can import each other's modules without import cycles through ``__init__``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from importlib import import_module


def lazy_exports(package: str, exports: Mapping[str, tuple[str, ...]]
                 ) -> tuple[list[str], Callable[[str], object], Callable[[], list[str]]]:
    """``(__all__, __getattr__, __dir__)`` for ``package`` from ``{module: (name, ...)}``.

    Examples
    --------
    >>> all_, getattr_, _ = lazy_exports("refrig.plant", {"signals": ("U_MIN",)})
    >>> all_, getattr_("U_MIN").tolist()
    (['U_MIN'], [10.0, 30.0])
    """
    where = {name: module for module, names in exports.items() for name in names}

    def __getattr__(name: str) -> object:
        try:
            module = where[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        return getattr(import_module(f"{package}.{module}"), name)

    def __dir__() -> list[str]:
        return sorted(where)

    return sorted(where), __getattr__, __dir__
