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

import functools
import math

import numpy as np
import torch as th
from llvmlite import ir
from numba import njit, prange, types
from numba.extending import intrinsic


_OPTS = dict(fastmath=True, cache=True, nogil=True)


@intrinsic
def as_float(typingctx, bits):  # pragma: no cover - compiled
    """The float32 whose bits are ``bits`` (uint32): a bit cast, which numba has no scalar form of."""
    return types.float32(types.uint32), lambda context, builder, sig, args: builder.bitcast(args[0], ir.FloatType())


@intrinsic
def as_bits(typingctx, value):  # pragma: no cover - compiled
    """The bits (uint32) of the float32 ``value``."""
    return types.uint32(types.float32), lambda context, builder, sig, args: builder.bitcast(args[0], ir.IntType(32))


@njit(inline="always", **_OPTS)
def _exp_nonpositive(x):  # pragma: no cover - compiled
    """exp(x) in float32 for the x <= 0 of a softmax's shifted logits, within a few ulp of float32's exp, branch-free
    so that a loop of it vectorises (numba's np.exp on a scalar is a call into libm): x = n ln 2 + r, |r| <= ln 2 / 2,
    a degree-7 polynomial for exp(r) (Cephes' expf) and 2^n from its bits. x is clamped to [-87, 0]: below -87 it gives
    exp(-87), about 1.6e-38, negligible beside a softmax's largest term, exp(0) = 1, and above 0 (only a row's
    diagonal, 0 less the largest logit, which the caller zeroes afterwards) 1, so 2^n stays a normal float."""
    x = min(max(x, np.float32(-87.0)), np.float32(0.0))
    n = np.floor(x * np.float32(1.44269504) + np.float32(0.5))
    r = x - n * np.float32(0.693359375) + n * np.float32(2.12194440e-4)  # ln 2 in two parts: r exact
    p = np.float32(1.9875691500e-4)
    p = p * r + np.float32(1.3981999507e-3)
    p = p * r + np.float32(8.3334519073e-3)
    p = p * r + np.float32(4.1665795894e-2)
    p = p * r + np.float32(1.6666665459e-1)
    p = p * r + np.float32(5.0000001201e-1)
    p = p * r * r + r + np.float32(1.0)
    return p * as_float(np.uint32(np.int32(n) + np.int32(127)) << np.uint32(23))


@njit(inline="always", **_OPTS)
def _forward_row(q, k, v, n, heads, scale, x, weights, raw, b):  # pragma: no cover - compiled
    """Row b of the forward pass; returns its sum over i != j of the raw logits squared. ``n`` agents and ``heads``
    heads (``q.shape[0]`` and ``weights.shape[1]``): the compile-time constants of :func:`_forward_kernels`'s builds,
    so that LLVM unrolls the short loops over them (values read at run time in its ``(0, 0)`` build).

    float32 rows take their softmax in float32 with every exp of the row in one vectorised loop
    (:func:`_exp_nonpositive`); float64 rows (the loop-reference tests) in float64 with np.exp."""
    hidden = q.shape[2]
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
    if q.itemsize == 4:  # a constant of the array type: one branch is compiled away
        f_scale = np.float32(scale)
        for h in range(heads):  # the scaled logits less their row's largest (j != i), then all exps at once
            for i in range(n):
                top = lowest
                for j in range(n):
                    if j != i and rb[h, i, j] * f_scale > top:
                        top = rb[h, i, j] * f_scale
                for j in range(n):
                    wb[h, i, j] = rb[h, i, j] * f_scale - top
        flat = wb.reshape(heads * n * n)
        for t in range(flat.shape[0]):
            flat[t] = _exp_nonpositive(flat[t])
        for h in range(heads):
            for i in range(n):
                wb[h, i, i] = zero
                total = zero
                for j in range(n):
                    total += wb[h, i, j]
                for j in range(n):
                    wb[h, i, j] /= total
    else:
        for h in range(heads):  # softmax over j != i of the scaled logits
            for i in range(n):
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
    for i in range(n):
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


def _backward_chunks(q, k, v, weights, raw, dx, scale, reg, dq, dk, dv):  # pragma: no cover - compiled
    """``_backward_batch`` over chunks of ROWS rows on numba's threads: a row writes only its own gradients."""
    n_chunks = (q.shape[1] + ROWS - 1) // ROWS
    for c in prange(n_chunks):
        g = np.empty((weights.shape[1], q.shape[0]), dtype=q.dtype)
        for b in range(c * ROWS, min(q.shape[1], (c + 1) * ROWS)):
            _backward_row(q, k, v, weights, raw, dx, scale, reg, dq, dk, dv, g, b)


_backward_kernel = njit(**_OPTS)(_backward_batch)
# batches of two chunks or more run on numba's threads, between torch's operators (each build is its own function:
# numba caches a function by its name, not by ``parallel``; the bf16 builds below likewise)
_backward_parallel = njit(parallel=True, **_OPTS)(_backward_chunks)


# bf16 projections (under CPU autocast) reach the kernels as their bits, uint16: each row is widened into float32
# scratch (a bf16 is the upper half of a float32, so exactly), the float32 row code runs on it, and its results are
# rounded back to bf16 to nearest even, as torch rounds. The float32 kernels' numbers on float32 copies with the
# results cast to bf16 afterwards, without the copies: 3 MB arrays read and written in half the bytes.
@njit(inline="always", **_OPTS)
def _widen(src, bits, b):  # pragma: no cover - compiled
    """Row b of ``src`` (N, B, H) bf16 bits into ``bits`` (N, 1, H), the bits of float32."""
    for i in range(src.shape[0]):
        for c in range(src.shape[2]):
            bits[i, 0, c] = np.uint32(src[i, b, c]) << np.uint32(16)


@njit(inline="always", **_OPTS)
def bf16_bits(bits):  # pragma: no cover - compiled
    """A float32's bits (uint32) rounded to nearest even to a bf16's (uint16), as torch rounds; a NaN to a quiet
    NaN."""
    u = np.int64(bits)
    if (u & 0x7FFFFFFF) > 0x7F800000:
        return np.uint16(0x7FC0)
    return np.uint16((u + 0x7FFF + ((u >> 16) & 1)) >> 16)


@njit(inline="always", **_OPTS)
def _narrow(bits, dst, b):  # pragma: no cover - compiled
    """``bits`` (N, 1, H), float32 bits, rounded to nearest even into row b of ``dst`` (N, B, H) bf16 bits."""
    for i in range(dst.shape[0]):
        for c in range(dst.shape[2]):
            dst[i, b, c] = bf16_bits(bits[i, 0, c])


@njit(inline="always", **_OPTS)
def _forward_bf16_row(q, k, v, n, heads, scale, x, weights, raw, b, bits):  # pragma: no cover - compiled
    """``_forward_row`` of row b on bf16 bits (q, k, v, x uint16), through ``bits`` (4, N, 1, H) uint32 scratch."""
    f = bits.view(np.float32)
    _widen(q, bits[0], b)
    _widen(k, bits[1], b)
    _widen(v, bits[2], b)
    sq = _forward_row(f[0], f[1], f[2], n, heads, scale, f[3], weights[b:b + 1], raw[b:b + 1], 0)
    _narrow(bits[3], x, b)
    return sq


@njit(inline="always", **_OPTS)
def _backward_bf16_row(q, k, v, weights, raw, dx, scale, reg, dq, dk, dv, g, b, bits):  # pragma: no cover
    """``_backward_row`` of row b on bf16 bits (q, k, v, dx in, dq, dk, dv out), through ``bits`` (7, N, 1, H)."""
    f = bits.view(np.float32)
    _widen(q, bits[0], b)
    _widen(k, bits[1], b)
    _widen(v, bits[2], b)
    _widen(dx, bits[3], b)
    _backward_row(f[0], f[1], f[2], weights[b:b + 1], raw[b:b + 1], f[3], scale, reg, f[4], f[5], f[6], g, 0)
    _narrow(bits[4], dq, b)
    _narrow(bits[5], dk, b)
    _narrow(bits[6], dv, b)


def _backward_bf16_batch(q, k, v, weights, raw, dx, scale, reg, dq, dk, dv):  # pragma: no cover - compiled
    """``_backward_batch`` on bf16 bits: q, k, v, dx in and dq, dk, dv out (N, B, H) uint16."""
    g = np.empty((weights.shape[1], q.shape[0]), dtype=np.float32)
    bits = np.empty((7, q.shape[0], 1, q.shape[2]), np.uint32)
    for b in range(q.shape[1]):
        _backward_bf16_row(q, k, v, weights, raw, dx, scale, reg, dq, dk, dv, g, b, bits)


def _backward_bf16_chunks(q, k, v, weights, raw, dx, scale, reg, dq, dk, dv):  # pragma: no cover - compiled
    """``_backward_bf16_batch`` over chunks of ROWS rows on numba's threads, as ``_backward_chunks``."""
    n_chunks = (q.shape[1] + ROWS - 1) // ROWS
    for c in prange(n_chunks):
        g = np.empty((weights.shape[1], q.shape[0]), dtype=np.float32)
        bits = np.empty((7, q.shape[0], 1, q.shape[2]), np.uint32)
        for b in range(c * ROWS, min(q.shape[1], (c + 1) * ROWS)):
            _backward_bf16_row(q, k, v, weights, raw, dx, scale, reg, dq, dk, dv, g, b, bits)


# backward kernels by (bf16 bits, batch of two chunks or more); the forward kernels by the same key from
# _forward_kernels(n, heads)
_BACKWARD = {(False, False): _backward_kernel, (False, True): _backward_parallel,
             (True, False): njit(**_OPTS)(_backward_bf16_batch),
             (True, True): njit(parallel=True, **_OPTS)(_backward_bf16_chunks)}


@functools.cache
def _forward_kernels(n, heads):
    """The forward kernels for arrays of ``n`` agents and ``heads`` heads (no check: the caller takes both from the
    arrays), by (bf16 bits, batch of two chunks or more), with both counts as compile-time constants (closure
    variables, which numba compiles as constants and hashes into its cache key: each pair compiles once and is cached
    on disk). LLVM then unrolls the loops over agents and heads, the softmax's above all (four loops over the agents
    for each (head, agent) pair of a row), where with runtime counts each short loop paid for its vector set-up: the
    bf16 round -8 %, the float32 round inside the host's noise (benchmarks/results/maac_bf16_trial_constants.md,
    maac_bf16_trial_constants_float32.md). The backward kernels keep runtime counts: the same change made them slower
    in a scratch timing. Each function a separate build (numba caches a function by its name, not by ``parallel``).
    ``_forward_kernels(0, 0)`` reads both counts from the arrays at run time instead: one build for every size, as
    the kernels were before (benchmarks/maac_bf16_trial.py --change constants times one against the other); batches
    under two chunks take its serial kernels."""

    def batch(q, k, v, scale, x, weights, raw):  # pragma: no cover - compiled
        """q, k, v, x: (N, B, H); weights, raw: (B, h, N, N). Returns the sum over rows, heads and i != j of the
        raw logits squared."""
        sq = 0.0
        for b in range(q.shape[1]):
            sq += _forward_row(q, k, v, n or q.shape[0], heads or weights.shape[1], scale, x, weights, raw, b)
        return sq

    def chunks(q, k, v, scale, x, weights, raw):  # pragma: no cover - compiled
        """``batch`` over chunks of ROWS rows on numba's threads (rows are independent)."""
        n_chunks = (q.shape[1] + ROWS - 1) // ROWS
        part = np.zeros(n_chunks)
        for c in prange(n_chunks):
            sq = 0.0
            for b in range(c * ROWS, min(q.shape[1], (c + 1) * ROWS)):
                sq += _forward_row(q, k, v, n or q.shape[0], heads or weights.shape[1], scale, x, weights, raw, b)
            part[c] = sq
        return part.sum()

    def bf16_batch(q, k, v, scale, x, weights, raw):  # pragma: no cover - compiled
        """``batch`` on bf16 bits: q, k, v, x (N, B, H) uint16; weights, raw (B, h, N, N) float32."""
        bits = np.empty((4, q.shape[0], 1, q.shape[2]), np.uint32)
        sq = 0.0
        for b in range(q.shape[1]):
            sq += _forward_bf16_row(q, k, v, n or q.shape[0], heads or weights.shape[1], scale, x, weights, raw, b,
                                    bits)
        return sq

    def bf16_chunks(q, k, v, scale, x, weights, raw):  # pragma: no cover - compiled
        """``bf16_batch`` over chunks of ROWS rows on numba's threads, as ``chunks``."""
        n_chunks = (q.shape[1] + ROWS - 1) // ROWS
        part = np.zeros(n_chunks)
        for c in prange(n_chunks):
            bits = np.empty((4, q.shape[0], 1, q.shape[2]), np.uint32)  # each thread its own scratch
            sq = 0.0
            for b in range(c * ROWS, min(q.shape[1], (c + 1) * ROWS)):
                sq += _forward_bf16_row(q, k, v, n or q.shape[0], heads or weights.shape[1], scale, x, weights, raw,
                                        b, bits)
            part[c] = sq
        return part.sum()

    return {(False, False): njit(**_OPTS)(batch), (False, True): njit(parallel=True, **_OPTS)(chunks),
            (True, False): njit(**_OPTS)(bf16_batch), (True, True): njit(parallel=True, **_OPTS)(bf16_chunks)}


def _arrays(*tensors: th.Tensor) -> list[np.ndarray]:
    """The kernels' view of contiguous tensors: their numpy arrays, a bf16 tensor's bits as uint16 (numpy has no
    bfloat16)."""
    return [t.view(th.int16).numpy().view(np.uint16) if t.dtype == th.bfloat16 else t.numpy() for t in tensors]


class _FusedAttention(th.autograd.Function):
    """The fused core on float32 or float64 projections, or on bf16 ones through their bits (bf16 attended values
    and gradients; the weights and the regulariser in float32)."""

    @staticmethod
    def forward(ctx, queries, keys, values, heads):
        q, k, v = (x.detach().contiguous() for x in (queries, keys, values))
        n, b, hidden = q.shape
        scale = 1.0 / math.sqrt(hidden // heads)
        bits = q.dtype == th.bfloat16
        x = th.empty_like(q)
        weights = th.empty(b, heads, n, n, dtype=th.float32 if bits else q.dtype)
        raw = th.empty_like(weights)
        # batches of two chunks or more (training's) on numba's threads, built for their counts; smaller ones (tests,
        # small worlds) on the one serial build for every size, not worth a compile per size
        parallel = b >= 2 * ROWS
        forward = _forward_kernels(*((n, heads) if parallel else (0, 0)))[bits, parallel]
        sq = forward(*_arrays(q, k, v), scale, *_arrays(x, weights, raw))
        ctx.save_for_backward(q, k, v, weights, raw)
        ctx.scale, ctx.count = scale, b * (n - 1)
        ctx.mark_non_differentiable(weights)
        return x, weights, weights.new_tensor(sq / (b * (n - 1)))

    @staticmethod
    def backward(ctx, dx, _dweights, dlogit_sq):
        q, k, v, weights, raw = ctx.saved_tensors
        dx = th.zeros_like(q) if dx is None else dx.detach().to(q.dtype).contiguous()
        reg = 0.0 if dlogit_sq is None else float(dlogit_sq) / ctx.count
        dq, dk, dv = th.empty_like(q), th.empty_like(k), th.empty_like(v)  # the kernels zero each row first
        backward = _BACKWARD[q.dtype == th.bfloat16, q.shape[1] >= 2 * ROWS]
        backward(*_arrays(q, k, v, weights, raw, dx), ctx.scale, reg, *_arrays(dq, dk, dv))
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
    autocast = th.is_autocast_enabled("cpu")
    if fused_available(queries, keys, values) or (
            autocast and fused_available(queries, keys, values, dtypes=(th.bfloat16,))):  # bf16: on its bits
        return _FusedAttention.apply(queries, keys, values, heads)
    if autocast and fused_available(queries, keys, values, dtypes=(th.float16,)):
        return _FusedAttention.apply(queries.float(), keys.float(), values.float(), heads)
    return attention_torch(queries, keys, values, heads, self_mask_j)
