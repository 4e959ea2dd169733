from .vec_env import ForagingVecEnv, config_for

__all__ = ["ForagingVecEnv", "config_for"]
