"""Kept for old imports: the harness lives in ``maac_sb3.harness`` (one module per job: algorithms, errors, envs,
ppo, zoo_scripted, samplers, experiment, runs).

``from maac_sb3.zoo import X`` and ``zoo.X`` keep working for every name this module had; new code imports from
``maac_sb3.harness``. Monkeypatching a name here changes nothing: patch it where it is looked up (its harness
module).
"""

from __future__ import annotations

from maac_sb3.common.machine import machine  # noqa: F401
from maac_sb3.common.vec_env import ForagingVecEnv, config_for  # noqa: F401
from maac_sb3.harness.algorithms import ALGORITHMS as _TABLE
from maac_sb3.harness.envs import check_env_id, harness_env_kwargs, keep_monitor_rows, make_venv  # noqa: F401
from maac_sb3.harness.errors import HarnessError, user_errors  # noqa: F401
from maac_sb3.harness.experiment import ZOO_KEYS, ForagingExperimentManager, constructor_arguments  # noqa: F401
from maac_sb3.harness.ppo import MarkTimeLimits, SharedPolicy, _terminal_infos_parallel_env, ppo_venv  # noqa: F401
from maac_sb3.harness.runs import (_model_data, check_model_fits, checkpoint_buffer, evaluation_env_kwargs,  # noqa: F401
                                   find_model, latest_checkpoint, load_for_predict, model_algorithm, model_world,
                                   recorded_world, run_folder_env, trained_env_kwargs, trained_world, training_world,
                                   write_manifest)
from maac_sb3.harness.samplers import (EXTRA_SAMPLERS, ZOO_SAMPLERS, convert_maac_params, create_sampler,  # noqa: F401
                                       register, sample_maac_params)
from maac_sb3.harness.zoo_scripted import ZooCPFA, ZooDDSA, _ZooScripted  # noqa: F401

ALGORITHMS = tuple(_TABLE)  # the names, as this module had them
SCRIPTED = tuple(name for name, a in _TABLE.items() if a.scripted)

# the classes by name, and the names this module imported: loaded on first use (PEP 562)
_LAZY = {"ZOO_CLASSES": lambda: {name: a.zoo_class for name, a in _TABLE.items()},
         "MODEL_CLASSES": lambda: {name: a.model_class for name, a in _TABLE.items()}}
_IMPORTED = {"MAAC": "maac_sb3.maac", "CPFA": "maac_sb3.scripted", "DDSA": "maac_sb3.scripted",
             "PPO": "stable_baselines3", "ENV_IDS": "mpe_foraging", "ForagingConfig": "mpe_foraging",
             "test_world_kwargs": "maac_sb3.common.evaluation"}


def __getattr__(name: str):
    if name in _LAZY:
        value = _LAZY[name]()
    elif name in _IMPORTED:
        import importlib

        value = getattr(importlib.import_module(_IMPORTED[name]), name)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value
