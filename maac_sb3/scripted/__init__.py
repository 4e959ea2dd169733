"""Scripted swarm foragers as SB3-style models: CPFA (with its optuna GA) and DDSA."""

from .base import ParameterError, ScriptedController, ScriptedModelError
from .cpfa import CPFA, PRESETS, CPFAParams, poisson_cdf
from .ddsa import DDSA
from ..common.evaluation import EpisodeResults, run_episodes

__all__ = ["CPFA", "CPFAParams", "PRESETS", "DDSA", "ScriptedController", "ScriptedModelError", "ParameterError",
           "EpisodeResults", "run_episodes", "poisson_cdf"]
