"""maac-sb3: MAAC, CPFA and DDSA for central-place foraging swarms, as a Stable-Baselines3 plugin.

Importing it registers the foraging gymnasium ids (through ``mpe_foraging``).
"""

import mpe_foraging  # noqa: F401  (registers the gymnasium ids)
from maac_sb3.maac import MAAC, MAACPolicy, MAACReplayBuffer
from maac_sb3.scripted import CPFA, DDSA

__version__ = "0.1.0"

__all__ = ["CPFA", "DDSA", "MAAC", "MAACPolicy", "MAACReplayBuffer"]
