"""Plant mismatch in the benchmark: running a scenario on a plant variant.

The protocol (the benchmark chapter states it):

* the plant simulated is built from a parameter file (``--plant-params FILE``, e.g. a variant
  written by ``refrig plant sample``, :mod:`refrig.plant.variants`); every run of a comparison
  uses the same plant;
* a run starts from **the plant's own steady state meeting the scenario's initial references**:
  :func:`start_on_plant` keeps the scenario's initial inputs when the plant already holds the
  references there (the nominal plant on the project's scenarios, so its runs stay
  the same to the last bit) and otherwise solves for the steady inputs that hold them
  (:func:`refrig.plant.responses.inputs_for_outputs`); the controllers are reset with those
  inputs;
* a plant on which no steady state with the inputs inside their limits holds the initial
  references is *unreachable* for the scenario (:class:`UnreachableStart`): it is reported, not
  run, and a study leaves it out of J;
* the controllers keep what they were designed on: the MPCs the identified model of the
  nominal plant (``data/generated/models``), C1 and C2 their frozen gains
  (``data/generated/baselines``). Nothing is re-identified or re-tuned on a variant: the
  mismatch is what is measured.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from refrig.errors import ValidRegionError
from refrig.files import file_sha256
from refrig.plant.signals import U_MAX, U_MIN

__all__ = ["START_TOLERANCE", "PlantFile", "UnreachableStart", "start_on_plant"]

#: Largest deviation of the starting steady state's outputs from the initial references (°C,
#: K). Newton's method converges far below it (the nominal plant at pid2018's initial inputs is
#: within 2e-12 of its references; a variant's solve within about 1e-10), and it is 50 000
#: times below the finest sensor noise the benchmark considers (0.05 °C): a start within it is
#: at the references for every controller.
START_TOLERANCE = 1e-6


class UnreachableStart(ValidRegionError):
    """No steady state of the plant with its inputs in their limits holds the initial
    references of the scenario (the run is not made; a study leaves the plant out of J)."""


def start_on_plant(plant, scenario, tol: float = START_TOLERANCE):
    """The scenario started from the plant's steady state meeting its initial references.

    Parameters
    ----------
    plant : refrig.plant.model.Plant or PlantSimulator
    scenario : refrig.benchmark.scenario.Scenario
    tol : float
        Largest deviation of the steady outputs from the initial references (°C, K).

    Returns
    -------
    Scenario
        ``scenario`` itself when the plant at its initial inputs already holds the references
        within ``tol``; else a copy whose initial inputs are the steady inputs that do.

    Raises
    ------
    UnreachableStart
        If no steady state with the inputs inside [10, 100] % and [30, 50] Hz holds them.
    """
    from refrig.plant.responses import inputs_for_outputs

    plant = getattr(plant, "plant", plant)  # a PlantSimulator holds its model
    r0, u0, d0 = scenario.r0, scenario.u0, scenario.d0
    try:
        y = plant.steady_state(u0, d0).y
    except ValidRegionError:
        y = None
    if y is not None and np.max(np.abs(y - r0)) <= tol:
        return scenario
    where = (f"the plant cannot hold the initial references of {scenario.name} (r1 = "
             f"{r0[0]:g} °C, r2 = {r0[1]:g} K) at steady state")
    try:
        ss = inputs_for_outputs(plant, r0, d0, u_start=u0)
    except ValidRegionError as err:
        raise UnreachableStart(f"{where}: {_why_not(plant, scenario, err)}") from None
    err_y = float(np.max(np.abs(ss.y - r0)))
    outside = [f"{name} = {v:.2f} outside [{lo:g}, {hi:g}]"
               for name, v, lo, hi in zip(("Av", "N"), ss.u, U_MIN, U_MAX, strict=True)
               if not lo <= v <= hi]
    if outside:
        raise UnreachableStart(f"{where}: it needs {' and '.join(outside)}")
    if not err_y <= tol:
        raise UnreachableStart(f"{where}: the closest steady state misses them by "
                               f"{err_y:.3g} (more than {tol:g})")
    return _with_initial_inputs(scenario, ss.u)


def _with_initial_inputs(scenario, u0):
    """A copy of ``scenario`` whose initial inputs are ``u0`` (%, Hz)."""
    data = scenario.to_mapping()
    data["initial"]["Av_pct"], data["initial"]["N_Hz"] = (float(v) for v in u0)
    return type(scenario).from_mapping(data, source=scenario.source)


def _why_not(plant, scenario, err) -> str:
    """Why the initial point cannot be held: the margin rule's evidence (the glycol outlet
    reached at full compressor speed with the valve holding the superheat), else ``err``."""
    from refrig.benchmark.margin import check_segment
    from refrig.plant.analysis import Segment

    segment = Segment(0.0, scenario.Ts_s, scenario.r0, scenario.d0)
    try:
        reason = check_segment(plant, segment).reason
    except ValidRegionError:
        reason = ""
    return reason or str(err)


class PlantFile:
    """The plant of a parameter file, built (compiled) once and shared by every run.

    Compilation: one compiled library per parameter set. Every parameter is a constant of the
    compiled code, and the artefact's key (:mod:`refrig.plant.compiled`) hashes the parameter
    values, so a variant gets its own library, built on its first use (about 5 s on two busy
    cores, 2.2 MB on disk) and loaded in milliseconds afterwards; the nominal plant's library,
    and so its runs, stay exactly as they are. Making the varied parameters run-time arguments
    of one library instead would change the nominal plant's generated code (its constants
    become inputs, which CasADi can no longer fold or simplify), so that its records would be
    bit-identical only by luck, for a saving of seconds per variant.

    Parameters
    ----------
    path : str or Path
        A parameter file in the format of ``data/input/plant/parameters.toml``.
    jit : bool
        Compile the plant (one compiled library per parameter set, cached on disk by the hash
        of the parameters: :mod:`refrig.plant.compiled`).

    Attributes
    ----------
    path : Path
    sha256 : str
        Of the file's bytes (what a cache key of a run on this plant covers).
    plant : refrig.plant.model.Plant
    """

    def __init__(self, path: str | Path, jit: bool = True):
        from refrig.plant.equations import PlantParameters
        from refrig.plant.model import Plant

        self.path = Path(path)
        if not self.path.is_file():
            raise ValueError(f"--plant-params {self.path}: no such file")
        self.sha256 = file_sha256(self.path)
        params = PlantParameters.load(self.path)
        self.plant = Plant(params, jit=jit)
        self._starts = {}

    def start(self, scenario):
        """:func:`start_on_plant` of ``scenario``, remembered per initial point (the solve for
        the steady inputs takes seconds; a study runs many controllers from the same start)."""
        key = np.r_[scenario.r0, scenario.u0, scenario.d0].tobytes()
        if key not in self._starts:
            try:
                self._starts[key] = start_on_plant(self.plant, scenario), None
            except UnreachableStart as exc:
                self._starts[key] = None, exc
        started, error = self._starts[key]
        if error is not None:
            raise UnreachableStart(str(error))
        if started.u0.tolist() == scenario.u0.tolist():
            return scenario
        return _with_initial_inputs(scenario, started.u0)

    def simulator(self):
        """A new PlantSimulator on this plant (for one run)."""
        from refrig.plant.model import PlantSimulator

        return PlantSimulator(self.plant)

    def describe(self) -> dict:
        """What a report records about the plant: its file and the file's hash."""
        return {"path": str(self.path), "sha256": self.sha256}
