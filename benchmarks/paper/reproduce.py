"""Regenerate every figure and table of the paper's experiments from the committed models (one command).

    python benchmarks/paper/reproduce.py                    # evaluate committed models -> benchmarks/results/paper/
    python benchmarks/paper/reproduce.py --retrain          # first train (or resume) every run, then evaluate
    python benchmarks/paper/reproduce.py --retrain maac_semi cpfa_semi   # only these runs
    python benchmarks/paper/reproduce.py --start-from maac_semi=n48 --retrain maac_semi   # on from a grid run
    python benchmarks/paper/reproduce.py --progress maac_semi_s3   # snapshots of a run still training, to commit
    benchmarks/paper/watch_progress.sh maac_semi_s5    # beside its training: --progress and a commit per 100k

Runs: maac_semi (with training seeds 3 to 7: maac_semi_s3, _s4 and _s6 were lost at 1.84M, 2.1M and 2.9M and give
their best on validation from their committed traces; maac_semi_s5, maac_semi_s7), maac_random, maac_clustered,
maac_blocks
(MAAC at the paper's scale, hours each on 2 cores; killed runs, and runs stopped with Ctrl-C before their budget,
resume from their last checkpoint), cpfa_semi, cpfa_blocks (the full GA, minutes), ddsa. Training goes through
``python -m maac_sb3.train`` into runs/paper/ and the results are copied to benchmarks/paper/models/ with their
manifests; a MAAC run also commits its validation scores and a policy snapshot of every 100k checkpoint
(models/<run>/<transitions>.pt), from which the headline takes each seed's best-on-validation and last model.
Evaluation: 20 seeded 1000-step episodes per cell (world seeds 1000..1019).
"""

from __future__ import annotations

import argparse
import time

from benchmarks.paper import common as C
from benchmarks.paper import (fig5_foraging, fig6_agent_collisions, fig8_block_collisions, headline, learning_curves,
                              maac_horizon_diagnostic, table2_robustness)

EXPERIMENTS = [("Experiment 1 (Fig. 5)", fig5_foraging), ("Experiment 2 (Table II)", table2_robustness),
               ("Experiment 3 (Fig. 6)", fig6_agent_collisions), ("Experiment 4 (Fig. 8)", fig8_block_collisions),
               ("Learning curves", learning_curves),
               ("Why MAAC falls behind: the 256-resource maac_semi over 1000 steps", maac_horizon_diagnostic),
               ("Headline (the README's table)", headline)]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--retrain", nargs="*", metavar="RUN", help=f"train these runs first (none named: all of "
                   f"{', '.join(C.RUNS)})")
    p.add_argument("--start-from", nargs="*", default=[], metavar="RUN=GRID_ROW",
                   help="before training, begin each RUN from a finished run of the training-world grid "
                        "(benchmarks/paper/ablations.py) with the same preset, seed and world, e.g. maac_semi=n48: "
                        "its first transitions are the grid run's, and --retrain trains it on to its budget")
    p.add_argument("--episodes", type=int, default=C.EPISODES)
    p.add_argument("--progress", nargs="+", metavar="RUN", help="commit-sized traces of MAAC runs still training "
                   "(a policy snapshot of each 100k checkpoint so far and their validation scores, into "
                   "benchmarks/paper/models/RUN/), so a lost run folder leaves them; then stop")
    p.add_argument("--train-only", action="store_true", help="train and publish the --retrain runs, then stop (a "
                   "queue of runs regenerates the experiments once, after)")
    args = p.parse_args()
    if args.progress:
        for name in args.progress:
            if name not in C.RUNS:
                raise SystemExit(f"reproduce.py: error: unknown run {name!r}; valid: {', '.join(C.RUNS)}")
            print(f"{name}: {C._shown(C.write_progress(C.RUNS[name]))}")
        return
    for pair in args.start_from:
        from benchmarks.paper import ablations as A

        name, _, row = pair.partition("=")
        if name not in C.RUNS or row not in A.ABLATIONS:
            raise SystemExit(f"reproduce.py: error: --start-from {pair!r}: give RUN=GRID_ROW with RUN one of "
                             f"{', '.join(C.RUNS)} and GRID_ROW a row of ablations.py")
        C.start_from(C.RUNS[name], A.ablation_run(row))
    if args.retrain is not None:
        names = args.retrain or list(C.RUNS)
        unknown = [n for n in names if n not in C.RUNS]
        if unknown:
            raise SystemExit(f"reproduce.py: error: unknown run {unknown[0]!r}; valid: {', '.join(C.RUNS)}")
        for name in names:
            C.train(name)
    if args.train_only:
        return
    t0 = time.perf_counter()
    for title, module in EXPERIMENTS:
        t = time.perf_counter()
        print(f"\n===== {title}\n")
        print(module.run(args.episodes) if module is not learning_curves else module.run())
        print(f"({time.perf_counter() - t:.0f} s)")
    print(f"\nall experiments regenerated in {time.perf_counter() - t0:.0f} s; outputs in {C.RESULTS}")


if __name__ == "__main__":
    main()
