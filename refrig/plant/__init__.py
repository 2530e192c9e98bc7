"""The plant: the R404A cycle re-creation, its signals, properties and steady-state analysis.

Modules: :mod:`~refrig.plant.signals` (names, units, limits, the operating point ``U0``, ``D0``,
``Y0``), :mod:`~refrig.plant.properties` (fluid property fits), :mod:`~refrig.plant.equations`
(the cycle's equations and its parameters), :mod:`~refrig.plant.model` (integrator, steady
states, linearization, the sampled simulator), :mod:`~refrig.plant.compiled` (the on-disk cache
of its compiled functions), :mod:`~refrig.plant.calibration` (valve coefficient, displacement
and charge on the operating point), :mod:`~refrig.plant.responses` (open-loop runs, step
responses, inputs for given outputs), :mod:`~refrig.plant.analysis` (RGA, steady-state maps,
reachability of references).
"""

from refrig._exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "signals": ("INPUTS", "OUTPUTS", "DISTURBANCES", "REFERENCES", "EVENT_SIGNALS", "RANGES",
                "SignalRange", "U_MIN", "U_MAX", "U0", "Y0", "D0", "ZERO_CELSIUS_K",
                "INPUT_SHORT_NAMES", "OUTPUT_SHORT_NAMES", "DISTURBANCE_SHORT_NAMES",
                "INPUT_UNITS", "OUTPUT_UNITS", "DISTURBANCE_UNITS", "DISTURBANCE_DISPLAY_SCALE",
                "INPUT_LABELS", "OUTPUT_LABELS", "DISTURBANCE_LABELS"),
    "properties": ("r404a", "glycol_properties", "air_properties"),
    "equations": ("STATE_NAMES", "N_STATES", "X_SCALE", "PlantParameters", "Equations"),
    "model": ("Plant", "PlantSimulator", "SteadyState", "Linearization", "default_plant",
              "ZONE_MIN_FRACTION"),
    "calibration": ("CALIBRATED", "calibrate", "write_calibration"),
    "responses": ("simulate_open_loop", "step_response", "inputs_for_outputs"),
    "analysis": ("relative_gain_array", "steady_state_grid", "valve_for_superheat",
                 "scenario_segments", "reachability", "Segment", "Reachability"),
})
