"""Arena layouts: seeded random obstacles, an inflated occupancy grid and grid A*.

Pure numpy and Python, no pymunk: the env uses it to draw layouts that never
cover the start or goal and always leave a path, and the obstacle-aware
planner uses the same grid and A* to plan that path.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from kiwi_model.config import ConfigError, require

__all__ = ["BoxObstacle", "CircleObstacle", "Obstacle", "OccupancyGrid", "random_layout"]


@dataclass(frozen=True)
class CircleObstacle:
    """A static round obstacle [m]."""

    x: float
    y: float
    radius: float

    def __post_init__(self) -> None:
        require(self.radius > 0, "radius", f"must be > 0 m, got {self.radius}")

    def clearance(self, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        """Signed distance from points to the obstacle's surface [m]."""
        return np.hypot(px - self.x, py - self.y) - self.radius


@dataclass(frozen=True)
class BoxObstacle:
    """A static rectangular obstacle centred at (x, y), rotated by ``angle`` [m, rad]."""

    x: float
    y: float
    width: float
    height: float
    angle: float = 0.0

    def __post_init__(self) -> None:
        require(self.width > 0, "width", f"must be > 0 m, got {self.width}")
        require(self.height > 0, "height", f"must be > 0 m, got {self.height}")

    def clearance(self, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        """Signed distance from points to the box's surface [m]."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        dx, dy = px - self.x, py - self.y
        lx, ly = np.abs(c * dx + s * dy) - self.width / 2, np.abs(-s * dx + c * dy) - self.height / 2
        outside = np.hypot(np.maximum(lx, 0), np.maximum(ly, 0))
        return outside + np.minimum(np.maximum(lx, ly), 0)

    def corners(self) -> list[tuple[float, float]]:
        """The four corners in the world frame, counter-clockwise."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        hw, hh = self.width / 2, self.height / 2
        return [
            (self.x + c * u - s * v, self.y + s * u + c * v) for u, v in ((-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh))
        ]


Obstacle = CircleObstacle | BoxObstacle


class OccupancyGrid:
    """The arena rasterised at ``resolution``, obstacles and walls inflated by ``inflate``.

    Args:
        arena_size: (width, height) of the walled arena centred on the origin [m].
        obstacles: the static obstacles.
        inflate: clearance to keep from every surface (the robot's radius plus a margin) [m].
        resolution: cell size [m].
    """

    def __init__(
        self,
        arena_size: tuple[float, float],
        obstacles: Sequence[Obstacle],
        inflate: float,
        resolution: float = 0.05,
    ) -> None:
        self.arena_size = arena_size
        self.resolution = resolution
        w, h = arena_size
        self.nx, self.ny = round(w / resolution), round(h / resolution)
        xs = -w / 2 + (np.arange(self.nx) + 0.5) * resolution
        ys = -h / 2 + (np.arange(self.ny) + 0.5) * resolution
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        wall = np.minimum(np.minimum(gx + w / 2, w / 2 - gx), np.minimum(gy + h / 2, h / 2 - gy))
        clear = wall
        for ob in obstacles:
            clear = np.minimum(clear, ob.clearance(gx, gy))
        #: distance from each cell centre to the nearest surface [m]
        self.clearance = clear
        #: True where the robot's centre may not go
        self.blocked = clear < inflate

    def cell(self, x: float, y: float) -> tuple[int, int]:
        """The cell holding world point (x, y), clamped to the grid."""
        w, h = self.arena_size
        i = int((x + w / 2) / self.resolution)
        j = int((y + h / 2) / self.resolution)
        return min(max(i, 0), self.nx - 1), min(max(j, 0), self.ny - 1)

    def centre(self, i: int, j: int) -> tuple[float, float]:
        """World coordinates of a cell centre [m]."""
        w, h = self.arena_size
        return (-w / 2 + (i + 0.5) * self.resolution, -h / 2 + (j + 0.5) * self.resolution)

    def astar(self, start: tuple[float, float], goal: tuple[float, float]) -> list[tuple[float, float]] | None:
        """Shortest 8-connected path of free cells from start to goal, or None.

        The start and goal cells are treated as free so a robot that already
        sits close to a surface can still leave it.
        """
        s, g = self.cell(*start), self.cell(*goal)
        blocked = self.blocked
        moves = [(1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0)] + [
            (a, b, math.sqrt(2)) for a in (1, -1) for b in (1, -1)
        ]
        best = {s: 0.0}
        parent: dict[tuple[int, int], tuple[int, int]] = {}
        frontier = [(math.dist(s, g), s)]
        while frontier:
            _, cur = heapq.heappop(frontier)
            if cur == g:
                path = [cur]
                while cur in parent:
                    cur = parent[cur]
                    path.append(cur)
                return [self.centre(*c) for c in reversed(path)]
            for di, dj, cost in moves:
                nxt = (cur[0] + di, cur[1] + dj)
                if not (0 <= nxt[0] < self.nx and 0 <= nxt[1] < self.ny):
                    continue
                if blocked[nxt] and nxt != g:
                    continue
                if di and dj and (blocked[cur[0] + di, cur[1]] or blocked[cur[0], cur[1] + dj]):
                    continue  # no corner cutting
                new = best[cur] + cost
                if new < best.get(nxt, math.inf):
                    best[nxt] = new
                    parent[nxt] = cur
                    heapq.heappush(frontier, (new + math.dist(nxt, g), nxt))
        return None


def _draw_obstacle(rng: np.random.Generator, arena_size: tuple[float, float], size: tuple[float, float]) -> Obstacle:
    """One circle or box, its centre at least 0.3 m inside the walls (a seed's layout depends on this draw order)."""
    w, h = arena_size
    x = float(rng.uniform(-w / 2 + 0.3, w / 2 - 0.3))
    y = float(rng.uniform(-h / 2 + 0.3, h / 2 - 0.3))
    if rng.random() < 0.5:
        return CircleObstacle(x, y, float(rng.uniform(*size)))
    return BoxObstacle(x, y, float(rng.uniform(*size)) * 2, float(rng.uniform(*size)), float(rng.uniform(0, math.pi)))


def random_layout(
    rng: np.random.Generator,
    arena_size: tuple[float, float],
    start: tuple[float, float],
    goal: tuple[float, float],
    robot_radius: float,
    count: tuple[int, int] = (4, 8),
    size: tuple[float, float] = (0.15, 0.45),
    clearance: float = 0.25,
    max_tries: int = 50,
    max_draws: int = 20_000,
) -> tuple[Obstacle, ...]:
    """Seeded obstacles that never cover start or goal and always leave a path.

    Draws circles and boxes from ``rng``; an obstacle closer than
    ``robot_radius + clearance`` to the start or goal is redrawn, and a layout
    with no A* path for a robot of ``robot_radius`` (plus 2 cm) is redrawn whole,
    up to ``max_tries`` layouts. Both loops are bounded, so an arena too small
    for the obstacles fails at once instead of retrying for ever.

    Raises:
        ConfigError: (field ``obstacles``, naming ``arena_size``) when
            ``max_draws`` obstacle draws in all do not place the layouts, or
            when none of ``max_tries`` layouts leaves a path.
    """
    keep = robot_radius + clearance
    px, py = np.array([start[0], goal[0]]), np.array([start[1], goal[1]])
    draws = 0
    for _ in range(max_tries):
        n = int(rng.integers(count[0], count[1] + 1))
        obstacles: list[Obstacle] = []
        while len(obstacles) < n:
            if draws == max_draws:
                raise _crowded(arena_size, count, keep, len(obstacles), n, max_draws)
            draws += 1
            ob = _draw_obstacle(rng, arena_size, size)
            if np.min(ob.clearance(px, py)) > keep:
                obstacles.append(ob)
        grid = OccupancyGrid(arena_size, obstacles, robot_radius + 0.02, resolution=0.1)
        if grid.astar(start, goal) is not None:
            return tuple(obstacles)
    raise ConfigError(
        "",
        "obstacles",
        f"none of {max_tries} layouts of {count[0]} to {count[1]} obstacles in arena_size {tuple(arena_size)} m "
        f"left a path from start {_point(start)} to goal {_point(goal)}; use a larger arena_size or fewer obstacles",
    )


def _point(p: tuple[float, float]) -> str:
    return f"({p[0]:.2f}, {p[1]:.2f})"


def _crowded(
    arena_size: tuple[float, float], count: tuple[int, int], keep: float, placed: int, wanted: int, draws: int
) -> ConfigError:
    return ConfigError(
        "",
        "obstacles",
        f"{count[0]} to {count[1]} obstacles do not fit in arena_size {tuple(arena_size)} m: after {draws} draws "
        f"only {placed} of {wanted} lay {keep:.2f} m clear of both start and goal; "
        "use a larger arena_size or fewer obstacles",
    )
