"""Where the data files are, so that chapters, scripts and commands run from any working directory.

One rule decides where ``data/`` is (:data:`SOURCE_CHECKOUT`):

* **in a source checkout** (the repository's ``pyproject.toml`` and ``data/`` beside the package,
  as with ``pip install -e .`` or ``PYTHONPATH``): the repository's ``data/`` is read and
  written; it is the one source of every data file, and the place the book and the studies
  write;
* **in an installed package** (``pip install refrig-*.whl``, or from a git URL): the copy of the
  files a run reads (:data:`PACKAGED_DATA_DIRS`: ``data/input`` and ``data/generated``), which
  the build puts into the wheel as ``refrig/_data`` (``setup.py``), is read through
  ``importlib.resources``; nothing may be written there (:func:`check_writable`), and the
  stored studies of ``data/results`` are not in it.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

__all__ = [
    "BASELINES_DIR",
    "BENCH_DIR",
    "BEYOND_RESULTS_DIR",
    "DATA_DIR",
    "FINAL_RESULTS_DIR",
    "FINAL_TEST_SCENARIOS_DIR",
    "GENERATED_DIR",
    "GENERATED_SCENARIOS_DIR",
    "IDENTIFIED_MODEL_FILE",
    "INPUT_DIR",
    "MODELS_DIR",
    "NOISE_RESULTS_DIR",
    "PACKAGED_DATA",
    "PACKAGED_DATA_DIRS",
    "PACKAGE_DIR",
    "PEERS_FILE",
    "PLANT_DIR",
    "PLANT_PARAMETERS_FILE",
    "PLANT_VARIANTS_DIR",
    "PROPERTIES_DIR",
    "PROPERTY_SAMPLES_FILE",
    "PUBLISHED_DIR",
    "REPO_ROOT",
    "RESULTS_DIR",
    "RUN_INPUT_DIRS",
    "SCENARIOS_DIR",
    "SOURCE_CHECKOUT",
    "SOURCE_DATA_DIR",
    "TRAINING_SCENARIOS_DIR",
    "TUNING_RESULTS_DIR",
    "VALIDATION_SCENARIOS_DIR",
    "InstalledDataError",
    "check_writable",
    "data_path",
    "existing",
    "require_source_checkout",
]

#: The package's folder (``refrig/``).
PACKAGE_DIR: Path = Path(__file__).resolve().parent
#: Root of the repository (the folder holding ``pyproject.toml``) in a source checkout; in an
#: installed package, the folder the package was installed into (``site-packages``).
REPO_ROOT: Path = PACKAGE_DIR.parent

#: The speed scripts and the peer adapters (``bench/``; scripts, not a package).
BENCH_DIR: Path = REPO_ROOT / "bench"

#: The repository's ``data/`` folder (whether or not it exists here).
SOURCE_DATA_DIR: Path = REPO_ROOT / "data"
#: Whether the package runs from a source checkout: the repository's ``pyproject.toml`` and
#: ``data/`` are beside it. Otherwise it is an installed package, which reads its data files
#: from its own resources (:data:`PACKAGED_DATA`).
SOURCE_CHECKOUT: bool = (REPO_ROOT / "pyproject.toml").is_file() and SOURCE_DATA_DIR.is_dir()
#: The folder of the package's resources that holds the data files in a wheel
#: (``refrig/_data``, laid out as ``data/``); the build copies :data:`PACKAGED_DATA_DIRS` there.
PACKAGED_DATA: str = "_data"

#: The ``data/`` folder read (and, in a source checkout, written): the repository's in a source
#: checkout, else the package's resources (``importlib.resources``; a wheel installed by pip
#: is unpacked, so the resources are plain files). ``data/README.md`` lists every file with its
#: kind and the command that makes it.
DATA_DIR: Path = (SOURCE_DATA_DIR if SOURCE_CHECKOUT
                  else Path(str(files(__package__ or "refrig").joinpath(PACKAGED_DATA))))
#: Edited by hand: the plant's parameters, the paper's numbers, the named scenarios.
INPUT_DIR: Path = DATA_DIR / "input"
#: Made by a ``refrig data`` command from the inputs (``make data``): baselines, the identified
#: model, the validation and training scenarios.
GENERATED_DIR: Path = DATA_DIR / "generated"
#: Stored studies (hours to regenerate; each chapter re-checks a part of its study).
RESULTS_DIR: Path = DATA_DIR / "results"

#: The named places under ``data/`` that the package reads and writes (the one list of them).
#: The named scenarios (``load_scenario("pid2018")``, ``"capacity-stress"``).
SCENARIOS_DIR: Path = INPUT_DIR / "scenarios"
PUBLISHED_DIR: Path = INPUT_DIR / "published"
PLANT_DIR: Path = INPUT_DIR / "plant"
PLANT_PARAMETERS_FILE: Path = PLANT_DIR / "parameters.toml"
#: The generated scenario sets (``refrig data scenarios``).
GENERATED_SCENARIOS_DIR: Path = GENERATED_DIR / "scenarios"
#: The stored validation scenarios (seeds 1001-1050; refrig.benchmark.scenario writes them).
VALIDATION_SCENARIOS_DIR: Path = GENERATED_SCENARIOS_DIR / "validation"
#: The training scenarios of the tuning searches (seeds 2001-2012; disjoint from the validation
#: seeds; ``refrig data scenarios``, one of them ``refrig scenario random --seed S``).
TRAINING_SCENARIOS_DIR: Path = GENERATED_SCENARIOS_DIR / "training"
#: The final test scenarios (seeds 3001-3050): run once, by ``refrig data final``, for the
#: closing chapter; refused by every search and every selection (refrig.benchmark.final_test).
FINAL_TEST_SCENARIOS_DIR: Path = GENERATED_SCENARIOS_DIR / "final_test"
#: The plant variants of the noise-and-mismatch study, one parameter file per seed
#: (``refrig data variants``; refrig.benchmark.uncertainty names the seeds).
PLANT_VARIANTS_DIR: Path = GENERATED_DIR / "plants"
#: The property samples (``refrig data properties``).
PROPERTIES_DIR: Path = GENERATED_DIR / "properties"
#: The CoolProp values the R404A property fits are made of, so that the plant is the same
#: whatever CoolProp is installed (:func:`refrig.plant.properties.stored_samples` reads them).
PROPERTY_SAMPLES_FILE: Path = PROPERTIES_DIR / "r404a_samples.npz"
#: The frozen baselines C1 and C2 (``refrig data baselines``).
BASELINES_DIR: Path = GENERATED_DIR / "baselines"
#: The identified model (``refrig data model``).
MODELS_DIR: Path = GENERATED_DIR / "models"
IDENTIFIED_MODEL_FILE: Path = MODELS_DIR / "identified_4th_order.json"
#: The folders whose files change what a closed-loop run computes (the run cache's key hashes
#: them; a run's own scenario file is hashed with its spec).
RUN_INPUT_DIRS: tuple[Path, ...] = (PLANT_DIR, PROPERTIES_DIR, BASELINES_DIR, MODELS_DIR,
                                    SCENARIOS_DIR, VALIDATION_SCENARIOS_DIR)
#: The stored tuning studies (journals, best parameter sets, trial tables, validation runs).
TUNING_RESULTS_DIR: Path = RESULTS_DIR / "tuning"
#: The stored beyond-the-paper study (runs, indices, segment errors, metadata).
BEYOND_RESULTS_DIR: Path = RESULTS_DIR / "beyond"
#: The stored noise-and-mismatch study (refrig.benchmark.uncertainty's test set; ``refrig data
#: noise``) and the tuning of the controller designed for it.
NOISE_RESULTS_DIR: Path = RESULTS_DIR / "noise"
#: The stored final test (``refrig data final``): the headline controllers on the final test
#: scenarios, clean and under the sensor noise.
FINAL_RESULTS_DIR: Path = RESULTS_DIR / "final"
#: The stored side-by-side timing of refrig and the peer MPC tools (``bench/peers.py --write``).
PEERS_FILE: Path = RESULTS_DIR / "bench" / "peers.json"
#: What a wheel carries (as ``refrig/_data/input`` and ``refrig/_data/generated``): every file
#: a run reads (the plant's parameters and property samples, the paper's numbers, the named
#: scenarios, the baselines,
#: the identified model, the validation and training scenarios, the plant variants); not the
#: stored studies (``data/results``), which only the book and the studies read.
PACKAGED_DATA_DIRS: tuple[Path, ...] = (INPUT_DIR, GENERATED_DIR)


class InstalledDataError(ValueError):
    """A write into the data of an installed package, which only a source checkout may change.

    A ValueError, so the command line reports it in one line (exit code 2).
    """


def require_source_checkout(command: str) -> None:
    """Fail unless the package runs from a source checkout (:data:`SOURCE_CHECKOUT`).

    Called first by the commands whose work is to write ``data/`` (``refrig data``, ``refrig
    calibrate`` and ``refrig identify`` on their default files), before any work.

    Parameters
    ----------
    command : str
        The command, for the message (e.g. ``"refrig data baselines"``).

    Raises
    ------
    InstalledDataError
        In an installed package: the message names the command and says it needs a source
        checkout.
    """
    if not SOURCE_CHECKOUT:
        raise InstalledDataError(
            f"{command} writes into data/, which an installed refrig only reads ({DATA_DIR}): "
            "it needs a source checkout of the repository (git clone, then pip install -e .)")


def check_writable(path: str | Path, option: str) -> None:
    """Fail if ``path`` is inside the data of an installed package (nothing to do in a source
    checkout, where ``data/`` is written).

    :mod:`refrig.files` calls it for every output it checks or writes, so no command writes into
    ``site-packages``.

    Parameters
    ----------
    path : str or Path
        A file or folder about to be written.
    option : str
        How it was given (``"--out"``, a file's role), for the message.

    Raises
    ------
    InstalledDataError
        If the package is installed and ``path`` resolves into :data:`DATA_DIR`.
    """
    if SOURCE_CHECKOUT:
        return
    target = Path(path).resolve()
    if target == DATA_DIR or target.is_relative_to(DATA_DIR):
        raise InstalledDataError(
            f"{option} {path}: is in the data installed with refrig ({DATA_DIR}), which is only "
            "read; writing data/ needs a source checkout of the repository (git clone, then "
            "pip install -e .)")

def data_path(*parts: str) -> Path:
    """Return the path of an existing file or folder under ``data/``.

    Parameters
    ----------
    *parts : str
        Path components below ``data/``, e.g. ``("input", "published", "known_facts.toml")``.

    Returns
    -------
    pathlib.Path
        The absolute path.

    Raises
    ------
    FileNotFoundError
        If the path does not exist; the message names it and says where ``data/`` was looked for
        (in an installed package, the data it carries; the stored studies are not among them).
    """
    return existing(DATA_DIR.joinpath(*parts))


def existing(path: Path) -> Path:
    """Return ``path`` (a path under ``data/``) if it exists, else raise as :func:`data_path`."""
    if not path.exists():
        where = ("" if SOURCE_CHECKOUT else
                 "; an installed refrig carries data/input and data/generated only, the "
                 "stored studies need a source checkout")
        raise FileNotFoundError(f"{path} does not exist (data/ is looked for at {DATA_DIR}"
                                f"{where})")
    return path
