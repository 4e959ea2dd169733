"""The harness behind ``maac_sb3.train``, ``evaluate`` and ``enjoy``: our algorithms inside RL Zoo.

rl_zoo3 is reused, not rewritten (docs/reference.md §4.1). One small module per job:

* ``algorithms``: the table of our algorithms (``ALGORITHMS``, ``get``): each one's classes, env factory,
  hyperparameter file and what the harness does differently for it;
* ``errors``: ``HarnessError`` and the exceptions the CLIs print in one line (``user_errors``);
* ``envs``: env ids, an algorithm's env kwargs, its VecEnv under ``VecMonitor`` (``make_venv``);
* ``ppo``: PPO's parameter-sharing view through SuperSuit and ``SharedPolicy``;
* ``zoo_scripted``: CPFA and DDSA with the zoo's constructor and ``load`` keywords;
* ``samplers``: MAAC's ``-optimize`` sampler, ``--sampler nsgaii | cmaes | gp``, ``register()``;
* ``experiment``: ``ForagingExperimentManager``, the zoo's ExperimentManager for our worlds;
* ``runs``: run folders: checkpoints, finding and loading a model, the world it trained in, the manifest.

The names below load on first use (PEP 562): ``maac_sb3.harness.runs`` and ``algorithms`` import neither torch
nor rl_zoo3.
"""

from maac_sb3._lazy import lazy_exports

_MODULES = {
    "algorithms": ("ALGORITHMS", "DEFAULT_ACTION_MODE", "NAMES", "Algorithm", "get", "resolve"),
    "errors": ("HarnessError", "user_errors"),
    "envs": ("check_action_mode", "check_env_id", "foraging_venv", "harness_env_kwargs", "keep_monitor_rows",
             "make_venv"),
    "ppo": ("MarkTimeLimits", "SharedPolicy", "ppo_venv"),
    "zoo_scripted": ("ZooCPFA", "ZooDDSA"),
    "samplers": ("EXTRA_SAMPLERS", "ZOO_SAMPLERS", "convert_maac_params", "create_sampler", "register",
                 "sample_maac_params"),
    "experiment": ("ZOO_KEYS", "ForagingExperimentManager", "constructor_arguments"),
    "runs": ("CHECKPOINT", "buffer_name", "check_model_fits", "checkpoint_buffer", "checkpoint_name",
             "checkpoint_steps", "checkpoints", "evaluation_env_kwargs", "find_model", "latest_checkpoint",
             "load_for_predict", "model_algorithm", "model_world", "recorded_world", "run_folder_env",
             "run_folder_name", "trained_env_kwargs", "trained_world", "training_world", "write_manifest"),
}
_EXPORTS = {name: f"{__name__}.{module}" for module, names in _MODULES.items() for name in names}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_exports(globals(), _EXPORTS)
