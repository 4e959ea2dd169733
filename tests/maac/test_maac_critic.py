"""The batched MAAC networks against a plain per-agent-loop version written as the reference is.

Q of the taken action, Q for all actions, attention weights, the attention regulariser and every parameter
gradient must agree on random inputs (float64, so the comparison is tight).
"""

import pytest
import torch as th
import torch.nn.functional as F

from benchmarks.loop_reference import LoopAttentionCritic, LoopPolicy, batched_grads_as_loop, copy_from_batched
from maac_sb3.maac.policies import AttentionCritic, MAACActor

N, B, D, A = 4, 64, 7, 3


def _inputs(seed: int):
    g = th.Generator().manual_seed(seed)
    obs = th.randn(N, B, D, generator=g, dtype=th.float64) * 3 + 1
    actions = th.randint(0, A, (N, B), generator=g)
    return obs, actions, F.one_hot(actions, A).double()


def _pair(seed: int, **kw):
    th.manual_seed(seed)
    batched = AttentionCritic(N, D, A, hidden_dim=16, attend_heads=4, **kw).double()
    loop = LoopAttentionCritic(N, D, A, hidden_dim=16, attend_heads=4).double()
    copy_from_batched(loop, batched)
    return batched, loop


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_maac_batched_critic_matches_loop(seed):
    batched, loop = _pair(seed)
    obs, actions, onehot = _inputs(seed + 10)
    out = batched(obs, onehot)
    qs, all_qs, regs, probs = loop(list(obs), list(onehot))
    th.testing.assert_close(out.q, th.cat(qs, dim=1).T)
    th.testing.assert_close(out.all_q, th.stack(all_qs))
    th.testing.assert_close(1e-3 * out.attention_logit_sq, sum(regs))
    for i in range(N):
        others = [j for j in range(N) if j != i]
        for h in range(4):
            th.testing.assert_close(out.attention[:, h, i, others], probs[i][h].squeeze(1))
    # gradients of a loss that touches every output
    g = th.Generator().manual_seed(seed)
    wq, wall = th.randn(N, B, generator=g, dtype=th.float64), th.randn(N, B, A, generator=g, dtype=th.float64)
    (out.q * wq).sum().add((out.all_q * wall).sum()).add(out.attention_logit_sq).backward()
    loop_loss = sum((qs[i].squeeze(1) * wq[i]).sum() + (all_qs[i] * wall[i]).sum() for i in range(N))
    (loop_loss + sum(regs) / 1e-3).backward()
    expected = dict(loop.named_parameters())
    for name, grad in batched_grads_as_loop(batched).items():
        th.testing.assert_close(grad, expected[name].grad, msg=lambda m, n=name: f"{n}: {m}")


def test_maac_batched_critic_matches_loop_without_action_normalisation():
    th.manual_seed(3)
    batched = AttentionCritic(N, D, A, hidden_dim=16, attend_heads=4, normalize_actions=False).double()
    loop = LoopAttentionCritic(N, D, A, hidden_dim=16, attend_heads=4, normalize_actions=False).double()
    copy_from_batched(loop, batched)
    obs, _, onehot = _inputs(4)
    out = batched(obs, onehot)
    qs, all_qs, _, _ = loop(list(obs), list(onehot))
    th.testing.assert_close(out.all_q, th.stack(all_qs))
    default = AttentionCritic(N, D, A, hidden_dim=16, attend_heads=4).double()
    default.load_state_dict(batched.state_dict())
    assert not th.allclose(default(obs, onehot).all_q, out.all_q)  # the option changes the computation


def test_maac_batched_actor_matches_loop_policies():
    th.manual_seed(0)
    actor = MAACActor(N, D, A, hidden_dim=16).double()
    loops = [LoopPolicy(D, A, hidden_dim=16).double() for _ in range(N)]
    with th.no_grad():
        for i, lp in enumerate(loops):
            for name in ("fc1", "fc2"):
                getattr(lp, name).weight.copy_(getattr(actor, name).weight[i].T)
                getattr(lp, name).bias.copy_(getattr(actor, name).bias[i].reshape(-1))
            lp.fc3.weight.copy_(actor.out.weight[i].T)
            lp.fc3.bias.copy_(actor.out.bias[i].reshape(-1))
    obs, _, _ = _inputs(5)
    for _ in range(3):  # train mode: batch statistics, and the running statistics move identically
        logits = actor(obs)
        for i, lp in enumerate(loops):
            th.testing.assert_close(logits[i], lp(obs[i]))
    for i, lp in enumerate(loops):
        th.testing.assert_close(actor.running_mean[i], lp.in_fn.running_mean)
        th.testing.assert_close(actor.running_var[i], lp.in_fn.running_var)
    actor.eval()
    for lp in loops:
        lp.eval()
    logits = actor(obs[:, :5])
    for i, lp in enumerate(loops):  # eval mode: running statistics
        th.testing.assert_close(logits[i], lp(obs[i, :5]))
