"""Scripted swarm foragers as SB3-style models: CPFA (with its optuna GA) and DDSA; and the reactive forager.

numpy only at import: the GA (:mod:`maac_sb3.scripted.tuning`, optuna) loads when ``CPFA.learn`` runs, and SB3
(torch) when ``learn`` or an evaluation builds a ForagingVecEnv, or a logger is asked for.
"""

from .base import ParameterError, ScriptedController, ScriptedModelError
from .cpfa import CPFA, PRESETS, CPFAParams, poisson_cdf
from .ddsa import DDSA
from .reactive import Lookahead, Reactive
from ..common.evaluation import EpisodeResults, run_episodes

__all__ = ["CPFA", "CPFAParams", "PRESETS", "DDSA", "Reactive", "Lookahead", "ScriptedController", "ScriptedModelError",
           "ParameterError", "EpisodeResults", "run_episodes", "poisson_cdf"]
