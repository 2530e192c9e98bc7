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

Only the options a controller declares (its :class:`~refrig.control.options.Options`, given by
the caller: the registry's ``controller_options(name)``) may appear, each inside its allowed
range; :func:`read_params` raises :class:`ParamsFileError` (a ``ValueError``, so the command line
reports it in one line with exit code 2) naming the file, the field and the range. Parameters
left out keep the controller's defaults.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from refrig.control.options import OptionError, Options
from refrig.files import InputFileError, dumps_toml, loads_toml, read_input_text

__all__ = ["ParamsFileError", "check_params", "params_toml", "read_params", "read_provenance"]

#: Top-level keys of a parameter file.
_TOP_KEYS = ("controller", "params", "provenance")


class ParamsFileError(ValueError):
    """A parameter file that cannot be used; the message names the file and the field."""


def check_params(controller: str, params: Mapping[str, Any], options: Options,
                 source: str = "<params>") -> dict:
    """Check a controller's parameters against its options; the canonical keyword arguments.

    An observer pole must be strictly negative (the observer must be stable).

    Parameters
    ----------
    controller : str
        The controller's name, for the messages.
    params : mapping
        Keyword arguments.
    options : Options
        The controller's options (empty: it takes no parameter file).
    source : str
        Where the parameters come from, for the messages.

    Raises
    ------
    ParamsFileError
        Naming ``source``, the field and its allowed values.
    """
    if not options:
        raise ParamsFileError(f"controller {controller!r} takes no parameter file (it declares "
                              "no options)")
    out = {}
    for name, value in params.items():
        if name not in options:
            raise ParamsFileError(
                f"{source}: unknown field params.{name} for {controller} (allowed: "
                f"{', '.join(options)})")
        if isinstance(value, tuple):
            value = list(value)
        try:
            out[name] = options[name].check(value, f"{source}: params.{name}")
        except OptionError as exc:
            raise ParamsFileError(str(exc)) from None
    poles = out.get("observer_poles")
    if poles is not None and max(poles) >= 0:
        raise ParamsFileError(f"{source}: params.observer_poles = {list(poles)}: every pole "
                              "must be < 0 (a stable observer)")
    return out


def read_params(path: str | Path, controller: str, options: Options,
                other_controller: bool = False) -> dict:
    """Read a parameter file for ``controller`` (whose options are ``options``): its checked
    keyword arguments.

    Parameters
    ----------
    path : str or Path
    controller : str
    options : Options
        ``controller``'s options.
    other_controller : bool
        Also take a file written for another controller, as long as every one of its
        parameters is an option of ``controller`` in range (``refrig tune --params``: the
        chosen parameters of ``ofmpc-adaptive`` as the fixed part of a search of
        ``ofmpc-adaptive-ci``, whose options extend them).

    Raises
    ------
    ParamsFileError
        If the file cannot be read, is not TOML, is for another controller (unless
        ``other_controller``), has unknown keys or a value out of range; the message names the
        file and the field.
    """
    path = Path(path)
    try:
        data = loads_toml(read_input_text(path, f"--params {path}"))
    except FileNotFoundError:
        raise ParamsFileError(f"--params {path}: no such file") from None
    except InputFileError as exc:
        raise ParamsFileError(str(exc)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParamsFileError(f"--params {path}: cannot read it: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParamsFileError(f"--params {path}: not valid TOML: {exc}") from None
    unknown = [k for k in data if k not in _TOP_KEYS]
    if unknown:
        raise ParamsFileError(f"{path}: unknown top-level key {unknown[0]!r} (allowed: "
                              f"{', '.join(_TOP_KEYS)})")
    named = data.get("controller")
    if named is not None and named != controller and not other_controller:
        raise ParamsFileError(f"{path}: controller = {named!r}, but the parameters are given "
                              f"to {controller!r}")
    params = data.get("params")
    if not isinstance(params, dict):
        raise ParamsFileError(f"{path}: needs a [params] table")
    if "provenance" in data and not isinstance(data["provenance"], dict):
        raise ParamsFileError(f"{path}: provenance must be a table")
    return check_params(controller, params, options, str(path))


def read_provenance(path: str | Path) -> dict:
    """The free-form ``[provenance]`` table of a parameter file (empty if it has none)."""
    data = loads_toml(read_input_text(path))
    return dict(data.get("provenance", {}))


def params_toml(controller: str, params: Mapping[str, Any], options: Options,
                provenance: Mapping[str, Any] | None = None, comment: str = "") -> str:
    """The text of a parameter file (checked first; written by :func:`refrig.files.dumps_toml`,
    floats in a form that reads back exactly).

    Parameters
    ----------
    controller : str
    params : mapping
        Keyword arguments, checked by :func:`check_params`.
    options : Options
        The controller's options.
    provenance : mapping, optional
        Flat table of numbers, strings, booleans or lists of those.
    comment : str
        Lines put at the top as TOML comments.
    """
    checked = check_params(controller, params, options)
    doc: dict[str, Any] = {"controller": controller, "params": checked}
    if provenance:
        doc["provenance"] = dict(provenance)
    head = "".join(f"# {line}".rstrip() + "\n" for line in comment.splitlines())
    return head + dumps_toml(doc)
