"""The benchmark's plant as a Gymnasium environment.

An episode is one run of a scenario, stepped the way
:func:`~refrig.benchmark.runner.run_closed_loop` runs a controller (both drive a
:class:`refrig.benchmark.runner.PlantLoop`): at every sample ``t_k = k Ts`` (k = 0 .. N) the policy sees the measured outputs and the references
of ``t_k`` and answers with the inputs, which are saturated to the plant's limits and held over
``[t_k, t_k+1)``; the measurement noise of the whole episode is drawn from its seed before it
starts. An episode has N + 1 steps: the inputs of the last one are recorded, not applied (as in
the runner). So an episode's record (:meth:`RefrigEnv.record`) is the DataFrame the runner gives
a controller that answers the same, to the last bit, and its indices and J are computed from it
with :mod:`refrig.benchmark.indices` exactly like those of the study's controllers
(:meth:`RefrigEnv.score`).

**Observation** (float64, :func:`observation_names`): ``y1`` (Tsec_evap_out °C) and ``y2``
(TSH K) as measured (noisy under noise), ``r1`` (°C) and ``r2`` (K); with
``observe_disturbances=True`` also the four disturbances of ``t_k`` (°C, kg/s, °C, kg/s), which
the benchmark's controllers do not see. Bounds: :data:`OBSERVATION_BOUNDS`.

**Action**: the inputs ``(Av %, N Hz)`` within :data:`refrig.plant.signals.U_MIN` ..
:data:`~refrig.plant.signals.U_MAX`; with ``normalize_actions=True``, ``[-1, 1]`` each, mapped
linearly onto those limits. An action outside is saturated, as the runner saturates a
controller's inputs; the record keeps what was asked (``u1_cmd, u2_cmd``).

**Reward**: the benchmark's criterion cut into samples. J against a reference controller
(C2 by default) is ``sum_e w_e R_e / sum_e w_e`` over the relative entries ``R_e = I_e /
I_e^ref`` (:mod:`refrig.benchmark.indices`), and every raw index ``I_e`` is a sum over samples:
``|e_i(k)| Ts`` for an IAE, ``(t_k - t_c) |e_i(k)| Ts`` inside its window for an ITAE,
``|u_j(k) - u_j(k-1)|`` for an IAVU. The reward of step k is minus the share of J of what that
step decided: the input change ``u(k) - u(k-1)`` (none at k = 0) and the errors at the sample it
leads to, ``t_{k+1}`` (the first step also carries the errors at ``t_0``), each term divided by
the reference's index and weighted as in J. The errors are those of the plant's outputs
(``y1_true, y2_true``, the headline under noise: :mod:`refrig.benchmark.noise`). ``I_e^ref``
are the indices of the reference controller's run of the same scenario on the same plant
*without noise*, made once per environment (a fixed scale: a run per noise seed would double
the cost of an episode). So an episode's return is ``-J`` against that clean reference run up to
rounding (``-1`` for the reference itself). Under noise that is not the benchmark's J, which
divides by the reference's run at the same noise seed (the noise inflates every IAVU, the
reference's too): with ``reward_per_seed=True`` the scale is that run, made at every
:meth:`~RefrigEnv.reset`, and the return is ``-J`` as :meth:`RefrigEnv.score` gives it. An
entry whose reference index is 0 has no per-sample share (its ratio is 1 or inf,
:func:`~refrig.benchmark.indices.ratio`) and is left out. Leaving the plant's valid region ends
the episode (terminated) with an extra ``-termination_penalty``.

**Episode end**: truncated at the scenario's last sample; terminated when the plant leaves its
valid region (:class:`refrig.errors.ValidRegionError`), the record then holding the samples up
to and including the one whose step failed.

Examples
--------
The registered environment (pid2018) with a policy that holds the initial inputs, open loop:
the episode runs to the scenario's end, its return is minus its J against C2, and its score
is the benchmark's (an open loop does far worse than C2: J well above 1).

>>> import gymnasium
>>> import refrig.gym  # registers refrig/PID2018-v0
>>> env = gymnasium.make("refrig/PID2018-v0")
>>> obs, info = env.reset(seed=1)
>>> list(obs) == [*info["y_true"], *env.unwrapped.scenario.r0]  # y (no noise here), r
True
>>> u0, total, done = info["u0"], 0.0, False  # the initial inputs (Av %, N Hz)
>>> while not done:
...     obs, reward, terminated, truncated, info = env.step(u0)
...     total, done = total + reward, terminated or truncated
>>> len(env.unwrapped.record()) == env.unwrapped.scenario.n_steps + 1, truncated
(True, True)
>>> score = env.unwrapped.score()  # relative entries and J against C1 and C2
>>> bool(score.loc["J", "c2"] > 1), bool(abs(total + score.loc["J", "c2"]) < 1e-9)
(True, True)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import ClassVar

import numpy as np
import pandas as pd

from refrig.benchmark.indices import iae, iavu, itae, raw_indices, relative_table, weight_of
from refrig.benchmark.runner import (
    PartialRunError,
    PlantLoop,
    new_simulator,
    real_pair,
    run_closed_loop,
)
from refrig.benchmark.scenario import load_scenario
from refrig.gym.registration import require_gymnasium
from refrig.plant.signals import DISTURBANCES, RANGES, U_MAX, U_MIN

gymnasium = require_gymnasium()
spaces = gymnasium.spaces

__all__ = ["ACTION_NAMES", "OBSERVATION_BOUNDS", "RefrigEnv", "observation_names"]

#: The two actions, in order (Av %, N Hz).
ACTION_NAMES = ("Av_pct", "N_Hz")

#: Bounds of each observation (its unit). The outputs: the plant's true ``y1`` lies between the
#: evaporating temperature, above -50.2 °C (R404A's saturation temperature at 0.8 bar, the
#: lowest evaporating pressure of the property fits: below it the plant leaves its valid
#: region), and the glycol inlet, at most -10 °C (:data:`refrig.plant.signals.RANGES`); the
#: superheat ``y2`` between 0 (the superheated zone must exist) and their difference, 40.2 K.
#: The bounds widen both by about 10 K, 25 standard deviations of the stress noise level
#: (``sensor-4x``, 0.4 K), so a measured value stays inside (a value outside, under a larger
#: numeric σ, is returned as it is: the record is what counts). The references and the
#: disturbances: their validity ranges, which every scenario is checked against.
OBSERVATION_BOUNDS = {
    "y1": (-60.0, 0.0),
    "y2": (-10.0, 50.0),
    "r1": (RANGES["r1"].lo, RANGES["r1"].hi),
    "r2": (RANGES["r2"].lo, RANGES["r2"].hi),
    **{d: (RANGES[d].lo, RANGES[d].hi) for d in DISTURBANCES},
}


def observation_names(observe_disturbances: bool = False) -> tuple[str, ...]:
    """The entries of an observation, in order: ``y1, y2, r1, r2`` (and the disturbances)."""
    return ("y1", "y2", "r1", "r2", *(DISTURBANCES if observe_disturbances else ()))


def _check_flag(value, field: str) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{field} = {value!r}: expected True or False")  # noqa: TRY004 - bad input is a ValueError (one line, exit 2)
    return bool(value)


def _noise_pair(noise) -> tuple[float, float] | None:
    """``noise`` (None, a level name or numeric text, one σ or a pair) as a σ pair or None."""
    from refrig.benchmark.noise import parse_noise
    from refrig.benchmark.uncertainty import check_noise_pair

    if noise is None:
        return None
    if isinstance(noise, str):
        noise = parse_noise(noise, field="noise")
    elif isinstance(noise, bool) or not isinstance(noise, int | float | Sequence | np.ndarray):
        raise ValueError(  # noqa: TRY004 - bad input is a ValueError (one line, exit 2)
            f"noise = {noise!r}: expected None, a level name, one σ or a pair (°C, K)")
    elif isinstance(noise, np.ndarray):
        noise = noise.tolist()
    return check_noise_pair(noise, "noise")


class RefrigEnv(gymnasium.Env):
    """The benchmark's plant as a Gymnasium environment (the module docstring describes the
    observations, the actions, the reward and the end of an episode).

    Parameters
    ----------
    scenario : str or Path
        A scenario name (``pid2018``, ``capacity-stress``) or TOML file
        (:func:`refrig.benchmark.scenario.load_scenario`).
    noise : str, float or pair of floats, optional
        Measurement noise: a level of :data:`refrig.benchmark.noise.NOISE_LEVELS` (``sensor``,
        ``sensor-4x``), or σ on (y1 °C, y2 K), one for both or a pair, each in [0,
        :data:`~refrig.benchmark.noise.NOISE_MAX`], not both 0. None: no noise.
    plant_params : str or Path, optional
        A plant parameter file (a variant, ``refrig plant sample``): the plant is built from it
        and every episode starts from its own steady state at the scenario's initial references
        (:class:`refrig.benchmark.mismatch.PlantFile`).
    plant : PlantSimulator-like, optional
        Another plant (``Ts_s``, ``reset``, ``step``, as
        :func:`~refrig.benchmark.runner.run_closed_loop` takes); not with ``plant_params``.
    observe_disturbances : bool
        Add the four disturbances to the observation.
    normalize_actions : bool
        Actions in ``[-1, 1]`` mapped onto the input limits, instead of (Av %, N Hz).
    reward_reference : str
        The controller whose clean run scales the reward (a registered name; ``c2`` as in the
        benchmark's J).
    reward_per_seed : bool
        Scale the reward by the reference's run at each episode's noise seed instead of its
        clean run: the return is then ``-J`` against it exactly, the J :meth:`score` gives, at
        the cost of one reference run per :meth:`reset`.
    termination_penalty : float
        Subtracted from the reward of a step that leaves the valid region, in units of J, in
        [0, 1e6]; the default 1 costs as much again as the whole episode of the reward's
        reference (whose return is -1).
    render_mode : None
        No rendering (:meth:`record` gives the run, which the project's figures can draw).

    Attributes
    ----------
    scenario : Scenario
        The scenario the episodes run (started on the plant of ``plant_params``).
    noise_std : tuple of 2 floats or None
    noise_seed : int or None
        The seed of the current episode's noise (the ``seed`` of :meth:`reset`, else drawn
        from the environment's generator); None without noise.

    Raises
    ------
    ValueError
        An argument out of its range (the message names it and the range); a scenario that
        cannot be read (:class:`~refrig.benchmark.scenario.ScenarioError`); a variant that
        cannot hold the initial references
        (:class:`~refrig.benchmark.mismatch.UnreachableStart`).
    """

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(self, scenario: str | Path = "pid2018", noise=None,
                 plant_params: str | Path | None = None, *, plant=None,
                 observe_disturbances: bool = False, normalize_actions: bool = False,
                 reward_reference: str = "c2", reward_per_seed: bool = False,
                 termination_penalty: float = 1.0,
                 render_mode: str | None = None):
        from refrig.benchmark.registry import controller_names

        if not isinstance(scenario, str | Path):
            raise ValueError(  # noqa: TRY004 - bad input is a ValueError (one line, exit 2)
                f"scenario = {scenario!r}: expected a scenario name or a TOML file")
        self.observe_disturbances = _check_flag(observe_disturbances, "observe_disturbances")
        self.normalize_actions = _check_flag(normalize_actions, "normalize_actions")
        self.reward_per_seed = _check_flag(reward_per_seed, "reward_per_seed")
        if render_mode is not None:
            raise ValueError(f"render_mode = {render_mode!r}: the environment has no rendering "
                             "(allowed: None)")
        self.render_mode = None
        names = tuple(controller_names())
        if reward_reference not in names:
            raise ValueError(f"reward_reference = {reward_reference!r}: expected one of {names}")
        self.reward_reference = reward_reference
        if (isinstance(termination_penalty, bool)
                or not isinstance(termination_penalty, int | float | np.floating)
                or not math.isfinite(termination_penalty)
                or not 0 <= termination_penalty <= 1e6):
            raise ValueError(f"termination_penalty = {termination_penalty!r} is outside the "
                             "allowed range [0, 1e6] (units of J)")
        self.termination_penalty = float(termination_penalty)
        self.noise_std = _noise_pair(noise)
        self.scenario = load_scenario(scenario)
        self.plant_params = None if plant_params is None else str(plant_params)
        if plant_params is not None:
            from refrig.benchmark.mismatch import PlantFile

            if plant is not None:
                raise ValueError("plant_params builds the project's plant from a file; it "
                                 "cannot be combined with plant")
            if not isinstance(plant_params, str | Path) or not Path(plant_params).is_file():
                raise ValueError(f"plant_params = {plant_params!r}: no such file (expected a "
                                 "plant parameter file, e.g. from refrig plant sample)")
            plant_file = PlantFile(plant_params)
            self.scenario = plant_file.start(self.scenario)
            plant = plant_file.simulator()
        self._plant = new_simulator() if plant is None else plant
        # checks the plant's sampling period against the scenario's before anything runs
        PlantLoop(self.scenario, self._plant, self.noise_std, 0 if self.noise_std else None)

        n_obs = len(observation_names(self.observe_disturbances))
        bounds = np.array([OBSERVATION_BOUNDS[n]
                           for n in observation_names(self.observe_disturbances)])
        self.observation_space = spaces.Box(low=bounds[:, 0], high=bounds[:, 1], shape=(n_obs,),
                                            dtype=np.float64)
        if self.normalize_actions:
            self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float64)
        else:
            self.action_space = spaces.Box(low=U_MIN.astype(float), high=U_MAX.astype(float),
                                           shape=(2,), dtype=np.float64)
        self.noise_seed = None
        self._loop = None
        self._partial = None
        self._reference = None  # raw indices of the reward's reference run (at each reset)
        self._weight_sum = None
        self._error_cost_0 = 0.0
        self._references = {}  # (controller, noise seed) -> record, for score()

    # --- the episode ------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode at the scenario's initial point.

        Parameters
        ----------
        seed : int, optional
            Seeds the environment's generator and, under noise, is the episode's noise seed:
            the noise is that of ``run_closed_loop(..., seed=seed)``. Without it, the noise
            seed is drawn from the generator (so ``reset(seed=s)`` then ``reset()`` repeat).
        options : dict, optional
            Not used.

        Returns
        -------
        observation : numpy.ndarray
        info : dict
            ``t_s`` (0), ``y_true`` (the plant's outputs, what a controller's ``reset``
            receives), ``u0`` (the initial inputs, %, Hz) and ``noise_seed``.
        """
        super().reset(seed=seed)
        if self.noise_std is None:
            self.noise_seed = None
        else:
            self.noise_seed = int(seed) if seed is not None else int(
                self.np_random.integers(0, 2**32))
        scale_seed = self.noise_seed if self.reward_per_seed else None
        self._reference = raw_indices(self._reference_run(self.reward_reference, scale_seed),
                                      self.scenario, "true")
        self._weight_sum = sum(weight_of(f"R{key}") for key in self._reference)
        self._loop = PlantLoop(self.scenario, self._plant, self.noise_std, self.noise_seed,
                               controller_name="gymnasium policy")
        self._partial = None
        y0 = self._loop.reset()
        self._error_cost_0 = self._error_cost(0, y0)
        return self._observation(), {"t_s": 0.0, "y_true": y0.copy(),
                                     "u0": self.scenario.u0.copy(), "noise_seed": self.noise_seed}

    def step(self, action):
        """Apply the inputs at the current sample and move to the next one.

        Parameters
        ----------
        action : array_like of 2
            (Av %, N Hz), or in ``[-1, 1]`` with ``normalize_actions``; saturated to the
            limits.

        Returns
        -------
        observation, reward, terminated, truncated, info
            ``info`` holds ``t_s`` (the time of the sample the action was applied at), ``u``
            (the inputs applied, %, Hz) and, when the plant left its valid region, ``error``.

        Raises
        ------
        ValueError
            If the action is not two finite real numbers.
        RuntimeError
            If no episode is running (call :meth:`reset`).
        """
        loop = self._loop
        if loop is None or loop.done or self._partial is not None:
            raise RuntimeError("no episode is running: call reset() first")
        u_cmd = real_pair(action)
        if isinstance(u_cmd, str):
            raise ValueError(  # noqa: TRY004 - bad input is a ValueError (one line, exit 2)
                f"action = {action!r}: {u_cmd} "
                f"({'in [-1, 1]' if self.normalize_actions else 'Av %, N Hz'})")
        if self.normalize_actions:
            u_cmd = U_MIN + (u_cmd + 1.0) / 2.0 * (U_MAX - U_MIN)
        k = loop.k
        t_k = loop.t_k
        u_prev = loop.rec[k - 1, 4:6] if k > 0 else None
        info = {"t_s": t_k}
        first = self._error_cost_0 if k == 0 else 0.0
        try:
            u = loop.apply(u_cmd)
        except PartialRunError as exc:
            self._partial = exc.partial
            u = np.clip(u_cmd, U_MIN, U_MAX)
            cost = first + self._move_cost(u, u_prev) + self.termination_penalty
            info |= {"u": u, "error": str(exc)}
            return self._observation(k), -cost, True, False, info
        cost = first + self._move_cost(u, u_prev)
        info["u"] = u.copy()
        if loop.done:
            return self._observation(k), -cost, False, True, info
        cost += self._error_cost(loop.k, loop.y_true)
        return self._observation(), -cost, False, False, info

    def _observation(self, k: int | None = None) -> np.ndarray:
        """The observation at sample ``k`` (default the current one)."""
        loop = self._loop
        if k is None:
            k, y = loop.k, loop.measure()
        else:
            y = loop.rec[k, 0:2]
        parts = [y, loop.R[k]] + ([loop.D[k]] if self.observe_disturbances else [])
        return np.concatenate(parts).astype(np.float64)

    # --- the reward ---------------------------------------------------------------------------

    def _reference_run(self, name: str, seed: int | None) -> pd.DataFrame:
        """The record of controller ``name`` on the environment's scenario and plant, with the
        noise of ``seed`` (None: clean), made once (between episodes: it uses the plant)."""
        from refrig.benchmark.registry import make_controller

        key = (name, seed)
        if key not in self._references:
            self._references[key] = run_closed_loop(
                make_controller(name), self.scenario, plant=self._plant,
                noise_std=None if seed is None else self.noise_std, seed=seed).data
        return self._references[key]

    def _share(self, key: str, value: float) -> float:
        """``w_e I_e / I_e^ref / sum w`` of one raw index's per-sample part ``value``."""
        ref = self._reference[key]
        if ref == 0.0:
            return 0.0
        return weight_of(f"R{key}") * value / ref / self._weight_sum

    def _error_cost(self, k: int, y_true: np.ndarray) -> float:
        """The errors' share of J at sample ``k`` (IAE and ITAE parts)."""
        sc, loop = self.scenario, self._loop
        t = loop.t[k:k + 1]
        e = loop.R[k] - y_true
        cost = self._share("IAE1", iae(e[:1], sc.Ts_s)) + self._share("IAE2", iae(e[1:], sc.Ts_s))
        for key, w in zip(sc.ritae_keys(), sc.ritae, strict=True):
            part = itae(t, e[w.output - 1:w.output], w.t_c_s, sc.ritae_window_s, sc.Ts_s)
            cost += self._share(key, part)
        return cost

    def _move_cost(self, u: np.ndarray, u_prev: np.ndarray | None) -> float:
        """The input change's share of J (IAVU parts); none at the first sample."""
        if u_prev is None:
            return 0.0
        return sum(self._share(f"IAVU{j + 1}", iavu([u_prev[j], u[j]])) for j in range(2))

    # --- the record and its score -------------------------------------------------------------

    def record(self) -> pd.DataFrame:
        """The current episode's record (:data:`refrig.benchmark.runner.COLUMNS`): the samples
        done so far, the partial record if the plant left its valid region.

        Raises
        ------
        RuntimeError
            Before the first :meth:`reset`.
        """
        if self._loop is None:
            raise RuntimeError("no episode yet: call reset() first")
        if self._partial is not None:
            return self._partial.data.copy()
        return self._loop.result().data

    def score(self, record: pd.DataFrame | None = None, seed: int | None = None,
              against: Sequence[str] = ("c1", "c2"), outputs: str = "true") -> pd.DataFrame:
        """The relative indices and J of a whole episode against the study's references.

        The references run the same scenario on the same plant with the same noise seed
        (common random numbers) through :func:`~refrig.benchmark.runner.run_closed_loop`, and
        the table is :func:`refrig.benchmark.indices.relative_table`: the episode is scored
        exactly like the study's controllers.

        Parameters
        ----------
        record : pandas.DataFrame, optional
            An episode's record (default: the current one, :meth:`record`); one kept from an
            environment made with the same arguments scores the same.
        seed : int, optional
            Its noise seed (default: the current episode's); ignored without noise.
        against : sequence of str
            The reference controllers (registered names).
        outputs : {"true", "measured"}
            The outputs the indices read (:func:`~refrig.benchmark.indices.raw_indices`);
            ``true``, the headline under noise.

        Returns
        -------
        pandas.DataFrame
            One row per entry (``RIAE1`` .. ``RIAVU2``, ``J``), one column per reference.

        Raises
        ------
        ValueError
            If the record does not cover the whole scenario (an episode ended early), or the
            noise seed is missing.
        """
        loop = self._loop
        if loop is not None and not loop.done and self._partial is None:
            raise RuntimeError("score() runs the references on the environment's plant: call it "
                               "once the episode is over (or before the first reset)")
        record = self.record() if record is None else record
        n = self.scenario.n_steps + 1
        if len(record) != n:
            end = float(record["t"].iloc[-1]) if len(record) else 0.0
            raise ValueError(f"record ends at t = {end:g} s after {len(record)} samples; J needs "
                             f"the whole scenario {self.scenario.name!r} ({n} samples)")
        seed = None if self.noise_std is None else (self.noise_seed if seed is None else seed)
        if self.noise_std is not None and seed is None:
            raise ValueError("seed: the noise seed of the record is needed under noise")
        runs = {name: self._reference_run(name, seed) for name in against}
        return relative_table(record, runs, self.scenario, outputs)
