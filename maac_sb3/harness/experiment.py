"""``ForagingExperimentManager``: rl_zoo3's ExperimentManager where our worlds need something else.

* envs: each algorithm's own factory (maac_sb3.harness.envs), everything under ``VecMonitor``;
* callbacks: ``ForagingMetricsCallback`` for every algorithm; checkpoints keep the replay buffer;
* hyperparameters: an unknown YAML key names the algorithm's valid arguments; ``--env-kwargs`` is merged into
  the YAML's ``env_kwargs`` instead of replacing it; ``--storage``/``--study-name`` go to CPFA's GA;
* samplers: ``--sampler nsgaii | cmaes | gp`` beside the zoo's random/tpe/auto (maac_sb3.harness.samplers);
* ``--resume RUN_DIR``: continue a killed run from its last checkpoint and replay buffer, to its budget.

What differs between algorithms is a field of their row in maac_sb3.harness.algorithms.
"""

from __future__ import annotations

import inspect
import os
from typing import Any

from rl_zoo3.exp_manager import ExperimentManager
from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
from stable_baselines3.common.vec_env import VecEnv

from maac_sb3.common.callbacks import (AtomicCheckpointCallback, ForagingMetricsCallback, StopOnSignal,
                                      ValidationCallback)
from maac_sb3.common.evaluation import test_world_kwargs
from maac_sb3.common.machine import code_version
from maac_sb3.common.seeds import EVAL_CALLBACK_OFFSET, validation_seeds
from maac_sb3.common.vec_env import config_for
from maac_sb3.harness.algorithms import get
from maac_sb3.harness.envs import check_env_id, harness_env_kwargs, make_venv
from maac_sb3.harness.errors import HarnessError
from maac_sb3.harness.runs import (checkpoint_buffer, checkpoint_steps, latest_checkpoint, recorded_world,
                                   write_manifest)
from maac_sb3.harness.samplers import create_sampler

# keys the zoo consumes itself before the rest reaches the algorithm's constructor, and that our envs honour
# (normalize, env/vec-env wrappers, frame stacking, monitor kwargs and action noise are refused: create_envs
# builds the batched worlds itself and would silently ignore them)
ZOO_KEYS = {"n_timesteps", "n_envs", "policy", "env_kwargs", "callback"}


def constructor_arguments(algo: str) -> set[str]:
    """Keyword arguments the algorithm's constructor accepts (through its class hierarchy)."""
    names: set[str] = set()
    for klass in get(algo).model_class.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        params = inspect.signature(init).parameters.values()
        names |= {p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
        if not any(p.kind == p.VAR_KEYWORD for p in params):
            break
    return names - {"self", "env", "_init_setup_model"}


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
    def test_world(self, train_kwargs: dict) -> dict:
        """Where evaluation and validation run: the test world of a run that trains with ``train_kwargs``, with
        ``--eval-env-kwargs`` as changes to it (the zoo's flag replaces the world; here the robots stay as they
        trained, so a shorter validation episode is ``--eval-env-kwargs max_steps:100`` for any preset)."""
        return {**test_world_kwargs(train_kwargs), **(self._eval_env_kwargs_args or {})}

    def read_hyperparameters(self):
        if self.resume_dir is not None:  # the run's own hyperparameters, as it saved them
            import yaml

            with open(os.path.join(self.params_path, "config.yml")) as f:
                saved = dict(yaml.load(f, Loader=yaml.UnsafeLoader))
            self.env_kwargs = recorded_world(self.save_path, self.env_id, self.algo,
                                             dict(saved.get("env_kwargs") or {}), self.trained_agent)
            self.eval_env_kwargs = self.test_world(self.env_kwargs)
            print(f"Resuming with the run's hyperparameters: {saved}")
            return {**saved, "env_kwargs": self.env_kwargs}, saved
        cli_env_kwargs = dict(self.env_kwargs)
        self.env_kwargs = {}  # merge below instead of the zoo's wholesale replacement
        hyperparams, saved = super().read_hyperparameters()
        merged = {**(hyperparams.get("env_kwargs") or {}), **cli_env_kwargs}
        hyperparams["env_kwargs"] = saved["env_kwargs"] = merged
        self.eval_env_kwargs = self.test_world(merged)
        unknown = sorted(set(hyperparams) - ZOO_KEYS - constructor_arguments(self.algo))
        if unknown:
            valid = sorted(constructor_arguments(self.algo) | ZOO_KEYS)
            raise HarnessError(f"hyperparameter {unknown[0]!r} (from {self.config} or -params) is not a "
                               f"{self.algo} argument; valid keys: {', '.join(valid)}")
        for kwargs in (merged, self.eval_env_kwargs):  # bad env kwargs fail here, named, before the run's folder
            config_for(self.env_id, **harness_env_kwargs(self.algo, kwargs))
        if get(self.algo).storage and self.storage is not None and not self.optimize_hyperparameters:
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
        resumed_at = checkpoint_steps(self.trained_agent) if self.resume_dir is not None else None
        return make_venv(self.algo, self.env_id, n_envs, seed, kwargs, monitor,
                         append_monitor=self.resume_dir is not None, resumed_at=resumed_at)

    def create_callbacks(self):
        super().create_callbacks()
        spec = get(self.algo)
        agents = config_for(self.env_id, **harness_env_kwargs(self.algo, self.env_kwargs)).n_agents
        for i, cb in enumerate(self.callbacks):  # whole files, with the replay buffer: a resume loses nothing
            if isinstance(cb, CheckpointCallback):
                self.callbacks[i] = AtomicCheckpointCallback(
                    save_freq=cb.save_freq, save_path=cb.save_path, name_prefix=cb.name_prefix, verbose=cb.verbose,
                    save_replay_buffer=spec.replay_buffer, keep_buffers=2,
                    on_save=lambda model: write_manifest(self.save_path, self.algo, self.env_id, self.seed,
                                                         self.n_timesteps, model, self._started))
            elif isinstance(cb, EvalCallback) and spec.validation:  # --eval-freq: validation worlds
                cb.eval_env.close()
                self.callbacks[i] = ValidationCallback(
                    config_for(self.env_id, **self.eval_env_kwargs), eval_freq=cb.eval_freq,
                    seeds=validation_seeds(self.n_eval_episodes), save_path=self.save_path, verbose=self.verbose)
        self.callbacks.append(ForagingMetricsCallback(agents_per_world=agents if spec.parameter_sharing else 1))
        if self.stop is not None and spec.sb3_loop:  # SB3 learning loops: stop at a step boundary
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

        from mpe_foraging.lookup import world_of, world_record

        self._started = time.time()
        code_version()  # the commit this process trains with, read now (the manifest's segments record it)
        out = super().setup_experiment()  # (model, saved hyperparameters), or None for -optimize
        model = out[0] if out is not None else None
        if model is not None and getattr(model, "world", None) is None and not get(self.algo).scripted:
            # SB3 saves a model's attributes with it: PPO's zips carry their world as MAAC's do (model_world)
            model.world = world_record(world_of(model.get_env()))
        return out

    # --- continue / resume ---------------------------------------------------------------------------
    def _load_pretrained_agent(self, hyperparams: dict[str, Any], env: VecEnv):
        spec = get(self.algo)
        if spec.scripted:
            hyperparams.setdefault("policy", None)
            return super()._load_pretrained_agent(hyperparams, env)
        if self.resume_dir is None:  # -i: the zoo's replay_buffer.pkl beside the zip, or the checkpoint's own
            self._resume_buffer = checkpoint_buffer(self.trained_agent)
        hyperparams = {k: v for k, v in hyperparams.items() if k not in ("policy", "policy_kwargs")}
        model = spec.zoo_class.load(self.trained_agent, env=env, seed=self.seed,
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
