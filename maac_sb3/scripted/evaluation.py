"""Seeded batched episodes for scripted controllers: one ForagingVecEnv, one episode per world.

The GA's fitness, the benchmark and the tests all measure a controller through this one function.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..common.vec_env import ForagingVecEnv


@dataclass
class EpisodeResults:
    """Per-episode metrics, one row per seed: what ``info`` reported when the episode ended."""

    seeds: np.ndarray  # (E,)
    collected: np.ndarray  # (E,)
    collected_at: np.ndarray  # (E, n_checkpoints): collected at steps interval, 2 interval, ...
    checkpoints: np.ndarray  # (n_checkpoints,) the steps of those columns
    pickups: np.ndarray  # (E,)
    agent_collisions: np.ndarray  # (E,)


def seed_worlds(venv: ForagingVecEnv, seeds: Sequence[int]) -> None:
    """Give world i the seed ``seeds[i]`` at the next ``reset()``.

    SB3's ``VecEnv.seed(s)`` only hands out consecutive seeds s + i; its ``reset`` reads the per-world list
    ``_seeds`` that ``seed`` fills, which is what we set here (the GA needs the same seeds in many worlds).
    """
    venv._seeds = [int(s) for s in seeds]


def run_episodes(model, seeds: Sequence[int], state=None, env=None,
                 on_progress: Callable[[int], None] | None = None, progress_every: int = 100) -> EpisodeResults:
    """Run one episode per seed in parallel worlds with ``model.predict``; returns their metrics.

    :param model: anything with SB3's ``predict(obs, state, episode_start)`` acting in velocity mode.
    :param seeds: world seeds; world i gets the layout ``gym.make(id).reset(seed=seeds[i])`` would.
    :param state: an initial controller state for ``len(seeds)`` envs (a GA population's); None: fresh.
    :param env: a VecEnv with ``len(seeds)`` worlds to run in (default: a new ForagingVecEnv of the model's
        config); it must honour ``seed_worlds``.
    :param on_progress: called with the step count every ``progress_every`` steps (heartbeats).
    """
    seeds = np.asarray(seeds, dtype=np.int64)
    n = seeds.size
    venv = env if env is not None else ForagingVecEnv(n, config=model.config)
    seed_worlds(venv, seeds)
    obs = venv.reset()
    interval, n_ck = model.config.metrics_interval, model.config.n_checkpoints
    checkpoints = interval * np.arange(1, n_ck + 1)
    collected, pickups, coll = (np.zeros(n, np.int64) for _ in range(3))
    collected_at = np.zeros((n, n_ck), np.int64)
    finished = np.zeros(n, bool)
    starts = np.ones(n, bool)
    t = 0
    while not finished.all():
        actions, state = model.predict(obs, state=state, episode_start=starts)
        obs, _, dones, infos = venv.step(actions)
        t += 1
        starts = dones
        for i in np.flatnonzero(dones & ~finished):
            info = infos[i]
            collected[i], pickups[i], coll[i] = info["collected"], info["pickups"], info["agent_collisions"]
            collected_at[i] = [info["collected_at"].get(int(c), info["collected"]) for c in checkpoints]
        finished |= dones
        if on_progress is not None and t % progress_every == 0:
            on_progress(t)
    return EpisodeResults(seeds, collected, collected_at, checkpoints, pickups, coll)
