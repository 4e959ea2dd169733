"""The parallel and the serial build of the step kernel: separate compiled code, the same worlds."""

import numpy as np
import pytest

from mpe_foraging import ForagingWorld, make_config
from mpe_foraging import _kernels as K


@pytest.mark.parametrize("parallel, serial", [(K.step_parallel, K.step_serial),
                                              (K.observe_parallel, K.observe_serial)])
def test_each_build_has_its_own_cache_entry(parallel, serial):
    """numba keys its disk cache by a function's name and first line, not by ``parallel``: one function built twice
    loaded one cached build for both, and the parallel step ran the serial code on one core."""
    assert parallel.targetoptions["parallel"] and not serial.targetoptions["parallel"]
    assert parallel._cache._cache_file._index_name != serial._cache._cache_file._index_name


@pytest.mark.parametrize("options", [dict(), dict(share_detections=True, n_blocks=12),
                                     dict(site_memory=True, team_map=True, recruitment=True, search_plan=True),
                                     dict(action_mode="velocity")])
def test_parallel_and_serial_kernels_step_the_same_rules(options):
    """From the same state, both builds make the same step bit for bit (both loop over chunks of worlds and call one
    compiled chunk function): 48 worlds (three chunks), 80 steps, each step taken by both from the serial build's
    state."""
    cfg = make_config(layout="semi_clustered", arena_half_size_m=3.4, nest_radius_m=0.3, n_resources=64,
                      block_region_half_m=2.6, **options)
    B = 48
    par, ser = (ForagingWorld(cfg, B, parallel=p) for p in (True, False))
    ser.reset(np.random.default_rng(0).integers(0, 2**62, B))
    rng = np.random.default_rng(1)
    events = 0
    for _ in range(80):
        if cfg.action_mode == "velocity":
            actions = rng.uniform(-0.2, 0.2, (B, cfg.n_agents, 2)).astype(np.float32)
        else:
            actions = rng.integers(0, 5, (B, cfg.n_agents))
        par.state = ser.state.copy()
        a, b = par.step(actions), ser.step(actions)
        np.testing.assert_array_equal(a.obs, b.obs)
        np.testing.assert_array_equal(a.rewards, b.rewards)
        for name in ("pos", "vel", "counters", "held", "res_xy", "site", "plan"):
            np.testing.assert_array_equal(getattr(par.state, name), getattr(ser.state, name), err_msg=name)
        events += int(a.pickups.sum() + a.deposits.sum())
    assert events > 0  # the steps compared include pick-ups and deposits


def test_both_builds_call_one_compiled_chunk_function():
    """prange's index is unsigned: passed on as it is, the parallel build compiled a second copy of the chunk body for
    a uint64 chunk index (half a minute of numba's compile, twice). Every build's call is typed int64 (a build loaded
    from numba's disk cache compiles no chunk function, and leaves nothing to check here)."""
    cfg = make_config(layout="semi_clustered", n_resources=32)
    for parallel in (True, False):
        world = ForagingWorld(cfg, 32, parallel=parallel)
        world.reset(np.arange(32))
        world.step(np.zeros((32, cfg.n_agents), np.int64))
    for chunk in (K._step_chunk, K._observe_chunk):
        assert len(chunk.signatures) <= 1 and all(str(sig[0]) == "int64" for sig in chunk.signatures)
