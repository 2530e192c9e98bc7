"""The report: what the book shows, computed from the benchmark's runs and the stored studies.

Modules: :mod:`~refrig.report.results` (the paper's Table 2 beside ours, saturation episodes),
:mod:`~refrig.report.benchmark_figures` (scenario and run figures, comparison tables),
:mod:`~refrig.report.mpc_diagnostics` (RMPC diagnostics), :mod:`~refrig.report.tables` (tables as
Markdown, so the book numbers them as tables), :mod:`~refrig.report.identification_figures` (the
tables and figures of an identification), :mod:`~refrig.report.tuning_figures` (the search
history), :mod:`~refrig.report.tuning_studies` (the stored tuning studies, read and compared),
:mod:`~refrig.report.performance` (speed figures, the stored peer comparison),
:mod:`~refrig.report.reproducibility` (versions, machine, timings), :mod:`~refrig.report.beyond`
(the study of "Beyond the paper": its runs, its stored tables and their re-check).
No module here has a command line: every regeneration is a ``refrig`` command (``refrig data``).
"""

from refrig._exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "results": ("TABLE2_KEYS", "published_table2", "table2_side_by_side", "table2_beside",
                "Episode", "saturation_episodes", "saturation_summary"),
    "benchmark_figures": ("plot_scenario", "plot_runs", "comparison_table"),
    "mpc_diagnostics": ("output_estimates", "plan_vs_realised", "SolverAgreement",
                        "solver_agreement", "segment_of", "window_end_errors", "segment_errors",
                        "ci_trace", "saturated_steady_state", "VariantRuns", "run_variants"),
    "tables": ("markdown_table",),
    "identification_figures": ("OUTPUT_LABELS", "predict", "fit_table", "pole_table",
                               "plot_fits", "plot_model_responses"),
    "tuning_figures": ("plot_search_history",),
    "tuning_studies": ("StoredStudy", "THIRTEEN_SCHEDULE_STUDIES", "thirteen_schedule_table",
                       "targets_met"),
    "performance": ("machine_load", "staircase", "mpc_step_times", "plant_speed",
                    "integrator_error", "scenario_speed", "process_speed", "load_peers",
                    "peers_table", "bench_module", "peer_check"),
    "reproducibility": ("pinned_packages", "machine", "chapter_wall_times"),
    "beyond": ("CONTROLLERS", "LINEAR_CONTROLLERS", "run_study", "distribution", "load_stored",
               "recheck", "store_study", "wide_indices", "long_indices", "convert_wide_runs",
               "compare_sci_candidates", "sci_candidate_summary", "choose_sci_candidate",
               "store_sci_candidates", "index_medians_by_outcome"),
})
