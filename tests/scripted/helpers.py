"""Shared helpers of the scripted-controller tests: configs, synthetic observations, an obs-only VecEnv."""

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from maac_sb3.common import config_for
from mpe_foraging import ObservationLayout


def velocity_config(env_id="ForagingSemiClustered-v0", **kw):
    return config_for(env_id, action_mode="velocity", **kw)


def scene(config, n_envs=1, pos=None, holding=None, resources=None):
    """A synthetic (B, N, D) observation: own positions, holding flags and sensed resources (dx, dy) of agent 0."""
    lay = ObservationLayout.from_config(config)
    obs = np.zeros((n_envs, config.n_agents, lay.dim), np.float32)
    if pos is not None:
        obs[..., lay.own_pos] = pos
    if holding is not None:
        obs[..., lay.own_holding] = holding
    if resources:
        view = lay.sensed_resources(obs)
        for j, (dx, dy) in enumerate(resources):
            view[:, 0, j] = (dx, dy, 1.0)
    return obs


class ObservationOnlyVecEnv(VecEnvWrapper):
    """Passes reset/step through and refuses every other attribute: no world, no state, no get_attr."""

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        return self.venv.step_wait()

    def get_attr(self, attr_name, indices=None):
        raise AttributeError(f"this env exposes observations only (asked for {attr_name!r})")

    def __getattr__(self, name):
        raise AttributeError(f"this env exposes observations only (asked for {name!r})")
