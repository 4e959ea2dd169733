"""A plain per-agent-loop MAAC, written as the reference implementation is (docs/reference.md §1).

Lists of per-agent ``nn.Sequential`` networks, one ``ModuleList`` per attention head, Python loops over agents
and heads, one Adam per policy, sequential per-agent policy updates. It exists to pin the batched
``maac_sb3.maac`` networks to the reference's semantics (tests/maac/test_maac_critic.py) and as the
reference-speed baseline of benchmarks/maac_update.py (so it lives here, where the tests import it from:
``from benchmarks.loop_reference import ...``). ``copy_from_batched`` loads the batched weights so both compute on
the same parameters.
"""

from __future__ import annotations

import math

import torch as th
import torch.nn.functional as F
from torch import nn


class LoopAttentionCritic(nn.Module):
    def __init__(self, n_agents: int, obs_dim: int, n_actions: int, hidden_dim: int = 128, attend_heads: int = 4,
                 normalize_actions: bool = True):
        super().__init__()
        self.n_agents, self.heads, self.normalize_actions = n_agents, attend_heads, normalize_actions
        self.obs_norms = nn.ModuleList(nn.BatchNorm1d(obs_dim, affine=False) for _ in range(n_agents))
        attend_dim = hidden_dim // attend_heads
        self.critic_encoders = nn.ModuleList()
        self.state_encoders = nn.ModuleList()
        self.critics = nn.ModuleList()
        for _ in range(n_agents):
            self.critic_encoders.append(nn.Sequential(
                nn.BatchNorm1d(obs_dim + n_actions, affine=False), nn.Linear(obs_dim + n_actions, hidden_dim),
                nn.LeakyReLU()))
            self.state_encoders.append(nn.Sequential(
                nn.BatchNorm1d(obs_dim, affine=False), nn.Linear(obs_dim, hidden_dim), nn.LeakyReLU()))
            self.critics.append(nn.Sequential(
                nn.Linear(2 * hidden_dim, hidden_dim), nn.LeakyReLU(), nn.Linear(hidden_dim, n_actions)))
        self.key_extractors = nn.ModuleList(nn.Linear(hidden_dim, attend_dim, bias=False)
                                            for _ in range(attend_heads))
        self.selector_extractors = nn.ModuleList(nn.Linear(hidden_dim, attend_dim, bias=False)
                                                 for _ in range(attend_heads))
        self.value_extractors = nn.ModuleList(nn.Sequential(nn.Linear(hidden_dim, attend_dim), nn.LeakyReLU())
                                              for _ in range(attend_heads))
        self.shared_modules = [self.key_extractors, self.selector_extractors, self.value_extractors,
                               self.critic_encoders]

    def scale_shared_grads(self) -> None:
        for p in (p for m in self.shared_modules for p in m.parameters()):
            p.grad.data.mul_(1.0 / self.n_agents)

    def forward(self, obs: list[th.Tensor], actions: list[th.Tensor]):
        """Lists of (B, D) observations and (B, A) one-hot actions -> lists of q (B, 1), all_q (B, A),
        per-agent attention reg (already x 1e-3) and attention probabilities [agent][head] (B, 1, N-1)."""
        n = self.n_agents
        if self.normalize_actions:  # the reference: BatchNorm over [o, one-hot a]
            sa_enc = [enc(th.cat([o, a], dim=1)) for enc, o, a in zip(self.critic_encoders, obs, actions)]
        else:  # the option: BatchNorm over o only, the one-hot as it is
            sa_enc = [enc[1:](th.cat([bn(o), a], dim=1))
                      for enc, bn, o, a in zip(self.critic_encoders, self.obs_norms, obs, actions)]
        s_enc = [enc(o) for enc, o in zip(self.state_encoders, obs)]
        keys = [[k(e) for e in sa_enc] for k in self.key_extractors]
        values = [[v(e) for e in sa_enc] for v in self.value_extractors]
        selectors = [[sel(s) for s in s_enc] for sel in self.selector_extractors]
        other_values = [[] for _ in range(n)]
        logits_all = [[] for _ in range(n)]
        probs_all = [[] for _ in range(n)]
        for head_keys, head_values, head_selectors in zip(keys, values, selectors):
            for i in range(n):
                k = [kk for j, kk in enumerate(head_keys) if j != i]
                v = [vv for j, vv in enumerate(head_values) if j != i]
                sel = head_selectors[i]
                logits = th.matmul(sel.view(sel.shape[0], 1, -1), th.stack(k).permute(1, 2, 0))
                weights = F.softmax(logits / math.sqrt(k[0].shape[1]), dim=2)
                other_values[i].append((th.stack(v).permute(1, 2, 0) * weights).sum(dim=2))
                logits_all[i].append(logits)
                probs_all[i].append(weights)
        qs, all_qs, regs = [], [], []
        for i in range(n):
            all_q = self.critics[i](th.cat([s_enc[i], *other_values[i]], dim=1))
            qs.append(all_q.gather(1, actions[i].max(dim=1, keepdim=True)[1]))
            all_qs.append(all_q)
            regs.append(1e-3 * sum((logit ** 2).mean() for logit in logits_all[i]))
        return qs, all_qs, regs, probs_all


class LoopPolicy(nn.Module):
    def __init__(self, obs_dim: int, n_actions: int, hidden_dim: int = 128):
        super().__init__()
        self.in_fn = nn.BatchNorm1d(obs_dim, affine=False)
        self.fc1 = nn.Linear(obs_dim, hidden_dim)
        self.fc2 = nn.Linear(hidden_dim, hidden_dim)
        self.fc3 = nn.Linear(hidden_dim, n_actions)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        x = F.leaky_relu(self.fc1(self.in_fn(obs)))
        return self.fc3(F.leaky_relu(self.fc2(x)))


def sample(logits: th.Tensor):
    """Reference ``categorical_sample``: multinomial draw, one-hot action, log-prob, probs."""
    probs = F.softmax(logits, dim=1)
    idx = th.multinomial(probs, 1)
    onehot = th.zeros_like(probs).scatter_(1, idx, 1.0)
    log_probs = F.log_softmax(logits, dim=1)
    return onehot, log_probs.gather(1, idx), probs, log_probs


def _copy_linear(dst: nn.Linear, weight: th.Tensor, bias: th.Tensor | None) -> None:
    with th.no_grad():
        dst.weight.copy_(weight.T)
        if bias is not None:
            dst.bias.copy_(bias.reshape(-1))


def copy_from_batched(loop: LoopAttentionCritic, critic) -> None:
    """Give the loop critic the batched critic's parameters (``maac_sb3.maac.policies.AttentionCritic``)."""
    d = critic.head_dim
    for i in range(critic.n_agents):
        _copy_linear(loop.critic_encoders[i][1], critic.sa_encoder.weight[i], critic.sa_encoder.bias[i])
        _copy_linear(loop.state_encoders[i][1], critic.s_encoder.weight[i], critic.s_encoder.bias[i])
        _copy_linear(loop.critics[i][0], critic.q_hidden.weight[i], critic.q_hidden.bias[i])
        _copy_linear(loop.critics[i][2], critic.q_out.weight[i], critic.q_out.bias[i])
    with th.no_grad():
        for k in range(critic.heads):
            rows = slice(k * d, (k + 1) * d)
            loop.key_extractors[k].weight.copy_(critic.key.weight[rows])
            loop.selector_extractors[k].weight.copy_(critic.query.weight[rows])
            loop.value_extractors[k][0].weight.copy_(critic.value.weight[rows])
            loop.value_extractors[k][0].bias.copy_(critic.value.bias[rows])


def batched_grads_as_loop(critic) -> dict[str, th.Tensor]:
    """The batched critic's gradients laid out like ``copy_from_batched`` lays out its weights."""
    d = critic.head_dim
    out = {}
    for i in range(critic.n_agents):
        for name, mod in (("critic_encoders.%d.1", critic.sa_encoder), ("state_encoders.%d.1", critic.s_encoder),
                          ("critics.%d.0", critic.q_hidden), ("critics.%d.2", critic.q_out)):
            out[(name % i) + ".weight"] = mod.weight.grad[i].T
            out[(name % i) + ".bias"] = mod.bias.grad[i].reshape(-1)
    for k in range(critic.heads):
        rows = slice(k * d, (k + 1) * d)
        out[f"key_extractors.{k}.weight"] = critic.key.weight.grad[rows]
        out[f"selector_extractors.{k}.weight"] = critic.query.weight.grad[rows]
        out[f"value_extractors.{k}.0.weight"] = critic.value.weight.grad[rows]
        out[f"value_extractors.{k}.0.bias"] = critic.value.bias.grad[rows]
    return out


class LoopMAAC:
    """The reference update round (attention_sac.py ``update_critic``, ``update_policies``,
    ``update_all_targets``) on per-agent lists, for the speed baseline."""

    def __init__(self, n_agents: int, obs_dim: int, n_actions: int, hidden_dim: int = 128, gamma: float = 0.99,
                 tau: float = 1e-3, lr: float = 1e-3, reward_scale: float = 100.0):
        self.n, self.gamma, self.tau, self.reward_scale = n_agents, gamma, tau, reward_scale
        self.critic = LoopAttentionCritic(n_agents, obs_dim, n_actions, hidden_dim)
        self.target_critic = LoopAttentionCritic(n_agents, obs_dim, n_actions, hidden_dim)
        self.target_critic.load_state_dict(self.critic.state_dict())
        self.policies = [LoopPolicy(obs_dim, n_actions, hidden_dim) for _ in range(n_agents)]
        self.target_policies = [LoopPolicy(obs_dim, n_actions, hidden_dim) for _ in range(n_agents)]
        for tp, p in zip(self.target_policies, self.policies):
            tp.load_state_dict(p.state_dict())
        self.critic_optimizer = th.optim.Adam(self.critic.parameters(), lr=lr, weight_decay=1e-3)
        self.policy_optimizers = [th.optim.Adam(p.parameters(), lr=lr) for p in self.policies]

    def update(self, obs, acs, rews, next_obs, dones) -> None:
        """Lists per agent: obs (B, D), acs one-hot (B, A), rews (B, 1), next_obs (B, D), dones (B, 1)."""
        # critic
        next_acs, next_log_pis = [], []
        for pi, ob in zip(self.target_policies, next_obs):
            a, logp, _, _ = sample(pi(ob))
            next_acs.append(a)
            next_log_pis.append(logp)
        next_qs = self.target_critic(next_obs, next_acs)[0]
        qs, _, regs, _ = self.critic(obs, acs)
        loss = 0
        for i in range(self.n):
            target = (rews[i] + self.gamma * next_qs[i] * (1 - dones[i]) - next_log_pis[i] / self.reward_scale)
            loss = loss + F.mse_loss(qs[i], target.detach()) + regs[i]
        self.critic_optimizer.zero_grad()
        loss.backward()
        self.critic.scale_shared_grads()
        th.nn.utils.clip_grad_norm_(self.critic.parameters(), 10 * self.n)
        self.critic_optimizer.step()
        # policies
        logits = [pi(ob) for pi, ob in zip(self.policies, obs)]
        samples = [sample(lg) for lg in logits]
        curr_acs = [s[0] for s in samples]
        qs, all_qs, _, _ = self.critic(obs, curr_acs)
        for i, (pi, opt) in enumerate(zip(self.policies, self.policy_optimizers)):
            _, log_pi, probs, _ = samples[i]
            logits_reg = 1e-3 * (logits[i] ** 2).mean()
            v = (all_qs[i] * probs).sum(dim=1, keepdim=True)
            pol_target = qs[i] - v
            pol_loss = (log_pi * (log_pi / self.reward_scale - pol_target).detach()).mean() + logits_reg
            for p in self.critic.parameters():
                p.requires_grad = False
            pol_loss.backward(retain_graph=i < self.n - 1)
            for p in self.critic.parameters():
                p.requires_grad = True
            th.nn.utils.clip_grad_norm_(pi.parameters(), 0.5)
            opt.step()
            opt.zero_grad()
        # targets
        with th.no_grad():
            for tgt, src in ((self.target_critic, self.critic), *zip(self.target_policies, self.policies)):
                for tp, p in zip(tgt.parameters(), src.parameters()):
                    tp.mul_(1 - self.tau).add_(p, alpha=self.tau)
