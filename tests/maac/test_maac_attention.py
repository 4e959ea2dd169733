"""The fused numba attention core against the same attention in torch operators: outputs and gradients.

The critic tests (test_maac_critic.py) pin the whole critic, with the fused core, to the per-agent loop
reference in float64; these pin the core alone, in float32 as training runs it and in float64, on shapes
other than the paper's, and with the regulariser's gradient, and under bf16 autocast (kernels on the bf16 bits).
"""

import pytest
import torch as th

from maac_sb3.maac import attention as A


def _inputs(n, b, heads, d, dtype, seed):
    g = th.Generator().manual_seed(seed)
    q, k, v = (th.randn(n, b, heads * d, generator=g, dtype=dtype).requires_grad_() for _ in range(3))
    grad_x = th.randn(n, b, heads * d, generator=g, dtype=dtype)
    return q, k, v, grad_x


@pytest.mark.parametrize("dtype", [th.float64, th.float32])
@pytest.mark.parametrize("n, b, heads, d", [(6, 64, 4, 32), (2, 7, 1, 3), (4, 33, 2, 5), (6, 300, 4, 32)])
def test_maac_fused_attention_matches_torch(dtype, n, b, heads, d):
    q, k, v, grad_x = _inputs(n, b, heads, d, dtype, seed=n + b)
    mask = th.eye(n, dtype=th.bool).view(n, 1, 1, n)
    results = []
    for fn in (A.attention_torch, lambda *a: A._FusedAttention.apply(*a[:4])):
        x, weights, logit_sq = fn(q, k, v, heads, mask)
        loss = (x * grad_x).sum() + 0.37 * logit_sq  # the regulariser's gradient flows too
        results.append((x.detach(), weights, logit_sq.detach(), th.autograd.grad(loss, (q, k, v))))
    (x0, w0, r0, g0), (x1, w1, r1, g1) = results
    tol = {} if dtype == th.float64 else {"rtol": 1e-4, "atol": 1e-5}
    th.testing.assert_close(x1, x0, **tol)
    th.testing.assert_close(w1, w0, **tol)
    th.testing.assert_close(r1, r0, **tol)
    for a, b_ in zip(g1, g0):
        th.testing.assert_close(a, b_, **tol)
    assert th.all(w1.diagonal(dim1=-2, dim2=-1) == 0)  # no agent attends to itself
    th.testing.assert_close(w1.sum(-1), th.ones_like(w1.sum(-1)))


def test_maac_attention_dispatch():
    q = th.zeros(3, 4, 8)
    assert A.fused_available(q, q) and A.fused_available(q.double(), q.double())
    assert not A.fused_available(q, q.double())  # one dtype
    assert not A.fused_available(q.bfloat16(), q.bfloat16())  # the kernels are float32 and float64
    assert A.fused_available(q.bfloat16(), q.bfloat16(), dtypes=(th.bfloat16,))
    mask = th.eye(3, dtype=th.bool).view(3, 1, 1, 3)
    x, _, _ = A.attention(q.bfloat16(), q.bfloat16(), q.bfloat16(), 2, mask)
    assert x.dtype == th.bfloat16  # bf16 outside autocast: torch's operators, in bf16


@pytest.mark.parametrize("n, b, heads, d", [(6, 3 * A.ROWS + 5, 4, 32), (2, 7, 1, 3)])  # parallel and serial
def test_maac_attention_under_bf16_autocast_runs_the_kernels_on_the_bf16_bits(n, b, heads, d):
    """Under CPU autocast the bf16 projections take the kernels row by row through float32 scratch: exactly the
    float32 kernels' result on float32 copies, rounded once to bf16 (outputs and gradients), the weights and the
    regulariser in float32, and close to torch's float32 formulation."""
    q, k, v, grad_x = (t.detach().bfloat16() for t in _inputs(n, b, heads, d, th.float32, seed=5))
    q, k, v = (t.requires_grad_() for t in (q, k, v))
    mask = th.eye(n, dtype=th.bool).view(n, 1, 1, n)
    with th.autocast("cpu", dtype=th.bfloat16):
        x, weights, logit_sq = A.attention(q, k, v, heads, mask)
    assert x.dtype == th.bfloat16 and weights.dtype == logit_sq.dtype == th.float32
    grads = th.autograd.grad((x.float() * grad_x.float()).sum() + 0.37 * logit_sq, (q, k, v))
    assert all(g.dtype == th.bfloat16 for g in grads)
    q32, k32, v32 = (t.detach().float().requires_grad_() for t in (q, k, v))
    x32, w32, r32 = A._FusedAttention.apply(q32, k32, v32, heads)
    g32 = th.autograd.grad((x32 * grad_x.float()).sum() + 0.37 * r32, (q32, k32, v32))
    assert th.equal(x, x32.bfloat16()) and th.equal(weights, w32) and th.equal(logit_sq, r32)
    for a, b in zip(grads, g32):
        assert th.equal(a, b.bfloat16())  # the float32 gradient, rounded once to bf16
    xt, wt, rt = A.attention_torch(q32, k32, v32, heads, mask)
    th.testing.assert_close(x32, xt, rtol=1e-4, atol=1e-5)
    th.testing.assert_close(r32, rt, rtol=1e-4, atol=1e-5)


def test_maac_bf16_rounding_is_torchs():
    """The kernels' float32 -> bf16 rounding (to nearest even) gives torch's bits, ties included; a NaN stays NaN."""
    import numpy as np

    special = th.tensor([1.0 + 2.0 ** -8, 1.0 + 3 * 2.0 ** -8, -(1.0 + 2.0 ** -8), 3.0e38, 1e-40, 0.0, -0.0,
                         float("inf"), float("nan")])
    values = th.cat([special, th.randn(10_000) * 10.0 ** th.randint(-30, 30, (10_000,))]).float()
    src = values.view(th.int32).numpy().view(np.uint32).reshape(1, 1, -1)
    dst = np.empty((1, 1, src.shape[2]), np.uint16)
    A._narrow(src, dst, 0)  # the compiled function
    ours = th.from_numpy(dst.view(np.int16)).view(th.bfloat16).view(-1)
    nan = values.isnan()
    assert th.equal(ours[~nan].view(th.int16), values[~nan].bfloat16().view(th.int16))
    assert ours[nan].isnan().all()  # a NaN's payload bits are the implementation's


def test_maac_parallel_attention_kernels_equal_the_serial_ones():
    """The parallel kernels run the serial kernels' rows on numba's threads: the same bits from the same build (here
    the one with runtime counts, which batches under two chunks take; training's batches take the parallel build with
    constant counts, equal to it to round-off: the next test)."""
    import numpy as np

    q, k, v, grad_x = (t.detach().numpy() for t in _inputs(6, 3 * A.ROWS + 5, 4, 32, th.float32, seed=3))
    outs = []
    for parallel in (False, True):
        fwd, bwd = A._forward_kernels(0, 0)[False, parallel], A._BACKWARD[False, parallel]
        x, w, raw = np.empty_like(q), np.empty((q.shape[1], 4, 6, 6), np.float32), np.empty((q.shape[1], 4, 6, 6),
                                                                                            np.float32)
        sq = fwd(q, k, v, 1 / np.sqrt(32), x, w, raw)
        grads = [np.full_like(q, np.nan) for _ in range(3)]  # the kernels overwrite every row
        bwd(q, k, v, w, raw, grad_x, 1 / np.sqrt(32), 0.01, *grads)
        outs.append((x, w, raw, sq, grads))
    (x0, w0, r0, s0, g0), (x1, w1, r1, s1, g1) = outs
    for a, b in ((x0, x1), (w0, w1), (r0, r1), *zip(g0, g1)):
        np.testing.assert_array_equal(a, b)  # row by row the same code
    assert s1 == pytest.approx(s0, rel=1e-12)  # the logits' squares summed per chunk, then over chunks


@pytest.mark.parametrize("bits", [False, True])
def test_maac_forward_kernels_with_constant_counts_equal_those_reading_them_at_run_time(bits):
    """The forward kernels built with the agent and head counts as constants compute what the build reading them from
    the arrays does (the benchmark's before, ``_forward_kernels(0, 0)``), to float32 round-off."""
    import numpy as np

    q, k, v, _ = (t.detach().bfloat16() if bits else t.detach() for t in _inputs(6, 3 * A.ROWS + 5, 4, 32,
                                                                                   th.float32, seed=4))
    outs = []
    for counts in ((6, 4), (0, 0)):
        x, w, raw = th.empty_like(q), th.empty(q.shape[1], 4, 6, 6), th.empty(q.shape[1], 4, 6, 6)
        sq = A._forward_kernels(*counts)[bits, True](*A._arrays(q, k, v), 1 / np.sqrt(32), *A._arrays(x, w, raw))
        outs.append((x.float(), w, raw, sq))
    (x0, w0, r0, s0), (x1, w1, r1, s1) = outs
    th.testing.assert_close(r1, r0, rtol=1e-6, atol=1e-5)
    th.testing.assert_close(w1, w0, rtol=1e-6, atol=1e-6)
    th.testing.assert_close(x1, x0, rtol=1e-2 if bits else 1e-6, atol=1e-2 if bits else 1e-5)  # bf16: one rounding
    assert s1 == pytest.approx(s0, rel=1e-6)


def test_maac_float32_softmax_exp_is_float32s_exp_to_a_few_ulp():
    """The forward kernels' branch-free exp (float32 rows): as close to exp as numpy's float32 exp is (2e-7
    relative) over the shifted logits' range; clamped to exp(-87) below -87 and to 1 above 0 (the diagonal's
    placeholder)."""
    import numpy as np

    xs = np.concatenate([-np.geomspace(1e-8, 87.0, 3000), np.linspace(-87.0, 0.0, 3000), [0.0, -0.0]])
    xs = xs.astype(np.float32)
    ours = np.array([A._exp_nonpositive(x) for x in xs], dtype=np.float64)
    exact = np.exp(xs.astype(np.float64))
    assert np.max(np.abs(ours - exact) / exact) < 2e-7
    assert A._exp_nonpositive(np.float32(-200.0)) == A._exp_nonpositive(np.float32(-87.0)) > 0
    assert A._exp_nonpositive(np.float32(50.0)) == 1.0


def test_maac_fused_attention_with_large_logits_matches_torch():
    """Queries 30x larger: scaled logits in the hundreds, so most exps of the float32 softmax underflow to the clamp
    (exp(-87)) and each row's weights are nearly one-hot; the weights and attended values still match torch's."""
    q, k, v, _ = _inputs(6, 200, 4, 32, th.float32, seed=11)
    q = (q.detach() * 30.0).requires_grad_()
    mask = th.eye(6, dtype=th.bool).view(6, 1, 1, 6)
    x0, w0, r0 = A.attention_torch(q, k, v, 4, mask)
    x1, w1, r1 = A._FusedAttention.apply(q, k, v, 4)
    th.testing.assert_close(w1, w0, rtol=1e-4, atol=1e-6)
    th.testing.assert_close(x1, x0, rtol=1e-4, atol=1e-4)
    th.testing.assert_close(r1, r0, rtol=1e-4, atol=0)
    assert th.all(w1.diagonal(dim1=-2, dim2=-1) == 0) and (w1.amax(-1) > 0.99).float().mean() > 0.5
