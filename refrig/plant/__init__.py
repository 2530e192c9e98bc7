"""The plant: the R404A cycle re-creation, its signals, properties and steady-state analysis.

Modules: :mod:`~refrig.plant.signals` (names, units, limits, the operating point ``U0``, ``D0``,
``Y0``), :mod:`~refrig.plant.properties` (fluid property fits), :mod:`~refrig.plant.equations`
(the cycle's equations and its parameters), :mod:`~refrig.plant.model` (integrator, steady
states, linearization, the sampled simulator), :mod:`~refrig.plant.compiled` (the on-disk cache
of its compiled functions), :mod:`~refrig.plant.calibration` (valve coefficient, displacement
and charge on the operating point), :mod:`~refrig.plant.responses` (open-loop runs, step
responses, inputs for given outputs), :mod:`~refrig.plant.analysis` (RGA, steady-state maps,
reachability of references), :mod:`~refrig.plant.variants` (plant variants sampled from the
parameters' stated ranges), :mod:`~refrig.plant.sensors` (the random errors of the sensors
that read the outputs).
"""

from refrig._exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "signals": ("D0", "DISTURBANCES", "DISTURBANCE_DISPLAY_SCALE", "DISTURBANCE_LABELS",
                "DISTURBANCE_SHORT_NAMES", "DISTURBANCE_UNITS", "EVENT_SIGNALS", "INPUTS",
                "INPUT_LABELS", "INPUT_SHORT_NAMES", "INPUT_UNITS", "OUTPUTS", "OUTPUT_LABELS",
                "OUTPUT_SHORT_NAMES", "OUTPUT_UNITS", "RANGES", "REFERENCES", "U0", "U_MAX",
                "U_MIN", "Y0", "ZERO_CELSIUS_K", "SignalRange"),
    "properties": ("AIR", "DH_LIQ_HIGH_J_KG", "DH_VAP_HIGH_J_KG", "DH_VAP_LOW_J_KG",
                   "DS_VAP_HIGH_J_KGK", "FLUID", "GLYCOL", "P_AIR_PA", "P_HIGH_PA", "P_LOW_PA",
                   "P_SATURATION_PA", "R404A", "CacheDamaged", "Cheb1D", "Cheb2D",
                   "air_properties", "cache_dir", "coolprop_version", "fit_cache_path",
                   "fit_samples", "glycol_properties", "r404a", "read_samples",
                   "sample_coolprop", "samples_bytes", "samples_source", "secondary_properties",
                   "stored_samples"),
    "equations": ("N_STATES", "STATE_NAMES", "VARIATION_MAX", "X_SCALE", "Equations",
                  "PlantParameters"),
    "model": ("ZONE_MIN_FRACTION", "Linearization", "Plant", "PlantSimulator", "SteadyState",
              "default_plant"),
    "compiled": ("CFLAGS", "FORMAT", "MANIFEST", "OPT", "PLANT", "Kind",
                 "UnsafeCache", "artefact_key", "build", "build_in_child", "cache_root",
                 "check_private", "keep_interrupts", "load", "private_folder",
                 "sweep_stale_builds"),
    "calibration": ("CALIBRATED", "calibrate", "write_calibration"),
    "responses": ("inputs_for_outputs", "simulate_open_loop", "step_response"),
    "analysis": ("Reachability", "Segment", "SteadyStateGrid", "energy_balance_error",
                 "reachability", "relative_gain_array", "saturated_steady_state",
                 "scenario_segments", "settling_check",
                 "steady_state_grid", "time_constants_s", "valve_for_superheat"),
    "variants": ("SEED_RANGE", "check_seed", "differences", "parameter_file_text",
                 "sample_variant", "write_parameter_file"),
    "sensors": ("DTSAT_DP_K_PA", "PRESSURE_SIGMA_PA", "PT100_SIGMA_C", "SENSOR_SIGMA",
                "SURFACE_SIGMA_K", "superheat_sigma_K"),
})
