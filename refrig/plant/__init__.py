"""The plant: the R404A cycle re-creation, its signals, properties and steady-state analysis.

Modules: :mod:`~refrig.plant.signals` (names, units, limits, operating point),
:mod:`~refrig.plant.properties` (fluid property fits), :mod:`~refrig.plant.model` (the
moving-boundary model, steady states, linearization, simulation), :mod:`~refrig.plant.compiled`
(the on-disk cache of its compiled functions), :mod:`~refrig.plant.analysis` (RGA, steady-state
maps, reachability of references).
"""

from refrig._exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "signals": ("INPUTS", "OUTPUTS", "DISTURBANCES", "REFERENCES", "RANGES", "U_MIN", "U_MAX",
                "U0", "Y0", "D0", "ZERO_CELSIUS_K", "INPUT_LABELS", "OUTPUT_LABELS",
                "DISTURBANCE_LABELS"),
    "properties": ("r404a", "glycol_properties", "air_properties"),
    "model": ("Plant", "PlantParameters", "PlantSimulator", "SteadyState", "Linearization",
              "default_plant", "simulate_open_loop", "step_response", "inputs_for_outputs",
              "calibrate"),
    "analysis": ("relative_gain_array", "steady_state_grid", "valve_for_superheat",
                 "scenario_segments", "reachability", "Segment", "Reachability"),
})
