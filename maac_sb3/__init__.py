"""maac-sb3: MAAC, CPFA and DDSA for central-place foraging swarms, as a Stable-Baselines3 plugin.

Importing it registers the foraging gymnasium ids (through ``mpe_foraging``). The model classes load on first
use (PEP 562): ``from maac_sb3 import MAAC`` brings torch and SB3, while ``import maac_sb3.scripted`` (the
numpy-only CPFA and DDSA) brings neither.
"""

import importlib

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


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    if name in _SUBPACKAGES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
