"""The report: what the book shows, computed from the benchmark's runs and the stored studies.

Modules: :mod:`~refrig.report.results` (the paper's Table 2 beside ours, saturation episodes),
:mod:`~refrig.report.benchmark_figures` (scenario and run figures, comparison tables),
:mod:`~refrig.report.mpc_diagnostics` (RMPC diagnostics), :mod:`~refrig.report.tables` (tables as
Markdown, so the book numbers them as tables), :mod:`~refrig.report.identification_figures` (the
tables and figures of an identification), :mod:`~refrig.report.plant_figures` (why steady states
were not found), :mod:`~refrig.report.plant_variants` (the plant variants' ranges and starts), :mod:`~refrig.report.guideline_figures` (J over the guideline procedure's
grids), :mod:`~refrig.report.tuning_figures` (the search history), :mod:`~refrig.report.tuning_studies` (the stored tuning studies, read and compared),
:mod:`~refrig.report.performance` (speed figures, the stored peer comparison),
:mod:`~refrig.report.reproducibility` (versions, machine, timings), :mod:`~refrig.report.beyond`
(the study of "Beyond the paper": its runs, its stored tables and their re-check),
:mod:`~refrig.report.noise_mismatch` (the study of "Noise and model mismatch"),
:mod:`~refrig.report.conclusions` (the closing chapter's table, from the stored studies),
:mod:`~refrig.report.final_test` (the final test, run once), :mod:`~refrig.report.baseline_rules`
(C1 by the open-loop rule against the frozen baselines), :mod:`~refrig.report.noise_sensitivity`
(the noise-designed controller's chosen parameters moved one at a time),
:mod:`~refrig.report.noise_designs` (the designs for noise, searched alike, on the selection set,
and what designing for noise costs clean).
No module here has a command line: every regeneration is a ``refrig`` command (``refrig data``).
"""

from refrig._exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "results": ("TABLE2_KEYS", "Episode", "published_table2", "saturated_in_segment",
                "saturation_episodes", "saturation_lines", "saturation_summary", "step_response",
                "table2_beside", "table2_side_by_side"),
    "benchmark_figures": ("baseline_loops_table", "comparison_table", "plot_runs", "plot_scenario",
                          "plot_step_fits"),
    "mpc_diagnostics": ("SolverAgreement", "VariantRuns", "ci_segment_table", "ci_trace",
                        "output_estimates", "plan_vs_realised", "run_variants",
                        "segment_errors", "segment_of", "solver_agreement", "window_end_errors"),
    "tables": ("format_param", "markdown_table"),
    "identification_figures": ("OUTPUT_LABELS", "fit_table", "plot_fits", "plot_model_responses",
                               "pole_table", "predict"),
    "tuning_figures": ("plot_search_history",),
    "plant_figures": ("failure_kind", "failure_kinds", "step_table"),
    "plant_variants": ("variant_starts_table", "variation_table"),
    # its CONTROLLERS, RUNS_FILE, META_FILE and RECHECK_* share their names with beyond's and
    # are reached as noise_mismatch.RUNS_FILE, ...
    "noise_mismatch": ("BEST", "MECHANISMS", "MECHANISMS_FILE", "NO_VALIDATION", "VALIDATION_CLEAN",
                       "VALIDATION_CLEAN_FILE", "VARIANTS_FILE", "VARIANT_MECHANISMS",
                       "controller_params", "ended_at_s", "j_contributions", "j_table",
                       "load_stored", "mechanism_conditions", "mechanism_table",
                       "plot_input_activity", "plot_j_distributions", "recheck",
                       "run_and_store", "validation_clean_conditions"),
    "guideline_figures": ("plot_grid_heat",),
    "tuning_studies": ("OVERFIT_MAX", "RATIO_TARGET", "THIRTEEN_SCHEDULE_STUDIES", "StoredStudy",
                       "study_values", "targets_met", "thirteen_schedule_table"),
    "performance": ("bench_module", "closed_loop_step_times", "integrator_error", "load_peers", "machine_load",
                    "mpc_step_times", "peer_check", "peers_table", "plant_speed", "process_speed",
                    "scenario_speed", "staircase"),
    "reproducibility": ("chapter_wall_times", "machine", "pinned_packages"),
    # the study's file names and constants stay beyond.RUNS_FILE, ...: not package-level names
    # its file names and controller list are reached as final_test.RUNS_FILE, ... (as beyond's)
    "final_test": ("final_conditions", "load_stored", "recheck", "run_and_store", "summary"),
    # as final_test's: its file names and controller are reached as baseline_rules.RUNS_FILE, ...
    "baseline_rules": ("conditions", "load_stored", "recheck", "run_and_store", "summary"),
    # as final_test's: its file names and settings are reached as noise_sensitivity.RUNS_FILE, ...
    "noise_sensitivity": ("is_current", "load_stored", "recheck", "run_and_store"),
    # its RECHECK_RTOL shares its name with noise_mismatch's: noise_designs.RECHECK_RTOL
    "noise_designs": ("CLEAN_SEARCH", "COST_ROWS", "DESIGNS", "clean_search_check",
                      "clean_search_files", "design_files", "design_table", "noise_design_cost",
                      "recheck_training"),
    "conclusions": ("BOUND_FORMS", "CLEAN_VALIDATION", "HEADLINE", "HEADLINE_COLUMNS",
                    "QUESTIONS", "ValidationJ", "against_bound", "headline_table",
                    "validation_j", "validation_runs", "validation_table"),
    "beyond": ("CONTROLLERS", "LINEAR_CONTROLLERS", "SCI_CANDIDATES", "choose_sci_candidate",
               "compare_runs", "compare_sci_candidates", "convert_wide_runs", "distribution",
               "index_medians_by_outcome", "load_stored", "long_indices", "reachable_segments",
               "recheck", "run_and_store", "run_study", "scenario_label", "sci_candidate_name",
               "sci_candidate_summary", "segment_end_errors", "store_sci_candidates",
               "store_study", "validation_scenario", "wide_indices"),
})
