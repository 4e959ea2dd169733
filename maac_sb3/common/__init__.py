"""Shared pieces: the SB3 VecEnvs, the env contract, evaluation, callbacks, seeds, the machine description.

The names below load on first use (PEP 562), so ``maac_sb3.common.evaluation`` and the other numpy-only
modules can be imported without Stable-Baselines3 (and torch) coming along.
"""

import importlib

_EXPORTS = {
    "EnvContractError": "maac_sb3.common.contract",
    "check_spaces": "maac_sb3.common.contract",
    "PettingZooVecEnv": "maac_sb3.common.pettingzoo",
    "ForagingVecEnv": "maac_sb3.common.vec_env",
    "config_for": "mpe_foraging.lookup",  # also maac_sb3.common.vec_env.config_for, the same function
}

__all__ = ["EnvContractError", "ForagingVecEnv", "PettingZooVecEnv", "check_spaces", "config_for"]


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
