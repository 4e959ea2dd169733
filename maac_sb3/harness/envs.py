"""The worlds an algorithm runs in: env ids, its env kwargs, and its VecEnv under ``VecMonitor``.

MAAC, CPFA and DDSA run on the batched ``ForagingVecEnv`` (the scripted ones in velocity mode), PPO on the
parameter-sharing view of maac_sb3.harness.ppo: each algorithm's factory is its row's ``env``
(maac_sb3.harness.algorithms). Stable-Baselines3 loads when a VecEnv is built, not when this module is imported.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from maac_sb3.harness.algorithms import ALGORITHMS, DEFAULT_ACTION_MODE, get
from maac_sb3.harness.errors import HarnessError
from mpe_foraging import ENV_IDS

if TYPE_CHECKING:
    from stable_baselines3.common.vec_env import VecEnv, VecMonitor

# why an algorithm needs its action mode, by mode (the error's second half)
_WHY = {"velocity": "it commands velocities ('velocity')", "discrete": "it needs 'discrete' actions"}


def check_env_id(env_id: str) -> str:
    name = env_id.split(":", 1)[-1]
    if name not in ENV_IDS:
        raise HarnessError(f"--env {env_id} is not one of our worlds; valid ids: {', '.join(ENV_IDS)}")
    return name


def check_action_mode(algo: str, action_mode: str) -> None:
    """A world in another action mode than the one ``algo`` acts in is refused, naming both."""
    needed = get(algo).action_mode
    if needed is not None and action_mode != needed:
        raise HarnessError(f"env kwarg action_mode={action_mode!r} is not allowed for {algo}: {_WHY[needed]}")


def harness_env_kwargs(algo: str, env_kwargs: dict | None) -> dict:
    """The env kwargs an algorithm runs with: the scripted controllers command velocities (an action mode other
    than the world's default is set here; the default one is checked where the world is built)."""
    kwargs = dict(env_kwargs or {})
    spec = ALGORITHMS.get(algo)
    if spec is not None and spec.action_mode not in (None, DEFAULT_ACTION_MODE):
        check_action_mode(algo, kwargs.get("action_mode", spec.action_mode))
        kwargs["action_mode"] = spec.action_mode
    return kwargs


def foraging_venv(env_id: str, n_envs: int, seed: int | None = None, **env_kwargs) -> VecEnv:
    """``n_envs`` batched foraging worlds (``ForagingVecEnv``): the env factory of MAAC, CPFA and DDSA."""
    from maac_sb3.common.vec_env import ForagingVecEnv

    return ForagingVecEnv(n_envs, env_id, seed=seed, **env_kwargs)


def make_venv(algo: str, env_id: str, n_envs: int, seed: int | None = None, env_kwargs: dict | None = None,
              monitor_file: str | None = None, append_monitor: bool = False, resumed_at: int | None = None) -> VecEnv:
    """The training/evaluation VecEnv of ``algo`` on ``env_id``, under VecMonitor (``append_monitor``: keep the rows
    an earlier segment of the run wrote to ``monitor_file``, up to the checkpoint at ``resumed_at`` transitions)."""
    from stable_baselines3.common.vec_env import VecMonitor

    kwargs = harness_env_kwargs(algo, env_kwargs)
    venv = get(algo).make_env(env_id, n_envs, seed, **kwargs)
    earlier = None  # a resumed run's monitor.csv, as its earlier segments left it (VecMonitor truncates it)
    if append_monitor and monitor_file is not None and os.path.isfile(monitor_file):
        with open(monitor_file, "rb") as f:
            earlier = f.read()
    monitored = VecMonitor(venv, filename=monitor_file)
    if earlier and b"\n" in earlier:
        keep_monitor_rows(monitored, earlier, resumed_at)
    monitored.config = venv.config
    return monitored


def monitor_rows_until(earlier: bytes, transitions: int | None) -> bytes:
    """The lines of a monitor.csv (its two header lines and whole rows) whose episodes ended by the checkpoint at
    ``transitions``: the longest run of rows whose lengths ``l`` sum to at most that. The episodes a killed run
    finished after its last checkpoint are played again from the checkpoint on resume, so their rows would
    otherwise appear twice. A row a kill cut short is dropped, not kept half."""
    whole = earlier[:earlier.rfind(b"\n") + 1]
    if transitions is None:
        return whole
    lines = whole.split(b"\n")[:-1]
    if len(lines) < 2:
        return whole
    try:
        col = lines[1].decode().split(",").index("l")
    except ValueError:
        return whole  # not a monitor header: keep the file as it was
    kept, total = lines[:2], 0
    for line in lines[2:]:
        try:
            total += int(float(line.decode().split(",")[col]))
        except (ValueError, IndexError):
            break
        if total > transitions:
            break
        kept.append(line)
    return b"\n".join(kept) + b"\n"


def keep_monitor_rows(monitored: VecMonitor, earlier: bytes, resumed_at: int | None = None) -> None:
    """A resumed run's monitor.csv keeps the rows of its earlier segments up to the checkpoint it resumes from
    (``monitor_rows_until``): they are put back and the new segment's rows appended, their time column ``t``
    counted from the first segment's start (the file's header line)."""
    import json

    from stable_baselines3.common.monitor import ResultsWriter

    path = monitored.results_writer.file_handler.name
    monitored.results_writer.close()
    with open(path, "wb") as f:
        f.write(monitor_rows_until(earlier, resumed_at))
    monitored.results_writer = ResultsWriter(path, extra_keys=monitored.info_keywords, override_existing=False)
    try:
        monitored.t_start = float(json.loads(earlier.split(b"\n", 1)[0][1:])["t_start"])
    except (ValueError, KeyError, TypeError):
        pass  # no readable header: t counts from this segment's start
