# SB3 PPO with parameter sharing for python -m maac_sb3.train --algo ppo: SuperSuit turns each world's agents
# into separate VecEnv slots of one shared policy (n_envs worlds -> n_envs x 6 slots), VecMonitor on top,
# time-limit truncation marked. n_timesteps counts agent slots: 21,000,000 = the paper's 3.5M world
# transitions x 6 agents. A short budget: -n 200000.
default: &ppo
  n_timesteps: 21000000
  policy: MlpPolicy
  n_envs: 8
  env_kwargs:                # the world it trains in (tested in the paper's: 256 resources, 1000 steps)
    max_steps: 100
    n_resources: 256
  n_steps: 256
  batch_size: 1536
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.01
  clip_range: 0.2

ForagingRandom-v0: *ppo
ForagingSemiClustered-v0: *ppo
ForagingClustered-v0: *ppo
ForagingRandomBlocks-v0: *ppo
