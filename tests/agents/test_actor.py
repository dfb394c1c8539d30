"""The lean deterministic actor gives predict's actions, float for float."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from agents.actor import DeterministicActor
from agents.policy_io import load_policy

ROOT = Path(__file__).resolve().parents[2]
POLICIES = sorted(p.parent for p in (ROOT / "policies").glob("*/config.yaml"))


@pytest.mark.parametrize("folder", POLICIES, ids=lambda p: p.name)
def test_shipped_policies_take_the_lean_path_with_predicts_floats(folder):
    policy = load_policy(folder)
    actor = DeterministicActor(policy)
    assert actor.lean
    rng = np.random.default_rng(1)
    space = policy.observation_space
    batch = rng.uniform(np.maximum(space.low, -3), np.minimum(space.high, 3), (64, *space.shape)).astype(np.float32)
    for obs in batch:
        np.testing.assert_array_equal(actor(obs), policy.predict(obs, deterministic=True)[0])
    np.testing.assert_array_equal(actor(batch), policy.predict(batch, deterministic=True)[0])


def test_a_policy_it_cannot_shorten_goes_through_predict():
    class Scripted:
        def predict(self, obs, deterministic=False):
            return np.tanh(np.asarray(obs)[:3]), None

    actor = DeterministicActor(Scripted())
    assert not actor.lean
    np.testing.assert_array_equal(actor(np.array([0.5, -2.0, 9.0, 1.0])), np.tanh([0.5, -2.0, 9.0]))
