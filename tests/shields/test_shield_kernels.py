"""The compiled shield kernels against the readable references, bit for bit.

Every float of the result (twist, wheel setpoints, λ, σ, correction) must
have the same bits as the reference's (NaN: NaN on both sides), every flag
and code the same value, and a single robot's report the same Python types.
The inputs are drawn to reach every branch: feasible states and commands of
every size, states that violate a limit at rest (the recovery), states past
the wheel-speed limit (the pull back in), measured wheel speeds, NaN, inf and
huge inputs; on the presets and on generated robots. The branches are
counted, so a draw that stopped reaching one fails instead of passing quietly.
"""

from __future__ import annotations

import hashlib
import math
import struct
import subprocess
import sys
from functools import partial

import numpy as np
import pytest

from kiwi_model import load_robot
from kiwi_model.generate import random_robots
from shields import (
    ConstantLimitShield,
    LimitBox,
    Margins,
    NoShield,
    ReserveShield,
    acceleration_reserve,
    datasheet_box,
    numba_dispatch,
    safe_box,
    velocity_reserve,
)
from shields.constraints import _OUTSIDE, constraint_values
from shields.reserve import reserve_functions
from shields.stopping import _braking_profile_numpy, braking_profile

pytest.importorskip("numba")
# The references warn on the NaN, inf and huge inputs drawn here; the kernels compute the same floats silently.
pytestmark = pytest.mark.filterwarnings(
    "ignore:invalid value encountered:RuntimeWarning", "ignore:overflow encountered:RuntimeWarning"
)

from shields import constant_numba, reserve_numba, sigma_numba, stopping_numba  # noqa: E402  (needs numba)

REPORT = ("lam", "sigma", "intervened", "correction", "binding", "binding_wheel", "state_infeasible")
SPECS = [load_robot(name) for name in ("kiwi", "kiwi_tall", "omni4")] + random_robots(17, 9)
IDS = ["kiwi", "kiwi_tall", "omni4"] + [f"generated-{k}" for k in range(9)]


def _bits(x: object) -> object:
    """A float's bits (every NaN alike), or the value itself."""
    if isinstance(x, float):
        return "nan" if math.isnan(x) else struct.pack("<d", x)
    return x


def assert_same_array(a: np.ndarray, b: np.ndarray, what: str) -> None:
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype, (what, a.shape, b.shape, a.dtype, b.dtype)
    if a.dtype.kind == "f":
        nan = np.isnan(a)
        assert np.array_equal(nan, np.isnan(b)), what
        assert np.array_equal(a[~nan].view(np.int64), b[~nan].view(np.int64)), what
    else:
        assert np.array_equal(a, b), what


def assert_same_result(got, ref, one_robot: bool) -> None:
    assert_same_array(got.twist, ref.twist, "twist")
    assert_same_array(got.wheel_setpoints, ref.wheel_setpoints, "wheel_setpoints")
    for field in REPORT:
        g, r = getattr(got.report, field), getattr(ref.report, field)
        if one_robot:
            assert type(g) is type(r), (field, type(g), type(r))
            assert _bits(g) == _bits(r), (field, g, r)
        else:
            assert_same_array(g, r, field)


def draw_cases(spec, rng: np.random.Generator, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(twists, measured wheel speeds, commands): a mix that reaches every branch of the shield step."""
    q = rng.normal(size=(count, 3)) * rng.choice([0.05, 0.3, 1.0], (count, 1))
    q *= np.minimum(1.0, np.asarray(velocity_reserve(spec, q)))[:, None] * rng.uniform(0.1, 1.0, (count, 1))
    kind = rng.integers(0, 10, count)
    # Past the wheel-speed limit by a little (an odometry reading: the pull back in) or far (spinning
    # past the motors' torque line: infeasible at rest, the recovery).
    lam = np.asarray(velocity_reserve(spec, q))[:, None]
    q = np.where((kind == 1)[:, None], q * lam * rng.uniform(1.001, 1.5, (count, 1)), q)
    q = np.where((kind == 2)[:, None], q * lam * rng.uniform(1.5, 4.0, (count, 1)), q)
    qc = rng.normal(size=(count, 3)) * rng.choice([0.01, 0.1, 0.5, 1.5, 5.0], (count, 1))
    qc = np.where((kind == 3)[:, None], q + 1e-4 * rng.normal(size=(count, 3)), qc)  # a command it can follow
    w = np.asarray(spec.jacobian @ q.T).T / spec.wheel_radius + rng.normal(size=(count, spec.n_wheels)) * 0.2
    w[kind == 4] *= 3.0  # encoders past the no-load speed
    bad = rng.integers(0, 40, count)
    for col, value in ((0, np.nan), (1, np.inf), (2, -np.inf), (0, 1e300), (1, 1e150)):
        q[bad == col, col % 3] = value
        qc[bad == col + 5, (col + 1) % 3] = value
        w[bad == col + 10, col % spec.n_wheels] = value
    return q, w, qc


def _shields(spec):
    return [
        ReserveShield(spec),
        ReserveShield(spec, Margins()),
        ReserveShield(spec, end_hold=False),
        ReserveShield(spec, recovery="brake"),
    ]


def _compiled(shield):
    packed = sigma_numba.pack(shield.spec, shield.margins)
    args = (packed, shield.end_hold, shield.recovery == "brake")
    return (lambda *a: reserve_numba.reserve_one(*args, *a)), (lambda *a: reserve_numba.reserve_batch(*args, *a))


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_batch_kernel_is_the_numpy_step(spec):
    rng = np.random.default_rng(5)
    for shield in _shields(spec):
        _, batch = _compiled(shield)
        for dt in (0.02, 0.005):
            q, w, qc = draw_cases(spec, rng, 600)
            for wheels in (None, w):
                assert_same_result(batch(q, wheels, qc, dt), shield._filter_batch(q, wheels, qc, dt), False)


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_one_robot_kernel_is_the_plain_float_step(spec):
    rng = np.random.default_rng(6)
    for shield in _shields(spec):
        one, _ = _compiled(shield)
        q, w, qc = draw_cases(spec, rng, 150)
        for k in range(len(q)):
            for wheels in (None, w[k]):
                assert_same_result(
                    one(q[k], wheels, qc[k], 0.02), shield._scalar.filter(q[k], wheels, qc[k], 0.02), True
                )


def _end_of_period(shield, q, w, qc, dt=0.02):
    """The numpy step's pieces before the bisection: (usable, at rest, q, q_t, scale, ξ, the row bound at the end)."""
    spec = shield.spec
    known = np.isfinite(q).all(-1) & np.isfinite(w).all(-1)
    usable = known & (np.abs(q).max(-1) < 1e100) & (np.abs(w).max(-1) < 1e100) & np.isfinite(qc).all(-1)
    q_ok, w_ok = np.where(usable[:, None], q, 0.0), np.where(usable[:, None], w, 0.0)
    qc_ok = np.where(usable[:, None], qc, 0.0)
    g0, _ = constraint_values(spec, q_ok, np.zeros(3), shield.margins, w_ok)
    at_rest = (g0 > 0).any(-1)
    q_t = qc_ok * np.minimum(1.0, np.asarray(velocity_reserve(spec, qc_ok)))[:, None]
    xi = (q_t - q_ok) / dt
    scale = np.minimum(1.0, np.asarray(acceleration_reserve(spec, q_ok, xi, shield.margins, w_ok)))
    _, end_row = shield._end_scale(q_ok, q_t, scale, xi, at_rest)
    return usable, at_rest, q_ok, q_t, scale, xi, end_row


def test_the_draws_reach_every_branch(kiwi_tall):
    """Recovery, pull back in, end-of-period bisection, unchanged commands and each kind of bad input."""
    shield = ReserveShield(kiwi_tall)
    q, w, qc = draw_cases(kiwi_tall, np.random.default_rng(5), 600)
    known = np.isfinite(q).all(-1) & np.isfinite(w).all(-1)
    usable, at_rest, q_ok, _, _, _, end_row = _end_of_period(shield, q, w, qc)
    res = shield._filter_batch(q, w, qc, 0.02)
    counts = {
        "recovery": usable & at_rest,
        "pull back in": usable & ~at_rest & (np.asarray(velocity_reserve(kiwi_tall, q_ok)) < _OUTSIDE),
        "bisection": usable & (end_row >= 0),
        "passed unchanged": ~res.report.intervened,
        "unknown state": ~known,
        "unusable command": ~np.isfinite(qc).all(-1),
        "huge input": known & ~usable & np.isfinite(qc).all(-1),
    }
    counts = {k: int(v.sum()) for k, v in counts.items()}
    assert min(counts.values()) >= 5, counts


def test_the_draws_reach_every_kind_of_bisection():
    """The batch kernel bisects one live row on its own (a slip or tipover row, either torque bound) or several."""
    counts = dict.fromkeys(("one force row", "one upper torque row", "one lower torque row", "several rows"), 0)
    for spec in SPECS:
        shield = ReserveShield(spec)
        n = spec.n_wheels
        usable, _, q, q_t, scale, xi, end_row = _end_of_period(shield, *draw_cases(spec, np.random.default_rng(5), 600))
        for i in np.flatnonzero(usable & (end_row >= 0)):
            live = shield._scalar._live_rows(*q[i], *q_t[i], scale[i], *xi[i])
            k = live[0] if len(live) == 1 else -1
            kind = "several rows" if k < 0 else ("one force row" if k < 3 * n else "one upper torque row")
            counts["one lower torque row" if k >= 4 * n else kind] += 1
    assert min(counts.values()) >= 5, counts


def _boxes(spec):
    """The raw base and the constant boxes, each with its compiled (one robot, batch) steps."""
    packed = sigma_numba.pack(spec)
    odd = LimitBox((0.3, 0.2, 1.0), (0.5, 1.5, 2.0), (2.5, 0.7, 6.0))
    out = [(NoShield(spec), partial(constant_numba.none_one, packed), partial(constant_numba.none_batch, packed))]
    for box in (safe_box(spec), datasheet_box(spec), odd):
        for scale in (False, True):
            arr = constant_numba.box_params(box.max_velocity, box.max_accel, box.max_decel, scale)
            out.append(
                (
                    ConstantLimitShield(spec, box, scale),
                    partial(constant_numba.box_one, packed, arr),
                    partial(constant_numba.box_batch, packed, arr),
                )
            )
    return out


@pytest.mark.parametrize("spec", SPECS[:6], ids=IDS[:6])
def test_none_and_box_kernels_are_the_numpy_steps(spec):
    rng = np.random.default_rng(9)
    for shield, one, batch in _boxes(spec):
        q, w, qc = draw_cases(spec, rng, 300)
        for wheels in (None, w):
            assert_same_result(batch(q, wheels, qc, 0.02), shield._filter_numpy(q, wheels, qc, 0.02), False)
        for k in range(0, len(q), 3):
            wk = w[k] if k % 2 else None
            assert_same_result(one(q[k], wk, qc[k], 0.02), shield._filter_numpy(q[k], wk, qc[k], 0.02), True)


def test_the_box_draws_reach_every_branch(kiwi_tall):
    """Wheel clip, box binding, untouched commands, for both box modes."""
    q, w, qc = draw_cases(kiwi_tall, np.random.default_rng(9), 300)
    for shield, _, _ in _boxes(kiwi_tall)[1:3]:
        b = shield._filter_numpy(q, w, qc, 0.02).report.binding
        assert min((b == 0).sum(), (b == 1).sum(), (b == 5).sum()) >= 5, np.bincount(b)


@pytest.mark.parametrize("spec", SPECS[:4], ids=IDS[:4])
def test_sigma_kernels_are_acceleration_reserve(spec):
    rng = np.random.default_rng(7)
    q, w, qc = draw_cases(spec, rng, 400)
    xi = (qc - q) / 0.02
    for margins in (None, Margins(k_mu=0.8, k_n=0.7, k_tau=0.95, roller_damping=0.5)):
        packed = sigma_numba.pack(spec, margins)
        for wheels in (None, w):
            ref = np.asarray(acceleration_reserve(spec, q, xi, margins, wheels))
            assert_same_array(sigma_numba.sigma_many(packed, q, xi, wheels), ref, "sigma")
        for k in range(0, len(q), 7):
            ref = acceleration_reserve(spec, q[k], xi[k], margins)
            assert _bits(sigma_numba.sigma_one(packed, q[k], xi[k])) == _bits(ref)


@pytest.mark.parametrize("spec", SPECS[:4], ids=IDS[:4])
def test_reserve_functions_give_the_references_floats(spec, monkeypatch):
    """The one-robot λ and σ the planners call every step: compiled and reference, the same floats."""
    q, _, qc = draw_cases(spec, np.random.default_rng(10), 200)
    margins = Margins(k_mu=0.8, k_n=0.7, k_tau=0.95, roller_damping=0.5)
    monkeypatch.setenv("KIWI_KERNELS", "numba")
    lam_c, sigma_c = reserve_functions(spec, margins)
    monkeypatch.setenv("KIWI_KERNELS", "reference")
    lam_r, sigma_r = reserve_functions(spec, margins)
    assert isinstance(lam_c, partial) and not isinstance(lam_r, partial)
    for k in range(len(q)):
        assert _bits(lam_c(qc[k])) == _bits(lam_r(qc[k])) == _bits(velocity_reserve(spec, qc[k]))
        xi = (qc[k] - q[k]) / 0.02
        assert (
            _bits(sigma_c(q[k], xi)) == _bits(sigma_r(q[k], xi)) == _bits(acceleration_reserve(spec, q[k], xi, margins))
        )


@pytest.mark.parametrize("spec", SPECS[:6], ids=IDS[:6])
def test_braking_profile_kernel_is_the_numpy_profile(spec, monkeypatch):
    q, _, _ = draw_cases(spec, np.random.default_rng(11), 200)
    q[:3] = 0.0  # at rest: σ = inf, nothing to brake
    for margins in (None, Margins(k_mu=0.8, k_n=0.7, k_tau=0.95, roller_damping=0.5)):
        for keep_spin in (False, True):
            ref = _braking_profile_numpy(spec, q, margins, keep_spin)
            monkeypatch.setenv("KIWI_KERNELS", "numba")
            got = braking_profile(spec, q, margins, keep_spin)
            for field in ("u", "distance", "time", "speed"):
                assert_same_array(getattr(got, field), getattr(ref, field), field)
            one = braking_profile(spec, q[5], margins, keep_spin)
            assert_same_array(one.distance, _braking_profile_numpy(spec, q[5], margins, keep_spin).distance, "one")
            assert type(one.speed) is type(ref.speed[5])
    assert np.isinf(ref.distance).any() and (ref.distance[:, -1] == 0).any()  # a state that cannot brake, and rest


def test_leading_axes_and_shape_errors(kiwi_tall):
    shield = ReserveShield(kiwi_tall)
    one, batch = _compiled(shield)
    q, w, qc = draw_cases(kiwi_tall, np.random.default_rng(8), 24)
    got = batch(q.reshape(4, 6, 3), w.reshape(4, 6, -1), qc.reshape(4, 6, 3), 0.02)
    assert_same_result(
        got, shield._filter_batch(q.reshape(4, 6, 3), w.reshape(4, 6, -1), qc.reshape(4, 6, 3), 0.02), False
    )
    with pytest.raises(ValueError, match=r"shape \(3,\) or \(N, 3\)"):
        one(np.zeros(2), None, np.zeros(3), 0.02)
    with pytest.raises(ValueError, match="wheel_speeds must have shape"):
        one(np.zeros(3), np.zeros(4), np.zeros(3), 0.02)
    with pytest.raises(ValueError, match=r"shape \(3,\) or \(N, 3\)"):
        batch(np.zeros((2, 3)), None, np.zeros((3, 3)), 0.02)
    with pytest.raises(ValueError, match="wheel_speeds must have shape"):
        batch(np.zeros((2, 3)), np.zeros((2, 4)), np.zeros((2, 3)), 0.02)


def test_kernel_modules_record_the_helpers_they_compile_in():
    """numba's cache checks only a kernel's own file: a change to the shared helpers must show in the others."""
    for module in (reserve_numba, constant_numba, stopping_numba):
        assert sigma_numba.helpers_sha256() == module.SIGMA_NUMBA_SHA256, module.__name__
    with pytest.raises(RuntimeError, match=r"set SIGMA_NUMBA_SHA256 = '[0-9a-f]{64}' in shields/x_numba.py"):
        sigma_numba.check_helpers("0" * 64, "shields/x_numba.py")


_PROFILE = """
import numpy as np
from kiwi_model import load_robot
from shields import sigma_numba, stopping_numba
dist, _ = stopping_numba.braking_arrays(sigma_numba.pack(load_robot("kiwi_tall")), np.array([1.5, 0.5, 2.0]), False, 8)
print(dist.tolist())
"""


@pytest.mark.slow
def test_an_edit_of_the_shared_helpers_never_leaves_stale_compiled_code(tmp_path):
    """Edit a helper in a copy of the shields package whose dependent kernel numba has cached: never the old floats.

    numba's cache index checks only the cached function's own file, so
    without the recorded hash the braking profile would load its machine
    code, stale helper inlined, and return the floats from before the edit.
    """
    import os
    import shutil

    repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    pkg = tmp_path / "shields"
    shutil.copytree(os.path.join(repo, "shields"), pkg, ignore=shutil.ignore_patterns("__pycache__"))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), repo]), "KIWI_KERNELS": "numba"}
    env.pop("NUMBA_CACHE_DIR", None)  # the cache beside the copied files

    def profile() -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-c", _PROFILE], capture_output=True, text=True, env=env, cwd=tmp_path)

    before = profile()
    assert before.returncode == 0, before.stderr
    assert list((pkg / "__pycache__").glob("stopping_numba.*.nbi")), "numba cached nothing"
    helpers = pkg / "sigma_numba.py"
    source = helpers.read_text()
    speeds = "out[i] = (q0 * model[j] + q1 * model[j + 1] + q2 * model[j + 2]) / r\n"
    assert source.count(speeds) == 1
    helpers.write_text(source.replace(speeds, speeds.replace("/ r", "/ (0.5 * r)")))  # _speeds: twice the ω

    stale = profile()
    assert stale.returncode != 0, f"the old compiled code ran: {stale.stdout.strip()} (before: {before.stdout.strip()})"
    assert "set SIGMA_NUMBA_SHA256" in stale.stderr, stale.stderr
    # Doing what the message says renews the dependent module's cache: the edit now shows.
    dependent = pkg / "stopping_numba.py"
    old = stopping_numba.SIGMA_NUMBA_SHA256
    dependent.write_text(dependent.read_text().replace(old, hashlib.sha256(helpers.read_bytes()).hexdigest()))
    mtime = dependent.stat().st_mtime + 10.0  # a new stamp even where the clock's step is coarse
    os.utime(dependent, (mtime, mtime))
    after = profile()
    assert after.returncode == 0, after.stderr
    assert after.stdout != before.stdout


# ---------------------------------------------------------------- which path runs
def test_kiwi_kernels_picks_the_path(kiwi_tall, monkeypatch):
    monkeypatch.setenv("KIWI_KERNELS", "reference")
    shield = ReserveShield(kiwi_tall)
    shield.filter(np.zeros(3), None, np.ones(3), 0.02)
    one, batch = shield.__dict__["_paths"]
    assert one == shield._scalar.filter and batch == shield._filter_batch
    monkeypatch.setenv("KIWI_KERNELS", "numba")
    shield = ReserveShield(kiwi_tall)
    shield.filter(np.zeros(3), None, np.ones(3), 0.02)
    assert shield.__dict__["_paths"][0].func is reserve_numba.reserve_one
    monkeypatch.setenv("KIWI_KERNELS", "fast")
    with pytest.raises(
        ValueError, match="KIWI_KERNELS='fast' is not a kernel choice; choose one of: auto, numba, reference"
    ):
        ReserveShield(kiwi_tall).filter(np.zeros(3), None, np.ones(3), 0.02)


def test_without_numba_the_reference_runs_with_one_warning(monkeypatch):
    monkeypatch.setitem(sys.modules, "numba", None)  # import numba now raises ImportError
    monkeypatch.setattr(numba_dispatch, "_numba", None)
    monkeypatch.delenv("KIWI_KERNELS", raising=False)
    with pytest.warns(RuntimeWarning, match="numba is not importable"):
        assert numba_dispatch.compiled_kernels() is False
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert numba_dispatch.compiled_kernels() is False  # once per process
    monkeypatch.setenv("KIWI_KERNELS", "numba")
    with pytest.raises(ImportError, match=r"KIWI_KERNELS=numba needs numba"):
        numba_dispatch.compiled_kernels()


def test_the_allocation_free_kernels_compile_without_reference_counting(monkeypatch):
    """``uncounted`` adds ``_nrt=False`` where numba knows it, and gives the options as they are where it does not."""
    import numba.core.cpu

    from kiwi_env import flight_numba, rays_numba, substeps_numba

    assert numba_dispatch.uncounted(cache=True, nogil=True) == {"cache": True, "nogil": True, "_nrt": False}
    for kernel in (substeps_numba.period, substeps_numba._contact_move, flight_numba.flight, rays_numba.cast):
        assert kernel.targetoptions["_nrt"] is False, kernel
    assert sigma_numba.HELPER_OPTIONS["_nrt"] is False

    class WithoutIt:  # a numba whose target options no longer have the private flag
        pass

    monkeypatch.setattr(numba.core.cpu, "CPUTargetOptions", WithoutIt)
    assert numba_dispatch.uncounted(cache=True, inline="always") == {"cache": True, "inline": "always"}


def test_import_shields_does_not_import_numba():
    code = "import sys, shields; s = shields.make_shield('reserve', 'kiwi_tall'); print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "False"


def test_box_filters_choose_their_path_from_the_inputs(kiwi_tall):
    """filter sends one robot (arrays or lists) to the one-robot step, anything else to the batch: reference floats."""
    q, w, qc = draw_cases(kiwi_tall, np.random.default_rng(11), 6)
    for shield, _, _ in _boxes(kiwi_tall)[:3]:
        for k in range(len(q)):
            ref = shield._filter_numpy(q[k], w[k], qc[k], 0.02)
            assert_same_result(shield.filter(q[k], w[k], qc[k], 0.02), ref, True)
            assert_same_result(shield.filter(q[k].tolist(), w[k], tuple(qc[k]), 0.02), ref, True)
        assert_same_result(shield.filter(q, w, qc, 0.02), shield._filter_numpy(q, w, qc, 0.02), False)
        assert_same_result(
            shield.filter(q.tolist(), None, qc.tolist(), 0.02), shield._filter_numpy(q, None, qc, 0.02), False
        )
        with pytest.raises(ValueError, match="must both have shape"):
            shield.filter(q[0], None, qc[:1], 0.02)
