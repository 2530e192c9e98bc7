"""Controller parameter files: a controller's keyword arguments in TOML, read with checks.

``refrig simulate|benchmark --controller rmpc --params FILE.toml`` and the tuning search
(``refrig tune ... --out FILE.toml``) share this format::

    controller = "rmpc"          # the controller the parameters are for

    [params]                     # keyword arguments of the controller's factory
    W_y = [4.0, 1.0]
    K_I = [0.5, 0.1]
    e_th = [0.1, 0.2]
    N_p_s = 12.0
    N_u = 6
    observer_poles = [-1.5, -3.0, -4.5, -6.0]

    [provenance]                 # optional, free-form: where the parameters come from
    command = "refrig tune ..."

Only the parameters a controller declares in :data:`PARAMETER_SCHEMAS` may appear, each inside
its allowed range; :func:`read_params` raises :class:`ParamsFileError` (a ``ValueError``, so the
command line reports it in one line with exit code 2) naming the file, the field and the range.
Parameters left out keep the controller's defaults.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from refrig.files import dumps_toml

#: Top-level keys of a parameter file.
_TOP_KEYS = ("controller", "params", "provenance")


class ParamsFileError(ValueError):
    """A parameter file that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class Field:
    """One parameter of a controller: its kind and its allowed range.

    Parameters
    ----------
    name : str
        Keyword argument of the controller's factory.
    kind : {'float', 'int', 'vector', 'choice', 'bool'}
        ``vector``: ``size`` floats.
    low, high : float
        Allowed range (both ends included unless ``low_open``), per entry for a vector.
    size : int
        Number of entries of a vector.
    low_open : bool
        The lower end is excluded (``low < value``).
    choices : tuple of str
        Allowed values of a ``choice``.
    unit : str
        Unit, for the messages.
    """

    name: str
    kind: str
    low: float = -math.inf
    high: float = math.inf
    size: int = 1
    low_open: bool = False
    choices: tuple = ()
    unit: str = ""

    def describe(self) -> str:
        """The allowed values, in words (used in error messages)."""
        if self.kind == "choice":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind == "bool":
            return "true or false"
        lo = "(" if self.low_open else "["
        rng = f"{lo}{self.low:g}, {self.high:g}]"
        unit = f" {self.unit}" if self.unit else ""
        if self.kind == "int":
            return f"an integer in {rng}{unit}"
        if self.kind == "vector":
            return f"{self.size} numbers, each in {rng}{unit}"
        return f"a number in {rng}{unit}"

    def check(self, value: Any, where: str) -> Any:
        """The value in the form the factory takes (tuples for vectors), or raise."""
        def bad(problem: str = "") -> ParamsFileError:
            extra = f" ({problem})" if problem else ""
            return ParamsFileError(f"{where} = {value!r}{extra}: expected {self.describe()}")

        if self.kind == "bool":
            if not isinstance(value, bool):
                raise bad()
            return value
        if self.kind == "choice":
            if value not in self.choices:
                raise bad()
            return value
        if self.kind == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise bad("not an integer")
            if not self._in_range(value):
                raise bad("out of range")
            return int(value)
        entries = value if self.kind == "vector" else [value]
        if self.kind == "vector" and (not isinstance(value, list) or len(value) != self.size):
            raise bad()
        out = []
        for x in entries:
            if isinstance(x, bool) or not isinstance(x, int | float):
                raise bad("not a number")
            if math.isnan(x) or not self._in_range(float(x)):
                raise bad("out of range")
            out.append(float(x))
        return tuple(out) if self.kind == "vector" else out[0]

    def _in_range(self, x: float) -> bool:
        above = x > self.low if self.low_open else x >= self.low
        return above and x <= self.high


#: The parameters each controller accepts from a file (name -> Field). The ranges are what the
#: controller can be built with, not what is sensible: the tuning search has its own, narrower.
PARAMETER_SCHEMAS: dict[str, dict[str, Field]] = {
    "rmpc": {f.name: f for f in (
        Field("W_y", "vector", 0.0, 1e6, size=2),
        Field("W_end", "vector", 0.0, 1e6, size=2),
        Field("N_p_s", "float", 0.0, 3600.0, low_open=True, unit="s"),
        Field("N_u", "int", 1, 200),
        Field("control", "choice", choices=("constant", "linear")),
        Field("K_I", "vector", 0.0, 1e3, size=2),
        Field("e_th", "vector", 0.0, math.inf, size=2, unit="(°C, K)"),
        Field("observer_poles", "vector", -1e3, 0.0, size=4, unit="1/s"),
        Field("W_du", "vector", 0.0, 1e6, size=2, unit="(1/%², 1/Hz²)"),
        Field("observer_discretization", "choice", choices=("foh", "zoh", "predictor")),
        Field("solver", "choice", choices=("qp", "ipopt")),
        Field("reference_preview", "bool"),
    )},
}
#: ``rmpc-sci`` takes ``rmpc``'s parameters and those of its settled condition.
PARAMETER_SCHEMAS["rmpc-sci"] = {**PARAMETER_SCHEMAS["rmpc"], **{f.name: f for f in (
    Field("settle_window", "int", 2, 100000, unit="samples"),
    Field("settle_tol", "vector", 0.0, math.inf, size=2, unit="(°C, K)"),
)}}


def _schema(controller: str) -> dict[str, Field]:
    try:
        return PARAMETER_SCHEMAS[controller]
    except KeyError:
        raise ParamsFileError(
            f"controller {controller!r} takes no parameter file (those that do: "
            f"{', '.join(PARAMETER_SCHEMAS)})") from None


def check_params(controller: str, params: Mapping[str, Any], source: str = "<params>") -> dict:
    """Check a controller's parameters against its schema; the canonical keyword arguments.

    An observer pole must be strictly negative (the observer must be stable).

    Raises
    ------
    ParamsFileError
        Naming ``source``, the field and its allowed values.
    """
    schema = _schema(controller)
    out = {}
    for name, value in params.items():
        if name not in schema:
            raise ParamsFileError(
                f"{source}: unknown field params.{name} for {controller} (allowed: "
                f"{', '.join(schema)})")
        if isinstance(value, tuple):
            value = list(value)
        out[name] = schema[name].check(value, f"{source}: params.{name}")
    poles = out.get("observer_poles")
    if poles is not None and max(poles) >= 0:
        raise ParamsFileError(f"{source}: params.observer_poles = {list(poles)}: every pole "
                              "must be < 0 (a stable observer)")
    return out


def read_params(path: str | Path, controller: str) -> dict:
    """Read a parameter file for ``controller``: its checked keyword arguments.

    Raises
    ------
    ParamsFileError
        If the file cannot be read, is not TOML, is for another controller, has unknown keys
        or a value out of range; the message names the file and the field.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ParamsFileError(f"--params {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParamsFileError(f"--params {path}: cannot read it: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParamsFileError(f"--params {path}: not valid TOML: {exc}") from None
    unknown = [k for k in data if k not in _TOP_KEYS]
    if unknown:
        raise ParamsFileError(f"{path}: unknown top-level key {unknown[0]!r} (allowed: "
                              f"{', '.join(_TOP_KEYS)})")
    named = data.get("controller")
    if named is not None and named != controller:
        raise ParamsFileError(f"{path}: controller = {named!r}, but the parameters are given "
                              f"to {controller!r}")
    params = data.get("params")
    if not isinstance(params, dict):
        raise ParamsFileError(f"{path}: needs a [params] table")
    if "provenance" in data and not isinstance(data["provenance"], dict):
        raise ParamsFileError(f"{path}: provenance must be a table")
    return check_params(controller, params, str(path))


def read_provenance(path: str | Path) -> dict:
    """The free-form ``[provenance]`` table of a parameter file (empty if it has none)."""
    data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    return dict(data.get("provenance", {}))


def params_toml(controller: str, params: Mapping[str, Any],
                provenance: Mapping[str, Any] | None = None, comment: str = "") -> str:
    """The text of a parameter file (checked first; written by :func:`refrig.files.dumps_toml`,
    floats in a form that reads back exactly).

    Parameters
    ----------
    controller : str
    params : mapping
        Keyword arguments, checked by :func:`check_params`.
    provenance : mapping, optional
        Flat table of numbers, strings, booleans or lists of those.
    comment : str
        Lines put at the top as TOML comments.
    """
    checked = check_params(controller, params)
    doc: dict[str, Any] = {"controller": controller, "params": checked}
    if provenance:
        doc["provenance"] = dict(provenance)
    head = "".join(f"# {line}".rstrip() + "\n" for line in comment.splitlines())
    return head + dumps_toml(doc)
