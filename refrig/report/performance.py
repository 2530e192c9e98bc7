"""Speed of refrig's own parts, measured live, and the stored comparison with peer MPC tools.

The ``bench/`` scripts and the book's appendix "Performance" call these functions, so that the
figures they print are measured by the same code. Timing on a shared machine is noisy: every
function repeats its measurement and reports the median over the repeats (and the best), and
:func:`machine_load` tells what else was running.

* :func:`mpc_step_times`: one RMPC step (observer, conditional integral, QP, bookkeeping) in
  closed loop on its own prediction model, so that nothing but the controller costs time;
* :func:`closed_loop_step_times`: one step of a controller that needs the plant's scenario
  (``nmpc``, ``nmpc-of``), in closed loop on the plant;
* :func:`plant_speed`: open-loop plant stepping against real time, and the steady-state reset;
* :func:`integrator_error`: the plant's integrator against a tight reference solution;
* :func:`scenario_speed`: a whole closed-loop scenario run inside a process;
* :func:`process_speed`: a whole ``refrig`` command as a new process (start, import, build,
  run, write);
* :func:`load_peers`: the stored result of ``bench/peers.py`` (:data:`refrig.paths.PEERS_FILE`);
* :func:`peer_check`: a cheap live part of that comparison, through the peer adapters of
  ``bench/peer_adapters.py`` (loaded by :func:`bench_module`).
"""

from __future__ import annotations

__all__ = [
    "bench_module",
    "closed_loop_step_times",
    "integrator_error",
    "load_peers",
    "machine_load",
    "mpc_step_times",
    "peer_check",
    "peers_table",
    "plant_speed",
    "process_speed",
    "scenario_speed",
    "staircase",
]

import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from refrig.paths import BENCH_DIR, PEERS_FILE


def machine_load() -> str:
    """The load averages over 1, 5 and 15 minutes and the number of cores, as one line."""
    try:
        one, five, fifteen = os.getloadavg()
    except OSError:  # not available on this platform
        return f"load unknown, {os.cpu_count()} cores"
    return f"load average {one:.1f} / {five:.1f} / {fifteen:.1f} on {os.cpu_count()} cores"


def staircase(n: int, seed: int, half_width=(3.0, 1.0)) -> np.ndarray:
    """n inputs (Av %, N Hz), each drawn uniformly within ``half_width`` of the nominal."""
    from refrig.plant.signals import U0

    rng = np.random.default_rng(seed)
    return U0 + rng.uniform(-1.0, 1.0, size=(n, 2)) * np.asarray(half_width, dtype=float)


def _summary(values, higher_is_better: bool = False) -> dict:
    v = np.asarray(values, dtype=float)
    best = v.max() if higher_is_better else v.min()
    return {"median": float(np.median(v)), "best": float(best), "all": v.tolist()}


def mpc_step_times(model=None, scenario: str = "pid2018", repeat: int = 3,
                   controller: str = "rmpc", **rmpc_options) -> dict:
    """Time of a linear MPC's step in closed loop on its own prediction model (sampled exactly).

    The loop follows the scenario's reference schedule; a step is everything the controller's
    ``step`` does (for :meth:`refrig.control.rmpc.RMPC.step`: observer, conditional integral,
    QP). ``controller`` is a registered linear MPC made with ``model=model`` and the options
    (``rmpc``, ``ofmpc``, ``rmpc-sci``, ``rmpc-fci``). Returns, in ms, the median, 90th
    percentile and maximum of the step times and the median solver time, each the median over
    ``repeat`` runs, and the failures of the last run.
    """
    from refrig.benchmark.registry import make_controller
    from refrig.benchmark.scenario import load_scenario
    from refrig.control import load_default_model
    from refrig.control.lti import zoh_discretize
    from refrig.plant.signals import U0

    model = load_default_model() if model is None else model
    references = load_scenario(scenario).references()
    runs = []
    for _ in range(int(repeat)):
        ctrl = make_controller(controller, model=model, **rmpc_options)
        Ad, Bd = zoh_discretize(model.A, model.B, ctrl.Ts_s)
        x = np.linalg.solve(model.A, -model.B @ (U0 - model.u_op))  # the steady state for U0
        ctrl.reset(model.y_op + model.C @ x, U0)
        for k, r in enumerate(references):
            u = ctrl.step(k * ctrl.Ts_s, model.y_op + model.C @ x, r)
            x = Ad @ x + Bd @ (u - model.u_op)
        t = np.array([h.step_time_s for h in ctrl.history]) * 1e3
        s = np.array([h.solve_time_s for h in ctrl.history]) * 1e3
        runs.append({"median_ms": float(np.median(t)), "p90_ms": float(np.percentile(t, 90)),
                     "max_ms": float(t.max()), "solver_median_ms": float(np.nanmedian(s)),
                     "steps": int(t.size), "failures": ctrl.n_failures})
    out = {k: float(np.median([r[k] for r in runs]))
           for k in ("median_ms", "p90_ms", "max_ms", "solver_median_ms")}
    out.update(steps=runs[-1]["steps"], failures=runs[-1]["failures"],
               solver=ctrl.summary()["solver"], runs=runs)
    return out


def closed_loop_step_times(controller: str = "nmpc", scenario: str = "pid2018",
                           repeat: int = 3, **options) -> dict:
    """Time of a controller's step in closed loop on the plant (for ``nmpc`` and ``nmpc-of``,
    which predict with the plant's equations and measure the scenario's disturbances).

    The controller is made once (its compiled functions built before the clock starts) and
    runs the scenario ``repeat`` times on a plant built beforehand; a step is everything its
    ``step`` does (for :meth:`refrig.control.nmpc.NonlinearMPC.step`: EKF, one real-time
    iteration, bookkeeping). Returns the same figures as :func:`mpc_step_times` (ms), plus
    the median CPU time of a step in this thread (``cpu_median_ms``; on a loaded machine the
    wall time also counts the waits for a core), the worst step over all runs and the wall
    time of each run (s).
    """
    from refrig.benchmark.registry import make_controller
    from refrig.benchmark.runner import run_closed_loop
    from refrig.benchmark.scenario import load_scenario
    from refrig.plant.model import PlantSimulator

    sc = load_scenario(scenario)
    sim = PlantSimulator()
    ctrl = make_controller(controller, **options)
    step, cpu = ctrl.step, []

    def timed_step(*args):  # the step's CPU time in this thread: less sensitive to other load
        t0 = time.thread_time()
        u = step(*args)
        cpu.append(time.thread_time() - t0)
        return u

    ctrl.step = timed_step
    runs = []
    for _ in range(int(repeat)):
        cpu.clear()
        res = run_closed_loop(ctrl, sc, plant=sim)
        t = np.array([h.step_time_s for h in ctrl.history]) * 1e3
        s = np.array([h.solve_time_s for h in ctrl.history]) * 1e3
        runs.append({"median_ms": float(np.median(t)), "p90_ms": float(np.percentile(t, 90)),
                     "max_ms": float(t.max()), "solver_median_ms": float(np.nanmedian(s)),
                     "cpu_median_ms": float(np.median(cpu) * 1e3),
                     "steps": int(t.size), "failures": ctrl.n_failures,
                     "wall_s": float(res.meta["wall_s"])})
    out = {k: float(np.median([r[k] for r in runs]))
           for k in ("median_ms", "p90_ms", "max_ms", "solver_median_ms", "cpu_median_ms")}
    out.update(worst_ms=max(r["max_ms"] for r in runs), steps=runs[-1]["steps"],
               failures=runs[-1]["failures"], solver=ctrl.summary()["solver"], runs=runs)
    return out


def plant_speed(plant=None, seconds: int = 1400, seed: int = 0, repeat: int = 3) -> dict:
    """Open-loop stepping of the plant with inputs changing every sample, against real time.

    Each repeat resets the simulator to the nominal steady state (timed alone) and steps
    through a seeded :func:`staircase` of ``seconds`` samples. Returns the reset times (s),
    the stepping times (s) and the speed factors (simulated time over stepping time, and over
    reset plus stepping), as median, best and all.
    """
    from refrig.plant.model import PlantSimulator
    from refrig.plant.signals import D0

    sim = PlantSimulator(plant)
    u_seq = staircase(int(seconds), seed)
    simulated = int(seconds) * sim.Ts_s
    resets, steps, cpu = [], [], []
    for _ in range(int(repeat)):
        t0 = time.perf_counter()
        sim.reset()
        t1 = time.perf_counter()
        c1 = time.process_time()
        for u in u_seq:
            sim.step(u, D0)
        t2 = time.perf_counter()
        cpu.append(time.process_time() - c1)
        resets.append(t1 - t0)
        steps.append(t2 - t1)
    return {"simulated_s": simulated, "reset_s": _summary(resets), "steps_s": _summary(steps),
            "speed": _summary([simulated / s for s in steps], True),
            "speed_with_reset": _summary([simulated / (s + r) for s, r in zip(steps, resets)],
                                         True),
            "speed_cpu": _summary([simulated / c for c in cpu], True),
            "final_y": sim.outputs().tolist()}


def integrator_error(plant=None, reference_substeps: int = 96, seconds: int = 600,
                     seed: int = 0, half_width=(3.0, 1.0)) -> dict:
    """Largest output difference of the plant's integrator from a tight reference solution.

    Both start from the nominal steady state and follow the same seeded :func:`staircase`
    (inputs changing every sample, disturbances nominal); the reference is the same plant
    integrated with ``reference_substeps`` RK4 substeps per sample. Returns the largest
    absolute differences of (Tsec_evap_out °C, TSH K), in K.
    """
    from refrig.plant.model import Plant, default_plant
    from refrig.plant.signals import D0

    plant = default_plant() if plant is None else plant
    ref = Plant(plant.params, Ts_s=plant.Ts_s, substeps=int(reference_substeps), jit=plant.jit)
    x_a = x_b = plant.steady_state().x
    worst = np.zeros(2)
    for u in staircase(int(seconds), seed, half_width):
        x_a, y_a = plant.step_state_outputs(x_a, u, D0)
        x_b, y_b = ref.step_state_outputs(x_b, u, D0)
        worst = np.maximum(worst, np.abs(y_a - y_b))
    return {"max_abs_K": worst.tolist(), "substeps": plant.substeps,
            "reference_substeps": int(reference_substeps), "seconds": int(seconds),
            "half_width": list(half_width)}


def scenario_speed(controller: str = "rmpc", scenario: str = "pid2018", repeat: int = 3,
                   **options) -> dict:
    """A closed-loop run of a registered controller (made with ``options``) over a scenario,
    inside this process.

    The plant is built before the clock starts (once per process); each run includes the reset
    to the scenario's initial steady state. Returns the wall times (s) and speed factors
    (simulated time over wall time) as median, best and all, and the controller's share.
    """
    from refrig.benchmark.registry import make_controller
    from refrig.benchmark.runner import run_closed_loop
    from refrig.benchmark.scenario import load_scenario
    from refrig.plant.model import PlantSimulator

    sc = load_scenario(scenario)
    sim = PlantSimulator()
    walls, ctrl_s, cpu = [], [], []
    for _ in range(int(repeat)):
        ctrl = make_controller(controller, **options)
        c0 = time.process_time()
        res = run_closed_loop(ctrl, sc, plant=sim)
        cpu.append(time.process_time() - c0)
        walls.append(res.meta["wall_s"])
        hist = getattr(ctrl, "history", None)
        if hist and hasattr(hist[0], "step_time_s"):
            ctrl_s.append(float(np.sum([h.step_time_s for h in hist])))
    return {"controller": controller, "scenario": sc.name, "simulated_s": sc.duration_s,
            "wall_s": _summary(walls), "speed": _summary([sc.duration_s / w for w in walls], True),
            "speed_cpu": _summary([sc.duration_s / c for c in cpu], True),
            "controller_s": _summary(ctrl_s) if ctrl_s else None}


def process_speed(controller: str = "rmpc", scenario: str = "pid2018", repeat: int = 3) -> dict:
    """``refrig simulate --controller C --scenario S --out FILE`` as a new process each time.

    Wall time of the whole process (start, imports, plant build from the cache, run, CSV
    written), measured from outside. Returns the wall times (s) and speed factors as median,
    best and all.
    """
    from refrig.benchmark.scenario import load_scenario

    simulated = load_scenario(scenario).duration_s
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parent.parent.parent)
    env["PYTHONPATH"] = os.pathsep.join([root, *filter(None, [env.get("PYTHONPATH")])])
    walls, cpu = [], []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run.csv"
        cmd = [sys.executable, "-m", "refrig", "simulate", "--controller", controller,
               "--scenario", scenario, "--out", str(out)]
        for _ in range(int(repeat)):
            t0 = time.perf_counter()
            c0 = os.times()
            proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
            walls.append(time.perf_counter() - t0)
            c1 = os.times()
            cpu.append(c1.children_user + c1.children_system - c0.children_user
                       - c0.children_system)
            if proc.returncode != 0 or not out.exists():
                raise RuntimeError(f"{' '.join(cmd[2:])} failed: {proc.stderr.strip()[-300:]}")
    return {"command": " ".join(["refrig", *cmd[3:-1], "FILE"]), "simulated_s": simulated,
            "wall_s": _summary(walls), "speed": _summary([simulated / w for w in walls], True),
            "cpu_s": _summary(cpu),
            "speed_cpu": _summary([simulated / c for c in cpu], True)}


def load_peers(path: str | Path = PEERS_FILE) -> dict:
    """The stored result of ``bench/peers.py``.

    Raises
    ------
    FileNotFoundError
        If it has not been written (``python bench/peers.py --write``).
    """
    return json.loads(Path(path).read_text())


def peers_table(result: dict):
    """The peer result as a table: one row per tool, refrig first, with its ``group`` (``qp``,
    ``structured`` or ``nlp``: the result's ``groups`` say what each solves; a result stored
    before the groups has its NLP tools in ``nlp``)."""
    import pandas as pd

    rows = []
    for entry in result["tools"]:
        group = entry.get("group", "qp" if entry["package"] == "refrig" else "nlp")
        rows.append({"tool": entry["tool"], "group": group, "version": entry.get("version", ""),
                     "median step (ms)": entry["median_ms"], "p90 step (ms)": entry["p90_ms"],
                     "ratio to refrig": entry["ratio_to_refrig"],
                     "max |Δu0| from refrig": entry["max_du0"],
                     "failures": entry.get("failures", 0)})
    return pd.DataFrame(rows).set_index("tool")


def bench_module(name: str, folder: str | Path = BENCH_DIR):
    """Import the script ``bench/<name>.py`` as a module (``bench/`` is not a package).

    The module is imported with ``bench/`` first on ``sys.path`` while it loads, so that a
    script's imports of its neighbours (``from peer_adapters import compare``) resolve as they do
    when it runs as ``python bench/<name>.py``.

    Raises
    ------
    FileNotFoundError
        If there is no such script.
    """
    path = Path(folder) / f"{name}.py"
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist (the bench scripts are in {folder})")
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(path.parent))
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(path.parent))
    return module


def peer_check(stride: int, tools=("refrig", "casadi")) -> dict:
    """The peer comparison of ``bench/peers.py`` on every ``stride``-th recorded problem, silent.

    Returns
    -------
    dict
        As ``compare`` of ``bench/peer_adapters.py``: ``problems``, ``stride`` and ``tools`` (one
        entry per tool: ``package``, ``median_ms``, ``ratio_to_refrig``, ``max_du0``, ...).
    """
    return bench_module("peer_adapters").compare(stride=stride, tools=tuple(tools),
                                                 report=lambda line: None)
