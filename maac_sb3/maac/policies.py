"""MAAC's networks: per-agent categorical actors and the multi-head attention critic, batched over agents.

Every per-agent network of the reference implementation (docs/reference.md §1.1-1.2) is kept as a
separate set of weights, but the weights of all agents are stacked on a leading agent axis and applied with one
batched matmul (``torch.bmm``), so there is no Python loop over agents or attention heads anywhere. Tensors
inside the networks are agent-major: ``(n_agents, batch, features)``.

Shapes used in the docstrings: N agents, B batch, D observation size, A actions per agent, H hidden units,
h attention heads of d = H / h units each.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from maac_sb3.common.contract import check_spaces
from maac_sb3.maac import pointwise
from maac_sb3.maac.attention import attention

BN_EPS = 1e-5  # nn.BatchNorm1d default
BN_MOMENTUM = 0.1  # nn.BatchNorm1d default


def matching(bias: th.Tensor, out: th.Tensor) -> th.Tensor:
    """``bias`` in ``out``'s dtype, for an in-place add into ``out``: itself where the dtypes match (float32); under
    bf16 autocast, where the product is bf16, its bf16 copy (as autocast gives ``nn.Linear``). A float32 bias added
    in place into a bf16 output makes torch convert the whole output to float32 and back (two 3 MB copies per
    layer)."""
    return bias if bias.dtype == out.dtype else bias.to(out.dtype)


def bias_leaky_relu_(out: th.Tensor, bias: th.Tensor) -> th.Tensor:
    """``leaky_relu(out + bias)`` in place (slope 0.01, as ``F.leaky_relu``): a layer's bias and activation after
    its product. A bf16 product under CPU autocast takes one fused pass on its bits (maac_sb3/maac/pointwise.py: the
    bits of torch's two bf16 operators forward); float32, float64 and other devices take torch's two in-place
    operators."""
    if pointwise.serves(out, bias):
        return pointwise.bias_leaky_relu_(out, bias)
    return F.leaky_relu(out.add_(matching(bias, out)), inplace=True)


class AgentLinear(nn.Module):
    """N independent ``nn.Linear(in_features, out_features)`` layers, one per agent, applied in one call.

    ``weight`` is ``(N, in, out)``; each agent's slice is initialised like ``nn.Linear`` (uniform in
    ±1/sqrt(in) for weight and bias), so the stack has the reference's per-agent initialisation.
    """

    def __init__(self, n_agents: int, in_features: int, out_features: int, bias: bool = True):
        super().__init__()
        bound = 1.0 / math.sqrt(in_features)
        self.weight = nn.Parameter(th.empty(n_agents, in_features, out_features).uniform_(-bound, bound))
        self.bias = nn.Parameter(th.empty(n_agents, 1, out_features).uniform_(-bound, bound)) if bias else None

    def forward(self, x: th.Tensor, leaky_relu: bool = False) -> th.Tensor:
        """``x`` (N, B, in) -> (N, B, out); ``leaky_relu``: the layer's output through an in-place LeakyReLU (its
        bias add and the activation one pass in bf16, :func:`bias_leaky_relu_`)."""
        out = th.bmm(x, self.weight)
        if self.bias is None:
            return F.leaky_relu(out, inplace=True) if leaky_relu else out
        if leaky_relu:
            return bias_leaky_relu_(out, self.bias)
        # bmm then an in-place broadcast add: baddbmm first copies the expanded bias into its output, slower
        return out.add_(matching(self.bias, out))


class BatchMoments(NamedTuple):
    """A batch normalised per agent and feature over its batch axis, with the statistics used."""

    normalized: th.Tensor  # (N, B, F); bf16 in MAAC's update under bf16 autocast (MAAC.prepare_batch)
    mean: th.Tensor  # (N, 1, F)
    var: th.Tensor  # (N, 1, F) biased (population) variance, as BatchNorm normalises with


def batch_moments(x: th.Tensor, eps: float = BN_EPS) -> BatchMoments:
    """Per-agent ``BatchNorm1d(affine=False)`` of ``x`` (N, B, F) with batch statistics.

    Computed with two sums rather than ``torch.var_mean``, whose reduction over a middle axis is ~20x slower
    on CPU. The inputs of every BatchNorm in MAAC are data (observations, one-hot actions), so no gradient
    flows through these statistics; one call serves every network that normalises the same batch.
    """
    b = x.shape[1]
    mean = x.sum(1, keepdim=True) / b
    centred = x - mean
    var = centred.square().sum(1, keepdim=True) / b
    return BatchMoments(centred * th.rsqrt(var + eps), mean, var)


def in_dtype(moments: BatchMoments, dtype: th.dtype) -> BatchMoments:
    """``moments`` with its normalised batch in ``dtype``, the statistics as they are: bf16 for an update under bf16
    autocast, whose first layers would each cast it again (the same bits: a cast is a cast)."""
    return moments if moments.normalized.dtype == dtype else moments._replace(normalized=moments.normalized.to(dtype))


def onehot_moments(onehot: th.Tensor, eps: float = BN_EPS) -> th.Tensor:
    """``batch_moments(onehot).normalized`` of a one-hot batch (N, B, A): a 0/1 feature with frequency p has
    mean p and variance p (1 - p)."""
    p = onehot.sum(1, keepdim=True) / onehot.shape[1]
    return (onehot - p) * th.rsqrt(p * (1.0 - p) + eps)


class MAACActor(nn.Module):
    """The N separate policies: ``BN(D) -> Linear(D,H) -> lrelu -> Linear(H,H) -> lrelu -> Linear(H,A)``.

    ``track_running_stats``: the rollout policies normalise with running statistics in eval mode (reference
    ``prep_rollouts``); the target policies always use batch statistics (the reference keeps them in train
    mode), so they are built with ``track_running_stats=False``.
    """

    def __init__(self, n_agents: int, obs_dim: int, n_actions: int, hidden_dim: int = 128,
                 track_running_stats: bool = True):
        super().__init__()
        self.n_agents, self.obs_dim, self.n_actions = n_agents, obs_dim, n_actions
        self.fc1 = AgentLinear(n_agents, obs_dim, hidden_dim)
        self.fc2 = AgentLinear(n_agents, hidden_dim, hidden_dim)
        self.out = AgentLinear(n_agents, hidden_dim, n_actions)
        self.track_running_stats = track_running_stats
        if track_running_stats:
            self.register_buffer("running_mean", th.zeros(n_agents, obs_dim))
            self.register_buffer("running_var", th.ones(n_agents, obs_dim))

    def forward(self, obs: th.Tensor, moments: BatchMoments | None = None) -> th.Tensor:
        """``obs`` (N, B, D) -> logits (N, B, A). ``moments``: ``batch_moments(obs)`` if already computed.

        In training mode (and always without running statistics) the input is normalised with the batch's
        statistics and the running ones move towards them (biased mean, unbiased variance, momentum 0.1, as
        ``nn.BatchNorm1d``); in eval mode the running statistics normalise it.
        """
        if self.training or not self.track_running_stats:
            moments = moments if moments is not None else batch_moments(obs)
            x = moments.normalized
            if self.track_running_stats:
                with th.no_grad():
                    b = obs.shape[1]
                    self.running_mean.lerp_(moments.mean.squeeze(1), BN_MOMENTUM)
                    self.running_var.lerp_(moments.var.squeeze(1) * (b / max(b - 1, 1)), BN_MOMENTUM)
        else:
            x = (obs - self.running_mean.unsqueeze(1)) * th.rsqrt(self.running_var.unsqueeze(1) + BN_EPS)
        x = self.fc1(x, leaky_relu=True)
        x = self.fc2(x, leaky_relu=True)
        return self.out(x)


class PolicySample(NamedTuple):
    """One categorical draw per agent and row; all (N, B[, A])."""

    actions: th.Tensor  # (N, B) int64
    log_pi: th.Tensor  # (N, B) log-probability of the drawn action
    probs: th.Tensor  # (N, B, A)
    log_probs: th.Tensor  # (N, B, A)


def sample_actions(logits: th.Tensor, deterministic: bool = False) -> PolicySample:
    """Draw one action per row from softmax(logits), or take the argmax.

    The draw inverts the CDF at one uniform number per row: the same distribution as the reference's
    ``torch.multinomial`` (``categorical_sample``) at a tenth of its cost on CPU.
    """
    # log-softmax by hand: torch's kernel over a trailing axis of 5 is ~2x slower on CPU
    shifted = logits - logits.detach().amax(-1, keepdim=True)
    log_probs = shifted - shifted.exp().sum(-1, keepdim=True).log()
    probs = log_probs.exp()
    if deterministic:
        actions = logits.argmax(dim=-1)
    else:
        with th.no_grad():
            u = th.rand(probs.shape[:-1] + (1,), dtype=probs.dtype, device=probs.device)
            cdf = probs.cumsum(-1)
            actions = (cdf < u).sum(-1).clamp_(max=probs.shape[-1] - 1)
    log_pi = log_probs.gather(-1, actions.unsqueeze(-1)).squeeze(-1)
    return PolicySample(actions, log_pi, probs, log_probs)


class CriticOutput(NamedTuple):
    q: th.Tensor  # (N, B) Q_i(o, a) of the taken actions
    all_q: th.Tensor  # (N, B, A) Q_i(o, (a_-i, b)) for every action b of agent i
    attention: th.Tensor  # (B, h, N, N) weights agent i (row) puts on agent j (column); diagonal is 0
    # scalar: sum over agents and heads of mean(raw logits^2), the reference's attention reg
    attention_logit_sq: th.Tensor


class AttentionCritic(nn.Module):
    """The reference ``AttentionCritic`` (docs/reference.md §1.1), batched over agents and heads.

    Per agent: an observation+action encoder ``e_j = lrelu(Linear(BN([o_j, onehot(a_j)])))``, an
    observation-only encoder ``s_i = lrelu(Linear(BN(o_i)))`` and a Q head ``Linear(H + h d, H) -> lrelu ->
    Linear(H, A)`` on ``[s_i, x_i]``. Shared by all agents: per head a key and a query map (no bias) and a value
    map (``lrelu(Linear)``). Agent i's query (from s_i) meets the keys of the other agents (from e_j) and x_i is
    the softmax(q k / sqrt d)-weighted sum of their values; agent i never attends to itself, and its own
    action only enters the other agents' Q values, so ``all_q`` is a counterfactual over its actions.

    ``normalize_actions``: the reference batch-normalises the one-hot action with the observation (the
    default); ``False`` normalises only the observation part and feeds the one-hot as it is.
    """

    def __init__(self, n_agents: int, obs_dim: int, n_actions: int, hidden_dim: int = 128, attend_heads: int = 4,
                 normalize_actions: bool = True):
        super().__init__()
        if hidden_dim % attend_heads:
            raise ValueError(f"critic_hidden_dim={hidden_dim} must be divisible by attend_heads={attend_heads}")
        self.n_agents, self.obs_dim, self.n_actions = n_agents, obs_dim, n_actions
        self.hidden_dim, self.heads, self.head_dim = hidden_dim, attend_heads, hidden_dim // attend_heads
        self.normalize_actions = normalize_actions
        self.sa_encoder = AgentLinear(n_agents, obs_dim + n_actions, hidden_dim)  # reference critic_encoders
        self.s_encoder = AgentLinear(n_agents, obs_dim, hidden_dim)  # reference state_encoders
        self.q_hidden = AgentLinear(n_agents, 2 * hidden_dim, hidden_dim)  # reference critics[i][0]
        self.q_out = AgentLinear(n_agents, hidden_dim, n_actions)  # reference critics[i][2]
        # the h heads' (H -> d) maps side by side: row block k of the weight is head k
        self.key = nn.Linear(hidden_dim, hidden_dim, bias=False)
        self.query = nn.Linear(hidden_dim, hidden_dim, bias=False)  # reference "selector"
        self.value = nn.Linear(hidden_dim, hidden_dim)
        self.register_buffer("self_mask_j", th.eye(n_agents, dtype=th.bool).view(n_agents, 1, 1, n_agents),
                             persistent=False)

    def shared_parameters(self) -> list[nn.Parameter]:
        """The attention maps, whose gradients the reference scales by 1/N (``scale_shared_grads``)."""
        return [*self.key.parameters(), *self.query.parameters(), *self.value.parameters()]

    def forward(self, obs: th.Tensor, actions_onehot: th.Tensor, moments: BatchMoments | None = None
                ) -> CriticOutput:
        """``obs`` (N, B, D), ``actions_onehot`` (N, B, A) float -> :class:`CriticOutput`.

        ``moments``: ``batch_moments(obs)`` if already computed (the critic always normalises with batch
        statistics: the reference never puts it in eval mode).
        """
        hidden = self.hidden_dim
        obs_n = (moments if moments is not None else batch_moments(obs)).normalized
        act_in = onehot_moments(actions_onehot) if self.normalize_actions else actions_onehot
        # in-place leaky ReLUs: the matmuls before them do not need their outputs for the backward pass. The actions
        # in the observations' dtype: bf16 where MAAC hands the normalised observations over cast (prepare_batch),
        # so the concatenation is bf16 as autocast would have cast it, not float32 cast again
        e = self.sa_encoder(th.cat([obs_n, act_in.to(obs_n.dtype)], dim=-1), leaky_relu=True)  # (N, B, H)
        s = self.s_encoder(obs_n, leaky_relu=True)  # (N, B, H)
        keys = self.key(e)
        # the value map on the (N B, H) rows: its product is then the tensor itself, not a 3-D view of it, so the
        # in-place bias add and LeakyReLU cost the backward pass no CopySlices (two 3 MB copies); and an in-place
        # bias add after the product, as in AgentLinear: addmm first copies the expanded bias into its output
        flat = F.linear(e.reshape(-1, hidden), self.value.weight)
        values = bias_leaky_relu_(flat, self.value.bias).view_as(e)
        queries = self.query(s)
        # logits, softmax over the other agents and weighted values in one fused pass (maac_sb3/maac/attention.py)
        x, weights, logit_sq = attention(queries, keys, values, self.heads, self.self_mask_j)
        w1 = self.q_hidden.weight  # (N, 2H, H): rows [s_i | x_i]; two matmuls instead of a concatenation
        first = th.bmm(s, w1[:, :hidden])
        # in place: the out-of-place baddbmm copies its 3 MB input into a new output first. In-place operators get no
        # autocast, so under it the operands are cast to the product's dtype here, as autocast casts baddbmm's. The
        # bias after both products, with the activation (one pass in bf16)
        hid = first.baddbmm_(x.to(first.dtype), w1[:, hidden:].to(first.dtype))
        hid = bias_leaky_relu_(hid, self.q_hidden.bias)
        all_q = self.q_out(hid)  # (N, B, A)
        q = (all_q * actions_onehot).sum(-1)
        return CriticOutput(q, all_q, weights, logit_sq)


def attention_entropy(weights: th.Tensor) -> th.Tensor:
    """Mean entropy (nats) of the attention distributions (B, h, N, N), as the reference logs it."""
    return -(weights * (weights + 1e-8).log()).sum(-1).mean()


def actor_parameters_per_agent_clip(actor: nn.Module, max_norm: float) -> th.Tensor:
    """Clip each agent's policy gradient to total norm ``max_norm`` separately (reference: one
    ``clip_grad_norm_(policy_i.parameters(), 0.5)`` per agent). Returns the per-agent norms before clipping."""
    grads = [p.grad for p in actor.parameters() if p.grad is not None]
    n = grads[0].shape[0]
    sq = th.stack([g.reshape(n, -1).square().sum(1) for g in grads]).sum(0)
    norms = sq.sqrt()
    coef = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(coef.view(n, *([1] * (g.dim() - 1))))
    return norms


class MAACPolicy(BasePolicy):
    """Actors, target actors, critic and target critic of MAAC, with one Adam per part.

    :param observation_space: Box of shape (n_agents, obs_dim)
    :param action_space: MultiDiscrete([n_actions] * n_agents)
    :param lr_schedule: actor learning-rate schedule (reference ``pi_lr`` 1e-3)
    :param critic_lr_schedule: critic learning-rate schedule (reference ``q_lr`` 1e-3); None: ``lr_schedule``
    :param pi_hidden_dim: policy hidden units (reference ``pol_hidden_dim`` 128)
    :param critic_hidden_dim: critic hidden units (reference ``critic_hidden_dim`` 128)
    :param attend_heads: attention heads (reference 4; d = critic_hidden_dim / heads = 32)
    :param critic_weight_decay: L2 coefficient inside the critic's Adam (reference 1e-3; policies have none)
    :param decoupled_weight_decay: use AdamW's decoupled decay for the critic instead (not the reference)
    :param normalize_critic_actions: batch-normalise the one-hot actions in the critic (reference: True)
    :param optimizer_class: optimizer for both parts (reference: Adam)
    :param optimizer_kwargs: extra optimizer arguments; None: ``{"fused": True}`` for Adam/AdamW
    """

    def __init__(self, observation_space: spaces.Box, action_space: spaces.MultiDiscrete, lr_schedule: Schedule,
                 critic_lr_schedule: Schedule | None = None, pi_hidden_dim: int = 128, critic_hidden_dim: int = 128,
                 attend_heads: int = 4, critic_weight_decay: float = 1e-3, decoupled_weight_decay: bool = False,
                 normalize_critic_actions: bool = True, optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
                 optimizer_kwargs: dict[str, Any] | None = None):
        if optimizer_kwargs is None and optimizer_class in (th.optim.Adam, th.optim.AdamW):
            optimizer_kwargs = {"fused": True}  # one kernel per step instead of ~10 ops per tensor; same maths
        super().__init__(observation_space, action_space, optimizer_class=optimizer_class,
                         optimizer_kwargs=optimizer_kwargs)
        self.n_agents, self.obs_dim, self.n_actions = check_spaces(observation_space, action_space)
        self.pi_hidden_dim, self.critic_hidden_dim, self.attend_heads = pi_hidden_dim, critic_hidden_dim, attend_heads
        self.critic_weight_decay, self.decoupled_weight_decay = critic_weight_decay, decoupled_weight_decay
        self.normalize_critic_actions = normalize_critic_actions
        self.critic_lr_schedule = critic_lr_schedule
        self._build(lr_schedule)

    def _build(self, lr_schedule: Schedule) -> None:
        n, d, a = self.n_agents, self.obs_dim, self.n_actions
        self.actor = MAACActor(n, d, a, self.pi_hidden_dim)
        self.actor_target = MAACActor(n, d, a, self.pi_hidden_dim, track_running_stats=False)
        critic_kwargs = dict(hidden_dim=self.critic_hidden_dim, attend_heads=self.attend_heads,
                             normalize_actions=self.normalize_critic_actions)
        self.critic = AttentionCritic(n, d, a, **critic_kwargs)
        self.critic_target = AttentionCritic(n, d, a, **critic_kwargs)
        # hard copy at init (reference agents.py hard_update)
        self.actor_target.load_state_dict(self.actor.state_dict(), strict=False)
        self.critic_target.load_state_dict(self.critic.state_dict())
        for p in [*self.actor_target.parameters(), *self.critic_target.parameters()]:
            p.requires_grad_(False)
        self.actor.optimizer = self.optimizer_class(self.actor.parameters(), lr=lr_schedule(1),
                                                    **self.optimizer_kwargs)
        critic_lr = (self.critic_lr_schedule or lr_schedule)(1)
        if self.decoupled_weight_decay:
            self.critic.optimizer = th.optim.AdamW(self.critic.parameters(), lr=critic_lr,
                                                   weight_decay=self.critic_weight_decay, **self.optimizer_kwargs)
        else:
            self.critic.optimizer = self.optimizer_class(self.critic.parameters(), lr=critic_lr,
                                                         weight_decay=self.critic_weight_decay,
                                                         **self.optimizer_kwargs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(dict(lr_schedule=self._dummy_schedule, critic_lr_schedule=self.critic_lr_schedule,
                         pi_hidden_dim=self.pi_hidden_dim, critic_hidden_dim=self.critic_hidden_dim,
                         attend_heads=self.attend_heads, critic_weight_decay=self.critic_weight_decay,
                         decoupled_weight_decay=self.decoupled_weight_decay,
                         normalize_critic_actions=self.normalize_critic_actions,
                         optimizer_class=self.optimizer_class, optimizer_kwargs=self.optimizer_kwargs))
        return data

    @staticmethod
    def _dummy_schedule(_progress: float) -> float:
        return 0.0

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic)

    def _predict(self, observation: th.Tensor, deterministic: bool = False) -> th.Tensor:
        """``observation`` (B, N, D) -> joint actions (B, N): argmax, or a draw from each categorical."""
        logits = self.actor(observation.transpose(0, 1).float())
        return sample_actions(logits, deterministic).actions.transpose(0, 1)

    def action_probabilities(self, observation: np.ndarray) -> np.ndarray:
        """Each agent's action distribution for observations (B, N, D) or (N, D), as the rollout policy sees it."""
        obs, vectorized = self.obs_to_tensor(observation)
        self.set_training_mode(False)
        with th.no_grad():
            probs = th.softmax(self.actor(obs.transpose(0, 1).float()), -1).transpose(0, 1).cpu().numpy()
        return probs if vectorized else probs[0]

    def set_training_mode(self, mode: bool) -> None:
        """Actors switch BatchNorm between batch and running statistics; the critics always use the batch's
        (the reference never puts them in eval mode), so only the actor follows ``mode``."""
        self.actor.train(mode)
        self.training = mode
