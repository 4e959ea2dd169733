"""The fused bias add + LeakyReLU on bf16 products (maac_sb3/maac/pointwise.py) against torch's two bf16 operators.

Forward: the same bits. Backward: the LeakyReLU's gradient the same bits, the bias's gradient summed in float32
(torch returns its sum rounded to bf16), so within bf16 rounding of torch's and far closer to the exact sum. The
critic under bf16 autocast with the fused pass against the same critic with torch's operators: the same outputs and
the same gradients but the biases'.
"""

import pytest
import torch as th
import torch.nn.functional as F

from maac_sb3.maac import pointwise
from maac_sb3.maac import policies as P

SPECIAL = [0.0, -0.0, 1e-3, -1e-3, 1e-39, -1e-39, 3.0e38, -3.0e38, float("inf"), float("-inf"), float("nan")]


def _product(shape, seed):
    g = th.Generator().manual_seed(seed)
    out = (th.randn(shape, generator=g) * 10.0 ** th.randint(-3, 4, shape, generator=g)).bfloat16()
    out.view(-1)[: len(SPECIAL)] = th.tensor(SPECIAL).bfloat16()
    return out


def _same_bits(a: th.Tensor, b: th.Tensor) -> bool:
    """Equal bit for bit where neither is NaN, NaN where either is (a NaN's payload is the implementation's)."""
    nan = a.isnan()
    return th.equal(nan, b.isnan()) and th.equal(a[~nan].view(th.int16), b[~nan].view(th.int16))


@pytest.mark.parametrize("shape, bias_shape", [((6, 1024, 128), (6, 1, 128)), ((6144, 128), (128,)),
                                               ((3, 37, 5), (3, 1, 5)), ((2, 70, 9), (9,))])
def test_maac_fused_bias_leaky_relu_gives_torchs_bf16_bits(shape, bias_shape):
    product = _product(shape, seed=len(shape) + shape[-1])
    bias = th.randn(bias_shape, generator=th.Generator().manual_seed(1)).requires_grad_()
    grad = _product(shape, seed=7)
    results = []
    for fused in (False, True):
        source = product.clone().requires_grad_()
        b = bias.detach().clone().requires_grad_()
        out = source * 1  # a non-leaf, as a layer's product is
        if fused:
            assert pointwise.serves(out, b)
            out = pointwise.bias_leaky_relu_(out, b)
        else:
            out = F.leaky_relu(out.add_(b.to(th.bfloat16)), inplace=True)
        out.backward(grad)
        results.append((out.detach(), source.grad, b.grad))
    (out0, dx0, db0), (out1, dx1, db1) = results
    assert _same_bits(out1, out0)
    assert _same_bits(dx1, dx0)
    assert db1.dtype == th.float32
    finite = th.isfinite(db0)
    exact = dx1.double().sum_to_size(bias_shape)  # the sum of the (shared) rounded gradient, exactly
    scale = dx1.double().abs().sum_to_size(bias_shape)  # float32 accumulation's error grows with the terms' size
    assert ((db1.double() - exact).abs() <= 1e-6 * scale)[finite].all()
    assert ((db1.double() - db0.double()).abs() <= 1e-2 * scale)[finite].all()  # torch's sum, rounded to bf16


def test_maac_fused_bias_leaky_relu_without_gradients_writes_in_place():
    """Under no_grad (the target and policy passes) the kernel runs without autograd, in place: the same bits."""
    product = _product((4, 100, 16), seed=3)
    bias = th.randn(4, 1, 16)
    expected = F.leaky_relu(product.clone().add_(bias.bfloat16()), inplace=True)
    out = product.clone()
    with th.no_grad():
        result = pointwise.bias_leaky_relu_(out, bias)
    assert result.data_ptr() == out.data_ptr() and _same_bits(out, expected)


def test_maac_fused_bias_leaky_relu_edge_values_give_torchs_bits():
    """Values the random test's biases swamp: signed zeros and subnormals through the LeakyReLU (a zero bias), a sum
    exactly cancelling (x = -bias), sums overflowing bf16 to infinity, and inf + (-inf)."""
    big = 3.0e38
    rows = th.tensor([SPECIAL,
                      [1.0, -1.0, 2.5, -2.5, big, -big, big, 1e-39, -1e-39, float("inf"), float("-inf")]])
    bias = th.tensor([[0.0] * len(SPECIAL), [-1.0, 1.0, -2.5, 2.5, big, -big, 0.0, 0.0, 0.0, float("-inf"),
                                             float("inf")]])
    product = rows.bfloat16().view(2, 1, -1).expand(2, 3, -1).contiguous()
    bias = bias.view(2, 1, -1)
    expected = F.leaky_relu(product.clone().add_(bias.bfloat16()), inplace=True)
    out = product.clone()
    with th.no_grad():
        pointwise.bias_leaky_relu_(out, bias)
    assert _same_bits(out, expected)


def test_maac_fused_pass_refuses_other_dtypes():
    with pytest.raises(TypeError, match="the fused pass takes a bf16 product, not torch.float32"):
        pointwise.bias_leaky_relu_(th.zeros(2, 3, 4), th.zeros(2, 1, 4))


def test_maac_fused_pass_serves_only_contiguous_cpu_bf16_products_with_float32_biases():
    bias3, bias1 = th.zeros(2, 1, 8), th.zeros(8)
    product = th.zeros(2, 5, 8, dtype=th.bfloat16)
    assert pointwise.serves(product, bias3) and pointwise.serves(product, bias1)
    assert not pointwise.serves(product.float(), bias3)  # float32 and float64 keep torch's operators
    assert not pointwise.serves(product.double(), bias3.double())
    assert not pointwise.serves(product, bias3.bfloat16())
    assert not pointwise.serves(th.zeros(2, 8, 5, dtype=th.bfloat16).transpose(1, 2), bias3)  # not contiguous
    assert not pointwise.serves(product, th.zeros(3, 1, 8))  # the bias's groups are not the product's
    assert not pointwise.serves(product, th.zeros(2, 5, 8))  # not one bias row per group
    assert not pointwise.serves(product, th.zeros(9))  # not the product's width
    assert not pointwise.serves(th.zeros(10, 8, dtype=th.bfloat16), bias3)


def _two_operators(out, bias):
    return F.leaky_relu(out.add_(P.matching(bias, out)), inplace=True)


def test_maac_bf16_critic_with_the_fused_pass_equals_torchs_operators(monkeypatch):
    """The whole critic under bf16 autocast, forward and backward: the fused pass gives the outputs and every weight's
    gradient of torch's two operators bit for bit (NaN-free here), and the biases' gradients within bf16 rounding."""
    th.manual_seed(0)
    n, b, d, a = 6, 96, 50, 5
    critic = P.AttentionCritic(n, d, a)
    obs = th.randn(n, b, d)
    onehot = F.one_hot(th.randint(0, a, (n, b)), a).float()
    grads = []
    for fused in (False, True):
        if not fused:
            monkeypatch.setattr(P, "bias_leaky_relu_", _two_operators)
        else:
            monkeypatch.undo()
        critic.zero_grad(set_to_none=True)
        with th.autocast("cpu", dtype=th.bfloat16):
            out = critic(obs, onehot)
        (out.all_q.float().square().mean() + out.attention_logit_sq.float()).backward()
        grads.append((out.all_q.detach(), {k: p.grad.clone() for k, p in critic.named_parameters()}))
    (q0, g0), (q1, g1) = grads
    assert th.equal(q1, q0)
    for name, grad in g1.items():
        if name.endswith("bias"):
            th.testing.assert_close(grad, g0[name], rtol=2e-2, atol=1e-3)
        else:
            assert th.equal(grad, g0[name]), name
