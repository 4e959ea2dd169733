"""What the paper's experiments share: the runs, where their models live, training, evaluation, output.

Every experiment script in benchmarks/paper/ evaluates committed models (benchmarks/paper/models/<name>.zip,
each with <name>.json: the run's manifest, env kwargs and learning curve) on seeded 1000-step episodes, and
writes CSV, a markdown table and a PNG into benchmarks/results/paper/. ``train(name)`` (``--retrain``) runs the
documented CLI for a run at the paper's scale, resuming a killed run from its last checkpoint, and copies the
result into models/.
"""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from maac_sb3.common.seeds import TEST_EPISODES, TEST_SEED, VALIDATION_EPISODES


ROOT = Path(__file__).resolve().parents[2]
MODELS = ROOT / "benchmarks" / "paper" / "models"
RESULTS = ROOT / "benchmarks" / "results" / "paper"
# training folders, git-ignored (checkpoints and replay buffers are large), relative to the repository root
# (the commands' cwd), as the commands name them
RUNS_REL = Path("runs") / "paper"
EPISODES = TEST_EPISODES  # 20; the paper averages 10
SEED = TEST_SEED  # the test worlds 1000..1019 (maac_sb3/common/seeds.py): never trained or selected on
MAX_STEPS = 1000  # the paper's test episodes

LAYOUT_IDS = {"random": "ForagingRandom-v0", "semi-clustered": "ForagingSemiClustered-v0",
              "clustered": "ForagingClustered-v0"}
BLOCKS_ID = "ForagingRandomBlocks-v0"


@dataclass(frozen=True)
class Run:
    name: str
    algo: str
    env: str
    note: str
    seed: int = 0
    env_kwargs: tuple[str, ...] = ()  # --env-kwargs on top of the hyperparameter file's (ablations)
    params: tuple[str, ...] = ()  # -params: hyperparameters on top of the file's (ablations)
    budget: int | None = None  # -n; None: the hyperparameter file's (the paper's scale)
    folder: str = str(RUNS_REL)  # the log folder (-f), relative to the repository root
    # its run folder (replay buffer included) was lost before its budget: its committed trace (models/<name>/:
    # validation scores and policy snapshots to where it got) is final, and gives a best on validation, no last
    lost: bool = False


RUN_LIST = [
    Run("maac_semi", "maac", "ForagingSemiClustered-v0", "35,000 episodes x 100 steps (paper)"),
    # more training seeds of maac_semi, each in its own log folder (the zoo numbers runs per env, not per seed).
    # Seeds 3 and up, not 1 and 2: the grid's n48_s1/_s2 (the first 1M of a seed 1/2 run) were trained on another
    # machine whose folders are gone, and the same seed trained again here is another run (docs/results.md §5).
    # Seed 3's folder was lost at 1.84M, seed 4's at 2.1M and seed 6's at 2.9M (their snapshots stay committed under
    # their names): each gives its best on validation from that trace; seed 5 is the second to reach the budget, and
    # seed 7 is to be the third (the last rows' third seed)
    *(Run(f"maac_semi_s{k}", "maac", "ForagingSemiClustered-v0", f"35,000 episodes x 100 steps (paper), training "
          f"seed {k}", seed=k, folder=str(RUNS_REL / "seeds" / f"maac_semi_s{k}"), lost=k in (3, 4, 6))
      for k in (3, 4, 5, 6, 7)),
    Run("maac_random", "maac", "ForagingRandom-v0", "35,000 episodes x 100 steps (paper)"),
    Run("maac_clustered", "maac", "ForagingClustered-v0", "35,000 episodes x 100 steps (paper)"),
    Run("maac_blocks", "maac", BLOCKS_ID, "30,000 episodes x 100 steps (paper)"),
    Run("cpfa_semi", "cpfa", "ForagingSemiClustered-v0", "GA 50 x 20 generations x 8 episodes"),
    Run("cpfa_blocks", "cpfa", BLOCKS_ID, "GA 50 x 20 generations x 8 episodes"),
    Run("ddsa", "ddsa", "ForagingSemiClustered-v0", "no parameters"),
]
RUNS = {r.name: r for r in RUN_LIST}


SAMPLED = ":sampled"  # "maac_semi:sampled": the model acting by sampling its policy instead of its argmax


def seed_group(name: str) -> str:
    """The run a seed run repeats with another training seed: ``maac_semi_s2`` -> ``maac_semi`` (a name without
    the suffix is seed 0's)."""
    return re.sub(r"_s\d+$", "", name)


def seed_runs(group: str, which: str | None = None) -> list[str]:
    """The committed runs of ``group`` (itself and its ``_s<k>`` seed runs), seed 0 first; for its best on validation
    (``which="best"``) also the runs lost before their budget, from their final committed traces."""
    return sorted((r.name for r in RUN_LIST if seed_group(r.name) == group
                   and (available(r.name) or which == "best" and lost_trace(r.name))), key=lambda n: RUNS[n].seed)


def lost_trace(name: str) -> bool:
    """Whether ``name`` is a run lost before its budget (never published) whose committed trace stands in for it
    (``run_record``: models/<run>/progress.json)."""
    run = RUNS.get(base_name(name))
    return bool(run and run.lost and not available(run.name) and run_record(run.name))


def base_name(name: str) -> str:
    """The committed model a controller entry names (``maac_semi:sampled`` -> ``maac_semi``)."""
    return name.removesuffix(SAMPLED)


def model_path(name: str) -> Path:
    return MODELS / f"{base_name(name)}.zip"


# the paper runs as they trained on 256 resources, before the preset moved to the paper's 48 (docs/results.md §5):
# kept as the ablation they are, under their names, for the diagnostics written about them
N256 = MODELS / "n256"


def available(name: str) -> bool:
    return model_path(name).exists()


def run_dir(run: Run) -> Path:
    return ROOT / run.folder / run.algo / f"{run.env}_1"


def checkpoints(run: Run) -> list[tuple[int, Path]]:
    """(transitions, path) of every ``rl_model_<N>_steps.zip`` the run's training left, oldest first."""
    from maac_sb3.harness.runs import checkpoints as run_checkpoints

    return [(steps, Path(path)) for steps, path in run_checkpoints(run_dir(run))]


def preset(run: Run) -> dict:
    """The hyperparameters the run's algorithm ships for its env (maac_sb3/hyperparams/<algo>.yml), {} if none."""
    import yaml

    path = ROOT / "maac_sb3" / "hyperparams" / f"{run.algo}.yml"
    if not path.exists():
        return {}
    data = yaml.safe_load(path.read_text()) or {}
    return dict(data.get(run.env) or data.get("default") or {})


def budget(run: Run) -> int | None:
    """The transitions the run trains for: its own ``-n``, else its preset's ``n_timesteps``."""
    return run.budget if run.budget is not None else preset(run).get("n_timesteps")


def finished(run: Run) -> bool:
    """Its final model is saved at its budget. Ctrl-C saves the model too (the zoo's way), but the manifest then
    records fewer timesteps than the budget, and the run resumes like a killed one; so does a run started from a
    shorter one (``start_from``), whose manifest holds the shorter budget."""
    folder = run_dir(run)
    if not (folder / f"{run.env}.zip").exists():
        return False
    path = folder / "manifest.json"
    if not path.exists():
        return True  # a run from before manifests: its final model is all there is
    manifest = json.loads(path.read_text())
    intended = (budget(run) or 0) if run.algo == "maac" else 0
    return manifest.get("timesteps", 0) >= max(manifest.get("budget_timesteps", 0), intended)


def _shown(path: Path) -> str:
    """A path as the commands name it: relative to the repository root when it is inside."""
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


# hyperparameters that change how a run stores its experience, not what it learns from (the same samples either way:
# tests/maac/test_maac_sb3.py), and the budget, which start_from extends
STORAGE_ONLY = {"optimize_memory_usage", "n_timesteps"}


def start_from(run: Run, source: Run) -> None:
    """Begin ``run`` from the finished shorter run ``source`` (a grid row of the same preset): copy its run folder
    and TensorBoard log into ``run``'s, so that training resumes it to ``run``'s budget instead of repeating its
    transitions. Refused unless both are the same algorithm, env id, training seed and world (every field) with the
    same hyperparameters but for the budget, how experience is stored, and what ``run``'s own ``-params`` change
    (a grid row that goes on from another with one change, e.g. a larger replay buffer): those are written into
    the copied config.yml, which the resumed segments train with, and then the manifest's ``started_from`` says
    from what and with which values changed. The manifest keeps the source's first segment and its command, so the
    record says where the run began."""
    import dataclasses

    from maac_sb3.evaluate import parse_env_kwargs
    from maac_sb3.harness.runs import trained_world
    from mpe_foraging.lookup import config_for

    src, dst = run_dir(source), run_dir(run)
    if dst.exists():
        raise SystemExit(f"{run.name}: {_shown(dst)} exists already; start_from only begins a new run")
    if not finished(source):
        raise SystemExit(f"{run.name}: {source.name} has not finished ({_shown(src)})")
    import yaml

    with open(src / run.env / "config.yml") as f:
        saved = dict(yaml.load(f, Loader=yaml.UnsafeLoader))  # the zoo's own record of the hyperparameters used
    from maac_sb3.harness.experiment import ZOO_KEYS, constructor_arguments

    changed = parse_env_kwargs(list(run.params))  # the same key:value syntax as -params
    unknown = sorted(set(changed) - ZOO_KEYS - constructor_arguments(run.algo))
    if unknown:  # a resumed run would load a misspelt key without a word
        raise SystemExit(f"{run.name}: -params {unknown[0]!r} is not a {run.algo} hyperparameter")
    wanted = {**preset(run), **changed}
    ignored = STORAGE_ONLY | {"env_kwargs"} | set(changed)  # the world is compared field by field below
    differ = sorted(k for k in set(saved) | set(wanted) if k not in ignored and saved.get(k) != wanted.get(k))
    fresh = json.loads(json.dumps(dataclasses.asdict(config_for(run.env, **{
        **wanted.get("env_kwargs", {}), **parse_env_kwargs(list(run.env_kwargs))}))))
    recorded = trained_world(str(src), source.env)
    if isinstance(recorded, dict):  # a field added after the source trained: it trained with its default (off)
        defaults = json.loads(json.dumps(dataclasses.asdict(config_for(source.env))))
        recorded = {**{k: v for k, v in defaults.items() if k not in recorded}, **recorded}
    checks = [(source.algo == run.algo, f"algorithm {source.algo} against {run.algo}"),
              (source.env == run.env, f"env {source.env} against {run.env}"),
              (source.seed == run.seed, f"training seed {source.seed} against {run.seed}"),
              (not source.params, f"-params on {source.name}"),
              (not differ, f"hyperparameters {', '.join(differ)}"),
              (recorded == fresh, "the world it trained in")]
    bad = [why for ok, why in checks if not ok]
    if bad:
        raise SystemExit(f"{run.name} cannot start from {source.name}: they differ in " + "; ".join(bad))
    dst.parent.mkdir(parents=True, exist_ok=True)
    # the replay buffers are gigabytes and never written again: hard links; everything else is a copy
    shutil.copytree(src, dst, copy_function=lambda a, b: os.link(a, b) if a.endswith(".pkl") else shutil.copy2(a, b))
    if changed:  # the resumed segments read the run's hyperparameters from its config.yml
        config = dst / run.env / "config.yml"
        with open(config) as f:
            record = yaml.load(f, Loader=yaml.UnsafeLoader)  # the zoo's OrderedDict, written back as it was
        for k, v in changed.items():
            record[k] = v
        with open(config, "w") as f:
            yaml.dump(record, f)
        manifest = json.loads((dst / "manifest.json").read_text())
        # "timesteps": where the source's run ended (training goes on from its newest checkpoint at or below it)
        manifest["started_from"] = {"run": source.name, "folder": _shown(src), "timesteps": manifest["timesteps"],
                                    "changed": {k: [saved.get(k), v] for k, v in changed.items()}}
        (dst / "manifest.json").write_text(json.dumps(manifest, indent=1))
    tb_src, tb_dst = ROOT / source.folder / "tb" / source.env, ROOT / run.folder / "tb" / run.env
    if tb_src.is_dir():
        for folder in sorted(tb_src.glob(f"{source.algo.upper()}_*")):
            shutil.copytree(folder, tb_dst / folder.name)


def train_command(run: Run) -> list[str]:
    """The documented CLI for ``run``: a fresh start, ``--resume`` for a killed or stopped one, [] for a finished
    one."""
    folder = run_dir(run)
    if finished(run):
        return []
    cmd = [sys.executable, "-m", "maac_sb3.train", "--algo", run.algo, "--env", run.env, "-f", run.folder,
           "--seed", str(run.seed), "-tb", str(Path(run.folder) / "tb")]
    if run.algo != "maac":
        cmd += ["--eval-freq", "-1"]
    if run.budget is not None:
        cmd += ["-n", str(run.budget)]
    elif run.algo == "maac" and folder.is_dir() and budget(run):
        cmd += ["-n", str(budget(run))]  # resumed: this run's budget, not its manifest's (start_from's is shorter)
    if run.algo == "maac":  # checkpoints, and validation on the validation worlds, every 100k transitions
        cmd += ["--save-freq", "100000", "--eval-freq", "100000", "--eval-episodes", str(VALIDATION_EPISODES)]
    if run.algo == "cpfa":
        cmd += ["--storage", str(Path(run.folder) / f"{run.name}.log"), "--study-name", run.name]
    if run.algo == "ddsa":
        cmd += ["-n", "1000"]
    if folder.is_dir() and not checkpoints(run):
        shutil.rmtree(folder)  # killed before its first checkpoint: nothing to resume (a GA resumes from its storage)
    if folder.is_dir():  # a killed run: continue from its newest checkpoint with the world it started with
        return cmd + ["--resume", str(Path(run.folder) / run.algo / folder.name)]  # as -f names it
    return cmd + (["--env-kwargs", *run.env_kwargs] if run.env_kwargs else []) + \
        (["-params", *run.params] if run.params else [])


def run_training(cmd: list[str], heartbeat=None, every_s: float = 60.0) -> None:
    """Run a training command from the repository root; a run stopped by a signal (exit 130/143: it saved a
    checkpoint) or a failure ends this script with the same code and one line, not a traceback. ``heartbeat``
    (optional) is called every ``every_s`` seconds while it runs (a grid study's worker says it is alive)."""
    print("$ python", " ".join(cmd[1:]), flush=True)
    proc = subprocess.Popen(cmd, cwd=ROOT)
    try:
        while True:
            try:
                code = proc.wait(timeout=every_s if heartbeat is not None else None)
                break
            except subprocess.TimeoutExpired:
                try:
                    heartbeat()
                except Exception as err:  # e.g. a database hiccup: the run goes on; a later beat may get through
                    print(f"heartbeat failed ({type(err).__name__}: {err}); training goes on", flush=True)
    except KeyboardInterrupt:  # Ctrl-C reached the run too (one process group): let it save its checkpoint
        proc.wait()
        raise
    except BaseException:  # this script is ending otherwise: stop the run the way Ctrl-C does, and wait for it
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.wait()
        raise
    if code in (130, 143):
        raise SystemExit(f"training stopped by a signal (exit {code}) after saving a checkpoint; run this script "
                         "again to resume it")
    if code:
        raise SystemExit(f"training failed with exit code {code}")


def train(name: str) -> None:
    """Train (or resume) one run with the documented CLI, then copy its model and record into models/."""
    run = RUNS[name]
    cmd = train_command(run)
    if cmd:
        run_training(cmd)
    publish(run)


CURVE_TAGS = ("foraging/collected", "rollout/ep_rew_mean", "ga/best_so_far", "foraging/agent_collisions",
              "foraging/block_collisions")


def learning_curve(run: Run, tags: tuple[str, ...] = CURVE_TAGS) -> list[dict]:
    """The scalars ``tags`` (default: the foraging metrics and ``rollout/ep_rew_mean``) per logged step, from the
    run's TensorBoard log."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tb_root = ROOT / run.folder / "tb" / run.env
    tag_runs = sorted(tb_root.glob(f"{run.algo.upper()}_*")) if tb_root.is_dir() else []
    rows: dict[int, dict] = {}
    for folder in tag_runs:
        acc = EventAccumulator(str(folder), size_guidance={"scalars": 0})
        acc.Reload()
        for tag in tags:
            if tag in acc.Tags()["scalars"]:
                for e in acc.Scalars(tag):
                    rows.setdefault(int(e.step), {"step": int(e.step)})[tag] = float(e.value)
    return [rows[k] for k in sorted(rows)]


CHECKPOINT_STEP = 100_000  # a MAAC run's checkpoints, validation and policy snapshots come every 100k transitions


def checkpoint_marks(run: Run) -> dict[int, Path]:
    """The run's checkpoints at every 100k transitions (to within one vector step), by their 100k mark."""
    out = {}
    for steps, path in checkpoints(run):
        mark = round(steps / CHECKPOINT_STEP) * CHECKPOINT_STEP
        if mark and abs(steps - mark) <= 1000:
            out[mark] = path
    return out


def hyperparameters(model) -> dict:
    """A MAAC model's training hyperparameters, JSON-able: every constructor argument it keeps (the harness's list of
    them), with its transition count."""
    from maac_sb3.harness.experiment import constructor_arguments

    keys = sorted(constructor_arguments("maac") - {"policy", "tensorboard_log", "verbose", "device"})
    out = {k: getattr(model, k) for k in [*keys, "n_envs", "num_timesteps"] if hasattr(model, k)}
    return json.loads(json.dumps(out, default=str))


def write_snapshot(run: Run, mark: int, checkpoint: Path, path: Path, test_world: dict) -> None:
    """A commit-sized policy snapshot (the actors alone, maac_sb3/maac/snapshot.py) of one MAAC checkpoint, with the
    run's whole record: the world it trained in (every field), the world it is tested in, its hyperparameters and
    its manifest (commands, seeds, budgets, wall time, machine)."""
    from maac_sb3 import MAAC
    from maac_sb3.maac.snapshot import save_policy_snapshot

    model = MAAC.load(checkpoint, device="cpu")
    manifest = checkpoint.parent / "manifest.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    save_policy_snapshot(model, str(path), run=run.name, transitions=mark, env=run.env,
                         env_kwargs=list(run.env_kwargs), params=list(run.params), seed=run.seed,
                         test_world=test_world, world=getattr(model, "world", None),
                         hyperparameters=hyperparameters(model),
                         manifest=json.loads(manifest.read_text()) if manifest.exists() else None)


def snapshot_path(name: str, mark: int) -> Path:
    """A paper run's policy snapshot at ``mark`` transitions: benchmarks/paper/models/<name>/<mark>.pt."""
    return MODELS / base_name(name) / f"{mark}.pt"


def snapshot_marks(name: str) -> list[int]:
    """The transitions of a paper run's committed policy snapshots, oldest first; none where the run is being trained
    again over its published record (a progress.json beside <name>.json): those snapshots are the new run's, not the
    record's, so until it is published the record stands alone (a run committed before snapshots: its zip)."""
    if available(name) and progress_path(name).exists():
        return []
    return sorted(int(p.stem) for p in (MODELS / base_name(name)).glob("*.pt") if p.stem.isdigit())


def validation_rows(folder: Path) -> list[dict]:
    """A MAAC run's validation scores (its validation.csv, written during training) by 100k mark."""
    path = folder / "validation.csv"
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return [{"transitions": round(int(r["timesteps"]) / CHECKPOINT_STEP) * CHECKPOINT_STEP,
                 "collected": float(r["collected"]), "collected_ci95": float(r["collected_ci95"])}
                for r in csv.DictReader(f)]


def publish(run: Run) -> None:
    """Copy a finished run's model, manifest, env kwargs and learning curve into benchmarks/paper/models/; for MAAC
    also its validation scores and a policy snapshot of every 100k checkpoint (models/<name>/<transitions>.pt), so
    its best-on-validation model and its checkpoint table regenerate from git once the run folder is gone."""
    from maac_sb3.common.evaluation import test_world_kwargs
    from maac_sb3.harness.runs import trained_env_kwargs

    folder = run_dir(run)
    MODELS.mkdir(parents=True, exist_ok=True)
    env_kwargs = trained_env_kwargs(str(folder), run.env)
    if run.algo == "maac":  # first: it stops on a folder that is another run than the committed trace
        write_snapshots(run, test_world_kwargs(env_kwargs))
    shutil.copyfile(folder / f"{run.env}.zip", model_path(run.name))
    manifest = json.loads((folder / "manifest.json").read_text()) if (folder / "manifest.json").exists() else {}
    record = {"run": run.__dict__, "env_kwargs": env_kwargs, "manifest": manifest,
              "learning_curve": learning_curve(run)}
    if run.algo == "maac":
        record["validation"] = validation_rows(folder)
    (MODELS / f"{run.name}.json").write_text(json.dumps(record, indent=1))
    progress_path(run.name).unlink(missing_ok=True)  # published: the record above replaces it


def snapshot_checkpoint(run: Run, mark: int, checkpoint: Path, path: Path, test_world: dict) -> None:
    """``write_snapshot`` where ``path`` is not committed yet; where it is, the checkpoint must hold its actors bit
    for bit. A run trained again from 0 after its folder was lost continues the committed trace only if it is the
    same run; on a machine whose kernels round differently it is another run, and this stops before the trace mixes
    the two."""
    import tempfile

    from maac_sb3.maac.snapshot import actor_difference

    if not path.exists():
        write_snapshot(run, mark, checkpoint, path, test_world)
        return
    with tempfile.TemporaryDirectory() as tmp:
        write_snapshot(run, mark, checkpoint, Path(tmp) / path.name, test_world)
        difference = actor_difference(str(path), str(Path(tmp) / path.name))
    if difference != 0.0:
        raise SystemExit(f"{run.name}: the checkpoint {_shown(checkpoint)} is another run than the committed snapshot "
                         f"{_shown(path)} (actor weights differ by up to {difference:.3g}); retire the committed "
                         f"trace (git rm it) or train this seed under a new name")


def write_snapshots(run: Run, test_world: dict) -> list[int]:
    """A policy snapshot of each of the run's 100k checkpoints (models/<name>/<transitions>.pt), each one already
    committed checked against its checkpoint (``snapshot_checkpoint``); returns their marks."""
    marks = checkpoint_marks(run)
    for mark, checkpoint in marks.items():
        snapshot_checkpoint(run, mark, checkpoint, snapshot_path(run.name, mark), test_world)
    return list(marks)


def progress_path(name: str) -> Path:
    """Where a MAAC run still training keeps its committed trace's record (``write_progress``)."""
    return MODELS / base_name(name) / "progress.json"


def write_progress(run: Run) -> Path:
    """The committed trace of a MAAC run still training (one that outlives its run folder): a policy snapshot of every
    100k checkpoint so far (models/<name>/<transitions>.pt, which ``publish`` keeps) and models/<name>/progress.json
    with its validation scores and manifest. Nothing reads it as a published run: that needs <name>.zip."""
    from maac_sb3.common.evaluation import test_world_kwargs
    from maac_sb3.harness.runs import trained_env_kwargs

    folder = run_dir(run)
    if run.algo != "maac" or not folder.is_dir():
        raise SystemExit(f"{run.name}: no MAAC run folder at {_shown(folder)}")
    last = max(write_snapshots(run, test_world_kwargs(trained_env_kwargs(str(folder), run.env))), default=0)
    manifest = json.loads((folder / "manifest.json").read_text()) if (folder / "manifest.json").exists() else {}
    # the scores of the marks snapshotted here, no later: the run trains on while the snapshots are written, so a
    # newer checkpoint's score may be in validation.csv by now, and a trace must never select a mark it does not hold
    validation = [r for r in validation_rows(folder) if r["transitions"] <= last]
    path = progress_path(run.name)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"run": run.__dict__, "in_progress": True, "validation": validation,
                                "manifest": manifest}, indent=1))
    return path


def record(name: str) -> dict:
    path = MODELS / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else {}


def run_record(name: str) -> dict:
    """A paper run's committed record: once published, models/<run>.json; before, its trace's (a MAAC run still
    training or lost: models/<run>/progress.json, with its validation scores and manifest so far); {} without."""
    name = base_name(name)
    if (MODELS / f"{name}.json").exists():
        return record(name)
    trace = progress_path(name)
    return json.loads(trace.read_text()) if trace.exists() else {}


def validation_of(name: str) -> list[dict]:
    """A MAAC paper run's committed validation scores (``run_record``'s)."""
    return run_record(name).get("validation") or []


def evaluate(name: str, env_id: str, episodes: int = EPISODES, seed: int = SEED):
    """The committed model ``name`` on ``episodes`` seeded 1000-step episodes of ``env_id``.

    MAAC acts by its argmax, as the reference implementation evaluates (and SB3's ``deterministic=True``);
    ``<name>:sampled`` samples its policy instead, as it acted in training."""
    from maac_sb3.evaluate import evaluate as evaluate_model

    run = RUNS[base_name(name)]
    # the training world's kwargs (e.g. max_steps 100) do not carry over: the test world is env_id as shipped
    return evaluate_model(run.algo, str(model_path(name)), None, env_id, episodes, MAX_STEPS, seed,
                          deterministic=not name.endswith(SAMPLED), progress=False)


def evaluate_snapshot(path: Path, env_id: str, episodes: int = EPISODES, deterministic: bool = True):
    """A policy snapshot on ``episodes`` seeded 1000-step episodes of ``env_id``'s test world (what the robots observe
    kept from training, as the snapshot records it); sampled actions come from a fixed torch seed."""
    import torch as th

    from maac_sb3.common.evaluation import run_episodes
    from maac_sb3.common.vec_env import ForagingVecEnv
    from maac_sb3.maac.snapshot import load_policy_snapshot
    from mpe_foraging.lookup import config_for

    th.manual_seed(0)  # sampled rows draw their actions from torch's generator: the same draws every run
    snap = load_policy_snapshot(str(path))
    world = config_for(env_id, **{**snap.meta.get("test_world", {}), "max_steps": MAX_STEPS})
    env = ForagingVecEnv(episodes, env_id, config=world)
    return run_episodes(snap, SEED + np.arange(episodes), env=env, deterministic=deterministic)


SELECTIONS = ("best", "last")  # a MAAC run's model: its best checkpoint on the validation worlds, or its last


def selected_mark(name: str, which: str) -> int | None:
    """The transitions of a committed MAAC run's ``which`` model: its best on validation (the committed validation
    scores; the earliest of equals) or its last snapshot. None without the record."""
    if which == "best":
        rows = validation_of(name)
        return max(rows, key=lambda r: (r["collected"], -r["transitions"]))["transitions"] if rows else None
    marks = snapshot_marks(name)
    return max(marks) if marks else None


def selected_model(name: str, which: str) -> Path | None:
    """What ``which`` (best on validation or last) of a committed MAAC run is: the selected mark's policy snapshot,
    or for a run committed before snapshots its zip as its last model (and no best); None without one."""
    mark = selected_mark(name, which)
    if mark is not None and mark in snapshot_marks(name):
        return snapshot_path(name, mark)
    return model_path(name) if which == "last" and available(name) else None


def evaluate_selected(name: str, which: str, env_id: str, episodes: int = EPISODES, deterministic: bool = True):
    """A committed MAAC run's best-on-validation or last model (``selected_model``) on the test episodes of
    ``env_id``; None without one."""
    model = selected_model(name, which)
    if model is None:
        return None
    if model.suffix == ".pt":
        return evaluate_snapshot(model, env_id, episodes, deterministic)
    return evaluate(base_name(name) + ("" if deterministic else SAMPLED), env_id, episodes)


def over_seeds(per_seed: list) -> tuple[float, float, str]:
    """Mean and 95 % CI half-width of per-seed samples: over the seeds' means (Student t, so it holds the spread
    between training seeds and, through each mean, the test episodes') with more than one seed, else over the one
    seed's episodes. The third value says which."""
    if len(per_seed) > 1:
        m, h = mean_ci([float(np.mean(x)) for x in per_seed])
        return m, h, "seeds"
    m, h = mean_ci(per_seed[0])
    return m, h, "episodes"


WHICH = {"best": "best on validation", "last": "last"}


@dataclass(frozen=True)
class Entry:
    """A row of an experiment: a committed model (CPFA, DDSA: ``name``), or a MAAC run over its committed training
    seeds (``name`` the seed-0 run, e.g. maac_semi with maac_semi_s1, ...; ``which`` its model, best on validation
    or last; acting by argmax or sampling)."""

    label: str
    name: str
    which: str | None = None
    deterministic: bool = True


def maac_entries(group: str) -> list[Entry]:
    """MAAC's four rows for the run ``group`` over its seeds: best on validation and last, by argmax and sampled.
    Every published MAAC row gives both selections."""
    return [Entry(f"MAAC{'' if det else ' sampled'}, {WHICH[which]}", group, which, det)
            for det in (True, False) for which in SELECTIONS]


def entry_runs(entry: Entry) -> list[str]:
    """The committed runs an entry's numbers come from (MAAC: each training seed's)."""
    if entry.which is not None:
        return [n for n in seed_runs(entry.name, entry.which) if selected_model(n, entry.which) is not None]
    return [entry.name] if available(entry.name) else []


_RESULTS_CACHE: dict = {}


def results_by_run(entry: Entry, env_id: str, episodes: int = EPISODES) -> dict:
    """The entry's test results on ``env_id`` by run: one evaluation per committed training seed of a MAAC entry
    (each seed's selected model; a seed without it, e.g. no validation record, is left out), one for the others;
    {} if none. Kept for the process, so reproduce.py's experiments and headline evaluate each model once."""
    key = (entry.name, entry.which, entry.deterministic, env_id, episodes, str(MODELS), MAX_STEPS)
    if key not in _RESULTS_CACHE:
        if entry.which is None:
            got = {entry.name: evaluate(entry.name, env_id, episodes)} if available(entry.name) else {}
        else:
            got = {n: evaluate_selected(n, entry.which, env_id, episodes, entry.deterministic)
                   for n in entry_runs(entry)}
        _RESULTS_CACHE[key] = got
    return _RESULTS_CACHE[key]


def results(entry: Entry, env_id: str, episodes: int = EPISODES) -> list:
    """``results_by_run``'s evaluations, seed 0 first."""
    return list(results_by_run(entry, env_id, episodes).values())


def entry_marks(entry: Entry) -> list[tuple[str, int | None]]:
    """(run, transitions of its selected model) for each seed of a MAAC entry that has one."""
    if entry.which is None:
        return []
    return [(n, selected_mark(n, entry.which)) for n in entry_runs(entry)]


def stat(res: list, metric) -> tuple[float, float, str]:
    """``metric(result)`` (per test episode) over an entry's results: over_seeds (the seeds' means with more than
    one seed, else the episodes)."""
    return over_seeds([np.asarray(metric(r), dtype=float) for r in res])


def pm_stat(res: list, metric, digits: int = 1) -> str:
    m, h, _ = stat(res, metric)
    return pm_ci(m, h, digits)


def seeds_note(entries: list[Entry]) -> list[str]:
    """The line that says which MAAC runs (training seeds) and selected models an experiment's MAAC rows use."""
    maac = [e for e in entries if e.which is not None]
    if not maac:
        return []
    parts = []
    for e in maac:
        marks = entry_marks(e)
        if marks and e.deterministic:
            parts.append(f"{WHICH[e.which]}: " + ", ".join(f"`{n}` at {m:,}" if m else f"`{n}` (its final model)"
                                                           for n, m in marks))
    runs = sorted({n for e in maac for n in entry_runs(e)}, key=lambda n: (RUNS[n].seed, n))
    text = (f"MAAC over its committed training seeds ({', '.join(f'`{n}`' for n in runs) or 'none'}): a MAAC cell is "
            "the mean over the seeds with a 95 % CI over the seeds' means (with one seed, over its test episodes); "
            "each seed contributes its model selected on the validation worlds (best on validation) or its last, "
            "acting by argmax (as the reference evaluates) or sampling its policy (as in training).")
    lost = [n for n in runs if lost_trace(n)]
    if lost:
        reach = ", ".join(f"`{n}` at {lost_reach(n):,}" for n in lost)
        text += (f" Lost before their budget with their run folders ({reach} transitions), "
                 f"{'these give' if len(lost) > 1 else 'this gives'} a best on validation from the committed trace "
                 "and no last model.")
    return ["", text + (" Models: " + "; ".join(parts) + "." if parts else "")]


def lost_reach(name: str) -> int:
    """The transitions a lost run's committed trace reached: its manifest's, as its last segment saved them (a trace
    written before the run's first manifest: its last snapshot's mark)."""
    reached = (run_record(name).get("manifest") or {}).get("timesteps")
    return int(reached) if reached is not None else max(snapshot_marks(name), default=0)


def mean_ci(x) -> tuple[float, float]:
    from maac_sb3.common.evaluation import mean_ci as ci

    return ci(x)


def pm_ci(mean: float, ci95: float, digits: int = 1) -> str:
    """A mean and CI half-width already measured, as ``pm`` writes them."""
    from maac_sb3.evaluate import _pm

    return _pm(float(mean), float(ci95), digits)


def pm(x, digits: int = 1) -> str:
    from maac_sb3.evaluate import _pm

    return _pm(*mean_ci(x), digits)


def write_csv(path: Path, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)


def write_md(path: Path, title: str, lines: list[str]) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    text = "\n".join([f"# {title}", "", *lines]) + "\n"
    path.write_text(text)
    return text


def missing_note(names: list[str]) -> list[str]:
    gone = [n for n in dict.fromkeys(map(base_name, names)) if not available(n)]
    if not gone:
        return []
    return ["", "**Not yet trained** (no committed model): " + ", ".join(
        f"`{n}` ({RUNS[n].note}; `python benchmarks/paper/reproduce.py --retrain {n}`)" for n in gone) + "."]


def provenance(names: list[str]) -> list[str]:
    """One line per model: its budget, wall time and machine, from its manifest."""
    lines = ["", "Models (benchmarks/paper/models/, each with its manifest):", ""]
    for n in dict.fromkeys(map(base_name, names)):
        if not available(n) and not lost_trace(n):
            continue
        m = run_record(n).get("manifest", {})
        segs = m.get("segments", [])
        machine = segs[-1]["machine"]["cpu"] if segs else "unknown"
        lost = f" (lost there with its run folder: its committed trace, models/{n}/)" if lost_trace(n) else ""
        lines.append(f"* `{n}`: {RUNS[n].algo} trained on {RUNS[n].env}, {m.get('timesteps', '?')} timesteps "
                     f"of a budget of {m.get('budget_timesteps', '?')}{lost}, {m.get('wall_seconds_total', '?')} s "
                     f"of training in {len(segs)} segment(s) on {machine}")
    return lines


def figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def seeds_line(episodes: int = EPISODES, seed: int = SEED) -> str:
    return (f"{episodes} seeded {MAX_STEPS}-step episodes per cell (world seeds {seed}..{seed + episodes - 1}, the "
            "same for every controller), mean ± 95 % CI (Student t).")



def save_figure(fig, ax, name: str, ylabel: str | None = None, title: str | None = None) -> None:
    """The finishing touches every experiment's figure shares, then benchmarks/results/paper/<name>.png."""
    plt = figure()
    if ylabel:
        ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, fontsize=10)
    if ax.get_legend_handles_labels()[0]:
        ax.legend()
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    RESULTS.mkdir(parents=True, exist_ok=True)
    fig.savefig(RESULTS / f"{name}.png", dpi=120)
    plt.close(fig)


def cli(run, doc: str) -> None:
    """``python <experiment>.py [--episodes N]``: run it and print its markdown (N defaults to ``run``'s default)."""
    import argparse
    import inspect

    p = argparse.ArgumentParser(description=doc.split("\n")[0])
    p.add_argument("--episodes", type=int, default=inspect.signature(run).parameters["episodes"].default)
    print(run(p.parse_args().episodes))
