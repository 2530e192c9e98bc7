"""Where the repository's files are, so that chapters and scripts run from any working directory.

The package is installed editable (``pip install -e .``), so ``refrig/`` stays inside the
repository and the data folder is found relative to this file.
"""

from __future__ import annotations

from pathlib import Path

__all__ = [
    "BASELINES_DIR",
    "BENCH_DIR",
    "BEYOND_RESULTS_DIR",
    "DATA_DIR",
    "GENERATED_DIR",
    "GENERATED_SCENARIOS_DIR",
    "IDENTIFIED_MODEL_FILE",
    "INPUT_DIR",
    "MODELS_DIR",
    "NOISE_RESULTS_DIR",
    "PEERS_FILE",
    "PLANT_DIR",
    "PLANT_PARAMETERS_FILE",
    "PLANT_VARIANTS_DIR",
    "PUBLISHED_DIR",
    "REPO_ROOT",
    "RESULTS_DIR",
    "RUN_INPUT_DIRS",
    "SCENARIOS_DIR",
    "TRAINING_SCENARIOS_DIR",
    "TUNING_RESULTS_DIR",
    "VALIDATION_SCENARIOS_DIR",
    "data_path",
    "existing",
]

#: Root of the repository (the folder holding ``pyproject.toml``).
REPO_ROOT: Path = Path(__file__).resolve().parent.parent

#: The speed scripts and the peer adapters (``bench/``; scripts, not a package).
BENCH_DIR: Path = REPO_ROOT / "bench"

#: The repository's ``data/`` folder: what the package reads (inputs and generated files) and the
#: stored studies; ``data/README.md`` lists every file with its kind and the command that makes it.
DATA_DIR: Path = REPO_ROOT / "data"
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
#: The plant variants of the noise-and-mismatch study, one parameter file per seed
#: (``refrig data variants``; refrig.benchmark.uncertainty names the seeds).
PLANT_VARIANTS_DIR: Path = GENERATED_DIR / "plants"
#: The frozen baselines C1 and C2 (``refrig data baselines``).
BASELINES_DIR: Path = GENERATED_DIR / "baselines"
#: The identified model (``refrig data model``).
MODELS_DIR: Path = GENERATED_DIR / "models"
IDENTIFIED_MODEL_FILE: Path = MODELS_DIR / "identified_4th_order.json"
#: The folders whose files change what a closed-loop run computes (the run cache's key hashes
#: them; a run's own scenario file is hashed with its spec).
RUN_INPUT_DIRS: tuple[Path, ...] = (PLANT_DIR, BASELINES_DIR, MODELS_DIR, SCENARIOS_DIR,
                                    VALIDATION_SCENARIOS_DIR)
#: The stored tuning studies (journals, best parameter sets, trial tables, validation runs).
TUNING_RESULTS_DIR: Path = RESULTS_DIR / "tuning"
#: The stored beyond-the-paper study (runs, indices, segment errors, metadata).
BEYOND_RESULTS_DIR: Path = RESULTS_DIR / "beyond"
#: The stored noise-and-mismatch study (refrig.benchmark.uncertainty's test set; ``refrig data
#: noise``) and the tuning of the controller designed for it.
NOISE_RESULTS_DIR: Path = RESULTS_DIR / "noise"
#: The stored side-by-side timing of refrig and the peer MPC tools (``bench/peers.py --write``).
PEERS_FILE: Path = RESULTS_DIR / "bench" / "peers.json"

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
        (a non-editable install puts the package outside the repository, away from ``data/``).
    """
    return existing(DATA_DIR.joinpath(*parts))


def existing(path: Path) -> Path:
    """Return ``path`` (a path under ``data/``) if it exists, else raise as :func:`data_path`."""
    if not path.exists():
        raise FileNotFoundError(
            f"{path} does not exist (data/ is looked for at {DATA_DIR}; "
            "install refrig with `pip install -e .` from the repository)"
        )
    return path
