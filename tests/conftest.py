"""Shared fixtures: robots, and a headless display for pygame."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")

from kiwi_model import load_robot


@pytest.fixture(autouse=True, scope="session")
def _private_reference_cache(tmp_path_factory):
    """New reference times go to a folder of the test run's own, not the user's cache."""
    os.environ["KIWI_CACHE_DIR"] = str(tmp_path_factory.mktemp("kiwi-cache"))


@pytest.fixture(scope="session")
def kiwi():
    return load_robot("kiwi")


@pytest.fixture(scope="session")
def kiwi_tall():
    return load_robot("kiwi_tall")


@pytest.fixture(scope="session")
def omni4():
    return load_robot("omni4")
