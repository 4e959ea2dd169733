# A MAAC preset beyond the paper (issue 16): maac_forager (MAAC started from the lookahead forager and held to it by a
# cloning term, in the test world's resource count and episode length) with the forager going back to its last rich
# site (site memory that keeps only sites with at least 3 others sensed and forgets one found empty) and the search
# plan chosen for that forager on the validation worlds (benchmarks/paper/forager_bounds.py): 2 m tracks, a 1.6 m hit
# radius, each robot's spiral turned a quarter turn from the last one's. Train it as the grid row was trained, with
# validation every 100k (best_model.zip is what docs/results.md reports):
#   python -m maac_sb3.train --algo maac --env ForagingSemiClustered-v0 \
#       --conf-file maac_forager_site_plan --save-freq 100000 --eval-freq 100000 --eval-episodes 10
# python -m maac_sb3.evaluate reads the world options (site memory, the plan) from the model.
#
# It is the grid row test_world_lookahead_site3_plan_bc of benchmarks/paper/ablations.py (docs/results.md §6): the
# paper preset (maac.yml) with what that row changes, and nothing else; maac_forager.yml says how the demonstrator,
# the critic-only rounds and the cloning term work. About 1-1.2 hours on 2 cores of an Intel Xeon (220-280
# transitions/s in its log); a 2-core AMD EPYC ran it at 85-130 transitions/s, about 2.5 hours.
default: &forager
  n_timesteps: 1000000       # the grid's budget
  policy: MlpPolicy
  n_envs: 12
  env_kwargs:                # the world it trains in: the test world's size, site memory, the chosen plan
    max_steps: 1000
    n_resources: 256
    search_plan: true
    search_plan_gap_m: 2.0
    search_plan_hit_m: 1.6
    search_plan_rotate: true
    site_memory: true
    site_forget_m: 0.3
    site_min_richness: 3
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
