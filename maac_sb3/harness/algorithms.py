"""Our algorithms, one row each: what the harness does differently for each is a field here, not a branch.

The classes and functions a row names are ``"module:name"`` strings, imported on first use, so importing this
table loads neither torch nor optuna.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, fields

from maac_sb3.harness.errors import HarnessError
from mpe_foraging import ForagingConfig


def resolve(target: str):
    """The object a ``"module:name"`` string names (imported on first use)."""
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


@dataclass(frozen=True)
class Algorithm:
    """One algorithm of the harness (``--algo``)."""

    name: str
    model: str  # the class that loads and predicts (evaluate, enjoy), whose constructor arguments the YAML may set
    zoo: str  # the class rl_zoo3.utils.ALGOS gets (train, -i, --resume)
    env: str  # its env factory, (env_id, n_envs, seed=None, **env_kwargs) -> VecEnv with ``config``
    hyperparams: str  # its YAML in maac_sb3/hyperparams/
    scripted: bool = False  # a hand-written controller: no network (the zoo's policy None), its load checks the file
    # the action mode it acts in (None: the world's, any). One other than the world's default is set in its env
    # kwargs (harness_env_kwargs); the default one is checked where its world is built (the PPO view)
    action_mode: str | None = None
    parameter_sharing: bool = False  # one VecEnv slot per agent, one policy for all: its model sees one agent
    replay_buffer: bool = False  # checkpoints save the replay buffer with the model (a resume loses nothing)
    validation: bool = False  # --eval-freq runs the validation worlds (ValidationCallback) instead of EvalCallback
    sb3_loop: bool = False  # SB3's learning loop: a signal stops it at a step boundary (StopOnSignal)
    storage: bool = False  # --storage/--study-name outside -optimize are its own search's (CPFA's GA)
    sampler: str | None = None  # the zoo's hyperparameter sampler for -optimize
    converter: str | None = None  # a trial's parameters as its keywords (--trial-id)

    @property
    def model_class(self) -> type:
        return resolve(self.model)

    @property
    def zoo_class(self) -> type:
        return resolve(self.zoo)

    @property
    def make_env(self):
        return resolve(self.env)


_FORAGING = "maac_sb3.harness.envs:foraging_venv"
_SAMPLERS = "maac_sb3.harness.samplers"

ALGORITHMS: dict[str, Algorithm] = {a.name: a for a in (
    Algorithm("maac", "maac_sb3.maac:MAAC", "maac_sb3.maac:MAAC", _FORAGING, "maac.yml", replay_buffer=True,
              validation=True, sb3_loop=True, sampler=f"{_SAMPLERS}:sample_maac_params",
              converter=f"{_SAMPLERS}:convert_maac_params"),
    Algorithm("cpfa", "maac_sb3.scripted:CPFA", "maac_sb3.harness.zoo_scripted:ZooCPFA", _FORAGING, "cpfa.yml",
              scripted=True, action_mode="velocity", storage=True),
    Algorithm("ddsa", "maac_sb3.scripted:DDSA", "maac_sb3.harness.zoo_scripted:ZooDDSA", _FORAGING, "ddsa.yml",
              scripted=True, action_mode="velocity"),
    Algorithm("ppo", "stable_baselines3:PPO", "stable_baselines3:PPO", "maac_sb3.harness.ppo:ppo_venv", "ppo.yml",
              action_mode="discrete", parameter_sharing=True, sb3_loop=True),
)}
NAMES: tuple[str, ...] = tuple(ALGORITHMS)  # the --algo choices, in the order messages list them

#: the world's own action mode (learned agents); an algorithm acting in another has it set in its env kwargs
DEFAULT_ACTION_MODE: str = next(f.default for f in fields(ForagingConfig) if f.name == "action_mode")


def get(name: str) -> Algorithm:
    """The row of ``--algo name``, else a HarnessError listing ours."""
    try:
        return ALGORITHMS[name]
    except KeyError:
        raise HarnessError(f"--algo {name} is not one of ours; valid: {', '.join(NAMES)}") from None
