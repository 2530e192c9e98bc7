"""Tuning the controllers: the paper's guideline procedure and the Optuna search of ``refrig tune``.

Modules: :mod:`~refrig.tuning.guideline` (the paper's tuning guidelines as a procedure,
:func:`~refrig.tuning.guideline.guideline_tune`), :mod:`~refrig.tuning.space` (the search
spaces, made from the controllers' option declarations), :mod:`~refrig.tuning.storage` (the
search's settings, its Optuna storage and study, the deterministic samplers),
:mod:`~refrig.tuning.storage_files` (a study's file: one search at a time, checked and, cut
short, repaired),
:mod:`~refrig.tuning.conditions` (the scenarios, noise seeds and plant files a search judges
on), :mod:`~refrig.tuning.evaluation` (parameter sets run in those conditions, J combined),
:mod:`~refrig.tuning.search` (the batched search and its tables), :mod:`~refrig.tuning.validation`
(sets on scenarios the search never saw, the re-check of the stored studies),
:mod:`~refrig.tuning.selection` (a search's best trials compared on the selection set),
:mod:`~refrig.tuning.sensitivity` (a chosen point moved one dimension at a time).
"""

from refrig._exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "guideline": ("PAPER_PARAMS", "GUIDELINE_SETTINGS", "START_PARAMS", "Study", "TuningResult",
                  "guideline_tune", "j_values"),
    "space": ("SearchError", "Dimension", "NAMED_SPACES", "spaces", "space_controller",
              "space_dimensions", "space_of", "space_reference", "distributions", "to_params",
              "from_params", "warm_start_params", "RMPC_SPACE", "RMPC_SCI_SPACE",
              "RMPC_MOVES_SPACE", "SPACE_SEARCHES", "TRIAL_COLUMNS", "trials_space"),
    "storage": ("SAMPLERS", "OBJECTIVES", "DEFAULT_BATCH_SIZE", "SearchSettings", "open_storage",
                "open_study", "trial_seed", "batch_sampler"),
    "conditions": ("check_training_noise_seeds", "check_training_plant_files",
                   "parse_seed_list", "RESERVED_NOISE_SEEDS", "JUDGED_VARIANT_SEEDS",
                   "MAX_NOISE_SEEDS"),
    "evaluation": ("AGGREGATES", "GUARD_RATIO", "FIXED_PARAMS", "fixed_params", "aggregate",
                   "Evaluation", "Evaluator", "run_failure"),
    "search": ("run_search", "best_trial", "trials_table", "importances", "study_from_table",
               "check_run_inputs"),
    "storage_files": ("SQLITE_SUFFIXES", "check_storage_file", "repair_journal", "study_lock"),
    "validation": ("check_training_scenarios", "evaluate_on", "distribution", "relative_tables",
                   "benchmark_front", "front_sets", "recheck_stored", "guideline_tuning",
                   "numeric_column"),
    "selection": ("choose", "read_base_params", "select_candidates", "top_trials"),
    "sensitivity": ("BASE_LABEL", "Perturbation", "perturbations", "run_sensitivity", "summary"),
})
