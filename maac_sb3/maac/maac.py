"""MAAC (Iqbal & Sha, ICML 2019) as a Stable-Baselines3 off-policy algorithm.

Defaults and semantics are those of the reference implementation (docs/reference.md §1); each place
where the reference does something unusual is a named option whose default keeps the reference's behaviour.
docs/maac.md maps every equation to the line that computes it.
"""

from __future__ import annotations

import contextlib
import warnings
from typing import Any, ClassVar, NamedTuple, TypeVar

import numpy as np
import torch as th
import torch.nn.functional as F
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import FloatSchedule, update_learning_rate
from stable_baselines3.common.vec_env import VecEnvWrapper

from maac_sb3.common.contract import EnvContractError, check_spaces
from maac_sb3.common.machine import has_bf16_matmul
from maac_sb3.common.perf import flush_denormals, keep_freed_memory, onednn_float32_matmuls
from maac_sb3.maac.buffers import MAACReplayBuffer, MAACReplayBufferSamples
from maac_sb3.maac.demonstrations import DEMONSTRATORS
from maac_sb3.maac.policies import (BatchMoments, MAACPolicy, PolicySample, actor_parameters_per_agent_clip,
                                    attention_entropy, batch_moments, in_dtype, sample_actions)
from mpe_foraging.lookup import world_of, world_record

SelfMAAC = TypeVar("SelfMAAC", bound="MAAC")


class Batch(NamedTuple):
    """A replay sample, agent-major, as the update round uses it."""

    obs: th.Tensor  # (N, B, D)
    next_obs: th.Tensor  # (N, B, D)
    actions: th.Tensor  # (N, B) int64
    onehot: th.Tensor  # (N, B, A)
    rewards: th.Tensor  # (N, B) per-agent rewards, standardised if normalize_rewards
    not_done: th.Tensor  # (1, B) 0 where the episode terminated
    moments: BatchMoments  # of obs
    next_moments: BatchMoments  # of next_obs

POLICY_GRADIENTS = ("sampled", "expected")


class MAAC(OffPolicyAlgorithm):
    """Multi-Actor-Attention-Critic: per-agent categorical actors, one attention critic, soft Q targets.

    The env must honour the multi-agent contract (docs/maac.md): observations ``(n_agents, obs_dim)``,
    actions ``MultiDiscrete([A] * n_agents)``, a scalar team reward and ``info["agent_rewards"]``.

    :param policy: ``"MlpPolicy"`` (= :class:`MAACPolicy`) or a subclass
    :param env: the env (a VecEnv, a gymnasium env or a registered id)
    :param learning_rate: policies' Adam learning rate (reference ``pi_lr`` 1e-3), a float or schedule
    :param critic_learning_rate: critic's Adam learning rate (reference ``q_lr`` 1e-3); None: ``learning_rate``
    :param buffer_size: replay capacity in transitions over all envs (reference ``buffer_length`` 1e6)
    :param learning_starts: updates begin once this many transitions are stored (reference: ``batch_size``)
    :param batch_size: transitions per update round, shared by critic and policies (reference 1024)
    :param tau: Polyak coefficient of the target critic and target policies after every round (reference 1e-3)
    :param gamma: discount (reference 0.99)
    :param train_freq: SB3 collection unit between calls to ``train`` (default 1 vector step)
    :param gradient_steps: update rounds per trigger (reference ``num_updates`` 4)
    :param steps_per_update: with an int, a trigger is each time the transition count crosses a multiple of
        it (reference ``steps_per_update`` 100: 4 rounds per 100 transitions); with None, every ``train`` call
        runs ``gradient_steps`` rounds (SB3's rule; -1 = as many as collected steps)
    :param reward_scale: scales the entropy term: alpha = 1 / reward_scale (reference 100)
    :param reward_scale_final: None (reference): reward_scale stays; a float: reward_scale moves geometrically
        from ``reward_scale`` at the start of the run to this at its budget (training progress, as SB3's
        schedules read it), so alpha anneals and the policies sharpen towards the argmax they are tested by
    :param attention_reg: weight of the attention-logit L2 term (reference 1e-3)
    :param policy_reg: weight of the policy-logit L2 term (reference 1e-3)
    :param critic_max_grad_norm: critic gradient clip; None: 10 * n_agents (reference)
    :param policy_max_grad_norm: each agent's policy gradient clip (reference 0.5)
    :param normalize_rewards: standardise each agent's reward with the whole buffer's mean/std (reference)
    :param entropy_in_bootstrap: False (reference): ``y = r + gamma (1-d) Q' - log pi'/reward_scale``, the
        entropy term neither discounted nor masked; True: SAC's ``y = r + gamma (1-d) (Q' - log pi'/scale)``
    :param scale_encoder_grads: True (reference): the per-agent observation+action encoders get the shared
        modules' 1/N gradient scaling too (MAAC issue #28); False scales only the attention maps
    :param policy_gradient: ``"sampled"`` (reference): score function with one sampled action;
        ``"expected"``: the exact expectation over all actions, using ``all_q``
    :param uniform_warmup: act uniformly at random before ``learning_starts`` (SB3's habit); the reference
        acts with its untrained policies from the start (False)
    :param demonstrator: None (reference): start from random actors; a name of
        :data:`maac_sb3.maac.demonstrations.DEMONSTRATORS` (``"reactive"``, ``"lookahead"``): before its first own
        transition the model stores ``demo_transitions`` of the demonstrator's transitions and clones its actors from
        them (beyond the paper; :mod:`maac_sb3.maac.demonstrations`)
    :param demo_transitions: the demonstrator's transitions (they do not count as the model's timesteps)
    :param demo_epochs: passes of behaviour cloning over them
    :param demo_noise: the probability that a demonstration step's action (of each agent) is uniformly random
        instead of the demonstrator's (the actors are still cloned to the demonstrator's choice)
    :param demo_env_kwargs: None: the demonstrations run in the training env; a dict of foraging-world fields:
        in a ForagingVecEnv of the same size whose world is the training env's with these changed (e.g.
        ``dict(n_resources=256, max_steps=1000)``: the states a long episode reaches), seeded as the training env
    :param demo_bc_weight: 0: the demonstrations only start the run; > 0: each policy update adds this x each
        agent's cross-entropy to the demonstrator's choices on a batch of the demonstrations (kept in memory, not
        saved: a loaded model regenerates them, which their seeding makes the same)
    :param critic_warmup: the first this many update rounds update the critic (and its target) only (0: none)
    :param bf16: run the forward passes of the update under bfloat16 autocast: ``True``, ``False`` (the default:
        float32, equal to the loop reference) or ``"auto"``: on where the CPU has bf16 matrix instructions
        (``amx_bf16`` or ``avx512_bf16``; elsewhere torch emulates them, slower than float32) or the GPU supports
        bf16, float32 elsewhere (:attr:`bf16_active`). The paper preset asks for ``"auto"`` (docs/maac.md, Speed)
    :param flush_denormals: treat floats below 1.2e-38 as zero in every torch thread while updating (on by
        default; see maac_sb3/common/perf.py: without it the critic's decaying weights slow rounds ~8x)
    :param onednn_float32: run the update's float32 matmuls on oneDNN instead of MKL where MKL is off its fast
        path (a non-Intel CPU with AVX-512) and oneDNN keeps float32's precision there, checked at first use
        (on by default; :func:`maac_sb3.common.perf.onednn_float32_available`): the same numbers to float32
        round-off, rounds 1.6x faster on an AMD EPYC of family 26 (docs/maac.md, Speed). False: torch's choice
    :param replay_buffer_class: default :class:`MAACReplayBuffer` (it must store ``agent_rewards``)
    :param replay_buffer_kwargs: its extra arguments (``reward_stats_over='all'``: standardise rewards by every
        transition ever stored, not only the stored ones; an ablation, docs/results.md §3)
    :param optimize_memory_usage: SB3's memory-saving buffer layout
    :param policy_kwargs: :class:`MAACPolicy` arguments (hidden sizes, heads, critic weight decay ...)
    :param stats_window_size: SB3 logging window
    :param tensorboard_log: TensorBoard folder
    :param verbose: 0, 1 or 2
    :param seed: seed for torch, numpy, random and the env
    :param device: "cpu", "cuda" or "auto"

    ``model.world``: every field of the foraging world the model was built for (``dataclasses.asdict`` of its
    ``ForagingConfig``; None for another env), saved in the zip and kept by ``load``, so a model file alone says
    what world it trained in.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MAACPolicy, "MAACPolicy": MAACPolicy}
    policy: MAACPolicy
    replay_buffer: MAACReplayBuffer

    def __init__(
        self,
        policy: str | type[MAACPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-3,
        critic_learning_rate: float | Schedule | None = None,
        buffer_size: int = 1_000_000,
        learning_starts: int = 1024,
        batch_size: int = 1024,
        tau: float = 1e-3,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 4,
        steps_per_update: int | None = 100,
        reward_scale: float = 100.0,
        reward_scale_final: float | None = None,
        attention_reg: float = 1e-3,
        policy_reg: float = 1e-3,
        critic_max_grad_norm: float | None = None,
        policy_max_grad_norm: float = 0.5,
        normalize_rewards: bool = True,
        entropy_in_bootstrap: bool = False,
        scale_encoder_grads: bool = True,
        policy_gradient: str = "sampled",
        uniform_warmup: bool = False,
        demonstrator: str | None = None,
        demo_transitions: int = 200_000,
        demo_epochs: int = 10,
        demo_noise: float = 0.0,
        demo_env_kwargs: dict[str, Any] | None = None,
        demo_bc_weight: float = 0.0,
        critic_warmup: int = 0,
        bf16: bool | str = False,
        flush_denormals: bool = True,
        onednn_float32: bool = True,
        replay_buffer_class: type[MAACReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        super().__init__(
            policy, env, learning_rate, buffer_size, learning_starts, batch_size, tau, gamma, train_freq,
            gradient_steps, action_noise=None, replay_buffer_class=replay_buffer_class or MAACReplayBuffer,
            replay_buffer_kwargs=replay_buffer_kwargs, optimize_memory_usage=optimize_memory_usage,
            policy_kwargs=policy_kwargs, stats_window_size=stats_window_size, tensorboard_log=tensorboard_log,
            verbose=verbose, device=device, seed=seed, sde_support=False, support_multi_env=True,
            supported_action_spaces=None,  # checked in _setup_model with a clearer message
        )
        self.critic_learning_rate = critic_learning_rate
        self.steps_per_update = steps_per_update
        self.reward_scale = reward_scale
        self.reward_scale_final = reward_scale_final
        self.attention_reg = attention_reg
        self.policy_reg = policy_reg
        self.critic_max_grad_norm = critic_max_grad_norm
        self.policy_max_grad_norm = policy_max_grad_norm
        self.normalize_rewards = normalize_rewards
        self.entropy_in_bootstrap = entropy_in_bootstrap
        self.scale_encoder_grads = scale_encoder_grads
        self.policy_gradient = policy_gradient
        self.uniform_warmup = uniform_warmup
        self.demonstrator = demonstrator
        self.demo_transitions = demo_transitions
        self.demo_epochs = demo_epochs
        self.demo_noise = demo_noise
        self.demo_env_kwargs = demo_env_kwargs
        self.critic_warmup = critic_warmup
        self.demo_bc_weight = demo_bc_weight
        self._demo_obs = self._demo_actions = None  # the demonstrations demo_bc_weight clones to (not saved)
        self.demo_accuracy: float | None = None  # set once the demonstrations have been cloned
        self.bf16 = bf16
        self.flush_denormals = flush_denormals
        self.onednn_float32 = onednn_float32
        self._pending_rounds = 0
        if _init_setup_model:  # a new model records its world; a loaded one keeps what its zip recorded
            self.world = world_record(world_of(self.env))
            self._setup_model()

    # --- set-up ------------------------------------------------------------------------------------------
    def _check_hyperparameters(self) -> None:
        checks = [
            ("batch_size", self.batch_size, self.batch_size >= 2, "an int >= 2 (BatchNorm needs 2 rows)"),
            ("tau", self.tau, 0.0 <= self.tau <= 1.0, "a float in [0, 1]"),
            ("gamma", self.gamma, 0.0 <= self.gamma <= 1.0, "a float in [0, 1]"),
            ("reward_scale", self.reward_scale, self.reward_scale > 0, "a float > 0 (alpha = 1/reward_scale)"),
            ("reward_scale_final", self.reward_scale_final, self.reward_scale_final is None
             or self.reward_scale_final > 0, "None or a float > 0 (the reward_scale at the end of the run)"),
            ("policy_gradient", self.policy_gradient, self.policy_gradient in POLICY_GRADIENTS,
             f"one of {POLICY_GRADIENTS}"),
            ("steps_per_update", self.steps_per_update,
             self.steps_per_update is None or int(self.steps_per_update) > 0, "None or an int > 0"),
            ("gradient_steps", self.gradient_steps, self.steps_per_update is None or self.gradient_steps >= 1,
             "an int >= 1 when steps_per_update is set (rounds per trigger; -1 needs steps_per_update=None)"),
            ("policy_max_grad_norm", self.policy_max_grad_norm, self.policy_max_grad_norm > 0, "a float > 0"),
            ("demonstrator", self.demonstrator, self.demonstrator is None or self.demonstrator in DEMONSTRATORS,
             f"None or one of {tuple(DEMONSTRATORS)}"),
            ("demo_transitions", self.demo_transitions, int(self.demo_transitions) >= 1, "an int >= 1"),
            ("demo_epochs", self.demo_epochs, int(self.demo_epochs) >= 1, "an int >= 1"),
            ("demo_bc_weight", self.demo_bc_weight, self.demo_bc_weight >= 0
             and (not self.demo_bc_weight or self.demonstrator is not None), "a float >= 0, > 0 only with a "
             "demonstrator"),
            ("demo_noise", self.demo_noise, 0.0 <= self.demo_noise <= 1.0, "a probability in [0, 1]"),
            ("demo_env_kwargs", self.demo_env_kwargs, self.demo_env_kwargs is None
             or isinstance(self.demo_env_kwargs, dict), "None or a dict of foraging-world fields"),
            ("critic_warmup", self.critic_warmup, int(self.critic_warmup) >= 0, "an int >= 0 (update rounds)"),
            ("critic_max_grad_norm", self.critic_max_grad_norm,
             self.critic_max_grad_norm is None or self.critic_max_grad_norm > 0, "None or a float > 0"),
            ("bf16", self.bf16, self.bf16 in (True, False, "auto"), "True, False or 'auto'"),
            ("onednn_float32", self.onednn_float32, isinstance(self.onednn_float32, bool), "True or False"),
        ]
        for name, value, ok, allowed in checks:
            if not ok:
                raise ValueError(f"MAAC.{name}={value!r} is not allowed: {allowed}")

    def _setup_model(self) -> None:
        self._check_hyperparameters()
        self.n_agents, self.obs_dim, self.n_actions = check_spaces(self.observation_space, self.action_space)
        if self.critic_learning_rate is not None:
            self.policy_kwargs["critic_lr_schedule"] = FloatSchedule(self.critic_learning_rate)
        super()._setup_model()
        if not isinstance(self.replay_buffer, MAACReplayBuffer):
            raise EnvContractError(f"replay_buffer_class={type(self.replay_buffer).__name__} is not allowed: "
                                   "MAAC needs a MAACReplayBuffer (it stores infos['agent_rewards'])")
        self._create_aliases()

    def _create_aliases(self) -> None:
        self.actor = self.policy.actor
        self.actor_target = self.policy.actor_target
        self.critic = self.policy.critic
        self.critic_target = self.policy.critic_target

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "actor", "actor_target", "critic", "critic_target", "_demo_obs",
                "_demo_actions"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "actor.optimizer", "critic.optimizer"], []

    # --- acting and the update schedule -------------------------------------------------------------------
    def _sample_action(self, learning_starts: int, action_noise=None, n_envs: int = 1):
        if self.uniform_warmup and self.num_timesteps < learning_starts:
            actions = np.array([self.action_space.sample() for _ in range(n_envs)])
        else:  # the reference explores by sampling its categorical policies from the first step
            actions, _ = self.predict(self._last_obs, deterministic=False)
        return actions, actions

    def _on_step(self) -> None:
        """Count the update rounds owed: ``gradient_steps`` each time the transition count crosses a multiple of
        ``steps_per_update`` with at least ``learning_starts`` transitions stored (reference main.py L85)."""
        if self.steps_per_update is None:
            return
        t, n = self.num_timesteps, self.n_envs
        crossed = t // self.steps_per_update - (t - n) // self.steps_per_update
        if crossed and self.replay_buffer.n_transitions() >= self.learning_starts:
            self._pending_rounds += crossed * self.gradient_steps

    # --- one update round -----------------------------------------------------------------------------------
    @property
    def bf16_active(self) -> bool:
        """Whether the update runs under bf16 autocast on this machine (``bf16="auto"`` resolved here: a run
        resumed on another machine may differ; each segment's manifest records its machine's CPU)."""
        if self.bf16 != "auto":
            return bool(self.bf16)
        if self.device.type == "cuda":
            return th.cuda.is_bf16_supported()
        return self.device.type == "cpu" and has_bf16_matmul()

    def _autocast(self):
        if self.bf16_active:
            return th.autocast(device_type=self.device.type, dtype=th.bfloat16)
        return contextlib.nullcontext()

    def train(self, gradient_steps: int, batch_size: int = 1024) -> None:
        if self.device.type == "cpu":
            keep_freed_memory()
            if getattr(self, "flush_denormals", True):
                flush_denormals()
        if self.steps_per_update is not None:
            gradient_steps, self._pending_rounds = self._pending_rounds, 0
        if gradient_steps <= 0:
            return
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.policy.critic_lr_schedule is not None:
            self._update_learning_rate(self.actor.optimizer)
            update_learning_rate(self.critic.optimizer,
                                 self.policy.critic_lr_schedule(self._current_progress_remaining))
        else:
            self._update_learning_rate(optimizers)
        stats: dict[str, list[float]] = {}
        for k in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            policies = self._n_updates + k >= getattr(self, "critic_warmup", 0)
            for key, value in self.update_round(data, policies=policies).items():
                stats.setdefault(key, []).append(value)
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        for key, values in stats.items():
            self.logger.record(f"train/{key}", float(np.mean(values)))
        if self.normalize_rewards:  # what the rewards are standardised by: it moves as the buffer's contents do
            mean, std = self.replay_buffer.reward_statistics()
            self.logger.record("train/reward_norm_mean", float(np.mean(mean)))
            self.logger.record("train/reward_norm_std", float(np.mean(std)))

    def agent_rewards(self, data) -> th.Tensor:
        """The sampled per-agent rewards (N, B), standardised by the buffer's statistics if asked (reference
        buffer.py L78-82; a zero std is left unscaled instead of dividing by zero)."""
        rewards = data.agent_rewards
        if self.normalize_rewards:
            mean, std = self.replay_buffer.reward_statistics()
            std = np.where(std > 0, std, 1.0)
            rewards = (rewards - th.as_tensor(mean, dtype=rewards.dtype, device=rewards.device)) / th.as_tensor(
                std, dtype=rewards.dtype, device=rewards.device)
        return rewards.T

    def prepare_batch(self, data: MAACReplayBufferSamples) -> Batch:
        """A replay sample in the networks' agent-major layout, with its BatchNorm statistics."""
        obs = data.observations.transpose(0, 1).contiguous()  # (N, B, D)
        next_obs = data.next_observations.transpose(0, 1).contiguous()
        actions = data.actions.T  # (N, B)
        # one set of batch statistics per batch serves every BatchNorm that sees it (critic, actor, targets)
        moments, next_moments = batch_moments(obs), batch_moments(next_obs)
        if self.bf16_active:  # cast once here what autocast would cast in every first layer that reads it (8 a round)
            moments, next_moments = in_dtype(moments, th.bfloat16), in_dtype(next_moments, th.bfloat16)
        return Batch(obs, next_obs, actions, F.one_hot(actions, self.n_actions).float(), self.agent_rewards(data),
                     1.0 - data.dones.view(1, -1), moments, next_moments)

    def alpha(self) -> float:
        """The entropy weight now: 1 / reward_scale, or with ``reward_scale_final`` 1 / (reward_scale x
        (reward_scale_final / reward_scale) ** progress), progress = 1 - SB3's progress remaining (0 -> 1)."""
        if self.reward_scale_final is None:
            return 1.0 / self.reward_scale
        progress = min(max(1.0 - self._current_progress_remaining, 0.0), 1.0)
        return 1.0 / (self.reward_scale * (self.reward_scale_final / self.reward_scale) ** progress)

    def td_target(self, batch: Batch) -> tuple[th.Tensor, PolicySample]:
        """``y_i = r_i + gamma (1 - d) Q'_i(o', a') - log pi'_i(a'_i | o'_i) / reward_scale`` with a' drawn from the
        target policies (paper eq. 2 as the reference codes it; ``entropy_in_bootstrap`` puts the entropy term
        inside the discounted bracket). Returns y (N, B) and the draw."""
        alpha = self.alpha()
        with th.no_grad(), self._autocast():
            next_pi = sample_actions(self.actor_target(batch.next_obs, batch.next_moments).float())
            next_onehot = F.one_hot(next_pi.actions, self.n_actions).float()
            next_q = self.critic_target(batch.next_obs, next_onehot, batch.next_moments).q.float()
            if self.entropy_in_bootstrap:
                target = batch.rewards + self.gamma * batch.not_done * (next_q - alpha * next_pi.log_pi)
            else:
                target = batch.rewards + self.gamma * batch.not_done * next_q - alpha * next_pi.log_pi
        return target, next_pi

    def critic_update(self, batch: Batch) -> dict[str, float]:
        """``sum_i MSE(Q_i(o, a), y_i) + attention_reg * sum_i sum_heads mean(logits^2)``; the shared modules'
        gradients scaled by 1/N, the whole gradient clipped to ``critic_max_grad_norm`` (10 N), one Adam step."""
        target, _ = self.td_target(batch)
        with self._autocast():
            out = self.critic(batch.obs, batch.onehot, batch.moments)
        q = out.q.float()
        critic_loss = F.mse_loss(q, target, reduction="none").mean(1).sum()
        attention_loss = self.attention_reg * out.attention_logit_sq.float()
        self.critic.optimizer.zero_grad(set_to_none=True)
        (critic_loss + attention_loss).backward()
        shared = self.critic.shared_parameters()
        if self.scale_encoder_grads:
            shared = [*shared, *self.critic.sa_encoder.parameters()]
        for p in shared:
            p.grad.mul_(1.0 / self.n_agents)
        max_norm = self.critic_max_grad_norm or 10.0 * self.n_agents
        grad_norm = th.nn.utils.clip_grad_norm_(self.critic.parameters(), max_norm)
        self.critic.optimizer.step()
        return {"critic_loss": critic_loss.item(), "attention_reg_loss": attention_loss.item(),
                "attention_entropy": attention_entropy(out.attention.float()).item(), "q_mean": q.mean().item(),
                "critic_grad_norm": float(grad_norm), "alpha": self.alpha()}

    def policy_objective(self, batch: Batch) -> tuple[th.Tensor, dict[str, th.Tensor]]:
        """Each agent's policy loss (N,) on a fresh draw from the current policies (paper eq. 3-4):
        ``mean[log pi_i(a_i) (log pi_i(a_i)/reward_scale - (Q_i(o, a) - b_i))] + policy_reg mean(logits^2)`` with
        the counterfactual baseline ``b_i = sum_c pi_i(c | o_i) Q_i(o, (a_-i, c))`` (``"expected"``: the exact
        expectation over agent i's actions instead of one draw)."""
        alpha = self.alpha()
        with self._autocast():
            logits = self.actor(batch.obs, batch.moments).float()
        pi = sample_actions(logits)
        with th.no_grad(), self._autocast():
            critic_pi = self.critic(batch.obs, F.one_hot(pi.actions, self.n_actions).float(), batch.moments)
        all_q = critic_pi.all_q.float()
        baseline = (pi.probs.detach() * all_q).sum(-1)
        if self.policy_gradient == "sampled":
            advantage = critic_pi.q.float() - baseline
            per_agent = (pi.log_pi * (alpha * pi.log_pi - advantage).detach()).mean(1)
        else:
            advantage = all_q - baseline.unsqueeze(-1)
            per_agent = (pi.probs * (alpha * pi.log_probs - advantage.detach())).sum(-1).mean(1)
        logit_reg = self.policy_reg * logits.square().mean(dim=(1, 2))
        if getattr(self, "demo_bc_weight", 0.0):
            logit_reg = logit_reg + self.demo_bc_weight * self.demo_bc_loss()
        return per_agent + logit_reg, {"pi": pi, "all_q": all_q, "q": critic_pi.q.float(), "baseline": baseline,
                                       "advantage": advantage, "policy_loss": per_agent}

    def policy_update(self, batch: Batch) -> dict[str, float]:
        """One Adam step of every policy on its own loss, each agent's gradient clipped to
        ``policy_max_grad_norm`` (0.5) separately, as the reference's sequential per-agent updates do."""
        losses, parts = self.policy_objective(batch)
        self.actor.optimizer.zero_grad(set_to_none=True)
        losses.sum().backward()  # the agents' parameters are disjoint: each gets the gradient of its own loss
        grad_norms = actor_parameters_per_agent_clip(self.actor, self.policy_max_grad_norm)
        self.actor.optimizer.step()
        pi = parts["pi"]
        return {"policy_loss": parts["policy_loss"].sum().item(),
                "entropy": -(pi.probs * pi.log_probs).sum(-1).mean().item(),
                "policy_grad_norm": grad_norms.mean().item()}

    def update_targets(self, policies: bool = True) -> None:
        """``theta' <- (1 - tau) theta' + tau theta`` for the target critic and target policies (parameters only:
        the reference does not blend BatchNorm buffers, and the targets always use batch statistics);
        ``policies=False``: the critic's target only."""
        pairs = ((self.critic, self.critic_target), (self.actor, self.actor_target))
        with th.no_grad():
            for net, target_net in pairs[: 2 if policies else 1]:
                th._foreach_lerp_(list(target_net.parameters()), list(net.parameters()), self.tau)

    def update_round(self, data: MAACReplayBufferSamples, policies: bool = True) -> dict[str, float]:
        """One reference round on one sample: critic update, policy update, target update (docs/reference.md §1.3).
        ``policies=False`` (the rounds of ``critic_warmup``) leaves the policies and their targets as they are."""
        with onednn_float32_matmuls(self.device.type == "cpu" and getattr(self, "onednn_float32", True)):
            batch = self.prepare_batch(data)
            stats = self.critic_update(batch)
            if policies:
                stats.update(self.policy_update(batch))
        self.update_targets(policies)
        return stats

    def _demonstrations(self, replay_buffer=None) -> tuple[np.ndarray, np.ndarray]:
        """The demonstrations (obs (T, N, D), the demonstrator's choices (T, N)), run in a fresh env of the training
        env's world (with ``demo_env_kwargs`` changed) seeded with the model's seed: the same every time they are
        run, so a resumed run regenerates those its ``demo_bc_weight`` needs instead of saving them. Added to
        ``replay_buffer`` if given."""
        from maac_sb3.maac import demonstrations

        env = self.env
        while isinstance(env, VecEnvWrapper):
            env = env.venv
        env = demonstrations.demo_env(env, getattr(self, "demo_env_kwargs", None) or {}, seed=self.seed)
        demo = demonstrations.make_demonstrator(self.demonstrator, env, seed=self.seed or 0)
        return demonstrations.collect(env, demo, int(self.demo_transitions), replay_buffer,
                                      noise=getattr(self, "demo_noise", 0.0), seed=self.seed or 0)

    def demo_bc_loss(self) -> th.Tensor:
        """Each agent's cross-entropy (N,) to the demonstrator's choices on ``batch_size`` demonstration rows."""
        if self._demo_obs is None:  # a loaded or resumed model: the same demonstrations again, not stored twice
            obs, actions = self._demonstrations()
            self._demo_obs, self._demo_actions = th.as_tensor(obs), th.as_tensor(actions.astype(np.int64))
        idx = th.randint(0, len(self._demo_obs), (self.batch_size,))
        x = self._demo_obs[idx].to(self.device).transpose(0, 1).contiguous()
        with self._autocast():
            logits = self.actor(x).float()
        y = self._demo_actions[idx].to(self.device).T.reshape(-1)
        ce = F.cross_entropy(logits.reshape(-1, logits.shape[-1]), y, reduction="none")
        return ce.view(self.n_agents, -1).mean(1)

    def demonstrate(self) -> None:
        """Store the demonstrator's transitions and clone the actors from them (``demonstrator``; once per model,
        before its first own transition). :mod:`maac_sb3.maac.demonstrations`."""
        from maac_sb3.maac import demonstrations

        if self._vec_normalize_env is not None:
            raise EnvContractError("demonstrator does not work under VecNormalize: the demonstrations would be "
                                   "stored unnormalised")
        obs, actions = self._demonstrations(self.replay_buffer)
        if getattr(self, "demo_bc_weight", 0.0):
            self._demo_obs, self._demo_actions = th.as_tensor(obs), th.as_tensor(actions.astype(np.int64))
        self.demo_accuracy = demonstrations.clone_actors(
            self.actor, self.actor_target, obs, actions, int(self.demo_epochs), self.batch_size,
            self.lr_schedule(1.0), seed=self.seed or 0)
        self._last_obs = None  # learn resets the env: the demonstrations' episodes are not the model's
        if self.verbose:
            print(f"Demonstrations: {len(obs) * self.n_agents} agent-steps of {self.demonstrator!r} stored and "
                  f"cloned ({self.demo_accuracy:.1%} of the last pass's actions by argmax)")

    def learn(self: SelfMAAC, total_timesteps: int, callback: MaybeCallback = None, log_interval: int = 4,
              tb_log_name: str = "MAAC", reset_num_timesteps: bool = True, progress_bar: bool = False) -> SelfMAAC:
        with warnings.catch_warnings():
            if getattr(self, "demonstrator", None) and self.demo_accuracy is None and self.num_timesteps == 0:
                self.demonstrate()
                reset_num_timesteps = True
                # SB3 cuts the demonstrations' last trajectory where the model's own begin; MAACReplayBuffer keeps
                # that transition's true next observation (buffers.py), so SB3's warning about it does not apply
                warnings.filterwarnings("ignore", message="The last trajectory in the replay buffer will be truncated")
            return super().learn(total_timesteps=total_timesteps, callback=callback, log_interval=log_interval,
                                 tb_log_name=tb_log_name, reset_num_timesteps=reset_num_timesteps,
                                 progress_bar=progress_bar)

    @classmethod
    def load(cls, path, env: GymEnv | None = None, device: th.device | str = "auto", custom_objects=None,
             print_system_info: bool = False, force_reset: bool = True, **kwargs):
        """As SB3's ``load``; an env whose spaces differ from the model's gives an :class:`EnvContractError`
        that names both."""
        try:
            return super().load(path, env=env, device=device, custom_objects=custom_objects,
                                print_system_info=print_system_info, force_reset=force_reset, **kwargs)
        except ValueError as err:
            if env is None or not str(err).startswith(("Observation spaces do not match",
                                                       "Action spaces do not match")):
                raise
            raise EnvContractError(
                f"the model in {path} does not match the env: {err}. A MAAC model only runs on envs with the "
                "observation and action spaces it was trained on (same n_agents, obs_dim and n_actions)") from None

    def load_replay_buffer(self, path, truncate_last_traj: bool = True) -> None:
        """As SB3's; a buffer smaller than this model's ``buffer_size`` (a run resumed with a larger one) grows to
        it, keeping every stored transition (:meth:`MAACReplayBuffer.grow`). SB3 would keep the loaded capacity
        and start overwriting where the old run would have. A ``reward_stats_over`` in this model's
        ``replay_buffer_kwargs`` is applied to the loaded buffer the same way."""
        super().load_replay_buffer(path, truncate_last_traj)
        over = (self.replay_buffer_kwargs or {}).get("reward_stats_over")
        if over is not None:  # the run's setting, as for buffer_size: a resumed ablation may change it
            self.replay_buffer.set_reward_stats_over(over)
        before = self.replay_buffer.buffer_size * self.replay_buffer.n_envs
        if self.replay_buffer.grow(self.buffer_size) and self.verbose:
            print(f"Replay buffer grown from {before} to {self.buffer_size} transitions (this model's buffer_size)")

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """As SB3's, with a message that names the shapes when the env does not match the model."""
        try:
            check_spaces(env.observation_space, env.action_space)
            super().set_env(env, force_reset)
        except ValueError as err:
            raise EnvContractError(
                f"this MAAC model was trained for observation_space={self.observation_space} and "
                f"action_space={self.action_space}; the env has observation_space={env.observation_space} and "
                f"action_space={env.action_space}: {err}") from None

