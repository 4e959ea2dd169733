"""``python -m maac_sb3.evaluate``: one evaluation harness for every saved model of every algorithm.

    python -m maac_sb3.evaluate --algo ddsa -f logs --env ForagingSemiClustered-v0 [--episodes 10]
        [--max-steps 1000] [--seed 1000] [--exp-id 0 | --model PATH] [--load-best | --load-checkpoint N]
    python -m maac_sb3.evaluate --compare maac ddsa cpfa -f logs --env ForagingSemiClustered-v0

Runs seeded episodes (episode i on world seed ``seed + i``, the same seeds for every model) on the batched
world and prints, as mean ± 95 % CI (Student t) over the episodes: resources collected at every 100 steps, the
physical ceiling of each episode's layout at those steps (maac_sb3/common/ceiling.py) and collected ÷ ceiling,
agent-agent and agent-block collisions. Writes CSV (the table) and JSON (the table and every episode) into the
run folder, or ``--output``. The episode length and the world are the training run's (its saved env_kwargs),
except ``--max-steps`` (default 1000, the paper's test episodes) and any ``--env-kwargs``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import re
import time
from dataclasses import dataclass

import numpy as np

from maac_sb3.common.evaluation import EpisodeResults, mean_ci, run_episodes
from maac_sb3.common.machine import command_line
from maac_sb3.common.seeds import TEST_SEED
from maac_sb3.common.vec_env import ForagingVecEnv, config_for
from maac_sb3.harness import (NAMES, HarnessError, check_env_id, check_model_fits, evaluation_env_kwargs, find_model,
                              load_for_predict, run_folder_env, run_folder_name, trained_world, user_errors)

DEFAULT_SEED = TEST_SEED  # the test worlds (maac_sb3/common/seeds.py): comparable with the published tables


def parse_env_kwargs(pairs: list[str] | None) -> dict:
    """``k:v`` pairs, values as Python literals (as rl_zoo3's ``--env-kwargs``)."""
    import ast

    out = {}
    for pair in pairs or []:
        if ":" not in pair:
            raise HarnessError(f"--env-kwargs {pair!r} is not allowed: use key:value, e.g. max_steps:500")
        key, value = pair.split(":", 1)
        try:
            out[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            out[key] = value
    return out


def evaluate(algo: str, model_path: str, run_dir: str | None, env_id: str, episodes: int, max_steps: int,
             seed: int, env_kwargs: dict | None = None, deterministic: bool = True,
             progress: bool = True) -> EpisodeResults:
    """Evaluate one saved model on ``episodes`` seeded worlds; returns the per-episode metrics.

    The world is ``env_id``'s test world for the training run (``run_dir``'s saved config, if any: what its robots
    observe is kept, its resource count, episode length and reward are not), then ``env_kwargs``, then
    ``max_steps``."""
    kwargs = evaluation_env_kwargs(algo, run_dir, env_id, env_kwargs, max_steps, model_path)
    world = config_for(env_id, **kwargs)
    if world.n_checkpoints == 0:
        raise HarnessError(f"--max-steps {max_steps} is shorter than the world's metrics_interval "
                           f"({world.metrics_interval}), the steps between the table's rows: give at least that, or "
                           "--env-kwargs metrics_interval:N")
    model = load_for_predict(algo, model_path)
    env = ForagingVecEnv(episodes, env_id, **kwargs)
    check_model_fits(algo, model, env)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=max_steps, desc=f"{algo} on {env_id}", unit="step", leave=False)
    on_progress = (lambda t: bar.update(t - bar.n)) if bar is not None else None
    try:
        return run_episodes(model, seed + np.arange(episodes), env=env, deterministic=deterministic,
                            on_progress=on_progress, progress_every=10)
    finally:
        if bar is not None:
            bar.close()


def summary_rows(name: str, res: EpisodeResults) -> list[dict]:
    """The table of one model: one row per metric (and per checkpoint step)."""
    rows = []
    for j, step in enumerate(res.checkpoints):
        m, h = mean_ci(res.collected_at[:, j])
        cm, ch = mean_ci(res.ceiling_at[:, j])
        fm, fh = mean_ci(res.collected_at[:, j] / np.maximum(res.ceiling_at[:, j], 1))
        rows.append(dict(model=name, metric="collected", step=int(step), mean=m, ci95=h, ceiling=cm,
                         ceiling_ci95=ch, fraction_of_ceiling=fm, fraction_ci95=fh))
    for metric in ("agent_collisions", "block_collisions", "pickups"):
        m, h = mean_ci(getattr(res, metric))
        rows.append(dict(model=name, metric=metric, step=int(res.checkpoints[-1]), mean=m, ci95=h))
    return rows


def _pm(mean: float, half: float, digits: int = 1) -> str:
    if np.isnan(half):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {half:.{digits}f}"


def format_table(results: dict[str, EpisodeResults], env_id: str, seeds: np.ndarray) -> str:
    names = list(results)
    first = results[names[0]]
    head = (f"{env_id}: {len(seeds)} episodes (world seeds {seeds[0]}..{seeds[-1]}), "
            f"{int(first.checkpoints[-1])} steps; mean ± 95 % CI")
    # the ceiling depends on the layout and the controller's speed cap: one column per distinct ceiling
    groups: list[tuple[list[str], EpisodeResults]] = []
    for n in names:
        for members, r in groups:
            if np.array_equal(results[n].ceiling_at, r.ceiling_at):
                members.append(n)
                break
        else:
            groups.append(([n], results[n]))
    ceilings = [r for _, r in groups]
    ceiling_cols = ["ceiling"] if len(groups) == 1 else [f"ceiling ({', '.join(m)})" for m, _ in groups]
    cols = ["step"] + [f"{n} collected" for n in names] + [f"{n} % of ceiling" for n in names] + ceiling_cols
    lines = [head, "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for j, step in enumerate(first.checkpoints):
        cells = [str(int(step))]
        cells += [_pm(*mean_ci(results[n].collected_at[:, j])) for n in names]
        cells += [_pm(*(100 * v for v in mean_ci(results[n].collected_at[:, j]
                                                / np.maximum(results[n].ceiling_at[:, j], 1)))) for n in names]
        cells += [_pm(*mean_ci(r.ceiling_at[:, j])) for r in ceilings]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "| per episode | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for metric, label in (("agent_collisions", "agent-agent collisions"),
                          ("block_collisions", "agent-block collisions"), ("pickups", "pick-ups")):
        lines.append(f"| {label} | " + " | ".join(_pm(*mean_ci(getattr(results[n], metric))) for n in names) + " |")
    return "\n".join(lines)


def write_results(out_dir: str, stem: str, results: dict[str, EpisodeResults], meta: dict) -> tuple[str, str]:
    os.makedirs(out_dir, exist_ok=True)
    rows = [row for name, res in results.items() for row in summary_rows(name, res)]
    csv_path = os.path.join(out_dir, f"{stem}.csv")
    fields = ["model", "metric", "step", "mean", "ci95", "ceiling", "ceiling_ci95", "fraction_of_ceiling",
              "fraction_ci95"]
    with open(csv_path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    episodes = {name: {"seeds": res.seeds.tolist(), "checkpoints": res.checkpoints.tolist(),
                       "collected_at": res.collected_at.tolist(), "ceiling_at": res.ceiling_at.tolist(),
                       "agent_collisions": res.agent_collisions.tolist(),
                       "block_collisions": res.block_collisions.tolist(), "pickups": res.pickups.tolist()}
                for name, res in results.items()}
    json_path = os.path.join(out_dir, f"{stem}.json")
    with open(json_path, "w") as f:
        json.dump({"meta": meta, "summary": rows, "episodes": episodes}, f, indent=1)
    return csv_path, json_path


MODES = {"argmax": True, "sampled": False}  # a model's action mode: deterministic or not


@dataclass
class ModelSpec:
    """One model of an evaluation: where it is, and how it acts."""

    algo: str
    folder: str | None = None  # a log folder in the zoo's layout ...
    exp_id: int = 0
    path: str | None = None  # ... or a model file
    mode: str | None = None  # "argmax" | "sampled"; None: the --stochastic flag decides
    label: str | None = None

    def name(self) -> str:
        """The model's column in the table: its label, else the algorithm (and the mode when the spec set one)."""
        return self.label or (self.algo if self.mode is None else f"{self.algo} {self.mode}")

    def tag(self, mode: str, path: str) -> str:
        """The model's part of a results file name: its algorithm, mode and label, and which model file it is."""
        tag = self.label or self.algo
        if self.algo not in tag.lower():
            tag = f"{self.algo}-{tag}"
        tag = tag if mode in tag.lower() else f"{tag}-{mode}"
        return f"{tag}-{model_id(path)}"


def parse_spec(spec: str, folder: str) -> ModelSpec:
    """``[LABEL=]ALGO[:FOLDER|:FILE.zip][:EXP_ID][:argmax|:sampled]`` (``--compare``). The label ends at the first
    "=" only when no ":" or "/" comes before it, and the mode and run id are read from the right, so a path may
    hold "=" and ":" (``maac:runs/lr=1e-3/maac.zip``, ``maac:runs/10:00/maac.zip:sampled``)."""
    label, sep, rest = spec.partition("=")
    if not sep or ":" in label or "/" in label:
        label, rest = None, spec
    algo, _, tail = rest.partition(":")
    if algo not in NAMES:
        raise HarnessError(f"--compare {spec}: {algo or '(nothing)'} is not one of ours; valid: "
                           f"{', '.join(NAMES)} (a spec is [LABEL=]ALGO[:FOLDER|:FILE.zip][:EXP_ID]"
                           "[:argmax|:sampled])")
    out = ModelSpec(algo, folder=folder, label=label or None)
    parts = tail.split(":") if tail else []
    if parts and parts[-1] in MODES:
        out.mode = parts.pop()
    if parts and parts[-1].isdigit() and len(parts) > 1:  # FOLDER:EXP_ID (a lone number is a folder's name)
        out.exp_id = int(parts.pop())
    source = ":".join(parts)
    if source.endswith(".zip") or os.path.isfile(source):
        out.path, out.folder = source, None
    elif source:
        out.folder = source
    return out


def model_id(path: str) -> str:
    """A model file's short name in a results file name: ``run<n>`` for a run folder's final model,
    ``run<n>-<file>`` for its other models (best_model, checkpoints), else the file's name."""
    folder, stem = os.path.dirname(os.path.abspath(path)), os.path.splitext(os.path.basename(path))[0]
    if run_folder_env(folder) is None:
        return stem
    _, env, n = run_folder_name(folder)
    return f"run{n}" if stem == env else f"run{n}-{stem}"


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._+-]+", "-", text).strip("-")


def output_stem(tags: list[str], env_id: str, max_steps: int, env_kwargs: dict, seeds: np.ndarray) -> str:
    """A results file name that says what was evaluated: each model's algorithm and action mode (and label), the
    world (env id, episode length, overrides) and the seeds, so two evaluations never share a file."""
    world = [env_id, f"{max_steps}steps", *(f"{k}{v}" for k, v in sorted(env_kwargs.items()))]
    return _slug("evaluation_" + "_".join([*tags, *world, f"seeds{seeds[0]}-{seeds[-1]}"]))


def world_change(trained: dict | None, evaluated) -> str:
    """How the world a model is evaluated in differs from the one it trained in, in words."""
    import dataclasses

    if not trained:
        return "its training world is not recorded"
    now = json.loads(json.dumps(dataclasses.asdict(evaluated)))
    keys = [k for k in now if k in trained and trained[k] != now[k] and k != "action_mode"]
    if not keys:
        return "the world it trained in"
    return "another world than it trained in: " + ", ".join(f"{k} {trained[k]!r} -> {now[k]!r}" for k in keys)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m maac_sb3.evaluate", description=__doc__.split("\n")[0])
    p.add_argument("--algo", choices=NAMES, help="the algorithm of the model to evaluate")
    p.add_argument("--compare", nargs="+", metavar="[LABEL=]ALGO[:FOLDER|:FILE.zip][:EXP_ID][:argmax|:sampled]",
                   help="evaluate several models on the same seeds, side by side")
    p.add_argument("-f", "--folder", default="logs", help="log folder (rl_zoo3 layout), default logs")
    p.add_argument("--env", default="ForagingSemiClustered-v0", help="env id")
    p.add_argument("--exp-id", type=int, default=0, help="run id (default 0: the latest)")
    p.add_argument("--model", help="path of a model .zip instead of the log folder's")
    p.add_argument("--load-best", action="store_true", help="the run's best_model.zip (validation)")
    p.add_argument("--load-checkpoint", help="the run's rl_model_<N>_steps.zip")
    p.add_argument("--load-last-checkpoint", action="store_true", help="the run's newest checkpoint")
    p.add_argument("--episodes", type=int, default=10, help="seeded episodes (default 10)")
    p.add_argument("--max-steps", type=int, default=1000, help="episode length (default 1000, the paper's tests)")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help=f"first world seed (default {DEFAULT_SEED})")
    p.add_argument("--env-kwargs", nargs="+", metavar="KEY:VALUE", help="world overrides, e.g. n_blocks:12")
    p.add_argument("--stochastic", action="store_true", help="sample actions instead of the argmax")
    p.add_argument("--output", help="folder for the CSV and JSON (default: <folder>/eval)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> dict[str, EpisodeResults]:
    import maac_sb3  # noqa: F401

    args = build_parser().parse_args(argv)
    try:
        env_id = check_env_id(args.env)
        if args.episodes < 1 or args.max_steps < 1:
            raise HarnessError(f"--episodes {args.episodes} / --max-steps {args.max_steps}: both must be >= 1")
        if args.compare:
            if args.model is not None:
                raise HarnessError("--model is for one model; with --compare give each file in its spec, e.g. "
                                   "--compare maac:path/to/maac.zip:argmax ddsa:path/to/ddsa.zip")
            specs = [parse_spec(spec, args.folder) for spec in args.compare]
        elif args.algo:
            specs = [ModelSpec(args.algo, folder=args.folder, exp_id=args.exp_id, path=args.model)]
        else:
            raise HarnessError("give --algo ALGO (one model) or --compare ALGO ... (several)")
        env_kwargs = parse_env_kwargs(args.env_kwargs)
        results, sources, tags = {}, {}, []
        for spec in specs:
            path, run_dir = find_model(spec.algo, spec.folder or args.folder, env_id, spec.exp_id, args.load_best,
                                       args.load_checkpoint, args.load_last_checkpoint, spec.path)
            mode = spec.mode or ("sampled" if args.stochastic else "argmax")
            name, k = spec.name(), 1
            while name in results:  # the same label twice: a counter
                k += 1
                name = f"{spec.name()} #{k}"
            t = time.perf_counter()
            results[name] = evaluate(spec.algo, path, run_dir, env_id, args.episodes, args.max_steps, args.seed,
                                     env_kwargs, MODES[mode], progress=not args.no_progress)
            kwargs = evaluation_env_kwargs(spec.algo, run_dir, env_id, env_kwargs, args.max_steps, path)
            world = config_for(env_id, **kwargs)
            trained = trained_world(run_dir, env_id, path)
            sources[name] = {"algo": spec.algo, "model": path, "mode": mode,
                             "seconds": round(time.perf_counter() - t, 2),
                             "world": f"{world.n_resources} resources, {world.max_steps} steps",
                             "env_kwargs": kwargs, "trained_in": world_change(trained, world)}
            tags.append(spec.tag(mode, path))
        seeds = args.seed + np.arange(args.episodes)
        out_dir = args.output or os.path.join(args.folder, "eval")
        stem = output_stem(tags, env_id, args.max_steps, env_kwargs, seeds)
        meta = dict(env=env_id, episodes=args.episodes, max_steps=args.max_steps, seeds=seeds.tolist(),
                    env_kwargs=env_kwargs, models=sources,
                    command=command_line("-m", "maac_sb3.evaluate", argv=argv))
        for name, src in sources.items():  # the header: which world, and whether it is the training world
            print(f"{name} ({src['mode']}, {src['model']}): evaluated in {src['world']}, {src['trained_in']}")
        print()
        print(format_table(results, env_id, seeds))
        csv_path, json_path = write_results(out_dir, stem, results, meta)
    except user_errors() as err:
        raise SystemExit(f"maac_sb3.evaluate: error: {err}") from None
    print(f"\nwrote {csv_path} and {json_path}")
    return results


if __name__ == "__main__":
    main()
