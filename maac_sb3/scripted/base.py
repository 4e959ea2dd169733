"""The small base every scripted controller shares: env binding, ``predict``, motion helpers, zip files.

A scripted controller is driven like any SB3 model: ``actions, state = model.predict(obs, state,
episode_start)``. It sees only the public observation (``ObservationLayout``'s named slices) and the public
configuration of the world (arena size, speed cap, swarm size); its memory lives in ``state``, an object of
numpy arrays over (envs, agents), reset where ``episode_start`` is true. SB3 passes ``state`` back untouched,
so ``evaluate_policy`` and our VecEnv drive it as they drive a recurrent policy.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import zipfile
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from mpe_foraging import ConfigError, ForagingConfig, ObservationLayout, config_for, world_of

#: written into every saved model; ``load`` refuses files of a newer format
FORMAT_NAME = "maac_sb3.scripted"
FORMAT_VERSION = 1
DATA_FILE = "data.json"

#: ARGoS's rule for a target outside the forage range: stay, and turn 37.5 deg to the right
WALL_TURN_RAD = math.radians(37.5)


class ScriptedModelError(ValueError):
    """A saved model cannot be loaded (damaged, foreign, newer format) or does not match the env."""


class ParameterError(ValueError):
    """A controller parameter has a value that is not allowed. The message names field, value and range."""


def check_range(owner: str, name: str, value, low: float, high: float, what: str = "") -> float:
    """``value`` as a float if it is a finite number in [low, high]; else ParameterError naming it."""
    ok = not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))
    if ok and math.isfinite(float(value)) and low <= float(value) <= high:
        return float(value)
    unit = f" ({what})" if what else ""
    raise ParameterError(f"{owner}.{name}={value!r} is not allowed: must be a number in [{low:g}, {high:g}]{unit}")


def check_choice(owner: str, name: str, value, allowed: tuple) -> Any:
    if value not in allowed:
        raise ParameterError(f"{owner}.{name}={value!r} is not allowed: one of {', '.join(map(repr, allowed))}")
    return value


def env_config(env) -> ForagingConfig:
    """The world config behind ``env``: an env id, a ForagingVecEnv (possibly VecEnv-wrapped) or a gym env.

    Only the public configuration is read (sizes, speed cap, swarm size), never the world's state.
    """
    if isinstance(env, str):
        return config_for(env, action_mode="velocity")
    if isinstance(env, ForagingConfig):
        return env
    config = world_of(env)
    if config is None:
        raise ScriptedModelError(f"cannot find a ForagingConfig behind env {env!r}: pass an mpe_foraging env id, "
                                 "a ForagingVecEnv, a foraging gymnasium env or a ForagingConfig")
    return config


def drive_to(pos: np.ndarray, target: np.ndarray, speed: float) -> np.ndarray:
    """Velocity command (m/step) straight at ``target``, its norm capped at ``speed``; shapes (..., 2)."""
    d = target - pos
    dist = np.sqrt((d * d).sum(-1, keepdims=True))
    return d * np.minimum(1.0, speed / np.maximum(dist, 1e-12))


def distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = a - b
    return np.sqrt((d * d).sum(-1))


def in_range(p: np.ndarray, limit: float) -> np.ndarray:
    """True where the point (..., 2) lies in the forage range [-limit, limit]^2 (ARGoS's R)."""
    return (np.abs(p) <= limit + 1e-9).all(-1)


def heading_vector(theta: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(theta), np.sin(theta)], -1)


class ScriptedController:
    """Shared plumbing of CPFA and DDSA: bind to a world config, ``predict`` over (envs, agents), save/load.

    :param env: what to act in: an mpe_foraging env id, a ForagingVecEnv (or a VecEnv wrapper of one), a
        foraging gymnasium env, or a ForagingConfig. It must use ``action_mode="velocity"``.
    :param seed: seeds the controller's own random stream (CPFA's draws); ``None`` draws fresh entropy.
    """

    algorithm: ClassVar[str] = "scripted"
    #: constructor keywords that are saved with the model (subclasses extend)
    _saved_kwargs: ClassVar[tuple[str, ...]] = ()

    def __init__(self, env="ForagingSemiClustered-v0", seed: int | None = None):
        self.config = env_config(env)
        if self.config.action_mode != "velocity":
            raise ScriptedModelError(
                f"{self.algorithm} commands velocities: the env has action_mode={self.config.action_mode!r}, "
                "make it with action_mode='velocity' (e.g. ForagingVecEnv(n, env_id, action_mode='velocity'))")
        self.env = None if isinstance(env, (str, ForagingConfig)) else env
        self.layout = ObservationLayout.from_config(self.config)
        self.n_agents = self.config.n_agents
        self.speed = float(self.config.max_speed_per_step_m)
        self.wall_limit = float(self.config.wall_limit_m)
        self.seed = seed
        self._seeds = np.random.SeedSequence(seed)
        self.num_timesteps = 0
        self.tensorboard_log: str | None = getattr(self, "tensorboard_log", None)
        self.verbose: int = getattr(self, "verbose", 0)
        self._logger = None

    # --- state ---------------------------------------------------------------------------------------
    def initial_state(self, n_envs: int, seed: int | None = None):
        """A fresh memory for ``n_envs`` worlds (every row at an episode start)."""
        raise NotImplementedError

    def _next_seed(self, seed: int | None) -> np.random.SeedSequence:
        return np.random.SeedSequence(seed) if seed is not None else self._seeds.spawn(1)[0]

    def _act(self, obs: np.ndarray, state) -> np.ndarray:
        """One decision for every agent of every env: (B, N, D) obs -> (B, N, 2) velocities in m/step."""
        raise NotImplementedError

    # --- SB3 model interface -------------------------------------------------------------------------
    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        """``(actions, state)`` like SB3's ``predict``: obs (B, N, D) or (N, D) -> velocities (B, N, 2) or (N, 2).

        ``state`` is the memory returned by the previous call (None: a fresh one); rows where
        ``episode_start`` is true are reset first. ``deterministic`` is accepted for SB3 compatibility; the
        controller's randomness (CPFA's draws) comes from its seeded stream either way.
        """
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 2
        if single:
            obs = obs[None]
        expected = (self.n_agents, self.layout.dim)
        if obs.ndim != 3 or obs.shape[1:] != expected:
            raise ScriptedModelError(f"observation has shape {np.shape(observation)}; this {self.algorithm} was "
                                     f"built for (n_envs, {expected[0]}, {expected[1]}) or {expected} "
                                     f"({self.n_agents} agents, obs_dim {self.layout.dim})")
        n_envs = obs.shape[0]
        if state is None or getattr(state, "n_envs", None) != n_envs:
            state = self.initial_state(n_envs)
        elif episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool).reshape(-1)
            if starts.any():
                state.reset(np.flatnonzero(starts))
        actions = self._act(obs, state).astype(np.float32)
        return (actions[0] if single else actions), state

    def get_env(self):
        return self.env

    def get_vec_normalize_env(self):
        return None

    @property
    def logger(self):
        """SB3's logger (callbacks record into it); stdout only until ``learn`` configures TensorBoard."""
        if self._logger is None:
            from stable_baselines3.common.logger import configure

            self._logger = configure(None, ["stdout"] if self.verbose else [])
        return self._logger

    def learn(self, total_timesteps: int, callback=None, log_interval: int = 1, tb_log_name: str | None = None,
              reset_num_timesteps: bool = True, progress_bar: bool = False):
        """Run the controller for ``total_timesteps`` env transitions on its env, SB3-style.

        Nothing is learned (DDSA has no parameters; CPFA overrides this with its genetic search): this is how
        the training harness *runs* a fixed controller, so the same callbacks (foraging metrics, evaluation,
        checkpoints, progress bar) and TensorBoard logs serve it as they serve a learning algorithm.
        """
        from stable_baselines3.common.callbacks import CallbackList, ConvertCallback, ProgressBarCallback
        from stable_baselines3.common.utils import configure_logger

        from ..common.vec_env import ForagingVecEnv

        if self.env is None:
            self.env = ForagingVecEnv(1, config=self.config, seed=self.seed)
        env = self.env
        if reset_num_timesteps:
            self.num_timesteps = 0
        self._logger = configure_logger(self.verbose, self.tensorboard_log, tb_log_name or self.algorithm,
                                        reset_num_timesteps)
        callbacks = callback if isinstance(callback, list) else [callback] if callback is not None else []
        callbacks = [c if hasattr(c, "init_callback") else ConvertCallback(c) for c in callbacks]
        if progress_bar:
            callbacks.append(ProgressBarCallback())
        callback = CallbackList(callbacks)
        callback.init_callback(self)
        total_timesteps = int(total_timesteps) + (0 if reset_num_timesteps else self.num_timesteps)
        callback.on_training_start(locals(), globals())
        callback.on_rollout_start()
        obs, state, starts, episodes = env.reset(), None, np.ones(env.num_envs, bool), 0
        while self.num_timesteps < total_timesteps:
            actions, state = self.predict(obs, state=state, episode_start=starts)
            obs, rewards, dones, infos = env.step(actions)
            self.num_timesteps += env.num_envs
            callback.update_locals(locals())
            if not callback.on_step():
                break
            starts = dones
            if dones.any():
                episodes += int(dones.sum())
                if log_interval and episodes % log_interval == 0:
                    self.logger.record("time/episodes", episodes)
                    self.logger.dump(self.num_timesteps)
        callback.on_rollout_end()
        callback.on_training_end()
        return self

    def set_env(self, env) -> None:
        self._check_config(env_config(env))
        self.env = env

    def _check_config(self, config: ForagingConfig) -> None:
        mine, theirs = ObservationLayout.from_config(self.config), ObservationLayout.from_config(config)
        if config.action_mode != "velocity" or mine != theirs:
            raise ScriptedModelError(
                f"the env does not match this {self.algorithm}: it has n_agents={config.n_agents}, observation "
                f"dim {theirs.dim}, action_mode={config.action_mode!r}; the model needs n_agents={self.n_agents}, "
                f"observation dim {mine.dim}, action_mode='velocity'")

    # --- save / load ---------------------------------------------------------------------------------
    def _data(self) -> dict:
        return {name: getattr(self, name) for name in self._saved_kwargs}

    def save(self, path) -> None:
        """Write a zip file (``.zip`` is appended when missing, as SB3 does) with parameters and metadata."""
        from .. import __version__

        path = Path(path)
        if path.suffix not in (".zip", ".part"):  # .part: a checkpoint written before its rename
            path = path.with_suffix(path.suffix + ".zip") if path.suffix else path.with_suffix(".zip")
        payload = {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "algorithm": self.algorithm,
            "maac_sb3_version": __version__,
            "seed": self.seed,
            "config": dataclasses.asdict(self.config),
            "kwargs": self._data(),
        }
        path.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr(DATA_FILE, json.dumps(payload, indent=2))
            zf.writestr("_maac_sb3_version", __version__)

    @classmethod
    def load(cls, path, env=None, **kwargs):
        """Rebuild a saved model; ``env`` (optional) must match its world. Bad files raise ScriptedModelError."""
        payload = read_model_file(path)
        if payload["algorithm"] != cls.algorithm:
            raise ScriptedModelError(f"{path} holds a {payload['algorithm']} model, not a {cls.algorithm} "
                                     f"(use {payload['algorithm']}.load)")
        try:
            config = ForagingConfig(**payload["config"])
        except (TypeError, ConfigError) as err:
            raise ScriptedModelError(f"{path}: the saved world config is not valid: {err}") from None
        saved = dict(payload.get("kwargs") or {})
        saved.update(kwargs)
        model = cls(config, seed=payload.get("seed"), **cls._decode_kwargs(saved))
        if env is not None:
            model.set_env(env)
        return model

    @classmethod
    def _decode_kwargs(cls, saved: dict) -> dict:
        return saved


def read_model_file(path) -> dict:
    """The metadata of a saved scripted model, checked; ScriptedModelError for anything else."""
    path = Path(path)
    if not path.exists() and path.with_suffix(path.suffix + ".zip").exists():
        path = path.with_suffix(path.suffix + ".zip")
    if not path.is_file():
        raise ScriptedModelError(f"{path}: no such model file")
    try:
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
            if DATA_FILE not in names:
                hint = " (it looks like an SB3 model: load it with its SB3 class)" if "data" in names else ""
                raise ScriptedModelError(f"{path} is not a maac_sb3 scripted model: it has no {DATA_FILE}{hint}")
            raw = zf.read(DATA_FILE)
    except (zipfile.BadZipFile, OSError, EOFError, zipfile.LargeZipFile) as err:
        raise ScriptedModelError(f"{path} is not a readable zip file ({err}): damaged or not a saved model") from None
    except (ValueError, RuntimeError) as err:  # e.g. a CRC mismatch inside a truncated member
        raise ScriptedModelError(f"{path} is damaged: {err}") from None
    try:
        payload = json.load(io.BytesIO(raw))
    except ValueError as err:
        raise ScriptedModelError(f"{path}: {DATA_FILE} is not valid JSON ({err}): the file is damaged") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT_NAME:
        raise ScriptedModelError(f"{path} is not a maac_sb3 scripted model (format {payload.get('format')!r} "
                                 f"if any, expected {FORMAT_NAME!r})" if isinstance(payload, dict) else
                                 f"{path} is not a maac_sb3 scripted model")
    version = payload.get("format_version")
    if not isinstance(version, int) or not 1 <= version <= FORMAT_VERSION:
        raise ScriptedModelError(f"{path} has format_version {version!r}; this maac_sb3 reads versions 1.."
                                 f"{FORMAT_VERSION} (a newer maac_sb3 wrote it?)")
    for key in ("algorithm", "config"):
        if key not in payload:
            raise ScriptedModelError(f"{path}: {DATA_FILE} lacks the field {key!r}: the file is damaged")
    return payload
