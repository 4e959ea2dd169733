"""maac-sb3: MAAC, CPFA and DDSA for central-place foraging swarms, as a Stable-Baselines3 plugin.

Importing it registers the foraging gymnasium ids (through ``mpe_foraging``). The model classes load on first
use (PEP 562): ``from maac_sb3 import MAAC`` brings torch and SB3, while ``import maac_sb3.scripted`` (the
numpy-only CPFA and DDSA) brings neither.
"""

from maac_sb3._lazy import lazy_exports

import mpe_foraging  # noqa: F401  (registers the gymnasium ids)

__version__ = "0.1.0"

_EXPORTS = {
    "MAAC": "maac_sb3.maac",
    "MAACPolicy": "maac_sb3.maac",
    "MAACReplayBuffer": "maac_sb3.maac",
    "CPFA": "maac_sb3.scripted",
    "DDSA": "maac_sb3.scripted",
}

__all__ = ["CPFA", "DDSA", "MAAC", "MAACPolicy", "MAACReplayBuffer"]


#: the subpackages an earlier, eager ``__init__`` loaded: ``maac_sb3.maac`` etc. still work after ``import maac_sb3``
_SUBPACKAGES = ("common", "maac", "scripted")


__getattr__, __dir__ = lazy_exports(globals(), _EXPORTS, _SUBPACKAGES)
