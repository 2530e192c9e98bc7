"""Adding a controller is its code and one registry line: a controller defined here, registered
with one line, runs through ``refrig simulate``, ``refrig benchmark --params`` and ``refrig tune``
(whose runs go to a spawned worker process, which must know the controller too).

It is a decentralized PI for the fake plant of tests/fakes.py with one option, the SIMC closed-loop
time constant as a multiple of each loop's delay; the runs use the 300-s test scenario.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pandas as pd
import pytest
from fakes import fake_simc_gains

from refrig.benchmark import registry
from refrig.cli.main import main
from refrig.control.options import Option, Options, Search
from refrig.control.parameters import read_params
from refrig.control.pid import DecentralizedPID

SCENARIO = str(Path(__file__).parent / "data" / "short_two_events.toml")
FAKE = ["--plant", "fakes:FakeFOPDTPlant"]

#: The toy controller's one option: its default, allowed range, doc and search range.
TOY_OPTIONS = Options(
    Option("tau_factor", "float", 3.0, 0.5, 20.0, doc="SIMC tau_c as a multiple of the delay",
           search=Search(1.5, 6.0, log=True)),
)


def make_toy(tau_factor: float = TOY_OPTIONS["tau_factor"].default) -> DecentralizedPID:
    """The toy controller (a module-level factory: worker processes import it by name)."""
    return DecentralizedPID(fake_simc_gains(tau_factor), name="toy-pi")


@pytest.fixture
def toy(monkeypatch):
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    monkeypatch.setattr(registry, "_ADDED", dict(registry._ADDED))
    registry.register_controller("toy-pi", make_toy, TOY_OPTIONS)  # the one line
    return "toy-pi"


def params_file(path: Path, tau_factor: float) -> Path:
    path.write_text(f'controller = "toy-pi"\n[params]\ntau_factor = {tau_factor!r}\n')
    return path


def test_the_registered_controller_simulates_with_and_without_params(toy, tmp_path):
    default, tight = tmp_path / "default.csv", tmp_path / "tight.csv"
    assert main(["simulate", "--controller", toy, "--scenario", SCENARIO, *FAKE,
                 "--out", str(default)]) == 0
    f = params_file(tmp_path / "p.toml", 1.5)
    assert main(["simulate", "--controller", toy, "--params", str(f), "--scenario", SCENARIO,
                 *FAKE, "--out", str(tight)]) == 0
    a, b = pd.read_csv(default), pd.read_csv(tight)
    assert len(a) == len(b) and not a["u1"].equals(b["u1"])  # the parameter reached the PI
    # the factory's default is the declared one: no file = the file with the default
    same = tmp_path / "same.csv"
    assert main(["simulate", "--controller", toy, "--params",
                 str(params_file(tmp_path / "d.toml", 3.0)), "--scenario", SCENARIO, *FAKE,
                 "--out", str(same)]) == 0
    pd.testing.assert_frame_equal(a, pd.read_csv(same))


def test_the_registered_controller_checks_its_params_file(toy, tmp_path, capsys):
    f = params_file(tmp_path / "p.toml", 50.0)
    assert main(["simulate", "--controller", toy, "--params", str(f), "--scenario", SCENARIO,
                 *FAKE, "--out", str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err
    assert "params.tau_factor = 50.0" in err and "[0.5, 20]" in err


def test_the_registered_controller_is_tuned_and_benchmarked_with_the_result(toy, tmp_path):
    best = tmp_path / "best.toml"
    trials = tmp_path / "trials.csv"
    assert main(["tune", "--controller", toy, "--trials", "2", "--workers", "1",
                 "--batch-size", "2", "--seed", "3", "--scenario", SCENARIO, *FAKE,
                 "--cache-dir", str(tmp_path / "cache"), "--no-progress",
                 "--storage", str(tmp_path / "study.journal"), "--out", str(best),
                 "--trials-csv", str(trials)]) == 0
    table = pd.read_csv(trials)
    assert table["number"].tolist() == [0, 1] and (table["state"] == "COMPLETE").all()
    assert table["tau_factor"].iloc[0] == 3.0  # the warm start: the declared default
    assert table["tau_factor"].between(1.5, 6.0).all()  # the declared search range
    params = read_params(best, toy, TOY_OPTIONS)
    prov = tomllib.loads(best.read_text())["provenance"]
    assert prov["storage"] == "study.journal"
    assert params["tau_factor"] == table.loc[table["value"].idxmin(), "tau_factor"]
    # benchmark --params reproduces the search's J against C2 (same plant and scenario)
    report = tmp_path / "report.json"
    assert main(["benchmark", "--controller", toy, "--params", str(best), "--scenario",
                 SCENARIO, *FAKE, "--json", str(report)]) == 0
    rel = json.loads(report.read_text())["relative"]
    assert rel["c2"]["J"] == pytest.approx(prov["J_c2"], abs=1e-9)
    assert "J_c1" not in prov  # a search records J against its objective's baseline only


def test_every_registered_controller_has_options_and_its_defaults_are_the_declared_ones():
    import dataclasses

    from refrig.control.nmpc import NonlinearMPC
    from refrig.control.parameters import check_params

    for name in ("c1", "c2", "open-loop"):
        assert len(registry.controller_options(name)) == 0
    for name in ("rmpc", "rmpc-sci", "rmpc-fci", "ofmpc", "nmpc"):
        options = registry.controller_options(name)
        assert len(options) > 0, name
        if name == "nmpc":  # not built here (its first build compiles C code)
            fields = {f.name: f.default for f in dataclasses.fields(NonlinearMPC)}
            made = {k: fields[k] for k in options}
        else:
            controller = registry.make_controller(name)
            made = {k: getattr(controller, k) for k in options}
        for k, o in options.items():
            if o.default is not None:
                assert made[k] == o.default, (name, k)
                # a default is inside its allowed range
                value = list(o.default) if isinstance(o.default, tuple) else o.default
                assert check_params(name, {k: value}, options)[k] == o.default, (name, k)
    # rmpc-sci's settle_tol (declared None) is its factory's 0.4 e_th
    from refrig.control.options import SCI_TOL_RATIO

    sci = registry.make_controller("rmpc-sci")
    assert sci.settle_tol == pytest.approx(tuple(SCI_TOL_RATIO * e for e in sci.e_th))


def test_ofmpc_and_nmpc_take_a_params_file(tmp_path):
    for name, text in (("ofmpc", "sigma_d = [0.1, 0.1]\nqp = 1\n"),
                       ("nmpc", "lm = 0.001\nqp = 1\n")):
        f = tmp_path / f"{name}.toml"
        f.write_text(f'controller = "{name}"\n[params]\n{text.splitlines()[0]}\n')
        assert read_params(f, name, registry.controller_options(name))
        f.write_text(f'controller = "{name}"\n[params]\n{text}')
        with pytest.raises(ValueError, match="unknown field params.qp"):
            read_params(f, name, registry.controller_options(name))
