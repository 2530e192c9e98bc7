"""Identification: the 4th-order model from step experiments, and FOPDT fits for PID tuning.

Modules: :mod:`~refrig.identification.experiments` (step experiments on the plant and their
data), :mod:`~refrig.identification.state_space` (ERA and N4SID starts, the identification
itself, the saved model), :mod:`~refrig.identification.refinement` (the output-error refinement
of a start), :mod:`~refrig.identification.figures` (its tables and figures),
:mod:`~refrig.identification.fopdt` (first-order-plus-dead-time fits).
"""

from refrig._exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "experiments": ("DATA_COLUMNS", "Step", "StepExperiment", "input_profile",
                    "default_identification_experiments", "default_validation_experiments",
                    "run_experiments", "to_deviation", "experiment_to_dict",
                    "experiment_from_dict"),
    "state_space": ("d2c_zoh", "d2c_tustin", "simulate_zoh", "nrmse_fit", "SubspaceStart",
                    "nfoursid_start", "step_response_estimate", "era_start",
                    "IdentificationResult", "StartCandidate", "identify_from_data", "identify",
                    "plant_linearization", "compare_with_linearization", "save_result",
                    "load_model", "load_experiments"),
    "refinement": ("RefinementReport", "output_weights", "refine_output_error", "to_modal_form"),
    "figures": ("OUTPUT_LABELS", "predict", "fit_table", "pole_table", "plot_fits",
                "plot_model_responses"),
    "fopdt": ("FOPDT", "FOPDTFit", "fit_fopdt"),
})
