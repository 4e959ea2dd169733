"""Our algorithms inside RL Zoo: registration, the env factory, samplers and the experiment manager.

rl_zoo3 is reused, not rewritten (docs/reference.md §4.1): ``register()`` adds ``maac``, ``cpfa``,
``ddsa`` (and keeps the zoo's ``ppo``) to ``rl_zoo3.utils.ALGOS``, ``sample_maac_params`` to the zoo's samplers,
and ``ForagingExperimentManager`` replaces the zoo's ExperimentManager where our worlds need something else:

* envs: MAAC, CPFA and DDSA run on the batched ``ForagingVecEnv`` (the scripted ones in velocity mode); PPO is
  SB3 PPO with parameter sharing through SuperSuit on the PettingZoo view, with time-limit truncation marked;
  everything under ``VecMonitor``;
* callbacks: ``ForagingMetricsCallback`` for every algorithm; checkpoints keep the replay buffer;
* hyperparameters: an unknown YAML key names the algorithm's valid arguments; ``--env-kwargs`` is merged into
  the YAML's ``env_kwargs`` instead of replacing it; ``--storage``/``--study-name`` go to CPFA's GA;
* samplers: ``--sampler nsgaii | cmaes | gp`` beside the zoo's random/tpe/auto (docs/reference.md §4.2, P4);
* ``--resume RUN_DIR``: continue a killed run from its last checkpoint and replay buffer, to its budget.
"""

from __future__ import annotations

import dataclasses
import glob
import inspect
import os
import re
from typing import Any

import numpy as np
import optuna
import rl_zoo3.hyperparams_opt as zoo_hpo
import rl_zoo3.utils as zoo_utils
from rl_zoo3.exp_manager import ExperimentManager
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecMonitor

from maac_sb3.common.callbacks import (AtomicCheckpointCallback, ForagingMetricsCallback, StopOnSignal,
                                      ValidationCallback)
from maac_sb3.common.evaluation import test_world_kwargs
from maac_sb3.common.seeds import EVAL_CALLBACK_OFFSET, validation_seeds
from maac_sb3.common.vec_env import ForagingVecEnv, config_for
from maac_sb3.maac import MAAC
from maac_sb3.scripted import CPFA, DDSA
from mpe_foraging import ENV_IDS, ForagingConfig

ALGORITHMS = ("maac", "cpfa", "ddsa", "ppo")
SCRIPTED = ("cpfa", "ddsa")
ZOO_SAMPLERS = ("random", "tpe", "auto")
EXTRA_SAMPLERS = ("nsgaii", "cmaes", "gp")
# keys the zoo consumes itself before the rest reaches the algorithm's constructor, and that our envs honour
# (normalize, env/vec-env wrappers, frame stacking, monitor kwargs and action noise are refused: create_envs
# builds the batched worlds itself and would silently ignore them)
ZOO_KEYS = {"n_timesteps", "n_envs", "policy", "env_kwargs", "callback"}


class HarnessError(ValueError):
    """A bad flag, env id, YAML key or env kwarg; the message names it and lists what is allowed."""


def user_errors() -> tuple[type[Exception], ...]:
    """The exceptions that mean bad input or a machine's limit, not a bug: the CLIs print their message in one line
    (OSError: a read-only folder, a full disk, a missing file)."""
    from maac_sb3.common.contract import EnvContractError
    from maac_sb3.scripted.base import ParameterError, ScriptedModelError
    from mpe_foraging import ConfigError

    return HarnessError, ConfigError, EnvContractError, ScriptedModelError, ParameterError, OSError


# --- the scripted controllers as zoo algorithms ---------------------------------------------------------
class _ZooScripted:
    """Constructor and ``load`` with the zoo's keywords (``policy``, ``device``, ``tensorboard_log`` ...)."""

    _base: type

    def __init__(self, policy=None, env=None, device="auto", tensorboard_log=None, verbose=0, seed=None,
                 **kwargs):
        if "tensorboard_log" in inspect.signature(super().__init__).parameters:
            kwargs.update(tensorboard_log=tensorboard_log, verbose=verbose)
        super().__init__(env, seed=seed, **kwargs)
        self.tensorboard_log, self.verbose = tensorboard_log, verbose

    @classmethod
    def load(cls, path, env=None, device="auto", seed=None, tensorboard_log=None, verbose=0, **kwargs):
        for zoo_only in ("policy", "policy_kwargs"):
            kwargs.pop(zoo_only, None)
        model = cls._base.load(path, env=env, **kwargs)
        model.__class__ = cls
        model.tensorboard_log, model.verbose = tensorboard_log, verbose
        return model


class ZooCPFA(_ZooScripted, CPFA):
    _base = CPFA


class ZooDDSA(_ZooScripted, DDSA):
    _base = DDSA


ZOO_CLASSES = {"maac": MAAC, "cpfa": ZooCPFA, "ddsa": ZooDDSA, "ppo": PPO}
MODEL_CLASSES = {"maac": MAAC, "cpfa": CPFA, "ddsa": DDSA, "ppo": PPO}


# --- PPO's parameter-sharing view ----------------------------------------------------------------------
class MarkTimeLimits(VecEnvWrapper):
    """SuperSuit's SB3 wrapper never sets ``TimeLimit.truncated`` (docs/reference.md §4.2, P7): mark every agent
    slot whose world hit ``max_steps`` with resources left, so PPO bootstraps there instead of treating it as an
    end."""

    def __init__(self, venv: VecEnv, max_steps: int, n_resources: int):
        super().__init__(venv)
        self.max_steps, self.n_resources = max_steps, n_resources
        self._seed: int | None = None

    def seed(self, seed: int | None = None):
        """SuperSuit's SB3 wrapper cannot seed; its inner ConcatVecEnv seeds world i with seed + i at reset."""
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def reset(self):
        if self._seed is None:
            return self.venv.reset()
        obs, self.venv.reset_infos = self.venv.venv.reset(seed=self._seed)
        self._seed = None
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            info = infos[i]
            info["TimeLimit.truncated"] = bool(info.get("step", 0) >= self.max_steps
                                               and info.get("collected", 0) < self.n_resources)
        return obs, rewards, dones.astype(bool), infos


def _terminal_infos_parallel_env():
    from mpe_foraging.parallel_env import ForagingParallelEnv

    class TerminalInfosParallelEnv(ForagingParallelEnv):
        """SuperSuit merges the reset infos over the finished step's (``{**info, **reset_info}``), which would
        replace the episode's final metrics with the new episode's zeros: reset with empty infos instead."""

        def reset(self, seed=None, options=None):
            obs, _ = super().reset(seed=seed, options=options)
            return obs, {a: {} for a in self.agents}

    return TerminalInfosParallelEnv


def ppo_venv(env_id: str, n_envs: int, seed: int | None = None, **env_kwargs) -> VecEnv:
    """``n_envs`` foraging worlds as ``n_envs * n_agents`` parameter-sharing PPO slots (SuperSuit)."""
    import supersuit as ss

    config = config_for(env_id, **env_kwargs)
    if config.action_mode != "discrete":
        raise HarnessError(f"env kwarg action_mode={config.action_mode!r} is not allowed for ppo: it needs "
                           "'discrete' actions")
    par_env = _terminal_infos_parallel_env()(config=config)
    venv = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(par_env), n_envs, num_cpus=0,
                                 base_class="stable_baselines3")
    venv = MarkTimeLimits(venv, config.max_steps, config.n_resources)
    venv.seed(seed)
    venv.config = config  # for the harness (not the policy)
    return venv


class SharedPolicy:
    """A parameter-sharing PPO model driven like a joint-action model: ``predict`` takes ``(B, N, D)``
    observations and returns ``(B, N)`` actions, so the evaluation harness runs it on ``ForagingVecEnv``."""

    def __init__(self, model: PPO):
        self.model = model

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation)
        flat, _ = self.model.predict(obs.reshape(-1, obs.shape[-1]), deterministic=deterministic)
        return np.asarray(flat).reshape(obs.shape[:-1]), state


# --- env factory -------------------------------------------------------------------------------------
def check_env_id(env_id: str) -> str:
    name = env_id.split(":", 1)[-1]
    if name not in ENV_IDS:
        raise HarnessError(f"--env {env_id} is not one of our worlds; valid ids: {', '.join(ENV_IDS)}")
    return name


def harness_env_kwargs(algo: str, env_kwargs: dict | None) -> dict:
    """The env kwargs an algorithm runs with: the scripted controllers command velocities."""
    kwargs = dict(env_kwargs or {})
    if algo in SCRIPTED:
        if kwargs.get("action_mode", "velocity") != "velocity":
            raise HarnessError(f"env kwarg action_mode={kwargs['action_mode']!r} is not allowed for {algo}: it "
                               "commands velocities ('velocity')")
        kwargs["action_mode"] = "velocity"
    return kwargs


def make_venv(algo: str, env_id: str, n_envs: int, seed: int | None = None, env_kwargs: dict | None = None,
              monitor_file: str | None = None, append_monitor: bool = False) -> VecEnv:
    """The training/evaluation VecEnv of ``algo`` on ``env_id``, under VecMonitor (``append_monitor``: keep the rows
    an earlier segment of the run wrote to ``monitor_file``)."""
    kwargs = harness_env_kwargs(algo, env_kwargs)
    if algo == "ppo":
        venv = ppo_venv(env_id, n_envs, seed, **kwargs)
    else:
        venv = ForagingVecEnv(n_envs, env_id, seed=seed, **kwargs)
    earlier = None  # a resumed run's monitor.csv, as its earlier segments left it (VecMonitor truncates it)
    if append_monitor and monitor_file is not None and os.path.isfile(monitor_file):
        with open(monitor_file, "rb") as f:
            earlier = f.read()
    monitored = VecMonitor(venv, filename=monitor_file)
    if earlier:
        keep_monitor_rows(monitored, earlier)
    monitored.config = venv.config
    return monitored


def keep_monitor_rows(monitored: VecMonitor, earlier: bytes) -> None:
    """A resumed run's monitor.csv keeps the rows of its earlier segments: they are put back and the new segment's
    rows appended, their time column ``t`` counted from the first segment's start (the file's header line)."""
    import json

    from stable_baselines3.common.monitor import ResultsWriter

    path = monitored.results_writer.file_handler.name
    monitored.results_writer.close()
    with open(path, "wb") as f:
        f.write(earlier if earlier.endswith(b"\n") else earlier + b"\n")
    monitored.results_writer = ResultsWriter(path, extra_keys=monitored.info_keywords, override_existing=False)
    try:
        monitored.t_start = float(json.loads(earlier.split(b"\n", 1)[0][1:])["t_start"])
    except (ValueError, KeyError, TypeError):
        pass  # no readable header: t counts from this segment's start


# --- hyperparameter search -----------------------------------------------------------------------------
def sample_maac_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """The zoo sampler for ``-optimize --algo maac``: the knobs the reference exposes."""
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "critic_learning_rate": trial.suggest_float("critic_learning_rate", 1e-4, 3e-3, log=True),
        "tau": trial.suggest_float("tau", 1e-4, 2e-2, log=True),
        "gamma": trial.suggest_categorical("gamma", [0.95, 0.98, 0.99, 0.995]),
        "reward_scale": trial.suggest_float("reward_scale", 10.0, 300.0, log=True),
        "batch_size": trial.suggest_categorical("batch_size", [256, 512, 1024]),
        "gradient_steps": trial.suggest_categorical("gradient_steps", [1, 2, 4, 8]),
    }


def convert_maac_params(params: dict[str, Any]) -> dict[str, Any]:
    """A study's trial parameters as MAAC keywords (``--trial-id``): the names are the same."""
    return dict(params)


def create_sampler(method: str, seed: int | None, n_startup_trials: int = 10) -> optuna.samplers.BaseSampler:
    if method == "nsgaii":
        return optuna.samplers.NSGAIISampler(seed=seed)
    if method == "cmaes":
        return optuna.samplers.CmaEsSampler(seed=seed, n_startup_trials=n_startup_trials, restart_strategy=None)
    if method == "gp":
        return optuna.samplers.GPSampler(seed=seed, n_startup_trials=n_startup_trials)
    raise HarnessError(f"--sampler {method} is not allowed; valid: {', '.join(ZOO_SAMPLERS + EXTRA_SAMPLERS)}")


def register() -> None:
    """Put our algorithms and samplers into rl_zoo3's dicts (the same objects train/enjoy look up)."""
    zoo_utils.ALGOS.update(maac=MAAC, cpfa=ZooCPFA, ddsa=ZooDDSA, ppo=PPO)
    zoo_hpo.HYPERPARAMS_SAMPLER["maac"] = sample_maac_params
    zoo_hpo.HYPERPARAMS_CONVERTER["maac"] = convert_maac_params


def constructor_arguments(algo: str) -> set[str]:
    """Keyword arguments the algorithm's constructor accepts (through its class hierarchy)."""
    names: set[str] = set()
    for klass in MODEL_CLASSES[algo].__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        params = inspect.signature(init).parameters.values()
        names |= {p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
        if not any(p.kind == p.VAR_KEYWORD for p in params):
            break
    return names - {"self", "env", "_init_setup_model"}


def checkpoint_buffer(model_path: str) -> str | None:
    """The replay buffer saved with a model: ``rl_model_replay_buffer_<N>_steps.pkl`` beside a checkpoint
    ``rl_model_<N>_steps.zip``, else the zoo's ``replay_buffer.pkl`` in the same folder, else None."""
    folder, name = os.path.split(model_path)
    m = re.fullmatch(r"(.*)_(\d+)_steps\.zip", name)
    candidates = [os.path.join(folder, f"{m.group(1)}_replay_buffer_{m.group(2)}_steps.pkl")] if m else []
    candidates.append(os.path.join(folder, "replay_buffer.pkl"))
    return next((c for c in candidates if os.path.exists(c)), None)


def latest_checkpoint(run_dir: str, flag: str = "--resume") -> tuple[str, str | None]:
    """The newest ``rl_model_<steps>_steps.zip`` of a run folder and its replay buffer (or None)."""
    found = [(int(m.group(1)), p) for p in glob.glob(os.path.join(run_dir, "rl_model_*_steps.zip"))
             if (m := re.search(r"rl_model_(\d+)_steps\.zip$", p))]
    if not found:
        raise HarnessError(f"{flag} {run_dir}: no checkpoint rl_model_<steps>_steps.zip there (train with "
                           "--save-freq N to write them)")
    steps, path = max(found)
    return path, checkpoint_buffer(path)


class ForagingExperimentManager(ExperimentManager):
    """rl_zoo3's ExperimentManager with our envs, callbacks, checks, samplers and resume (module docstring)."""

    extra_sampler: str | None = None  # set by maac_sb3.train when --sampler names one the zoo lacks
    resume_dir: str | None = None  # set by maac_sb3.train for --resume

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.env_id = check_env_id(self.env_name.gym_id)
        if self.resume_dir is not None:
            self.trained_agent, self._resume_buffer = latest_checkpoint(self.resume_dir)
            self.continue_training = True
            self.save_path = self.resume_dir.rstrip("/")
            self.params_path = os.path.join(self.save_path, self.env_name)

    # --- hyperparameters ---------------------------------------------------------------------------
    def read_hyperparameters(self):
        if self.resume_dir is not None:  # the run's own hyperparameters, as it saved them
            import yaml

            with open(os.path.join(self.params_path, "config.yml")) as f:
                saved = dict(yaml.load(f, Loader=yaml.UnsafeLoader))
            self.env_kwargs = recorded_world(self.save_path, self.env_id, self.algo,
                                             dict(saved.get("env_kwargs") or {}), self.trained_agent)
            self.eval_env_kwargs = test_world_kwargs(self.env_kwargs)
            print(f"Resuming with the run's hyperparameters: {saved}")
            return {**saved, "env_kwargs": self.env_kwargs}, saved
        cli_env_kwargs = dict(self.env_kwargs)
        self.env_kwargs = {}  # merge below instead of the zoo's wholesale replacement
        hyperparams, saved = super().read_hyperparameters()
        merged = {**(hyperparams.get("env_kwargs") or {}), **cli_env_kwargs}
        hyperparams["env_kwargs"] = saved["env_kwargs"] = merged
        if self._eval_env_kwargs_args is None:  # evaluation and validation run in the test world
            self.eval_env_kwargs = test_world_kwargs(merged)
        unknown = sorted(set(hyperparams) - ZOO_KEYS - constructor_arguments(self.algo))
        if unknown:
            valid = sorted(constructor_arguments(self.algo) | ZOO_KEYS)
            raise HarnessError(f"hyperparameter {unknown[0]!r} (from {self.config} or -params) is not a "
                               f"{self.algo} argument; valid keys: {', '.join(valid)}")
        config_for(self.env_id, **harness_env_kwargs(self.algo, merged))  # bad env kwargs fail here, named
        if self.algo == "cpfa" and self.storage is not None and not self.optimize_hyperparameters:
            hyperparams["storage"] = self.storage  # the GA's study (resumable, shareable)
            if self.study_name is not None:
                hyperparams["study_name"] = self.study_name
        return hyperparams, saved

    # --- envs and callbacks --------------------------------------------------------------------------
    def create_envs(self, n_envs: int, eval_env: bool = False, no_log: bool = False) -> VecEnv:
        log_dir = None if eval_env or no_log else self.save_path
        monitor = os.path.join(log_dir, "monitor.csv") if log_dir else None
        kwargs = self.eval_env_kwargs if eval_env else self.env_kwargs
        seed = None if self.seed is None else self.seed + (EVAL_CALLBACK_OFFSET if eval_env else 0)
        return make_venv(self.algo, self.env_id, n_envs, seed, kwargs, monitor,
                         append_monitor=self.resume_dir is not None)

    def create_callbacks(self):
        super().create_callbacks()
        agents = config_for(self.env_id, **harness_env_kwargs(self.algo, self.env_kwargs)).n_agents
        for i, cb in enumerate(self.callbacks):  # whole files, with the replay buffer: a resume loses nothing
            if isinstance(cb, CheckpointCallback):
                self.callbacks[i] = AtomicCheckpointCallback(
                    save_freq=cb.save_freq, save_path=cb.save_path, name_prefix=cb.name_prefix, verbose=cb.verbose,
                    save_replay_buffer=self.algo == "maac", keep_buffers=2,
                    on_save=lambda model: write_manifest(self.save_path, self.algo, self.env_id, self.seed,
                                                         self.n_timesteps, model, self._started))
            elif isinstance(cb, EvalCallback) and self.algo == "maac":  # --eval-freq: validation worlds
                cb.eval_env.close()
                self.callbacks[i] = ValidationCallback(
                    config_for(self.env_id, **self.eval_env_kwargs), eval_freq=cb.eval_freq,
                    seeds=validation_seeds(self.n_eval_episodes), save_path=self.save_path, verbose=self.verbose)
        self.callbacks.append(ForagingMetricsCallback(agents_per_world=agents if self.algo == "ppo" else 1))
        if self.stop is not None and self.algo in ("maac", "ppo"):  # SB3 learning loops: stop at a step boundary
            self.callbacks.append(StopOnSignal(self.stop))
            self.stop.cooperative = True

    def _save_config(self, saved_hyperparams: dict[str, Any]) -> None:
        if self.resume_dir is None:  # a resumed run keeps the config, args and command it started with
            super()._save_config(saved_hyperparams)

    def _create_sampler(self, sampler_method: str):
        if self.extra_sampler is not None:
            return create_sampler(self.extra_sampler, self.seed, self.n_startup_trials)
        return super()._create_sampler(sampler_method)

    # --- the run's manifest ------------------------------------------------------------------------------
    stop = None  # maac_sb3.train.GracefulStop: set when the CLI handles SIGINT/SIGTERM

    def save_trained_model(self, model) -> None:
        super().save_trained_model(model)  # the small model first: a grace period may end before the buffer is out
        if self.stop is not None and self.stop.signum is not None:  # stopped by a signal: a resumable checkpoint
            for cb in self.callbacks:
                if isinstance(cb, AtomicCheckpointCallback) and getattr(cb, "model", None) is not None:
                    cb.save_now()
        write_manifest(self.save_path, self.algo, self.env_id, self.seed, self.n_timesteps, model,
                       getattr(self, "_started", None))

    def setup_experiment(self):
        import time

        self._started = time.time()
        return super().setup_experiment()

    # --- continue / resume ---------------------------------------------------------------------------
    def _load_pretrained_agent(self, hyperparams: dict[str, Any], env: VecEnv):
        if self.algo in SCRIPTED:
            hyperparams.setdefault("policy", None)
            return super()._load_pretrained_agent(hyperparams, env)
        if self.resume_dir is None:  # -i: the zoo's replay_buffer.pkl beside the zip, or the checkpoint's own
            self._resume_buffer = checkpoint_buffer(self.trained_agent)
        hyperparams = {k: v for k, v in hyperparams.items() if k not in ("policy", "policy_kwargs")}
        model = zoo_utils.ALGOS[self.algo].load(self.trained_agent, env=env, seed=self.seed,
                                                 tensorboard_log=self.tensorboard_log, verbose=self.verbose,
                                                 device=self.device, **hyperparams)
        if self._resume_buffer is not None and hasattr(model, "load_replay_buffer"):
            print(f"Loading replay buffer {self._resume_buffer}")
            model.load_replay_buffer(self._resume_buffer)
        return model

    def learn(self, model) -> None:
        if self.resume_dir is None or not self.continue_training:
            return super().learn(model)
        remaining = self.n_timesteps - model.num_timesteps
        print(f"Resuming at {model.num_timesteps} of {self.n_timesteps} timesteps: {max(remaining, 0)} to go")
        if remaining <= 0:
            return None
        callbacks = self.callbacks
        kwargs: dict[str, Any] = {}  # the zoo's log-interval rule: -1 default, below -1 no auto-logging
        if self.log_interval > -1:
            kwargs["log_interval"] = self.log_interval
        elif self.log_interval < -1:
            kwargs["log_interval"] = None
        try:
            model.learn(remaining, callback=callbacks, reset_num_timesteps=False, **kwargs)
        except KeyboardInterrupt:
            pass
        finally:
            if callbacks:
                callbacks[0].on_training_end()
            model.env.close()
        return None


# --- finding and loading a trained model (evaluate, enjoy) ------------------------------------------------
def run_folder_env(folder: str) -> str | None:
    """The training env id of a zoo run folder (``<env>_<n>``, holding a config.yml or a model zip), else None."""
    name = os.path.basename(os.path.normpath(folder))
    env, sep, n = name.rpartition("_")
    if not sep or not n.isdigit() or env not in ENV_IDS or not os.path.isdir(folder):
        return None
    marks = (os.path.join(folder, env, "config.yml"), os.path.join(folder, f"{env}.zip"),
             os.path.join(folder, "manifest.json"))
    return env if any(os.path.exists(m) for m in marks) else None


def find_model(algo: str, folder: str, env_id: str, exp_id: int = 0, load_best: bool = False,
               load_checkpoint: str | None = None, load_last_checkpoint: bool = False,
               model_path: str | None = None) -> tuple[str, str]:
    """``(model_path, run_dir)`` of a run in the zoo's layout ``<folder>/<algo>/<env>_<exp_id>/`` (exp_id 0:
    the latest), of a run folder given as ``folder`` itself (a model trained on another world than the one it is
    evaluated on), or of an explicit ``model_path``."""
    if model_path is not None:
        if not os.path.isfile(model_path):
            raise HarnessError(f"--model {model_path}: no such file")
        return model_path, os.path.dirname(os.path.abspath(model_path))
    from rl_zoo3.utils import get_latest_run_id

    def model_in(run_dir: str, env: str) -> str:
        """The model file the flags ask for in a run folder (it may not exist)."""
        if load_best:
            path = os.path.join(run_dir, "best_model.zip")
        elif load_checkpoint is not None:
            path = os.path.join(run_dir, f"rl_model_{load_checkpoint}_steps.zip")
        elif load_last_checkpoint:
            path = latest_checkpoint(run_dir, "--load-last-checkpoint")[0]
        else:
            path = os.path.join(run_dir, f"{env}.zip")
        return path

    def holds_model(run_dir: str) -> bool:
        try:
            return os.path.isfile(model_in(run_dir, env_id))
        except HarnessError:  # no checkpoint there
            return False

    run_env = run_folder_env(folder)
    if run_env is not None:  # a run folder itself (<log-folder>/<algo>/<env>_<n>): its model, whatever --env is
        run_dir, env_id = folder, run_env
    else:
        algo_dir = os.path.join(folder, algo)
        if exp_id == 0:  # the latest run that holds the model (-optimize leaves a folder without one)
            exp_id = get_latest_run_id(algo_dir, env_id)
            while exp_id > 1 and not holds_model(os.path.join(algo_dir, f"{env_id}_{exp_id}")):
                exp_id -= 1
        run_dir = os.path.join(algo_dir, f"{env_id}_{exp_id}")
        if exp_id <= 0 or not os.path.isdir(run_dir):
            raise HarnessError(f"no {algo} run for {env_id} in {algo_dir} (looked for {env_id}_<n>/); train one with "
                               f"python -m maac_sb3.train --algo {algo} --env {env_id} -f {folder}, or give the run "
                               "folder of a model trained on another world (-f <log-folder>/<algo>/<env>_<n>)")
    path = model_in(run_dir, env_id)
    if not os.path.isfile(path):
        raise HarnessError(f"{path}: no such model file in the run folder {run_dir}")
    return path, run_dir


def _model_data(model_path: str | None) -> dict | None:
    """The metadata of a model file without loading it: an SB3 zip's ``data``, a scripted controller's
    ``data.json``; None for a missing or unreadable file."""
    import json
    import zipfile

    if model_path is None or not os.path.isfile(model_path):
        return None
    try:
        with zipfile.ZipFile(model_path) as zf:
            names = set(zf.namelist())
            name = "data" if "data" in names else "data.json"  # SB3's zips, ours for the scripted controllers
            data = json.loads(zf.read(name))
    except (zipfile.BadZipFile, KeyError, OSError, ValueError, RuntimeError, EOFError):
        return None
    return data if isinstance(data, dict) else None


def model_world(model_path: str | None) -> dict | None:
    """The world a model file recorded (every ``ForagingConfig`` field), without loading the model: a MAAC zip's
    ``world``, a scripted controller's ``config``; None for a file that records none (older MAAC zips, PPO)."""
    data = _model_data(model_path) or {}
    world = data.get("world", data.get("config"))
    return world if isinstance(world, dict) else None


def model_algorithm(model_path: str | None) -> str | None:
    """Which of our algorithms a model file holds (``maac``, ``ppo``, ``cpfa``, ``ddsa``), read from its metadata;
    None when the file is unreadable or says nothing we know."""
    data = _model_data(model_path)
    if data is None:
        return None
    if isinstance(data.get("algorithm"), str):  # a scripted controller's data.json
        return data["algorithm"].lower()
    module = (data.get("policy_class") or {}).get("__module__", "") if isinstance(data.get("policy_class"),
                                                                                   dict) else ""
    if module.startswith("maac_sb3.maac"):
        return "maac"
    if "n_epochs" in data and "clip_range" in data:
        return "ppo"
    return None


def trained_env_kwargs(run_dir: str | None, env_id: str | None = None, model_path: str | None = None) -> dict:
    """The env kwargs overrides a zoo run trained with, as its saved ``<train env>/config.yml`` has them (the
    command's, not the whole world: that is ``trained_world``); else the world ``model_path`` recorded; else {}."""
    import yaml

    found = sorted(glob.glob(os.path.join(run_dir, "*", "config.yml"))) if run_dir else []
    preferred = os.path.join(run_dir or "", env_id or "", "config.yml")
    path = preferred if preferred in found else (found[0] if found else None)
    if path is None:
        return model_world(model_path) or {}
    with open(path) as f:
        saved = yaml.load(f, Loader=yaml.UnsafeLoader)  # our own file: an OrderedDict the zoo wrote
    return dict(saved.get("env_kwargs") or {})


def trained_world(run_dir: str | None, env_id: str | None = None, model_path: str | None = None) -> dict | None:
    """Every field of the world a model trained in, from its one record: the model file's own (a MAAC zip's
    ``world``, a scripted controller's ``config``: ``model_world``); for a file that records none (PPO, older MAAC
    zips), its run's manifest.json, then its run's config.yml overrides on ``env_id``'s world; else None.
    evaluate, enjoy and ``--resume`` all read the world through here."""
    import json

    world = model_world(model_path)
    if world is not None:
        return world
    manifest = os.path.join(run_dir or "", "manifest.json")
    if run_dir and os.path.isfile(manifest):
        with open(manifest) as f:
            world = json.load(f).get("world")
        if isinstance(world, dict):
            return world
    kwargs = trained_env_kwargs(run_dir, env_id)
    if not kwargs:
        return None
    return json.loads(json.dumps(dataclasses.asdict(config_for(env_id, **kwargs)))) if env_id else kwargs


def evaluation_env_kwargs(algo: str, run_dir: str | None, env_id: str, overrides: dict | None,
                          max_steps: int, model_path: str | None = None) -> dict:
    """The world a saved model is evaluated or watched in: the test world of the world it trained in
    (``trained_world``: the env id's world, with what the robots are, sense and observe kept from training and the
    training-only fields, such as the resource count and episode length, at the test world's: ``test_world_kwargs``),
    then ``overrides``, then ``max_steps``, in the algorithm's action mode."""
    trained = trained_world(run_dir, env_id, model_path)
    return harness_env_kwargs(algo, {**test_world_kwargs(trained), **(overrides or {}), "max_steps": max_steps})


def check_model_fits(algo: str, model, venv) -> None:
    """A MAAC or PPO model only runs on worlds with the spaces it was trained on: say so, naming both."""
    space = getattr(getattr(model, "model", model), "observation_space", None)
    expected = venv.observation_space.shape[-1:] if algo == "ppo" else venv.observation_space.shape
    if space is not None and algo in ("maac", "ppo") and tuple(space.shape) != tuple(expected):
        raise HarnessError(f"the {algo} model takes observations of shape {tuple(space.shape)}, this world gives "
                           f"{tuple(expected)} (n_agents x obs_dim): evaluate it on a world like the one it "
                           "trained on (same n_agents, n_observed_resources, n_observed_blocks)")


def load_for_predict(algo: str, path: str):
    """A loaded model whose ``predict`` takes joint (B, N, D) observations (PPO's is wrapped). A file of another
    algorithm, or a damaged one, is a HarnessError in one line."""
    import zipfile

    if algo not in MODEL_CLASSES:
        raise HarnessError(f"--algo {algo} is not one of ours; valid: {', '.join(ALGORITHMS)}")
    held = model_algorithm(path)
    if held is not None and held != algo:
        raise HarnessError(f"{path} holds a {held} model, not {algo}: use --algo {held}")
    if algo in SCRIPTED:  # their load names a damaged file itself (ScriptedModelError)
        return MODEL_CLASSES[algo].load(path)
    if held is None and _model_data(path) is None:
        raise HarnessError(f"{path} is not a readable model zip: damaged, truncated or not a saved model")
    try:
        model = MODEL_CLASSES[algo].load(path, device="cpu")
    except (zipfile.BadZipFile, ValueError, KeyError, RuntimeError, EOFError, OSError) as err:
        raise HarnessError(f"{path} cannot be loaded as a {algo} model ({type(err).__name__}: "
                           f"{str(err).splitlines()[0] if str(err) else 'no detail'}): damaged or truncated") from None
    return SharedPolicy(model) if algo == "ppo" else model


from maac_sb3.common.machine import machine  # noqa: E402  (what a run's numbers depend on; the manifest's)


def training_world(model) -> dict | None:
    """Every field of the ForagingConfig ``model`` trains in, or None when its env does not show one."""
    env = model.get_env() if hasattr(model, "get_env") else None
    for _ in range(10):  # through SB3 / SuperSuit wrappers down to a ForagingVecEnv (or a scripted model's own)
        config = getattr(env, "config", None)
        if isinstance(config, ForagingConfig):
            return dataclasses.asdict(config)
        env = getattr(env, "venv", None) or getattr(env, "env", None)
        if env is None:
            break
    config = getattr(model, "config", None)
    return dataclasses.asdict(config) if isinstance(config, ForagingConfig) else None


def recorded_world(run_dir: str, env_id: str, algo: str, env_kwargs: dict, model_path: str | None = None) -> dict:
    """The env kwargs that rebuild the world a run trained in, as its checkpoint (or manifest) recorded it
    (``trained_world``): where a world default changed since the run started, the recorded value is added, so a
    resumed run keeps its world."""
    import json

    recorded = trained_world(run_dir, None, model_path)
    if not recorded:
        return env_kwargs
    current = json.loads(json.dumps(dataclasses.asdict(config_for(env_id, **harness_env_kwargs(algo, env_kwargs)))))
    gone = sorted(set(recorded) - set(current))
    if gone:
        raise HarnessError(f"--resume {run_dir}: its world has field(s) {', '.join(gone)} that this version's world "
                           f"no longer has, so it cannot be resumed in the world it trained in; start a new run")
    changed = {k: v for k, v in recorded.items() if current[k] != v}
    if changed:
        print("The world's defaults changed since this run started; it keeps the world it trained in: "
              + ", ".join(f"{k}={v!r} (default now {current[k]!r})" for k, v in sorted(changed.items())))
    return {**env_kwargs, **changed}


def write_manifest(run_dir: str, algo: str, env_id: str, seed, budget: int, model, started: float | None) -> dict:
    """``<run_dir>/manifest.json``: command, seed, budget, timesteps reached, wall time and machine of every
    training segment of the run (a resumed run appends a segment)."""
    import json
    import sys
    import time

    path = os.path.join(run_dir, "manifest.json")
    manifest = {"algo": algo, "env": env_id, "seed": seed, "budget_timesteps": int(budget), "segments": []}
    if os.path.isfile(path):
        with open(path) as f:
            manifest = json.load(f)
    now = time.time()
    stamp = lambda t: time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(t))  # noqa: E731
    argv = list(getattr(sys, "orig_argv", sys.argv))
    segment = {
        "command": " ".join(["python", *argv[1:]]),  # no interpreter path: the manifest travels with the model
        "started": None if started is None else stamp(started),
        "last_saved": stamp(now),
        "wall_seconds": None if started is None else round(now - started, 1),
        "timesteps_reached": int(getattr(model, "num_timesteps", 0)),
        "budget_timesteps": int(budget),  # a resumed segment may be given another -n
        "seed": seed,  # a resumed segment draws its own (rollouts, exploration) unless --seed is given
        "machine": machine(),
    }
    # a segment is updated at every checkpoint and at the end, so a killed run keeps its wall time too
    same = [i for i, s in enumerate(manifest["segments"])
            if started is not None and s.get("started") == segment["started"]]
    if same:
        manifest["segments"][same[0]] = segment
    else:
        manifest["segments"].append(segment)
    manifest["budget_timesteps"] = int(budget)  # the newest segment's: what --resume and reproduce.py aim at
    manifest["timesteps"] = int(getattr(model, "num_timesteps", 0))
    world = training_world(model)
    if world is not None:  # every field of the world it trained in, defaults included (they may change later)
        manifest["world"] = world
    manifest["wall_seconds_total"] = round(sum(s["wall_seconds"] or 0 for s in manifest["segments"]), 1)
    tmp = path + ".part"  # whole or not at all: a run killed mid-write must still resume
    with open(tmp, "w") as f:
        json.dump(manifest, f, indent=1)
    os.replace(tmp, path)
    return manifest
