"""The command-line choices ``kiwi train`` and ``kiwi evaluate`` share, checked with errors naming the flag.

Both commands take a shield, an env id and a robot; a wrong one is refused
before any env or model is built, with a :class:`~kiwi_model.config.ConfigError`
that names the flag and lists the valid values.
"""

from __future__ import annotations

from kiwi_model.config import ConfigError
from kiwi_model.spec import load_robot
from shields import shield_name_problem

__all__ = ["ENV_IDS", "check_choices", "require_cli"]

#: the env ids ``kiwi train`` and ``kiwi evaluate`` accept.
ENV_IDS: tuple[str, ...] = ("KiwiDrive-v0", "KiwiDriveObstacles-v0")


def require_cli(cond: bool, flag: str, problem: str, source: str) -> None:
    """Raise a :class:`ConfigError` naming a command-line flag unless ``cond`` holds.

    Args:
        cond: the condition the flag's value must meet.
        flag: the flag as the user types it (``--episodes``), or the positional's metavar.
        problem: what is wrong and what to do.
        source: the command, as the error's prefix (``kiwi train``).
    """
    if not cond:
        raise ConfigError(source, flag, problem)


def check_choices(shield: str, env_id: str, robot: str, source: str) -> None:
    """Refuse an unknown shield, env id or robot preset, listing the valid ones.

    Args:
        shield: a :func:`shields.make_shield` name (``--shield``).
        env_id: one of :data:`ENV_IDS` (``--env``).
        robot: a robot preset name or YAML path (``--robot``).
        source: the command, as the error's prefix (``kiwi train``).

    Raises:
        ConfigError: naming the flag (for the robot, :func:`kiwi_model.spec.load_robot`'s
            message, which names the presets).
    """
    problem = shield_name_problem(shield)
    require_cli(problem is None, "--shield", str(problem), source)
    require_cli(env_id in ENV_IDS, "--env", f"unknown env {env_id!r}; choose one of: {', '.join(ENV_IDS)}", source)
    load_robot(robot)  # raises ConfigError naming the presets
