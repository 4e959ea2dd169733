"""Seeded batched evaluation of any model on the foraging world: one ForagingVecEnv, one episode per world.

The GA's fitness, ``python -m maac_sb3.evaluate``, the benchmarks and the tests all measure a controller through
:func:`run_episodes`; :func:`mean_ci` is the one confidence interval they all report.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mpe_foraging import ForagingConfig

from .ceiling import ceiling

if TYPE_CHECKING:  # the VecEnv brings SB3 and torch: run_episodes imports it when it makes one
    from .vec_env import ForagingVecEnv


# what a model carries from its training world into its test world: the robots and what they sense and observe
# (the policy's inputs and actions depend on them). Everything else, the world around them (layout, resource
# count, blocks, arena, episode length, reward), is the test env id's: a model is tested in 1000-step episodes
# on the paper's 256 resources whatever world it trained in.
ROBOT_FIELDS = ("n_agents", "agent_radius_m", "agent_mass_kg", "accel_m_s2", "action_mode", "max_speed_per_step_m",
                "sensing_radius_m", "n_observed_resources", "n_observed_blocks", "share_detections", "site_memory",
                "site_forget_m", "site_min_richness", "team_map", "team_map_cell_m", "recruitment",
                "recruit_min_richness", "recruit_decay_per_step", "search_plan", "search_plan_gap_m",
                "search_plan_hit_m", "search_plan_rotate")


def test_world_kwargs(train_kwargs: dict | None) -> dict:
    """The env kwargs of the world a model trained with ``train_kwargs`` (its overrides, or its full recorded
    world) is tested and validated in: the test env id's world, with the robots kept from training
    (:data:`ROBOT_FIELDS`: what they are, sense and observe, e.g. shared detections, site memory)."""
    return {k: v for k, v in (train_kwargs or {}).items() if k in ROBOT_FIELDS}


@dataclass
class EpisodeResults:
    """Per-episode metrics, one row per seed: what ``info`` reported when the episode ended."""

    seeds: np.ndarray  # (E,)
    collected: np.ndarray  # (E,)
    collected_at: np.ndarray  # (E, n_checkpoints): collected by steps interval, 2 interval, ...
    checkpoints: np.ndarray  # (n_checkpoints,) the steps of those columns
    pickups: np.ndarray  # (E,)
    agent_collisions: np.ndarray  # (E,)
    block_collisions: np.ndarray  # (E,)
    ceiling_at: np.ndarray  # (E, n_checkpoints): the physical ceiling of each layout (ceiling.py); -1 unknown

    @property
    def fraction_of_ceiling(self) -> np.ndarray:
        """collected / ceiling by the last checkpoint, per episode."""
        return self.collected_at[:, -1] / np.maximum(self.ceiling_at[:, -1], 1)


def mean_ci(x, confidence: float = 0.95) -> tuple[float, float]:
    """Mean and the half-width of its Student-t confidence interval (nan for fewer than 2 values)."""
    from scipy import stats

    x = np.asarray(x, dtype=np.float64)
    n = x.size
    if n < 2:
        return float(x.mean()) if n else float("nan"), float("nan")
    half = stats.t.ppf(0.5 + confidence / 2, n - 1) * x.std(ddof=1) / np.sqrt(n)
    return float(x.mean()), float(half)


def seed_worlds(venv: ForagingVecEnv, seeds: Sequence[int]) -> None:
    """Give world i the seed ``seeds[i]`` at the next ``reset()``.

    SB3's ``VecEnv.seed(s)`` only hands out consecutive seeds s + i; its ``reset`` reads the per-world list
    ``_seeds`` that ``seed`` fills, which is what we set here (the GA needs the same seeds in many worlds).
    """
    venv._seeds = [int(s) for s in seeds]


def run_episodes(model, seeds: Sequence[int], state=None, env=None, config: ForagingConfig | None = None,
                 deterministic: bool = True, on_progress: Callable[[int], None] | None = None,
                 progress_every: int = 100) -> EpisodeResults:
    """Run one episode per seed in parallel worlds with ``model.predict``; returns their metrics.

    :param model: anything with SB3's ``predict(obs, state, episode_start, deterministic)``.
    :param seeds: world seeds; world i gets the layout ``gym.make(id).reset(seed=seeds[i])`` would.
    :param state: an initial controller state for ``len(seeds)`` envs (a GA population's); None: fresh.
    :param env: a ForagingVecEnv with ``len(seeds)`` worlds to run in (default: a new one of ``config``).
    :param config: the world (default: ``model.config``, which the scripted controllers carry).
    :param deterministic: passed to ``predict`` (MAAC's argmax; the scripted controllers ignore it).
    :param on_progress: called with the step count every ``progress_every`` steps (heartbeats).
    """
    seeds = np.asarray(seeds, dtype=np.int64)
    n = seeds.size
    if config is None:
        config = getattr(env, "config", None) or model.config
    venv = env
    if venv is None:
        from .vec_env import ForagingVecEnv

        venv = ForagingVecEnv(n, config=config)
    seed_worlds(venv, seeds)
    obs = venv.reset()
    interval, n_ck = config.metrics_interval, config.n_checkpoints
    checkpoints = interval * np.arange(1, n_ck + 1)
    world = getattr(venv, "world", None)  # the evaluator (never the controller) reads the layout
    if world is not None:
        ceiling_at = ceiling(config, world.state.res_pos[:n].copy(), checkpoints)
    else:  # an env that hides the world: no ceiling (-1)
        ceiling_at = np.full((n, n_ck), -1, np.int64)
    collected, pickups, agent_coll, block_coll = (np.zeros(n, np.int64) for _ in range(4))
    collected_at = np.zeros((n, n_ck), np.int64)
    finished = np.zeros(n, bool)
    starts = np.ones(n, bool)
    t = 0
    while not finished.all():
        actions, state = model.predict(obs, state=state, episode_start=starts, deterministic=deterministic)
        obs, _, dones, infos = venv.step(actions)
        t += 1
        starts = dones
        for i in np.flatnonzero(dones & ~finished):
            info = infos[i]
            collected[i], pickups[i] = info["collected"], info["pickups"]
            agent_coll[i], block_coll[i] = info["agent_collisions"], info["block_collisions"]
            collected_at[i] = [info["collected_at"].get(int(c), info["collected"]) for c in checkpoints]
        finished |= dones
        if on_progress is not None and t % progress_every == 0:
            on_progress(t)
    return EpisodeResults(seeds, collected, collected_at, checkpoints, pickups, agent_coll, block_coll, ceiling_at)
