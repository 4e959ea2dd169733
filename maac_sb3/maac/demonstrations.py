"""Starting MAAC from a demonstrator: its transitions in the replay buffer, the actors cloned from its actions.

Beyond the paper and off by default (``MAAC(demonstrator=None)``). With ``demonstrator="reactive"`` (or
``"lookahead"``, the same forager steering by one step of lookahead) a new model,
before its first transition of its own:

1. runs the demonstrator (:mod:`maac_sb3.scripted.reactive`) in its training env (or, with ``demo_env_kwargs``,
   in that world with some fields changed: e.g. the test world's 256 resources and 1000-step episodes, whose
   states 100-step training episodes never reach) for ``demo_transitions`` transitions and stores them in the
   replay buffer, as its own would be stored (so the critic learns from them); with ``demo_noise`` a share of the
   actions done is uniformly random, so that the critic also sees what the actions the demonstrator does not
   choose lead to (a critic that has seen only its choices rates the others arbitrarily, and the policy gradient
   follows those ratings);
2. fits every actor to the demonstrator's actions on those observations by cross-entropy (behaviour cloning),
   ``demo_epochs`` passes in batches of the model's ``batch_size``, with the actors' BatchNorm in training mode so
   that the running statistics that the rollouts normalise with are the demonstrations'; the target actors get
   the cloned weights;
3. then trains as MAAC does, the first ``critic_warmup`` update rounds updating the critic only, so that the
   policy gradient does not move the cloned actors along an untrained critic; with ``demo_bc_weight`` each
   policy update also pulls every actor towards the demonstrator's choices (the cross-entropy on a batch of the
   demonstrations, regenerated rather than saved when a model is loaded: they are the same each time).

The demonstrations run in a fresh env of the training env's world, seeded with the model's seed.

The demonstrations do not count as the model's timesteps (its budget is its own experience; SB3's
``learning_starts`` too counts the model's own steps). The cloning's accuracy on its last pass is kept as
``model.demo_accuracy`` (saved in the zip; a loaded or resumed model does not demonstrate again).
"""

from __future__ import annotations

import numpy as np
import torch as th
import torch.nn.functional as F

#: demonstrators by name: (module, class); each is built as ``cls(seed=..., config=<the env's ForagingConfig>)``
DEMONSTRATORS = {"reactive": ("maac_sb3.scripted.reactive", "Reactive"),
                 "lookahead": ("maac_sb3.scripted.reactive", "Lookahead")}


def make_demonstrator(name: str, env, seed: int = 0):
    """The demonstrator ``name`` for the foraging world behind ``env``."""
    import importlib

    from mpe_foraging.lookup import world_of

    module, cls = DEMONSTRATORS[name]
    config = world_of(env)
    if config is None:
        raise ValueError(f"demonstrator={name!r} drives the foraging world; env {env!r} has none behind it")
    return getattr(importlib.import_module(module), cls)(seed=seed, config=config)


def demo_env(env, world_kwargs: dict, seed: int | None = None):
    """A ForagingVecEnv as large as ``env`` whose world is ``env``'s with ``world_kwargs`` changed, seeded as a
    training env with ``seed`` is; its observations and actions must be ``env``'s (the robots unchanged)."""
    from maac_sb3.common.vec_env import ForagingVecEnv
    from mpe_foraging.lookup import world_of

    config = world_of(env)
    if config is None:
        raise ValueError(f"demo_env_kwargs={world_kwargs!r} changes the foraging world; env {env!r} has none")
    out = ForagingVecEnv(env.num_envs, config=config.replace(**world_kwargs), seed=seed)
    if out.observation_space != env.observation_space or out.action_space != env.action_space:
        raise ValueError(f"demo_env_kwargs={world_kwargs!r} changes what the robots observe or do "
                         f"({out.observation_space} against the training env's {env.observation_space}): "
                         "change the world around them only (resources, layout, episode length)")
    return out


def collect(env, demonstrator, n_transitions: int, replay_buffer, noise: float = 0.0,
            seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Run ``demonstrator`` in ``env`` (a VecEnv) for at least ``n_transitions`` transitions (whole vector steps),
    adding each to ``replay_buffer`` as SB3's ``_store_transition`` does (an episode's last transition with its
    terminal observation). With ``noise`` > 0 each agent's action is replaced, with that probability, by a uniformly
    random one (what is stored and done), so the critic sees what the other actions lead to. Returns the observations
    (T, N, D) and the demonstrator's own choices (T, N), what the actors are cloned to."""
    rng = np.random.default_rng(seed)
    obs = env.reset()
    state, start = None, np.ones(env.num_envs, bool)
    all_obs, all_actions = [], []
    for _ in range(-(-n_transitions // env.num_envs)):
        chosen, state = demonstrator.predict(obs, state=state, episode_start=start, deterministic=True)
        chosen = np.asarray(chosen)
        actions = chosen
        if noise > 0:
            n_actions = int(env.action_space.nvec[0])
            actions = np.where(rng.random(chosen.shape) < noise, rng.integers(0, n_actions, chosen.shape), chosen)
        new_obs, rewards, dones, infos = env.step(actions)
        next_obs = np.array(new_obs, copy=True)
        for i in np.flatnonzero(dones):
            if infos[i].get("terminal_observation") is not None:
                next_obs[i] = infos[i]["terminal_observation"]
        if replay_buffer is not None:
            replay_buffer.add(obs, next_obs, actions, rewards, dones, infos)
        all_obs.append(obs)
        all_actions.append(chosen)
        obs, start = new_obs, dones
    return np.concatenate(all_obs), np.concatenate(all_actions)


def clone_actors(actor, actor_target, obs: np.ndarray, actions: np.ndarray, epochs: int, batch_size: int,
                 learning_rate: float, seed: int = 0) -> float:
    """Fit ``actor`` (:class:`MAACActor`) to ``actions`` (T, N) on ``obs`` (T, N, D) by cross-entropy, each agent
    its own; copy the result into ``actor_target``. Returns the share of the last epoch's actions it predicted by
    argmax."""
    gen = th.Generator().manual_seed(seed)
    x = th.as_tensor(obs, dtype=th.float32).transpose(0, 1).contiguous()  # (N, T, D)
    y = th.as_tensor(actions, dtype=th.int64).T.contiguous()  # (N, T)
    n = x.shape[1]
    optimizer = th.optim.Adam(actor.parameters(), lr=learning_rate)
    actor.train(True)
    hits = 0
    for _ in range(epochs):
        order = th.randperm(n, generator=gen)
        hits = 0
        for start in range(0, n, batch_size):
            idx = order[start:start + batch_size]
            if len(idx) < 2:  # BatchNorm needs two rows
                continue
            logits = actor(x[:, idx])
            loss = F.cross_entropy(logits.reshape(-1, logits.shape[-1]), y[:, idx].reshape(-1),
                                   reduction="sum") / len(idx)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            hits += int((logits.argmax(-1) == y[:, idx]).sum())
    with th.no_grad():
        for target, source in zip(actor_target.parameters(), actor.parameters()):
            target.copy_(source)
    return hits / (n * y.shape[0])
