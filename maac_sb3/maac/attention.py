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
projections come in bfloat16: the same row code then reads their bits into float32 scratch and rounds the attended
values and the gradients back to bf16: exactly the float32 kernels on float32 copies with the results cast
afterwards (NaN payloads aside), without the copies (3 MB each at the paper's sizes; the round -23 %,
benchmarks/results/maac_bf16_trial_attention.md), and more precise than torch's bf16 formulation. float16 under
autocast runs the float32 kernels on float32 copies. Other devices, and bf16 or float16 tensors outside autocast,
take :func:`attention_torch`.
"""

from __future__ import annotations

import math

import numpy as np
import torch as th
from numba import njit, prange


# fastmath without its approximate reciprocals and functions: a vectorised loop and its scalar remainder then round
# alike, so the bf16 kernels give the float32 kernels' bits whatever the columns' alignment
_OPTS = dict(fastmath={"nnan", "ninf", "nsz", "contract", "reassoc"}, cache=True, nogil=True)

# The kernels read and write the projections feature-major: (N, H, B) in memory, the batch fastest. Every inner loop
# then runs over a chunk's batch columns, contiguous, with no horizontal sums: it vectorises over rows. The column
# indices are unsigned (numba checks a signed index for wraparound, and that check keeps LLVM from vectorising).
COLS = 64  # batch columns per chunk: per task of the parallel kernels, and the width of the scratch rows


@njit(inline="always", **_OPTS)
def _forward_cols(q, k, v, heads, scale, x, weights, raw, uq, uw, m, L):  # pragma: no cover - compiled
    """Columns ``uq .. uq + m`` of q, k, v, x (N, H, *) and ``uw .. uw + m`` of weights, raw (h, N, N, B); ``L``
    (N + 2, COLS) scratch. Returns the sum over these columns, heads and i != j of the raw logits squared."""
    n, hidden = q.shape[0], q.shape[1]
    d = hidden // heads
    zero = q.dtype.type(0.0)
    lowest = q.dtype.type(-3.0e38)  # fastmath assumes no infinities: start from the lowest finite value
    sq = 0.0
    top, total = n, n + 1  # rows of L
    for i in range(n):
        for h in range(heads):
            o = h * d
            for j in range(n):  # raw logits q_i . k_j of head h, a row of L per j
                for r in range(m):
                    L[j, r] = zero
                if j != i:
                    for c in range(d):
                        for r in range(m):
                            L[j, r] += q[i, o + c, uq + r] * k[j, o + c, uq + r]
                for r in range(m):
                    raw[h, i, j, uw + r] = L[j, r]
                    sq += L[j, r] * L[j, r]
            for r in range(m):  # softmax over j != i of the scaled logits
                L[top, r] = lowest
                L[total, r] = zero
            for j in range(n):
                if j != i:
                    for r in range(m):
                        L[top, r] = max(L[top, r], L[j, r] * scale)
            for j in range(n):
                if j != i:
                    for r in range(m):
                        L[j, r] = np.exp(L[j, r] * scale - L[top, r])
                        L[total, r] += L[j, r]
            for j in range(n):
                for r in range(m):
                    L[j, r] /= L[total, r]  # the diagonal stays zero
                    weights[h, i, j, uw + r] = L[j, r]
            for c in range(d):  # the weighted values
                for r in range(m):
                    x[i, o + c, uq + r] = zero
                for j in range(n):
                    if j != i:
                        for r in range(m):
                            x[i, o + c, uq + r] += L[j, r] * v[j, o + c, uq + r]
    return sq


@njit(inline="always", **_OPTS)
def _backward_cols(q, k, v, weights, raw, dx, scale, reg, dq, dk, dv, uq, uw, m, G):  # pragma: no cover
    """The backward pass of columns ``uq .. uq + m`` (q, k, v, dx in, dq, dk, dv out: their columns zeroed first,
    then accumulated) and ``uw .. uw + m`` of weights, raw; ``G`` (2 N + 1, COLS) scratch."""
    n, hidden = q.shape[0], q.shape[1]
    heads = weights.shape[0]
    d = hidden // heads
    zero = q.dtype.type(0.0)
    two_reg = q.dtype.type(2.0 * reg)
    dot = 2 * n  # rows of G: n gradients, n weights, their dot product
    for i in range(n):  # the columns' gradients start at zero here, while they are in cache
        for c in range(hidden):
            for r in range(m):
                dq[i, c, uq + r] = zero
                dk[i, c, uq + r] = zero
                dv[i, c, uq + r] = zero
    for i in range(n):
        for h in range(heads):
            o = h * d
            for j in range(n):  # the weights of (i, h) into scratch once: their rows are B apart
                for r in range(m):
                    G[n + j, r] = weights[h, i, j, uw + r]
            for j in range(n):  # d loss / d weight_ij = dx_i . v_j, and the values' gradient
                for r in range(m):
                    G[j, r] = zero
                if j != i:
                    for c in range(d):
                        for r in range(m):
                            G[j, r] += dx[i, o + c, uq + r] * v[j, o + c, uq + r]
                            dv[j, o + c, uq + r] += G[n + j, r] * dx[i, o + c, uq + r]
            # softmax backward, the 1/sqrt(d) scaling and the regulariser: d loss / d raw logit
            for r in range(m):
                G[dot, r] = zero
            for j in range(n):
                for r in range(m):
                    G[dot, r] += G[n + j, r] * G[j, r]
            for j in range(n):
                for r in range(m):
                    G[j, r] = G[n + j, r] * (G[j, r] - G[dot, r]) * scale + two_reg * raw[h, i, j, uw + r]
            for j in range(n):
                if j != i:
                    for c in range(d):
                        for r in range(m):
                            dq[i, o + c, uq + r] += G[j, r] * k[j, o + c, uq + r]
                            dk[j, o + c, uq + r] += G[j, r] * q[i, o + c, uq + r]


@njit(inline="always", **_OPTS)
def _columns(c, b):  # pragma: no cover - compiled
    """Chunk c's first column and width, unsigned (a batch of b columns)."""
    b0 = c * COLS
    return np.uint64(b0), np.uint64(min(b, b0 + COLS) - b0)


@njit(inline="always", **_OPTS)
def _load(src, dst, u, m):  # pragma: no cover - compiled
    """Columns ``u .. u + m`` of ``src`` (N, H, B) into ``dst`` (N, H, COLS) scratch: its rows are 64 columns apart,
    where the batch's rows are B (a power of two at the paper's sizes: the same cache sets, row after row)."""
    for i in range(src.shape[0]):
        for c in range(src.shape[1]):
            for r in range(m):
                dst[i, c, r] = src[i, c, u + r]


@njit(inline="always", **_OPTS)
def _store(src, dst, u, m):  # pragma: no cover - compiled
    """``src`` (N, H, COLS) scratch into columns ``u .. u + m`` of ``dst`` (N, H, B)."""
    for i in range(dst.shape[0]):
        for c in range(dst.shape[1]):
            for r in range(m):
                dst[i, c, u + r] = src[i, c, r]


def _forward_chunks(q, k, v, heads, scale, x, weights, raw):  # pragma: no cover - compiled
    """q, k, v, x: (N, H, B); weights, raw: (h, N, N, B). Returns the sum over columns, heads and i != j of the raw
    logits squared. Chunks of COLS columns are independent (in a ``prange`` in the parallel build), each worked on
    in scratch."""
    n, hidden, b = q.shape
    n_chunks = (b + COLS - 1) // COLS
    part = np.zeros(n_chunks)
    typed = q.dtype.type(scale)  # float32 arithmetic on float32 arrays
    for c in prange(n_chunks):
        u, m = _columns(c, b)
        f = np.empty((4, n, hidden, COLS), q.dtype)  # each task its own scratch
        L = np.empty((n + 2, COLS), q.dtype)
        _load(q, f[0], u, m)
        _load(k, f[1], u, m)
        _load(v, f[2], u, m)
        part[c] = _forward_cols(f[0], f[1], f[2], heads, typed, f[3], weights, raw, np.uint64(0), u, m, L)
        _store(f[3], x, u, m)
    return part.sum()


def _backward_chunks(q, k, v, weights, raw, dx, scale, reg, dq, dk, dv):  # pragma: no cover - compiled
    """Gradients of the forward pass into dq, dk, dv (N, H, B) (overwritten). ``reg`` is the gradient of the loss
    with respect to each raw logit's square (the attention regulariser's weight)."""
    n, hidden, b = q.shape
    typed = q.dtype.type(scale)
    for c in prange((b + COLS - 1) // COLS):
        u, m = _columns(c, b)
        f = np.empty((7, n, hidden, COLS), q.dtype)
        G = np.empty((2 * n + 1, COLS), q.dtype)
        _load(q, f[0], u, m)
        _load(k, f[1], u, m)
        _load(v, f[2], u, m)
        _load(dx, f[3], u, m)
        _backward_cols(f[0], f[1], f[2], weights, raw, f[3], typed, reg, f[4], f[5], f[6], np.uint64(0), u, m, G)
        _store(f[4], dq, u, m)
        _store(f[5], dk, u, m)
        _store(f[6], dv, u, m)


# bf16 projections (under CPU autocast) reach the kernels as their bits, uint16: each chunk's columns are widened
# into float32 scratch (a bf16 is the upper half of a float32, so exactly), the float32 column code runs on it, and
# its results are rounded back to bf16 to nearest even, as torch rounds. The float32 kernels' numbers on float32
# copies with the results cast to bf16 afterwards, without the copies: 3 MB arrays read and written in half the bytes.
@njit(inline="always", **_OPTS)
def _widen(src, bits, u, m):  # pragma: no cover - compiled
    """Columns ``u .. u + m`` of ``src`` (N, H, B) bf16 bits into ``bits`` (N, H, COLS), the bits of float32."""
    for i in range(src.shape[0]):
        for c in range(src.shape[1]):
            for r in range(m):
                bits[i, c, r] = np.uint32(src[i, c, u + r]) << np.uint32(16)


@njit(inline="always", **_OPTS)
def _narrow(bits, dst, u, m):  # pragma: no cover - compiled
    """``bits`` (N, H, COLS), float32 bits, rounded to nearest even into columns ``u .. u + m`` of ``dst`` (N, H, B)
    bf16 bits."""
    for i in range(dst.shape[0]):
        for c in range(dst.shape[1]):
            for r in range(m):
                w = bits[i, c, r]
                rounded = np.uint16((w + np.uint32(0x7FFF) + ((w >> np.uint32(16)) & np.uint32(1))) >> np.uint32(16))
                # NaN: a quiet NaN
                dst[i, c, u + r] = np.uint16(0x7FC0) if (w & np.uint32(0x7FFFFFFF)) > np.uint32(0x7F800000) else rounded


def _forward_bf16_chunks(q, k, v, heads, scale, x, weights, raw):  # pragma: no cover - compiled
    """``_forward_chunks`` on bf16 bits: q, k, v, x (N, H, B) uint16; weights, raw (h, N, N, B) float32."""
    n, hidden, b = q.shape
    n_chunks = (b + COLS - 1) // COLS
    part = np.zeros(n_chunks)
    typed = np.float32(scale)
    for c in prange(n_chunks):
        u, m = _columns(c, b)
        bits = np.empty((4, n, hidden, COLS), np.uint32)  # each task its own scratch
        f = bits.view(np.float32)
        L = np.empty((n + 2, COLS), np.float32)
        _widen(q, bits[0], u, m)
        _widen(k, bits[1], u, m)
        _widen(v, bits[2], u, m)
        part[c] = _forward_cols(f[0], f[1], f[2], heads, typed, f[3], weights, raw, np.uint64(0), u, m, L)
        _narrow(bits[3], x, u, m)
    return part.sum()


def _backward_bf16_chunks(q, k, v, weights, raw, dx, scale, reg, dq, dk, dv):  # pragma: no cover - compiled
    """``_backward_chunks`` on bf16 bits: q, k, v, dx in and dq, dk, dv out (N, H, B) uint16."""
    n, hidden, b = q.shape
    typed = np.float32(scale)
    for c in prange((b + COLS - 1) // COLS):
        u, m = _columns(c, b)
        bits = np.empty((7, n, hidden, COLS), np.uint32)
        f = bits.view(np.float32)
        G = np.empty((2 * n + 1, COLS), np.float32)
        _widen(q, bits[0], u, m)
        _widen(k, bits[1], u, m)
        _widen(v, bits[2], u, m)
        _widen(dx, bits[3], u, m)
        _backward_cols(f[0], f[1], f[2], weights, raw, f[3], typed, reg, f[4], f[5], f[6], np.uint64(0), u, m, G)
        _narrow(bits[4], dq, u, m)
        _narrow(bits[5], dk, u, m)
        _narrow(bits[6], dv, u, m)


# (forward, backward) kernels by (bf16 bits, batch of two chunks or more): those run on numba's threads, between
# torch's operators. Each build is its own function: numba caches a function by its name, not by ``parallel``.
_KERNELS = {(False, False): (njit(**_OPTS)(_forward_chunks), njit(**_OPTS)(_backward_chunks)),
            (False, True): (njit(parallel=True, **_OPTS)(_forward_chunks),
                            njit(parallel=True, **_OPTS)(_backward_chunks)),
            (True, False): (njit(**_OPTS)(_forward_bf16_chunks), njit(**_OPTS)(_backward_bf16_chunks)),
            (True, True): (njit(parallel=True, **_OPTS)(_forward_bf16_chunks),
                           njit(parallel=True, **_OPTS)(_backward_bf16_chunks))}


def _arrays(*tensors: th.Tensor) -> list[np.ndarray]:
    """The kernels' view of tensors: their numpy arrays, a bf16 tensor's bits as uint16 (numpy has no bfloat16)."""
    return [t.view(th.int16).numpy().view(np.uint16) if t.dtype == th.bfloat16 else t.numpy() for t in tensors]


def feature_major(t: th.Tensor) -> th.Tensor:
    """``t`` (N, B, H) as the kernels read it: (N, H, B) contiguous, the batch fastest; no copy where ``t`` is
    already the transposed view of such a tensor (as the critic makes its projections)."""
    return t.detach().transpose(1, 2).contiguous()


class _FusedAttention(th.autograd.Function):
    """The fused core on float32 or float64 projections, or on bf16 ones through their bits (bf16 attended values
    and gradients; the weights and the regulariser in float32). Takes and returns (N, B, H) tensors; inside, and in
    the memory of what it returns, they are feature-major (:func:`feature_major`)."""

    @staticmethod
    def forward(ctx, queries, keys, values, heads):
        q, k, v = (feature_major(t) for t in (queries, keys, values))
        n, hidden, b = q.shape
        scale = 1.0 / math.sqrt(hidden // heads)
        bits = q.dtype == th.bfloat16
        x = th.empty_like(q)
        weights = th.empty(heads, n, n, b, dtype=th.float32 if bits else q.dtype)
        raw = th.empty_like(weights)
        forward, _ = _KERNELS[bits, b >= 2 * COLS]
        sq = forward(*_arrays(q, k, v), heads, scale, *_arrays(x, weights, raw))
        ctx.save_for_backward(q, k, v, weights, raw)
        ctx.scale, ctx.count = scale, b * (n - 1)
        weights = weights.permute(3, 0, 1, 2)  # (B, h, N_i, N_j)
        ctx.mark_non_differentiable(weights)
        return x.transpose(1, 2), weights, weights.new_tensor(sq / (b * (n - 1)))

    @staticmethod
    def backward(ctx, dx, _dweights, dlogit_sq):
        q, k, v, weights, raw = ctx.saved_tensors
        dx = th.zeros_like(q) if dx is None else feature_major(dx.to(q.dtype))
        reg = 0.0 if dlogit_sq is None else float(dlogit_sq) / ctx.count
        dq, dk, dv = th.empty_like(q), th.empty_like(k), th.empty_like(v)  # the kernels zero each chunk first
        _, backward = _KERNELS[q.dtype == th.bfloat16, q.shape[2] >= 2 * COLS]
        backward(*_arrays(q, k, v, weights, raw, dx), ctx.scale, reg, *_arrays(dq, dk, dv))
        return dq.transpose(1, 2), dk.transpose(1, 2), dv.transpose(1, 2), None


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
    autocast = th.is_autocast_enabled("cpu")
    if fused_available(queries, keys, values) or (
            autocast and fused_available(queries, keys, values, dtypes=(th.bfloat16,))):  # bf16: on its bits
        return _FusedAttention.apply(queries, keys, values, heads)
    if autocast and fused_available(queries, keys, values, dtypes=(th.float16,)):
        return _FusedAttention.apply(queries.float(), keys.float(), values.float(), heads)
    return attention_torch(queries, keys, values, heads, self_mask_j)
