"""Finding a world's config: the one an env id describes, the one behind an env, and its JSON record.

Plain functions on ``ForagingConfig`` and the gymnasium ids; an env is read by duck typing (``config``,
``get_attr``, ``unwrapped``), so an SB3 VecEnv works here without this package importing SB3.
"""

from __future__ import annotations

import dataclasses
import json

import gymnasium as gym

from .config import ForagingConfig, make_config
from .registration import ENV_IDS


def config_for(env_id: str | None = None, **kwargs) -> ForagingConfig:
    """The config an env id plus kwargs describe (``mpe_foraging:`` prefixes are accepted)."""
    if env_id is None:
        return make_config(**kwargs)
    name = env_id.split(":", 1)[-1]
    if name not in ENV_IDS:
        raise gym.error.NameNotFound(f"unknown env id {env_id!r}; valid ids: {', '.join(ENV_IDS)}")
    return make_config(**{**ENV_IDS[name], **kwargs})


def world_of(env) -> ForagingConfig | None:
    """The world config behind ``env`` (a ForagingVecEnv, possibly VecEnv-wrapped, or a foraging gymnasium env),
    or None for another env. Only the public configuration is read, never the world's state."""
    config = getattr(env, "config", None)
    if config is None and hasattr(env, "get_attr"):  # an SB3 VecEnvWrapper forwards attributes
        try:
            config = env.get_attr("config", indices=[0])[0]
        except AttributeError:
            config = None
    if config is None and hasattr(env, "unwrapped"):  # a gymnasium wrapper
        config = getattr(env.unwrapped, "config", None)
    return config if isinstance(config, ForagingConfig) else None


def world_record(config: ForagingConfig | None) -> dict | None:
    """Every field of a world config as JSON-able values (what a model and a run's manifest record)."""
    return None if config is None else json.loads(json.dumps(dataclasses.asdict(config)))


__all__ = ["config_for", "world_of", "world_record"]
