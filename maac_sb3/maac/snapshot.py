"""Policy-only snapshots of MAAC: the actors alone, small enough to commit, enough to act and be evaluated.

A MAAC checkpoint holds the critic, the target networks and both optimisers' state (a few MB), and the
replay buffer beside it is gigabytes; run folders are git-ignored and do not always survive. A snapshot keeps
only what acting needs: each agent's policy weights and the BatchNorm running statistics the rollout policy
normalises with (0.6 MB for the paper's sizes), plus a small JSON-able record (transitions, the run's world
and hyperparameters). ``PolicySnapshot.predict`` acts exactly as ``MAAC.predict`` does on the model it came
from (the same actor in eval mode, the same argmax or categorical draw), so
``maac_sb3.common.evaluation.run_episodes`` evaluates a snapshot as it evaluates a model.

    save_policy_snapshot(model, "snap.pt", timesteps=model.num_timesteps)
    snap = load_policy_snapshot("snap.pt")
    actions, _ = snap.predict(obs, deterministic=True)   # obs (B, N, D) or (N, D)
"""

from __future__ import annotations

import json

import numpy as np
import torch as th

from maac_sb3.common.files import write_whole
from maac_sb3.maac.policies import MAACActor, sample_actions

FORMAT = "maac-sb3 policy snapshot v1"


def save_policy_snapshot(model, path: str, **meta) -> str:
    """Write the actors of a MAAC ``model`` (or its policy) to ``path``; ``meta`` must be JSON-able."""
    policy = getattr(model, "policy", model)
    actor = policy.actor
    record = {"format": FORMAT, "n_agents": actor.n_agents, "obs_dim": actor.obs_dim, "n_actions": actor.n_actions,
              "hidden_dim": actor.fc1.weight.shape[-1], **meta}
    state = {k: v.detach().cpu().clone() for k, v in actor.state_dict().items()}
    write_whole(path, lambda part: th.save({"meta": json.dumps(record), "actor": state}, part))
    return path


class PolicySnapshot:
    """The rollout policies of a saved snapshot, with SB3's ``predict`` signature."""

    def __init__(self, actor: MAACActor, meta: dict):
        self.actor, self.meta = actor.eval(), meta
        self.n_agents, self.obs_dim, self.n_actions = actor.n_agents, actor.obs_dim, actor.n_actions

    def predict(self, observation: np.ndarray, state=None, episode_start=None, deterministic: bool = False):
        obs = th.as_tensor(np.asarray(observation), dtype=th.float32)
        vectorized = obs.dim() == 3
        if not vectorized:
            obs = obs.unsqueeze(0)
        with th.no_grad():
            logits = self.actor(obs.transpose(0, 1))
            actions = sample_actions(logits, deterministic).actions.transpose(0, 1).cpu().numpy()
        return (actions if vectorized else actions[0]), state


def actor_difference(path_a: str, path_b: str) -> float:
    """The largest absolute difference between two snapshots' actor tensors: 0.0 when they hold the same actors bit
    for bit, inf when their tensors differ in name or shape. Their records (wall time, segments) are not compared."""
    a, b = (th.load(p, map_location="cpu", weights_only=True)["actor"] for p in (path_a, path_b))
    if a.keys() != b.keys() or any(a[k].shape != b[k].shape for k in a):
        return float("inf")
    return max((float((a[k].double() - b[k].double()).abs().max()) for k in a if a[k].numel()), default=0.0)


def load_policy_snapshot(path: str) -> PolicySnapshot:
    data = th.load(path, map_location="cpu", weights_only=True)
    meta = json.loads(data["meta"])
    if meta.get("format") != FORMAT:
        raise ValueError(f"{path} is not a {FORMAT!r} file")
    actor = MAACActor(meta["n_agents"], meta["obs_dim"], meta["n_actions"], meta["hidden_dim"])
    actor.load_state_dict(data["actor"])
    return PolicySnapshot(actor, meta)
