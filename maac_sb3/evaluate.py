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
import sys
import time

import numpy as np

from maac_sb3.common.evaluation import EpisodeResults, mean_ci, run_episodes
from maac_sb3.common.seeds import TEST_SEED
from maac_sb3.common.vec_env import ForagingVecEnv, config_for
from maac_sb3.zoo import (ALGORITHMS, HarnessError, check_env_id, check_model_fits, evaluation_env_kwargs,
                          find_model, load_for_predict, user_errors)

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


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m maac_sb3.evaluate", description=__doc__.split("\n")[0])
    p.add_argument("--algo", choices=ALGORITHMS, help="the algorithm of the model to evaluate")
    p.add_argument("--compare", nargs="+", metavar="ALGO[:FOLDER[:EXP_ID]]",
                   help="evaluate several models on the same seeds, side by side")
    p.add_argument("-f", "--folder", default="logs", help="log folder (rl_zoo3 layout), default logs")
    p.add_argument("--env", default="ForagingSemiClustered-v0", help="env id")
    p.add_argument("--exp-id", type=int, default=0, help="run id (default 0: the latest)")
    p.add_argument("--model", help="path of a model .zip instead of the log folder's")
    p.add_argument("--load-best", action="store_true", help="the run's best_model.zip (EvalCallback)")
    p.add_argument("--load-checkpoint", help="the run's rl_model_<N>_steps.zip")
    p.add_argument("--load-last-checkpoint", action="store_true", help="the run's newest checkpoint")
    p.add_argument("--episodes", type=int, default=10, help="seeded episodes (default 10)")
    p.add_argument("--max-steps", type=int, default=1000, help="episode length (default 1000, the paper's tests)")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help=f"first world seed (default {DEFAULT_SEED})")
    p.add_argument("--env-kwargs", nargs="+", metavar="KEY:VALUE", help="world overrides, e.g. n_blocks:12")
    p.add_argument("--stochastic", action="store_true", help="sample actions instead of the argmax")
    p.add_argument("--output", help="folder for the CSV and JSON (default: the run folder)")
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
            specs = []
            for spec in args.compare:
                parts = spec.split(":")
                if parts[0] not in ALGORITHMS:
                    raise HarnessError(f"--compare {spec}: {parts[0]} is not one of ours; valid: "
                                       f"{', '.join(ALGORITHMS)}")
                specs.append((parts[0], parts[1] if len(parts) > 1 and parts[1] else args.folder,
                              int(parts[2]) if len(parts) > 2 else 0))
        elif args.algo:
            specs = [(args.algo, args.folder, args.exp_id)]
        else:
            raise HarnessError("give --algo ALGO (one model) or --compare ALGO ... (several)")
        env_kwargs = parse_env_kwargs(args.env_kwargs)
        results, sources, run_dir = {}, {}, None
        for algo, folder, exp_id in specs:
            path, run_dir = find_model(algo, folder, env_id, exp_id, args.load_best, args.load_checkpoint,
                                       args.load_last_checkpoint, args.model if not args.compare else None)
            name, k = algo, 1
            while name in results:  # the same algorithm twice: label by folder and run, then a counter
                k += 1
                name = f"{algo}:{folder}:{exp_id}" if k == 2 else f"{algo}:{folder}:{exp_id}#{k}"
            t = time.perf_counter()
            results[name] = evaluate(algo, path, run_dir, env_id, args.episodes, args.max_steps, args.seed,
                                     env_kwargs, not args.stochastic, progress=not args.no_progress)
            world = config_for(env_id, **evaluation_env_kwargs(algo, run_dir, env_id, env_kwargs, args.max_steps,
                                                               path))
            sources[name] = {"model": path, "seconds": round(time.perf_counter() - t, 2),
                             "world": f"{world.n_resources} resources, {world.max_steps} steps"}
    except user_errors() as err:
        raise SystemExit(f"maac_sb3.evaluate: error: {err}") from None
    seeds = args.seed + np.arange(args.episodes)
    print(format_table(results, env_id, seeds))
    print("\nWorld: " + "; ".join(f"{n}: {src['world']}" for n, src in sources.items())
          + " (a model trained on fewer resources or shorter episodes is tested in the env id's world; "
            "--env-kwargs changes it)")
    out_dir = args.output or (os.path.join(args.folder, "comparisons") if args.compare else run_dir)
    stem = f"evaluation_{'_'.join(results) + '_' if args.compare else ''}{env_id}_{args.episodes}ep_seed{args.seed}"
    meta = dict(env=env_id, episodes=args.episodes, max_steps=args.max_steps, seeds=seeds.tolist(),
                deterministic=not args.stochastic, env_kwargs=env_kwargs, models=sources,
                command="python -m maac_sb3.evaluate " + " ".join(sys.argv[1:] if argv is None else argv))
    csv_path, json_path = write_results(out_dir, stem, results, meta)
    print(f"\nwrote {csv_path} and {json_path}")
    return results


if __name__ == "__main__":
    main()
