"""``python -m maac_sb3.train``: RL Zoo's ``train`` for our algorithms and worlds.

    python -m maac_sb3.train --algo maac --env ForagingSemiClustered-v0 [any rl_zoo3 train flag]

Every flag of ``python -m rl_zoo3.train`` works (``-n``, ``--seed``, ``-tb``, ``--eval-freq``,
``--eval-episodes``, ``--save-freq``, ``-params``, ``--env-kwargs``, ``-f``, ``-i``, ``-optimize``,
``--n-trials``, ``--storage``, ``--study-name``, ...); logs and models land in the zoo's folder layout
(``<log-folder>/<algo>/<env>_<n>/``). Ours on top: ``--algo maac|cpfa|ddsa|ppo``, the hyperparameters
shipped in ``maac_sb3/hyperparams/<algo>.yml`` (unless ``--conf-file`` names another), ``--sampler
nsgaii|cmaes|gp`` besides the zoo's, and ``--resume RUN_DIR``. docs/cli.md lists them all.
"""

from __future__ import annotations

import os
import sys
from importlib import resources

from maac_sb3.common.vec_env import config_for
from maac_sb3.harness import (EXTRA_SAMPLERS, ZOO_SAMPLERS, ForagingExperimentManager, HarnessError, check_env_id,
                              get, harness_env_kwargs, register, run_folder_name, user_errors)

DEFAULT_ALGO = "maac"
DEFAULT_ENV = "ForagingSemiClustered-v0"


def _value(argv: list[str], *flags: str) -> str | None:
    for i, arg in enumerate(argv):
        for flag in flags:
            if arg == flag and i + 1 < len(argv):
                return argv[i + 1]
            if arg.startswith(flag + "="):
                return arg.split("=", 1)[1]
    return None


def _drop(argv: list[str], flag: str) -> list[str]:
    out, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg == flag:
            skip = True
        elif not arg.startswith(flag + "="):
            out.append(arg)
    return out


def _resume_identity(argv: list[str]) -> list[str]:
    """A resumed run keeps its algorithm, world and hyperparameters: take the first two from its folder
    (``<log-folder>/<algo>/<env>_<n>``) and refuse flags that would change them."""
    resume = _value(argv, "--resume")
    if resume is None:
        return argv
    if not os.path.isdir(resume):
        raise HarnessError(f"--resume {resume}: no such run folder (give the run's folder, "
                           "<log-folder>/<algo>/<env>_<n>)")
    folder = os.path.abspath(resume)  # "." and "../run" name their folder too
    named = run_folder_name(folder)
    if named is None:
        raise HarnessError(f"--resume {resume}: not a run folder (its name should be <log-folder>/<algo>/<env>_<n> "
                           "with one of our env ids, as train writes them)")
    algo, env, _ = named
    for flag, value in (("--algo", algo), ("--env", env)):
        given = _value(argv, flag)
        if given is not None and given != value:
            raise HarnessError(f"{flag} {given} does not match the run being resumed ({resume} is a {algo} run on "
                               f"{env}); drop {flag} or resume the right folder")
        if given is None:
            argv = [*argv, flag, value]
    for flag in ("-params", "--hyperparams", "--env-kwargs", "-conf", "--conf-file"):
        if _value(argv, flag) is not None:
            raise HarnessError(f"{flag} is not allowed with --resume: a resumed run keeps the hyperparameters and "
                               "world it started with (only -n, the budget, may change)")
    return [*argv, *_kept_frequencies(folder, env, argv)]


# what a resumed segment keeps from the run's first command unless it is given again
KEPT_ON_RESUME = {"--save-freq": "save_freq", "--eval-freq": "eval_freq", "--eval-episodes": "eval_episodes",
                  "--eval-env-kwargs": "eval_env_kwargs", "-tb": "tensorboard_log", "--log-interval": "log_interval"}


def _kept_frequencies(run_dir: str, env: str, argv: list[str]) -> list[str]:
    """The run's checkpoint and validation frequencies (and validation world, TensorBoard folder, log interval)
    from the arguments it started with (``<run>/<env>/args.yml``, the zoo's record), for the flags the resume does
    not give."""
    import yaml

    path = os.path.join(run_dir, env, "args.yml")
    if not os.path.isfile(path):
        return []
    with open(path) as f:
        saved = yaml.load(f, Loader=yaml.UnsafeLoader) or {}  # our own run's file (an OrderedDict)
    given = set(argv) | {a.split("=", 1)[0] for a in argv if a.startswith("--")}
    if "--tensorboard-log" in given:
        given.add("-tb")
    out = []
    if not given & {"-n", "--n-timesteps"}:  # the run's own budget, not the YAML's (the zoo keeps -n nowhere else)
        manifest = os.path.join(run_dir, "manifest.json")
        budget = None
        if os.path.isfile(manifest):
            import json

            with open(manifest) as f:
                budget = json.load(f).get("budget_timesteps")
        budget = budget or saved.get("n_timesteps")
        if isinstance(budget, int) and budget > 0:
            out += ["-n", str(budget)]
    for flag, key in KEPT_ON_RESUME.items():
        value = saved.get(key)
        if flag not in given and value not in (None, "", {}):
            # a key:value flag again as key:value words (the zoo evaluates each value: repr gives it back)
            out += [flag, *([f"{k}:{v!r}" for k, v in value.items()] if isinstance(value, dict) else [str(value)])]
    return out


# the zoo's key:value flags (rl_zoo3.utils.StoreDict), whose values it eval()s
STORE_DICT_FLAGS = ("-params", "--hyperparams", "--env-kwargs", "--eval-env-kwargs")


def _pairs(argv: list[str], flag: str) -> list[str]:
    """The ``key:value`` arguments that follow ``flag`` (nargs='+': up to the next option)."""
    out: list[str] = []
    for i, arg in enumerate(argv):
        if arg == flag:
            for value in argv[i + 1:]:
                if value.startswith("-"):
                    break
                out.append(value)
    return out


def store_dict(argv: list[str], flag: str) -> dict:
    """``flag``'s pairs evaluated as the zoo evaluates them (``eval`` in rl_zoo3.utils' namespace, so ``nn.ReLU``
    and ``dict(...)`` work as there), or a HarnessError naming the pair instead of the zoo's NameError."""
    import rl_zoo3.utils as zoo_utils

    out = {}
    for pair in _pairs(argv, flag):
        key, sep, value = pair.partition(":")
        if not sep or not key:
            raise HarnessError(f"{flag} {pair}: not a key:value pair (e.g. {flag} batch_size:256)")
        try:
            out[key] = eval(value, vars(zoo_utils))  # noqa: S307  (what the zoo does with it next)
        except Exception as err:  # noqa: BLE001  (any failure of the zoo's eval is a bad value)
            raise HarnessError(f"{flag} {pair}: {value!r} is not a Python value ({type(err).__name__}: {err}); "
                               f"numbers and True/False as they are, a string in quotes: "
                               f"{key}:\"'{value}'\"") from None
    return out


def shipped_conf(name: str):
    """The hyperparameter file we ship for ``--conf-file NAME``, where NAME is a file of maac_sb3/hyperparams with or
    without its ``.yml`` (``maac_forager``, ``maac_forager.yml``); None if there is none."""
    if os.sep in name or "/" in name:
        return None
    path = resources.files("maac_sb3") / "hyperparams" / (name if name.endswith(".yml") else f"{name}.yml")
    return path if path.is_file() else None


def prepare_argv(argv: list[str]) -> tuple[list[str], str | None, str | None]:
    """The zoo's argv plus what only we understand: (argv, extra sampler, resume dir)."""
    argv = _resume_identity(argv)
    algo = _value(argv, "--algo")
    if algo is None:
        argv = ["--algo", DEFAULT_ALGO, *argv]
        algo = DEFAULT_ALGO
    spec = get(algo)  # an unknown --algo fails here, listing ours
    env = _value(argv, "--env")
    if env is None:
        argv = [*argv, "--env", DEFAULT_ENV]
        env = DEFAULT_ENV
    check_env_id(env)
    parsed = {flag: store_dict(argv, flag) for flag in STORE_DICT_FLAGS}
    for flag in ("--env-kwargs", "--eval-env-kwargs"):  # a bad world fails here, before the zoo's dump
        config_for(env, **harness_env_kwargs(algo, parsed[flag]))
    conf = _value(argv, "--conf-file", "-conf")
    if conf is None:
        argv = [*argv, "--conf-file", str(resources.files("maac_sb3") / "hyperparams" / spec.hyperparams)]
    elif not os.path.exists(conf) and (shipped := shipped_conf(conf)) is not None:  # a preset we ship, by name
        argv = [*_drop(_drop(argv, "--conf-file"), "-conf"), "--conf-file", str(shipped)]
    sampler = _value(argv, "--sampler")
    extra = None
    if sampler is not None and sampler not in ZOO_SAMPLERS:
        if sampler not in EXTRA_SAMPLERS:
            raise HarnessError(f"--sampler {sampler} is not allowed; valid: "
                               f"{', '.join(ZOO_SAMPLERS + EXTRA_SAMPLERS)}")
        argv, extra = [*_drop(argv, "--sampler"), "--sampler", "random"], sampler
    resume = _value(argv, "--resume")
    if resume is not None:
        if not os.path.isdir(resume):
            raise HarnessError(f"--resume {resume}: no such run folder")
        argv = _drop(argv, "--resume")
    return argv, extra, resume


class GracefulStop:
    """SIGINT and SIGTERM stop a training run gracefully: the model is saved, and so is a checkpoint with its
    replay buffer at the step reached (with ``--save-freq``; ``--resume`` continues from there), then the
    process exits with 128 + the signal's number (130, 143), not 0 as a finished run does.

    While a MAAC or PPO run trains (``cooperative``), a signal only sets ``signum``: ``StopOnSignal`` ends
    ``learn`` at the next vector step, so an update round is never cut in half. Elsewhere (set-up, the other
    algorithms, a hyperparameter search) it raises KeyboardInterrupt, the zoo's Ctrl-C. SIGINT gets a handler
    even where the run was started with it ignored (a background job of a shell without job control, ``nohup
    ... &``), so ``kill -INT`` works on it too. A second signal while the run is stopping is ignored: the save
    finishes."""

    signum: int | None = None
    cooperative = False  # set by the experiment manager once StopOnSignal is among the callbacks

    @classmethod
    def install(cls) -> None:
        import signal

        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, cls._handler)

    @classmethod
    def _handler(cls, signum, _frame) -> None:
        if cls.signum is not None:
            return  # already stopping: let the save finish
        cls.signum = signum
        if not cls.cooperative:
            raise KeyboardInterrupt

    @classmethod
    def exit_code(cls) -> int:
        return 0 if cls.signum is None else 128 + cls.signum


def main(argv: list[str] | None = None) -> None:
    import rl_zoo3.train as zoo_train

    import maac_sb3  # noqa: F401  (registers the env ids)

    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__)
    try:
        argv, extra_sampler, resume = prepare_argv(argv)
    except user_errors() as err:
        raise SystemExit(f"maac_sb3.train: error: {err}") from None
    register()
    ForagingExperimentManager.extra_sampler = extra_sampler
    ForagingExperimentManager.resume_dir = resume
    zoo_train.ExperimentManager = ForagingExperimentManager  # train() looks the name up at call time
    sys.argv = ["python -m maac_sb3.train", *argv]
    GracefulStop.install()
    ForagingExperimentManager.stop = GracefulStop
    try:
        zoo_train.train()
    except user_errors() as err:
        raise SystemExit(f"maac_sb3.train: error: {err}") from None
    except KeyboardInterrupt:  # a signal outside the training loop (set-up, loading): nothing to save yet
        print("Stopped by a signal before training could save anything", file=sys.stderr)
        sys.exit(GracefulStop.exit_code() or 130)
    if GracefulStop.signum is not None:
        print(f"Stopped by signal {GracefulStop.signum} at the step reached; the model and a checkpoint are saved "
              "(continue with --resume RUN_DIR)", file=sys.stderr)
        sys.exit(GracefulStop.exit_code())


if __name__ == "__main__":
    main()
