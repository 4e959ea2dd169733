"""gymnasium ids. Each id is a preset of config fields; any env kwarg overrides any field."""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

#: id -> config fields it sets (everything else keeps ForagingConfig's defaults)
ENV_IDS: dict[str, dict] = {
    "ForagingRandom-v0": {"layout": "random"},
    "ForagingSemiClustered-v0": {"layout": "semi_clustered"},
    "ForagingClustered-v0": {"layout": "clustered"},
    "ForagingRandomBlocks-v0": {"layout": "random", "n_blocks": 12},  # paper Fig. 7
}


def register_envs() -> None:
    """Register every id once. The env truncates at ``max_steps`` itself, so no TimeLimit is registered and
    ``max_steps`` given as a kwarg is honoured as it is."""
    for env_id, preset in ENV_IDS.items():
        if env_id in registry:
            continue
        register(id=env_id, entry_point="mpe_foraging.gym_env:ForagingEnv", kwargs=dict(preset),
                 disable_env_checker=False)
