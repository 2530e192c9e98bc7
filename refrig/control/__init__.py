"""Control: the controller protocol and registry, PID, observer, conditional integral, MPC.

Modules: :mod:`~refrig.control.protocol` (what a controller is; the registry behind
``--controller``), :mod:`~refrig.control.lti` (linear models, discretization),
:mod:`~refrig.control.pid`, :mod:`~refrig.control.observer`,
:mod:`~refrig.control.conditional_integral`, :mod:`~refrig.control.ocp` (optimal-control problems
and their solvers), :mod:`~refrig.control.mpc` (the paper's RMPC),
:mod:`~refrig.control.parameters` (controller parameter files, ``--params``).
"""

from refrig._exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "protocol": ("Controller", "ControllerError", "OpenLoop", "register_controller",
                 "controller_names", "make_controller", "import_object"),
    "lti": ("LinearModel", "zoh_discretize"),
    "pid": ("PIDGains", "PIDLoop", "DecentralizedPID", "MultivariablePID", "simc_pi", "simc_pid"),
    "observer": ("LuenbergerObserver", "observer_gain"),
    "conditional_integral": ("ConditionalIntegral",),
    "ocp": ("LinearQuadraticOCP", "MultipleShootingSolver", "CondensedQP", "condense",
            "solve_nlp"),
    "mpc": ("RMPC", "make_rmpc", "load_default_model"),
    "parameters": ("ParamsFileError", "PARAMETER_SCHEMAS", "read_params", "params_toml"),
})
