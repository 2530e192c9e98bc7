"""The study: what the book reports, computed from the benchmark's runs.

Modules: :mod:`~refrig.study.results` (the paper's Table 2 beside ours, saturation episodes),
:mod:`~refrig.study.benchmark_report` (scenario and run figures, comparison tables),
:mod:`~refrig.study.mpc_report` (RMPC diagnostics), :mod:`~refrig.study.reproducibility`
(versions, machine, timings),
:mod:`~refrig.study.book_tables` (tables as Markdown, so the book numbers them as tables).
"""

from refrig._exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "results": ("published_table2", "table2_side_by_side", "table2_beside", "saturation_episodes",
                "saturation_summary"),
    "benchmark_report": ("plot_scenario", "plot_runs", "comparison_table"),
    "mpc_report": ("output_estimates", "plan_vs_realised", "solver_agreement",
                   "window_end_errors", "segment_errors", "ci_trace", "run_variants"),
    "reproducibility": ("pinned_packages", "machine", "chapter_wall_times"),
    "book_tables": ("markdown_table",),
})
