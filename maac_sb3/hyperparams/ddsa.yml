# DDSA (Fricke et al. 2016) for python -m maac_sb3.train --algo ddsa: nothing to learn. "Training" runs the
# spiral for n_timesteps env steps with the harness's callbacks (foraging metrics in TensorBoard, evaluation,
# checkpoints) and saves the model, so evaluate/enjoy treat it like any other.
default: &ddsa
  n_timesteps: 10000
  policy: Scripted           # no network; the zoo needs the key
  n_envs: 1
  env_kwargs: {}             # the harness sets action_mode: velocity (0.17 m/step)
  gap_m: 0.18                # spiral gap, at most twice the pick-up reach
  edge_mode: argos           # argos (the reference rule) or clean

ForagingRandom-v0: *ddsa
ForagingSemiClustered-v0: *ddsa
ForagingClustered-v0: *ddsa
ForagingRandomBlocks-v0: *ddsa
