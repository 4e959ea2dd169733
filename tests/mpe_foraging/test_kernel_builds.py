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
    """From the same state, both builds make the same step up to float32 rounding (they are compiled apart, so not
    bit for bit): 48 worlds (three chunks), 80 steps, each step taken by both from the serial build's state."""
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
        np.testing.assert_allclose(a.obs, b.obs, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(a.rewards, b.rewards, rtol=1e-5, atol=1e-5)
        np.testing.assert_array_equal(par.state.counters, ser.state.counters)
        np.testing.assert_array_equal(par.state.held, ser.state.held)
        events += int(a.pickups.sum() + a.deposits.sum())
    assert events > 0  # the steps compared include pick-ups and deposits
