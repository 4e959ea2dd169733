"""Shared pieces: the SB3 VecEnvs, the env contract, evaluation, callbacks, seeds, the machine description.

The names below load on first use (PEP 562), so ``maac_sb3.common.evaluation`` and the other numpy-only
modules can be imported without Stable-Baselines3 (and torch) coming along.
"""

from maac_sb3._lazy import lazy_exports

_EXPORTS = {
    "EnvContractError": "maac_sb3.common.contract",
    "check_spaces": "maac_sb3.common.contract",
    "PettingZooVecEnv": "maac_sb3.common.pettingzoo",
    "ForagingVecEnv": "maac_sb3.common.vec_env",
    "config_for": "mpe_foraging.lookup",  # also maac_sb3.common.vec_env.config_for, the same function
}

__all__ = ["EnvContractError", "ForagingVecEnv", "PettingZooVecEnv", "check_spaces", "config_for"]


__getattr__, __dir__ = lazy_exports(globals(), _EXPORTS)
