"""The benchmark: scenarios, the closed-loop runner, the indices, the baselines C1 and C2, sweeps.

Modules: :mod:`~refrig.benchmark.scenario` (scenario files, random scenarios),
:mod:`~refrig.benchmark.margin` (the margin rule), :mod:`~refrig.benchmark.runner`
(one closed-loop run), :mod:`~refrig.benchmark.indices` (IAE, ITAE, IAVU, relative indices, J),
:mod:`~refrig.benchmark.baselines` (C1 and C2: tuning rule, frozen parameters),
:mod:`~refrig.benchmark.sweeps` (many runs in parallel, cached).
"""

from refrig._exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "scenario": ("Scenario", "Event", "RitaeWindow", "ScenarioError", "load_scenario",
                 "available_scenarios", "random_scenario", "write_scenario", "VALIDATION_SEEDS",
                 "validation_path", "TRAINING_SEEDS", "write_training_set"),
    "margin": ("MarginReport", "MarginRule", "check_margin"),
    "runner": ("RunResult", "PartialRunError", "run_closed_loop", "new_simulator"),
    "indices": ("WEIGHTS", "raw_indices", "relative_indices", "combined_index", "relative_table"),
    "baselines": ("Baseline", "make_c1", "make_c2", "load_baseline", "freeze_baselines"),
    "sweeps": ("RunSpec", "RunOutcome", "run_many", "indices_table", "failures"),
})
