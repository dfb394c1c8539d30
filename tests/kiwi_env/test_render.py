"""The pygame renderer: headless frames, what each frame shows, and a video round trip."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np
import pytest

from kiwi_env import render
from kiwi_env.render import GAUGE_LOW, LOAD_BAR, OBSTACLE, SLIDING, Renderer, RenderFrame


@dataclass(frozen=True)
class Circle:
    x: float
    y: float
    radius: float


@dataclass(frozen=True)
class Box:
    x: float
    y: float
    width: float
    height: float
    angle: float


def make_frame(spec, **changes) -> RenderFrame:
    nominal = spec.weight / spec.n_wheels
    frame = RenderFrame(
        pose=(0.5, 0.8, 0.3),
        goal=(-1.5, -1.0),
        trail=[(0.0, 0.0), (0.2, 0.4), (0.5, 0.8)],
        sliding=[False] * spec.n_wheels,
        loads=[nominal] * spec.n_wheels,
        nominal_load=nominal,
        lam=1.5,
        sigma=2.0,
        time=1.25,
        text="shield: reserve",
    )
    return replace(frame, **changes)


def wheel_px(renderer: Renderer, pose, i: int) -> np.ndarray:
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    p = renderer.spec.positions[i]
    return renderer.to_px((x + c * p[0] - s * p[1], y + s * p[0] + c * p[1]))


def patch(img: np.ndarray, centre, half: int = 6) -> np.ndarray:
    cx, cy = centre
    return img[cy - half : cy + half + 1, cx - half : cx + half + 1]


def count_color(img: np.ndarray, color, tol: int = 10) -> int:
    return int(np.sum(np.all(np.abs(img.astype(int) - color) <= tol, axis=-1)))


@pytest.fixture
def renderer(kiwi):
    r = Renderer(kiwi, (6.0, 4.0))
    yield r
    r.close()


def test_frame_shape_dtype_and_orientation(renderer, kiwi):
    img = renderer.render(make_frame(kiwi))
    assert img.shape == (400, 600, 3)
    assert img.dtype == np.uint8
    # (H, W, 3) with y up: the robot at y = +0.8 m sits above the middle row, chassis colour at its centre.
    cx, cy = renderer.to_px((0.5, 0.8))
    assert (cx, cy) == (350, 120)
    assert tuple(img[cy, cx]) == render.CHASSIS


def test_frame_changes_when_robot_moves(renderer, kiwi):
    a = renderer.render(make_frame(kiwi))
    b = renderer.render(make_frame(kiwi, pose=(-1.0, 0.2, 1.0)))
    assert not np.array_equal(a, b)
    cx, cy = renderer.to_px((0.5, 0.8))
    assert tuple(a[cy, cx]) == render.CHASSIS
    assert tuple(b[cy, cx]) != render.CHASSIS


def test_sliding_wheel_drawn_in_warning_color(renderer, kiwi):
    frame = make_frame(kiwi)
    calm = renderer.render(frame)
    slip = renderer.render(replace(frame, sliding=[False, True, False]))
    for i in range(3):
        near_calm, near_slip = (
            patch(calm, wheel_px(renderer, frame.pose, i)),
            patch(slip, wheel_px(renderer, frame.pose, i)),
        )
        assert count_color(near_calm, SLIDING) == 0
        if i == 1:
            assert count_color(near_slip, SLIDING) >= 10
        else:
            assert np.array_equal(near_calm, near_slip)


def test_lifted_wheel_drawn_hollow(renderer, kiwi):
    frame = make_frame(kiwi)
    loaded = renderer.render(frame)
    lifted = renderer.render(replace(frame, loads=[0.0, *frame.loads[1:]]))
    centre = wheel_px(renderer, frame.pose, 0)
    dark = render.WHEEL
    assert tuple(loaded[centre[1], centre[0]]) == dark
    assert tuple(lifted[centre[1], centre[0]]) != dark
    assert count_color(patch(lifted, centre), dark) < count_color(patch(loaded, centre), dark)


def test_load_bar_grows_with_load(renderer, kiwi):
    frame = make_frame(kiwi)
    region = patch(renderer.render(frame), renderer.to_px(frame.pose[:2]), 30)
    n_nominal = count_color(region, LOAD_BAR)
    region = patch(
        renderer.render(replace(frame, loads=[2 * x for x in frame.loads])), renderer.to_px(frame.pose[:2]), 30
    )
    assert count_color(region, LOAD_BAR) > 1.5 * n_nominal > 0


@pytest.mark.parametrize("lam", [math.inf, math.nan, 0.0, -math.inf, 1e12])
@pytest.mark.parametrize("sigma", [math.inf, math.nan, 0.5])
def test_nonfinite_reserves_do_not_crash(renderer, kiwi, lam, sigma):
    img = renderer.render(make_frame(kiwi, lam=lam, sigma=sigma))
    assert img.shape == (400, 600, 3)


def test_reserve_below_one_highlighted(renderer, kiwi):
    panel = np.s_[:80, :200]
    ok = renderer.render(make_frame(kiwi, lam=2.0, sigma=math.inf))[panel]
    low = renderer.render(make_frame(kiwi, lam=0.6, sigma=math.inf))[panel]
    assert count_color(ok, GAUGE_LOW, tol=0) == 0
    assert count_color(low, GAUGE_LOW, tol=0) > 50


def test_nonfinite_pose_and_far_away_points_do_not_crash(renderer, kiwi):
    frame = make_frame(kiwi, pose=(math.nan, 0.0, 0.0), odom_pose=(1e30, -1e30, 0.0), goal=(math.inf, 0.0))
    frame = replace(frame, trail=[(0.0, 0.0), (math.nan, 1.0), (1e30, 1e30), (1.0, 1.0)])
    assert renderer.render(frame).shape == (400, 600, 3)


def test_obstacles_circles_and_boxes(kiwi):
    r = Renderer(kiwi, (6.0, 6.0), obstacles=[Circle(-2.0, 2.0, 0.3), Box(2.0, -2.0, 0.8, 0.2, math.pi / 2)])
    img = r.render(make_frame(kiwi, goal=None, odom_pose=(0.4, 0.7, 0.2)))
    for point in [(-2.0, 2.0), (2.0, -2.0), (2.0, -2.3)]:  # the box is turned upright: 0.8 m tall
        px, py = r.to_px(point)
        assert tuple(img[py, px]) == OBSTACLE
    px, py = r.to_px((2.3, -2.0))
    assert tuple(img[py, px]) != OBSTACLE


def test_bad_arguments_raise(kiwi):
    with pytest.raises(ValueError, match="rgb_array, human"):
        Renderer(kiwi, (6.0, 6.0), render_mode="rgbarray")
    with pytest.raises(ValueError, match="arena_size"):
        Renderer(kiwi, (6.0, 0.0))
    r = Renderer(kiwi, (6.0, 6.0))
    with pytest.raises(ValueError, match="3 wheels"):
        r.render(make_frame(kiwi, sliding=[False, False]))


def test_other_robots_and_scales(omni4):
    r = Renderer(omni4, (3.0, 2.0), px_per_m=50.0, chassis_radius=0.3)
    img = r.render(make_frame(omni4, sliding=[True, False, False, True]))
    assert img.shape == (100, 150, 3)


def test_human_mode_draws_to_a_window(kiwi):
    r = Renderer(kiwi, (2.0, 2.0), render_mode="human", fps=1000)
    try:
        assert r.render(make_frame(kiwi)) is None
        assert r.render(make_frame(kiwi, pose=(0.0, 0.0, 0.0))) is None
    finally:
        r.close()
    r.close()  # twice is fine


def test_video_round_trip(kiwi, tmp_path):
    imageio = pytest.importorskip("imageio.v2")
    pytest.importorskip("imageio_ffmpeg")
    r = Renderer(kiwi, (6.0, 6.0), px_per_m=80.0)  # 480 x 480: a multiple of ffmpeg's 16-pixel blocks
    path = tmp_path / "drive.mp4"
    trail: list[tuple[float, float]] = []
    frames = []
    with imageio.get_writer(path, fps=50) as writer:
        for k in range(50):
            t = k / 50
            pose = (-2.0 + 3.0 * t, math.sin(3.0 * t), 2.0 * t)
            trail.append(pose[:2])
            frame = r.render(make_frame(kiwi, pose=pose, trail=list(trail), time=t, sliding=[k % 10 < 3, False, False]))
            frames.append(frame)
            writer.append_data(frame)
    # Iterate: the ffmpeg reader's len() is inf, so list(reader) raises MemoryError.
    with imageio.get_reader(path) as reader:
        back = np.stack([f for f in reader])
    assert back.shape == (50, 480, 480, 3)
    # Lossy, but the robot survives: where it was at frame 10, the decoded frame matches frame 10, not 40.
    cx, cy = r.to_px((-2.0 + 3.0 * 0.2, math.sin(0.6)))
    near = np.s_[cy - 8 : cy + 9, cx - 8 : cx + 9]
    err_same = np.abs(back[10][near].astype(int) - frames[10][near]).mean()
    err_other = np.abs(back[10][near].astype(int) - frames[40][near]).mean()
    assert err_same < 0.25 * err_other


def test_sample_png(tmp_path):
    path = tmp_path / "sample.png"
    render.main([str(path)])
    import pygame

    assert pygame.image.load(str(path)).get_size() == (600, 600)


def test_renders_without_fonts(kiwi, monkeypatch):
    monkeypatch.setattr(render, "_load_font", lambda size: None)
    r = Renderer(kiwi, (2.0, 2.0))
    assert r.render(make_frame(kiwi, lam=0.5)).shape == (200, 200, 3)
