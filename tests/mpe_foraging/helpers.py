"""Building small scripted scenes on the real core."""

from __future__ import annotations

import numpy as np

from mpe_foraging import ForagingWorld, make_config
from mpe_foraging._kernels import SENTINEL


def scene(agents, resources=(), held=None, vel=None, blocks=(), **config):
    """A one-world ForagingWorld with agents at ``agents`` (N, 2), resources on the ground at ``resources``
    (M, 2) and blocks at ``blocks``; ``held[i]`` = index of a resource agent i carries (its ground slot is
    then the sentinel)."""
    agents = np.asarray(agents, np.float32).reshape(-1, 2)
    resources = np.asarray(resources, np.float32).reshape(-1, 2)
    blocks = np.asarray(blocks, np.float32).reshape(-1, 2)
    n_res = len(resources) + (0 if held is None else sum(h >= 0 for h in held))
    cfg = make_config(layout="random", n_agents=len(agents), n_resources=max(n_res, 1),
                      n_blocks=len(blocks), **config)
    world = ForagingWorld(cfg, 1)
    world.reset([0])
    s = world.state
    s.pos[0] = agents
    s.vel[0] = 0.0 if vel is None else np.asarray(vel, np.float32)
    s.res_pos[0] = SENTINEL
    s.res_status[0] = 2  # unused slots count as collected
    s.res_pos[0, : len(resources)] = resources
    s.res_status[0, : len(resources)] = 0
    s.held[0] = -1
    if held is not None:
        for i, h in enumerate(held):
            if h >= 0:
                s.held[0, i] = h
                s.res_status[0, h] = 1
                s.res_pos[0, h] = SENTINEL
    if len(blocks):
        s.blocks[0] = blocks
    world.observe()
    return world
