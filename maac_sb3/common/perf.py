"""CPU settings that keep MAAC's updates at full speed.

Denormal floats (below 1.2e-38) make the CPU's matmul kernels up to ~150x slower. MAAC's critic produces them:
with the reference's coupled weight decay in Adam, the weights fed by observation features that never vary (a
zero gradient) decay towards zero, and after ~100k transitions of the paper's run 1 % of the encoder weights
were below 1e-40; the run's update rounds then took ~0.4 s instead of ~55 ms. ``flush_denormals()`` turns on
flush-to-zero and denormals-are-zero (``torch.set_flush_denormal``) in every thread of torch's OpenMP pool,
not only the calling one: torch sets the flags in the calling thread only, and the pool's workers exist from
``import torch`` on. Values below 1.2e-38 then count as 0, a change far below float32's precision for the
numbers MAAC computes with.
"""

from __future__ import annotations

import ctypes
import os

import torch as th

_done_for: set[int] = set()


def flush_denormals() -> bool:
    """Flush denormals to zero in the calling thread and in every thread of torch's OpenMP pool.

    Returns True when every thread took the setting; False when only the calling thread could (another OpenMP
    runtime than the libgomp torch ships, or a CPU without the flags). Cheap to call again: it only acts when
    the pool's size has changed.
    """
    n = th.get_num_threads()
    if n in _done_for:
        return True
    if not th.set_flush_denormal(True):
        return False
    path = os.path.join(os.path.dirname(th.__file__), "lib", "libgomp.so.1")
    if n == 1:
        _done_for.add(n)
        return True
    if not os.path.exists(path):
        return False
    gomp = ctypes.CDLL(path)  # the already-loaded runtime torch's kernels run on
    callback_type = ctypes.CFUNCTYPE(None, ctypes.c_void_p)
    flags: list[bool] = []

    @callback_type
    def in_each_thread(_):
        flags.append(th.set_flush_denormal(True))

    gomp.GOMP_parallel.argtypes = [callback_type, ctypes.c_void_p, ctypes.c_uint, ctypes.c_uint]
    gomp.GOMP_parallel(in_each_thread, None, n, 0)
    ok = len(flags) == n and all(flags)
    if ok:
        _done_for.add(n)
    return ok
