"""Every world-seed range the project uses, in one place. Training, validation and test worlds never overlap.

* **training**: a run started with ``--seed s`` and n envs trains in worlds seeded s .. s + n - 1, each world
  drawing its later layouts from its own generator. Training seeds stay below :data:`TEST_SEEDS`' start.
* **validation** (:data:`VALIDATION_SEEDS`): model selection, early stopping and choosing presets
  (:class:`maac_sb3.common.callbacks.ValidationCallback`, the ablation grid's "best on validation").
* **test** (:data:`TEST_SEEDS`, 1000..1019): published numbers only (README, docs/results.md, the paper's
  experiments). ``python -m maac_sb3.evaluate`` starts there by default, so what it prints is comparable with
  the published tables; nothing is ever selected on them.
* **the zoo's EvalCallback** (PPO): worlds ``seed + EVAL_CALLBACK_OFFSET + i``.
* **sanity benchmarks** (benchmarks/baselines.py): :data:`BENCHMARK_SEED` onwards; they choose nothing.
* **CPFA's genetic search** draws its fitness worlds per generation from ``SeedSequence([study_seed, generation])``
  over the uint32 range (maac_sb3/scripted/tuning.py); a whole default study (20 generations x 8 worlds) meets
  one of the 30 validation and test seeds with probability below 1e-6.
"""

from __future__ import annotations

import numpy as np

TEST_SEED = 1000
TEST_EPISODES = 20
TEST_SEEDS = np.arange(TEST_SEED, TEST_SEED + TEST_EPISODES)
MAX_TRAINING_SEED = TEST_SEED - 1  # a run's world seeds s .. s + n_envs - 1 must stay below the test seeds
VALIDATION_SEED = 20_000
VALIDATION_EPISODES = 10
VALIDATION_SEEDS = np.arange(VALIDATION_SEED, VALIDATION_SEED + VALIDATION_EPISODES)
EVAL_CALLBACK_OFFSET = 10_000
BENCHMARK_SEED = 10_000


def validation_seeds(episodes: int = VALIDATION_EPISODES) -> np.ndarray:
    """The first ``episodes`` validation world seeds (at most 1000: the range ends where nothing else starts)."""
    if not 1 <= episodes <= 1000:
        raise ValueError(f"validation episodes={episodes} is not allowed: 1..1000")
    return np.arange(VALIDATION_SEED, VALIDATION_SEED + episodes)


def check_training_seed(seed: int | None, n_envs: int) -> None:
    """A training run's worlds must not reach the test or validation seeds."""
    if seed is not None and seed + n_envs - 1 > MAX_TRAINING_SEED:
        raise ValueError(f"--seed {seed} with {n_envs} envs trains in worlds {seed}..{seed + n_envs - 1}, which "
                         f"reach the test worlds ({TEST_SEEDS[0]}..{TEST_SEEDS[-1]}); use a seed below "
                         f"{MAX_TRAINING_SEED - n_envs + 2}")
