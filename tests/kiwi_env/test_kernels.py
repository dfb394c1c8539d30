"""The compiled substep kernels against the Python loops they copy: bit for bit.

Every comparison runs the same scenario twice, once with ``KIWI_KERNELS=numba``
and once with ``KIWI_KERNELS=reference``, and asks for byte-equal reports (or
observations, rewards and infos). Each scenario also checks that it reached
the branches that matter (slip, saturated motors, contacts handed back to the
Python loop mid-period, tipping), so a comparison cannot pass by staying on
the fast path.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

import kiwi_env  # noqa: F401  (registers the envs)
from kiwi_env import substep_state
from kiwi_env.sim import BoxObstacle, CircleObstacle, SimConfig, Simulator
from kiwi_env.substeps import compiled_kernels
from kiwi_model.generate import random_robots
from kiwi_model.spec import RobotSpec, load_robot

pytest.importorskip("numba")

PRESETS = ("kiwi", "kiwi_tall", "omni4")
#: A small walled arena with an obstacle of each kind, so random driving hits things often.
ARENA = SimConfig(arena_size=(3.0, 3.0))
OBSTACLES = (CircleObstacle(0.8, 0.5, 0.3), BoxObstacle(-0.7, -0.6, 0.4, 0.3, 0.5))


def _sim(spec: RobotSpec, kernels: str, monkeypatch: pytest.MonkeyPatch, config: SimConfig = ARENA) -> Simulator:
    monkeypatch.setenv("KIWI_KERNELS", kernels)
    sim = Simulator(spec, config, obstacles=OBSTACLES)
    assert (sim._kernels is not None) == (kernels == "numba")
    return sim


def _drive(sim: Simulator, steps: int, seed: int, faults: bool = False) -> tuple[list, dict[str, int]]:
    """Aggressive random setpoints (up to 1.5 Ω_max, a new draw every step) with resets; returns reports and counts."""
    rng = np.random.default_rng(seed)
    lim = sim.spec.motor.max_speed
    n = sim.spec.n_wheels
    counts = {"slid": 0, "saturated": 0, "collided": 0, "tipped": 0, "resumed": 0}
    loop_name = "_simulate3" if sim._unrolled else "_simulate"
    loop = getattr(sim, loop_name)

    def counted(target, start=0, carry=None):
        counts["resumed"] += start > 0
        return loop(target, start, carry)

    setattr(sim, loop_name, counted)

    def start() -> None:
        sim.reset(pose=(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3)), twist=rng.uniform(-0.5, 0.5, 3))
        if faults and rng.random() < 0.5:
            sim.set_motor_scale(int(rng.integers(n)), float(rng.uniform(0.2, 1.0)))

    reports = []
    start()
    for k in range(steps):
        scale = rng.choice([0.2, 0.6, 1.0, 1.5])
        rep = sim.step(rng.uniform(-scale * lim, scale * lim, n))
        reports.append(rep)
        counts["slid"] += bool(rep.sliding.any())
        counts["saturated"] += bool(rep.saturated.any())
        counts["collided"] += rep.collided
        counts["tipped"] += rep.tipped
        if faults and k % 97 == 50:
            spec = sim.spec
            sim.set_payload(mass=spec.mass * 1.5, cog_height=spec.cog_height * 1.2)
        if rep.tipped or (rep.collided and rng.random() < 0.3):
            start()
    return reports, counts


def _assert_same_reports(a: list, b: list) -> None:
    assert len(a) == len(b)
    for k, (ra, rb) in enumerate(zip(a, b, strict=True)):
        for f in dataclasses.fields(ra):
            x, y = getattr(ra, f.name), getattr(rb, f.name)
            if isinstance(x, np.ndarray):
                assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), f"step {k}: {f.name} {x} != {y}"
            else:
                assert x == y, f"step {k}: {f.name} {x!r} != {y!r}"


def _compare(spec: RobotSpec, steps: int, seed: int, monkeypatch, config: SimConfig = ARENA, **kw) -> dict[str, int]:
    compiled, counts = _drive(_sim(spec, "numba", monkeypatch, config), steps, seed, **kw)
    reference, ref_counts = _drive(_sim(spec, "reference", monkeypatch, config), steps, seed, **kw)
    _assert_same_reports(compiled, reference)
    return ref_counts | {"resumed": counts["resumed"]}


# ------------------------------------------------------------------ the simulator, bit for bit
@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("model_matching", [False, True])
def test_presets_bit_identical(name, model_matching, monkeypatch):
    """Presets under aggressive random setpoints: slip, saturation, walls, obstacles, tipping, faults."""
    config = dataclasses.replace(ARENA, model_matching=model_matching, bumper_stop=not model_matching)
    counts = _compare(load_robot(name), 1500, 7, monkeypatch, config, faults=True)
    assert counts["slid"] > 100 and counts["saturated"] > 100
    assert counts["collided"] > 0 and counts["resumed"] > 0  # contacts handed the period back to Python
    assert counts["tipped"] > 0 or name != "kiwi_tall"


@pytest.mark.parametrize("k", range(8))
def test_generated_robots_bit_identical(k, monkeypatch):
    """Random robots (3 to 6 wheels, any geometry, motors weaker or stronger than the grip)."""
    spec = random_robots(11, 8)[k]
    counts = _compare(spec, 600, k, monkeypatch)
    assert counts["slid"] + counts["saturated"] > 50


def test_generic_order_for_three_wheels_bit_identical(monkeypatch):
    """A three-wheel robot through the generic loop (``_unrolled`` off) still matches its Python twin."""
    spec = load_robot("kiwi_tall")
    runs = []
    for kernels in ("numba", "reference"):
        sim = _sim(spec, kernels, monkeypatch)
        sim._unrolled = False
        runs.append(_drive(sim, 600, 3)[0])
    _assert_same_reports(*runs)


@pytest.mark.parametrize(
    "config",
    [
        SimConfig(arena_size=(3.0, 3.0), sim_dt=0.001),  # 20 substeps
        SimConfig(arena_size=(3.0, 3.0), speed_ki=0.0, roller_damping=5.0),
        SimConfig(arena_size=(3.0, 3.0), control_dt=0.05, sim_dt=0.005, speed_kp=20.0),
    ],
    ids=["20-substeps", "p-only-drives", "slow-control"],
)
def test_other_settings_bit_identical(config, monkeypatch):
    counts = _compare(load_robot("kiwi"), 500, 5, monkeypatch, config)
    assert counts["slid"] > 0


def test_grip_patches_take_the_python_loop_and_agree(monkeypatch):
    """A patch is found from the pose, which the kernel does not have: the Python loop runs, same results."""
    runs = []
    for kernels in ("numba", "reference"):
        sim = _sim(load_robot("kiwi"), kernels, monkeypatch)
        sim.set_grip_patches([(0.0, 0.0, 0.8, 0.3)])
        runs.append(_drive(sim, 300, 2)[0])
    _assert_same_reports(*runs)


def test_solve_table_grows(monkeypatch):
    """More wheel-mode combinations than the table first holds: it grows, results stay identical."""
    monkeypatch.setattr(substep_state, "_SOLVES", {})  # no solves from other simulators of this robot
    spec = next(s for s in random_robots(11, 8) if s.n_wheels == 6)
    sim = _sim(spec, "numba", monkeypatch)
    first = len(sim._k_keys)
    compiled, _ = _drive(sim, 600, 1)
    reference, _ = _drive(_sim(spec, "reference", monkeypatch), 600, 1)
    _assert_same_reports(compiled, reference)
    used = int((sim._k_keys >= 0).sum())
    assert used > first and len(sim._k_keys) > first
    assert len(sim._solves) >= used  # every kernel solve came from the Python solver's cache


def test_a_new_simulator_starts_with_the_solves_of_the_last(monkeypatch):
    """Simulators of one robot share their mode solves: the second's table holds the first's (and those the
    Python loop solved), the same floats."""
    monkeypatch.setattr(substep_state, "_SOLVES", {})
    spec = load_robot("kiwi_tall")
    first = _sim(spec, "numba", monkeypatch)
    reports, _ = _drive(first, 300, 6)
    second = _sim(spec, "numba", monkeypatch)
    assert second._solves is first._solves
    learnt = set(first._k_keys[first._k_keys >= 0].tolist())
    assert len(learnt) > 20 and learnt <= set(second._k_keys[second._k_keys >= 0].tolist())
    again, _ = _drive(second, 300, 6)
    _assert_same_reports(again, reports)


def _counted_searches(sim: Simulator) -> list[bool]:
    """Wrap ``sim._search_modes``; the list gets, per search, whether it found a consistent set."""
    search, found = sim._search_modes, []

    def counted(*args):
        out = search(*args)
        found.append(out is not None)
        return out

    sim._search_modes = counted  # type: ignore[method-assign]
    return found


@pytest.mark.parametrize("k", [None, 1, 5, 6])
def test_unsettled_mode_iterations_agree(k, monkeypatch):
    """Mode iterations that never settle (they cycle): the kernel's search gives the Python search's floats.

    kiwi_tall (and three generated robots, 4 to 6 wheels) under setpoints beyond
    their motors slide and saturate; some substeps' iterations cycle. The
    reference searches them (counted: each finds a consistent mode set), the
    compiled kernel runs its twin of the search, and every report is the same.
    """
    spec = load_robot("kiwi_tall") if k is None else random_robots(11, 8)[k]
    reference, compiled = _sim(spec, "reference", monkeypatch), _sim(spec, "numba", monkeypatch)
    found = _counted_searches(reference)
    expected, _ = _drive(reference, 600, 4)
    got, _ = _drive(compiled, 600, 4)
    _assert_same_reports(got, expected)
    assert len(found) > 5 and all(found)


def test_singular_mode_solves_are_skipped_alike(monkeypatch):
    """A mode combination whose impulse system is singular: both searches skip it, the same floats follow.

    Such systems are exactly singular only for special parameters; here every
    combination with two wheels lifted is made singular (its solver raises, as
    ``np.linalg.inv`` does), and the cycling substeps' searches meet them.
    """
    spec = load_robot("kiwi_tall")
    runs = []
    for kernels in ("reference", "numba"):
        sim = _sim(spec, kernels, monkeypatch)
        sim._solves = {}  # not the shared cache: the made-up singular rows must not leak
        solver, met = sim._solver, []

        def singular(key, solver=solver, met=met):
            if list(key[0]).count(4) >= 2:
                met.append(key)
                raise np.linalg.LinAlgError("singular matrix")
            return solver(key)

        sim._solver = singular  # type: ignore[method-assign]
        sim._setup_kernels()  # the compiled table again, without the shared cache's entries
        runs.append((_drive(sim, 300, 4)[0], met))
    (expected, ref_met), (got, met) = runs
    _assert_same_reports(got, expected)
    assert ref_met and met  # both met singular systems (the reference each time, the kernel's table once each)


class _CountedKernels:
    """The compiled kernels with ``period`` counted: how many runs returned a missing solve's key."""

    def __init__(self, kernels, asked: list[bool]) -> None:
        self._kernels, self.asked = kernels, asked

    def __getattr__(self, name: str):
        return getattr(self._kernels, name)

    def period(self, *args):
        key = self._kernels.period(*args)
        self.asked.append(key >= 0)
        return key


@pytest.mark.parametrize("k", [5, 6])
def test_a_search_asks_for_every_solve_it_passes_over_in_one_run(k, monkeypatch):
    """Searches on a fresh table meet many mode solves it lacks: one kernel run asks for all it meets.

    Asked one at a time, each missing solve cost a run of the period from its
    start (one step took 0.66 s on a generated 6-wheel robot without a shield).
    The searches still take the first set in order that holds: the reports are
    the reference's, bit for bit.
    """
    spec = random_robots(11, 8)[k]  # 6 and 5 wheels
    runs, found, asked = [], [], []
    for kernels in ("reference", "numba"):
        sim = _sim(spec, kernels, monkeypatch)
        sim._solves = {}  # a fresh table, not the shared cache's
        if kernels == "reference":
            found = _counted_searches(sim)
        else:
            sim._setup_kernels()
            sim._kernels = _CountedKernels(sim._kernels, asked)
        runs.append(_drive(sim, 600, 4)[0])
    expected, got = runs
    _assert_same_reports(got, expected)
    added = int((sim._k_keys >= 0).sum()) - 1  # the all-rolling solve was there from the start
    assert len(found) > 5 and all(found)
    # Asked one at a time, every solve added would be one more run; the searches' come several a run.
    assert sum(asked) < 0.95 * added, (sum(asked), added)


# ------------------------------------------------------------------ the envs, bit for bit
@pytest.mark.parametrize(
    ("env_id", "shield"),
    [("KiwiDrive-v0", "reserve"), ("KiwiDrive-v0", "none"), ("KiwiDriveObstacles-v0", "reserve")],
)
def test_env_rollouts_bit_identical(env_id, shield, exact_rollout):
    """Observations, rewards, terminations and infos of a random-action rollout, both paths."""
    assert exact_rollout(env_id, shield, 4, 2000, "numba") == exact_rollout(env_id, shield, 4, 2000, "reference")


# ------------------------------------------------------------------ choosing the kernels
def test_reference_is_selected_by_the_environment_variable(monkeypatch):
    monkeypatch.setenv("KIWI_KERNELS", "reference")
    assert compiled_kernels() is None
    monkeypatch.setenv("KIWI_KERNELS", "numba")
    assert compiled_kernels() is not None
    monkeypatch.delenv("KIWI_KERNELS")
    assert compiled_kernels() is not None  # numba is installed here


def test_unknown_choice_lists_the_valid_ones(monkeypatch):
    monkeypatch.setenv("KIWI_KERNELS", "fortran")
    with pytest.raises(ValueError, match="auto, numba, reference"):
        Simulator(load_robot("kiwi"))


def test_without_numba_the_reference_runs_with_one_warning():
    """numba made unimportable in a fresh interpreter: two simulators, one warning, the Python loops."""
    code = (
        "import sys, warnings\n"
        "sys.modules['numba'] = None\n"
        "warnings.simplefilter('always')\n"
        "from kiwi_env.sim import Simulator\n"
        "from kiwi_model.spec import load_robot\n"
        "with warnings.catch_warnings(record=True) as seen:\n"
        "    warnings.simplefilter('always')\n"
        "    sims = [Simulator(load_robot('kiwi')) for _ in range(2)]\n"
        "    sims[0].step([1.0, 2.0, 3.0])\n"
        "print(sum('numba' in str(w.message) for w in seen), [s._kernels is None for s in sims])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=_env())
    assert out.stdout.split("\n")[0] == "1 [True, True]"


def _env() -> dict[str, str]:
    import os

    env = dict(os.environ)
    env.pop("KIWI_KERNELS", None)
    return env


# ------------------------------------------------------------------ the mode-solve table's hash
def test_the_hash_finds_every_key_of_a_growing_table_and_no_other():
    """``index_insert`` and ``_slot`` against a scan of the keys, through many resizes and clashing keys."""
    from kiwi_env import substeps_numba as kern

    rng = np.random.default_rng(3)
    keys = np.full(4096, -1, dtype=np.int64)
    index = np.full(16, -1, dtype=np.int64)
    # Keys that share their low bits clash in a small hash: the probes must walk past them.
    drawn = np.unique(np.concatenate([rng.integers(0, 5**6, 900), np.arange(0, 1024 * 64, 1024)]))
    rng.shuffle(drawn)
    assert len(drawn) > 900
    for slot, key in enumerate(drawn.tolist()):
        keys[slot] = key
        index = kern.index_insert(keys, index, slot)
        assert np.count_nonzero(index >= 0) == slot + 1 and 2 * (slot + 1) <= index.shape[0]
    for slot, key in enumerate(drawn.tolist()):
        assert kern._slot(keys, index, key) == slot
        assert kern._slot.py_func(keys, index, key) == slot
    for key in rng.integers(5**6, 5**7, 200).tolist():  # never put in
        assert kern._slot(keys, index, key) == -1
    # A table whose keys are all there before they are put in, one by one: each found once it is in.
    index = np.full(16, -1, dtype=np.int64)
    for slot, key in enumerate(drawn.tolist()):
        index = kern.index_insert(keys, index, slot)
        assert kern._slot(keys, index, key) == slot and np.count_nonzero(index >= 0) == slot + 1
        if slot + 1 < len(drawn):
            assert kern._slot(keys, index, int(drawn[slot + 1])) == -1
