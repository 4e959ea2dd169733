"""A layer's bias add and LeakyReLU as one pass over its bf16 product, on CPU.

Under bf16 autocast on CPU a layer's product comes out in bfloat16, and torch runs ``out.add_(bias)`` and
``leaky_relu_(out)`` after it as two passes whose element-wise kernels widen every element to float32 and round it
back, at several times the cost of a copy of the product; its backward pass is two more (the LeakyReLU's gradient,
then the bias's as a sum over the batch returned in bf16). These numba kernels make each one pass over the
product's bits (uint16): forward they add the bias rounded to bf16, round the sum, apply the LeakyReLU and round
again, the bits torch's two operators give; backward they round the LeakyReLU's gradient to bf16 as torch does and
sum the bias's gradient from it in float32 (torch returns its sum rounded to bf16; the float32 sum is the more
precise).
tests/maac/test_maac_pointwise.py pins both.

float32 and float64 layers keep torch's operators (a float32 version of these kernels did not speed up the float32
round, docs/maac.md, Speed), and so do other devices.
"""

from __future__ import annotations

import numpy as np
import torch as th
from numba import njit, prange

from maac_sb3.maac.attention import _OPTS, ROWS, _arrays, bf16_bits
from maac_sb3.maac.attention import as_bits as _as_bits
from maac_sb3.maac.attention import as_float as _as_float


@njit(inline="always", **_OPTS)
def _widen(bf16):  # pragma: no cover - compiled
    """A bf16's bits (uint16) as the float32 of the same value (exact)."""
    return _as_float(np.uint32(np.uint32(bf16) << np.uint32(16)))


@njit(inline="always", **_OPTS)
def _round(value):  # pragma: no cover - compiled
    """``value`` rounded to bf16 to nearest even, as torch rounds, as the float32 bits of the result.

    Without the NaN test of ``attention.bf16_bits``: every value rounded here is a float operation on bf16 operands,
    whose NaNs have no bits set below the 16 kept (a NaN operand's payload is a bf16's, a NaN made by the operation
    is the default one), so the carry cannot reach the exponent and a NaN stays a NaN."""
    u = _as_bits(value)
    return np.uint32((u + np.uint32(0x7FFF) + ((u >> np.uint32(16)) & np.uint32(1))) & np.uint32(0xFFFF0000))


@njit(inline="always", **_OPTS)
def _task_rows(task, per, rows):  # pragma: no cover - compiled
    """Task ``task`` of the parallel loops, ``per`` tasks a group: its group and its ROWS rows (fewer at the end)."""
    start = (task % per) * ROWS
    return task // per, start, min(rows, start + ROWS)


@njit(inline="always", **_OPTS)
def _sum_parts(part, per, dbias):  # pragma: no cover - compiled
    """``dbias`` (G, C) <- the sums of the tasks' partial sums ``part`` (G per, C), group by group."""
    for g in range(dbias.shape[0]):
        for c in range(dbias.shape[1]):
            total = np.float32(0.0)
            for task in range(g * per, (g + 1) * per):
                total += part[task, c]
            dbias[g, c] = total


def _forward(x, bias, slope):  # pragma: no cover - compiled
    """``x`` (G, R, C) bf16 bits <- lrelu(x + bias), in place; ``bias`` (G, C) float32, rounded to bf16 first (as
    autocast hands a layer its bias), the sum and the product by ``slope`` rounded as torch's bf16 operators round
    them."""
    groups, rows, width = x.shape
    rounded = np.empty((groups, width), np.float32)
    for g in range(groups):
        for c in range(width):
            rounded[g, c] = _widen(bf16_bits(_as_bits(bias[g, c])))  # any float32: the NaN-safe rounding
    per = (rows + ROWS - 1) // ROWS
    zero = np.float32(0.0)
    for task in prange(groups * per):
        g, start, stop = _task_rows(task, per, rows)
        bg = rounded[g]
        for r in range(start, stop):
            xr = x[g, r]
            for c in range(width):
                v = _as_float(_round(_widen(xr[c]) + bg[c]))
                xr[c] = np.uint16(_round(v if v > zero else v * slope) >> np.uint32(16))


def _backward(grad, out, slope, dpre, dbias):  # pragma: no cover - compiled
    """``dpre`` (G, R, C) bf16 bits <- the LeakyReLU's gradient of ``grad`` at its output ``out`` (both bf16 bits),
    rounded as torch rounds it; ``dbias`` (G, C) float32 <- dpre summed over R in float32 (in chunks of ROWS rows,
    then the chunks)."""
    groups, rows, width = grad.shape
    per = (rows + ROWS - 1) // ROWS
    part = np.zeros((groups * per, width), np.float32)
    zero = np.float32(0.0)
    for task in prange(groups * per):
        g, start, stop = _task_rows(task, per, rows)
        acc = part[task]
        for r in range(start, stop):
            gr, orow, dr = grad[g, r], out[g, r], dpre[g, r]
            for c in range(width):
                d = _widen(gr[c])
                bits = _round(d if _widen(orow[c]) > zero else d * slope)
                dr[c] = np.uint16(bits >> np.uint32(16))
                acc[c] += _as_float(bits)
    _sum_parts(part, per, dbias)


_forward_kernel = njit(parallel=True, **_OPTS)(_forward)
_backward_kernel = njit(parallel=True, **_OPTS)(_backward)


def _in_place(out: th.Tensor, bias: th.Tensor, slope: float, groups: int) -> None:
    _forward_kernel(*_arrays(out.view(groups, -1, out.shape[-1])), bias.detach().reshape(groups, -1).numpy(),
                    np.float32(slope))


class _BiasLeakyReLU(th.autograd.Function):
    """``lrelu(out + bias)`` in place on a bf16 ``out`` viewed as (G, R, C) with its float32 ``bias`` (G, C)."""

    @staticmethod
    def forward(ctx, out, bias, slope, groups):
        _in_place(out, bias, slope, groups)
        ctx.mark_dirty(out)
        ctx.save_for_backward(out)
        ctx.slope, ctx.groups, ctx.bias_shape = slope, groups, bias.shape
        return out

    @staticmethod
    @th.autograd.function.once_differentiable
    def backward(ctx, grad):
        (out,) = ctx.saved_tensors
        grad = grad.to(out.dtype).contiguous()
        dpre = th.empty_like(out)
        dbias = th.empty(ctx.groups, out.shape[-1], dtype=th.float32)
        view = (ctx.groups, -1, out.shape[-1])
        _backward_kernel(*_arrays(grad.view(view), out.view(view)), np.float32(ctx.slope),
                         *_arrays(dpre.view(view), dbias))
        return dpre, dbias.view(ctx.bias_shape), None, None


def serves(out: th.Tensor, bias: th.Tensor) -> bool:
    """Whether the fused pass serves this product and bias: a contiguous bf16 product on CPU (as autocast gives) and
    its layer's float32 bias, (G, 1, C) for a (G, R, C) product or (C,) for one of any shape ending in C."""
    return (out.dtype == th.bfloat16 and bias.dtype == th.float32 and out.device.type == "cpu"
            and bias.device.type == "cpu" and out.is_contiguous() and bias.is_contiguous()
            and bias.shape[-1] == out.shape[-1]
            and (bias.dim() == 1 or (bias.dim() == 3 and out.dim() == 3 and bias.shape[:2] == (out.shape[0], 1))))


def bias_leaky_relu_(out: th.Tensor, bias: th.Tensor, slope: float = 0.01) -> th.Tensor:
    """``leaky_relu(out + bias, slope)`` in place in one pass, where :func:`serves` says so; differentiable in
    ``out`` and ``bias``."""
    if out.dtype != th.bfloat16:  # the kernels read the product's bits as bf16's
        raise TypeError(f"the fused pass takes a bf16 product, not {out.dtype}: see pointwise.serves")
    groups = bias.shape[0] if bias.dim() == 3 else 1
    if th.is_grad_enabled() and (out.requires_grad or bias.requires_grad):
        return _BiasLeakyReLU.apply(out, bias, slope, groups)
    _in_place(out, bias, slope, groups)
    return out
