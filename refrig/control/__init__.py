"""Control: the controller protocol, PID, observer, conditional integral, the MPCs, options.

Modules: :mod:`~refrig.control.protocol` (what a controller is), :mod:`~refrig.control.open_loop`,
:mod:`~refrig.control.lti` (linear models, discretization), :mod:`~refrig.control.pid`,
:mod:`~refrig.control.observer`, :mod:`~refrig.control.kalman` (a steady-state Kalman filter in
the observer's place), :mod:`~refrig.control.conditional_integral`,
:mod:`~refrig.control.integrals` (generalized conditional integrals), :mod:`~refrig.control.ocp`
(optimal-control problems and their solvers), :mod:`~refrig.control.rmpc` (the paper's RMPC),
:mod:`~refrig.control.rmpc_variants` (``rmpc-sci``, ``rmpc-sci-kalman``, ``rmpc-sci-adaptive``,
``rmpc-fci``), :mod:`~refrig.control.ofmpc` (offset-free MPC, and ``ofmpc-adaptive``),
:mod:`~refrig.control.noise_scale` (an online estimate of the measurement noise), :mod:`~refrig.control.nmpc` (nonlinear MPC), :mod:`~refrig.control._common`
(what the MPCs share), :mod:`~refrig.control.options` (each controller option declared once),
:mod:`~refrig.control.parameters` (controller parameter files, ``--params``). The named
controllers behind ``--controller`` are in :mod:`refrig.benchmark.registry`.
"""

from refrig._exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "protocol": ("Controller", "ControllerError", "import_object"),
    "open_loop": ("OpenLoop",),
    "lti": ("LinearModel", "zoh_discretize"),
    "pid": ("PIDGains", "PIDLoop", "DecentralizedPID", "MultivariablePID", "simc_pi", "simc_pid"),
    "observer": ("DISCRETIZATIONS", "LinearEstimator", "LuenbergerObserver", "observer_gain"),
    "kalman": ("AdaptiveKalmanFilter", "KALMAN_FORMS", "NOISE_SHAPES", "SteadyStateKalmanFilter",
               "kalman_form", "noise_input"),
    "conditional_integral": ("ConditionalIntegral",),
    "ocp": ("LinearQuadraticOCP", "MultipleShootingSolver", "CondensedQP", "condense",
            "solve_nlp"),
    "van_loan": ("VAN_LOAN_MAX_RHO_H", "van_loan_gramian"),
    "_common": ("StepRecord", "load_default_model"),
    "rmpc": ("RMPC", "make_rmpc"),
    "rmpc_variants": ("RMPCGeneralizedCI", "make_rmpc_sci", "make_rmpc_sci_kalman",
                      "make_rmpc_sci_adaptive", "make_rmpc_fci"),
    "ofmpc": ("OffsetFreeMPC", "make_ofmpc", "make_ofmpc_adaptive", "make_ofmpc_adaptive_ci"),
    "noise_scale": ("MAD_TO_SIGMA", "NoiseScaleEstimator", "design_sigma"),
    "nmpc": ("NonlinearMPC", "make_nmpc", "make_nmpc_offset_free"),
    "options": ("ESTIMATORS", "Option", "Options", "Search", "RMPC_OPTIONS", "RMPC_SCI_OPTIONS",
                "RMPC_FCI_OPTIONS", "OFMPC_OPTIONS", "OFMPC_ADAPTIVE_OPTIONS",
                "OFMPC_ADAPTIVE_CI_OPTIONS",
                "NMPC_OPTIONS", "NMPC_OF_OPTIONS", "BOUND_OPTIONS"),
    "parameters": ("ParamsFileError", "read_params", "params_toml"),
})
