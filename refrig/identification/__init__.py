"""Identification: the 4th-order model from step experiments, and FOPDT fits for PID tuning.

Modules: :mod:`~refrig.identification.experiments` (step experiments on the plant and their
data), :mod:`~refrig.identification.state_space` (ERA and N4SID starts, the identification
itself, the saved model), :mod:`~refrig.identification.refinement` (the output-error refinement
of a start),
:mod:`~refrig.identification.fopdt` (first-order-plus-dead-time fits). The tables and figures of an
identification are in :mod:`refrig.report.identification_figures`.
"""

from refrig._exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "experiments": ("DATA_COLUMNS", "Step", "StepExperiment", "default_identification_experiments",
                    "default_validation_experiments", "experiment_from_dict", "experiment_to_dict",
                    "input_profile", "run_experiments", "to_deviation"),
    "state_space": ("IdentificationResult", "StartCandidate", "SubspaceStart",
                    "compare_with_linearization", "d2c_tustin", "d2c_zoh", "era_start", "identify",
                    "identify_from_data", "load_experiments", "load_model", "nfoursid_start",
                    "nrmse_fit", "plant_linearization", "save_result", "simulate_zoh",
                    "step_response_estimate"),
    "refinement": ("RefinementReport", "output_weights", "refine_output_error", "to_modal_form"),
    "fopdt": ("FOPDT", "FOPDTFit", "fit_fopdt"),
})
