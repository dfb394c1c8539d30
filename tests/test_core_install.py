"""The core install (numpy + PyYAML) runs the shields on its own: what a real robot's controller needs."""

from __future__ import annotations

import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

EXAMPLE = """
import sys
import numpy as np
from kiwi_model import load_robot
from shields import make_pipeline, velocity_reserve

robot = load_robot("kiwi_tall")
assert abs(velocity_reserve(robot, np.array([1.0, 0.0, 0.0])) - 1.732) < 1e-3
pipeline = make_pipeline("reserve", robot)
pipeline.reset(np.zeros(3))
out = pipeline.filter(np.zeros(3), np.zeros(3), np.array([2.0, 0.0, 0.0]), 0.02)
assert 0 < out.twist[0] < 2.0
heavy = [m for m in ("gymnasium", "pymunk", "pygame", "matplotlib", "torch") if m in sys.modules]
print("ok", heavy)
"""


@pytest.mark.slow
def test_core_install_runs_the_shield_alone(tmp_path):
    env = tmp_path / "venv"
    venv.create(env, with_pip=True)
    py = env / "bin" / "python"
    subprocess.run([py, "-m", "pip", "install", "-q", str(ROOT)], check=True, cwd=tmp_path, timeout=600)
    listed = subprocess.run([py, "-m", "pip", "list"], capture_output=True, text=True, check=True).stdout.lower()
    for extra in ("gymnasium", "pymunk", "pygame", "torch", "casadi", "matplotlib"):
        assert extra not in listed, f"the core install pulled {extra}"
    out = subprocess.run([py, "-c", EXAMPLE], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok []"
    assert sys.executable != str(py)
