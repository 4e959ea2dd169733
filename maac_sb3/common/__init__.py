from .contract import EnvContractError, check_spaces
from .pettingzoo import PettingZooVecEnv
from .vec_env import ForagingVecEnv, config_for

__all__ = ["EnvContractError", "ForagingVecEnv", "PettingZooVecEnv", "check_spaces", "config_for"]
