"""flush_denormals reaches every torch thread: denormal inputs count as zero in a multi-threaded matmul."""

import torch as th

from maac_sb3.common.perf import flush_denormals


def test_maac_flush_denormals_in_every_thread():
    assert flush_denormals()
    a = th.ones(4096, 256)
    w = th.full((256, 256), 1e-39)  # denormal: with DAZ in every thread the product is exactly 0
    assert th.count_nonzero(a @ w) == 0
