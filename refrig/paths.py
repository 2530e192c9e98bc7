"""Where the repository's files are, so that chapters and scripts run from any working directory.

The package is installed editable (``pip install -e .``), so ``refrig/`` stays inside the
repository and the data folder is found relative to this file.
"""

from __future__ import annotations

from pathlib import Path

__all__ = [
    "BASELINES_DIR",
    "BEYOND_RESULTS_DIR",
    "DATA_DIR",
    "IDENTIFIED_MODEL_FILE",
    "PEERS_FILE",
    "PLANT_PARAMETERS_FILE",
    "PUBLISHED_DIR",
    "REPO_ROOT",
    "SCENARIOS_DIR",
    "TRAINING_SCENARIOS_DIR",
    "TUNING_RESULTS_DIR",
    "VALIDATION_SCENARIOS_DIR",
    "data_path",
    "existing",
]

#: Root of the repository (the folder holding ``pyproject.toml``).
REPO_ROOT: Path = Path(__file__).resolve().parent.parent

#: The repository's ``data/`` folder: scenarios, frozen parameters, published numbers.
DATA_DIR: Path = REPO_ROOT / "data"

#: The named places under ``data/`` that the package reads and writes (the one list of them).
SCENARIOS_DIR: Path = DATA_DIR / "scenarios"
#: The stored validation scenarios (seeds 1001-1050; refrig.benchmark.scenario writes them).
VALIDATION_SCENARIOS_DIR: Path = SCENARIOS_DIR / "validation"
BASELINES_DIR: Path = DATA_DIR / "baselines"
PUBLISHED_DIR: Path = DATA_DIR / "published"
PLANT_PARAMETERS_FILE: Path = DATA_DIR / "plant" / "parameters.toml"
IDENTIFIED_MODEL_FILE: Path = DATA_DIR / "models" / "identified_4th_order.json"
#: The training scenarios of the tuning searches (seeds 2001-2012; disjoint from the validation
#: seeds; ``refrig scenario random --seed S``).
TRAINING_SCENARIOS_DIR: Path = DATA_DIR / "tuning" / "training"
#: The stored tuning studies (journals, best parameter sets, trial tables, validation runs).
TUNING_RESULTS_DIR: Path = DATA_DIR / "tuning"
#: The stored beyond-the-paper study (runs, segment errors, metadata).
BEYOND_RESULTS_DIR: Path = DATA_DIR / "results"
#: The stored side-by-side timing of refrig and the peer MPC tools (``bench/peers.py --write``).
PEERS_FILE: Path = DATA_DIR / "bench" / "peers.json"


def data_path(*parts: str) -> Path:
    """Return the path of an existing file or folder under ``data/``.

    Parameters
    ----------
    *parts : str
        Path components below ``data/``, e.g. ``("published", "known_facts.toml")``.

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
