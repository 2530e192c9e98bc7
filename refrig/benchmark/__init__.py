"""The benchmark: scenarios, the closed-loop runner, the indices, the baselines C1 and C2, sweeps.

Modules: :mod:`~refrig.benchmark.scenario` (scenario files, random scenarios),
:mod:`~refrig.benchmark.margin` (the margin rule), :mod:`~refrig.benchmark.mismatch` (runs on
a plant variant: its own steady start), :mod:`~refrig.benchmark.runner`
(one closed-loop run), :mod:`~refrig.benchmark.indices` (IAE, ITAE, IAVU, relative indices, J),
:mod:`~refrig.benchmark.baselines` (C1 and C2: tuning rule, frozen parameters),
:mod:`~refrig.benchmark.sweeps` (many runs in parallel, cached), :mod:`~refrig.benchmark.registry`
(the named controllers behind ``--controller``: factories and options),
:mod:`~refrig.benchmark.noise` (named measurement-noise levels, runs over noise seeds),
:mod:`~refrig.benchmark.uncertainty` (the conditions of the noise-and-mismatch study, in three
disjoint sets), :mod:`~refrig.benchmark.suite` (the benchmark suite for any controller,
``refrig evaluate``), :mod:`~refrig.benchmark.energy` (compressor work, cooling and COP of
a recorded run, by replay), :mod:`~refrig.benchmark.final_test` (the final test set, which no
search or selection may use), :mod:`~refrig.benchmark.bound` (an estimate of the best J: nmpc
with a preview of the schedule and a cost matched to J).
"""

from refrig._exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "scenario": ("DEFAULT_RITAE_WINDOW_S", "EVENT_KINDS", "INITIAL_SIGNALS", "MAX_SAMPLES",
                 "RANDOM_BANDS", "RANDOM_DURATION_S", "RANDOM_LAST_SEGMENT_S", "RANDOM_MIN_GAP_S",
                 "SATURATION_SHORTFALL_K", "STEP_SIZES", "TRAINING_SEEDS", "VALIDATION_SEEDS", "Event",
                 "RitaeWindow", "Scenario", "ScenarioError", "available_scenarios",
                 "load_scenario", "random_command", "random_scenario", "scenario_dir", "scenario_path",
                 "training_scenarios", "validation_dir", "validation_header", "validation_path",
                 "validation_scenarios", "write_scenario", "write_training_set",
                 "write_validation_set"),
    "margin": ("DEFAULT_RULE", "MarginReport", "MarginRule", "SegmentMargin", "check_margin",
               "check_segment"),
    "mismatch": ("START_TOLERANCE", "PlantFile", "UnreachableStart", "start_on_plant"),
    "runner": ("COLUMNS", "PartialRunError", "PlantLoop", "RunResult", "check_runnable",
               "make_plant", "new_simulator", "real_pair", "run_closed_loop", "solver_failures",
               "write_csv_atomic"),
    "indices": ("OUTPUT_COLUMNS", "WEIGHTS", "combined_index", "iae", "iavu", "in_window", "itae",
                "output_columns", "ratio", "raw_indices", "relative_indices", "relative_table",
                "weight_of"),
    "baselines": ("C1_LOOP1_MODELS", "C1_OPEN_LOOP_NAME", "C1_OPEN_LOOP_RULE", "C1_RULE",
                  "C2_RULE", "SEQUENTIAL_MODEL", "Baseline", "StepTest", "TuningRule",
                  "baselines_dir", "decoupled_step_size", "freeze_baselines", "gain_matrix",
                  "load_baseline", "make_c1", "make_c1_open_loop", "make_c2",
                  "open_loop_models", "rga", "sequential_step_test", "step_test", "tune_c1",
                  "tune_c2"),
    "sweeps": ("DEFAULT_PLANT", "LazyProcessPool", "RunOutcome", "RunSpec",
               "cache_key", "code_version", "default_cache_dir", "default_executor", "failures",
               "indices_table", "run_many", "run_spec", "user_code_digest"),
    "noise": ("DTSAT_DP_K_PA", "NOISE_LEVELS", "NOISE_MAX", "NOISE_SEEDS_MAX", "OUTPUT_KINDS",
              "PRESSURE_SIGMA_PA", "PT100_SIGMA_C", "SURFACE_SIGMA_K", "NoiseBenchmark",
              "NoiseLevel", "j_table", "noise_benchmark_from_records", "noise_seeds",
              "parse_noise", "run_noise_seeds", "summarize_seeds", "superheat_sigma_K"),
    "registry": ("ControllerEntry", "added_entries", "controller_names", "controller_options",
                 "make_controller", "register_controller", "restore_entries"),
    "suite": ("BOOTSTRAP_RESAMPLES", "MAX_VARIANTS", "SCENARIO_SETS", "evaluate",
              "expand_scenarios", "suite_conditions", "summarize_suite"),
    "bound": ("BOUND_FLOOR", "BoundMPC", "j_matched_weights", "make_bound",
              "typical_magnitudes"),
    "energy": ("REPLAY_ATOL", "RunEnergy", "energy_table", "replay_energy"),
    "final_test": ("FINAL_TEST_SEEDS", "final_test_dir", "final_test_header", "final_test_path",
                   "final_test_scenarios", "write_final_test_set"),
    "uncertainty": ("CONDITION_KINDS", "NOISE_SEEDS", "SCENARIO_SEEDS", "SETS", "VARIANT_SEEDS",
                    "Condition", "check_noise_pair", "check_variant_files", "condition_of_row",
                    "condition_product",
                    "run_conditions", "set_conditions", "set_scenarios", "summarize",
                    "variant_file", "write_variant_files"),
})
