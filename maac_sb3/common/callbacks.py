"""One callback that logs the foraging metrics to TensorBoard for every algorithm we ship.

``ForagingMetricsCallback`` reads the info dicts of the training env as episodes end and records, averaged over
the episodes that ended since the last dump:

* ``foraging/collected``, ``foraging/collected_at_100`` ... (every ``metrics_interval`` steps),
* ``foraging/agent_collisions``, ``foraging/block_collisions``, ``foraging/pickups``,
* ``foraging/agent_<i>_return``: each agent's summed reward over the episode.

It works on ``ForagingVecEnv`` (MAAC, the scripted controllers) and on the SuperSuit parameter-sharing view
used by PPO, where each agent is its own VecEnv slot and every slot carries its world's info.
"""

from __future__ import annotations

import glob
import os

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

from maac_sb3.common.files import write_whole

METRICS = ("collected", "agent_collisions", "block_collisions", "pickups")


def episode_metrics(info: dict) -> dict[str, float]:
    """The ``foraging/*`` scalars of one finished episode's final info."""
    out = {f"foraging/{key}": float(info[key]) for key in METRICS if key in info}
    for step, n in sorted(info.get("collected_at", {}).items()):
        out[f"foraging/collected_at_{step}"] = float(n)
    return out


def crossed(model, every_calls: int) -> bool:
    """Whether this vector step took the model's transition count across a multiple of ``every_calls`` vector
    steps' worth of transitions. Counting transitions rather than the callback's calls keeps a resumed run's
    checkpoints and validations on the same marks (100k, 200k ...) wherever the segment before it stopped."""
    n_envs = getattr(model, "n_envs", None) or model.get_env().num_envs  # the scripted models have no n_envs
    period = every_calls * n_envs
    t = model.num_timesteps
    return t // period > (t - n_envs) // period


class ForagingMetricsCallback(BaseCallback):
    """Log the foraging metrics of finished training episodes (see the module docstring).

    :param agents_per_world: how many consecutive VecEnv slots make one world (1 for the joint-observation
        views; n_agents for SuperSuit's parameter-sharing view, where each world is logged once).
    """

    def __init__(self, agents_per_world: int = 1, verbose: int = 0):
        super().__init__(verbose)
        self.agents_per_world = agents_per_world
        self._returns: np.ndarray | None = None

    def _on_training_start(self) -> None:
        self._returns = None

    def _on_step(self) -> bool:
        infos, dones = self.locals.get("infos", []), self.locals.get("dones", [])
        if self._returns is None and infos:
            n = len(np.atleast_1d(infos[0].get("agent_rewards", [0.0])))
            self._returns = np.zeros((len(infos), n))
        for i, info in enumerate(infos):
            if "agent_rewards" in info:
                self._returns[i] += np.atleast_1d(info["agent_rewards"])
        for i in np.flatnonzero(dones):
            if i % self.agents_per_world:
                continue  # the same world seen from another agent's slot
            info = infos[i]
            for key, value in episode_metrics(info).items():
                self.logger.record_mean(key, value)
            for k, ret in enumerate(self._returns[i]):
                self.logger.record_mean(f"foraging/agent_{k}_return", float(ret))
            self._returns[i] = 0.0
        return True


class AtomicCheckpointCallback(CheckpointCallback):
    """``CheckpointCallback`` whose files appear whole or not at all: each is written under a ``.part`` name
    and renamed, the replay buffer before the model, so a run killed mid-write still has a complete newest
    checkpoint (the one before) and a model zip is only ever beside a complete buffer. Same arguments and
    file names as SB3's (``rl_model_<steps>_steps.zip``, ``rl_model_replay_buffer_<steps>_steps.pkl``).

    :param keep_buffers: keep only the newest this many replay buffers (a 1M-transition buffer is 2.4 GB);
        None keeps all. Model checkpoints are all kept.
    :param on_save: called with the model after each checkpoint (the harness updates the run's manifest).
    """

    def __init__(self, *args, keep_buffers: int | None = None, on_save=None, **kwargs):
        super().__init__(*args, **kwargs)
        self.keep_buffers, self.on_save = keep_buffers, on_save
        self._buffers: list[str] = []

    def _init_callback(self) -> None:
        super()._init_callback()
        import re

        # buffers left by an earlier segment of a resumed run count towards keep_buffers too
        found = []
        for path in glob.glob(os.path.join(self.save_path, f"{self.name_prefix}_replay_buffer_*_steps.pkl")):
            m = re.search(r"_(\d+)_steps\.pkl$", path)
            if m:
                found.append((int(m.group(1)), path))
        self._buffers = [p for _, p in sorted(found)]

    def _on_step(self) -> bool:
        if not crossed(self.model, self.save_freq):
            return True
        self.save_now()
        return True

    def save_now(self) -> str:
        """Write a checkpoint (and its replay buffer) at the model's current step; returns the model's path."""
        self.num_timesteps = self.model.num_timesteps  # the name says the step the files hold
        for stale in glob.glob(os.path.join(self.save_path, "*.part")):  # a write a stop interrupted
            os.remove(stale)
        buffer = getattr(self.model, "replay_buffer", None)
        if self.save_replay_buffer and buffer is not None:
            path = self._checkpoint_path("replay_buffer_", extension="pkl")
            write_whole(path, self.model.save_replay_buffer)
            if path not in self._buffers:  # a resume rewrites the buffer a kill left without its model
                self._buffers.append(path)
        vec_normalize = self.model.get_vec_normalize_env() if self.save_vecnormalize else None
        if vec_normalize is not None:
            write_whole(self._checkpoint_path("vecnormalize_", extension="pkl"), vec_normalize.save)
        path = self._checkpoint_path(extension="zip")
        write_whole(path, self.model.save)
        if self.keep_buffers is not None:  # only after the new checkpoint is complete
            while len(self._buffers) > self.keep_buffers:
                old = self._buffers.pop(0)
                if os.path.exists(old):
                    os.remove(old)
        if self.on_save is not None:
            self.on_save(self.model)
        if self.verbose >= 1:
            print(f"Saving model checkpoint to {path}")
        return path


class ValidationCallback(BaseCallback):
    """Model selection that never touches the test worlds: every ``eval_freq`` calls (vector steps), run the
    model on the validation worlds (maac_sb3/common/seeds.py) of the test world, keep the best.

    Each evaluation runs one episode of the world it is given (the test world: 1000 steps) per validation seed,
    acting by argmax (``deterministic``), and measures the resources collected by the episode's end. It logs
    ``validation/collected`` (mean), ``validation/collected_ci95`` and ``validation/best`` to TensorBoard,
    appends a row to ``<save_path>/validation.csv`` and saves the model as ``<save_path>/best_model.zip``
    (what ``evaluate --load-best`` and ``enjoy --load-best`` load) whenever the mean beats every earlier one.
    A resumed run reads its ``validation.csv`` back, so the best of all its segments is kept.

    :param config: the world to validate in (the test world: maac_sb3.common.evaluation.test_world_kwargs)
    :param eval_freq: callback calls (vector steps) between evaluations
    :param seeds: validation world seeds (default ``seeds.validation_seeds()``)
    :param save_path: the run folder (None: log only)
    """

    FIELDS = ("timesteps", "collected", "collected_ci95", "best", "seconds")

    def __init__(self, config, eval_freq: int, seeds=None, save_path: str | None = None,
                 deterministic: bool = True, verbose: int = 1):
        super().__init__(verbose)
        from maac_sb3.common.seeds import validation_seeds

        self.config, self.eval_freq, self.save_path = config, int(eval_freq), save_path
        self.seeds = np.asarray(validation_seeds() if seeds is None else seeds)
        self.deterministic = deterministic
        self.best = -np.inf

    @property
    def csv_path(self) -> str | None:
        return os.path.join(self.save_path, "validation.csv") if self.save_path else None

    def _init_callback(self) -> None:
        import csv

        if self.csv_path and os.path.exists(self.csv_path):  # a resumed run: the best of earlier segments stands
            with open(self.csv_path, newline="") as f:
                rows = list(csv.DictReader(f))
            # rows past the step this segment resumes from belong to a stretch that was lost (a kill after the
            # last checkpoint): drop them
            kept = [r for r in rows if int(r["timesteps"]) <= self.model.num_timesteps]
            if len(kept) < len(rows):
                with open(self.csv_path, "w", newline="") as f:
                    writer = csv.DictWriter(f, fieldnames=list(self.FIELDS))
                    writer.writeheader()
                    writer.writerows({k: r[k] for k in self.FIELDS} for r in kept)
            self.best = max([float(r["collected"]) for r in kept], default=-np.inf)

    def _on_step(self) -> bool:
        if self.eval_freq <= 0 or not crossed(self.model, self.eval_freq):
            return True
        self.validate()
        return True

    def validate(self) -> float:
        import csv
        import time

        from maac_sb3.common.evaluation import mean_ci, run_episodes

        start = time.perf_counter()
        res = run_episodes(self.model, self.seeds, config=self.config, deterministic=self.deterministic)
        mean, half = mean_ci(res.collected)
        improved = mean > self.best
        if improved:
            self.best = mean
            if self.save_path:  # (after a lost stretch, a best model from it may stand until this one beats it)
                write_whole(os.path.join(self.save_path, "best_model.zip"), self.model.save)
        seconds = time.perf_counter() - start
        self.logger.record("validation/collected", mean)
        self.logger.record("validation/collected_ci95", half)
        self.logger.record("validation/best", self.best)
        if self.csv_path:
            new = not os.path.exists(self.csv_path)
            with open(self.csv_path, "a", newline="") as f:
                writer = csv.writer(f)
                if new:
                    writer.writerow(self.FIELDS)
                writer.writerow([self.num_timesteps, round(mean, 3), round(half, 3), round(self.best, 3),
                                 round(seconds, 2)])
        if self.verbose >= 1:
            print(f"Validation at {self.num_timesteps} transitions: {mean:.1f} ± {half:.1f} collected by step "
                  f"{self.config.max_steps} on {len(self.seeds)} validation worlds"
                  + (" (new best, saved best_model.zip)" if improved and self.save_path else f"; best {self.best:.1f}"))
        return mean


class StopOnSignal(BaseCallback):
    """Ends ``learn`` at the next vector step once ``stop.signum`` is set (maac_sb3.train.GracefulStop): the
    update round in progress finishes, and the run is saved in a consistent state."""

    def __init__(self, stop, verbose: int = 0):
        super().__init__(verbose)
        self.stop = stop

    def _on_step(self) -> bool:
        return self.stop.signum is None
