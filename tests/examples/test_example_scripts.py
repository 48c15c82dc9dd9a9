"""The example scripts of examples/ run and write what their docstrings promise (small sizes)."""

import json
import runpy
import sys
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parents[2] / "examples"


def run_script(name, monkeypatch, *argv):
    monkeypatch.setattr(sys, "argv", [str(SCRIPTS / name), *argv])
    runpy.run_path(str(SCRIPTS / name), run_name="__main__")


def test_stochastic_script_reports_rates_near_the_target(tmp_path, monkeypatch, capsys):
    run_script("stochastic_mpc.py", monkeypatch, "--out", str(tmp_path), "--runs", "300")
    for name in ("violation_rates.png", "trajectories.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    result = json.loads((tmp_path / "stochastic_mpc.json").read_text())["controllers"]
    nominal = result["LinearMPC (nominal)"]["rate"][3]
    chance = result["StochasticMPC (indirect feedback)"]["rate"][3]
    assert nominal > 0.3 and chance < 0.2  # 300 runs: wide bands around 0.5 and 0.1
    assert "max rate" in capsys.readouterr().out


@pytest.mark.parametrize("script, argv, files", [
    ("hybrid_mpc.py", ["--steps", "4"], ("trajectories.png", "inputs.png", "summary.json")),
])
def test_script_writes_its_figures(script, argv, files, tmp_path, monkeypatch):
    run_script(script, monkeypatch, "--out", str(tmp_path), *argv)
    for name in files:
        assert (tmp_path / name).stat().st_size > 100
