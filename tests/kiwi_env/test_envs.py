"""The Gymnasium environments: API checks, determinism, vector envs, safety with and without the shield."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import kiwi_env  # noqa: F401  (registers the ids)
from kiwi_env.envs import KiwiDriveEnv
from kiwi_model import ConfigError

IDS = ["KiwiDrive-v0", "KiwiDriveObstacles-v0"]
CORE_SHIELDS = ["reserve", "constant-safe", "constant-datasheet", "none"]


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("shield", CORE_SHIELDS)
def test_gymnasium_and_sb3_check_env(env_id, shield):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(env_id, shield=shield).unwrapped, skip_render_check=True)
        sb3_check_env(gym.make(env_id, shield=shield).unwrapped, warn=True)


def test_make_with_module_prefix_in_fresh_interpreter():
    code = "import gymnasium as gym; e = gym.make('kiwi_env:KiwiDrive-v0'); o, _ = e.reset(seed=1); print(o.shape)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "(13,)"


def _rollout(env, seed, steps, actions):
    obs, _ = env.reset(seed=seed)
    trace = [obs]
    for k in range(steps):
        obs, r, term, trunc, info = env.step(actions[k])
        trace.append(np.concatenate([obs, [r, term, trunc, info["cost"], info["time"]]]))
        if term or trunc:
            obs, _ = env.reset()
            trace.append(obs)
    return trace


@pytest.mark.parametrize("env_id", IDS)
def test_determinism_bit_for_bit(env_id):
    actions = np.random.default_rng(0).uniform(-1, 1, size=(500, 3)).astype(np.float32)
    a = _rollout(gym.make(env_id), 7, 500, actions)
    b = _rollout(gym.make(env_id), 7, 500, actions)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)
    c = _rollout(gym.make(env_id), 8, 50, actions)
    assert not all(np.array_equal(x, y) for x, y in zip(a[:50], c[:50], strict=False))


def test_vector_envs():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    venv = gym.vector.SyncVectorEnv([lambda: gym.make("KiwiDrive-v0") for _ in range(2)])
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (2, 13)
    obs, r, _term, _trunc, info = venv.step(np.zeros((2, 3), dtype=np.float32))
    assert r.shape == (2,) and "cost" in info
    venv.close()
    for cls in (DummyVecEnv, SubprocVecEnv):
        # SubprocVecEnv starts fresh interpreters (forkserver): the module prefix imports kiwi_env there.
        v = make_vec_env("kiwi_env:KiwiDrive-v0", n_envs=2, seed=0, vec_env_cls=cls)
        v.reset()
        obs, r, _done, infos = v.step(np.zeros((2, 3), dtype=np.float32))
        assert obs.shape == (2, 13) and len(infos) == 2 and "sigma" in infos[0]
        v.close()


def _corner_episode(env, seed, steps=150):
    obs, _ = env.reset(seed=seed)
    slips = tips = 0
    for _ in range(steps):
        gx, gy = obs[0], obs[1]
        action = np.array([np.sign(gx) or 1.0, np.sign(gy) or 1.0, 1.0], dtype=np.float32)
        obs, _, term, trunc, info = env.step(action)
        slips += int(info["slipping"].any())
        tips += int(info["tipped"])
        if term or trunc:
            break
    return slips, tips


def test_reserve_shield_keeps_corner_policy_safe():
    env = gym.make("KiwiDrive-v0", robot="kiwi_tall", shield="reserve")
    totals = np.sum([_corner_episode(env, s) for s in range(20)], axis=0)
    assert totals[1] == 0, "tipover under the reserve shield"
    assert totals[0] == 0, "a wheel slid under the reserve shield"


def test_no_shield_corner_policy_slips():
    env = gym.make("KiwiDrive-v0", robot="kiwi_tall", shield="none")
    slips = sum(_corner_episode(env, s)[0] for s in range(5))
    assert slips > 0


def test_bad_actions():
    env = gym.make("KiwiDrive-v0")
    env.reset(seed=0)
    for bad in ([np.nan, 0, 0], [0, np.inf, 0], [0, 0, -np.inf]):
        with pytest.raises(ValueError, match="finite"):
            env.step(np.array(bad, dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2, dtype=np.float32))
    # Out-of-box actions are clipped: the same as the box's corner.
    e1, e2 = gym.make("KiwiDrive-v0"), gym.make("KiwiDrive-v0")
    e1.reset(seed=3)
    e2.reset(seed=3)
    o1 = e1.step(np.array([5.0, -7.0, 3.0], dtype=np.float32))[0]
    o2 = e2.step(np.array([1.0, -1.0, 1.0], dtype=np.float32))[0]
    assert np.array_equal(o1, o2)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"robot": "kiwi_tal"}, "choose one of: kiwi, kiwi_tall, omni4"),
        ({"shield": "resrve"}, "choose one of: reserve, constant-safe"),
        ({"control_dt": 0.0}, "control_dt"),
        ({"control_dt": -0.02}, "control_dt"),
        ({"sim_dt": 0.003}, "sim_dt: must divide control_dt"),
        ({"goal_tolerance": 0.0}, "goal_tolerance"),
        ({"stop_speed": -1.0}, "stop_speed"),
        ({"time_limit": 0}, "time_limit"),
        ({"goal_distance": [3.0, 1.0]}, "goal_distance"),
        ({"reward": {"sucess": 1.0}}, "reward.sucess: unknown key"),
        ({"warp_speed": 9}, "warp_speed: unknown key"),
        ({"render_mode": "ascii"}, "render_mode"),
    ],
)
def test_bad_options_are_named(kwargs, words):
    with pytest.raises(ConfigError, match=words.replace("(", r"\(")):
        gym.make("KiwiDrive-v0", **kwargs)


def test_info_keys_and_cost():
    env = gym.make("KiwiDrive-v0", shield="none", robot="kiwi_tall")
    env.reset(seed=0)
    info = env.step(np.ones(3, dtype=np.float32))[4]
    for key in (
        "cost",
        "lambda",
        "sigma",
        "shield_intervened",
        "correction",
        "binding",
        "slipping",
        "normal_loads",
        "tipped",
        "collided",
        "is_success",
        "odometry_error",
        "time",
    ):
        assert key in info
    assert info["cost"] == float(info["slipping"].any() or info["tipped"] or info["collided"])


def test_observe_reserves_and_obstacle_rays():
    env = gym.make("KiwiDriveObstacles-v0", observe_reserves=True, n_rays=16)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (13 + 2 + 16,)
    assert env.observation_space.contains(obs)
    assert len(env.unwrapped.obstacles) >= 4


def test_goal_and_start_options():
    env = KiwiDriveEnv()
    env.reset(seed=0, options={"start": (-1.0, 0.0, 0.5), "goal": (1.0, 0.0)})
    assert env.sim.pose == pytest.approx([-1.0, 0.0, 0.5])
    assert env.goal == pytest.approx([1.0, 0.0])


def test_goal_distance_drawn_in_range():
    env = KiwiDriveEnv()
    for s in range(30):
        env.reset(seed=s)
        d = float(np.hypot(*(env.goal - env.sim.pose[:2])))
        assert 0.5 - 1e-9 <= d <= 4.0 + 1e-9
        assert np.all(np.abs(env.goal) <= 3.0)


def test_rgb_array_render_and_record_video(tmp_path):
    from gymnasium.wrappers import RecordVideo

    env = gym.make("KiwiDriveObstacles-v0", render_mode="rgb_array")
    env = RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda e: True, disable_logger=True)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (600, 600, 3) and frame.dtype == np.uint8
    for _ in range(40):
        env.step(env.action_space.sample())
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert videos, "RecordVideo wrote no file"
    import imageio.v2 as imageio

    reader = imageio.get_reader(str(videos[0]))
    frames = [f for _, f in zip(range(100), reader, strict=False)]
    reader.close()
    assert len(frames) >= 40
    assert frames[0].ndim == 3 and frames[0].shape[2] == 3
    assert not np.array_equal(frames[0], frames[-1])  # the robot moved


def test_env_config_preset_sets_nothing_and_overrides_apply():
    from kiwi_env.envs import EnvConfig
    from kiwi_model.config import config_dir, load_yaml

    # The defaults are defined once, in the dataclasses: the shipped preset restates none of them.
    assert load_yaml(config_dir() / "envs" / "default.yaml") == {}
    assert EnvConfig.load("default") == EnvConfig()
    env = gym.make("KiwiDrive-v0", config="default", goal_tolerance=0.1)
    assert env.unwrapped.cfg.goal_tolerance == 0.1


def test_env_config_file_takes_flat_simulator_options(tmp_path):
    path = tmp_path / "env.yaml"
    path.write_text("control_dt: 0.04\nspeed_kp: 120.0\ngoal_tolerance: 0.1\nreward: {slip: -0.2}\n")
    env = gym.make("KiwiDrive-v0", config=str(path), bumper_stop=False, reward={"time": -0.02}).unwrapped
    assert env.sim.config.control_dt == 0.04 and env.sim.config.speed_kp == 120.0
    assert env.sim.config.bumper_stop is False
    assert env.cfg.goal_tolerance == 0.1
    assert (env.cfg.reward.slip, env.cfg.reward.time) == (-0.2, -0.02)
    assert env.metadata["render_fps"] == 25


def test_env_config_holds_one_sim_config():
    from kiwi_env.envs import EnvConfig
    from kiwi_env.sim import SimConfig

    cfg = EnvConfig.load(None, speed_kp=90.0, arena_size=[5.0, 4.0])
    assert cfg.sim == SimConfig(speed_kp=90.0, arena_size=(5.0, 4.0))
    # The simulator's settings read back by their flat names, from the one SimConfig.
    for name in (f.name for f in dataclasses.fields(SimConfig)):
        assert getattr(cfg, name) == getattr(cfg.sim, name)
        assert name in EnvConfig.option_names()
    assert "sim" not in EnvConfig.option_names()
    # A config given as an EnvConfig keeps its settings under new overrides.
    again = EnvConfig.load(cfg, goal_tolerance=0.2)
    assert again.sim == cfg.sim and again.goal_tolerance == 0.2
    assert EnvConfig.load(cfg) == cfg


def test_every_simulator_setting_reaches_the_simulator():
    from kiwi_env.sim import SimConfig

    opts = dict(speed_kp=160.0, speed_ki=900.0, wall_friction=0.1, bumper_stop=False, chassis_radius=0.4)
    env = gym.make("KiwiDrive-v0", **opts).unwrapped
    assert {k: getattr(env.sim.config, k) for k in opts} == opts
    env.close()
    # Defaults come from SimConfig itself, not a second copy.
    env = gym.make("KiwiDrive-v0").unwrapped
    assert env.sim.config == env.cfg.sim == SimConfig()
