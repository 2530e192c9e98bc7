"""Identification: the 4th-order model from step experiments, and FOPDT fits for PID tuning.

Modules: :mod:`~refrig.identification.state_space` (experiments, ERA and N4SID starts,
output-error refinement, the saved model), :mod:`~refrig.identification.fopdt`
(first-order-plus-dead-time fits). The tables and figures of an identification are in
:mod:`refrig.report.identification_figures`.
"""

from refrig._exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "state_space": ("DEFAULT_MODEL_PATH", "DATA_COLUMNS", "Step", "StepExperiment", "input_profile",
                    "default_identification_experiments", "default_validation_experiments",
                    "run_experiments", "to_deviation", "d2c_zoh", "d2c_tustin",
                    "simulate_zoh", "nrmse_fit", "SubspaceStart", "nfoursid_start",
                    "step_response_estimate", "era_start", "RefinementReport", "output_weights",
                    "refine_output_error", "to_modal_form", "IdentificationResult",
                    "StartCandidate", "identify_from_data", "experiment_to_dict",
                    "experiment_from_dict", "identify", "plant_linearization",
                    "compare_with_linearization", "save_result", "load_model", "load_experiments"),
    "fopdt": ("FOPDT", "FOPDTFit", "fit_fopdt"),
})
