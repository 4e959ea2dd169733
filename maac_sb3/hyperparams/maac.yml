# MAAC hyperparameters for python -m maac_sb3.train --algo maac, keyed by env id (RL Zoo format).
#
# The paper's schedule with the reference implementation's defaults (docs/reference.md §1.4-1.5):
# 35,000 training episodes x 100 steps (3.5M transitions; 30,000 episodes for the blocks world), 12 envs,
# 4 update rounds each time the transition count crosses a multiple of 100, batch 1024, lr 1e-3, tau 1e-3,
# gamma 0.99, reward_scale 100, in the paper's training world: 48 resources (docs/results.md §5). About 2 hours
# in float32 on 2 CPU cores, 1.1 with bf16 where the CPU has it (benchmarks/results/train_speed_epyc.md).
#
# A short budget: -n sets the transitions, e.g. a few minutes here:
#   python -m maac_sb3.train --algo maac --env ForagingSemiClustered-v0 -n 40000 --eval-freq -1
# Any key can be overridden from the command line: -params batch_size:256 tau:0.005
# env_kwargs are merged with --env-kwargs (the command line wins); evaluation uses 1000-step episodes
# (python -m maac_sb3.evaluate --max-steps 1000).
default: &paper
  n_timesteps: 3500000
  policy: MlpPolicy
  n_envs: 12
  env_kwargs:                # the world it trains in (validated and tested in the paper's: 256 resources, 1000 steps)
    max_steps: 100           # the paper trains on 100-step episodes and tests on 1000
    n_resources: 48          # the paper trained on few resources (its code: 36, 48, 106); the training-world grid
                             # picked 48 at this update rate (docs/results.md §5: benchmarks/paper/ablations.py)
  learning_rate: 0.001       # pi_lr
  buffer_size: 1000000       # buffer_length
  optimize_memory_usage: true  # each observation stored once, episode ends kept aside: 1.21 GiB per 1M, not 2.31
                               # (the same samples; benchmarks/replay_memory.py)
  learning_starts: 1024      # updates begin once batch_size transitions are stored
  batch_size: 1024
  tau: 0.001
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4          # num_updates
  steps_per_update: 100      # 4 rounds per 100 transitions
  reward_scale: 100.0        # alpha = 0.01
  bf16: auto                 # bf16 autocast where the CPU has bf16 matrix instructions (amx_bf16, avx512_bf16),
                             # float32 elsewhere: 1.75x the training speed there, learning level with float32 over
                             # 3 seeds x 500k (docs/maac.md, Speed); -params bf16:False for the float32 round

ForagingRandom-v0: *paper
ForagingSemiClustered-v0: *paper
ForagingClustered-v0: *paper
ForagingRandomBlocks-v0:
  <<: *paper
  n_timesteps: 3000000       # the paper: 30,000 episodes x 100 steps with 12 blocks
