"""A pygame renderer for an omniwheel robot in a walled arena.

The renderer knows nothing of the simulator or of gymnasium: it is handed a
:class:`RenderFrame` (everything one frame needs, SI units, world frame) and
returns pixels. Pixels exist only here; everything passed in is in metres,
radians and newtons.

World frame: x right, y up, metres, origin at the arena centre. The picture
shows the floor with a 1 m grid, the walls, the obstacles, the goal (a target
with its tolerance ring), the trail, the odometry ghost (an outline where the
robot believes it is), the robot (chassis, heading mark, and each wheel at its
contact point along its drive direction: red when sliding, hollow when lifted,
with a bar toward the centre showing its normal load against the nominal
``m g / n``), and, top left, the λ and σ reserve gauges, the time and a line
of text.

The gauges fill as ``v / (1 + v)``, so the tick at half length is v = 1, an
infinite reserve fills the bar (and reads "∞"), and a value below 1 turns the
bar and its number orange. NaN reads "–" with an empty bar.

``kiwi render [path.png]`` writes a sample frame (default
``docs/figures/render_sample.png``).
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")  # pygame prints a banner on import otherwise
import pygame
import pygame.gfxdraw

from kiwi_model.spec import RobotSpec

__all__ = ["RENDER_MODES", "RenderFrame", "Renderer"]

RENDER_MODES = ("rgb_array", "human")

Color = tuple[int, int, int]

FLOOR: Color = (236, 233, 224)
GRID: Color = (222, 218, 206)
WALL: Color = (70, 70, 78)
OBSTACLE: Color = (120, 112, 104)
OBSTACLE_EDGE: Color = (72, 66, 60)
GOAL: Color = (32, 150, 70)
TRAIL: Color = (90, 130, 200)
CHASSIS: Color = (250, 250, 252)
CHASSIS_EDGE: Color = (40, 40, 48)
HEADING: Color = (30, 90, 200)
WHEEL: Color = (45, 45, 50)
SLIDING: Color = (228, 30, 30)
LIFTED: Color = (150, 150, 150)
LOAD_TRACK: Color = (215, 215, 220)
LOAD_BAR: Color = (40, 120, 180)
GHOST: Color = (120, 80, 200)
TEXT: Color = (25, 25, 30)
GAUGE_OK: Color = (50, 150, 80)
GAUGE_LOW: Color = (235, 120, 20)
GAUGE_NAN: Color = (160, 160, 160)
PANEL: tuple[int, int, int, int] = (255, 255, 255, 200)

WALL_PX = 4  # walls are drawn as a band this wide along the arena edge
WHEEL_WIDTH = 0.045  # drawn wheel thickness [m]
LOAD_BAR_MAX = 2.0  # the load bar's full length stands for this many times the nominal load
_PX_LIMIT = 30_000  # gfxdraw takes 16-bit coordinates; clamp far-off points so they cannot overflow


@dataclass(frozen=True)
class RenderFrame:
    """Everything one frame needs, SI units, world frame (x right, y up, origin at the arena centre).

    Attributes:
        pose: robot x, y, heading θ [m, m, rad].
        goal: goal position [m, m], or None for no goal.
        trail: past robot positions [m], oldest first; any (N, 2) sequence.
        sliding: per wheel, True while the contact slides.
        loads: per wheel normal load [N]; <= 0 is drawn as a lifted wheel.
        nominal_load: m g / n [N], the load that fills half the load bar.
        lam: velocity reserve λ of this step (may be inf or nan).
        sigma: acceleration reserve σ of this step (may be inf or nan).
        time: simulated time [s].
        odom_pose: where odometry believes the robot is (x, y, θ), drawn as a ghost outline.
        text: one line shown under the gauges, e.g. the shield's name.
    """

    pose: tuple[float, float, float]
    goal: tuple[float, float] | None
    trail: Sequence[tuple[float, float]]
    sliding: Sequence[bool]
    loads: Sequence[float]
    nominal_load: float
    lam: float
    sigma: float
    time: float
    odom_pose: tuple[float, float, float] | None = None
    text: str = ""


def _rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def _format_reserve(v: float) -> str:
    if math.isnan(v):
        return "–"
    if math.isinf(v):
        return "∞" if v > 0 else "-∞"
    return f"{v:.2f}" if abs(v) < 100 else f"{v:.0f}"


def _gauge_fill(v: float) -> float:
    """Bar fraction v / (1 + v): 1 at half length, inf full, nan and v <= 0 empty."""
    if math.isnan(v) or v <= 0:
        return 0.0
    return 1.0 if math.isinf(v) else v / (1.0 + v)


def _load_font(size: int) -> Any:
    """A font with λ, σ and ∞, or None when pygame.font is unavailable (text is then skipped)."""
    try:
        pygame.font.init()
        # DejaVu has every glyph used here; SysFont falls back to pygame's bundled font.
        return pygame.font.SysFont("dejavusans", size)
    except Exception:  # pygame built without SDL_ttf, or no usable font file
        return None


class Renderer:
    """Draws :class:`RenderFrame` s of one robot in one arena with pygame.

    Args:
        spec: the robot (contact points, drive directions, wheel radius).
        arena_size: floor width and height [m]; the walls run along its edges.
        obstacles: objects with ``x, y, radius`` (circles) or ``x, y, width,
            height, angle`` (boxes centred on x, y, angle in rad) [m].
        chassis_radius: drawn chassis radius [m]; default the farthest contact
            point plus half a wheel radius.
        px_per_m: scale [px/m]; the image is arena_size * px_per_m pixels.
        render_mode: "rgb_array" (returns (H, W, 3) uint8, needs no display) or
            "human" (draws to a pygame window, ticks the clock at fps).
        fps: frames per second in human mode.
        goal_tolerance: radius of the goal's tolerance ring [m].

    Raises:
        ValueError: an unknown render mode or a non-positive size, scale or rate.
    """

    def __init__(
        self,
        spec: RobotSpec,
        arena_size: tuple[float, float],
        obstacles: Sequence[Any] = (),
        chassis_radius: float | None = None,
        px_per_m: float = 100.0,
        render_mode: str = "rgb_array",
        fps: int = 50,
        goal_tolerance: float = 0.05,
    ) -> None:
        _check_args(arena_size, px_per_m, render_mode, fps)
        self.spec = spec
        self.arena_size = (float(arena_size[0]), float(arena_size[1]))
        self.obstacles = tuple(obstacles)
        radius = float(np.max(np.linalg.norm(spec.positions, axis=1))) + 0.5 * spec.wheel_radius
        self.chassis_radius = radius if chassis_radius is None else float(chassis_radius)
        self.px_per_m = float(px_per_m)
        self.render_mode = render_mode
        self.fps = int(fps)
        self.goal_tolerance = float(goal_tolerance)
        self.size = (round(self.arena_size[0] * px_per_m), round(self.arena_size[1] * px_per_m))
        if render_mode == "rgb_array" and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        self._font = _load_font(13)
        self._text_cache: dict[tuple[str, Color], Any] = {}
        self._panel: tuple[int, Any] | None = None
        self._background = self._draw_background()
        self._body = self._body_geometry()
        self._surface = pygame.Surface(self.size)
        self._rgb = _rgb_surface(self.size)
        self._window: Any = None
        self._clock: Any = None

    # ------------------------------------------------------------------ public
    def render(self, frame: RenderFrame) -> np.ndarray | None:
        """Draw one frame.

        Returns:
            rgb_array mode: the image, shape (H, W, 3), uint8. human mode: None
            (the frame is shown in the window and the clock ticks at fps).

        Raises:
            ValueError: ``sliding`` or ``loads`` does not have one entry per wheel.
        """
        n = self.spec.n_wheels
        if len(frame.sliding) != n or len(frame.loads) != n:
            raise ValueError(
                f"frame has {len(frame.sliding)} sliding flags and {len(frame.loads)} loads; "
                f"the robot has {n} wheels, pass one of each per wheel"
            )
        surf = self._surface
        surf.blit(self._background, (0, 0))
        self._draw_goal(surf, frame.goal)
        self._draw_trail(surf, frame.trail)
        if frame.odom_pose is not None:
            self._draw_ghost(surf, frame.odom_pose)
        self._draw_robot(surf, frame)
        self._draw_panel(surf, frame)
        if self.render_mode == "human":
            self._show(surf)
            return None
        return self._pixels(surf)

    def close(self) -> None:
        """Close the window (human mode); safe to call more than once."""
        if self._window is not None:
            pygame.display.quit()
            self._window = None
            self._clock = None

    def _pixels(self, surf: Any) -> np.ndarray:
        # Blit onto packed R, G, B bytes (see _rgb_surface), whose buffer already is the (H, W, 3)
        # image: one contiguous copy, where np.transpose(surfarray.pixels3d(surf), (1, 0, 2)).copy()
        # is a strided gather about 5x slower. Drawing itself stays on the usual 32-bit surface:
        # pygame.draw.aalines crashes intermittently on 24-bit ones (pygame 2.6.1).
        self._rgb.blit(surf, (0, 0))
        w, h = self.size
        rows = np.frombuffer(self._rgb.get_buffer(), dtype=np.uint8).reshape(h, self._rgb.get_pitch())
        return rows[:, : 3 * w].reshape(h, w, 3).copy()

    # --------------------------------------------------------------- geometry
    def to_px(self, points: Any) -> np.ndarray:
        """World points [m], shape (..., 2), to pixel coordinates (int, y down)."""
        p = np.asarray(points, dtype=float)
        w, h = self.arena_size
        px = (p + np.array([0.5 * w, -0.5 * h])) * np.array([self.px_per_m, -self.px_per_m])
        px[np.isnan(px)] = 0.0
        return np.clip(px, -_PX_LIMIT, _PX_LIMIT).round().astype(int)

    def _m(self, length: float) -> int:
        """A length [m] in whole pixels, at least 1."""
        return max(1, round(length * self.px_per_m))

    # ------------------------------------------------------------- background
    def _draw_background(self) -> Any:
        surf = pygame.Surface(self.size)
        surf.fill(FLOOR)
        w, h = self.arena_size
        for x in np.arange(math.ceil(-w / 2), w / 2 + 1e-9):
            X = self.to_px((x, 0.0))[0]
            pygame.draw.line(surf, GRID, (X, 0), (X, self.size[1]))
        for y in np.arange(math.ceil(-h / 2), h / 2 + 1e-9):
            Y = self.to_px((0.0, y))[1]
            pygame.draw.line(surf, GRID, (0, Y), (self.size[0], Y))
        for ob in self.obstacles:
            self._draw_obstacle(surf, ob)
        pygame.draw.rect(surf, WALL, surf.get_rect(), WALL_PX)
        return surf

    def _draw_obstacle(self, surf: Any, ob: Any) -> None:
        if hasattr(ob, "radius"):
            cx, cy = self.to_px((ob.x, ob.y))
            r = self._m(ob.radius)
            pygame.gfxdraw.filled_circle(surf, cx, cy, r, OBSTACLE)
            pygame.gfxdraw.aacircle(surf, cx, cy, r, OBSTACLE_EDGE)
            return
        half = 0.5 * np.array([[-ob.width, -ob.height], [ob.width, -ob.height], [ob.width, ob.height]])
        half = np.vstack([half, [[-0.5 * ob.width, 0.5 * ob.height]]])
        corners = self.to_px(half @ _rotation(ob.angle).T + (ob.x, ob.y))
        pygame.gfxdraw.filled_polygon(surf, corners.tolist(), OBSTACLE)
        pygame.gfxdraw.aapolygon(surf, corners.tolist(), OBSTACLE_EDGE)

    # ------------------------------------------------------------------ world
    def _draw_goal(self, surf: Any, goal: tuple[float, float] | None) -> None:
        if goal is None or not np.all(np.isfinite(goal)):
            return
        cx, cy = self.to_px(goal)
        arm = max(self._m(0.15), 8)
        for r in (arm, round(0.6 * arm)):
            pygame.gfxdraw.aacircle(surf, cx, cy, r, GOAL)
        pygame.draw.line(surf, GOAL, (cx - arm - 3, cy), (cx + arm + 3, cy))
        pygame.draw.line(surf, GOAL, (cx, cy - arm - 3), (cx, cy + arm + 3))
        tol = self._m(self.goal_tolerance)
        pygame.gfxdraw.filled_circle(surf, cx, cy, tol, (*GOAL, 90))
        pygame.gfxdraw.aacircle(surf, cx, cy, tol, GOAL)

    def _draw_trail(self, surf: Any, trail: Sequence[tuple[float, float]]) -> None:
        pts = np.asarray(trail, dtype=float).reshape(-1, 2)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if len(pts) >= 2:
            pygame.draw.aalines(surf, TRAIL, False, self.to_px(pts).tolist())

    def _draw_ghost(self, surf: Any, pose: tuple[float, float, float]) -> None:
        if not np.all(np.isfinite(pose)):
            return
        cx, cy = self.to_px(pose[:2])
        pygame.gfxdraw.aacircle(surf, cx, cy, self._m(self.chassis_radius), GHOST)
        tip = self.to_px(np.asarray(pose[:2]) + self.chassis_radius * np.array([math.cos(pose[2]), math.sin(pose[2])]))
        pygame.draw.aaline(surf, GHOST, (cx, cy), tuple(tip))

    def _body_geometry(self) -> np.ndarray:
        """Every robot point drawn, in the body frame [m], stacked so one transform serves a frame.

        Rows: the heading nose (3), then per wheel its 4 corners, then its load
        bar's start and full-scale end (2).
        """
        r = self.chassis_radius
        # A nose outside the rim along body +x: inside, it would cover the front wheel's load bar.
        nose = max(0.3 * r, 6 / self.px_per_m)
        rows = [np.array([[r + nose, 0.0], [r - 0.1 * nose, 0.55 * nose], [r - 0.1 * nose, -0.55 * nose]])]
        for p, d in zip(self.spec.positions, self.spec.directions, strict=True):
            along = self.spec.wheel_radius * d
            across = 0.5 * WHEEL_WIDTH * np.array([-d[1], d[0]])
            rows.append(np.array([p - along - across, p + along - across, p + along + across, p - along + across]))
            # The load bar runs from the wheel toward the centre.
            rows.append(np.array([0.85 * p, 0.35 * p]))
        return np.vstack(rows)

    def _draw_robot(self, surf: Any, frame: RenderFrame) -> None:
        x, y, theta = frame.pose
        if not all(map(math.isfinite, (x, y, theta))):
            return
        cx, cy = self.to_px((x, y))
        r = self._m(self.chassis_radius)
        pygame.gfxdraw.filled_circle(surf, cx, cy, r, CHASSIS)
        pygame.gfxdraw.aacircle(surf, cx, cy, r, CHASSIS_EDGE)
        pts = self.to_px(self._body @ _rotation(theta).T + (x, y))
        nose = pts[:3].tolist()
        pygame.draw.polygon(surf, HEADING, nose)
        pygame.gfxdraw.aapolygon(surf, nose, HEADING)
        nominal = frame.nominal_load if frame.nominal_load > 0 else math.inf
        for i in range(self.spec.n_wheels):
            k = 3 + 6 * i
            self._draw_load_bar(surf, pts[k + 4], pts[k + 5], frame.loads[i] / nominal)
            self._draw_wheel(surf, pts[k : k + 4].tolist(), bool(frame.sliding[i]), frame.loads[i] > 0)

    def _draw_load_bar(self, surf: Any, start: np.ndarray, end: np.ndarray, ratio: float) -> None:
        # Full length is LOAD_BAR_MAX times the nominal load.
        width = max(3, self._m(0.7 * WHEEL_WIDTH))
        pygame.draw.line(surf, LOAD_TRACK, start.tolist(), end.tolist(), width)
        frac = min(max(ratio, 0.0) if math.isfinite(ratio) else 0.0, LOAD_BAR_MAX) / LOAD_BAR_MAX
        if frac > 0:
            tip = (start + frac * (end - start)).round().astype(int)
            pygame.draw.line(surf, LOAD_BAR, start.tolist(), tip.tolist(), width)

    def _draw_wheel(self, surf: Any, corners: list[list[int]], sliding: bool, loaded: bool) -> None:
        color = SLIDING if sliding else (WHEEL if loaded else LIFTED)
        if loaded:
            pygame.draw.polygon(surf, color, corners)
        else:  # lifted: hollow, as if seen through
            pygame.draw.polygon(surf, color, corners, 2)

    # ------------------------------------------------------------------ gauges
    def _text(self, s: str, color: Color = TEXT) -> Any:
        key = (s, color)
        if key not in self._text_cache:
            if len(self._text_cache) > 512:  # the time string changes every frame
                self._text_cache.clear()
            self._text_cache[key] = self._font.render(s, True, color)
        return self._text_cache[key]

    def _draw_panel(self, surf: Any, frame: RenderFrame) -> None:
        x0, y0, bar_w, bar_h, row = WALL_PX + 6, WALL_PX + 6, 90, 9, 16
        rows = 4 if frame.text else 3
        if self._panel is None or self._panel[0] != rows:
            panel = pygame.Surface((bar_w + 68, rows * row + 6), pygame.SRCALPHA)
            panel.fill(PANEL)
            self._panel = (rows, panel)
        surf.blit(self._panel[1], (x0 - 4, y0 - 4))
        for k, (name, v) in enumerate((("λ", frame.lam), ("σ", frame.sigma))):
            self._draw_gauge(surf, (x0, y0 + k * row), (bar_w, bar_h), name, float(v))
        if self._font is not None:
            surf.blit(self._text(f"t = {frame.time:6.2f} s"), (x0, y0 + 2 * row))
            if frame.text:
                surf.blit(self._text(frame.text), (x0, y0 + 3 * row))

    def _draw_gauge(self, surf: Any, at: tuple[int, int], size: tuple[int, int], name: str, v: float) -> None:
        x, y = at
        w, h = size
        low = not math.isnan(v) and v < 1.0
        color = GAUGE_NAN if math.isnan(v) else (GAUGE_LOW if low else GAUGE_OK)
        label_w = 16
        bar = pygame.Rect(x + label_w, y + 2, w, h)
        pygame.draw.rect(surf, LOAD_TRACK, bar)
        fill = round(_gauge_fill(v) * w)
        if fill > 0:
            pygame.draw.rect(surf, color, (bar.x, bar.y, fill, h))
        pygame.draw.line(surf, TEXT, (bar.x + w // 2, bar.y - 2), (bar.x + w // 2, bar.bottom + 1))  # v = 1
        pygame.draw.rect(surf, TEXT, bar, 1)
        if self._font is not None:
            surf.blit(self._text(name), (x, y))
            surf.blit(self._text(_format_reserve(v), GAUGE_LOW if low else TEXT), (bar.right + 6, y))

    # ------------------------------------------------------------------ human
    def _show(self, surf: Any) -> None:
        if self._window is None:
            pygame.display.init()
            pygame.display.set_caption("kiwi_env")
            self._window = pygame.display.set_mode(self.size)
            self._clock = pygame.time.Clock()
        pygame.event.pump()  # keeps the window responsive
        self._window.blit(surf, (0, 0))
        pygame.display.flip()
        self._clock.tick(self.fps)


def _rgb_surface(size: tuple[int, int]) -> Any:
    """A 24-bit surface whose bytes are R, G, B in that order (masks for a little- or big-endian host)."""
    masks = (0xFF, 0xFF00, 0xFF0000, 0) if sys.byteorder == "little" else (0xFF0000, 0xFF00, 0xFF, 0)
    return pygame.Surface(size, 0, 24, masks)


def _check_args(arena_size: tuple[float, float], px_per_m: float, render_mode: str, fps: int) -> None:
    if render_mode not in RENDER_MODES:
        raise ValueError(f"unknown render_mode {render_mode!r}; choose one of: {', '.join(RENDER_MODES)}")
    if len(arena_size) != 2 or not all(math.isfinite(s) and s > 0 for s in arena_size):
        raise ValueError(f"arena_size must be two finite lengths > 0 m, got {arena_size!r}")
    if not (math.isfinite(px_per_m) and px_per_m > 0):
        raise ValueError(f"px_per_m must be > 0, got {px_per_m!r}")
    if fps <= 0:
        raise ValueError(f"fps must be > 0, got {fps!r}")


# ---------------------------------------------------------------- sample image
@dataclass(frozen=True)
class _Circle:
    x: float
    y: float
    radius: float


@dataclass(frozen=True)
class _Box:
    x: float
    y: float
    width: float
    height: float
    angle: float


def _sample_frame(spec: RobotSpec) -> RenderFrame:
    """A frame mid-manoeuvre: one wheel sliding, one lightly loaded, σ below 1."""
    s = np.linspace(0.0, 1.0, 80)
    trail = np.column_stack([-2.2 + 2.4 * s, -1.6 + 1.2 * np.sin(2.2 * s)])
    x, y = trail[-1]
    nominal = spec.weight / spec.n_wheels
    loads = nominal * np.array([0.35, 1.55, 1.1] + [1.0] * (spec.n_wheels - 3))
    sliding = [False, True] + [False] * (spec.n_wheels - 2)
    return RenderFrame(
        pose=(float(x), float(y), 0.6),
        goal=(1.6, 1.4),
        trail=[tuple(p) for p in trail],
        sliding=sliding,
        loads=loads.tolist(),
        nominal_load=nominal,
        lam=1.84,
        sigma=0.72,
        time=3.46,
        odom_pose=(float(x) - 0.06, float(y) - 0.04, 0.55),
        text="shield: reserve",
    )


def main(argv: Sequence[str] | None = None) -> None:
    """Write a sample frame (kiwi_tall among obstacles) to a PNG (default ``docs/figures/render_sample.png``)."""
    import argparse

    from kiwi_model.spec import load_robot

    ap = argparse.ArgumentParser(prog="kiwi render", description="Render a sample frame of the env to a PNG.")
    default = Path(__file__).resolve().parents[1] / "docs" / "figures" / "render_sample.png"
    ap.add_argument("path", nargs="?", type=Path, default=default, help="output PNG (default %(default)s)")
    path = ap.parse_args(list(sys.argv[1:] if argv is None else argv)).path
    spec = load_robot("kiwi_tall")
    obstacles = [_Circle(-0.8, 1.2, 0.35), _Circle(1.9, -1.3, 0.25), _Box(1.0, 0.3, 0.9, 0.3, 0.5)]
    renderer = Renderer(spec, (6.0, 6.0), obstacles)
    image = renderer.render(_sample_frame(spec))
    renderer.close()
    assert image is not None
    path.parent.mkdir(parents=True, exist_ok=True)
    pygame.image.save(pygame.surfarray.make_surface(np.transpose(image, (1, 0, 2))), str(path))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
