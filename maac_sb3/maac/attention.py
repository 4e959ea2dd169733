"""The critic's attention core on CPU in one fused pass: logits, softmax over the other agents, weighted values.

The reference computes, for every agent i, head k and batch row b, ``softmax_j (q_i . k_j / sqrt(d))`` over the
other agents j != i and the weighted sum of their values (docs/reference.md §1.1). With 6 agents
and 32 units per head that is 4096 products of a 6x32 and a 32x6 matrix: torch runs them as tiny batched
matmuls on permuted copies of the keys, queries and values, and its backward pass copies them again. These
numba kernels read the agent-major projections ``(N, B, H)`` as they come out of the linear maps, keep each
row's 6x6 logits in registers, and write the attended values back in the same layout: no permutes, no
intermediate tensors but the attention weights and raw logits (``(B, h, N, N)``, kept for the backward pass
and for logging).

Same numbers as the torch formulation to float round-off (tests/maac/test_maac_critic.py compares both, and the
loop reference, in float64). Used for float32 and float64 tensors on CPU. Under bf16 autocast on CPU the
projections come in bfloat16: the same kernels then read their bits row by row into float32 scratch and round the
attended values and the gradients back to bf16 (:class:`_FusedAttentionBF16`): exactly the float32 kernels on
float32 copies with the results cast afterwards, without the copies (3 MB each at the paper's sizes; the round
-20 %, benchmarks/results/maac_bf16_trial_attention.md), and more precise than torch's bf16 formulation. Other
devices, and bf16 tensors outside autocast, take :func:`attention_torch`.
"""

from __future__ import annotations

import math

import numpy as np
import torch as th
from numba import njit, prange


_OPTS = dict(fastmath=True, cache=True, nogil=True)


@njit(inline="always", **_OPTS)
def _forward_row(q, k, v, heads, scale, x, weights, raw, b):  # pragma: no cover - compiled
    """Row b of the forward pass; returns its sum over i != j of the raw logits squared."""
    n, _, hidden = q.shape
    d = hidden // heads
    zero = q.dtype.type(0.0)
    lowest = q.dtype.type(-3.0e38)
    sq = 0.0
    wb = weights[b]
    rb = raw[b]
    for i in range(n):
        qi = q[i, b]
        for j in range(n):
            if j == i:
                for h in range(heads):
                    rb[h, i, j] = zero
                continue
            kj = k[j, b]
            for h in range(heads):
                o = h * d
                acc = zero
                for c in range(d):
                    acc += qi[o + c] * kj[o + c]
                rb[h, i, j] = acc
                sq += acc * acc
        for h in range(heads):  # softmax over j != i of the scaled logits
            top = lowest  # fastmath assumes no infinities: start from the lowest finite value
            for j in range(n):
                if j != i and rb[h, i, j] * scale > top:
                    top = rb[h, i, j] * scale
            total = zero
            for j in range(n):
                if j == i:
                    wb[h, i, j] = zero
                else:
                    wb[h, i, j] = np.exp(rb[h, i, j] * scale - top)
                    total += wb[h, i, j]
            for j in range(n):
                wb[h, i, j] /= total
        xi = x[i, b]
        for c in range(hidden):
            xi[c] = zero
        for j in range(n):
            if j == i:
                continue
            vj = v[j, b]
            for h in range(heads):
                o = h * d
                w = wb[h, i, j]
                for c in range(d):
                    xi[o + c] += w * vj[o + c]
    return sq


def _forward_batch(q, k, v, heads, scale, x, weights, raw):  # pragma: no cover - compiled
    """q, k, v, x: (N, B, H); weights, raw: (B, h, N, N). Returns the sum over rows, heads and i != j of the
    raw logits squared."""
    sq = 0.0
    for b in range(q.shape[1]):
        sq += _forward_row(q, k, v, heads, scale, x, weights, raw, b)
    return sq


@njit(inline="always", **_OPTS)
def _backward_row(q, k, v, weights, raw, dx, scale, reg, dq, dk, dv, g, b):  # pragma: no cover - compiled
    """Row b of the backward pass into dq, dk, dv (its slices zeroed first, then accumulated); ``g`` is (h, N)
    scratch."""
    n, _, hidden = q.shape
    heads = weights.shape[1]
    d = hidden // heads
    zero = q.dtype.type(0.0)
    two_reg = q.dtype.type(2.0 * reg)
    wb = weights[b]
    rb = raw[b]
    for i in range(n):  # the row's gradients start at zero here, while they are in cache (no zero-filled inputs)
        for c in range(hidden):
            dq[i, b, c] = zero
            dk[i, b, c] = zero
            dv[i, b, c] = zero
    for i in range(n):
        dxi = dx[i, b]
        for j in range(n):  # d loss / d weight_ij = dx_i . v_j, and the values' gradient
            if j == i:
                for h in range(heads):
                    g[h, j] = zero
                continue
            vj = v[j, b]
            dvj = dv[j, b]
            for h in range(heads):
                o = h * d
                w = wb[h, i, j]
                acc = zero
                for c in range(d):
                    acc += dxi[o + c] * vj[o + c]
                    dvj[o + c] += w * dxi[o + c]
                g[h, j] = acc
        # softmax backward, the 1/sqrt(d) scaling and the regulariser: d loss / d raw logit
        for h in range(heads):
            dot = zero
            for j in range(n):
                dot += wb[h, i, j] * g[h, j]
            for j in range(n):
                g[h, j] = wb[h, i, j] * (g[h, j] - dot) * scale + two_reg * rb[h, i, j]
        qi = q[i, b]
        dqi = dq[i, b]
        for j in range(n):
            if j == i:
                continue
            kj = k[j, b]
            dkj = dk[j, b]
            for h in range(heads):
                o = h * d
                gh = g[h, j]
                for c in range(d):
                    dqi[o + c] += gh * kj[o + c]
                    dkj[o + c] += gh * qi[o + c]


def _backward_batch(q, k, v, weights, raw, dx, scale, reg, dq, dk, dv):  # pragma: no cover - compiled
    """Gradients of the forward pass into dq, dk, dv (N, B, H) (overwritten: each row zeroes its own). ``reg`` is the
    gradient of the loss with respect to each raw logit's square (the attention regulariser's weight)."""
    g = np.empty((weights.shape[1], q.shape[0]), dtype=q.dtype)
    for b in range(q.shape[1]):
        _backward_row(q, k, v, weights, raw, dx, scale, reg, dq, dk, dv, g, b)


ROWS = 64  # batch rows per task of the parallel kernels


def _forward_chunks(q, k, v, heads, scale, x, weights, raw):  # pragma: no cover - compiled
    """``_forward_batch`` over chunks of ROWS rows on numba's threads (rows are independent)."""
    n_chunks = (q.shape[1] + ROWS - 1) // ROWS
    part = np.zeros(n_chunks)
    for c in prange(n_chunks):
        sq = 0.0
        for b in range(c * ROWS, min(q.shape[1], (c + 1) * ROWS)):
            sq += _forward_row(q, k, v, heads, scale, x, weights, raw, b)
        part[c] = sq
    return part.sum()


def _backward_chunks(q, k, v, weights, raw, dx, scale, reg, dq, dk, dv):  # pragma: no cover - compiled
    """``_backward_batch`` over chunks of ROWS rows on numba's threads: a row writes only its own gradients."""
    n_chunks = (q.shape[1] + ROWS - 1) // ROWS
    for c in prange(n_chunks):
        g = np.empty((weights.shape[1], q.shape[0]), dtype=q.dtype)
        for b in range(c * ROWS, min(q.shape[1], (c + 1) * ROWS)):
            _backward_row(q, k, v, weights, raw, dx, scale, reg, dq, dk, dv, g, b)


_forward_kernel = njit(**_OPTS)(_forward_batch)
_backward_kernel = njit(**_OPTS)(_backward_batch)
# batches of two chunks or more run on numba's threads, between torch's operators (each build is its own function:
# numba caches a function by its name, not by ``parallel``)
_forward_parallel = njit(parallel=True, **_OPTS)(_forward_chunks)
_backward_parallel = njit(parallel=True, **_OPTS)(_backward_chunks)


# bf16 projections (under CPU autocast) reach the kernels as their bits, uint16: each row is widened into float32
# scratch (a bf16 is the upper half of a float32, so exactly), the float32 row code runs on it, and its results are
# rounded back to bf16 to nearest even, as torch rounds. The same numbers as the float32 kernels on float32 copies
# with the results cast to bf16 afterwards, without the copies: 3 MB arrays read and written in half the bytes.
@njit(inline="always", **_OPTS)
def _widen(src, bits, b):  # pragma: no cover - compiled
    """Row b of ``src`` (N, B, H) bf16 bits into ``bits`` (N, 1, H), the bits of float32."""
    for i in range(src.shape[0]):
        for c in range(src.shape[2]):
            bits[i, 0, c] = np.uint32(src[i, b, c]) << np.uint32(16)


@njit(inline="always", **_OPTS)
def _narrow(bits, dst, b):  # pragma: no cover - compiled
    """``bits`` (N, 1, H), float32 bits, rounded to nearest even into row b of ``dst`` (N, B, H) bf16 bits."""
    for i in range(dst.shape[0]):
        for c in range(dst.shape[2]):
            u = np.int64(bits[i, 0, c])
            if (u & 0x7FFFFFFF) > 0x7F800000:  # NaN: a quiet NaN
                dst[i, b, c] = np.uint16(0x7FC0)
            else:
                dst[i, b, c] = np.uint16((u + 0x7FFF + ((u >> 16) & 1)) >> 16)


def _forward_bf16_chunks(q, k, v, heads, scale, x, weights, raw):  # pragma: no cover - compiled
    """``_forward_chunks`` on bf16 bits: q, k, v, x (N, B, H) uint16; weights, raw (B, h, N, N) float32."""
    n, b_total, hidden = q.shape
    n_chunks = (b_total + ROWS - 1) // ROWS
    part = np.zeros(n_chunks)
    for c in prange(n_chunks):
        bits = np.empty((4, n, 1, hidden), np.uint32)
        f = bits.view(np.float32)
        sq = 0.0
        for b in range(c * ROWS, min(b_total, (c + 1) * ROWS)):
            _widen(q, bits[0], b)
            _widen(k, bits[1], b)
            _widen(v, bits[2], b)
            sq += _forward_row(f[0], f[1], f[2], heads, scale, f[3], weights[b:b + 1], raw[b:b + 1], 0)
            _narrow(bits[3], x, b)
        part[c] = sq
    return part.sum()


def _backward_bf16_chunks(q, k, v, weights, raw, dx, scale, reg, dq, dk, dv):  # pragma: no cover - compiled
    """``_backward_chunks`` on bf16 bits: q, k, v, dx in and dq, dk, dv out (N, B, H) uint16."""
    n, b_total, hidden = q.shape
    n_chunks = (b_total + ROWS - 1) // ROWS
    for c in prange(n_chunks):
        g = np.empty((weights.shape[1], n), dtype=np.float32)
        bits = np.empty((7, n, 1, hidden), np.uint32)
        f = bits.view(np.float32)
        for b in range(c * ROWS, min(b_total, (c + 1) * ROWS)):
            _widen(q, bits[0], b)
            _widen(k, bits[1], b)
            _widen(v, bits[2], b)
            _widen(dx, bits[3], b)
            _backward_row(f[0], f[1], f[2], weights[b:b + 1], raw[b:b + 1], f[3], scale, reg, f[4], f[5], f[6], g, 0)
            _narrow(bits[4], dq, b)
            _narrow(bits[5], dk, b)
            _narrow(bits[6], dv, b)


_forward_bf16 = njit(parallel=True, **_OPTS)(_forward_bf16_chunks)
_backward_bf16 = njit(parallel=True, **_OPTS)(_backward_bf16_chunks)


def _bits(t: th.Tensor) -> np.ndarray:
    """A contiguous bf16 tensor's memory as uint16 (numpy has no bfloat16)."""
    return t.view(th.int16).numpy().view(np.uint16)


class _FusedAttentionBF16(th.autograd.Function):
    """The fused core on bf16 projections: bf16 attended values and gradients, float32 weights and regulariser."""

    @staticmethod
    def forward(ctx, queries, keys, values, heads):
        q, k, v = (x.detach().contiguous() for x in (queries, keys, values))
        n, b, hidden = q.shape
        scale = 1.0 / math.sqrt(hidden // heads)
        x = th.empty_like(q)
        weights = th.empty(b, heads, n, n, dtype=th.float32)
        raw = th.empty(b, heads, n, n, dtype=th.float32)
        sq = _forward_bf16(_bits(q), _bits(k), _bits(v), heads, scale, _bits(x), weights.numpy(), raw.numpy())
        ctx.save_for_backward(q, k, v, weights, raw)
        ctx.scale, ctx.count = scale, b * (n - 1)
        ctx.mark_non_differentiable(weights)
        return x, weights, weights.new_tensor(sq / (b * (n - 1)))

    @staticmethod
    def backward(ctx, dx, _dweights, dlogit_sq):
        q, k, v, weights, raw = ctx.saved_tensors
        dx = th.zeros_like(q) if dx is None else dx.to(th.bfloat16).contiguous()
        reg = 0.0 if dlogit_sq is None else float(dlogit_sq) / ctx.count
        dq, dk, dv = th.empty_like(q), th.empty_like(k), th.empty_like(v)  # the kernels write every row
        _backward_bf16(_bits(q), _bits(k), _bits(v), weights.numpy(), raw.numpy(), _bits(dx), ctx.scale, reg,
                       _bits(dq), _bits(dk), _bits(dv))
        return dq, dk, dv, None


def _np(t: th.Tensor) -> np.ndarray:
    return t.detach().contiguous().numpy()


class _FusedAttention(th.autograd.Function):
    @staticmethod
    def forward(ctx, queries, keys, values, heads):
        q, k, v = (x.detach().contiguous() for x in (queries, keys, values))
        n, b, hidden = q.shape
        scale = 1.0 / math.sqrt(hidden // heads)
        x = th.empty_like(q)
        weights = q.new_empty(b, heads, n, n)
        raw = q.new_empty(b, heads, n, n)
        kernel = _forward_parallel if b >= 2 * ROWS else _forward_kernel
        sq = kernel(q.numpy(), k.numpy(), v.numpy(), heads, scale, x.numpy(), weights.numpy(), raw.numpy())
        ctx.save_for_backward(q, k, v, weights, raw)
        ctx.scale, ctx.count = scale, b * (n - 1)
        ctx.mark_non_differentiable(weights)
        return x, weights, q.new_tensor(sq / (b * (n - 1)))

    @staticmethod
    def backward(ctx, dx, _dweights, dlogit_sq):
        q, k, v, weights, raw = ctx.saved_tensors
        if dx is None:
            dx = th.zeros_like(q)
        reg = 0.0 if dlogit_sq is None else float(dlogit_sq) / ctx.count
        dq, dk, dv = th.empty_like(q), th.empty_like(k), th.empty_like(v)  # the kernels zero each row first
        kernel = _backward_parallel if q.shape[1] >= 2 * ROWS else _backward_kernel
        kernel(q.numpy(), k.numpy(), v.numpy(), weights.numpy(), raw.numpy(), _np(dx), ctx.scale, reg, dq.numpy(),
               dk.numpy(), dv.numpy())
        return dq, dk, dv, None


def attention_torch(queries: th.Tensor, keys: th.Tensor, values: th.Tensor, heads: int, self_mask_j: th.Tensor
                    ) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    """The same attention in torch operators (any device and dtype). Arguments as :func:`attention`;
    ``self_mask_j`` is the (N, 1, 1, N) boolean identity that masks an agent out of its own softmax."""
    n, b, hidden = queries.shape
    d = hidden // heads
    # (N, B, H) -> (B, h, N, d)
    keys, values, queries = (x.reshape(n, b, heads, d).permute(1, 2, 0, 3) for x in (keys, values, queries))
    # logits with the attended-to agent j leading, (N_j, B, h, N_i): a softmax over a leading axis is ~20x
    # faster on CPU than over a trailing axis of 6
    logits = th.matmul(keys, queries.transpose(-1, -2)).permute(2, 0, 1, 3)
    logit_sq = logits.square().masked_fill(self_mask_j, 0.0).sum() / (b * (n - 1))
    weights = th.softmax((logits / math.sqrt(d)).masked_fill(self_mask_j, float("-inf")), dim=0)
    weights = weights.permute(1, 2, 3, 0)  # (B, h, N_i, N_j)
    attended = th.matmul(weights, values)  # (B, h, N_i, d)
    x = attended.permute(2, 0, 1, 3).reshape(n, b, hidden)  # heads side by side, head 0 first
    return x, weights, logit_sq


def fused_available(*tensors: th.Tensor, dtypes: tuple[th.dtype, ...] = (th.float32, th.float64)) -> bool:
    """Whether the numba kernels serve these tensors: on CPU, of one dtype, one of ``dtypes`` (by default the
    kernels' own, float32 and float64)."""
    return (all(t.device.type == "cpu" for t in tensors) and len({t.dtype for t in tensors}) == 1
            and tensors[0].dtype in dtypes)


def attention(queries: th.Tensor, keys: th.Tensor, values: th.Tensor, heads: int, self_mask_j: th.Tensor
              ) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    """Multi-head attention of every agent over the others.

    ``queries``, ``keys``, ``values``: (N, B, H), heads side by side along H (head k is units k*d .. k*d+d-1).
    Returns the attended values x (N, B, H) in the same layout, the weights (B, h, N_i, N_j) (zero on the
    diagonal) and the attention regulariser ``sum_{heads, i != j} mean_b(raw logit^2) / (N - 1)``
    (the raw logits are ``q . k`` before the 1/sqrt(d) scaling).
    """
    if fused_available(queries, keys, values):
        return _FusedAttention.apply(queries, keys, values, heads)
    if th.is_autocast_enabled("cpu") and fused_available(queries, keys, values, dtypes=(th.bfloat16,)):
        return _FusedAttentionBF16.apply(queries, keys, values, heads)
    if th.is_autocast_enabled("cpu") and fused_available(queries, keys, values, dtypes=(th.float16,)):
        return _FusedAttention.apply(queries.float(), keys.float(), values.float(), heads)
    return attention_torch(queries, keys, values, heads, self_mask_j)
