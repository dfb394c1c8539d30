"""The substep's wheel modes end consistent: settled by the iteration, or found by the search when it cycles.

The iteration and the search stop on one rule (:meth:`SubstepKernels._contact_move`
and ``_move_motor``; :func:`_holds` asks both); these tests check on the
reference loop that every substep ends where that rule holds, that the search
starts from the last substep's modes, and the
physics that a cycle's last iterate used to hide: kiwi_tall's grip cannot tip
it, a taller robot's can.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from kiwi_env.sim import SimConfig, Simulator
from kiwi_model import load_robot
from kiwi_model.generate import random_robots

ROBOTS = [load_robot(name) for name in ("kiwi", "kiwi_tall", "omni4")] + [random_robots(11, 8)[k] for k in (1, 5, 6)]
#: Open space: nothing to hit, so every tipover is the grip's.
OPEN = SimConfig(arena_size=(60.0, 60.0))


def _drive(sim: Simulator, steps: int, seed: int) -> int:
    """Aggressive random setpoints (a new draw every step, up to 1.5 Ω_max); returns the tipovers."""
    rng = np.random.default_rng(seed)
    top, n = sim.spec.motor.max_speed, sim.spec.n_wheels
    tipped = 0
    sim.reset()
    for _ in range(steps):
        report = sim.step(rng.uniform(-1.5 * top, 1.5 * top, n) * rng.choice([0.3, 1.0]))
        if report.tipped:
            tipped += 1
            sim.reset()
    return tipped


def _holds(sim: Simulator, i: int, code, side, sets, s, bounds, out) -> bool:
    """Wheel ``i`` meets, in the solve ``out`` of (``code``, ``side``), what the iteration stops on: nothing moves."""
    if sim._contact_move(i, code, side, s, bounds, out)[0] != code[i]:
        return False
    return not sim._move_motor(i, list(side), sets, bounds, out)


def _state(sim: Simulator) -> list[list]:
    return [list(x) for x in (sim._w, sim._integ, sim._sat_side, sim._was_sliding, sim._codes)]


def _restore(sim: Simulator, state: list[list]) -> None:
    for dst, src in zip((sim._w, sim._integ, sim._sat_side, sim._was_sliding, sim._codes), state, strict=True):
        dst[:] = src


@pytest.mark.parametrize("spec", ROBOTS, ids=lambda s: f"{s.n_wheels}w-h{s.cog_height:.2f}")
def test_every_resolution_ends_on_a_consistent_mode_set(spec, monkeypatch):
    """After each resolution, its end modes solved from its start state meet every wheel's conditions.

    Settled ones by the iteration's own stop rule, cycling ones by the search's;
    and the iteration started from a set the search found stops there at once.
    A condition written differently in the two places fails one of the two.
    """
    monkeypatch.setenv("KIWI_KERNELS", "reference")
    sim = Simulator(spec, OPEN)
    resolve, counts = sim._resolve, {"resolutions": 0, "searched": 0}
    search = sim._search_modes

    def counted_search(sets, s, gx, gy, bounds, out):
        """The search, and the iteration started from what it found: that must settle there at once."""
        counts["searched"] += 1
        found = search(sets, s, gx, gy, bounds, out)
        assert found is not None
        start = _state(sim)
        sim._codes[:], sim._sat_side[:] = found
        sim._search_modes = None  # the iteration must not need a search now
        resolve(sets, s, gx, gy, [False] * sim._n, [False] * sim._n)
        assert [list(sim._codes), list(sim._sat_side)] == [list(x) for x in found]
        sim._search_modes = counted_search
        _restore(sim, start)
        return found

    def checked(sets, s, gx, gy, sliding, saturated):
        start = _state(sim)
        out = resolve(sets, s, gx, gy, sliding, saturated)
        end = _state(sim)
        code, side = list(sim._codes), list(sim._sat_side)
        _restore(sim, start)
        n = sim._n
        bounds = sim._mode_bounds()
        solved = ([0.0] * n, [0.0] * n, [0.0] * n, [0.0] * n, [0.0] * n)
        sim._mode_solve(code, side, sets, s, gx, gy, bounds, solved)
        held = [_holds(sim, i, code, side, sets, s, bounds, solved) for i in range(n)]
        _restore(sim, end)
        assert all(held), f"resolution {counts['resolutions']}: modes {code}, sides {side}, wheels held {held}"
        assert solved[0] == out[0] and solved[1] == out[1]  # the substep took this solve's impulses and loads
        counts["resolutions"] += 1
        return out

    sim._resolve, sim._search_modes = checked, counted_search  # type: ignore[method-assign]
    _drive(sim, 300, 2)
    assert counts["resolutions"] > 500
    if spec.name == "kiwi_tall":
        assert counts["searched"] > 20  # the cycling substeps are in the check too


def test_the_search_starts_from_the_last_substeps_modes(monkeypatch):
    """Where the last substep's modes are consistent, the search takes them (nearest first)."""
    monkeypatch.setenv("KIWI_KERNELS", "reference")
    sim = Simulator(load_robot("kiwi_tall"), OPEN)
    resolve, checked = sim._resolve, []

    def probe(sets, s, gx, gy, sliding, saturated):
        start = _state(sim)
        out = resolve(sets, s, gx, gy, sliding, saturated)
        if list(sim._codes) == start[4] and list(sim._sat_side) == start[2]:  # ended where it started
            end = _state(sim)
            _restore(sim, start)
            n = sim._n
            found = sim._search_modes(sets, s, gx, gy, sim._mode_bounds(), tuple([0.0] * n for _ in range(5)))
            _restore(sim, end)
            checked.append(found == (start[4], start[2]))
        return out

    sim._resolve = probe  # type: ignore[method-assign]
    _drive(sim, 200, 5)
    assert len(checked) > 100 and all(checked)


def test_kiwi_tall_cannot_tip_on_its_grip_a_taller_robot_can():
    """kiwi_tall: μ_s cos 30° g = 0.520 g of traction toward a wheel, 0.521 g to tip; at 0.4 m CoG, 0.31 g.

    Driven hard in open space (no wall to push), kiwi_tall never tips; with its
    CoG raised to 0.4 m it does. Before the search, a cycling iteration's last
    iterate reported kiwi_tall tipped.
    """
    tall = load_robot("kiwi_tall")
    assert _drive(Simulator(tall, OPEN), 1500, 3) == 0
    assert _drive(Simulator(dataclasses.replace(tall, cog_height=0.4), OPEN), 1500, 3) > 10
