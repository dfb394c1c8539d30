"""The layers run one way: the robot model and the shields import neither the simulator nor Gymnasium."""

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
