# A MAAC preset beyond the paper (issue 16): MAAC started from the lookahead forager and held to it by a cloning term,
# in the test world's resource count and episode length, with the search plan. Train it as the grid row was trained,
# with validation every 100k (best_model.zip is what docs/results.md reports):
#   python -m maac_sb3.train --algo maac --env ForagingSemiClustered-v0 \
#       --conf-file maac_forager --save-freq 100000 --eval-freq 100000 --eval-episodes 10
# python -m maac_sb3.evaluate reads the world option search_plan from the model.
#
# It is the grid row test_world_lookahead_bc of benchmarks/paper/ablations.py (docs/results.md §6): the paper preset
# (maac.yml) with what that row changes, and nothing else. The demonstrator (maac_sb3.scripted.Lookahead) follows the
# world's search plan (search_plan: each robot observes its next waypoint on a spiral of its own) and steers from its
# velocity; its 1000-step transitions are stored and the actors cloned from them before MAAC's first own transition,
# the first critic_warmup rounds update the critic only, and demo_bc_weight keeps a cloning term in the policy loss
# (without it MAAC's update erases the forager within 150 rounds: benchmarks/paper/demo_finetune.py).
# About 1.1 hours on 2 CPU cores at ~250 transitions/s.
default: &forager
  n_timesteps: 1000000       # the grid's budget; it holds its level from 200k on
  policy: MlpPolicy
  n_envs: 12
  env_kwargs:                # the world it trains in: the test world's size, with the search plan
    max_steps: 1000
    n_resources: 256
    search_plan: true
  learning_rate: 0.001
  buffer_size: 1000000
  optimize_memory_usage: true
  learning_starts: 1024
  batch_size: 1024
  tau: 0.001
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  steps_per_update: 100
  reward_scale: 100.0
  bf16: auto                 # as maac.yml; the seeds docs/results.md reports trained in float32 (bf16:False)
  demonstrator: lookahead    # MAAC(demonstrator=...): docs/maac.md
  critic_warmup: 4000
  demo_bc_weight: 1.0

ForagingRandom-v0: *forager
ForagingSemiClustered-v0: *forager
ForagingClustered-v0: *forager
ForagingRandomBlocks-v0: *forager
