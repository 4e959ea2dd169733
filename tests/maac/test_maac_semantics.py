"""MAAC's semantics: the properties the reference implementation's algorithm relies on."""

import numpy as np
import pytest
import torch as th
import torch.nn.functional as F

from maac_sb3.common.contract import agent_rewards_from_infos
from maac_sb3.maac.policies import AttentionCritic, actor_parameters_per_agent_clip
from tests.maac.helpers import fill_buffer, small_env, small_model

N, B, D, A = 4, 32, 6, 5


@pytest.fixture
def model():
    m = small_model()
    fill_buffer(m)
    m.policy.set_training_mode(True)
    return m


def test_maac_own_action_cannot_change_own_all_action_q():
    th.manual_seed(0)
    critic = AttentionCritic(N, D, A, hidden_dim=16)
    obs = th.randn(N, B, D)
    actions = th.randint(0, A, (N, B))
    base = critic(obs, F.one_hot(actions, A).float())
    for i in range(N):
        changed = actions.clone()
        changed[i] = (changed[i] + 1) % A
        out = critic(obs, F.one_hot(changed, A).float())
        th.testing.assert_close(out.all_q[i], base.all_q[i])  # agent i's counterfactual row is unchanged
        others = [j for j in range(N) if j != i]
        assert not th.allclose(out.all_q[others], base.all_q[others])  # but the others see the change
        # Q of the taken action is read off the all-action row at the new action
        th.testing.assert_close(out.q[i], out.all_q[i].gather(-1, changed[i].unsqueeze(-1)).squeeze(-1))


def test_maac_no_agent_attends_to_itself():
    critic = AttentionCritic(N, D, A, hidden_dim=16)
    out = critic(th.randn(N, B, D), F.one_hot(th.randint(0, A, (N, B)), A).float())
    diag = out.attention.diagonal(dim1=-2, dim2=-1)
    assert th.all(diag == 0)
    th.testing.assert_close(out.attention.sum(-1), th.ones(B, 4, N))


def test_maac_baseline_is_policy_weighted_all_action_q(model):
    batch = model.prepare_batch(model.replay_buffer.sample(64))
    _, parts = model.policy_objective(batch)
    pi = parts["pi"]
    expected = (pi.probs * parts["all_q"]).sum(-1)
    th.testing.assert_close(parts["baseline"], expected.detach())
    th.testing.assert_close(parts["advantage"], parts["q"] - expected.detach())


@pytest.mark.parametrize("entropy_in_bootstrap", [False, True])
def test_maac_target_contains_the_entropy_term(entropy_in_bootstrap):
    model = small_model(entropy_in_bootstrap=entropy_in_bootstrap, gamma=0.9, reward_scale=7.0)
    fill_buffer(model)
    batch = model.prepare_batch(model.replay_buffer.sample(64))
    batch = batch._replace(not_done=(th.arange(64) % 2).float().view(1, -1))  # half the rows terminated
    th.manual_seed(5)
    target, next_pi = model.td_target(batch)
    next_q = model.critic_target(batch.next_obs, F.one_hot(next_pi.actions, 5).float(), batch.next_moments).q
    entropy = next_pi.log_pi / 7.0
    if entropy_in_bootstrap:  # SAC: discounted and masked with Q'
        expected = batch.rewards + 0.9 * batch.not_done * (next_q - entropy)
    else:  # the reference: -log pi'/reward_scale outside the bracket, on terminal rows too
        expected = batch.rewards + 0.9 * batch.not_done * next_q - entropy
    th.testing.assert_close(target, expected)
    assert th.all(next_pi.log_pi < 0)


def test_maac_entropy_weight_anneals_from_reward_scale_to_its_final_value():
    # alpha = 1/reward_scale throughout by default; with reward_scale_final the scale moves geometrically over
    # the run's progress, and the target and the policy loss use the current value
    assert small_model(reward_scale=7.0).alpha() == 1 / 7.0
    model = small_model(reward_scale=100.0, reward_scale_final=1000.0)
    for remaining, scale in ((1.0, 100.0), (0.5, 1000.0 ** 0.5 * 10.0), (0.0, 1000.0), (-0.2, 1000.0)):
        model._current_progress_remaining = remaining
        assert model.alpha() == pytest.approx(1 / scale)
    fill_buffer(model)
    batch = model.prepare_batch(model.replay_buffer.sample(64))
    model._current_progress_remaining = 0.0
    th.manual_seed(5)
    target, next_pi = model.td_target(batch)
    next_q = model.critic_target(batch.next_obs, F.one_hot(next_pi.actions, 5).float(), batch.next_moments).q
    th.testing.assert_close(target, batch.rewards + model.gamma * batch.not_done * next_q - next_pi.log_pi / 1000.0)
    assert model.critic_update(batch)["alpha"] == 1 / 1000.0  # what train/alpha logs
    with pytest.raises(ValueError, match="reward_scale_final"):
        small_model(reward_scale_final=0.0)


def test_maac_targets_move_by_exactly_tau(model):
    model.tau = 0.25
    before = {name: p.detach().clone() for name, p in model.policy.named_parameters()}
    model.update_round(model.replay_buffer.sample(64))
    after = dict(model.policy.named_parameters())
    for net in ("critic", "actor"):
        for name, p in getattr(model, net).named_parameters():
            tgt = f"{net}_target.{name}"
            th.testing.assert_close(after[tgt], 0.75 * before[tgt] + 0.25 * after[f"{net}.{name}"])


def test_maac_clipping_holds(model):
    model.critic_max_grad_norm, model.policy_max_grad_norm = 1e-3, 1e-4
    seen = {}

    def record(opt, key, per_agent):
        step = opt.step

        def wrapped(*a, **kw):
            grads = [p.grad for p in opt.param_groups[0]["params"] if p.grad is not None]
            if per_agent:
                seen[key] = th.stack([g.reshape(g.shape[0], -1).square().sum(1) for g in grads]).sum(0).sqrt()
            else:
                seen[key] = th.sqrt(sum(g.square().sum() for g in grads))
            return step(*a, **kw)
        opt.step = wrapped

    record(model.critic.optimizer, "critic", False)
    record(model.actor.optimizer, "actor", True)
    stats = model.update_round(model.replay_buffer.sample(64))
    assert stats["critic_grad_norm"] > 1e-3  # the clip was active
    assert seen["critic"] <= 1e-3 * (1 + 1e-4)
    assert seen["actor"].shape == (3,) and th.all(seen["actor"] <= 1e-4 * (1 + 1e-4))


def test_maac_per_agent_clip_leaves_small_gradients_alone():
    from maac_sb3.maac.policies import MAACActor
    actor = MAACActor(3, 4, 2, hidden_dim=8)
    actor(th.randn(3, 16, 4)).square().sum().backward()
    grads = [p.grad.clone() for p in actor.parameters()]
    norms = actor_parameters_per_agent_clip(actor, max_norm=1e9)
    for g, p in zip(grads, actor.parameters()):
        th.testing.assert_close(p.grad, g)
    assert norms.shape == (3,)


def test_maac_reward_statistics_match_the_filled_buffer():
    model = small_model(buffer_size=64)  # 16 rows per env: wraps around during the fill
    fill_buffer(model, steps=40)
    buf = model.replay_buffer
    assert buf.full
    rows = buf.agent_rewards.reshape(-1, model.n_agents)
    mean, std = buf.reward_statistics()
    np.testing.assert_allclose(mean, rows.mean(0), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(std, rows.std(0), rtol=1e-6, atol=1e-9)
    # the stored per-agent rewards sum to the stored team reward
    np.testing.assert_allclose(buf.agent_rewards.sum(-1), buf.rewards, rtol=1e-5, atol=1e-5)


def test_maac_reward_statistics_over_all_keep_what_was_overwritten():
    """reward_stats_over="all": the statistics of every agent reward ever stored, not only the stored ones."""
    model = small_model(buffer_size=64, replay_buffer_kwargs=dict(reward_stats_over="all"))
    buf = model.replay_buffer
    written = []
    add = buf.add

    def recording_add(obs, next_obs, action, reward, done, infos):
        written.append(agent_rewards_from_infos(infos, model.n_agents))
        add(obs, next_obs, action, reward, done, infos)

    buf.add = recording_add
    fill_buffer(model, steps=40)  # 16 rows per env: 24 rows overwritten
    assert buf.full and len(written) == 40
    every = np.concatenate(written).astype(np.float64)
    mean, std = buf.reward_statistics()
    np.testing.assert_allclose(mean, every.mean(0), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(std, every.std(0), rtol=1e-6, atol=1e-9)
    stored = buf.agent_rewards.reshape(-1, model.n_agents)
    assert not np.allclose(mean, stored.mean(0))  # the overwritten rows count
    buf.set_reward_stats_over("buffer")  # back to the reference's: the stored rows alone
    np.testing.assert_allclose(buf.reward_statistics()[0], stored.mean(0), rtol=1e-6, atol=1e-9)
    with pytest.raises(ValueError, match="reward_stats_over='window'"):
        buf.set_reward_stats_over("window")


def test_maac_standardised_rewards_use_buffer_statistics(model):
    data = model.replay_buffer.sample(64)
    mean, std = model.replay_buffer.reward_statistics()
    expected = (data.agent_rewards.numpy() - mean) / std
    np.testing.assert_allclose(model.agent_rewards(data).T.numpy(), expected, rtol=1e-5, atol=1e-6)
    model.normalize_rewards = False
    np.testing.assert_array_equal(model.agent_rewards(data).T.numpy(), data.agent_rewards.numpy())


def test_maac_seeded_run_is_reproducible_bit_for_bit():
    params = []
    for _ in range(2):
        model = small_model(seed=3)
        model.learn(600)
        params.append({k: v.clone() for k, v in model.policy.state_dict().items()})
    assert params[0].keys() == params[1].keys()
    for key in params[0]:
        assert th.equal(params[0][key], params[1][key]), key


def test_maac_reference_schedule_runs_four_rounds_per_hundred_transitions():
    env = small_env(n_envs=12)
    model = small_model(env=env, steps_per_update=100, gradient_steps=4, learning_starts=1024, batch_size=32)
    model.learn(2400)
    # crossings of a multiple of 100 with >= 1024 stored: t = 1104 (the reference's first update), 1200, ... 2400
    crossings = [t for t in range(12, 2401, 12) if t // 100 > (t - 12) // 100 and t >= 1024]
    assert crossings[0] == 1104
    assert model._n_updates == 4 * len(crossings)
