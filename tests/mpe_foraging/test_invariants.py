"""Properties that hold under any actions (hypothesis drives seeds, layouts and action sequences)."""

import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpe_foraging import ForagingWorld, make_config

LAYOUTS = st.sampled_from(["random", "semi_clustered", "clustered"])


STRATEGIES = dict(seed=st.integers(0, 2**31), layout=LAYOUTS, blocks=st.sampled_from([0, 12]),
                  velocity=st.booleans(), share=st.booleans(), steps=st.integers(5, 80))


def check_invariants(seed, layout, blocks, velocity, share, steps):
    cfg = make_config(layout=layout, n_blocks=blocks, share_detections=share,
                      action_mode="velocity" if velocity else "discrete",
                      # a small arena so that pick-ups, deposits and contacts actually happen
                      arena_half_size_m=3.4, nest_radius_m=0.3, n_resources=64, block_region_half_m=2.6,
                      max_steps=1000, metrics_interval=10)
    B = 4
    rng = np.random.default_rng(seed)
    world = ForagingWorld(cfg, B)
    world.reset(rng.integers(0, 2**62, B))
    s = world.state
    total = cfg.n_resources
    last = s.counters.copy()
    for _ in range(steps):
        if velocity:
            act = rng.normal(0, 0.3, (B, cfg.n_agents, 2))
        else:
            act = rng.integers(0, 5, (B, cfg.n_agents))
        before = s.pos.copy()
        res = world.step(act)
        status = s.res_status
        on_ground, carried, collected = (status == 0).sum(1), (status == 1).sum(1), (status == 2).sum(1)
        # conservation: remaining + held + collected = total, and held == agents holding
        assert np.all(on_ground + carried + collected == total)
        assert np.all(carried == (s.held >= 0).sum(1))
        assert np.all(collected == s.counter("collected"))
        # one agent per resource
        for b in range(B):
            h = s.held[b][s.held[b] >= 0]
            assert len(set(h.tolist())) == len(h)
            assert np.all(status[b, h] == 1)
        # counters never decrease
        assert np.all(s.counters >= last)
        last = s.counters.copy()
        # inside the arena, within the speed cap, outside every block
        assert np.all(np.abs(s.pos) <= cfg.wall_limit_m + 1e-5)
        step_len = np.linalg.norm(s.pos - before, axis=-1)
        assert np.all(step_len <= cfg.max_speed_per_step_m + 1e-5)
        assert np.all(np.linalg.norm(s.vel, axis=-1) <= cfg.max_speed_m_s + 1e-4)
        if blocks:
            d = np.linalg.norm(s.pos[:, :, None] - s.blocks[:, None], axis=-1)
            assert np.all(d >= cfg.agent_radius_m + cfg.block_radius_m - 1e-4)
        assert np.all(np.isfinite(res.obs)) and np.all(np.isfinite(res.rewards))
        # the observation's flags are flags
        L = world.layout
        for view in (L.sensed_resources(res.obs), L.sensed_blocks(res.obs)):
            assert np.isin(view[..., 2], [0.0, 1.0]).all()
    reached = s.collected_at[:, : steps // cfg.metrics_interval]
    assert np.all(reached >= 0) and np.all(np.diff(reached, axis=1) >= 0)


# reproducible in CI: the same 40 examples every run
test_invariants_under_random_actions = settings(max_examples=40, deadline=None, derandomize=True)(
    given(**STRATEGIES)(check_invariants))

# a longer randomised search, for developers: MPE_FORAGING_SOAK=500 pytest -k soak
_SOAK = int(os.environ.get("MPE_FORAGING_SOAK", "0"))
test_invariants_soak = pytest.mark.skipif(not _SOAK, reason="set MPE_FORAGING_SOAK=N to run N random examples")(
    settings(max_examples=max(_SOAK, 1), deadline=None)(given(**STRATEGIES)(check_invariants)))
