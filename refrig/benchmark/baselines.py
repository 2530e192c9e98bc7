"""The baseline controllers C1 and C2 (the book's benchmark chapter): tuning, freezing and loading.

Both are tuned once, by a named rule, from step-response models of the plant at the operating
point, and frozen in ``data/generated/baselines/`` (``c1.toml``, ``c2.toml``, with the step tests that gave
the models in ``c1_step_tests.csv`` and ``c2_step_tests.csv``). :func:`make_c1` and
:func:`make_c2` build the controllers from the frozen files; :func:`tune_c1` and
:func:`tune_c2` repeat the tuning on a plant, so that a test can check that the frozen numbers
still follow from the plant.

The rule (:class:`TuningRule`):

1. From the operating point (u0, d0), step each input alone (Av by ``step_Av_pct``, N by
   ``step_N_Hz``) and record both outputs for ``duration_s``; fit an FOPDT model
   ``K exp(-theta s)/(tau s + 1)`` to each of the four responses by least squares
   (:func:`refrig.identification.fopdt.fit_fopdt`).
2. C1: pair N with Tsec_evap_out and Av with TSH; tune each loop with SIMC PI (Skogestad 2003)
   from its paired model, with the sampled loop's effective delay ``theta + Ts/2`` (zero-order
   hold) and ``tau_c = max(tau_c_factor * theta_eff, tau_c_min_s[i])`` for loop ``i``. With
   ``c1_loop1_model = "loop2-closed"`` (sequential loop closing, Skogestad and Postlethwaite
   2005, on the design of decentralized control; C1's frozen rule) the TSH loop is tuned first
   and closed, N is stepped with it closed (:func:`sequential_step_test`) and loop 1 is tuned
   on the FOPDT fit of that response: the plant loop 1 acts on once the fast loop is closed.
3. C2: a static decoupler ``M = G0^-1 diag(G0[i, p(i)])`` from the four fitted gains
   (:func:`refrig.control.pid.static_decoupler`); step each decoupled loop input (the inputs move
   along ``M[:, i]``, scaled so that the input that moves most, relative to its step size,
   moves by its step size), fit an FOPDT model to the loop's own output and tune the loop with
   the same SIMC PI formulas ("retuned diagonal loops"), from that model or, if the rule says
   so (``c2_loop_models``), from the open-loop model of the loop's paired element.

The frozen rules are :data:`C1_RULE` and :data:`C2_RULE`; their comments say why each
``tau_c`` is what it is. :data:`C1_OPEN_LOOP_RULE`, loop 1 tuned on the open-loop step of N, is
frozen beside them as ``c1-open-loop`` (the C1 of the study's earlier versions), for comparison.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from refrig.control.pid import (
    C1_PAIRING,
    DecentralizedPID,
    MultivariablePID,
    PIDGains,
    PIDLoop,
    pairing_matrix,
    simc_pi,
    static_decoupler,
)
from refrig.control.protocol import ControllerError
from refrig.files import dumps_toml, write_text_atomic
from refrig.identification.fopdt import FOPDT, FOPDTFit, fit_fopdt
from refrig.plant.signals import D0, INPUTS, OUTPUTS, U0, U_MAX, U_MIN

__all__ = [
    "C1_LOOP1_MODELS",
    "C1_OPEN_LOOP_NAME",
    "C1_OPEN_LOOP_RULE",
    "C1_RULE",
    "C2_RULE",
    "SEQUENTIAL_MODEL",
    "Baseline",
    "StepTest",
    "TuningRule",
    "baselines_dir",
    "decoupled_step_size",
    "freeze_baselines",
    "gain_matrix",
    "load_baseline",
    "make_c1",
    "make_c1_open_loop",
    "make_c2",
    "open_loop_models",
    "rga",
    "sequential_step_test",
    "step_test",
    "tune_c1",
    "tune_c2",
]


#: The models loop 1 of C1 can be tuned from (:attr:`TuningRule.c1_loop1_model`).
C1_LOOP1_MODELS = ("open-loop", "loop2-closed")

#: Name of C1 tuned by :data:`C1_OPEN_LOOP_RULE`, frozen beside C1 and C2.
C1_OPEN_LOOP_NAME = "c1-open-loop"

#: Name of the model of the step of N with C1's TSH loop closed.
SEQUENTIAL_MODEL = "Tsec_evap_out_C <- N_Hz, TSH loop closed"


@dataclass(frozen=True)
class TuningRule:
    """The tuning rule of the baselines (see the module docstring); frozen with them.

    Parameters
    ----------
    step_Av_pct, step_N_Hz : float
        Sizes of the input steps of the step tests.
    duration_s : float
        Length of every step test, s.
    tau_c_factor : float
        SIMC closed-loop time constant in units of the effective delay (1 = SIMC "tight").
    tau_c_min_s : float or pair of float
        Lower bound on the closed-loop time constant, s, of both loops or of loop 1 (output
        Tsec_evap_out) and loop 2 (output TSH); stored as a pair.
    c2_loop_models : pair of str
        For C2, the model each loop is tuned from: ``"decoupled"`` (the step test of the
        decoupled loop) or ``"paired"`` (the open-loop model of the loop's paired element, the
        plant the loop acts on when the other input is saturated). Not used by C1.
    c1_loop1_model : {'open-loop', 'loop2-closed'}
        For C1, the model loop 1 (Tsec_evap_out <- N) is tuned from: the open-loop step test of
        N, or the step of N with the TSH loop closed (sequential loop closing). Not used by C2.
    """

    step_Av_pct: float = 5.0
    step_N_Hz: float = 2.0
    duration_s: float = 600.0
    tau_c_factor: float = 1.0
    tau_c_min_s: float | tuple[float, float] = 0.0
    c2_loop_models: tuple[str, str] = ("decoupled", "decoupled")
    c1_loop1_model: str = "open-loop"

    def __post_init__(self):
        if self.c1_loop1_model not in C1_LOOP1_MODELS:
            raise ValueError(f"TuningRule.c1_loop1_model must be one of {C1_LOOP1_MODELS}; "
                             f"got {self.c1_loop1_model!r}")
        models = tuple(self.c2_loop_models)
        if len(models) != 2 or any(m not in ("decoupled", "paired") for m in models):
            raise ValueError("TuningRule.c2_loop_models must be two of 'decoupled', 'paired'; "
                             f"got {self.c2_loop_models!r}")
        object.__setattr__(self, "c2_loop_models", models)
        pair = np.broadcast_to(np.asarray(self.tau_c_min_s, dtype=float), (2,))
        if not np.all(np.isfinite(pair)) or np.any(pair < 0):
            raise ValueError(f"TuningRule.tau_c_min_s must be >= 0 (one or two values), got "
                             f"{self.tau_c_min_s!r}")
        object.__setattr__(self, "tau_c_min_s", tuple(float(x) for x in pair))
        for name in ("step_Av_pct", "step_N_Hz", "duration_s", "tau_c_factor"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"TuningRule.{name} must be finite and > 0, got {value!r}")
            object.__setattr__(self, name, value)

    @property
    def steps(self) -> np.ndarray:
        return np.array([self.step_Av_pct, self.step_N_Hz])

    def describe(self) -> str:
        return (
            "SIMC PI (Skogestad 2003) from FOPDT fits of open-loop step tests at the operating "
            f"point (Av +{self.step_Av_pct:g} %, N +{self.step_N_Hz:g} Hz, {self.duration_s:g} s"
            "): Kc = tau / (K (tau_c + theta_eff)), Ti = min(tau, 4 (tau_c + theta_eff)), "
            "theta_eff = theta + Ts/2, "
            f"tau_c = max({self.tau_c_factor:g} theta_eff, tau_c_min) with tau_c_min = "
            f"{self.tau_c_min_s[0]:g} s (loop 1, Tsec_evap_out), {self.tau_c_min_s[1]:g} s "
            "(loop 2, TSH); C2 loops tuned on the "
            f"{self.c2_loop_models[0]} (loop 1) and {self.c2_loop_models[1]} (loop 2) models"
            + ("; C1's loop 1 tuned on the step of N with its TSH loop closed (sequential loop "
               "closing)" if self.c1_loop1_model == "loop2-closed" else "")
        )

    def loop_gains(self, model: FOPDT, Ts_s: float, loop: int) -> tuple[PIDGains, float, float]:
        """SIMC PI gains for the model of loop ``loop`` (0 or 1); returns ``(gains,
        theta_eff_s, tau_c_s)``."""
        theta_eff = model.theta_s + Ts_s / 2
        tau_c = max(self.tau_c_factor * theta_eff, self.tau_c_min_s[loop])
        return simc_pi(model.K, model.tau_s, theta_eff, tau_c), theta_eff, tau_c


#: C1's frozen rule: sequential loop closing. Loop 2 (TSH <- Av) is SIMC "tight" (tau_c =
#: theta_eff) on the open-loop model TSH <- Av and is closed first; loop 1 (Tsec_evap_out <- N)
#: is then SIMC tight on the step of N with loop 2 closed, the plant loop 1 acts on. That fit
#: describes the response (R^2 about 0.92); the open-loop fit of Tsec_evap_out <- N does not
#: (R^2 about 0.05: the valve, moved by the TSH loop, does most of the work once it is closed,
#: and the open-loop response starts at about 8 times its final value), so a rule tuned on it
#: needs a hand-set floor on tau_c (:data:`C1_OPEN_LOOP_RULE`). With a fit that holds, SIMC's
#: own tau_c = theta_eff applies and no floor is needed.
C1_RULE = TuningRule(tau_c_factor=1.0, tau_c_min_s=(0.0, 0.0), c1_loop1_model="loop2-closed")

#: C2's frozen rule. Loop 1 (Tsec_evap_out) is tuned on the step test of the decoupled loop:
#: the static decoupler removes the interaction at steady state, so tau_c needs no allowance
#: for the RGA; 5 s (about 3 theta_eff, SIMC "smooth" rather than "tight") because the decoupler
#: is exact only at steady state (the valve's inverse response on Tsec_evap_out remains in
#: the first seconds). Loop 2 (TSH) is tuned, SIMC tight, on the open-loop model TSH <- Av,
#: the plant it acts on whenever N is saturated, and then C2 falls back to the valve alone on TSH
#: (see refrig.control.pid). That choice was made on the first schedule (now the scenario
#: capacity-stress), where N was at 50 Hz most of the time; tuned on the decoupled loop 2 test
#: instead (mostly an N step), loop 2 was underdamped on the valve there and C2 lost to C1 (J
#: about 1.2 to 1.8 for tau_c of loop 2 from 0.01 to 1 s). It is kept on the benchmark
#: schedule pid2018: the rule takes nothing from a scenario (step tests at the operating point
#: only), N still saturates in pid2018's saturation segment, and re-choosing it by its J on one
#: schedule would tune the baseline to that schedule.
C2_RULE = TuningRule(tau_c_factor=1.0, tau_c_min_s=(5.0, 0.0),
                     c2_loop_models=("decoupled", "paired"))

#: C1 by the open-loop rule, frozen beside the baselines as ``c1-open-loop`` (the C1 of the earlier
#: versions of this study, a comparison of the benchmark chapter). Loop 2 (TSH <- Av) is SIMC
#: "tight" (tau_c = theta_eff). Loop 1 (Tsec_evap_out <- N) is the weak element of C1's pairing: its
#: RGA element is about 0.12, so with the TSH loop closed the gain N -> Tsec_evap_out is about
#: 1/0.12 = 8.7 times the open-loop gain the SIMC formula is given (the valve, moved by the TSH
#: loop, does most of the work), and the first seconds of the open-loop response are also about 8
#: times its final value. SIMC's tau_c = theta_eff on that model makes the loop unstable on the
#: plant. The closed-loop time constant actually obtained is about lambda_11 (tau_c + theta_eff);
#: asking for 200 s makes it about 25 s, twice the lag tau + theta ~ 11 s of the valve's path to
#: Tsec_evap_out, the slowest path inside the loop. (On the plant, tau_c = 20 s oscillates, 100 s
#: overshoots by about 20 % of a 0.3 K step, 200 s settles in about 40 s without overshoot.)
C1_OPEN_LOOP_RULE = TuningRule(tau_c_factor=1.0, tau_c_min_s=(200.0, 0.0))


@dataclass
class StepTest:
    """An open-loop step test from the operating point.

    Attributes
    ----------
    name : str
        What was stepped, e.g. ``"Av_pct"`` or ``"loop1"``.
    du : ndarray (2,)
        The input step (Av %, N Hz), applied from t = 0 on.
    size : float
        The step of the signal the models are fitted against (the input, or the loop output
        ``v`` of a decoupled loop).
    t_s : ndarray
        Sample times, s.
    y : ndarray (n, 2)
        Outputs at those times; ``y[0]`` is the steady state before the step acts.
    """

    name: str
    du: np.ndarray
    size: float
    t_s: np.ndarray
    y: np.ndarray

    @property
    def final_gain(self) -> np.ndarray:
        """The change of both outputs at the test's end per unit of ``size`` (their steady-state
        gains, once the response has settled)."""
        return (self.y[-1] - self.y[0]) / self.size


def step_test(plant, du, duration_s: float, name: str, size: float, u0=U0, d0=D0) -> StepTest:
    """Step the inputs by ``du`` from the steady state at ``(u0, d0)`` and record the outputs."""
    y0 = np.asarray(plant.reset(np.array(u0, dtype=float), np.array(d0, dtype=float)))
    n = round(duration_s / plant.Ts_s)
    u = np.asarray(u0, dtype=float) + np.asarray(du, dtype=float)
    y = [y0] + [np.asarray(plant.step(u, np.array(d0, dtype=float))) for _ in range(n)]
    return StepTest(name=name, du=np.asarray(du, dtype=float), size=float(size),
                    t_s=np.arange(n + 1) * plant.Ts_s, y=np.array(y))


def sequential_step_test(plant, loop2_gains: PIDGains, step_N_Hz: float, duration_s: float,
                         u0=U0, d0=D0) -> StepTest:
    """Step N by ``step_N_Hz`` from the steady state at ``(u0, d0)`` with C1's TSH loop closed.

    The TSH loop is the PI ``loop2_gains`` on the valve (reference: TSH at the operating point,
    the valve held in its limits with the loop's anti-windup), as C1 runs it; loop 1 is open.
    The recorded Tsec_evap_out response is what loop 1 acts on once the TSH loop is closed
    (sequential loop closing). The returned test's ``du`` is the N step; the valve's moves are
    the loop's.
    """
    u_op = np.array(u0, dtype=float)
    d = np.array(d0, dtype=float)
    y0 = np.asarray(plant.reset(u_op.copy(), d.copy()), dtype=float)
    loop = PIDLoop(loop2_gains, plant.Ts_s)
    loop.reset(y0[1])
    n = round(duration_s / plant.Ts_s)
    av, speed = C1_PAIRING[1], C1_PAIRING[0]  # the TSH loop's input, loop 1's
    du = np.zeros(2)
    du[speed] = step_N_Hz
    y, out = y0, [y0]
    for _ in range(n):
        u = u_op + du
        v = loop.output(y0[1], y[1])
        u[av] = np.clip(u_op[av] + v, U_MIN[av], U_MAX[av])
        loop.update(u[av] - u_op[av])
        y = np.asarray(plant.step(u, d.copy()), dtype=float)
        out.append(y)
    return StepTest(name="N_Hz, TSH loop closed", du=du, size=float(step_N_Hz),
                    t_s=np.arange(n + 1) * plant.Ts_s, y=np.array(out))


@dataclass
class Baseline:
    """A tuned baseline: loop gains, the input map ``M`` and how they were obtained.

    Attributes
    ----------
    name : str
        ``"c1"`` or ``"c2"``.
    kind : str
        ``"decentralized"`` or ``"multivariable"``.
    gains : tuple of PIDGains
        Loop ``i`` acts on output ``i``.
    M : ndarray (2, 2)
        ``u = u0 + M v``: the pairing permutation (C1) or the static decoupler (C2).
    rule : TuningRule
    Ts_s : float
    models : dict of str to FOPDTFit
        The fitted models: ``"<output> <- <input>"`` for the open-loop tests, ``"loop1"``,
        ``"loop2"`` for C2's decoupled tests.
    loop_models : tuple of str
        Keys of ``models`` that each loop was tuned from.
    loop_design : list of dict
        ``theta_eff_s`` and ``tau_c_s`` of each loop.
    step_tests : list of StepTest
    u0, y0, d0 : ndarray
        The operating point.
    """

    name: str
    kind: str
    gains: tuple
    M: np.ndarray
    rule: TuningRule
    Ts_s: float
    models: dict
    loop_models: tuple
    loop_design: list
    step_tests: list = field(default_factory=list)
    u0: np.ndarray = field(default_factory=lambda: U0.copy())
    y0: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    d0: np.ndarray = field(default_factory=lambda: D0.copy())

    def controller(self):
        """A new controller with these parameters (named after the baseline)."""
        if self.kind == "decentralized":
            return DecentralizedPID(self.gains, pairing=C1_PAIRING, Ts_s=self.Ts_s,
                                    name=self.name)
        return MultivariablePID(self.gains, self.M, Ts_s=self.Ts_s, name=self.name)

    # --- files ----------------------------------------------------------------------------

    def step_tests_frame(self) -> pd.DataFrame:
        """All step tests in one long table (columns test, t, du1, du2, size, y1, y2)."""
        frames = [
            pd.DataFrame({"test": st.name, "t": st.t_s, "du1": st.du[0], "du2": st.du[1],
                          "size": st.size, "y1": st.y[:, 0], "y2": st.y[:, 1]})
            for st in self.step_tests
        ]
        return pd.concat(frames, ignore_index=True)

    def to_mapping(self, step_tests_file: str) -> dict:
        """The TOML content (see ``data/generated/baselines/c1.toml``)."""
        ctl = self.controller()
        K = ctl.pid_matrix()
        return {
            "name": self.name,
            "kind": self.kind,
            "rule": self.rule.describe(),
            "Ts_s": self.Ts_s,
            "M": self.M.tolist(),
            "tuning_rule": self._rule_mapping(),
            "operating_point": {
                "u0": list(map(float, self.u0)), "y0": list(map(float, self.y0)),
                "d0": list(map(float, self.d0)),
            },
            "loops": [
                {"output": OUTPUTS[i], "model": self.loop_models[i], **self.loop_design[i],
                 **self.gains[i].to_dict()}
                for i in range(2)
            ],
            "pid_matrix": {
                "comment": "u_j = u0_j + sum_i Kp[j][i] e_i + Ki[j][i] int e_i dt + "
                           "Kd[j][i] de_i/dt; rows Av, N; columns e1, e2",
                "Kp": K["Kp"].tolist(), "Ki_per_s": K["Ki"].tolist(), "Kd_s": K["Kd"].tolist(),
            },
            "models": [
                {"name": key, **fit.model.to_dict(), "rmse": fit.rmse, "r2": fit.r2}
                for key, fit in self.models.items()
            ],
            "step_tests": {
                "file": step_tests_file,
                "tests": [
                    {"name": st.name, "du": list(map(float, st.du)), "size": st.size,
                     "duration_s": float(st.t_s[-1])}
                    for st in self.step_tests
                ],
            },
        }

    def _rule_mapping(self) -> dict:
        # c1_loop1_model came after the baselines were first frozen: at its default it is left
        # out, so that a baseline frozen by the open-loop rule is written as it always was
        # (the run cache hashes these files)
        rule = asdict(self.rule)
        if rule["c1_loop1_model"] == TuningRule.c1_loop1_model:
            del rule["c1_loop1_model"]
        return rule

    def save(self, folder: str | Path) -> tuple[Path, Path]:
        """Write ``<name>.toml`` and ``<name>_step_tests.csv`` into ``folder`` (atomically)."""
        from refrig.benchmark.runner import write_csv_atomic

        folder = Path(folder)
        csv_name = f"{self.name}_step_tests.csv"
        header = (
            f"# Baseline {self.name.upper()} of the refrig project, frozen by "
            "refrig.benchmark.baselines.freeze_baselines; do not edit by hand.\n"
            f"# {self.rule.describe()}\n"
        )
        text = header + dumps_toml(self.to_mapping(csv_name))
        toml_path = folder / f"{self.name}.toml"
        csv_path = write_csv_atomic(self.step_tests_frame(), folder / csv_name)
        write_text_atomic(text, toml_path)
        return toml_path, csv_path

    @classmethod
    def load(cls, path: str | Path) -> Baseline:
        """Read a frozen baseline (the step tests are read from its CSV file if present)."""
        import tomllib

        path = Path(path)
        with path.open("rb") as fh:
            data = tomllib.load(fh)
        try:
            gains = tuple(
                PIDGains(Kc=lp["Kc"], Ti_s=lp["Ti_s"], Td_s=lp["Td_s"], N_d=lp["N_d"],
                         Tt_s=lp["Tt_s"], b=lp["b"])
                for lp in data["loops"]
            )
            models = {
                m["name"]: FOPDTFit(FOPDT(m["K"], m["tau_s"], m["theta_s"]), m["rmse"], m["r2"])
                for m in data["models"]
            }
            step_tests = []
            csv_path = path.parent / data["step_tests"]["file"]
            if csv_path.is_file():
                frame = pd.read_csv(csv_path)
                for spec in data["step_tests"]["tests"]:
                    part = frame[frame["test"] == spec["name"]]
                    step_tests.append(StepTest(
                        spec["name"], np.array(spec["du"]), spec["size"],
                        part["t"].to_numpy(), part[["y1", "y2"]].to_numpy(),
                    ))
            op = data["operating_point"]
            return cls(
                name=data["name"], kind=data["kind"], gains=gains, M=np.array(data["M"]),
                rule=TuningRule(**data["tuning_rule"]), Ts_s=data["Ts_s"], models=models,
                loop_models=tuple(lp["model"] for lp in data["loops"]),
                loop_design=[{"theta_eff_s": lp["theta_eff_s"], "tau_c_s": lp["tau_c_s"]}
                             for lp in data["loops"]],
                step_tests=step_tests, u0=np.array(op["u0"]), y0=np.array(op["y0"]),
                d0=np.array(op["d0"]),
            )
        except (KeyError, TypeError) as exc:
            raise ValueError(f"{path}: not a baseline file (missing or bad entry {exc})") from exc


def _model_key(i: int, j: int) -> str:
    return f"{OUTPUTS[i]} <- {INPUTS[j]}"


def open_loop_models(plant, rule: TuningRule, u0=U0, d0=D0):
    """Step each input alone and fit FOPDT models to both outputs.

    Returns
    -------
    models : dict
        ``"<output> <- <input>"`` -> FOPDTFit.
    tests : list of StepTest
    y0 : ndarray
        Outputs at the operating point.
    """
    models, tests = {}, []
    for j, size in enumerate(rule.steps):
        du = np.zeros(2)
        du[j] = size
        st = step_test(plant, du, rule.duration_s, INPUTS[j], size, u0, d0)
        tests.append(st)
        for i in range(2):
            models[_model_key(i, j)] = fit_fopdt(st.t_s, st.y[:, i], size)
    return models, tests, tests[0].y[0].copy()


def decoupled_step_size(direction, steps) -> float:
    """The step ``dv > 0`` of a decoupled loop input that moves the inputs along ``direction``.

    Chosen so that the input moving most relative to its open-loop step size moves by exactly
    that size: ``max_j |direction_j dv| / steps_j = 1``. (Scaling by the paired input alone
    can ask for a huge move of the other input when the pairing's RGA element is small: on the
    refrigeration plant, loop 2 of C2 would move N by about 36 Hz for a 5 % valve step.)
    """
    rel = np.abs(np.asarray(direction, dtype=float)) / np.asarray(steps, dtype=float)
    if not np.any(rel > 0):
        raise ValueError(f"decoupled direction {direction!r} does not move any input")
    return float(1.0 / rel.max())


def rga(G0) -> np.ndarray:
    """Relative gain array ``G0 * inv(G0).T`` of a steady-state gain matrix (Bristol 1966);
    see :func:`refrig.plant.analysis.relative_gain_array`."""
    from refrig.plant.analysis import (
        relative_gain_array,  # imports the plant (CasADi): only when used
    )

    return relative_gain_array(G0)


def gain_matrix(models: dict) -> np.ndarray:
    """Steady-state gains G0 (rows outputs, columns inputs) from the open-loop models."""
    return np.array([[models[_model_key(i, j)].model.K for j in range(2)] for i in range(2)])


def tune_c1(plant=None, rule: TuningRule | None = None, u0=U0, d0=D0) -> Baseline:
    """Tune C1 on a plant by the rule (see the module docstring)."""
    from refrig.benchmark.runner import new_simulator

    plant = new_simulator() if plant is None else plant
    rule = C1_RULE if rule is None else rule
    models, tests, y0 = open_loop_models(plant, rule, u0, d0)
    gains, design, keys = [None, None], [None, None], [None, None]
    # the TSH loop first: with the sequential rule loop 1 is tuned with it closed
    for i in (1, 0):
        key = _model_key(i, C1_PAIRING[i])
        if i == 0 and rule.c1_loop1_model == "loop2-closed":
            st = sequential_step_test(plant, gains[1], rule.step_N_Hz, rule.duration_s, u0, d0)
            tests.append(st)
            key = SEQUENTIAL_MODEL
            models[key] = fit_fopdt(st.t_s, st.y[:, 0], st.size)
        g, theta_eff, tau_c = rule.loop_gains(models[key].model, plant.Ts_s, i)
        gains[i] = g
        design[i] = {"theta_eff_s": theta_eff, "tau_c_s": tau_c}
        keys[i] = key
    return Baseline(
        name="c1", kind="decentralized", gains=tuple(gains), M=pairing_matrix(C1_PAIRING),
        rule=rule, Ts_s=plant.Ts_s, models=models, loop_models=tuple(keys), loop_design=design,
        step_tests=tests, u0=np.array(u0, dtype=float), y0=y0, d0=np.array(d0, dtype=float),
    )


def tune_c2(plant=None, rule: TuningRule | None = None, u0=U0, d0=D0) -> Baseline:
    """Tune C2 on a plant by the rule (see the module docstring)."""
    from refrig.benchmark.runner import new_simulator

    plant = new_simulator() if plant is None else plant
    rule = C2_RULE if rule is None else rule
    models, tests, y0 = open_loop_models(plant, rule, u0, d0)
    M = static_decoupler(gain_matrix(models), C1_PAIRING)
    gains, design, keys = [], [], []
    for i in range(2):
        dv = decoupled_step_size(M[:, i], rule.steps) * np.sign(M[C1_PAIRING[i], i])
        st = step_test(plant, M[:, i] * dv, rule.duration_s, f"loop{i + 1}", dv, u0, d0)
        tests.append(st)
        models[f"loop{i + 1}"] = fit_fopdt(st.t_s, st.y[:, i], dv)
        key = f"loop{i + 1}" if rule.c2_loop_models[i] == "decoupled" else _model_key(
            i, C1_PAIRING[i])
        g, theta_eff, tau_c = rule.loop_gains(models[key].model, plant.Ts_s, i)
        gains.append(g)
        design.append({"theta_eff_s": theta_eff, "tau_c_s": tau_c})
        keys.append(key)
    return Baseline(
        name="c2", kind="multivariable", gains=tuple(gains), M=M, rule=rule, Ts_s=plant.Ts_s,
        models=models, loop_models=tuple(keys), loop_design=design, step_tests=tests,
        u0=np.array(u0, dtype=float), y0=y0, d0=np.array(d0, dtype=float),
    )


def baselines_dir() -> Path:
    """``data/generated/baselines``."""
    from refrig.paths import BASELINES_DIR

    return BASELINES_DIR


def freeze_baselines(plant=None, rule: TuningRule | None = None, folder=None) -> dict:
    """Tune C1 and C2 and write them to ``folder`` (``data/generated/baselines`` by default).

    ``rule`` applies to both; by default each gets its frozen rule (:data:`C1_RULE`,
    :data:`C2_RULE`). Without ``rule``, C1 by :data:`C1_OPEN_LOOP_RULE` is frozen beside them
    as ``c1-open-loop`` (a comparison of the benchmark chapter, not a reference of the indices).
    """
    folder = baselines_dir() if folder is None else Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tuned = [tune_c1(plant, rule), tune_c2(plant, rule)]
    if rule is None:
        tuned.append(replace(tune_c1(plant, C1_OPEN_LOOP_RULE), name=C1_OPEN_LOOP_NAME))
    out = {}
    for baseline in tuned:
        baseline.save(folder)
        out[baseline.name] = baseline
    return out


def load_baseline(name: str, folder=None) -> Baseline:
    """The frozen baseline ``name`` (``"c1"`` or ``"c2"``)."""
    folder = baselines_dir() if folder is None else Path(folder)
    path = folder / f"{name}.toml"
    if not path.is_file():
        raise ControllerError(
            f"baseline {name} is not frozen yet: {path} does not exist "
            "(`refrig data baselines` writes it)"
        )
    return Baseline.load(path)


def make_c1():
    """C1, the decentralized PI baseline tuned by sequential loop closing (:data:`C1_RULE`), from
    ``data/generated/baselines/c1.toml``.

    Examples
    --------
    A controller is reset on the initial outputs and inputs, then stepped once per sample:

    >>> import numpy as np
    >>> from refrig.benchmark.baselines import make_c1
    >>> from refrig.benchmark.scenario import load_scenario
    >>> scenario = load_scenario("pid2018")
    >>> c1 = make_c1()
    >>> y0 = scenario.r0  # at rest on the references
    >>> c1.reset(y0, scenario.u0, scenario)
    >>> u = c1.step(0.0, y0, scenario.r0)  # no error yet: the inputs stay where they are
    >>> bool(np.allclose(u, scenario.u0))
    True
    """
    return load_baseline("c1").controller()


def make_c2():
    """C2, the multivariable PI baseline, from ``data/generated/baselines/c2.toml``."""
    return load_baseline("c2").controller()


def make_c1_open_loop():
    """C1 tuned by the open-loop rule (:data:`C1_OPEN_LOOP_RULE`), from
    ``data/generated/baselines/c1-open-loop.toml``: C1's pairing and TSH loop, its loop 1 tuned
    on the open-loop step of N with a floor of 200 s on tau_c."""
    return load_baseline(C1_OPEN_LOOP_NAME).controller()
