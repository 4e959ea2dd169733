"""mpe_foraging: a batched central-place foraging world in metres and steps (numpy + numba).

Importing this package registers the gymnasium ids ``ForagingRandom-v0``, ``ForagingSemiClustered-v0``,
``ForagingClustered-v0`` and ``ForagingRandomBlocks-v0``; ``gym.make("mpe_foraging:<id>")`` imports it first.
It depends on numpy, numba, gymnasium and pettingzoo only: never on SB3 or torch.
"""

from .config import ConfigError, ForagingConfig, make_config
from .core import ActionError, ForagingWorld, StepResult, WorldState
from .layouts import LayoutError
from .lookup import config_for, world_of, world_record
from .observation import ObservationLayout
from .registration import ENV_IDS, register_envs

register_envs()

__all__ = ["ForagingConfig", "make_config", "ConfigError", "ActionError", "LayoutError", "ForagingWorld",
           "WorldState", "StepResult", "ObservationLayout", "ENV_IDS", "register_envs", "config_for", "world_of",
           "world_record"]
__version__ = "0.1.0"
