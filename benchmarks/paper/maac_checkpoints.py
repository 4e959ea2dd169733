"""Does more training help MAAC's 1000-step test episodes? Every checkpoint of a run, tested like the final model.

    python benchmarks/paper/maac_checkpoints.py                      # maac_semi's run in runs/paper/
    python benchmarks/paper/maac_checkpoints.py --run maac_random --every 2 --episodes 20

Evaluates each checkpoint of the run, by argmax and by sampling, on seeded 1000-step episodes of the test world,
and reports what it collected by step 100 (the training horizon) and by step 1000, beside DDSA on the same seeds and
beside the run's validation score where it has one. The checkpoints are the run's committed policy snapshots
(benchmarks/paper/models/<run>/<transitions>.pt, so the table regenerates from git), or, for a run committed
before snapshots, the ``rl_model_<N>_steps.zip`` that training left in its git-ignored folder (from
``python benchmarks/paper/reproduce.py --retrain <run>``). Nothing is selected on these test episodes: the best
model is chosen on the validation worlds during training. Writes
benchmarks/results/paper/<run>_checkpoints.{md,csv,png}.
"""

from __future__ import annotations

import argparse

import numpy as np

from benchmarks.paper import common as C
from maac_sb3.evaluate import evaluate as evaluate_model


def fmt(value) -> str:
    return "–" if value is None else f"{value:.1f}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--run", default="maac_semi", choices=[r.name for r in C.RUN_LIST if r.algo == "maac"])
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--every", type=int, default=1, help="evaluate every k-th checkpoint (the last always)")
    args = p.parse_args()
    run = C.RUNS[args.run]
    snapshots = [(mark, C.snapshot_path(run.name, mark)) for mark in C.snapshot_marks(run.name)]
    found = snapshots or C.checkpoints(run)
    if not found:
        raise SystemExit(f"maac_checkpoints.py: error: no snapshots in benchmarks/paper/models/{run.name}/ and no "
                         f"checkpoints in {C.run_dir(run).relative_to(C.ROOT)}; train with "
                         f"python benchmarks/paper/reproduce.py --retrain {run.name}")
    found = [c for k, c in enumerate(found) if k % args.every == args.every - 1 or k == len(found) - 1]
    validation = {r["transitions"]: r["collected"] for r in C.validation_of(run.name)}
    ddsa = C.evaluate("ddsa", run.env, args.episodes)
    rows = []
    for steps, path in found:
        row = {"transitions": steps, "validation": validation.get(steps)}
        for mode, det in (("argmax", True), ("sampled", False)):
            if snapshots:
                res = C.evaluate_snapshot(path, run.env, args.episodes, det)
            else:
                res = evaluate_model("maac", str(path), None, run.env, args.episodes, C.MAX_STEPS, C.SEED,
                                     deterministic=det, progress=False)
            row[f"{mode}_at_100"] = round(float(res.collected_at[:, 0].mean()), 2)
            row[f"{mode}_at_1000"] = round(float(res.collected_at[:, -1].mean()), 2)
        rows.append(row)
        print(row, flush=True)
    d100, d1000 = float(ddsa.collected_at[:, 0].mean()), float(ddsa.collected_at[:, -1].mean())
    C.write_csv(C.RESULTS / f"{run.name}_checkpoints.csv", rows)
    lines = [f"{run.name} ({run.env}): each checkpoint on {args.episodes} seeded 1000-step episodes (world seeds "
             f"{C.SEED}..{C.SEED + args.episodes - 1}), mean collected by step 100 and by step 1000. DDSA on the same "
             f"seeds: {d100:.1f} by step 100, {d1000:.1f} by step 1000.", "",
             "| transitions | validation (argmax by 1000) | argmax by 100 | argmax by 1000 | sampled by 100 | "
             "sampled by 1000 |", "|---:|---:|---:|---:|---:|---:|"]
    lines += [f"| {r['transitions']:,} | {fmt(r['validation'])} | {r['argmax_at_100']:.1f} | "
              f"{r['argmax_at_1000']:.1f} | {r['sampled_at_100']:.1f} | {r['sampled_at_1000']:.1f} |" for r in rows]
    text = C.write_md(C.RESULTS / f"{run.name}_checkpoints.md", f"{run.name}: checkpoints on the test episodes", lines)
    plt = C.figure()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    x = np.array([r["transitions"] for r in rows]) / 1e6
    for key, style, label in (("argmax_at_1000", "o-", "MAAC argmax, by step 1000"),
                              ("sampled_at_1000", "s-", "MAAC sampled, by step 1000"),
                              ("argmax_at_100", "o--", "MAAC argmax, by step 100"),
                              ("sampled_at_100", "s--", "MAAC sampled, by step 100")):
        ax.plot(x, [r[key] for r in rows], style, ms=3, label=label)
    ax.axhline(d1000, color="tab:blue", lw=1, label="DDSA, by step 1000")
    ax.axhline(d100, color="tab:blue", lw=1, ls="--", label="DDSA, by step 100")
    ax.set_xlabel("training transitions (millions)")
    C.save_figure(fig, ax, f"{run.name}_checkpoints", "resources collected",
                  f"{run.name}: every checkpoint on 1000-step test episodes")
    print(text)


if __name__ == "__main__":
    main()
