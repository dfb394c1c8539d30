"""The constraint rows behind σ: every limit of MODEL.md as g0 + t g1 <= 0, and the shield's margins.

Rows are [tipover, slip+, slip−, τ_hi, τ_lo] for wheels 0..n−1 in turn; the
velocity-dependent part g0 is affine in the CoG's velocity acceleration a0,
linear in the twist (the traction that balances the rollers' drag) and holds
the torque envelope; the acceleration part g1 is linear in ξ. Built once per
(spec, margins) and cached on the spec.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kiwi_model import mechanics
from kiwi_model.config import require
from kiwi_model.spec import RobotSpec
from shields.base import BINDING_NAMES

__all__ = [
    "GRIP_CAP",
    "GRIP_RECOVERY",
    "LOAD_FLOOR",
    "RECOVERY_MODES",
    "ROLLER_DAMPING",
    "TORQUE_HEADROOM",
    "Margins",
    "constraint_labels",
    "constraint_values",
    "load_floor",
    "shield_margins",
    "tight_scales",
]

_SLIP, _TIP, _TORQUE, _WHEEL_SPEED = (BINDING_NAMES.index(k) for k in ("slip", "tipover", "torque", "wheel_speed"))


@dataclass(frozen=True)
class Margins:
    """Safety margins of the reserve shield; 1 is the exact model boundary.

    Attributes:
        k_mu: use μ_s · k_mu as the grip (0 < k_mu <= 1).
        k_n: require N_i >= a floor instead of N_i >= 0 (0 <= k_n <= 1): (1 − k_n) of each
            wheel's static load, or of the mean for light wheels (``load_floor``; :func:`load_floor`).
        k_tau: scale the motor envelope by k_tau (0 < k_tau <= 1).
        roller_damping: the viscous resistance c across each wheel's roller axis the
            shield plans with [N s/m] (>= 0): the slip and torque rows carry the
            traction that balances it (:func:`kiwi_model.mechanics.roller_drag_share`). 0 is MODEL.md's
            freely rolling rollers.
        load_floor: what k_n's floor is a fraction of: ``"static"``, each wheel's own
            static load; ``"mean"``, for the wheels lighter than the mean m g / n,
            MODEL.md's (1 − k_n) m g / n, kept at most max(1 − k_n, 1/2) of the wheel's
            static load (so rest stays feasible); the other wheels as ``"static"``.
            The two are the same for a robot whose wheels carry equal loads.
    """

    k_mu: float = 1.0
    k_n: float = 1.0
    k_tau: float = 1.0
    roller_damping: float = 0.0  # [N s/m]
    load_floor: str = "static"

    def __post_init__(self) -> None:
        require(0 < self.k_mu <= 1, "k_mu", f"must be in (0, 1], got {self.k_mu}")
        require(0 <= self.k_n <= 1, "k_n", f"must be in [0, 1], got {self.k_n}")
        require(0 < self.k_tau <= 1, "k_tau", f"must be in (0, 1], got {self.k_tau}")
        require(
            math.isfinite(self.roller_damping) and self.roller_damping >= 0,
            "roller_damping",
            f"must be a finite number >= 0 N s/m, got {self.roller_damping}",
        )
        require(
            self.load_floor in LOAD_FLOORS,
            "load_floor",
            f"must be one of {', '.join(LOAD_FLOORS)}, got {self.load_floor!r}",
        )


#: What k_n's load floor is a fraction of (:attr:`Margins.load_floor`).
LOAD_FLOORS: tuple[str, ...] = ("static", "mean")
#: With ``load_floor="mean"``, the most of a light wheel's static load its floor takes (when 1 − k_n is less).
LIGHT_WHEEL_CAP = 0.5


_NOMINAL = Margins()

#: Grip planned below the kinetic friction, as a fraction of μ_k/μ_s (see :func:`shield_margins`).
GRIP_RECOVERY = 0.98
#: The most of μ_s ever planned with, however close μ_k is to μ_s (see :func:`shield_margins`).
GRIP_CAP = 0.8
#: The planned floor on each wheel's normal load, as a fraction of its static load (of the mean, for light wheels).
LOAD_FLOOR = 0.3
#: Torque headroom left to the speed controllers' tracking error.
TORQUE_HEADROOM = 0.05
#: The rollers' viscous resistance the shield plans with by default [N s/m]: the nominal robot's,
#: and the simulator's default (``SimConfig.roller_damping``). Set a robot's own with ``roller_damping``.
ROLLER_DAMPING = 0.5


def shield_margins(spec: RobotSpec) -> Margins:
    """The reserve shield's default margins, derived from the spec (docs/model.md, "Shield margins").

    * k_mu = min(0.8, 0.98 μ_k/μ_s): a wheel that begins to slide has only
      μ_k N; a plan at or below it lets the wheel grip again instead of sliding
      on (with μ_k < μ_s the exact slip boundary is unstable: once sliding, a
      wheel planned at 0.9 μ_s N keeps sliding). Where μ_k ≈ μ_s the plan
      still keeps 20 % below μ_s: commands that jump every period drive the
      contact forces past the plan in the first substeps (measured with
      ``kiwi stress``; the figures are in docs/model.md).
    * k_n = 1 − 0.3 with ``load_floor="mean"``: every planned normal load stays
      above 30 % of its static load, and a wheel lighter than the mean above
      30 % of the mean m g / n (MODEL.md's floor), at most half its own static
      load. The drives' transients and the load-transfer lag move the loads
      by newtons that do not shrink with a wheel's share of the weight, so a
      floor that is a fraction of each wheel's own load left light wheels
      little (a generated robot slid on 0.8 % of its steps; docs/model.md).
    * k_tau = 0.95: 5 % of the motor envelope is left to the speed controller,
      which needs torque beyond the plan to correct its tracking error.
    * roller_damping = 0.5 N s/m (:data:`ROLLER_DAMPING`): the rollers'
      resistance across their axes, which the drives must balance on top of
      the model's forces, whatever each wheel's load; the nominal robot's, and
      the simulator's default. A robot with other rollers sets its own through
      the shield parameter ``roller_damping`` (0: rollers that roll freely).

    MODEL.md's λ and σ keep the exact boundary (``Margins()``); these are the shield's.
    """
    ratio = spec.ground.mu_kinetic / spec.ground.mu_static
    return Margins(
        k_mu=min(GRIP_CAP, GRIP_RECOVERY * ratio),
        k_n=1.0 - LOAD_FLOOR,
        k_tau=1.0 - TORQUE_HEADROOM,
        roller_damping=ROLLER_DAMPING,
        load_floor="mean",
    )


#: How the shield leaves a state that violates a limit at zero acceleration (see ReserveShield).
RECOVERY_MODES: tuple[str, ...] = ("coast", "brake")

#: Bisection steps of the end-of-period check (scale resolution 2^-12).
_END_BISECTIONS = 12

#: λ of a state past the velocity limit by more than rounding (a clamped twist can sit 1 ulp past it).
_OUTSIDE = 1.0 - 1e-9


@dataclass(frozen=True)
class _Table:
    """Constraint rows g = g0 + t g1 <= 0, stacked [tipover, slip+, slip−, τ_hi, τ_lo] × n."""

    g0_a0: np.ndarray  # (5n, 2): dependence of g0 on the velocity acceleration a0
    g0_const: np.ndarray  # (5n,)
    g0_q: np.ndarray  # (5n, 3): dependence of g0 on the twist (the roller drag's traction)
    g1_xi: np.ndarray  # (5n, 3)
    kind: np.ndarray  # (5n,) binding code
    wheel: np.ndarray  # (5n,) wheel index
    tie_break: np.ndarray  # (5n,) ordering of near-equal rows


def load_floor(spec: RobotSpec, margins: Margins) -> np.ndarray:
    """N_min [N] of each wheel, (n,): the load the plan keeps under ``margins`` (:attr:`Margins.load_floor`).

    (1 − k_n) of each wheel's static load; with ``"mean"``, for a wheel lighter than
    the mean m g / n (by more than rounding), (1 − k_n) of the mean, at most
    max(1 − k_n, :data:`LIGHT_WHEEL_CAP`) of its own static load.
    """
    static = mechanics.linear_maps(spec).load_const
    n_min = (1.0 - margins.k_n) * static
    if margins.load_floor == "mean":
        mean = spec.weight / spec.n_wheels
        light = static < mean * (1.0 - 1e-9)
        cap = max(1.0 - margins.k_n, LIGHT_WHEEL_CAP) * static
        n_min = np.where(light, np.minimum((1.0 - margins.k_n) * mean, cap), n_min)
    return n_min


def _table(spec: RobotSpec, margins: Margins) -> _Table:
    cache = spec.__dict__.setdefault("_reserve_tables", {})
    table = cache.get(margins)
    if table is not None:
        return table
    mp = mechanics.linear_maps(spec)
    n = spec.n_wheels
    mu = spec.ground.mu_static * margins.k_mu
    n_min = load_floor(spec, margins)
    g0_a0 = np.vstack(
        [
            -mp.load_a0,  # N_min − N <= 0 (first: a lifting wheel also ties with its slip rows)
            mp.force_a0 - mu * mp.load_a0,  # F − μN <= 0
            -mp.force_a0 - mu * mp.load_a0,  # −F − μN <= 0
            mp.torque_a0,  # τ − τ_hi <= 0 (τ_hi added per state)
            -mp.torque_a0,  # τ_lo − τ <= 0
        ]
    )
    g0_const = np.concatenate(
        [n_min - mp.load_const, -mu * mp.load_const, -mu * mp.load_const, np.zeros(n), np.zeros(n)]
    )
    g1_xi = np.vstack(
        [
            -mp.load_xi,
            mp.force_xi - mu * mp.load_xi,
            -mp.force_xi - mu * mp.load_xi,
            mp.torque_xi,
            -mp.torque_xi,
        ]
    )
    kind = np.repeat([_TIP, _SLIP, _SLIP, _TORQUE, _TORQUE], n)
    wheel = np.tile(np.arange(n), 5)
    # Ties (a lifting wheel is also at its slip limit, μ·0) name the more severe
    # constraint: a relative nudge that only orders near-equal rows.
    tie_break = 1.0 + 1e-9 * np.repeat([0.0, 1.0, 1.0, 2.0, 2.0], n)
    drag = mechanics.roller_drag_share(spec, margins.roller_damping)
    r = spec.wheel_radius
    # F + D q on the slip rows, τ + r D q on the torque rows; the loads do not change.
    g0_q = np.vstack([np.zeros((n, 3)), drag, -drag, r * drag, -(r * drag)])
    table = _Table(g0_a0, g0_const, g0_q, g1_xi, kind, wheel, tie_break)
    cache[margins] = table
    return table


def _overflow_size(tab: _Table) -> float:
    """The sum of |inputs| (twist, command, wheel speeds, a0, ξ) below which no row of ``tab`` can overflow."""
    coef = max(1.0, float(np.max(np.abs(tab.g0_a0))), float(np.max(np.abs(tab.g1_xi))), float(np.max(np.abs(tab.g0_q))))
    return 1e100 / coef


def constraint_values(
    spec: RobotSpec,
    q: np.ndarray,
    xi: np.ndarray,
    margins: Margins | None = None,
    wheel_speeds: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Every limit as g0 + t g1 <= 0 for a scale t on ξ, each of shape (..., 5n).

    Rows are [tipover, slip+, slip−, τ_hi, τ_lo] for wheels 0..n−1 in turn.
    The torque envelope is taken at ``wheel_speeds`` (default: those of ``q``);
    the roller drag's traction (``margins.roller_damping``) at the twist ``q``.
    """
    tab = _table(spec, margins or _NOMINAL)
    q = np.asarray(q, dtype=float)
    w = mechanics.wheel_speeds(spec, q) if wheel_speeds is None else np.asarray(wheel_speeds, dtype=float)
    lo, hi = mechanics.torque_bounds(spec, w, (margins or _NOMINAL).k_tau)
    zeros = np.zeros_like(hi)
    g0 = mechanics.matvec(tab.g0_a0, mechanics.velocity_accel(spec, q)) + tab.g0_const + mechanics.matvec(tab.g0_q, q)
    g0 = g0 + np.concatenate([zeros, zeros, zeros, -hi, lo], axis=-1)
    g1 = mechanics.matvec(tab.g1_xi, xi)
    return g0, g1


def constraint_labels(spec: RobotSpec) -> tuple[tuple[str, ...], np.ndarray]:
    """(constraint name, wheel) of each row of :func:`constraint_values`, each of length 5n."""
    tab = _table(spec, _NOMINAL)
    return tuple(BINDING_NAMES[int(k)] for k in tab.kind), tab.wheel.copy()


def tight_scales(g0: np.ndarray, g1: np.ndarray) -> np.ndarray:
    """For each row g0 + t g1 <= 0, the scale t >= 0 at which it becomes tight (+inf if never)."""
    return _ratios(g0, g1)


def _ratios(g0: np.ndarray, g1: np.ndarray) -> np.ndarray:
    """−g0/g1 where g1 > 0 (the scale at which each row becomes tight), else +inf."""
    rising = g1 > 0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        r = np.where(rising, -g0 / np.where(rising, g1, 1.0), np.inf)
    return np.maximum(r, 0.0)
