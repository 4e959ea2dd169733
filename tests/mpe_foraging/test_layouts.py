import numpy as np
import pytest

from mpe_foraging import LayoutError, make_config
from mpe_foraging.layouts import generate_layouts, pile_plan, start_positions


def _piles(plan):
    return {(int(s), int(c)): int(((plan[:, 0] == s) & (plan[:, 1] == c)).sum()) for s, c in {tuple(r) for r in plan}}


def test_argos_split_for_256():
    assert _piles(pile_plan("random", 256)) == {(1, 1): 256}
    assert _piles(pile_plan("clustered", 256)) == {(8, 64): 4}
    assert _piles(pile_plan("semi_clustered", 256)) == {(8, 64): 1, (4, 16): 4, (2, 4): 16, (1, 1): 64}
    sides = pile_plan("semi_clustered", 256)[:, 0]
    assert np.all(np.diff(sides) <= 0), "big piles are placed first"


@pytest.mark.parametrize("layout", ["random", "semi_clustered", "clustered"])
@pytest.mark.parametrize("n", [1, 7, 48, 100, 256])
def test_plan_places_every_resource(layout, n):
    plan = pile_plan(layout, n)
    assert plan[:, 1].sum() == n and np.all(plan[:, 1] <= plan[:, 0] ** 2)


@pytest.mark.parametrize("layout", ["random", "semi_clustered", "clustered"])
@pytest.mark.parametrize("n_blocks", [0, 12])
def test_layout_geometry(layout, n_blocks):
    cfg = make_config(layout=layout, n_blocks=n_blocks)
    res, blocks = generate_layouts(cfg, np.arange(8) * 7919 + 1)
    plan = pile_plan(layout, cfg.n_resources)
    for w in range(res.shape[0]):
        r = res[w]
        # every pile is a square grid 0.15 m apart, laid out in plan order
        start = 0
        owner = np.empty(len(r), int)
        for p, (side, count) in enumerate(plan):
            pile = r[start:start + count]
            k = np.arange(count)
            expect = pile[0] + np.stack([k % side, k // side], 1) * cfg.pile_spacing_m
            np.testing.assert_allclose(pile, expect, atol=1e-5)
            owner[start:start + count] = p
            start += count
        # nothing in the nest or outside the reachable square
        assert np.all(np.abs(r) <= cfg.placement_limit_m + 1e-5)
        assert np.all(np.linalg.norm(r, axis=1) >= cfg.nest_radius_m + cfg.resource_radius_m)
        # piles keep their clearance from each other
        d = np.linalg.norm(r[:, None] - r[None], axis=-1)
        other = owner[:, None] != owner[None]
        assert d[other].min() >= cfg.pile_clearance_m - 1e-5
        if n_blocks:
            b = blocks[w]
            assert b.shape == (12, 2)
            assert np.all(np.abs(b) <= cfg.block_region_half_m + 1e-5)
            assert np.all(np.linalg.norm(b, axis=1) >= cfg.block_keepout_m - 1e-5)
            db = np.linalg.norm(r[:, None] - b[None], axis=-1)
            assert db.min() >= cfg.block_radius_m + cfg.pile_clearance_m - 1e-5
            # rows of three: neighbours in a row touch-spaced along one axis
            step = 2 * cfg.block_radius_m + cfg.block_gap_m
            for row in b.reshape(4, 3, 2):
                gaps = np.diff(row, axis=0)
                assert np.allclose(np.linalg.norm(gaps, axis=1), step, atol=1e-4)
                assert np.allclose(gaps[0], gaps[1], atol=1e-4)


def test_layout_is_a_function_of_the_seed():
    cfg = make_config(layout="semi_clustered", n_blocks=12)
    a = generate_layouts(cfg, [5, 6])
    b = generate_layouts(cfg, [5, 6])
    c = generate_layouts(cfg, [6, 5])
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_array_equal(a[0][0], c[0][1])
    assert not np.allclose(a[0][0], a[0][1])


def test_impossible_layout_raises_clearly():
    cfg = make_config(layout="clustered", arena_half_size_m=1.2, placement_tries=5)
    with pytest.raises(LayoutError, match="could not place the resources of layout 'clustered'"):
        generate_layouts(cfg, [1])


def test_start_ring():
    cfg = make_config()
    p = start_positions(cfg)
    assert np.allclose(np.linalg.norm(p, axis=1), cfg.start_radius_m)
    assert np.all(np.linalg.norm(p, axis=1) > cfg.deposit_radius_m)
    d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(6) * 9
    assert d.min() > 2 * cfg.agent_radius_m
