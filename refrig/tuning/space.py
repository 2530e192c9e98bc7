"""The search spaces of ``refrig tune``: which controller options are searched, in which order.

A search space is a controller and a list of its options (:mod:`refrig.control.options`); each
option's :class:`~refrig.control.options.Search` gives its dimensions (Optuna names, ranges, log
flags) and how a point of the space maps to the option's value. The named spaces
(:data:`NAMED_SPACES`) are declared by option names:

``rmpc`` (:data:`RMPC_SPACE`)
    The ratio of the ``W_y`` entries, ``K_I``, ``e_th``, ``N_p``, ``N_u`` and a scale of the
    observer poles. ``W_y`` enters as the ratio of its entries: the cost has no input weight, so
    scaling ``W_y`` leaves the optimal control unchanged (the tuning chapter shows J constant
    along the diagonals of its W_y grid); ``W_y = (ratio, 1)``.
``rmpc-sci`` (:data:`RMPC_SCI_SPACE`)
    That of ``rmpc``, the two parameters of the settled condition of
    :func:`refrig.control.rmpc_variants.make_rmpc_sci` (the window, and the tolerance as a ratio
    to ``e_th``, the form of its default ``settle_tol = 0.4 e_th``), and the weights of the input
    moves ``W_du`` (:class:`refrig.control.rmpc.RMPC`), which the paper's cost does not have:
    without them the output-only cost asks for deadbeat-like moves, which ring on the plant that
    the identified model only approximates. Their lower end,
    :data:`~refrig.control.options.NO_MOVE_WEIGHT`, is negligible against the output terms (the
    warm start uses it for "no weight").
``rmpc-moves`` (:data:`RMPC_MOVES_SPACE`)
    ``rmpc``'s with the two move weights: the paper's controller with the one knob its cost
    lacks (``refrig tune --space rmpc-moves``).
``ofmpc-adaptive-ci-superheat`` (:data:`SPACE_SEARCHES`)
    The conditional integral of ``ofmpc-adaptive-ci`` on the superheat alone: its gain
    ``K_I = (0, K_I_2)``, its threshold ``e_th = (0, e_th_2)`` (a threshold of 0 sums nothing:
    the temperature has no integral) and the condition's filter ``ci_filter_s``, three
    dimensions. With ``refrig tune --params`` fixing the rest at a chosen ``ofmpc-adaptive``, it
    asks what the integral adds to that design without spending the search on the eight
    quantities already chosen. The temperature's entry is left out because ``ofmpc-adaptive-ci``'s
    own search drove it to the lower end of its range (the noise chapter shows it), where a log
    range cannot reach 0.

Any other registered controller whose options have search ranges has its own space, named
after it: those options in their declared order.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any, NamedTuple

from refrig.benchmark.registry import controller_names, controller_options
from refrig.control.options import Option, Search

__all__ = [
    "NAMED_SPACES",
    "RMPC_MOVES_SPACE",
    "RMPC_SCI_SPACE",
    "RMPC_SPACE",
    "SPACE_SEARCHES",
    "TRIAL_COLUMNS",
    "Dimension",
    "SearchError",
    "distributions",
    "from_params",
    "space_controller",
    "space_dimensions",
    "space_of",
    "space_reference",
    "spaces",
    "to_params",
    "trials_space",
    "warm_start_params",
]


class SearchError(ValueError):
    """Settings that do not fit the stored study, or a search that cannot start."""


class Dimension(NamedTuple):
    """One searched quantity, as an option's :class:`~refrig.control.options.Search` makes it
    (its Optuna name, range, log scale, integer values)."""

    name: str
    low: float
    high: float
    log: bool = False
    integer: bool = False

    def distribution(self):
        """The Optuna distribution of this dimension."""
        from optuna.distributions import FloatDistribution, IntDistribution

        if self.integer:
            return IntDistribution(int(self.low), int(self.high), log=self.log)
        return FloatDistribution(float(self.low), float(self.high), log=self.log)


#: The options of ``rmpc``'s space, in the order of its dimensions.
_RMPC = ("W_y", "K_I", "e_th", "N_p_s", "N_u", "observer_poles")

#: The named search spaces: ``{name: (controller, the options searched, in order)}``.
NAMED_SPACES: dict[str, tuple[str, tuple[str, ...]]] = {
    "rmpc": ("rmpc", _RMPC),
    "rmpc-sci": ("rmpc-sci", (*_RMPC, "settle_window", "settle_tol", "W_du")),
    "rmpc-moves": ("rmpc", (*_RMPC, "W_du")),
    "ofmpc-adaptive-ci-superheat": ("ofmpc-adaptive-ci", ("K_I", "e_th", "ci_filter_s")),
}

#: Searches a named space gives some of its options in place of the controller's:
#: ``{space: {option: Search}}``.
SPACE_SEARCHES: dict[str, dict[str, Search]] = {
    "ofmpc-adaptive-ci-superheat": {
        "K_I": Search(1e-3, 3.0, log=True, form="scale", dimension="K_I_2", base=(0.0, 1.0),
                      start=(0.0, 1e-3),
                      meanings=("K_I = (0, K_I_2): the superheat's integral gain",)),
        "e_th": Search(0.01, 3.0, log=True, form="scale", dimension="e_th_2",
                       base=(0.0, 1.0), start=(0.0, 0.3),
                       meanings=("e_th = (0, e_th_2): the superheat's threshold, K",)),
    },
}

#: The space whose options :func:`to_params` and :func:`from_params` use when none is named
#: (every option of the other named spaces, in their order).
_UNION = "rmpc-sci"


def spaces() -> dict[str, tuple[str, tuple[Option, ...]]]:
    """Every search space ``refrig tune`` knows: ``{name: (controller, options)}``, the named
    ones first, then each registered controller's own (its options with a search range)."""
    out = {name: (c, tuple(_searched_as(o, SPACE_SEARCHES.get(name, {}))
                           for o in controller_options(c).select(names)))
           for name, (c, names) in NAMED_SPACES.items()}
    for c in controller_names():
        if c not in out and controller_options(c).searched():
            out[c] = (c, controller_options(c).searched())
    return out


def _searched_as(option: Option, searches: Mapping[str, Search]) -> Option:
    return replace(option, search=searches[option.name]) if option.name in searches else option


def _space(name: str) -> tuple[str, tuple[Option, ...]]:
    try:
        return spaces()[name]
    except KeyError:
        raise SearchError(f"no search space {name!r} (spaces: {', '.join(spaces())})") from None


def space_controller(name: str) -> str:
    """The controller whose parameters the points of space ``name`` are."""
    return _space(name)[0]


def space_dimensions(name: str) -> tuple[Dimension, ...]:
    """The dimensions of space ``name``, in order."""
    return tuple(Dimension(*d) for o in _space(name)[1] for d in o.dimensions())


def space_of(controller: str) -> tuple[Dimension, ...]:
    """The search space of a controller (its own), or a space by name.

    Raises
    ------
    SearchError
        If the controller has none.
    """
    known = spaces()
    if controller not in known:
        own = sorted({c for c, _ in known.values()})
        raise SearchError(f"--controller {controller}: no search space (controllers with "
                          f"one: {', '.join(own)})")
    return space_dimensions(controller)


def space_reference(name: str) -> str:
    """Where the space is in the code, for a parameter file's provenance."""
    constant = name.upper().replace("-", "_") + "_SPACE"
    if constant in globals():
        return f"{__name__}.{constant}"
    return f"{__name__}.space_dimensions({name!r})"


def distributions(space: tuple[Dimension, ...] | None = None) -> dict:
    """``{name: optuna distribution}`` of a space (default :data:`RMPC_SPACE`)."""
    return {d.name: d.distribution() for d in (RMPC_SPACE if space is None else space)}


def _options(space: str | None) -> tuple[Option, ...]:
    return _space(_UNION if space is None else space)[1]


def to_params(values: Mapping[str, float], space: str | None = None) -> dict:
    """The controller keyword arguments of a point of a space.

    Parameters
    ----------
    values : mapping
        ``{dimension: value}``.
    space : str, optional
        The space's name; default the options of the named spaces, each option that has all
        its dimensions in ``values`` (so a point of :data:`RMPC_SCI_SPACE` gives
        ``settle_window`` and ``settle_tol`` too, and one of it or of :data:`RMPC_MOVES_SPACE`
        ``W_du``).

    Examples
    --------
    >>> to_params({"W_y_ratio": 2.0, "K_I_1": 0.5, "K_I_2": 0.1, "e_th_1": 0.1,
    ...            "e_th_2": 0.2, "N_p_s": 12.0, "N_u": 6, "pole_scale": 0.5})["observer_poles"]
    (-0.5, -1.0, -1.5, -2.0)
    >>> to_params({"W_y_ratio": 2.0, "K_I_1": 0.5, "K_I_2": 0.1, "e_th_1": 0.1,
    ...            "e_th_2": 0.2, "N_p_s": 12.0, "N_u": 6, "pole_scale": 0.5,
    ...            "settle_window": 20, "settle_tol_ratio": 0.5})["settle_tol"]
    (0.05, 0.1)
    """
    params: dict[str, Any] = {}
    for o in _options(space):
        if all(n in values for n in o.dimension_names()):
            params[o.name] = o.point_to_value(values, params)
    return params


def from_params(params: Mapping[str, Any], space: str | None = None) -> dict:
    """The point of a space of controller keyword arguments (the inverse of :func:`to_params`;
    the observer poles must be a multiple of the paper's, and a ``settle_tol``, if given, a
    multiple of ``e_th``).

    Raises
    ------
    ValueError
        If the poles are not a common multiple of the paper's, or ``settle_tol`` not a multiple
        of ``e_th``.
    """
    point: dict[str, float] = {}
    for o in _options(space):
        if o.name in params:
            point.update(o.value_to_point(params[o.name], params))
    return point


#: The columns of a trials table (:func:`refrig.tuning.search.trials_table`) that are not
#: dimensions of its space; every other column is one.
TRIAL_COLUMNS = ("number", "state", "value", "J_c2", "J_c1", "fail_reason", "origin",
                 "best_so_far")


def trials_space(trials, space: str | None = None) -> str:
    """The search space the trials of a table (:func:`refrig.tuning.search.trials_table`, or
    its CSV read back) are points of: ``space`` if given, else the one space whose dimensions
    are exactly the table's parameter columns (every column but :data:`TRIAL_COLUMNS`).

    A space is never guessed from a part of the columns: a table of ``rmpc-moves`` read as one
    of ``rmpc`` would lose the move weights and run another controller.

    Raises
    ------
    SearchError
        If ``space`` is unknown or its dimensions are not the table's parameter columns, or no
        space (or more than one) has the table's parameter columns as dimensions.
    """
    columns = [str(c) for c in trials.columns if c not in TRIAL_COLUMNS]
    if space is not None:
        dims = [d.name for d in space_dimensions(space)]
        missing = [n for n in dims if n not in columns]
        if missing:
            raise SearchError(f"no column {missing[0]!r}, a dimension of space {space!r} "
                              f"({', '.join(dims)})")
        extra = [c for c in columns if c not in dims]
        if extra:
            raise SearchError(f"column {extra[0]!r} is not a dimension of space {space!r} "
                              f"({', '.join(dims)}): the trials are of another space")
        return space
    found = [name for name in spaces()
             if sorted(d.name for d in space_dimensions(name)) == sorted(columns)]
    if len(found) == 1:
        return found[0]
    if found:
        raise SearchError(f"its parameter columns are the dimensions of the spaces "
                          f"{', '.join(found)}: give --space")
    raise SearchError(f"its parameter columns ({', '.join(columns) or 'none'}) are the "
                      "dimensions of no search space (spaces: "
                      + "; ".join(f"{n}: {', '.join(d.name for d in space_dimensions(n))}"
                                  for n in spaces()) + ")")


def warm_start_params(space: str) -> dict:
    """The parameters of a search's trial 0: each option's default (for ``rmpc``, the paper's),
    or its search's start (``rmpc-sci``'s default settled condition, ``settle_tol`` 0.4
    ``e_th``; the smallest move weight of the space,
    :data:`~refrig.control.options.NO_MOVE_WEIGHT`)."""
    params: dict[str, Any] = {}
    for o in _space(space)[1]:
        params[o.name] = o.start_value(params)
    return params


#: The search space of ``rmpc`` (its options with a search range, in the stored order).
RMPC_SPACE: tuple[Dimension, ...] = space_dimensions("rmpc")
#: The search space of ``rmpc-sci``: ``rmpc``'s, the settled condition and the move weights.
RMPC_SCI_SPACE: tuple[Dimension, ...] = space_dimensions("rmpc-sci")
#: ``rmpc``'s space with the two move weights (``refrig tune --space rmpc-moves``).
RMPC_MOVES_SPACE: tuple[Dimension, ...] = space_dimensions("rmpc-moves")
