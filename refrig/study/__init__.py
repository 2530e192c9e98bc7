"""The tuning studies: :mod:`~refrig.study.tuning` (the paper's tuning guidelines as code) and
:mod:`~refrig.study.optimized_tuning` (the Optuna search and its validation). The book's tables,
figures and stored studies are in :mod:`refrig.report`.
"""

from refrig._exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "tuning": ("PAPER_PARAMS", "TuningResult", "tune"),
    "optimized_tuning": ("SearchSettings", "run_search", "best_trial", "trials_table",
                         "evaluate_on", "distribution"),
})
