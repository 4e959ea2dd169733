"""Hyperparameter search: MAAC's sampler for ``-optimize``, ``--sampler nsgaii | cmaes | gp`` beside the zoo's
random/tpe/auto (docs/reference.md §4.2, P4), and ``register()``, which puts our algorithms and samplers into
rl_zoo3's dicts."""

from __future__ import annotations

from typing import Any

import optuna

from maac_sb3.harness.algorithms import ALGORITHMS, resolve
from maac_sb3.harness.errors import HarnessError

ZOO_SAMPLERS = ("random", "tpe", "auto")
EXTRA_SAMPLERS = ("nsgaii", "cmaes", "gp")


def sample_maac_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """The zoo sampler for ``-optimize --algo maac``: the knobs the reference exposes."""
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "critic_learning_rate": trial.suggest_float("critic_learning_rate", 1e-4, 3e-3, log=True),
        "tau": trial.suggest_float("tau", 1e-4, 2e-2, log=True),
        "gamma": trial.suggest_categorical("gamma", [0.95, 0.98, 0.99, 0.995]),
        "reward_scale": trial.suggest_float("reward_scale", 10.0, 300.0, log=True),
        "batch_size": trial.suggest_categorical("batch_size", [256, 512, 1024]),
        "gradient_steps": trial.suggest_categorical("gradient_steps", [1, 2, 4, 8]),
    }


def convert_maac_params(params: dict[str, Any]) -> dict[str, Any]:
    """A study's trial parameters as MAAC keywords (``--trial-id``): the names are the same."""
    return dict(params)


def create_sampler(method: str, seed: int | None, n_startup_trials: int = 10) -> optuna.samplers.BaseSampler:
    if method == "nsgaii":
        return optuna.samplers.NSGAIISampler(seed=seed)
    if method == "cmaes":
        return optuna.samplers.CmaEsSampler(seed=seed, n_startup_trials=n_startup_trials, restart_strategy=None)
    if method == "gp":
        return optuna.samplers.GPSampler(seed=seed, n_startup_trials=n_startup_trials)
    raise HarnessError(f"--sampler {method} is not allowed; valid: {', '.join(ZOO_SAMPLERS + EXTRA_SAMPLERS)}")


def register() -> None:
    """Put our algorithms (each row's zoo class) and samplers into rl_zoo3's dicts (the same objects train/enjoy
    look up)."""
    import rl_zoo3.hyperparams_opt as zoo_hpo
    import rl_zoo3.utils as zoo_utils

    zoo_utils.ALGOS.update({name: a.zoo_class for name, a in ALGORITHMS.items()})
    for name, a in ALGORITHMS.items():
        if a.sampler is not None:
            zoo_hpo.HYPERPARAMS_SAMPLER[name] = resolve(a.sampler)
        if a.converter is not None:
            zoo_hpo.HYPERPARAMS_CONVERTER[name] = resolve(a.converter)
