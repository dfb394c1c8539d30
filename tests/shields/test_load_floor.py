"""The shield's load floor: a fraction of each wheel's static load, and of the mean for the wheels lighter than it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from kiwi_model import mechanics
from kiwi_model.config import ConfigError
from kiwi_model.generate import random_robots
from kiwi_model.spec import load_robot
from shields import make_shield, shield_margins
from shields.constraints import LIGHT_WHEEL_CAP, LOAD_FLOOR, Margins, _table


def _floor(spec, margins) -> np.ndarray:
    """The planned floor N_min of each wheel: the tip rows' constant term is N_min − N_static."""
    n = spec.n_wheels
    return _table(spec, margins).g0_const[:n] + mechanics.linear_maps(spec).load_const


@pytest.mark.parametrize("name", ["kiwi", "kiwi_tall", "omni4"])
def test_equal_loads_get_the_same_floor_either_way(name):
    """The presets' wheels carry equal loads: "mean" and "static" give the same rows, bit for bit."""
    spec = load_robot(name)
    m = shield_margins(spec)
    assert m.load_floor == "mean"
    a, b = _table(spec, m), _table(spec, dataclasses.replace(m, load_floor="static"))
    for field in dataclasses.fields(a):
        assert np.array_equal(getattr(a, field.name), getattr(b, field.name)), field.name


def test_a_light_wheel_gets_the_means_floor_and_heavy_ones_their_own():
    spec = random_robots(123, 11)[10]  # wheel 0 carries 22 % of the weight, the mean 33 %
    static = mechanics.linear_maps(spec).load_const
    mean = spec.weight / spec.n_wheels
    floor = _floor(spec, shield_margins(spec))
    light = static < mean
    assert light.tolist() == [True, False, False]
    np.testing.assert_allclose(floor[light], LOAD_FLOOR * mean, rtol=1e-12)
    np.testing.assert_allclose(floor[~light], LOAD_FLOOR * static[~light], rtol=1e-12)
    old = _floor(spec, dataclasses.replace(shield_margins(spec), load_floor="static"))
    np.testing.assert_allclose(old, LOAD_FLOOR * static, rtol=1e-12)
    assert floor[0] > 1.5 * old[0]


def test_a_very_light_wheel_keeps_half_its_load_as_room():
    """Where 30 % of the mean would be most of a wheel's load, its floor is half of it: rest stays feasible."""
    for spec in random_robots(0, 20):
        static = mechanics.linear_maps(spec).load_const
        floor = _floor(spec, shield_margins(spec))
        assert np.all(floor <= np.maximum(LIGHT_WHEEL_CAP, LOAD_FLOOR) * static * (1 + 1e-12)), spec.name
        assert np.all(floor >= LOAD_FLOOR * static * (1 - 1e-12)), spec.name
    spec = random_robots(0, 1)[0]  # rand-0-0: wheel 1 carries 5.4 % on six wheels (the mean 16.7 %)
    static = mechanics.linear_maps(spec).load_const
    k = int(np.argmin(static))
    assert LOAD_FLOOR * spec.weight / spec.n_wheels > LIGHT_WHEEL_CAP * static[k]
    assert _floor(spec, shield_margins(spec))[k] == pytest.approx(LIGHT_WHEEL_CAP * static[k], rel=1e-12)


def test_without_a_floor_the_choice_changes_nothing():
    spec = random_robots(123, 11)[10]
    for floor in ("static", "mean"):
        assert np.all(_floor(spec, Margins(load_floor=floor)) == 0.0)  # k_n = 1: MODEL.md's N >= 0


def test_an_unknown_floor_is_a_one_line_error_naming_the_field():
    with pytest.raises(ConfigError, match=r"load_floor: must be one of static, mean, got 'bogus'"):
        make_shield("reserve", "kiwi", load_floor="bogus")
