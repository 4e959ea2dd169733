"""Run folders (``<log-folder>/<algo>/<env>_<n>/``): their checkpoints, finding and loading a trained model
(evaluate, enjoy), the world a model trained in, and the run's manifest.

A checkpoint is ``rl_model_<N>_steps.zip`` (the zoo's CheckpointCallback names), its replay buffer
``rl_model_replay_buffer_<N>_steps.pkl`` beside it. Nothing here loads torch until a model is loaded.
"""

from __future__ import annotations

import dataclasses
import glob
import os
import re

from maac_sb3.common.evaluation import test_world_kwargs
from maac_sb3.common.files import write_whole
from maac_sb3.common.machine import code_version, machine  # what a run's numbers depend on; the manifest's
from maac_sb3.harness.algorithms import get
from maac_sb3.harness.envs import harness_env_kwargs
from maac_sb3.harness.errors import HarnessError
from mpe_foraging import ENV_IDS, ForagingConfig
from mpe_foraging.lookup import config_for

# --- checkpoints -----------------------------------------------------------------------------------------
PREFIX = "rl_model"  # the zoo's checkpoint name prefix
CHECKPOINT = re.compile(r"(?P<prefix>.*)_(?P<steps>\d+)_steps\.zip")  # <prefix>_<N>_steps.zip


def checkpoint_name(steps, prefix: str = PREFIX) -> str:
    """``rl_model_<steps>_steps.zip``."""
    return f"{prefix}_{steps}_steps.zip"


def buffer_name(steps, prefix: str = PREFIX) -> str:
    """The replay buffer saved with checkpoint ``steps``: ``rl_model_replay_buffer_<steps>_steps.pkl``."""
    return f"{prefix}_replay_buffer_{steps}_steps.pkl"


def checkpoint_steps(name: str, prefix: str | None = PREFIX) -> int | None:
    """The transitions of a checkpoint file name (``rl_model_<N>_steps.zip`` -> N), None for another file
    (``prefix`` None: any prefix)."""
    m = CHECKPOINT.fullmatch(os.path.basename(name))
    if m is None or (prefix is not None and m.group("prefix") != prefix):
        return None
    return int(m.group("steps"))


def checkpoints(run_dir: str | os.PathLike) -> list[tuple[int, str]]:
    """``(transitions, path)`` of every ``rl_model_<N>_steps.zip`` in a run folder, oldest first."""
    found = []
    for path in glob.glob(os.path.join(os.fspath(run_dir), f"{PREFIX}_*_steps.zip")):
        steps = checkpoint_steps(path)
        if steps is not None:
            found.append((steps, path))
    return sorted(found)


def checkpoint_buffer(model_path: str) -> str | None:
    """The replay buffer saved with a model: ``rl_model_replay_buffer_<N>_steps.pkl`` beside a checkpoint
    ``rl_model_<N>_steps.zip``, else the zoo's ``replay_buffer.pkl`` in the same folder, else None."""
    folder, name = os.path.split(model_path)
    m = CHECKPOINT.fullmatch(name)
    candidates = [os.path.join(folder, buffer_name(m.group("steps"), m.group("prefix")))] if m else []
    candidates.append(os.path.join(folder, "replay_buffer.pkl"))
    return next((c for c in candidates if os.path.exists(c)), None)


def latest_checkpoint(run_dir: str, flag: str = "--resume") -> tuple[str, str | None]:
    """The newest ``rl_model_<steps>_steps.zip`` of a run folder and its replay buffer (or None)."""
    found = checkpoints(run_dir)
    if not found:
        raise HarnessError(f"{flag} {run_dir}: no checkpoint rl_model_<steps>_steps.zip there (train with "
                           "--save-freq N to write them)")
    steps, path = found[-1]
    return path, checkpoint_buffer(path)


# --- finding and loading a trained model (evaluate, enjoy) ------------------------------------------------
def run_folder_name(folder: str) -> tuple[str, str, int] | None:
    """``(algo, env id, n)`` of a folder named as the zoo names runs, ``<log-folder>/<algo>/<env>_<n>`` (one of our
    env ids), else None; the name only, whatever the folder holds."""
    path = os.path.abspath(folder)
    env, sep, n = os.path.basename(path).rpartition("_")
    if not sep or not n.isdigit() or env not in ENV_IDS:
        return None
    return os.path.basename(os.path.dirname(path)), env, int(n)


def run_folder_env(folder: str) -> str | None:
    """The training env id of a zoo run folder (``<env>_<n>``, holding a config.yml or a model zip), else None."""
    named = run_folder_name(folder)
    if named is None or not os.path.isdir(folder):
        return None
    env = named[1]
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
            path = os.path.join(run_dir, checkpoint_name(load_checkpoint))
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
    env_id = (run_folder_env(run_dir) if run_dir else None) or env_id  # the env it trained on
    kwargs = trained_env_kwargs(run_dir, env_id)
    if not kwargs:
        return None
    return json.loads(json.dumps(dataclasses.asdict(config_for(env_id, **kwargs)))) if env_id else kwargs


def evaluation_env_kwargs(algo: str, run_dir: str | None, env_id: str, overrides: dict | None,
                          max_steps: int, model_path: str | None = None) -> dict:
    """The world a saved model is evaluated or watched in: the test world of the world it trained in
    (``trained_world``: the env id's world, with what the robots are, sense and observe kept from training and the
    training-only fields, such as the resource count and episode length, at the test world's: ``test_world_kwargs``),
    then ``overrides``, then ``max_steps``, in the algorithm's action mode. A model file of another algorithm is a
    HarnessError first (its world would fail in this algorithm's action mode with a less useful message)."""
    check_algorithm(algo, model_path)
    trained = trained_world(run_dir, env_id, model_path)
    return harness_env_kwargs(algo, {**test_world_kwargs(trained), **(overrides or {}), "max_steps": max_steps})


def check_model_fits(algo: str, model, venv) -> None:
    """A MAAC or PPO model only runs on worlds with the spaces it was trained on: say so, naming both (a
    parameter-sharing model sees one agent's observation)."""
    spec = get(algo)
    space = getattr(getattr(model, "model", model), "observation_space", None)
    expected = venv.observation_space.shape[-1:] if spec.parameter_sharing else venv.observation_space.shape
    if space is not None and not spec.scripted and tuple(space.shape) != tuple(expected):
        raise HarnessError(f"the {algo} model takes observations of shape {tuple(space.shape)}, this world gives "
                           f"{tuple(expected)} (n_agents x obs_dim): evaluate it on a world like the one it "
                           "trained on (same n_agents, n_observed_resources, n_observed_blocks)")


def check_algorithm(algo: str, path: str | None) -> str | None:
    """The algorithm the model file holds (None if it does not say); a HarnessError if it is not ``algo``."""
    held = model_algorithm(path)
    if held is not None and held != algo:
        raise HarnessError(f"{path} holds a {held} model, not {algo}: use --algo {held}")
    return held


def load_for_predict(algo: str, path: str):
    """A loaded model whose ``predict`` takes joint (B, N, D) observations (a parameter-sharing one, PPO, is
    wrapped). A file of another algorithm, or a damaged one, is a HarnessError in one line."""
    import zipfile

    spec = get(algo)
    held = check_algorithm(algo, path)
    if spec.scripted:  # their load names a damaged file itself (ScriptedModelError)
        return spec.model_class.load(path)
    if held is None and _model_data(path) is None:
        raise HarnessError(f"{path} is not a readable model zip: damaged, truncated or not a saved model")
    try:
        model = spec.model_class.load(path, device="cpu")
    except (zipfile.BadZipFile, ValueError, KeyError, RuntimeError, EOFError, OSError) as err:
        raise HarnessError(f"{path} cannot be loaded as a {algo} model ({type(err).__name__}: "
                           f"{str(err).splitlines()[0] if str(err) else 'no detail'}): damaged or truncated") from None
    if spec.parameter_sharing:
        from maac_sb3.harness.ppo import SharedPolicy

        return SharedPolicy(model)
    return model


# --- the world a run trains in, and its manifest ----------------------------------------------------------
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
        "code": code_version(),  # the commit it trained with: a rerun of the seed on other code is another run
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
    def dump(part: str) -> None:
        with open(part, "w") as f:
            json.dump(manifest, f, indent=1)

    write_whole(path, dump)  # whole or not at all: a run killed mid-write must still resume
    return manifest
