"""The layers run one way: the robot model and the shields import neither the simulator nor Gymnasium;
every shipped package sits in the layer contract."""

from __future__ import annotations

import subprocess
import sys

import pytest

HEAVY = ("gymnasium", "pymunk", "pygame", "torch", "stable_baselines3", "matplotlib", "casadi")


@pytest.mark.parametrize("package", ["kiwi_model", "shields"])
def test_import_pulls_in_no_simulator_or_learning_stack(package):
    code = f"import sys, {package}; print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "", f"import {package} loaded: {out}"


def test_the_old_kiwi_env_paths_are_the_model_layer():
    import kiwi_env.config
    import kiwi_env.mechanics
    import kiwi_env.spec
    import kiwi_model

    assert kiwi_env.spec.RobotSpec is kiwi_model.RobotSpec
    assert kiwi_env.config.ConfigError is kiwi_model.ConfigError
    assert kiwi_env.mechanics.wheel_speeds is kiwi_model.mechanics.wheel_speeds


def _pyproject():
    import tomllib
    from pathlib import Path

    return tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())


def test_every_shipped_package_is_in_the_layer_contract():
    """A package added to the wheel but left out of the contract would escape it."""
    conf = _pyproject()
    shipped = conf["tool"]["hatch"]["build"]["targets"]["wheel"]["packages"]
    contract = conf["tool"]["importlinter"]["contracts"][0]
    assert contract["layers"] == ["kiwi_tools", "agents", "kiwi_env", "shields", "kiwi_model"]
    assert sorted(shipped) == sorted(contract["layers"])
    assert sorted(conf["tool"]["importlinter"]["root_packages"]) == sorted(shipped)
    assert sorted(conf["tool"]["mypy"]["packages"]) == sorted(shipped)


def test_the_kiwi_command_is_the_tools_cli():
    assert _pyproject()["project"]["scripts"]["kiwi"] == "kiwi_tools.cli:main"
