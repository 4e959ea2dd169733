# CPFA (Hecker & Moses 2015) for python -m maac_sb3.train --algo cpfa: training is the optuna genetic search
# (NSGA-II with one objective) over the seven parameters. n_timesteps buys trials: each trial costs
# n_eval_episodes x 1000 steps, so the full GA (50 individuals x 20 generations x 8 episodes) is 8,000,000.
# About 2.5 minutes on 2 CPU cores (benchmarks/results/baselines.md).
#   a short GA:        -n 400000                     (50 trials)
#   resumable/shared:  --storage logs/cpfa-semi.log --study-name cpfa-semi   (JournalFile; sqlite:///x.db and
#                      postgresql://user:pw@host/db work the same; run the same command in several processes)
default: &cpfa
  n_timesteps: 8000000
  policy: Scripted           # no network; the zoo needs the key
  n_envs: 1
  env_kwargs: {}             # the harness sets action_mode: velocity (0.17 m/step)
  params: fh16               # the starting set before tuning (published FH16 parameters)
  population_size: 50
  n_eval_episodes: 8
  crossover_prob: 1.0
  mutation_prob: 0.1
  swapping_prob: 0.5

ForagingRandom-v0: *cpfa
ForagingSemiClustered-v0: *cpfa
ForagingClustered-v0: *cpfa
ForagingRandomBlocks-v0: *cpfa
